"""``./scanner bench profile``: where the time of one step of the in-process graph goes, per part.

Runs a scenario's graph in one process, recording to a temporary bag, for ``--steps`` steps
under cProfile, and sorts every function's own time (``tottime``) into the parts of a step:
rclpy's publish and take (the floor's calls), rclpy's Python wrappers, the engine's visits and
bookkeeping, the message delivery, timers (rcl readiness, calls, next-call times), clocks (ROS
time overrides, reading the clock), each node's callbacks with the core they call, the CDR
codecs, the recorder's writing. Built-in functions (``struct.pack``, ``dict.get``, ...) count
for the part of the function that called them. Times are CPU times of the process (all its
threads, DDS's too; ``time.process_time``), so that a busy machine's waits for a core do not
count. cProfile costs about a microsecond per Python call, so Python-heavy parts look heavier
than they are: the shares, not the absolute figures, say where to look; the CPU time per step
without the profiler is printed beside them.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from scan_nodes.sim.scenarios import scenario

# (substring of the file name, function name or "*") -> part; the first match wins. "~" is
# cProfile's file name of built-in functions, matched on a substring of their name.
PARTS: tuple[tuple[str, str, str], ...] = (
    ("~", "publish_raw", "rclpy publish (C)"),
    ("~", "_rclpy_pybind11.publish", "rclpy publish (C)"),
    ("~", "take_message", "rclpy take (C)"),
    ("~", "is_timer_ready", "timers"),
    ("~", "call_timer", "timers"),
    ("~", "time_until_next_call", "timers"),
    ("~", "set_ros_time_override", "clocks"),
    ("~", "get_now", "clocks"),
    ("rclpy/publisher.py", "*", "rclpy publish (Python)"),
    ("rclpy/", "*", "rclpy other Python"),
    ("sim/rclpy_internals.py", "publish", "engine: publication counting"),
    ("sim/rclpy_internals.py", "*", "delivery"),
    ("sim/engine.py", "_deliver", "delivery"),
    ("sim/engine.py", "counted", "engine: publication counting"),
    ("sim/engine.py", "*", "engine: visits and bookkeeping"),
    ("nodes/fastcdr.py", "*", "CDR codecs"),
    ("<fastcdr ", "*", "CDR codecs"),  # the codecs' generated encoders and decoders
    ("nodes/plant.py", "*", "plant nodes"),
    ("core/stickslip.py", "*", "plant nodes"),
    ("core/_stickslip_kernel.py", "*", "plant nodes"),
    ("nodes/controller.py", "*", "controller nodes"),
    ("core/controller.py", "*", "controller nodes"),
    ("core/_controller_kernel.py", "*", "controller nodes"),
    ("core/timeoptimal.py", "*", "controller nodes"),
    ("core/_timeoptimal_kernel.py", "*", "controller nodes"),
    ("nodes/common.py", "now_ns", "clocks"),
    ("nodes/common.py", "due", "controller nodes"),
    ("nodes/scan_geometry.py", "*", "scan_geometry node"),
    ("core/geometry.py", "*", "scan_geometry node"),
    ("nodes/demand_generator.py", "*", "demand_generator node"),
    ("core/demand.py", "*", "demand_generator node"),
    ("nodes/recorder.py", "*", "recorder: callback"),
    ("bag/", "*", "recorder: bag writing"),
    ("rosbags/", "*", "recorder: bag writing"),
    ("cli/bench_profile.py", "*", "the bench's loop"),
)
UNSORTED = "other"


def _part(func: tuple[str, int, str]) -> str | None:
    filename, _line, name = func
    for where, function, part in PARTS:
        if where == "~":
            if filename == "~" and function in name:
                return part
        elif where in filename and (function == "*" or function == name):
            return part
    return None


def parts_of(stats: pstats.Stats) -> dict[str, float]:
    """Seconds of own time per part; built-ins and unknown functions go to their callers' parts."""
    raw = stats.stats  # type: ignore[attr-defined]  # pstats' documented-by-use table
    out: dict[str, float] = defaultdict(float)
    for func, (_cc, _nc, tt, _ct, callers) in raw.items():
        part = _part(func)
        if part is not None:
            out[part] += tt
            continue
        # A built-in (or a module no part names): its time goes to its callers' parts, in
        # proportion to the time it spent for each.
        total = sum(c[2] for c in callers.values()) or 0.0
        if not callers or total <= 0.0:
            out[UNSORTED] += tt
            continue
        for caller, c in callers.items():
            out[_part(caller) or UNSORTED] += tt * c[2] / total
    return dict(out)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner bench profile", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="section7.2", help="scenario to profile (default section7.2)")
    parser.add_argument("--steps", type=int, default=3000, metavar="N", help="steps profiled (default 3000)")
    parser.add_argument("--top", type=int, default=0, metavar="N", help="also print the N functions with most own time")
    return parser


def _run(spec, bag: str, steps: int, profile: cProfile.Profile | None) -> float:
    from scan_nodes.sim.inprocess import graph_in_process

    step_ns = spec.step_ns()
    with graph_in_process(spec, bag_path=bag) as (executor, _nodes):
        executor.step(0)  # the first step (every timer fires) outside the measurement
        start = time.process_time()
        if profile is not None:
            profile.enable()
        for k in range(1, steps + 1):
            executor.step(k * step_ns)
        if profile is not None:
            profile.disable()
        return time.process_time() - start


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.steps < 1:
        print(f"scanner bench profile: --steps must be an integer >= 1, got {args.steps}", file=sys.stderr)
        return 2
    spec = scenario(args.scenario).spec
    spec = spec.with_overrides({}, (args.steps + 1) * spec.step_ns() * 1e-9)
    profile = cProfile.Profile(time.process_time)
    with tempfile.TemporaryDirectory(prefix="scanner-profile-") as tmp:
        plain = _run(spec, str(Path(tmp) / "plain"), args.steps, None)
        profiled = _run(spec, str(Path(tmp) / "profiled"), args.steps, profile)
    stats = pstats.Stats(profile)
    parts = parts_of(stats)
    total = sum(parts.values())
    print(f"{args.scenario}: {args.steps} steps, {plain / args.steps * 1e6:.1f} us/step CPU without the profiler, "
          f"{profiled / args.steps * 1e6:.1f} us/step under cProfile")
    print(f"{'part':<32} {'us/step':>8} {'share':>7}")
    for part, seconds in sorted(parts.items(), key=lambda item: -item[1]):
        print(f"{part:<32} {seconds / args.steps * 1e6:>8.1f} {seconds / total:>6.1%}")
    if args.top:
        stats.sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
