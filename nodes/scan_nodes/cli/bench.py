"""``./scanner bench <what>``: benchmarks that print figures (never part of the tests).

- ``solver``: time-optimal solve times per design, cold and inside the closed loop;
- ``graph``: real-time factors of the node graph, the project's engine beside rclpy's stock
  executor;
- ``profile``: where the time of one in-process graph step goes, per part (cProfile);
- ``study``: points per second of a design study on the local Dask cluster, 1 and 2 workers;
- ``soak``: a 2,000-point study interrupted three times and resumed against one run straight
  through: every point once, equal tables, the client's and workers' memory;
- ``startup``: the CPU each kind of process (node, coordinator, analysis, study worker) spends
  to start, and whether it imports numba and scipy.linalg.
"""

from __future__ import annotations

import importlib
import sys

BENCHMARKS = {"solver": "scan_nodes.cli.bench_solver", "graph": "scan_nodes.cli.bench_graph",
              "profile": "scan_nodes.cli.bench_profile",
              "study": "scan_nodes.cli.bench_study", "soak": "scan_nodes.cli.bench_soak",
              "startup": "scan_nodes.cli.bench_startup"}


def main(argv: list[str] | None = None) -> int:
    args = list(argv or [])
    if not args or args[0] in ("-h", "--help"):
        print("usage: ./scanner bench {" + ",".join(BENCHMARKS) + "} [--json] [options]")
        print(__doc__.split("\n\n", 1)[1])
        return 0 if args else 2
    if args[0] not in BENCHMARKS:
        print(f"scanner bench: unknown benchmark {args[0]!r}; choose one of {', '.join(BENCHMARKS)}", file=sys.stderr)
        return 2
    from scan_nodes.sim.signals import stop_on_signals

    # A signal ends the runs a benchmark makes at their next step (the engines check it); the
    # figures printed then are of interrupted runs, and the status says so (128 + the signal).
    with stop_on_signals() as stop:
        code = int(importlib.import_module(BENCHMARKS[args[0]]).main(args[1:]) or 0)
    return stop.exit_code if stop.requested else code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
