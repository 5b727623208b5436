"""The study command's local workers are forked from a server that has loaded what a point needs
(``study/distribute.py`` ``_forked_workers``, ``study/forkserver.py``).

That forked workers record the values of spawned ones is held by ``test_study_dask.py``: its
signalled studies run through the command (forked) and are compared with a reference study run
in the test's own process (spawned)."""

from __future__ import annotations

import os
import subprocess
import sys


def fresh(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}).stdout.strip()


def test_forking_configures_distributed_and_the_forkserver_preload() -> None:
    out = fresh("from scan_nodes.study.distribute import FORKSERVER_PRELOAD, _forked_workers; import multiprocessing.forkserver as f, distributed.utils as u; "
                "print(_forked_workers(), f._forkserver._preload_modules == list(FORKSERVER_PRELOAD), u._forkserver_preload_set)")
    assert out == "{'distributed.worker.multiprocessing-method': 'forkserver'} True True", out


def test_the_forkserver_preload_loads_no_ros_and_starts_no_thread() -> None:
    """A fork copies one thread: what the server loads must start none (rclpy's tracer would)."""
    out = fresh("import os, sys; import scan_nodes.study.forkserver; "
                "print(len(os.listdir('/proc/self/task')), [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'scan_msgs')])")
    assert out == "1 []", out
