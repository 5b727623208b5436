"""``./scanner bench graph``: real-time factors of the node graph, project engine vs stock.

For each scenario (``section7.2``: 0.1 ms steps; ``section6``: 1 ms steps) it runs, with full
recording to a temporary bag:

- the project's lockstep engine in one process (``engine=project, processes=false``);
- the same nodes on rclpy's stock ``SingleThreadedExecutor`` driven by ``/clock``
  (``engine=stock``), over a shorter stretch because it is slow;
- the project's lockstep over separate processes (``processes=true``), unless ``--no-processes``.

It prints a table with each figure's ratio to the stock one; ``--json`` prints a list of rows
with the keys ``scenario``, ``engine``, ``processes`` and ``real_time_factor``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from scan_nodes.sim.scenarios import scenario

SCENARIOS = ("section7.2", "section6")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner bench graph", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--duration", type=float, default=1.0, metavar="S", help="simulated seconds per project run (default 1)")
    parser.add_argument("--stock-steps", type=int, default=400, metavar="N", help="steps of each stock run (default 400)")
    parser.add_argument("--process-duration", type=float, default=0.2, metavar="S", help="simulated seconds per multi-process run (default 0.2)")
    parser.add_argument("--no-processes", action="store_true", help="skip the multi-process runs")
    parser.add_argument("--scenario", action="append", choices=SCENARIOS, help="only this scenario (repeatable)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.multiprocess import run_in_processes
    from scan_nodes.sim.stock import run_stock

    rows = []
    with tempfile.TemporaryDirectory(prefix="scanner-bench-") as tmp:
        for name in args.scenario or SCENARIOS:
            base = scenario(name).spec
            project = run_in_process(base.with_overrides({}, args.duration), str(Path(tmp) / f"{name}-project"))
            stock = run_stock(base, str(Path(tmp) / f"{name}-stock"), max_steps=args.stock_steps)
            rows.append({"scenario": name, "engine": "project", "processes": False, "real_time_factor": project.real_time_factor})
            rows.append({"scenario": name, "engine": "stock", "processes": False, "real_time_factor": stock.real_time_factor})
            if not args.no_processes:
                multi = run_in_processes(base.with_overrides({}, args.process_duration), str(Path(tmp) / f"{name}-processes"))
                rows.append({"scenario": name, "engine": "project", "processes": True, "real_time_factor": multi.real_time_factor})
            if not args.json:
                print(f"  {name} done", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    stock_rtf = {r["scenario"]: r["real_time_factor"] for r in rows if r["engine"] == "stock"}
    print(f"{'scenario':<12} {'engine':<8} {'processes':<10} {'real-time factor':>17} {'x stock':>8}")
    for r in rows:
        ratio = r["real_time_factor"] / stock_rtf[r["scenario"]]
        print(f"{r['scenario']:<12} {r['engine']:<8} {str(r['processes']).lower():<10} {r['real_time_factor']:>16.3f}x {ratio:>7.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
