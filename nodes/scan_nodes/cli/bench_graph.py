"""``./scanner bench graph``: real-time factors of the node graph, project engine vs stock, and the core loop.

For each scenario (``section7.2``: 0.1 ms steps; ``section6``: 1 ms steps) it runs, with full
recording to a temporary bag:

- the project's lockstep engine in one process (``engine=project, processes=false``);
- the same nodes on rclpy's stock ``SingleThreadedExecutor`` driven by ``/clock``
  (``engine=stock``), over a shorter stretch because it is slow;
- the project's lockstep over separate processes (``processes=true``), unless ``--no-processes``;
- the pure core closed loop that the graph equals value for value
  (:func:`scan_nodes.core.closedloop.simulate`, ``engine=core``), without ROS and without a bag:
  after a short warm-up run, the median of ``--core-repeats`` runs;
- the ROS floor of the scenario's graph (``engine=floor``, :mod:`scan_nodes.sim.floor`): the
  publishes and raw takes that the graph makes, counted by the engine over ``--floor-steps``
  steps of the graph, replayed with the same QoS and message sizes and nothing else. The
  in-process project run and the floor are then timed side by side, in alternating slices of
  ``--floor-slice`` steps (the same load for both on a busy machine); without the floor
  engine the in-process row is a plain :func:`~scan_nodes.sim.inprocess.run_in_process`;
- the start-up: the time from starting ``./scanner sim`` (a new process, as a user does) to its
  first step, read from the progress line that the run prints at its first step (``startup_s``
  of the in-process row), unless ``--no-startup``.

It prints a table with each figure's ratio to the stock one and each time per step over the
floor's (``x floor``); ``--json`` prints a list of rows with the keys ``scenario``, ``engine``,
``processes``, ``real_time_factor``, ``wall_s``, ``steps_per_s`` (engine steps per wall-clock
second), ``us_per_step`` (wall-clock microseconds per step), ``x_floor`` (``us_per_step`` over
the floor's, null without a floor row) and ``cpu_s`` (this process's CPU seconds, all its
threads, for the core loop and for the in-process graph and floor timed side by side: beside
``wall_s`` it shows what a busy machine took away, and ``x_floor_cpu`` is the ratio of the CPU
times; null for the other graph runs, whose work spreads over processes); the floor rows add
``publishes_per_step`` and ``takes_per_step``, the in-process project rows ``startup_s`` and
``startup_cpu_s`` (the CPU seconds the command used by its first step).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from scan_nodes.sim.scenarios import scenario

SCENARIOS = ("section7.2", "section6")
ENGINES = ("project", "stock", "core", "floor")
WARM_UP_S = 0.01  # a short core run first: numba's cache is loaded before the timed runs


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="./scanner bench graph", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--duration", type=float, default=1.0, metavar="S", help="simulated seconds per project run (default 1)")
    parser.add_argument("--stock-steps", type=int, default=400, metavar="N", help="steps of each stock run (default 400)")
    parser.add_argument("--process-duration", type=float, default=0.2, metavar="S", help="simulated seconds per multi-process run (default 0.2)")
    parser.add_argument("--core-duration", type=float, default=2.0, metavar="S", help="simulated seconds per core run (default 2)")
    parser.add_argument("--core-repeats", type=int, default=3, metavar="N", help="core runs, the median is shown (default 3)")
    parser.add_argument("--floor-steps", type=int, default=2000, metavar="N", help="steps of the graph counted for the floor, and of the floor (default 2000)")
    parser.add_argument("--floor-slice", type=int, default=250, metavar="N",
                        help="steps of the graph, then of the floor, in each slice of the side-by-side run (default 250)")
    parser.add_argument("--no-processes", action="store_true", help="skip the multi-process runs")
    parser.add_argument("--no-startup", action="store_true", help="skip the start-up measurement")
    parser.add_argument("--scenario", action="append", choices=SCENARIOS, help="only this scenario (repeatable)")
    parser.add_argument("--engine", action="append", choices=ENGINES, help="only this engine (repeatable)")
    return parser


def _row(
    name: str, engine: str, processes: bool, steps: int, simulated_s: float, wall_s: float, cpu_s: float | None = None
) -> dict[str, object]:
    return {
        "scenario": name,
        "engine": engine,
        "processes": processes,
        "real_time_factor": simulated_s / wall_s if wall_s > 0 else float("inf"),
        "wall_s": wall_s,
        "steps_per_s": steps / wall_s if wall_s > 0 else float("inf"),
        "us_per_step": wall_s / steps * 1e6 if steps else None,
        "x_floor": None,
        "cpu_s": cpu_s,
    }


def _run_beside_floor(name: str, spec, tmp: str, args) -> list[dict[str, object]]:
    """The in-process project row and the floor row, timed in alternating slices."""
    from scan_nodes.sim.floor import graph_beside_floor, graph_traffic

    traffic, samples = graph_traffic(spec, str(Path(tmp) / f"{name}-floor-count"), args.floor_steps)
    run = graph_beside_floor(spec, str(Path(tmp) / f"{name}-project"), traffic, samples, slice_steps=args.floor_slice)
    simulated_s = (run.steps - 1) * spec.step_ns() * 1e-9
    floor = _row(name, "floor", False, run.steps, simulated_s, run.floor_s, run.floor_cpu_s)
    floor["publishes_per_step"] = run.publishes_per_step
    floor["takes_per_step"] = run.takes_per_step
    return [_row(name, "project", False, run.steps, simulated_s, run.graph_s, run.graph_cpu_s), floor]


FIRST_STEP_MARK = " s simulated, "  # in the progress line ./scanner sim prints from its first step on


def _cpu_s(pid: int) -> float | None:
    """CPU seconds of process ``pid`` and its waited-for children so far (Linux ``/proc``)."""
    import os

    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return None
    # utime, stime, cutime, cstime: fields 14-17 of stat, 12-15 after the command name
    return sum(int(v) for v in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def measure_startup(name: str, tmp: str) -> tuple[float, float | None]:
    """Seconds from starting ``./scanner sim --scenario name`` to the progress line of its first
    step: wall-clock, and the CPU time the command used by then (on a busy machine the wall time
    is mostly waiting for a core; the CPU time is what the start-up itself costs)."""
    import os
    import subprocess

    root = Path(os.environ.get("SCANNER_ROOT", "."))  # set by ./scanner
    command = [str(root / "scanner"), "sim", "--scenario", name, "--duration", "0.01", "--no-analysis",
               "--bag", str(Path(tmp) / f"{name}-startup")]
    start = time.perf_counter()
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if proc.stderr is None:  # opened with stderr=PIPE
        raise RuntimeError("the start-up probe has no stderr pipe")
    seen = b""
    first = cpu = None
    while first is None:
        chunk = os.read(proc.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
        if FIRST_STEP_MARK.encode() in seen:
            first = time.perf_counter() - start
            cpu = _cpu_s(proc.pid)  # ./scanner execs its Python: the same process
    proc.stderr.read()
    code = proc.wait()
    if first is None or code != 0:
        raise RuntimeError(f"./scanner sim --scenario {name} did not reach its first step (exit {code}): {seen.decode()[-300:]}")
    return first, cpu


def _run_core(name: str, duration_s: float, repeats: int) -> dict[str, object]:
    from scan_nodes.core.closedloop import simulate
    from scan_nodes.sim.reference import closedloop_config

    base = scenario(name).spec
    simulate(closedloop_config(base.with_overrides({}, WARM_UP_S)))
    config = closedloop_config(base.with_overrides({}, duration_s))
    runs = []
    for _ in range(repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        result = simulate(config)
        runs.append((time.perf_counter() - start, time.process_time() - cpu_start))
    wall, cpu = sorted(runs)[len(runs) // 2]
    steps = round(result.duration_s / result.dt_s) + 1  # instants 0, dt, ..., duration
    return _row(name, "core", False, steps, result.duration_s, wall, cpu)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.core_repeats < 1:
        print(f"scanner bench graph: --core-repeats must be an integer >= 1, got {args.core_repeats}", file=sys.stderr)
        return 2
    for option, value in (("--floor-steps", args.floor_steps), ("--floor-slice", args.floor_slice)):
        if value < 1:
            print(f"scanner bench graph: {option} must be an integer >= 1, got {value}", file=sys.stderr)
            return 2
    if not (math.isfinite(args.core_duration) and args.core_duration > 0.0):
        print(f"scanner bench graph: --core-duration must be a number of seconds > 0, got {args.core_duration:g}", file=sys.stderr)
        return 2
    engines = args.engine or ENGINES
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="scanner-bench-") as tmp:
        for name in args.scenario or SCENARIOS:
            base = scenario(name).spec
            spec = base.with_overrides({}, args.duration)
            if "floor" in engines:
                beside = _run_beside_floor(name, spec, tmp, args)
                rows += beside if "project" in engines else beside[1:]
            elif "project" in engines:
                from scan_nodes.sim.inprocess import run_in_process

                run = run_in_process(spec, str(Path(tmp) / f"{name}-project"))
                rows.append(_row(name, "project", False, run.steps, run.simulated_s, run.wall_s))
            if "project" in engines and not args.no_startup:
                in_process = next(r for r in rows if r["scenario"] == name and r["engine"] == "project")
                in_process["startup_s"], in_process["startup_cpu_s"] = measure_startup(name, tmp)
            if "stock" in engines:
                from scan_nodes.sim.stock import run_stock

                run = run_stock(base, str(Path(tmp) / f"{name}-stock"), max_steps=args.stock_steps)
                rows.append(_row(name, "stock", False, run.steps, run.simulated_s, run.wall_s))
            if "project" in engines and not args.no_processes:
                from scan_nodes.sim.multiprocess import run_in_processes

                run = run_in_processes(base.with_overrides({}, args.process_duration), str(Path(tmp) / f"{name}-processes"))
                rows.append(_row(name, "project", True, run.steps, run.simulated_s, run.wall_s))
            if "core" in engines:
                rows.append(_run_core(name, args.core_duration, args.core_repeats))
            if not args.json:
                print(f"  {name} done", file=sys.stderr)
    floors = {r["scenario"]: r for r in rows if r["engine"] == "floor"}
    for r in rows:
        floor = floors.get(r["scenario"])
        if floor:
            r["x_floor"] = r["us_per_step"] / floor["us_per_step"]
            if r["cpu_s"] is not None and r["engine"] == "project":
                r["x_floor_cpu"] = r["cpu_s"] / floor["cpu_s"] if floor["cpu_s"] else None
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    stock_rtf = {r["scenario"]: r["real_time_factor"] for r in rows if r["engine"] == "stock"}
    print(f"{'scenario':<12} {'engine':<8} {'processes':<10} {'real-time factor':>17} {'wall s':>8} {'steps/s':>10} "
          f"{'us/step':>9} {'cpu s':>7} {'x stock':>8} {'x floor':>8}")
    for r in rows:
        stock = stock_rtf.get(r["scenario"])
        ratio = f"{r['real_time_factor'] / stock:>7.1f}x" if stock else f"{'-':>8}"
        cpu = f"{r['cpu_s']:>7.2f}" if r["cpu_s"] is not None else f"{'-':>7}"
        x_floor = f"{r['x_floor']:>7.2f}x" if r["x_floor"] is not None else f"{'-':>8}"
        print(f"{r['scenario']:<12} {r['engine']:<8} {str(r['processes']).lower():<10} {r['real_time_factor']:>16.3f}x "
              f"{r['wall_s']:>8.2f} {r['steps_per_s']:>10.0f} {r['us_per_step']:>9.1f} {cpu} {ratio} {x_floor}")
    for r in rows:
        if r["engine"] == "floor":
            print(f"{r['scenario']}: floor = {r['publishes_per_step']:.2f} publishes and {r['takes_per_step']:.2f} raw takes per step")
        if r.get("x_floor_cpu") is not None:
            print(f"{r['scenario']}: {r['engine']} in one process: {r['x_floor_cpu']:.2f}x the floor's CPU time")
        if "startup_s" in r:
            startup_cpu = r.get("startup_cpu_s")
            print(f"{r['scenario']}: ./scanner sim to the first step: {r['startup_s']:.2f} s"
                  + (f" ({startup_cpu:.2f} s CPU)" if startup_cpu is not None else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
