"""``./scanner study STUDY``: a parameter grid and/or Monte Carlo over the graph, run on Dask.

STUDY is a study file (YAML) or the name of a shipped one (``--list``). The whole file is
checked before any point runs; each finished point is written at once to
``DIR/results.parquet``; ``DIR/summary.md`` and ``DIR/plots/`` summarise the table. Points run on
a local Dask cluster (one worker process per core) or, with ``--scheduler``, on an existing
cluster whose workers were started with ``./scanner dask worker ADDRESS``.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def default_out_dir(name: str) -> Path:
    root = Path(os.environ.get("SCANNER_ROOT", "."))
    return root / "out" / "studies" / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner study", description=__doc__.split("\n\n")[0])
    parser.add_argument("study", nargs="?", help="study file (YAML) or the name of a shipped study")
    parser.add_argument("--list", action="store_true", help="list the shipped studies and exit")
    parser.add_argument("--out", metavar="DIR", help="results directory (default out/studies/<study>-<time>)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, e.g. tcp://HOST:8786")
    parser.add_argument("--workers", type=int, metavar="N", help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--engine", default="core", help="core (the pure closed loop, default) or graph (the node graph, bags kept)")
    parser.add_argument("--resume", action="store_true", help="continue the study in --out DIR: run only the points not in its table")
    parser.add_argument("--yes", action="store_true", help="run a study larger than the point limit")
    parser.add_argument("--worker-timeout", type=float, metavar="S", default=None,
                        help="stop the study (exit 1, --resume continues) when the cluster has had no worker for S "
                             "seconds, or its scheduler has not answered for S seconds (default 30)")
    parser.add_argument("--write-every", type=float, metavar="S", default=None,
                        help="rewrite the results table at most every S seconds while points arrive (default 1; "
                             "0: after every batch of finished points). Every stop writes it at once; only a "
                             "client killed outright loses what came since the last write (--resume runs it again)")
    return parser


def _list() -> int:
    from scan_nodes.study.errors import StudyError
    from scan_nodes.study.spec import load_study, shipped_studies

    try:
        shipped = shipped_studies()
        studies = [load_study(str(path)) for path in shipped.values()]
    except StudyError as exc:
        print(f"scanner study: {exc}", file=sys.stderr)
        return 2
    width = max((len(s.name) for s in studies), default=0)
    for s in studies:
        print(f"{s.name:<{width}}  {s.n_points:>5} points  {s.description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        return _list()
    from scan_nodes.study.check import ENGINES, check_study
    from scan_nodes.study.errors import StudyError
    from scan_nodes.study.spec import load_study

    def fail(message: str, code: int = 2) -> int:
        print(f"scanner study: {message}", file=sys.stderr)
        return code

    if not args.study:
        return fail("give a STUDY (a study file or a shipped study's name; --list lists them)")
    if args.engine not in ENGINES:
        return fail(f"--engine must be one of {', '.join(ENGINES)}, got {args.engine!r}")
    if args.workers is not None and args.scheduler:
        return fail("--workers sizes the local cluster; with --scheduler the cluster has the workers you started")
    if args.workers is not None and args.workers < 1:
        return fail(f"--workers must be >= 1, got {args.workers}")
    if args.scheduler is not None and "://" not in args.scheduler:
        return fail(f"--scheduler takes an address like tcp://HOST:8786, got {args.scheduler!r}")
    if args.resume and not args.out:
        return fail("--resume needs --out DIR, the directory of the study to continue")
    from scan_nodes.study.distribute import DEFAULT_WORKER_TIMEOUT_S, hold_study_dir

    worker_timeout_s = DEFAULT_WORKER_TIMEOUT_S if args.worker_timeout is None else args.worker_timeout
    if not worker_timeout_s > 0:
        return fail(f"--worker-timeout must be > 0 s, got {worker_timeout_s:g}")
    if args.write_every is not None and not 0 <= args.write_every <= 3600:  # also false for nan
        return fail(f"--write-every must be 0..3600 s, got {args.write_every:g}")
    try:
        study = load_study(args.study)
        plan = check_study(study, args.engine, allow_large=args.yes)
    except StudyError as exc:
        return fail(str(exc))
    out = Path(args.out) if args.out else default_out_dir(study.name)
    from scan_nodes.sim.signals import stop_on_signals

    # The directory is this study's until it ends: a second study on it is refused here, before
    # it reads or writes anything there.
    try:
        with stop_on_signals() as stop, hold_study_dir(out):
            return _run(args, study, plan, out, worker_timeout_s, stop, fail)
    except StudyError as exc:
        return fail(str(exc))


def _run(args: argparse.Namespace, study: Any, plan: Any, out: Path, worker_timeout_s: float, stop: Any,
         fail: Callable[..., int]) -> int:
    """The study in ``out`` (held), from its header line to its last line; the exit status."""
    from scan_nodes.study.distribute import TABLE_WRITE_EVERY_S, results_table, run_plan
    from scan_nodes.study.errors import StudyError
    from scan_nodes.study.summary import write_summary
    from scan_nodes.study.workerlog import WORKER_LOG_NAME

    if not args.resume and (out / "results.parquet").exists():
        return fail(f"{out / 'results.parquet'} exists: --resume continues that study, or give another --out")

    def recorded_rows() -> list[dict]:
        return results_table(plan, out, resume=True).rows() if (out / "results.parquet").exists() else []

    before = len(recorded_rows()) if args.resume else 0  # a table that cannot be read: one line, before the header
    where = args.scheduler or ("a local cluster of " + (f"{args.workers} workers" if args.workers else "one worker per core"))
    # The local cluster's workers write their output (distributed's log lines, warnings) there,
    # not between the study's lines.
    worker_log = None if args.scheduler else out / WORKER_LOG_NAME
    logged = _size(worker_log)
    print(f"study {study.name}: {len(plan.points)} points, engine {plan.engine}, on {where}; results in {out}"
          + (f" (workers' log: {worker_log})" if worker_log else ""), file=sys.stderr, flush=True)
    try:
        outcome = run_plan(plan, out, scheduler=args.scheduler, workers=args.workers, resume=args.resume, fork_workers=True,
                           worker_timeout_s=worker_timeout_s,
                           write_every_s=TABLE_WRITE_EVERY_S if args.write_every is None else args.write_every)
    except StudyError as exc:
        # Before any point ran (no scheduler there, workers without the project): a set-up error.
        return fail(str(exc), 2 if len(recorded_rows()) == before else 1)
    rows = recorded_rows()
    summary = write_summary(plan, rows, out, wall_s=outcome.wall_s if outcome.ran else None) if rows else None
    again = f"./scanner study {shlex.quote(args.study)} --out {shlex.quote(str(out))} --resume" + (
        f" --engine {plan.engine}" if plan.engine != "core" else "")
    failed = sum(1 for r in rows if r.get("status") != "ok")
    recorded = f"{len(rows)} of {len(plan.points)} points recorded ({failed} failed) in {out / 'results.parquet'}"
    if outcome.interrupted or (stop.requested and not outcome.complete):
        print(f"interrupted: {recorded}; continue with: {again}", file=sys.stderr)
        return stop.exit_code or 130
    if outcome.lost:
        wrote = f" (the workers wrote to {worker_log})" if worker_log and _size(worker_log) > logged else ""
        print(f"stopped: {outcome.lost}{wrote}; {recorded}; continue with: {again}", file=sys.stderr)
        return 1
    took = f" in {outcome.wall_s:.1f} s" if outcome.ran else " (nothing left to run)"
    wrote = f"; the workers wrote to {worker_log}" if worker_log and _size(worker_log) > logged else ""
    print(f"done: {recorded}{took}" + (f"; summary {summary}" if summary else "") + wrote)
    return 0


def _size(path: Path | None) -> int:
    """The size of ``path`` in bytes (0 when there is none)."""
    try:
        return path.stat().st_size if path is not None else 0
    except OSError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
