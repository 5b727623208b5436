"""``./scanner sim``: run a scenario of the node graph in simulated time and record it.

What ``ros2 launch`` plus ``ros2 bag record`` would do on a full ROS 2 install: starts the
graph (in this process, or with ``--processes`` as separate executables in lockstep), records
every topic and ``/clock`` to an MCAP bag, prints progress and a summary, then analyses the
bag and writes its plots next to it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from scan_nodes.core.params import shorten
from scan_nodes.sim.graph import GraphError
from scan_nodes.sim.run import DEFAULT_SCENARIO, resolve_run, scenario_names

if TYPE_CHECKING:
    from scan_nodes.bag.live import FoxgloveServer
    from scan_nodes.sim.graph import GraphSpec
    from scan_nodes.sim.inprocess import RunSummary
    from scan_nodes.sim.run import RunDescription

# Paced runs: 1/100 .. 1000 x real time (as ./scanner replay --rate).
RATE_RANGE = (0.01, 1000.0)


def live_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with --foxglove / --rate, naming the option and what it allows; None if nothing."""
    if args.rate is not None:
        low, high = RATE_RANGE
        if not low <= args.rate <= high:  # also false for nan
            return f"--rate must be {low:g}..{high:g} x real time, got {args.rate:g}"
    if args.processes:
        given = [name for name, value in (("--foxglove", args.foxglove), ("--rate", args.rate)) if value is not None]
        if given:
            return f"{' and '.join(given)}: only for a run in one process, not with --processes (there the recorder is a process of its own)"
    if args.foxglove is not None:
        from scan_nodes.bag.live import parse_address

        try:
            parse_address(args.foxglove)
        except ValueError as exc:
            return str(exc)
    return None


def default_bag_dir(name: str) -> Path:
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
    parser.add_argument("--processes", action="store_true", help="run every node as its own process, in lockstep (forked from a launcher that has imported the nodes)")
    parser.add_argument("--domain-id", type=int, metavar="N",
                        help="run visibly on ROS domain N with your ROS discovery settings, for other ROS tools or hosts "
                             "(default: hermetic; no discovery in one process, a private domain on this host with --processes)")
    parser.add_argument("--no-analysis", action="store_true", help="skip the analysis and plots at the end")
    parser.add_argument("--foxglove", metavar="[HOST:]PORT",
                        help="serve the run live over the Foxglove WebSocket protocol (default host 127.0.0.1; port 0: "
                             "any free one, printed); every recorded topic, the bytes the bag records; not with --processes")
    parser.add_argument("--rate", type=float, metavar="R",
                        help=f"pace simulated time at R x real time, {RATE_RANGE[0]:g}..{RATE_RANGE[1]:g} (e.g. 0.1 to watch it "
                             "with --foxglove; default: as fast as it can); not with --processes")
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


def _bag_problem(bag: Path) -> str | None:
    """Why ``bag`` cannot be created as a new directory, or None."""
    if bag.exists() or bag.is_symlink():
        return f"--bag {bag} exists already; give a new directory"
    for parent in bag.parents:
        if parent.exists():
            if not parent.is_dir():
                return f"--bag {bag}: {parent} is a file, not a directory; give a directory path"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"--bag {bag}: cannot create it in {parent} (not writable)"
            return None
    return None


def _domain_problem(domain_id: int) -> str | None:
    """Why ``--domain-id`` cannot be used by this run, or None (checked before anything is printed)."""
    from scan_nodes.sim.errors import SimError
    from scan_nodes.sim.isolation import DomainReservation, check_domain_id

    try:
        check_domain_id(domain_id, name="--domain-id")
        probe = DomainReservation(domain_id)
        probe.acquire()
    except SimError as exc:
        return str(exc)
    # Kept as found (a ghost of a killed run still cools); the engine takes it again at once.
    probe.release(clean=False)
    return None


def _bag_contents(bag: Path) -> str:
    """What the bag holds per topic, as './scanner bag info' reads it (after a failed run)."""
    from scan_nodes.bag.errors import BagError
    from scan_nodes.bag.info import bag_info

    try:
        info = bag_info(bag)
    except (BagError, OSError) as exc:
        return f"bag {bag} cannot be read: {' '.join(str(exc).split())}"
    counts = ", ".join(f"{t['name']} {t['count']}" for t in info["topics"]) or "no messages"
    state = "" if info["intact"] else " (incomplete: 'bag info' reads what a repair recovers)"
    return f"bag {bag} holds {counts}{state}"


def _usage_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the live view or domain asked for (checked before a bag is made)."""
    if problem := live_problem(args):
        return problem
    if args.domain_id is not None:
        return _domain_problem(args.domain_id)
    return None


def _announce(run: RunDescription, bag: Path, server: FoxgloveServer | None) -> None:
    """Say on stderr what is about to run, and where it records."""
    spec = run.spec
    print(f"run {shorten(run.name)}: {shorten(run.description)}", file=sys.stderr)
    if server is not None:
        print(f"  live view: {server.url} (Foxglove: Open connection -> Foxglove WebSocket; "
              "layout docs/foxglove/scanner-layout.json)", file=sys.stderr, flush=True)
    for mirror, lead in run.auto_leads_deg.items():
        print(f"  {mirror} mirror: automatic phase lead {lead:.4f} deg", file=sys.stderr)
    print(f"  {spec.duration_s:g} s simulated in steps of {spec.step_ns() * 1e-6:g} ms, recording to {bag}", file=sys.stderr)


def _simulate(args: argparse.Namespace, spec: GraphSpec, bag: Path, server: FoxgloveServer | None) -> RunSummary | int:
    """Run ``spec`` recording to ``bag``: its summary, or the exit code of a failure (said on stderr)."""
    from scan_nodes.bag.errors import BagError
    from scan_nodes.nodes.common import ParameterError
    from scan_nodes.sim.errors import SimError
    from scan_nodes.sim.inprocess import RunFailure, failure_reason
    from scan_nodes.sim.isolation import IsolationError

    try:
        if args.processes:
            from scan_nodes.sim.multiprocess import run_in_processes

            return run_in_processes(spec, str(bag), progress=_progress, domain_id=args.domain_id)
        from scan_nodes.sim.inprocess import run_in_process

        return run_in_process(spec, str(bag), progress=_progress, domain_id=args.domain_id, sink=server,
                              rate=args.rate)
    except ParameterError as exc:
        print(f"\nscanner sim: {exc}", file=sys.stderr)
        return 2
    except IsolationError as exc:
        print(f"\nscanner sim: {exc}", file=sys.stderr)
        return 2 if args.domain_id is not None else 1
    except (SimError, BagError, OSError) as exc:  # RunFailure (a node failed or died, a foreign publisher), or before stepping
        if os.environ.get("SCANNER_DEBUG"):
            raise
        print(f"\nscanner sim: {failure_reason(exc)}", file=sys.stderr)
        if isinstance(exc, RunFailure) and exc.summary is not None:
            # Counted from the bag as 'bag info' reads it (RunFailure does that).
            contents = exc.summary.describe_bag() if bag.exists() else "no bag was written"
            print(f"{exc.summary.describe_completed(spec.n_steps())}; {contents}", file=sys.stderr)
        elif bag.exists():
            print(_bag_contents(bag), file=sys.stderr)
        if bag.exists():
            print(f"bag so far: {bag} ('./scanner bag info {bag}' reads it)", file=sys.stderr)
        return 1
    finally:
        if server is not None:
            server.close()  # the recorder closed it with its bag; not if the run failed before


def _print_summary(summary: RunSummary, bag: Path) -> None:
    state = "interrupted" if summary.interrupted else "done"
    print(f"{state}: {summary.simulated_s:.4f} s simulated in {summary.wall_s:.2f} s wall "
          f"({summary.real_time_factor:.2f}x real time, {summary.steps} steps)")
    print(f"bag: {bag}")
    for topic, count in summary.received.items():
        print(f"  {topic:<28} {count:>8} messages")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.list:
        list_scenarios()
        return 0
    try:
        problem = _bag_problem(Path(args.bag)) if args.bag else None
        if problem:
            raise GraphError(problem)
        run = resolve_run(args.scenario, args.params_files, args.overrides, args.duration, args.namespace)
    except GraphError as exc:
        print(f"scanner sim: {exc}", file=sys.stderr)
        return 2
    if args.dump_params:
        sys.stdout.write(run.to_yaml())
        return 0
    if problem := _usage_problem(args):
        print(f"scanner sim: {problem}", file=sys.stderr)
        return 2
    bag = Path(args.bag) if args.bag else default_bag_dir(run.name)
    problem = _bag_problem(bag)
    if problem:
        print(f"scanner sim: {problem}", file=sys.stderr)
        return 2
    server = None
    if args.foxglove is not None:
        from scan_nodes.bag.errors import BagError
        from scan_nodes.bag.live import FoxgloveServer, parse_address

        try:
            server = FoxgloveServer(*parse_address(args.foxglove))
        except BagError as exc:
            print(f"scanner sim: --foxglove {args.foxglove}: {exc}", file=sys.stderr)
            return 2
    bag.parent.mkdir(parents=True, exist_ok=True)
    _announce(run, bag, server)
    from scan_nodes.sim.signals import stop_on_signals

    with stop_on_signals() as stop:
        summary = _simulate(args, run.spec, bag, server)
        if isinstance(summary, int):
            return summary
        _print_summary(summary, bag)
        if summary.interrupted or stop.requested:
            return stop.exit_code or 130
        if not args.no_analysis:
            from scan_nodes.analysis.report import analyze_bag, format_summary

            result = analyze_bag(bag, plots_dir=bag / "plots")
            print(format_summary(result))
    return stop.exit_code

if __name__ == "__main__":
    sys.exit(main())
