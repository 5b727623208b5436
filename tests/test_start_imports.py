"""What a process imports to start: nothing it does not use (each case one fresh interpreter).

Process start-up is most of the suite's CPU and a share of every command's, node's, study's and
worker's: numba costs about 0.4 s of CPU per process and ``scipy.linalg`` about 0.2 s
(``python -X importtime``). A process that never steps a kernel (checking a run or a study, the
``--processes`` coordinator, ``./scanner analyze``, the recorder, demand and geometry nodes) must not
import numba; no node needs ``scipy.linalg`` to start (its discretisations are
:mod:`scan_nodes.core.matrixexp`'s); the plant node needs the plant's kernel, not the solver's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import requires_ros

NUMBA = "numba"
LINALG = "scipy.linalg"
SOLVER_KERNEL = "scan_nodes.core._timeoptimal_kernel"
WATCHED = (NUMBA, LINALG, SOLVER_KERNEL)


def imported_after(code: str) -> set[str]:
    """Which of :data:`WATCHED` a fresh interpreter has imported after running ``code``."""
    probe = f"{textwrap.dedent(code)}\nimport json, sys\nprint(json.dumps([m for m in {WATCHED!r} if m in sys.modules]))\n"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


@requires_ros
@pytest.mark.parametrize("executable", ["plant", "controller", "sensor", "estimator"])
def test_no_node_module_imports_scipy_linalg(executable: str) -> None:
    assert LINALG not in imported_after(f"import scan_nodes.nodes.{executable}")


@requires_ros
def test_the_plant_node_does_not_import_the_solver_kernels() -> None:
    assert SOLVER_KERNEL not in imported_after("import scan_nodes.nodes.plant")


@requires_ros
@pytest.mark.parametrize("executable", ["recorder", "demand_generator", "scan_geometry"])
def test_nodes_that_step_no_kernel_do_not_import_numba(executable: str) -> None:
    assert NUMBA not in imported_after(f"import scan_nodes.nodes.{executable}")


def test_starting_a_plant_and_a_controller_does_not_import_scipy_linalg() -> None:
    # What the plant and controller nodes do before their first period: build, warm up, step.
    seen = imported_after("""
        from scan_nodes.core import controller, stickslip
        from scan_nodes.core.plant import PlantConfig
        stickslip.warm_up()
        controller.warm_up()
        for friction in (0.1, 0.0):
            PlantConfig(friction_tc_nm=friction, period_s=1e-4).make_plant().step(5.0, 1e-4)
        controller.TrackingController(controller.ControllerConfig("small", control_period_s=1e-4)).step([0.0, 0.0, 0.0], 0.01)
    """)
    assert LINALG not in seen
    assert NUMBA in seen  # the probe did step the kernels


@requires_ros
def test_the_processes_coordinator_checking_a_run_does_not_import_numba() -> None:
    # ./scanner sim --processes: the run resolved and checked, the coordinator's module loaded.
    seen = imported_after("""
        import scan_nodes.sim.multiprocess
        from scan_nodes.sim.run import resolve_run
        resolve_run(None, duration_s=0.1)
    """)
    assert not seen & {NUMBA, LINALG}


STUDY = """\
base: sine-0.1ms-u20
duration_s: 0.1
metrics: [scan.steady.rms_m]
grid:
  large_controller.u0_v: [10, 20]
  large_plant.friction_tc_nm: [0.0, 0.1]
"""


@requires_ros
@pytest.mark.parametrize("engine", ["core", "graph"])
def test_checking_a_study_imports_neither_numba_nor_scipy_linalg(engine: str, tmp_path: Path) -> None:
    study = tmp_path / "study.yaml"
    study.write_text(STUDY)
    seen = imported_after(f"""
        from scan_nodes.study.check import check_study
        from scan_nodes.study.spec import load_study
        assert len(check_study(load_study({str(study)!r}), {engine!r}).points) == 4
    """)
    assert not seen & {NUMBA, LINALG}


def test_the_analysis_of_a_bag_does_not_import_numba() -> None:
    # ./scanner analyze BAG and the Dask workers' analysis: the traces' types, no kernel.
    assert not imported_after("import scan_nodes.analysis.report") & {NUMBA, LINALG}


@requires_ros
def test_a_study_worker_running_a_point_does_not_import_scipy_linalg() -> None:
    # What a Dask worker does: its preparation (the solver's kernels, the analysis), then a point.
    seen = imported_after("""
        from scan_nodes.study.distribute import _prepare_worker
        from scan_nodes.study.run import PointTask, run_point
        _prepare_worker(False)
        row = run_point(PointTask("p0", "sine-0.1ms-u20", ("large_plant.friction_tc_nm=0.0",), 0.01, "core"))
        assert row["status"] == "ok", row
    """)
    assert LINALG not in seen
    assert NUMBA in seen  # the point did step the kernels


def test_a_deferred_module_is_imported_at_its_first_attribute_then_is_a_plain_copy() -> None:
    done = subprocess.run([sys.executable, "-c", textwrap.dedent("""
        import sys
        from types import ModuleType
        from scan_nodes.core._deferred import deferred_module
        name = "scan_nodes.core._cdr_kernel"
        kernels = deferred_module(name)
        assert name not in sys.modules and "numba" not in sys.modules
        first = kernels.put_f64
        assert sys.modules[name].put_f64 is first and type(kernels) is ModuleType
        assert deferred_module(name) is sys.modules[name]  # imported already: the module itself
    """)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
