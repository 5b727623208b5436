"""The study's local cluster: what its worker processes write goes to the log file the study
names, never between the study's own lines.

A worker's ``distributed`` ERROR with a traceback (seen under load after Ctrl-C: a heartbeat to a
scheduler the study had just closed), a warning or a print of a point: in ``workers.log`` of the
study's folder, the study's stderr stays its own (``test_study_dask.py`` signals whole studies).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def _speak() -> int:
    """Run on a worker: a print, a warning and distributed's ERROR with a traceback."""
    import logging
    import warnings

    print("a worker's print", flush=True)
    print("a worker's stderr", file=sys.stderr, flush=True)
    warnings.warn("a worker's warning", RuntimeWarning, stacklevel=1)
    try:
        raise OSError("the scheduler is gone")
    except OSError:
        logging.getLogger("distributed.worker").exception("Failed to communicate with scheduler during heartbeat.")
    return os.getpid()


def test_the_local_workers_write_to_the_log_file_not_to_the_study_s_terminal(tmp_path: Path,
                                                                           capfd: pytest.CaptureFixture[str]) -> None:
    from scan_nodes.study.distribute import dask_client

    log = tmp_path / "workers.log"
    with dask_client(workers=1, worker_log=log) as client:
        pids = client.run(_speak)
        client.restart()  # a worker its nanny starts again writes there too
        client.run(_speak)
    out, err = capfd.readouterr()
    text = log.read_text()
    assert "a worker's" not in out + err and "Traceback" not in err, (out, err)
    assert text.count("a worker's print") == 2 and text.count("a worker's stderr") == 2, text
    assert "a worker's warning" in text and "Traceback" in text and "OSError: the scheduler is gone" in text, text
    assert len(pids) == 1


def test_without_a_log_file_the_workers_keep_the_terminal(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """The option, not a side effect of the cluster: without it a worker's line reaches stderr."""
    from scan_nodes.study.distribute import dask_client

    with dask_client(workers=1) as client:
        client.run(_speak)
    _out, err = capfd.readouterr()
    assert "a worker's stderr" in err, err


STUDY = """\
description: two points, one of which prints
base: sine-0.1ms-u20
duration_s: 0.01
grid:
  large_controller.u0_v: [10, 12.5]
"""


def test_the_study_names_its_workers_log_in_its_first_line(tmp_path: Path) -> None:
    study = tmp_path / "s.yaml"
    study.write_text(STUDY)
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, "-m", "scan_nodes.cli.main", "study", str(study), "--out", str(out),
                          "--workers", "1"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    first = run.stderr.splitlines()[0]
    assert f"(workers' log: {out / 'workers.log'})" in first, first
    assert "Traceback" not in run.stderr, run.stderr
