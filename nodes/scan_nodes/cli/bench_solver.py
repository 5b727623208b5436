"""``./scanner bench solver``: how long one time-optimal solve takes, as the controller calls it.

Per design (large ``c0``, small ``c0``, large ``damped``; 3rd order, u0 = 20 V) and mode:

- ``cold``: random states (fixed seed; angles +-20 deg, velocities +-2000 deg/s, currents +-3 A)
  to a random target within +-10 deg, every solve from the closed-form cold guess;
- ``warm`` (and the other warm-start variants with ``--all-warm``): inside a closed loop tracking
  the report's sine (large 8.35 deg cos 2.5 Hz, small -3.57 deg sin 20 Hz), 0.1 ms control, exact
  ZOH linear plant, one-step prediction, output +-u0 with the plan's first sign (a first interval
  under 0.5 us counts as already switched), demand held for ``--demand-hold-ms`` (4 ms as in the
  report's section 7.2 runs; 0 = a new demand every control period, the hardest chattering).
  The ``damped`` loop aims at the equilibrium ``[phi_d, 0, c phi_d / Kt]`` with ``|u| <= u0``
  (the same problem as the shifted bounds around that equilibrium).

Each solve is timed around the fast-path kernel call from Python (``kernel, ws = solver.fast_path()``),
so the numbers include numba's dispatch and the Python call.  ``steps_per_s`` is the whole
closed-loop step (prediction, solve, plant update in Python) per wall-clock second; for ``cold`` it is
solves per second.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from scan_nodes.core._timeoptimal_kernel import WS_OUT_ITER
from scan_nodes.core.actuator import linear_model
from scan_nodes.core.controller import BANG_TIE_S
from scan_nodes.core.demand import default_demand
from scan_nodes.core.timeoptimal import TimeOptimalSolver, equilibrium_target, warm_up

DESIGNS = (("large", "c0"), ("small", "c0"), ("large", "damped"))
U0_V = 20.0
CONTROL_PERIOD_S = 1e-4
TIE_S = BANG_TIE_S


@dataclass(frozen=True)
class Row:
    design: str
    mode: str
    median_us: float
    p99_us: float
    steps_per_s: float
    solves: int
    mean_newton_iterations: float


def _demand(mirror: str) -> Callable[[float], float]:
    """The report's demand of ``mirror`` as a scalar function of t (the core's, without numpy per call)."""
    demand = default_demand(mirror)
    amplitude, frequency = math.radians(demand.amplitude_deg), demand.frequency_hz
    wave = math.cos if demand.waveform == "cosine" else math.sin
    return lambda t: amplitude * wave(2.0 * math.pi * frequency * t)


def bench_cold(mirror: str, design: str, count: int, seed: int) -> Row:
    model = linear_model(mirror, design, 3)
    solver = TimeOptimalSolver(model, -U0_V, U0_V)
    kernel, ws = solver.fast_path()
    rng = np.random.default_rng(seed)
    states = np.column_stack(
        [
            np.radians(rng.uniform(-20, 20, count)),
            np.radians(rng.uniform(-2000, 2000, count)),
            rng.uniform(-3, 3, count),
        ]
    ).tolist()
    phi_f = np.radians(rng.uniform(-10, 10, count))
    targets = [equilibrium_target(model, p).tolist() for p in phi_f]
    times = np.empty(count)
    iterations = 0
    clock = time.perf_counter_ns
    start = time.perf_counter()
    for k in range(count):
        x, f = states[k], targets[k]
        t0 = clock()
        _, _, _, ok = kernel(ws, x[0], x[1], x[2], f[0], f[1], f[2], 0)
        times[k] = clock() - t0
        iterations += int(ws[WS_OUT_ITER])
        if not ok:
            raise RuntimeError(f"cold solve failed from {x} to {f} ({mirror}/{design})")
    elapsed = time.perf_counter() - start
    return Row(
        f"{mirror}/{design}",
        "cold",
        float(np.median(times) / 1e3),
        float(np.percentile(times, 99) / 1e3),
        count / elapsed,
        count,
        iterations / count,
    )


def bench_loop(mirror: str, design: str, steps: int, warm: str, hold_s: float) -> Row:
    model = linear_model(mirror, design, 3)
    solver = TimeOptimalSolver(model, -U0_V, U0_V, warm_start=warm, shift_s=CONTROL_PERIOD_S)
    kernel, ws = solver.fast_path()
    phi_m, gamma_m = model.zoh(CONTROL_PERIOD_S)
    p = [[float(v) for v in row] for row in phi_m]
    g = [float(v) for v in gamma_m]
    demand = _demand(mirror)
    hold_current = model.params.c / model.params.Kt  # equilibrium current per rad (0 for c0)
    x0 = x1 = x2 = 0.0
    u = 0.0
    times = np.empty(steps)
    iterations = 0
    clock = time.perf_counter_ns
    start = time.perf_counter()
    for k in range(steps):
        t = k * CONTROL_PERIOD_S
        t_demand = math.floor(t / hold_s + 1e-9) * hold_s if hold_s > 0.0 else t
        phi_d = demand(t_demand)
        # one-step prediction with the voltage already committed for this period
        q0 = p[0][0] * x0 + p[0][1] * x1 + p[0][2] * x2 + g[0] * u
        q1 = p[1][0] * x0 + p[1][1] * x1 + p[1][2] * x2 + g[1] * u
        q2 = p[2][0] * x0 + p[2][1] * x1 + p[2][2] * x2 + g[2] * u
        t0 = clock()
        sign, first, _, ok = kernel(ws, q0, q1, q2, phi_d, 0.0, hold_current * phi_d, 0)
        times[k] = clock() - t0
        iterations += int(ws[WS_OUT_ITER])
        if not ok:
            raise RuntimeError(f"solve failed in the loop at t={t:.4f} s ({mirror}/{design}, {warm})")
        if sign != 0 and first < TIE_S:
            sign = -sign
        x0, x1, x2 = q0, q1, q2  # the exact ZOH plant is the model: the prediction is the next state
        u = U0_V * sign
    elapsed = time.perf_counter() - start
    label = {"corrected": "warm", "off": "loop-cold"}.get(warm, f"warm-{warm}")
    return Row(
        f"{mirror}/{design}",
        label,
        float(np.median(times) / 1e3),
        float(np.percentile(times, 99) / 1e3),
        steps / elapsed,
        steps,
        iterations / steps,
    )


def run(count: int, steps: int, hold_s: float, all_warm: bool, seed: int) -> list[Row]:
    warm_up()
    modes = ("corrected", "off", "previous", "shifted", "hybrid") if all_warm else ("corrected",)
    rows: list[Row] = []
    for mirror, design in DESIGNS:
        rows.append(bench_cold(mirror, design, count, seed))
        for mode in modes:
            rows.append(bench_loop(mirror, design, steps, mode, hold_s))
    return rows


def format_table(rows: list[Row], hold_s: float) -> str:
    lines = [
        f"time-optimal solve, 3rd order, u0 = {U0_V:g} V; loop: 0.1 ms control, demand hold {hold_s * 1e3:g} ms",
        f"{'design':<14} {'mode':<14} {'median_us':>9} {'p99_us':>8} {'steps_per_s':>12} {'newton/solve':>12}",
    ]
    for r in rows:
        lines.append(
            f"{r.design:<14} {r.mode:<14} {r.median_us:>9.2f} {r.p99_us:>8.2f} {r.steps_per_s:>12.0f} "
            f"{r.mean_newton_iterations:>12.2f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scanner bench solver", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print a JSON list of rows")
    parser.add_argument("--states", type=int, default=20000, help="random states for 'cold' (default 20000)")
    parser.add_argument("--steps", type=int, default=20000, help="closed-loop steps for 'warm' (default 20000 = 2 s)")
    parser.add_argument(
        "--demand-hold-ms", type=float, default=4.0, help="demand sample-and-hold period in ms (default 4; 0 = none)"
    )
    parser.add_argument("--all-warm", action="store_true", help="also the other warm-start variants and a cold loop")
    parser.add_argument("--seed", type=int, default=1, help="seed of the random states (default 1)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    for name, value in (("--states", args.states), ("--steps", args.steps)):
        if value < 100:
            print(f"scanner bench solver: {name} must be >= 100, got {value}", file=sys.stderr)
            return 2
    if not (args.demand_hold_ms >= 0.0 and math.isfinite(args.demand_hold_ms)):
        print(f"scanner bench solver: --demand-hold-ms must be >= 0, got {args.demand_hold_ms}", file=sys.stderr)
        return 2
    hold_s = args.demand_hold_ms * 1e-3
    rows = run(args.states, args.steps, hold_s, args.all_warm, args.seed)
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "design": r.design,
                        "mode": r.mode,
                        "median_us": round(r.median_us, 3),
                        "p99_us": round(r.p99_us, 3),
                        "steps_per_s": round(r.steps_per_s, 1),
                        "mean_newton_iterations": round(r.mean_newton_iterations, 3),
                    }
                    for r in rows
                ],
                indent=1,
            )
        )
    else:
        print(format_table(rows, hold_s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
