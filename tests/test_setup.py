"""The one-command set-up: idempotent, no rebuild when nothing changed, the wheel fix is exact."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

CONTAINER = "/opt/python/cp311-cp311"


def test_a_set_up_checkout_starts_without_rebuilding(repo: Path) -> None:
    # The suite runs on a set-up checkout: a further call must find every stamp current and go
    # straight to the subcommand (no venv creation, no colcon build).
    out = subprocess.run([str(repo / "scanner"), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "sim" in out.stdout and "test" in out.stdout
    assert "building" not in out.stderr and "setting up" not in out.stderr, out.stderr


def test_help_lists_every_subcommand(repo: Path) -> None:
    out = subprocess.run([str(repo / "scanner"), "--help"], capture_output=True, text=True, timeout=60)
    for name in ("sim", "test", "solve", "bench", "replay", "bag", "analyze", "reproduce"):
        assert f"  {name} " in out.stdout, name


def test_unknown_subcommand_is_refused_in_one_line(repo: Path) -> None:
    out = subprocess.run([str(repo / "scanner"), "simulate"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "unknown subcommand 'simulate'" in out.stderr and "Traceback" not in out.stderr


def test_wheel_cmake_fix_rewrites_container_paths(repo: Path, tmp_path: Path) -> None:
    import sysconfig

    import numpy

    export = tmp_path / "share" / "pkg" / "cmake" / "export_pkg__rosidl_generator_pyExport.cmake"
    export.parent.mkdir(parents=True)
    export.write_text(
        f'INTERFACE_INCLUDE_DIRECTORIES "{CONTAINER}/include/python3.11;'
        f'{CONTAINER}/lib/python3.11/site-packages/numpy/_core/include"\n'
    )
    script = repo / "ros2_ws" / "scripts" / "fix_wheel_cmake.py"
    subprocess.run([sys.executable, str(script), str(tmp_path)], check=True, capture_output=True)
    text = export.read_text()
    assert CONTAINER not in text
    assert sysconfig.get_paths()["include"] in text and numpy.get_include() in text
    # Idempotent: a second run changes nothing.
    out = subprocess.run([sys.executable, str(script), str(tmp_path)], check=True, capture_output=True, text=True)
    assert "rewrote 0" in out.stdout


def test_installed_venv_has_no_container_paths_left() -> None:
    left = [p for p in Path(sys.prefix).glob("share/*/cmake/*.cmake") if CONTAINER in p.read_text()]
    assert not left
