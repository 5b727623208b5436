"""ament_python package scan_nodes: the scanner's nodes and their ROS-free core."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "scan_nodes"
EXECUTABLES = ("demand_generator", "controller", "plant", "scan_geometry", "recorder", "sensor", "estimator")

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/scenarios", sorted(glob("scenarios/*.yaml"))),
        (f"share/{PACKAGE}/studies", sorted(glob("studies/*.yaml"))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="scanner maintainers",
    maintainer_email="scanner@example.com",
    description="Nodes of the two-mirror lidar scanner simulation and their control core.",
    license="Apache-2.0",
    entry_points={
        # Through sim.executables: started by './scanner sim --processes' a node runs in lockstep.
        "console_scripts": [f"{exe} = {PACKAGE}.sim.executables:{exe}" for exe in EXECUTABLES],
        # The pytest plugin, under its module's name: a conftest naming it too registers it once.
        "pytest11": [f"{PACKAGE}.testing = {PACKAGE}.testing"],
    },
)
