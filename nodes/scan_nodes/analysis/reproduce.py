"""Reproduce the report's numbers claim by claim with the pure core (no ROS).

Each claim becomes a :class:`Row`: what the report says, what the project computes, the unit,
the definition used, the difference, the tolerance and whether it holds. Tolerances:

- a printed number: half a unit of its last printed digit (exactly the report's rounding), so a
  row fails as soon as our value would print differently;
- an inequality ("less than 0.46 deg", "under 0.2 s"): holds when ours is below the bound;
- a figure whose definition the report does not give, or a loop that chatters (the small
  mirror's "accuracy", the phase shifts, closed-loop timings): a stated engineering tolerance,
  justified in the row's ``tolerance_reason``.

Sections covered: Table 2 (section 2), the model figures of section 3 (and 4.1, 4.2.1, 5.1),
the friction statements of 3.5, Tables 3-8 (time-optimal positioning), the closed-loop
positioning of 4.2.3.1/5.1.2.1, the tracking figures of 4.2.3.2 and 5.1.2.2, the phase shifts
of 7.2 and the transition-time claims of 6, 7 and 8.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from decimal import Decimal
from pathlib import Path
from typing import Any, Callable

import numpy as np

from scan_nodes.analysis.report import mirror_metrics
from scan_nodes.analysis.report_numbers import TABLE_2
from scan_nodes.analysis.runs import run_from_closedloop
from scan_nodes.core.actuator import (
    frequency_response,
    linear_model,
    second_order_figures,
    steady_amplitude,
    transfer_function,
)
from scan_nodes.core.closedloop import MirrorScenario, ScenarioConfig, simulate
from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import DemandConfig, default_demand
from scan_nodes.core.geometry import scan_point
from scan_nodes.core.stickslip import StickSlipPlant
from scan_nodes.core.timeoptimal import time_optimal_plan

FRICTION_TC_NM = 0.1  # model-facts: pinned by the report's section-6 run
PLANT_PERIOD_S = 1e-4  # recording resolution of the plant in every closed-loop experiment


@dataclass
class Row:
    """One claim of the report and the project's value for it."""

    section: str
    claim: str
    report: float | str
    project: float | str | None
    unit: str
    definition: str
    difference: float | None
    tolerance: float | None
    within: bool
    comparison: str = "abs"  # "abs": |difference| <= tolerance; "lt": project < report; "le"; "eq"
    tolerance_reason: str = "half a unit of the last printed digit"


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of ``printed`` ('0.0205' -> 5e-5)."""
    return 0.5 * 10.0 ** Decimal(printed).as_tuple().exponent


def printed_row(section: str, claim: str, printed: str, value: float, unit: str, definition: str) -> Row:
    """A printed number: holds when ``value`` rounds to it."""
    tol = half_unit(printed)
    diff = value - float(printed)
    # 1e-12 relative slack: the representation error of the decimal literal itself.
    ok = abs(diff) <= tol * (1 + 1e-9) + 1e-12 * abs(float(printed))
    return Row(section, claim, float(printed), value, unit, definition, diff, tol, bool(ok))


def bound_row(section: str, claim: str, bound: float, value: float | None, unit: str, definition: str, reason: str) -> Row:
    """An inequality claim ``value < bound``."""
    ok = value is not None and math.isfinite(value) and value < bound
    diff = None if value is None else value - bound
    return Row(section, claim, bound, value, unit, definition, diff, 0.0, bool(ok), "lt", reason)


def tolerance_row(section: str, claim: str, report: float, value: float | None, tol: float, unit: str, definition: str,
                  reason: str) -> Row:
    ok = value is not None and math.isfinite(value) and abs(value - report) <= tol
    return Row(section, claim, report, value, unit, definition, None if value is None else value - report, tol, bool(ok),
               "abs", reason)


def equal_row(section: str, claim: str, report: Any, value: Any, unit: str, definition: str) -> Row:
    return Row(section, claim, report, value, unit, definition, None, None, report == value, "eq", "exact count")


# ----------------------------------------------------------------------------------- section 2


def table_2_rows() -> list[Row]:
    """Table 2: the geometry fed with the exact sinusoids, column by column (worst row shown)."""
    t = np.array([float(r[0]) for r in TABLE_2])
    large = default_demand("large").angle(t)
    small = default_demand("small").angle(t)
    x, y = scan_point(large, small, 200.0, 0.30)
    ours = {"large mirror position": np.degrees(large), "small mirror position": np.degrees(small), "horizontal position": x,
            "vertical position": y}
    units = {"large mirror position": "deg", "small mirror position": "deg", "horizontal position": "m", "vertical position": "m"}
    rows = []
    for col, name in enumerate(ours, start=1):
        printed = [r[col] for r in TABLE_2]
        diffs = ours[name] - np.array([float(p) for p in printed])
        worst = int(np.argmax(np.abs(diffs)))
        row = printed_row("2, Table 2", f"Table 2 {name}, worst of {len(printed)} rows (t = {TABLE_2[worst][0]} s)",
                          printed[worst], float(ours[name][worst]), units[name],
                          "section-2 geometry H = R tan 2 theta_L, V = (sqrt(R^2+H^2)+e) tan 2 theta_S, R = 200 m, e = 0.30 m, "
                          "exact 8.35 cos(2 pi 2.5 t) / -3.57 sin(2 pi 20 t) deg")
        # Every row must round to its print, not only the worst one.
        row.within = bool(all(abs(d) <= half_unit(p) * (1 + 1e-9) for d, p in zip(diffs, printed)))
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------------- section 3


def model_rows() -> list[Row]:
    """Matrices, transfer functions, second-order figures, eigenvalues and Bode amplitudes."""
    rows: list[Row] = []
    entries = [
        ("3.3", "small", "nominal", 3, (1, 0), "-17571"), ("3.3", "small", "nominal", 3, (1, 1), "-42.857"),
        ("3.3", "small", "nominal", 3, (1, 2), "404.29"), ("3.3", "small", "nominal", 3, (2, 1), "-62.889"),
        ("3.3", "small", "nominal", 3, (2, 2), "-1666.7"), ("3.3.1", "small", "nominal", 2, (1, 1), "-58.11"),
        ("3.4.1", "large", "nominal", 3, (1, 0), "-314.29"), ("3.4.1", "large", "nominal", 3, (1, 1), "-4.0816"),
        ("3.4.1", "large", "nominal", 3, (1, 2), "57.755"), ("3.4.3", "large", "nominal", 2, (1, 1), "-6.261"),
        ("4.1", "large", "damped", 2, (1, 1), "-42.996"), ("4.1.1", "large", "damped", 3, (1, 1), "-40.816"),
    ]
    for sec, mirror, design, order, (i, j), printed in entries:
        rows.append(printed_row(sec, f"A[{i + 1},{j + 1}] of the {mirror} mirror, {design}, order {order}", printed,
                                float(linear_model(mirror, design, order).A[i, j]), "SI", "state matrix from the report's parameters"))
    for sec, mirror, order, idx, printed in [("3.3", "small", 3, 2, "222.22"), ("3.3.1", "small", 2, 1, "53.90"),
                                             ("3.4.3", "large", 2, 1, "7.7")]:
        rows.append(printed_row(sec, f"B[{idx + 1}] of the {mirror} mirror, order {order}", printed,
                                float(linear_model(mirror, "nominal", order).B[idx]), "SI", "input matrix"))
    tfs = [
        ("3.3", "small", "nominal", 3, "0.0030678", ["3.4146e-8", "5.8374e-5", "0.0039072"]),
        ("3.3.1", "small", "nominal", 2, "0.0030678", ["5.6911e-5", "0.0033072"]),
        ("3.4.2", "large", "nominal", 3, "0.0245", ["1.9091e-6", "0.00319", "0.0205"]),
        ("3.4.3", "large", "nominal", 2, "0.0245", ["0.003182", "0.01992"]),
        ("4.1", "large", "damped", 2, "0.0245", []),
        ("4.2.1", "large", "c0", 3, "1.23", ["9.5832e-5", "0.16011"]),
    ]
    for sec, mirror, design, order, k_printed, den in tfs:
        k, coef = transfer_function(linear_model(mirror, design, order))
        unit = "rad/(V s)" if design == "c0" else "rad/V"
        rows.append(printed_row(sec, f"K of the {mirror} mirror, {design}, order {order}", k_printed, k, unit,
                                "transfer-function gain in the report's normalisation"))
        for n, printed in enumerate(den):
            rows.append(printed_row(sec, f"a{n} of the {mirror} mirror, {design}, order {order}", printed, coef[n],
                                    f"s^{len(coef) - 1 - n}", "denominator coefficient, lowest non-zero one normalised to 1"))
    for sec, mirror, figures in [("3.3.2", "small", {"T": "0.0075439", "xi": "0.2192", "omega": "132.56", "wR": "126.03", "fR": "20.058"}),
                                 ("3.4.3", "large", {"T": "0.056408", "xi": "0.17658", "omega": "17.728", "wR": "17.166", "fR": "2.7321"})]:
        f = second_order_figures(linear_model(mirror, "nominal", 2))
        values = {"T": (f.time_constant_s, "s"), "xi": (f.damping_ratio, "1"), "omega": (f.natural_frequency_rad_s, "rad/s"),
                  "wR": (f.resonance_frequency_rad_s, "rad/s"), "fR": (f.resonance_frequency_hz, "Hz")}
        for key, printed in figures.items():
            rows.append(printed_row(sec, f"{key} of the simplified {mirror} mirror model", printed, values[key][0], values[key][1],
                                    "second-order form K/(T^2 p^2 + 2 T xi p + 1), resonance omega sqrt(1 - 2 xi^2)"))
    eig = [
        ("3.3.2", "small", "nominal", 3, ["-29.282", "-29.282", "-1651"], ["129.93", "129.93", None]),
        ("3.3.2", "small", "nominal", 2, ["-29.056", "-29.056"], ["129.33", "129.33"]),
        ("3.4.4", "large", "nominal", 3, ["-3.1345", "-3.1345", "-1664.5"], ["17.46", "17.46", None]),
        ("3.4.4", "large", "nominal", 2, ["-3.1305", "-3.1305"], ["17.45", "17.45"]),
        ("4.1", "large", "damped", 2, ["-9.3376", "-33.658"], [None, None]),
        ("4.1.1", "large", "damped", 3, ["-9.3329", "-33.72", "-1664.4"], [None, None, None]),
        ("4.2.1", "large", "c0", 3, ["0", "-6.2692", "-1664.5"], [None, None, None]),
        ("5.1", "small", "c0", 3, ["0", "-58.669", "-1650.9"], [None, None, None]),
    ]
    for sec, mirror, design, order, re_p, im_p in eig:
        ev = linear_model(mirror, design, order).eigenvalues()
        seen = set()
        for n, (value, rp, ip) in enumerate(zip(ev, re_p, im_p)):
            if (rp, ip) in seen:
                continue  # a conjugate pair is one claim
            seen.add((rp, ip))
            rows.append(printed_row(sec, f"eigenvalue {n + 1} of the {mirror} mirror, {design}, order {order}: real part", rp,
                                    float(value.real), "1/s", "eigenvalues of A"))
            if ip is not None:
                rows.append(printed_row(sec, f"eigenvalue {n + 1} of the {mirror} mirror, {design}, order {order}: |imag part|",
                                        ip, abs(float(value.imag)), "rad/s", "eigenvalues of A"))
    w_l, w_s = 2 * math.pi * 2.5, 2 * math.pi * 20.0
    rows += [
        printed_row("3.4.4", "|W(j 2 pi 2.5)| of the large mirror, order 3", "0.064444",
                    abs(frequency_response(linear_model("large", "nominal", 3), w_l)), "rad/V", "Bode amplitude"),
        printed_row("3.4.4", "|W(j 2 pi 2.5)| of the large mirror, simplified", "0.064544",
                    abs(frequency_response(linear_model("large", "nominal", 2), w_l)), "rad/V", "Bode amplitude"),
        printed_row("3.4.4", "steady amplitude of the large mirror under 5 V at 2.5 Hz", "18.5",
                    math.degrees(steady_amplitude(linear_model("large", "nominal", 3), w_l, 5.0)), "deg", "5 |W| in degrees"),
    ]
    # The report's small-mirror figures match its simplified (order-2) model, not the order-3 one:
    # both rows are shown so the table says so.
    for order in (3, 2):
        model = linear_model("small", "nominal", order)
        rows.append(printed_row("3.4.4", f"|W(j 2 pi 20)| of the small mirror, order {order}", "0.00717",
                                abs(frequency_response(model, w_s)), "rad/V", "Bode amplitude"))
        rows.append(printed_row("3.4.4", f"steady amplitude of the small mirror under 5 V at 20 Hz, order {order}", "2.05",
                                math.degrees(steady_amplitude(model, w_s, 5.0)), "deg", "5 |W| in degrees"))
    return rows


def _drive(plant: StickSlipPlant, voltage: Callable[[float], float], duration: float, dt: float) -> dict[str, np.ndarray]:
    """Step ``plant`` with the voltage sampled at each step's start (ZOH), recording angle and stuck."""
    n = int(round(duration / dt))
    t = np.arange(n + 1) * dt
    angle, stuck = [plant.angle], [plant.stuck]
    for k in range(n):
        plant.step(voltage(k * dt), dt)
        angle.append(plant.angle)
        stuck.append(plant.stuck)
    return {"t": t, "angle": np.array(angle), "stuck": np.array(stuck)}


def friction_rows(quick: bool) -> list[Row]:
    """Section 3.5: the step responses with friction and the sticking phases under 5 cos."""
    from scan_nodes.analysis.metrics import stick_phases

    rows: list[Row] = []
    model = linear_model("large", "nominal", 3)
    p = model.params
    breakaway = FRICTION_TC_NM * p.Rm / p.Kt
    definition = (f"large mirror, order 3, T_C = {FRICTION_TC_NM} N m, exact stick-slip; u = (T_C Rm/Kt + u0) 1(t) held, "
                  "final (stuck) angle after 1 s / u0")
    for u0 in (1.0, 2.0, 3.0, 4.0):
        run = _drive(StickSlipPlant(model, FRICTION_TC_NM), lambda t: breakaway + u0, 1.0, 1e-4)
        ratio = math.degrees(run["angle"][-1]) / u0
        row = printed_row("3.5", f"phi(inf) = 2.2026 u0 for u0 = {u0:g} V", "2.2026", ratio, "deg/V", definition)
        row.within = row.within and bool(run["stuck"][-1])
        rows.append(row)
    run = _drive(StickSlipPlant(model, FRICTION_TC_NM), lambda t: breakaway - 1.0, 1.0, 1e-4)
    rows.append(tolerance_row("3.5", "phi(inf) = 0 for u0 = -1 V in [-T_C Rm/Kt, 0]", 0.0, float(np.max(np.abs(run["angle"]))),
                              0.0, "rad", "largest |angle| over 1 s (the mirror must never break away)", "exactly 0: stays stuck"))
    duration = 1.5 if quick else 5.0
    dt = 1e-4
    run = _drive(StickSlipPlant(model, FRICTION_TC_NM), lambda t: 5.0 * math.cos(2 * math.pi * 2.5 * t), duration, dt)
    phases = stick_phases(run["t"], run["stuck"])
    early = [ph for ph in phases if ph.start_s < 0.5]
    late = [ph for ph in phases if ph.start_s >= 0.5]
    d = f"u = 5 cos(2 pi 2.5 t) V (held per {dt * 1e3:g} ms) from rest, {duration:g} s; runs of stuck samples"
    rows.append(equal_row("3.5, Figure 20", "three sticking phases at the beginning (t < 0.5 s)", 3, len(early), "count", d))
    rows.append(equal_row("3.5, Figure 20", "the process starts with a sticking phase", True, bool(phases and phases[0].start_s == 0.0),
                          "bool", d))
    rows.append(equal_row("3.5, Figure 20", f"no sticking phase in the steady oscillation (0.5-{duration:g} s)", 0, len(late), "count", d))
    return rows


# ----------------------------------------------------------------------------------- sections 4, 5: positioning


def table_rows() -> list[Row]:
    """Tables 3-8 (and the text of 4.1.1): exact bang-bang plans from the zero state."""
    rows: list[Row] = []
    cases = [
        ("4.1.1, Table 3", "large", "damped", 2, 10.0, 8.35, ["0.12713", "0.00652"], "0.13365"),
        ("4.1.1, Table 3", "large", "damped", 3, 10.0, 8.35, ["0.12715", "0.006846", "0.000417"], "0.13441"),
        ("4.1.1, Table 4", "large", "damped", 2, 20.0, 8.35, ["0.061457", "0.010919"], "0.072377"),
        ("4.1.1, Table 4", "large", "damped", 3, 20.0, 8.35, ["0.061453", "0.011276", "0.000417"], "0.073145"),
        ("4.2.2, Table 5", "large", "c0", 3, 10.0, 8.35, ["0.04967", "0.038238", "0.00041643"], "0.088324"),
        ("4.2.2, Table 6", "large", "c0", 3, 20.0, 8.35, ["0.033801", "0.028293", "0.00041642"], "0.062511"),
        ("5.1.1, Table 7", "small", "c0", 3, 10.0, 3.57, ["0.014428", "0.008131", "0.000420"], "0.022978"),
        ("5.1.1, Table 8", "small", "c0", 3, 20.0, 3.57, ["0.009388", "0.006449", "0.000420"], "0.016257"),
    ]
    for sec, mirror, design, order, u0, phi_deg, intervals, total in cases:
        model = linear_model(mirror, design, order)
        target = np.zeros(order)
        target[0] = math.radians(phi_deg)  # the literal [phi_f, 0, 0] target (model-facts)
        plan = time_optimal_plan(model, np.zeros(order), target, -u0, u0)
        d = (f"exact bang-bang plan of the {design} order-{order} model from 0 to [{phi_deg} deg, 0{', 0' if order == 3 else ''}], "
             f"|u| <= {u0:g} V, first interval at +u0")
        values = [plan.intervals_s[n] if n < len(plan.intervals_s) else float("nan") for n in range(len(intervals))]
        labels = [f"interval {n + 1}" for n in range(len(intervals))] + ["total time"]
        for label, printed, value in zip(labels, intervals + [total], values + [plan.total_time_s]):
            rows.append(plan_row(sec, f"{mirror} {design} order {order}, u0 = {u0:g} V: {label}", printed, value, d))
    return rows


PLAN_RELATIVE_TOLERANCE = 1e-4


def plan_row(section: str, claim: str, printed: str, value: float, definition: str) -> Row:
    """A tabulated plan figure: its rounding, or 1e-4 relative when that is looser.

    The report's solutions are 'near' time optimal (its own solver stops at a terminal accuracy
    of about 1e-7 deg), so its printed digits can differ from the exact plan in the 5th
    significant digit; model-facts measured at most 3.4e-5 relative on the totals.
    """
    row = printed_row(section, claim, printed, value, "s", definition)
    tol = max(half_unit(printed), PLAN_RELATIVE_TOLERANCE * abs(float(printed)))
    row.tolerance = tol
    row.within = bool(math.isfinite(value) and abs(value - float(printed)) <= tol * (1 + 1e-9))
    row.tolerance_reason = "the larger of half a unit of the last printed digit and 1e-4 relative (the report's near-optimal solver)"
    return row


def _scenario(mirror: str, u0: float, control_s: float, demand_s: float, friction: float, *, constant_deg: float | None = None,
              shift_deg: float = 0.0) -> MirrorScenario:
    if constant_deg is not None:
        demand = DemandConfig("constant", constant_deg, sample_period_s=demand_s)
    else:
        demand = default_demand(mirror, sample_period_s=demand_s, phase_shift_deg=shift_deg)
    return MirrorScenario(demand, ControllerConfig(mirror, u0_v=u0, control_period_s=control_s), friction_tc_nm=friction,
                          plant_period_s=min(PLANT_PERIOD_S, control_s))


def _run(mirror: str, scenario: MirrorScenario, duration: float):
    return simulate(ScenarioConfig({mirror: scenario}, duration_s=duration)).mirrors[mirror]


def positioning_rows(quick: bool) -> list[Row]:
    """4.2.3.1 and 5.1.2.1: closed-loop positioning at 1 ms vs the time-optimal transition."""
    rows: list[Row] = []
    duration = 0.3
    for sec, mirror, phi in (("4.2.3.1, Figures 43-46", "large", 8.35), ("5.1.2.1, Figures 63-66", "small", 3.57)):
        amps = {}
        for u0 in (10.0, 20.0):
            tf = time_optimal_plan(linear_model(mirror, "c0", 3), np.zeros(3), [math.radians(phi), 0, 0], -u0, u0).total_time_s
            for friction in (0.0, FRICTION_TC_NM):
                tr = _run(mirror, _scenario(mirror, u0, 1e-3, 1e-3, friction, constant_deg=phi), duration)
                err = np.degrees(tr.angle) - phi
                reach = float(tr.t[np.argmax(np.abs(err) <= 0.01)]) if np.any(np.abs(err) <= 0.01) else None
                label = "with friction" if friction else "linear"
                rows.append(tolerance_row(
                    sec, f"{mirror}, u0 = {u0:g} V, {label}: closed loop 'very close' to the time-optimal transition", tf, reach,
                    0.1 * tf, "s",
                    "1 ms control with prediction; first instant within 0.01 deg of the demand vs the plan's total time",
                    "'very close' read as within 10 % of the transition time"))
                steady = tr.t >= 0.15
                amps[(u0, friction)] = (float(np.max(np.abs(err[steady]))), float(np.max(np.abs(np.degrees(tr.velocity[steady])))))
                if friction:
                    from scan_nodes.analysis.metrics import stick_phases

                    rows.append(equal_row(sec, f"{mirror}, u0 = {u0:g} V, with friction: only one sticking phase, at the beginning", 1,
                                          len(stick_phases(tr.t, tr.stuck)), "count", "runs of stuck plant samples over 0.3 s"))
        if mirror == "small":
            d = "1 ms control, linear plant; largest |angle - demand| (deg) and |velocity| (deg/s) over 0.15-0.3 s"
            for u0, vel in ((10.0, 50.0), (20.0, 100.0)):
                amp, v = amps[(u0, 0.0)]
                rows.append(tolerance_row("5.1.2.1", f"small, u0 = {u0:g} V, linear: steady oscillation 'around 0.5 deg'", 0.5, amp, 0.25,
                                          "deg", d, "'around' read as +/- 50 %"))
                rows.append(tolerance_row("5.1.2.1", f"small, u0 = {u0:g} V, linear: velocity oscillation {vel:g} deg/s", vel, v, 0.5 * vel,
                                          "deg/s", d, "'around' read as +/- 50 %"))
                amp_f, _ = amps[(u0, FRICTION_TC_NM)]
                rows.append(bound_row("5.1.2.1", f"small, u0 = {u0:g} V: friction gives 'significantly less' oscillation", 0.5 * amp, amp_f,
                                      "deg", d + ", with friction vs linear", "'significantly less' read as below half the linear one"))
    return rows


# ----------------------------------------------------------------------------------- 4.2.3.2, 5.1.2.2: tracking


def large_tracking_rows(quick: bool) -> list[Row]:
    """4.2.3.2: largest differences between the sampling variants of the large mirror's loop."""
    from scan_nodes.analysis.metrics import stick_phases

    rows: list[Row] = []
    duration = 0.8 if quick else 2.0
    steady_from = 0.4
    claims = {10.0: (0.46, 0.57, 0.46), 20.0: (0.35, 1.24, 0.42)}
    for u0, (b_1_vs_dual, max_dual_vs_4, steady_dual_vs_4) in claims.items():
        one = _run("large", _scenario("large", u0, 1e-3, 1e-3, FRICTION_TC_NM), duration)
        dual = _run("large", _scenario("large", u0, 1e-3, 4e-3, FRICTION_TC_NM), duration)
        four = _run("large", _scenario("large", u0, 4e-3, 4e-3, FRICTION_TC_NM), duration)
        if not (np.array_equal(one.t, dual.t) and np.array_equal(dual.t, four.t)):  # not an assert: python -O
            raise RuntimeError("the 1 ms, dual-rate and 4 ms runs must share their sample instants to be compared")
        steady = one.t >= steady_from
        d1 = np.degrees(np.abs(dual.angle - one.angle))
        d4 = np.degrees(np.abs(dual.angle - four.angle))
        base = f"large mirror, c0 with friction, u0 = {u0:g} V, sine 8.35 deg 2.5 Hz, 0-{duration:g} s; |angle difference| at 0.1 ms samples"
        rows.append(bound_row("4.2.3.2, Figures 53-54", f"u0 = {u0:g} V: max |dual 4/1 ms - 1 ms| < {b_1_vs_dual} deg", b_1_vs_dual,
                              float(np.max(d1)), "deg", base, "inequality as printed"))
        rows.append(printed_row("4.2.3.2, Figures 59-60", f"u0 = {u0:g} V: max |dual 4/1 ms - 4 ms| = {max_dual_vs_4} deg",
                                f"{max_dual_vs_4:.2f}", float(np.max(d4)), "deg", base))
        rows.append(bound_row("4.2.3.2, Figures 59-60", f"u0 = {u0:g} V: in steady sliding mode |dual - 4 ms| < {steady_dual_vs_4} deg",
                              steady_dual_vs_4, float(np.max(d4[steady])), "deg", base + f", from {steady_from} s", "inequality as printed"))
        rows.append(equal_row("4.2.3.2, Figures 47-48", f"u0 = {u0:g} V, 1 ms: only one sticking phase, at the beginning", 1,
                              len(stick_phases(one.t, one.stuck)), "count", base))
    return rows


ACCURACY_CANDIDATES = {
    "peak_excess_deg": "largest |angle| in the steady window minus 3.57 deg",
    "amplitude_error_deg": "|fitted steady amplitude - 3.57 deg|",
    "lag_removed_error": "largest |angle - ideal(t - lag)| in the steady window",
    "fit_residual": "largest |angle - fitted sinusoid| in the steady window (ripple)",
    "error_vs_demand_rms": "RMS of angle - held demand in the steady window",
}


def _candidates(metrics: dict[str, Any]) -> dict[str, float]:
    return {
        "peak_excess_deg": metrics["peak_excess_deg"],
        "amplitude_error_deg": abs(metrics["amplitude_error_deg"]),
        "lag_removed_error": metrics["lag_removed_error"]["max_deg"],
        "fit_residual": metrics["fit_residual"]["max_deg"],
        "error_vs_demand_rms": metrics["error_vs_demand"]["steady"]["rms_deg"],
    }


def small_accuracy_rows(quick: bool) -> list[Row]:
    """5.1.2.2: the small mirror's undefined 'accuracy' figures, with the best-matching definition."""
    rows: list[Row] = []
    duration = 0.6 if quick else 1.2
    cases = [
        ("0.1 ms, linear", 1e-4, 1e-4, 0.0, 0.0217),
        ("1 ms, linear", 1e-3, 1e-3, 0.0, 0.1181),
        ("1 ms, with friction", 1e-3, 1e-3, FRICTION_TC_NM, 0.0775),
        ("dual rate 4/1 ms, with friction", 1e-3, 4e-3, FRICTION_TC_NM, 0.1759),
    ]
    for label, control, demand, friction, printed in cases:
        tr = _run("small", _scenario("small", 20.0, control, demand, friction), duration)
        m = mirror_metrics(run_from_closedloop(_single(tr, duration)).mirrors["small"])
        cands = _candidates(m)
        best = min(cands, key=lambda k: abs(cands[k] - printed))
        others = ", ".join(f"{k} {v:.4f}" for k, v in cands.items())
        d = (f"u0 = 20 V, control {control * 1e3:g} ms, demand sampled {demand * 1e3:g} ms, {duration:g} s, steady from 0.4 s; "
             f"best of the candidates ({others}): {best} = {ACCURACY_CANDIDATES[best]}")
        row = tolerance_row("5.1.2.2, Figures 68-72", f"small mirror accuracy, {label} = {printed} deg", printed, cands[best],
                            0.1 * printed, "deg", d,
                            "the report does not define 'accuracy'; 10 % is how much the chattering loop's extremes move "
                            "between readings of the open details")
        if not row.within:
            row.definition += "; NO candidate definition matches within the tolerance"
        rows.append(row)
    return rows


def _single(trace, duration: float):
    """A ClosedLoopResult-like wrapper of one mirror's trace (for run_from_closedloop)."""
    from scan_nodes.core.closedloop import ClosedLoopResult

    return ClosedLoopResult(mirrors={trace.name: trace}, scan=None, duration_s=duration, dt_s=PLANT_PERIOD_S)


# ----------------------------------------------------------------------------------- 6, 7, 8


def section6_config(duration: float, large_shift: float = 0.0, small_shift: float = 0.0, *, control_large: float = 4e-3,
                    control_small: float = 1e-3) -> ScenarioConfig:
    """The section-6 system: large 4 ms, small dual rate 4/1 ms, u0 = 20 V, friction, demand held 4 ms."""
    return ScenarioConfig(
        mirrors={
            "large": _scenario("large", 20.0, control_large, 4e-3, FRICTION_TC_NM, shift_deg=large_shift),
            "small": _scenario("small", 20.0, control_small, 4e-3, FRICTION_TC_NM, shift_deg=small_shift),
        },
        duration_s=duration,
    )


def phase_and_transition_rows(quick: bool, out_dir: Path | None) -> tuple[list[Row], dict[str, Any]]:
    """7.2 phase shifts (automatic vs printed) and the '< 0.2 s' transition claims of 6, 7.1, 7.2, 8."""
    from scan_nodes.analysis.phase import auto_phase_shift_deg
    from scan_nodes.analysis.report import analyze_run

    rows: list[Row] = []
    extras: dict[str, Any] = {}
    iters = 2 if quick else 8
    shifts = {}
    for mirror, printed in (("large", 9.58), ("small", 49.11)):
        ms = _scenario(mirror, 20.0, 1e-4, 4e-3, FRICTION_TC_NM)
        shifts[mirror] = auto_phase_shift_deg(ms, max_iterations=iters)
        rows.append(tolerance_row(
            "7.2, Figures 90, 92", f"phase shift of the {mirror} mirror at 0.1 ms control = {printed} deg", printed, shifts[mirror], 1.0,
            "deg", "auto_phase_shift_deg: closed loop alone, u0 = 20 V, 0.1 ms control, demand held 4 ms, friction; steady "
            "output's fitted phase brought to the ideal one by root finding",
            "1 deg of phase moves the scan by about 1 m (large) / 0.4 m (small) at 200 m; the report does not say how it "
            "measured its lag"))
    duration = 1.0 if quick else 2.0
    # 7.2 with the report's own shifts.
    for mirror, printed, bound in (("large", 9.58, 0.2), ("small", 49.11, 0.1)):
        tr = _run(mirror, _scenario(mirror, 20.0, 1e-4, 4e-3, FRICTION_TC_NM, shift_deg=printed), duration)
        m = mirror_metrics(run_from_closedloop(_single(tr, duration)).mirrors[mirror])
        rows.append(bound_row("7.2, Figures 89-92", f"{mirror} mirror at 0.1 ms (shift {printed} deg): transition to steady tracking "
                              f"in less than {bound} s", bound, m["time_to_steady_s"], "s",
                              "time_to_steady_s (see the analyze definitions)", "inequality as printed"))
    # Section 6 / 8 (no shift) and 7.1 (automatic shifts of the section-6 loops).
    auto6 = {m: auto_phase_shift_deg(section6_config(duration).mirrors[m], max_iterations=iters) for m in ("large", "small")}
    runs = {
        "section 6 (no phase shift)": section6_config(duration),
        "section 7.1 (automatic phase shifts)": section6_config(duration, auto6["large"], auto6["small"]),
    }
    analyses = {}
    for label, cfg in runs.items():
        res = simulate(cfg)
        run = run_from_closedloop(res, label)
        analyses[label] = (run, analyze_run(run))
        sec = "6, 8" if label.startswith("section 6") else "7.1, Figures 79-82"
        for mirror in ("large", "small"):
            rows.append(bound_row(sec, f"{label}: {mirror} mirror transition to steady tracking in less than 0.2 s", 0.2,
                                  analyses[label][1]["mirrors"][mirror]["time_to_steady_s"], "s",
                                  "time_to_steady_s; large 4 ms, small dual 4/1 ms control, u0 = 20 V, friction", "inequality as printed"))
    extras["auto_phase_shift_deg"] = {"0.1 ms": shifts, "section 6 loops": auto6}
    extras["scan_steady_rms_m"] = {label: a["scan"]["steady"]["rms_m"] for label, (_, a) in analyses.items()}
    if out_dir is not None:
        from scan_nodes.analysis.plots import plot_scan_comparison

        labelled = list(analyses.items())
        for parity in ("odd", "even"):
            path, _ = plot_scan_comparison([r for _, (r, _) in labelled], [lbl for lbl, _ in labelled], parity,
                                           out_dir / f"phase_shift_{parity}_passes.png")
            extras.setdefault("plots", []).append(str(path))
    return rows, extras


# ----------------------------------------------------------------------------------- driver


def run_reproduction(quick: bool = False, out_dir: str | Path | None = None) -> tuple[list[Row], dict[str, Any]]:
    """Every claim; ``quick`` shortens the closed-loop runs (same claims, less settling)."""
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    rows = table_2_rows() + model_rows() + friction_rows(quick) + table_rows() + positioning_rows(quick)
    rows += large_tracking_rows(quick) + small_accuracy_rows(quick)
    more, extras = phase_and_transition_rows(quick, out)
    rows += more
    return rows, extras


def _fmt(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def format_markdown(rows: list[Row], extras: dict[str, Any] | None = None, quick: bool = False) -> str:
    """The rows as a markdown table, with a count of the claims that hold."""
    held = sum(r.within for r in rows)
    lines = [f"# Reproduction of the report's claims{' (quick run)' if quick else ''}", "",
             f"{held} of {len(rows)} claims hold within their tolerance.", "",
             "| section | claim | report | project | unit | difference | tolerance | within | definition |",
             "|---|---|---|---|---|---|---|---|---|"]
    esc = lambda text: str(text).replace("|", "\\|")  # noqa: E731 -- a literal | would end the cell
    for r in rows:
        tol = {"lt": "< bound", "eq": "equal"}.get(r.comparison, _fmt(r.tolerance))
        lines.append(f"| {esc(r.section)} | {esc(r.claim)} | {_fmt(r.report)} | {_fmt(r.project)} | {r.unit} | {_fmt(r.difference)} | "
                     f"{tol} | {'yes' if r.within else '**no**'} | {esc(r.definition)} |")
    if extras:
        lines += ["", "## Extras", "", "```json", json.dumps(extras, indent=2, default=float), "```"]
    return "\n".join(lines) + "\n"


def rows_json(rows: list[Row]) -> list[dict[str, Any]]:
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, np.generic):
            return v.item()
        return v

    return [{k: clean(v) for k, v in asdict(r).items()} for r in rows]
