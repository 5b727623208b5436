"""``./scanner replay BAG``: republish a recorded bag with ``/clock`` (like ``ros2 bag play``).

Messages go out as recorded (raw CDR bytes), paced by the recorded times at ``--rate`` x real
time, with ``/clock`` so that nodes with ``use_sim_time`` follow; ``--topics`` limits the
topics. Other processes on this host and ROS domain see them.

``./scanner replay BAG --into NODE [--into NODE ...] [-p NODE.param=value ...] [--bag OUT]``
instead replays the bag into nodes of the graph, in this process, under the lockstep engine
(:mod:`scan_nodes.sim.replay_into`): each named node gets exactly its recorded inputs at the
recorded ``/clock`` instants, and its outputs are compared with the recorded ones. Exit 0: all
equal; 1: they differ; 2: bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from scan_nodes.bag.live import FoxgloveServer

# Bounds of the arguments. /clock ticks finer than a tenth of the graph's 0.1 ms step add
# nothing but time (1e-12 s meant a tick per nanosecond: a replay that never ended); coarser
# than 1 s, nodes on simulated time would see it jump by whole scan periods.
CLOCK_PERIOD_RANGE_S = (1e-5, 1.0)
# Playback rates other than 0 (as fast as possible): 1/100 .. 1000 x real time, so that a
# replay of a bag of a few seconds ends within minutes.
RATE_RANGE = (0.01, 1000.0)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("bag", help="bag directory (metadata.yaml + .mcap)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback rate, x real time: 0 (as fast as possible) or 0.01..1000 (default 1)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    parser.add_argument("--clock-period", type=float, default=1e-3, metavar="S", help="period of /clock messages in simulated seconds, 1e-05..1 (default 0.001)")
    parser.add_argument("--foxglove", metavar="[HOST:]PORT",
                        help="also serve the bag over the Foxglove WebSocket protocol (default host 127.0.0.1; port 0: any free "
                             "one, printed); the replay starts when a client subscribes; /clock is served as recorded")
    _add_into_arguments(parser)
    return parser


# --- replay into nodes (--into) ---------------------------------------------------------------
def _add_into_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "replay into nodes",
        "run the named graph nodes in this process, in lockstep, fed exactly the recorded messages at the "
        "recorded /clock instants, and compare their outputs with the recorded ones (exit 0 equal, 1 different)",
    )
    group.add_argument("--into", action="append", default=[], metavar="NODE",
                       help="a node to replay into, e.g. large_controller (repeatable)")
    group.add_argument("-p", dest="overrides", action="append", default=[], metavar="NODE.PARAM=VALUE",
                       help="change a parameter of a replayed node, e.g. -p large_controller.u0_v=10 (repeatable)")
    group.add_argument("--bag", dest="out_bag", metavar="OUT", help="record the replay to this new bag directory (default: a temporary one)")
    group.add_argument("--scenario", metavar="NAME",
                       help="the scenario (or parameter file) the bag was recorded from, for a bag that does not store its run (default: the run stored in the bag)")


def _into_only_options(args: argparse.Namespace, parser: argparse.ArgumentParser) -> list[str]:
    """Options given that belong to the other mode."""
    if args.into:
        plain = {"--rate": args.rate != parser.get_default("rate"), "--topics": args.topics is not None,
                 "--clock-period": args.clock_period != parser.get_default("clock_period"),
                 "--foxglove": args.foxglove is not None}
    else:
        plain = {"-p": bool(args.overrides), "--bag": args.out_bag is not None, "--scenario": args.scenario is not None}
    return [name for name, given in plain.items() if given]


def _recorded_run(bag: Path, scenario_name: str | None):
    """The GraphSpec the bag was recorded from: the run stored in the bag, or ``--scenario``'s."""
    from scan_nodes.sim.graph import GraphError
    from scan_nodes.sim.run import recorded_run, resolve_run

    if scenario_name is not None:
        return resolve_run(scenario_name).spec
    try:
        return recorded_run(bag).spec
    except GraphError as exc:
        raise GraphError(f"{exc}; give --scenario NAME or FILE to say what it was recorded from") from None


def incomplete_note(bag: str | Path) -> str | None:
    """What is missing from an incomplete bag (recorder killed, file cut), or None for a complete one.

    Readers say so: replay then reads what ``bag repair`` would recover, and says how much that is.
    """
    from scan_nodes.bag.errors import BagError
    from scan_nodes.bag.layout import inspect_layout

    try:
        layout = inspect_layout(bag)
    except BagError:
        return None  # not a bag at all: the reader says why
    if not layout.needs_repair:
        return None
    return f"bag {bag} is incomplete ({'; '.join(layout.problems())}): reading what './scanner bag repair' recovers"


def _replay_into_main(args: argparse.Namespace) -> int:
    from scan_nodes.bag.errors import BagError
    from scan_nodes.nodes.common import ParameterError
    from scan_nodes.sim.graph import GraphError, parse_override
    from scan_nodes.sim.replay_into import format_comparison, replay_into

    if not Path(args.bag).exists():
        print(f"scanner replay: no bag at {args.bag}", file=sys.stderr)
        return 2
    note = incomplete_note(args.bag)
    if note:  # said first: what follows (even a refusal) is about that bag
        print(f"scanner replay: {note}", file=sys.stderr)
    try:
        spec = _recorded_run(Path(args.bag), args.scenario)
        params = {}
        for text in args.overrides:
            node, param, value = parse_override(text)
            params[f"{node}.{param}"] = value
        comparison = replay_into(args.bag, args.into, spec, args.out_bag, params=params)
    except (BagError, GraphError, ParameterError) as exc:
        print(f"scanner replay: {exc}", file=sys.stderr)
        return 2
    print(format_comparison(comparison))
    if note:
        print(f"(compared against an incomplete bag: {note.split(': reading', 1)[0].removeprefix('bag ')})")
    return 0 if comparison.identical else 1
# --- end of replay into nodes -----------------------------------------------------------------


def argument_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the numeric arguments, naming the allowed range; None if nothing."""
    low, high = RATE_RANGE
    if not (args.rate == 0 or low <= args.rate <= high):
        return f"--rate must be 0 (as fast as possible) or {low:g}..{high:g} x real time, got {args.rate:g}"
    low, high = CLOCK_PERIOD_RANGE_S
    if not low <= args.clock_period <= high:  # also false for nan and inf
        return f"--clock-period must be {low:g}..{high:g} s, got {args.clock_period:g}"
    return None


def _address_problem(address: str | None) -> str | None:
    """What is wrong with ``--foxglove ADDRESS``; None if nothing (or not given)."""
    if address is None:
        return None
    from scan_nodes.bag.live import parse_address

    try:
        parse_address(address)
    except ValueError as exc:
        return str(exc)
    return None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    wrong_mode = _into_only_options(args, parser)
    if wrong_mode:
        mode = "not with --into (they belong to the plain replay)" if args.into else "only with --into"
        print(f"scanner replay: {', '.join(wrong_mode)}: {mode}", file=sys.stderr)
        return 2
    if args.into:
        return _replay_into_main(args)
    if problem := argument_problem(args) or _address_problem(args.foxglove):
        print(f"scanner replay: {problem}", file=sys.stderr)
        return 2
    if not Path(args.bag).exists():
        print(f"scanner replay: no bag at {args.bag}", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from scan_nodes.bag.errors import BagError
    from scan_nodes.sim.replay import BagPlayer, replay_realtime
    from scan_nodes.sim.signals import stop_on_signals

    with stop_on_signals() as stop:
        server: FoxgloveServer | None = None
        if args.foxglove is not None:
            from scan_nodes.bag.live import FoxgloveServer, parse_address

            try:
                server = FoxgloveServer(*parse_address(args.foxglove), wait_for_subscriber=True)
            except BagError as exc:
                print(f"scanner replay: --foxglove {args.foxglove}: {exc}", file=sys.stderr)
                return 2
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        player = None
        try:
            note = incomplete_note(args.bag)
            try:
                player = BagPlayer(args.bag, args.topics, serve_clock=server is not None)
            except (BagError, ValueError) as exc:
                print(f"scanner replay: {exc}", file=sys.stderr)
                return 2
            if note:
                print(f"scanner replay: {note}", file=sys.stderr)
            if server is not None:
                server.open(player.schemas)
                player.sink = server
                print(f"serving {args.bag} at {server.url} (Foxglove: Open connection -> Foxglove WebSocket); "
                      "the replay starts when a client subscribes", file=sys.stderr, flush=True)
                if not server.wait_for_subscriber(should_stop=lambda: stop.requested):
                    return stop.exit_code or 130
            span = replay_realtime(player, rate=args.rate, clock_period_s=args.clock_period, should_stop=lambda: stop.requested)
            total = sum(player.published.values())
            print(f"replayed {total} messages over {span:.3f} s of recorded time" + (" (interrupted)" if stop.requested else "")
                  + (" from an incomplete bag (what a repair recovers)" if note else ""))
            for topic, n in player.published.items():
                print(f"  {topic:<28} {n:>8}")
            return stop.exit_code
        finally:
            if server is not None:
                server.close()
            if player is not None:
                player.close()
                player.destroy_node()
            rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
