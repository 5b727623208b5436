"""``./scanner sim``: run a scenario of the node graph in simulated time and record it.

What ``ros2 launch`` plus ``ros2 bag record`` would do on a full ROS 2 install: starts the
graph (in this process, or with ``--processes`` as separate executables in lockstep), records
every topic and ``/clock`` to an MCAP bag, prints progress and a summary, then analyses the
bag and writes its plots next to it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from scan_nodes.sim.graph import GraphError
from scan_nodes.sim.run import DEFAULT_SCENARIO, resolve_run, scenario_names


def default_bag_dir(name: str) -> Path:
    import os

    root = Path(os.environ.get("SCANNER_ROOT", "."))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return root / "bags" / f"{name}-{stamp}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner sim", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", metavar="NAME",
                        help=f"shipped scenario to run (default {DEFAULT_SCENARIO} unless --params-file is given; --list lists them)")
    parser.add_argument("--params-file", dest="params_files", action="append", default=[], metavar="FILE",
                        help="a ROS 2 parameter file layered over the scenario (repeatable, later files win, then -p)")
    parser.add_argument("-p", dest="overrides", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="set a node parameter, e.g. -p large_controller.u0_v=10 (repeatable; wins over the files)")
    parser.add_argument("--duration", type=float, metavar="S", help="simulated seconds (default: the scenario's)")
    parser.add_argument("--namespace", metavar="NS",
                        help="ROS namespace of every node and topic of the run, e.g. /sc1 (/clock stays global; default: none)")
    parser.add_argument("--dump-params", action="store_true",
                        help="print the resolved run as one parameter file (every parameter of every node) and exit")
    parser.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    parser.add_argument("--bag", metavar="DIR", help="bag directory to create (default bags/<run name>-<time>)")
    parser.add_argument("--processes", action="store_true", help="run every node as its own process (installed executables, lockstep)")
    parser.add_argument("--domain-id", type=int, metavar="N",
                        help="run visibly on ROS domain N with your ROS discovery settings, for other ROS tools or hosts "
                             "(default: hermetic; no discovery in one process, a private domain on this host with --processes)")
    parser.add_argument("--no-analysis", action="store_true", help="skip the analysis and plots at the end")
    return parser


def list_scenarios() -> None:
    """Name, duration and description of every shipped scenario (read from the files)."""
    from scan_nodes.sim.scenarios import scenario

    names = scenario_names()
    width = max(map(len, names), default=0)
    for name in names:
        sc = scenario(name)
        marker = " (default)" if name == DEFAULT_SCENARIO else ""
        print(f"{name:<{width}}  {sc.spec.duration_s:g} s  {sc.description}{marker}")


def _progress(sim_s: float, duration_s: float, rtf: float) -> None:
    print(f"\r  t = {sim_s:7.3f} / {duration_s:g} s simulated, {rtf:5.2f}x real time", end="", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        list_scenarios()
        return 0
    try:
        if args.bag and Path(args.bag).exists():
            raise GraphError(f"--bag {args.bag} exists already; give a new directory")
        run = resolve_run(args.scenario, args.params_files, args.overrides, args.duration, args.namespace)
    except GraphError as exc:
        print(f"scanner sim: {exc}", file=sys.stderr)
        return 2
    if args.dump_params:
        sys.stdout.write(run.to_yaml())
        return 0
    if args.domain_id is not None:
        from scan_nodes.sim.isolation import check_domain_id

        try:
            check_domain_id(args.domain_id, name="--domain-id")
        except ValueError as exc:
            print(f"scanner sim: {exc}", file=sys.stderr)
            return 2
    spec = run.spec
    bag = Path(args.bag) if args.bag else default_bag_dir(run.name)
    if bag.exists():
        print(f"scanner sim: --bag {bag} exists already; give a new directory", file=sys.stderr)
        return 2
    bag.parent.mkdir(parents=True, exist_ok=True)
    print(f"run {run.name}: {run.description}", file=sys.stderr)
    for mirror, lead in run.auto_leads_deg.items():
        print(f"  {mirror} mirror: automatic phase lead {lead:.4f} deg", file=sys.stderr)
    print(f"  {spec.duration_s:g} s simulated in steps of {spec.step_ns() * 1e-6:g} ms, recording to {bag}", file=sys.stderr)
    from scan_nodes.nodes.common import ParameterError
    from scan_nodes.sim.inprocess import RunFailure, failure_reason
    from scan_nodes.sim.isolation import IsolationError

    try:
        if args.processes:
            from scan_nodes.sim.multiprocess import run_in_processes

            summary = run_in_processes(spec, str(bag), progress=_progress, domain_id=args.domain_id)
        else:
            from scan_nodes.sim.inprocess import run_in_process

            summary = run_in_process(spec, str(bag), progress=_progress, domain_id=args.domain_id)
    except ParameterError as exc:
        print(f"\nscanner sim: {exc}", file=sys.stderr)
        return 2
    except IsolationError as exc:
        print(f"\nscanner sim: {exc}", file=sys.stderr)
        return 2 if args.domain_id is not None else 1
    except Exception as exc:  # RunFailure (a node failed or died, a foreign publisher), or before stepping
        import os

        if os.environ.get("SCANNER_DEBUG"):
            raise
        print(f"\nscanner sim: {failure_reason(exc)}", file=sys.stderr)
        if isinstance(exc, RunFailure) and exc.summary is not None:
            print(f"{exc.summary.describe_completed(spec.n_steps())}; {exc.summary.describe_bag()}", file=sys.stderr)
        print(f"bag so far: {bag} ('./scanner bag info {bag}' reads it)", file=sys.stderr)
        return 1
    state = "interrupted" if summary.interrupted else "done"
    print(f"{state}: {summary.simulated_s:.4f} s simulated in {summary.wall_s:.2f} s wall "
          f"({summary.real_time_factor:.2f}x real time, {summary.steps} steps)")
    print(f"bag: {bag}")
    for topic, count in summary.received.items():
        print(f"  {topic:<28} {count:>8} messages")
    if summary.interrupted:
        return 130
    if not args.no_analysis:
        try:
            from scan_nodes.analysis.report import analyze_bag, format_summary
        except ImportError:
            return 0
        result = analyze_bag(bag, plots_dir=bag / "plots")
        print(format_summary(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
