"""The local cluster's worker processes write their output to a log file in the study's folder.

A worker process of the study's own ``LocalCluster`` inherits the study's terminal: its
``distributed`` log lines (an ERROR with a traceback when, at a shutdown the study itself began
on Ctrl-C, a heartbeat finds the scheduler gone), Python warnings of its points and the output
of the node processes a ``graph`` point starts would be mixed into the study's own lines. The
study names the file instead (:data:`WORKER_LOG_NAME` in its results directory, in its first
line), and every such line is kept there.

Loaded on each worker as a Dask preload (``LocalCluster(preload=[__name__])``, also on a worker
a nanny restarts): :func:`dask_setup` points the worker's standard output and error at the file
named by :data:`WORKER_LOG_ENV` (set in the workers' environment by the study), appending.
"""

from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["WORKER_LOG_ENV", "WORKER_LOG_NAME", "dask_setup"]

WORKER_LOG_ENV = "SCANNER_STUDY_WORKER_LOG"
WORKER_LOG_NAME = "workers.log"


def dask_setup(worker: Any) -> None:
    """Redirect this worker process's stdout and stderr (descriptors 1 and 2: Python's and any
    child's alike) to the file in ``$SCANNER_STUDY_WORKER_LOG``; nothing when it is not set."""
    path = os.environ.get(WORKER_LOG_ENV)
    if not path:
        return
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_CLOEXEC, 0o644)
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
        os.dup2(fd, 1)
        os.dup2(fd, 2)
    finally:
        os.close(fd)
