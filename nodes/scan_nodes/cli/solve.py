"""``./scanner solve``: one time-optimal positioning problem (report sections 4.1.1, 4.2.2, 5.1.1).

Target ``[phi_f, 0, 0]`` (``[phi_f, 0]`` for the 2nd-order model) under ``|u| <= u0``, as the
report's tables.  ``--hold`` aims instead at the equilibrium that can be held at ``phi_f``,
``[phi_f, 0, c phi_f / Kt]``, i.e. the shifted bounds ``[-u0 - u_e, u0 - u_e]`` around it
(``u_e = c Rm phi_f / Kt``; identical to the literal target for ``c0``).  Prints the first sign, the
interval lengths and voltages, the total time and the terminal error of the independent check.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import NoReturn

import numpy as np

from scan_nodes.core.actuator import DESIGNS, MIRRORS, ORDERS, linear_model
from scan_nodes.core.timeoptimal import (
    Plan,
    SolverError,
    TimeOptimalSolver,
    equilibrium_target,
    holding_voltage,
)

EXIT_USAGE = 2
EXIT_NO_PLAN = 1


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # argparse's own message names the option and the allowed values; no traceback
        self.print_usage(sys.stderr)
        print(f"scanner solve: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="scanner solve", description=__doc__.split("\n\n")[0])
    p.add_argument("--mirror", choices=MIRRORS, default="large", help="which actuator (default large)")
    p.add_argument("--design", choices=DESIGNS, default="c0", help="actuator design (default c0)")
    p.add_argument("--order", type=int, choices=ORDERS, default=3, help="model order (default 3)")
    p.add_argument("--u0", type=float, default=20.0, help="voltage bound u0 in V, |u| <= u0 (default 20)")
    p.add_argument("--target-deg", type=float, required=True, help="target angle phi_f in degrees")
    p.add_argument(
        "--x0",
        default=None,
        help="initial state 'phi_deg,omega_deg_s,i_A' ('phi_deg,omega_deg_s' for --order 2); default rest at 0",
    )
    p.add_argument("--hold", action="store_true", help="aim at the equilibrium that holds phi_f (shifted bounds)")
    p.add_argument("--json", action="store_true", help="print JSON: first_sign, intervals_s, total_time_s, terminal_error")
    return p


def _fail(message: str) -> int:
    print(f"scanner solve: {message}", file=sys.stderr)
    return EXIT_USAGE


def _initial_state(text: str | None, order: int) -> np.ndarray:
    if text is None:
        return np.zeros(order)
    names = "phi_deg,omega_deg_s,i_A" if order == 3 else "phi_deg,omega_deg_s"
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--x0 must be {order} numbers '{names}', got {text!r}") from None
    if len(values) != order or not all(math.isfinite(v) for v in values):
        raise ValueError(f"--x0 must be {order} finite numbers '{names}' for --order {order}, got {text!r}")
    x = np.array(values)
    x[:2] = np.radians(x[:2])
    return x


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if not (args.u0 > 0.0 and math.isfinite(args.u0)):
        return _fail(f"--u0 must be a finite voltage > 0 V, got {args.u0}")
    if not math.isfinite(args.target_deg):
        return _fail(f"--target-deg must be a finite angle in degrees, got {args.target_deg}")
    try:
        x0 = _initial_state(args.x0, args.order)
    except ValueError as exc:
        return _fail(str(exc))
    model = linear_model(args.mirror, args.design, args.order)
    phi_f = math.radians(args.target_deg)
    try:
        solver = TimeOptimalSolver(model, -args.u0, args.u0)
    except ValueError as exc:  # nominal: complex eigenvalues
        return _fail(str(exc))
    if args.hold:
        target = equilibrium_target(model, phi_f)
    else:
        target = np.zeros(args.order)
        target[0] = phi_f
    try:
        plan = solver.solve(x0, target)
    except SolverError as exc:
        print(f"scanner solve: {exc}", file=sys.stderr)
        return EXIT_NO_PLAN
    if args.json:
        print(
            json.dumps(
                {
                    "first_sign": plan.first_sign,
                    "intervals_s": list(plan.intervals_s),
                    "total_time_s": plan.total_time_s,
                    "terminal_error": plan.terminal_error,
                    "u_values": list(plan.u_values),
                }
            )
        )
    else:
        print(_describe(args, model.params.c, phi_f, plan))
    return 0


def _describe(args: argparse.Namespace, stiffness: float, phi_f: float, plan: Plan) -> str:
    kind = "equilibrium (--hold)" if args.hold else "literal [phi_f, 0, 0]" if args.order == 3 else "literal [phi_f, 0]"
    lines = [
        f"time-optimal plan: {args.mirror} mirror, design {args.design}, order {args.order}, |u| <= {args.u0:g} V",
        f"target: phi_f = {args.target_deg:g} deg, {kind}",
    ]
    if args.hold and stiffness != 0.0:
        u_e = holding_voltage(linear_model(args.mirror, args.design, args.order), phi_f)
        lines.append(f"holding voltage u_e = {u_e:.4f} V (shifted bounds [{-args.u0 - u_e:.4f}, {args.u0 - u_e:.4f}] V)")
    lines.append(f"first sign: {plan.first_sign:+d}" if plan.first_sign else "first sign: 0 (already at the target)")
    for k, (d, u) in enumerate(zip(plan.intervals_s, plan.u_values, strict=True), start=1):
        lines.append(f"interval {k}: {d:.9f} s at {u:+g} V")
    lines.append(f"total time: {plan.total_time_s:.9f} s")
    lines.append(f"terminal error: {plan.terminal_error:.3g} (max |x(T) - target|, SI, exact matrix-exponential check)")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
