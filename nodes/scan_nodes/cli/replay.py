"""``./scanner replay BAG``: republish a recorded bag with ``/clock`` (like ``ros2 bag play``).

Messages go out as recorded (raw CDR bytes), paced by the recorded times at ``--rate`` x real
time, with ``/clock`` so that nodes with ``use_sim_time`` follow; ``--topics`` limits the
topics. Other processes on this host and ROS domain see them.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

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
    parser.add_argument("--rate", type=float, default=1.0, help="playback rate, x real time (0: as fast as possible; default 1)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    parser.add_argument("--clock-period", type=float, default=1e-3, metavar="S", help="period of /clock messages in simulated seconds (default 0.001)")
    return parser


def argument_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the numeric arguments, naming the allowed range; None if nothing."""
    low, high = RATE_RANGE
    if not (args.rate == 0 or low <= args.rate <= high):
        return f"--rate must be 0 (as fast as possible) or {low:g}..{high:g} x real time, got {args.rate:g}"
    low, high = CLOCK_PERIOD_RANGE_S
    if not low <= args.clock_period <= high:  # also false for nan and inf
        return f"--clock-period must be {low:g}..{high:g} s, got {args.clock_period:g}"
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if problem := argument_problem(args):
        print(f"scanner replay: {problem}", file=sys.stderr)
        return 2
    if not Path(args.bag).exists():
        print(f"scanner replay: no bag at {args.bag}", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from scan_nodes.bag.errors import BagError
    from scan_nodes.sim.replay import BagPlayer, replay_realtime

    stop = {"flag": False}

    def on_signal(signum, frame) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    player = None
    try:
        try:
            player = BagPlayer(args.bag, args.topics)
        except (BagError, ValueError) as exc:
            print(f"scanner replay: {exc}", file=sys.stderr)
            return 2
        span = replay_realtime(player, rate=args.rate, clock_period_s=args.clock_period, should_stop=lambda: stop["flag"])
        total = sum(player.published.values())
        print(f"replayed {total} messages over {span:.3f} s of recorded time" + (" (interrupted)" if stop["flag"] else ""))
        for topic, n in player.published.items():
            print(f"  {topic:<28} {n:>8}")
        return 130 if stop["flag"] else 0
    finally:
        if player is not None:
            player.close()
            player.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
