"""``./scanner bench study``: throughput of a study on the local Dask cluster, on 1 and on 2 workers.

The same study (default: ``friction-robustness`` as shipped: 200 Monte Carlo points of 2 s of
section 7.2's 0.1 ms loops, the work a user's study does, so that the fixed costs of a run -- the
last point's tail, the first batch's latency, the client's few ms a point -- do not decide the
ratio; ``--duration`` shortens the points) runs once per worker count
into a temporary directory. ``wall_s`` is the time from the points' submission to the last one written (the
results table rewritten after every point included); ``startup_s`` is what comes before it
(the local cluster's start and every worker loading the solver's compiled kernels and the
analysis). ``--json`` prints the rows with the keys ``engine``, ``workers``, ``points``,
``wall_s``, ``points_per_s`` (and ``startup_s``, ``study``).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
import tempfile
from pathlib import Path

DEFAULT_STUDY = "friction-robustness"  # 200 points


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner bench study", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--study", default=DEFAULT_STUDY, help=f"study file or shipped study (default {DEFAULT_STUDY})")
    parser.add_argument("--duration", type=_positive_seconds, default=None, metavar="S",
                        help="simulated seconds a point (default: the study's own, 2 s for friction-robustness)")
    parser.add_argument("--engine", default="core", choices=("core", "graph"), help="engine (default core)")
    parser.add_argument("--workers", type=_worker_count, action="append", metavar="N",
                        help="worker counts to run, each 1-64 (default 1 and 2)")
    return parser


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text[:40]!r}")
    return value


def _worker_count(text: str) -> int:
    if not (text.isdigit() and 1 <= int(text) <= 64):
        raise argparse.ArgumentTypeError(f"must be a whole number of workers from 1 to 64, got {text[:40]!r}")
    return int(text)


def main(argv: list[str] | None = None) -> int:
    import dataclasses

    from scan_nodes.study.check import check_study
    from scan_nodes.study.distribute import run_plan
    from scan_nodes.study.errors import StudyError
    from scan_nodes.study.spec import load_study

    args = build_parser().parse_args(argv)
    try:
        study = load_study(args.study)
        if args.duration is not None:
            study = dataclasses.replace(study, duration_s=args.duration)
        plan = check_study(study, args.engine)
    except StudyError as exc:
        print(f"scanner bench study: {exc}", file=sys.stderr)
        return 2
    rows = []
    for workers in args.workers or [1, 2]:
        with tempfile.TemporaryDirectory(prefix="scanner-bench-study-") as tmp:
            outcome = run_plan(plan, Path(tmp), workers=workers, stream=io.StringIO(), fork_workers=True)
        if not outcome.complete or outcome.failed:
            print(f"scanner bench study: the run on {workers} workers did not complete ({outcome.failed} failed)", file=sys.stderr)
            return 1
        rows.append({"study": study.name, "engine": plan.engine, "workers": workers, "points": outcome.ran,
                     "wall_s": round(outcome.points_wall_s, 3), "points_per_s": round(outcome.ran / outcome.points_wall_s, 3),
                     "startup_s": round(outcome.wall_s - outcome.points_wall_s, 3)})
        if not args.json:
            print(f"  {workers} worker(s) done", file=sys.stderr)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"study {study.name} ({len(plan.points)} points, {study.duration_s:g} s simulated each), engine {plan.engine}")
    print(f"{'workers':>7} {'points':>7} {'wall_s':>8} {'points/s':>9} {'x 1 worker':>11} {'startup_s':>10}")
    for row in rows:
        speedup = row["points_per_s"] / rows[0]["points_per_s"]
        print(f"{row['workers']:>7} {row['points']:>7} {row['wall_s']:>8.2f} {row['points_per_s']:>9.2f} {speedup:>10.2f}x "
              f"{row['startup_s']:>10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
