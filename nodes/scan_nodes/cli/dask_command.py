"""``./scanner dask scheduler|worker ...``: the ``dask`` command of ``distributed``, in the project's environment.

A study's points run on Dask workers that must import ``scan_nodes`` and find the ROS
environment (``PYTHONPATH``, ``AMENT_PREFIX_PATH``, ``LD_LIBRARY_PATH``), which ``./scanner``
sets. So on each machine of a cluster, in a checkout of this project::

    ./scanner dask scheduler                    # once, on one machine (port 8786)
    ./scanner dask worker tcp://HOST:8786       # on every machine, --nworkers N for N processes
    ./scanner study report-design --scheduler tcp://HOST:8786

Every argument is passed to ``dask`` unchanged (``./scanner dask worker --help``).
"""

from __future__ import annotations

import os
import sys


def main(argv: list[str] | None = None) -> int:
    args = list(argv or [])
    if not args or args[0] in ("-h", "--help"):
        print("usage: ./scanner dask scheduler|worker [dask options]")
        print(__doc__.split("\n\n", 1)[1].rstrip())
        return 0 if args else 2
    # Replace this process: signals (Ctrl-C, SIGTERM) go straight to dask's own handlers.
    os.execv(sys.executable, [sys.executable, "-m", "dask", *args])
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
