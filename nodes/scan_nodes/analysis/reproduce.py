"""Reproduce the report's numbers claim by claim with the pure core (no ROS).

Each claim becomes a :class:`Row`: what the report says, what the project computes, the unit,
the definition used, the difference, the tolerance and whether it holds. Tolerances:

- a printed number: half a unit of its last printed digit (exactly the report's rounding), so a
  row fails as soon as our value would print differently;
- an inequality ("less than 0.46 deg", "under 0.2 s"): holds when ours is below the bound;
- a figure whose definition the report does not give, or a loop that chatters (the small
  mirror's "accuracy", the phase shifts, closed-loop timings): a stated engineering tolerance,
  justified in the row's ``tolerance_reason``.

Each row ends in one of three statuses:

- ``within``: the project's value, by the row's definition, is within the tolerance;
- ``explained``: it is not, and evidence computed in the same run shows why: the report's figure
  is the simplified model's (3.4.4), a candidate definition of an undefined figure matches it
  within the printed rounding (5.1.2), or one reading of how the report measured its phase leads
  reproduces both (7.2). The row's ``explanation`` says which, and ``evidence`` holds the values;
- ``outside``: neither; the ``explanation`` lists the candidates that were tried.

Sections covered: Table 2 (section 2), the model figures of section 3 (and 4.1, 4.2.1, 5.1),
the friction statements of 3.5, Tables 3-8 (time-optimal positioning), the closed-loop
positioning of 4.2.3.1/5.1.2.1, the tracking figures of 4.2.3.2 and 5.1.2.2, the phase shifts
of 7.2 and the transition-time claims of 6, 7 and 8.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np

from scan_nodes.analysis.report import mirror_metrics
from scan_nodes.analysis.report_numbers import (
    BODE_AMPLITUDES,
    CONTROL_0_1MS_S,
    CONTROL_1MS_S,
    CONTROL_4MS_S,
    DEMAND_HOLD_S,
    EIGENVALUES,
    LARGE_MIRROR_TRACKING,
    PHASE_LEADS_7_2,
    POSITIONING_TABLES,
    SECOND_ORDER_FIGURES,
    SMALL_MIRROR_ACCURACY,
    SMALL_MIRROR_OSCILLATION_DEG,
    SMALL_MIRROR_OSCILLATION_VELOCITY_DEG_S,
    STATE_MATRICES,
    STICK_SLIP_STEADY_GAIN_DEG_PER_V,
    TABLE_2,
    TABLE_3_TEXT_INTERVALS,
    TRANSFER_FUNCTIONS,
    TRANSITION_TIME_BOUND_S,
)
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
from scan_nodes.core.geometry import DEFAULT_MIRROR_DISTANCE_M, DEFAULT_RANGE_M, scan_point
from scan_nodes.core.stickslip import DEFAULT_FRICTION_TC_NM, StickSlipPlant
from scan_nodes.core.timeoptimal import time_optimal_plan

FRICTION_TC_NM = DEFAULT_FRICTION_TC_NM  # model-facts: pinned by the report's section-6 run
PLANT_PERIOD_S = CONTROL_0_1MS_S  # recording resolution of the plant in every closed-loop experiment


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
    explained: bool = False  # set only by explain(), never together with within
    explanation: str = ""
    evidence: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        """``within``, ``explained`` or ``outside`` (see the module docstring)."""
        if self.within:
            return "within"
        return "explained" if self.explained else "outside"


STATUSES = ("within", "explained", "outside")


def explain(row: Row, explains: bool, explanation: str, evidence: dict[str, Any]) -> Row:
    """Attach computed evidence to ``row``; an outside row becomes explained when ``explains``.

    A row within its tolerance keeps that status (the evidence is shown beside it).
    """
    row.explanation = explanation
    row.evidence = dict(evidence)
    row.explained = bool(explains) and not row.within
    return row


def half_unit(printed: str) -> float:
    """Half a unit of the last printed digit of ``printed`` ('0.0205' -> 5e-5)."""
    exponent = Decimal(printed).as_tuple().exponent
    if not isinstance(exponent, int):  # 'n', 'N', 'F': NaN, sNaN, infinity
        raise ValueError(f"printed must be a finite decimal number, got {printed!r}")
    return 0.5 * 10.0 ** exponent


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
    large = np.asarray(default_demand("large").angle(t))
    small = np.asarray(default_demand("small").angle(t))
    x, y = scan_point(large, small, DEFAULT_RANGE_M, DEFAULT_MIRROR_DISTANCE_M)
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
        row.within = bool(all(abs(d) <= half_unit(p) * (1 + 1e-9) for d, p in zip(diffs, printed, strict=True)))
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------------- section 3


def model_rows() -> list[Row]:
    """Matrices, transfer functions, second-order figures, eigenvalues and Bode amplitudes."""
    rows: list[Row] = []
    for m in STATE_MATRICES:
        model = linear_model(m.mirror, m.design, m.order)
        for (i, j), printed in m.a.items():
            rows.append(printed_row(m.section, f"A[{i + 1},{j + 1}] of the {m.mirror} mirror, {m.design}, order {m.order}", printed,
                                    float(model.A[i, j]), "SI", "state matrix from the report's parameters"))
        for idx, printed in m.b.items():
            rows.append(printed_row(m.section, f"B[{idx + 1}] of the {m.mirror} mirror, {m.design}, order {m.order}", printed,
                                    float(model.B[idx]), "SI", "input matrix"))
    for sec, mirror, design, order, k_printed, den in TRANSFER_FUNCTIONS:
        k, coef = transfer_function(linear_model(mirror, design, order))
        unit = "rad/(V s)" if design == "c0" else "rad/V"
        rows.append(printed_row(sec, f"K of the {mirror} mirror, {design}, order {order}", k_printed, k, unit,
                                "transfer-function gain in the report's normalisation"))
        for n, printed in enumerate(den):
            rows.append(printed_row(sec, f"a{n} of the {mirror} mirror, {design}, order {order}", printed, coef[n],
                                    f"s^{len(coef) - 1 - n}", "denominator coefficient, lowest non-zero one normalised to 1"))
    for mirror, (sec, figures) in SECOND_ORDER_FIGURES.items():
        f = second_order_figures(linear_model(mirror, "nominal", 2))
        values = {"T": (f.time_constant_s, "s"), "xi": (f.damping_ratio, "1"), "omega": (f.natural_frequency_rad_s, "rad/s"),
                  "wR": (f.resonance_frequency_rad_s, "rad/s"), "fR": (f.resonance_frequency_hz, "Hz")}
        for key, printed in figures.items():
            rows.append(printed_row(sec, f"{key} of the simplified {mirror} mirror model", printed, values[key][0], values[key][1],
                                    "second-order form K/(T^2 p^2 + 2 T xi p + 1), resonance omega sqrt(1 - 2 xi^2)"))
    for sec, mirror, design, order, re_p, im_p in EIGENVALUES:
        ev = linear_model(mirror, design, order).eigenvalues()
        seen = set()
        for n, (value, rp, ip) in enumerate(zip(ev, re_p, im_p, strict=True)):
            if (rp, ip) in seen:
                continue  # a conjugate pair is one claim
            seen.add((rp, ip))
            rows.append(printed_row(sec, f"eigenvalue {n + 1} of the {mirror} mirror, {design}, order {order}: real part", rp,
                                    float(value.real), "1/s", "eigenvalues of A"))
            if ip is not None:
                rows.append(printed_row(sec, f"eigenvalue {n + 1} of the {mirror} mirror, {design}, order {order}: |imag part|",
                                        ip, abs(float(value.imag)), "rad/s", "eigenvalues of A"))
    return rows + bode_rows()


def printed_transfer_function(mirror: str, design: str, order: int) -> tuple[float, tuple[float, ...]]:
    """``(K, (a0, ..., an))`` as the report prints them, with the unprinted normalised coefficient 1."""
    for _sec, m, d, o, k, den in TRANSFER_FUNCTIONS:
        if (m, d, o) == (mirror, design, order) and den:
            if design == "c0":
                return float(k), tuple(float(a) for a in den) + (1.0, 0.0)
            return float(k), tuple(float(a) for a in den) + (1.0,)
    raise ValueError(f"the report prints no transfer function of the {mirror} mirror, {design}, order {order}")


def printed_bode_amplitude(mirror: str, design: str, order: int, omega_rad_s: float) -> float:
    """``|W(j omega)|`` (rad/V) of the transfer function as printed, ``K / |a0 (j w)^n + ... + an|``."""
    k, den = printed_transfer_function(mirror, design, order)
    return float(abs(k / np.polyval(den, 1j * omega_rad_s)))


def rounds_to(value: float, printed: str) -> bool:
    """``value`` prints as ``printed`` (within half a unit of its last digit)."""
    return bool(math.isfinite(value) and abs(value - float(printed)) <= half_unit(printed) * (1 + 1e-9))


def model_choice_explanation(printed: str, linear: dict[str, float], simplified: dict[str, float]) -> tuple[bool, str]:
    """Whether ``printed`` is the simplified model's figure: all its values round to it, no linear one does."""
    explains = all(rounds_to(v, printed) for v in simplified.values()) and not any(rounds_to(v, printed) for v in linear.values())
    listed = "; ".join(f"{name} {value:.5g}{' (rounds to it)' if rounds_to(value, printed) else ''}"
                       for name, value in {**linear, **simplified}.items())
    if explains:
        return True, f"the printed {printed} is the simplified (order-2) model's, not the order-3 one's: {listed}"
    return False, f"neither model alone gives the printed {printed}: {listed}"


def bode_evidence(mirror: str, omega_rad_s: float) -> dict[str, float]:
    """``|W(j omega)|`` (rad/V) of both model orders, from the project's models and from the report's printed transfer functions."""
    out = {}
    for order in (3, 2):
        coefficients = "a0..a2" if order == 3 else "a0, a1"
        out[f"order {order}, project model"] = abs(frequency_response(linear_model(mirror, "nominal", order), omega_rad_s))
        out[f"order {order}, report's printed K and {coefficients}"] = printed_bode_amplitude(mirror, "nominal", order, omega_rad_s)
    return out


def bode_rows() -> list[Row]:
    """3.4.4: Bode amplitudes at the driving frequency and the steady amplitudes under 5 V.

    The large mirror's figures are printed per model. The small mirror's are printed once: both
    orders get a row, each with the evidence of which model the printed figure comes from (the
    project's models and the report's own printed transfer functions, evaluated independently).
    """
    rows: list[Row] = []
    for mirror, (freq, w_linear, w_simplified, amplitude) in BODE_AMPLITUDES.items():
        omega = 2 * math.pi * freq
        w_claim = f"|W(j 2 pi {freq:g})| of the {mirror} mirror"
        a_claim = f"steady amplitude of the {mirror} mirror under 5 V at {freq:g} Hz"

        # This iteration's mirror, bound as defaults (the rows are made within the iteration).
        def w_row(order: int, printed: str, suffix: str, *, w_claim: str = w_claim, mirror: str = mirror,
                  omega: float = omega) -> Row:
            return printed_row("3.4.4", f"{w_claim}, {suffix}", printed,
                               abs(frequency_response(linear_model(mirror, "nominal", order), omega)), "rad/V", "Bode amplitude")

        def a_row(order: int, suffix: str, *, a_claim: str = a_claim, amplitude: str = amplitude, mirror: str = mirror,
                  omega: float = omega) -> Row:
            return printed_row("3.4.4", a_claim + suffix, amplitude,
                               math.degrees(steady_amplitude(linear_model(mirror, "nominal", order), omega, 5.0)), "deg",
                               "5 |W| in degrees")

        if w_simplified is not None:
            rows += [w_row(3, w_linear, "order 3"), w_row(2, w_simplified, "simplified"), a_row(3, "")]
            continue
        w_values = bode_evidence(mirror, omega)
        a_values = {name: 5.0 * math.degrees(value) for name, value in w_values.items()}
        for order in (3, 2):
            for row, printed, values in ((w_row(order, w_linear, f"order {order}"), w_linear, w_values),
                                         (a_row(order, f", order {order}"), amplitude, a_values)):
                linear = {k: v for k, v in values.items() if k.startswith("order 3")}
                simplified = {k: v for k, v in values.items() if k.startswith("order 2")}
                explains, text = model_choice_explanation(printed, linear, simplified)
                rows.append(explain(row, explains, text, values))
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
        def held_step(t: float, level: float = breakaway + u0) -> float:  # this iteration's level, bound as a default
            return level

        run = _drive(StickSlipPlant(model, FRICTION_TC_NM), held_step, 1.0, 1e-4)
        ratio = math.degrees(run["angle"][-1]) / u0
        row = printed_row("3.5", f"phi(inf) = {STICK_SLIP_STEADY_GAIN_DEG_PER_V} u0 for u0 = {u0:g} V",
                          STICK_SLIP_STEADY_GAIN_DEG_PER_V, ratio, "deg/V", definition)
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
    cases = []
    for table in POSITIONING_TABLES:
        # Table 3's 3rd-order solution with the digits of the text (more than the table's).
        text = table.label == "Table 3, 3rd order"
        cases.append((f"{table.section}, {table.label.split(',')[0]}", table.mirror, table.design, table.order, table.u0_v,
                      table.target_deg, list(TABLE_3_TEXT_INTERVALS if text else table.intervals), table.total))
    for sec, mirror, design, order, u0, phi_deg, intervals, total in cases:
        model = linear_model(mirror, design, order)
        target = np.zeros(order)
        target[0] = math.radians(phi_deg)  # the literal [phi_f, 0, 0] target (model-facts)
        plan = time_optimal_plan(model, np.zeros(order), target, -u0, u0)
        d = (f"exact bang-bang plan of the {design} order-{order} model from 0 to [{phi_deg} deg, 0{', 0' if order == 3 else ''}], "
             f"|u| <= {u0:g} V, first interval at +u0")
        values = [plan.intervals_s[n] if n < len(plan.intervals_s) else float("nan") for n in range(len(intervals))]
        labels = [f"interval {n + 1}" for n in range(len(intervals))] + ["total time"]
        for label, printed, value in zip(labels, intervals + [total], values + [plan.total_time_s], strict=True):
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


# "(very) close to the time-optimal transition": within this fraction of the plan's total time
# (arrival candidates) or of the step (distance from the plan's trajectory).
CLOSE_FRACTION = 0.1
PRIMARY_ARRIVAL = "first within 0.01 deg"  # a key of undefined_figures.transition_candidates


def _listed(candidates: dict[str, Any], fmt: Callable[[str, Any], str]) -> str:
    return "; ".join(fmt(name, value) for name, value in candidates.items())


def transition_explanation(total_time_s: float, step_deg: float, candidates: dict[str, float | None]) -> tuple[bool, str]:
    """Whether a candidate other than the primary arrival time puts the loop 'close' to the plan, and the list."""
    def holds(name: str, value: float | None) -> bool:
        if value is None or not math.isfinite(value):
            return False
        if name == "largest |angle - plan angle|":
            return value <= CLOSE_FRACTION * abs(step_deg)
        return abs(value - total_time_s) <= CLOSE_FRACTION * total_time_s

    def fmt(name: str, value: float | None) -> str:
        shown = "never" if value is None else (f"{value:.4g} deg" if name.endswith("plan angle|") else f"{value * 1e3:.4g} ms")
        return f"{name} {shown} ({'holds' if holds(name, value) else 'no'})"

    others = [n for n, v in candidates.items() if n != PRIMARY_ARRIVAL and holds(n, v)]
    bounds = (f"{CLOSE_FRACTION:.0%} of the plan's {total_time_s * 1e3:.4g} ms for the times, "
              f"of the {abs(step_deg):g} deg step for the distance")
    text = f"candidates ({bounds}): {_listed(candidates, fmt)}"
    return bool(others), (f"explained by {', '.join(others)}; " if others else "no candidate holds; tried ") + text


def printed_candidates_explanation(printed: str, candidates: dict[str, float], unit: str,
                                   tolerance: float | None = None) -> tuple[bool, str]:
    """Whether any candidate value matches ``printed`` within ``tolerance`` (default: its rounding), and the list."""
    tol = half_unit(printed) if tolerance is None else tolerance
    ok = {n: bool(math.isfinite(v) and abs(v - float(printed)) <= tol * (1 + 1e-9)) for n, v in candidates.items()}
    matches = [n for n in candidates if ok[n]]
    nearest = min(candidates, key=lambda n: abs(candidates[n] - float(printed)) if math.isfinite(candidates[n]) else math.inf)
    listed = _listed(candidates, lambda n, v: f"{n} {v:.4g}")
    if matches:
        return True, f"matched within +/-{tol:g} {unit} by {', '.join(matches)}; candidates: {listed}"
    return False, (f"no candidate within +/-{tol:g} {unit} (nearest: {nearest} {candidates[nearest]:.4g}); "
                   f"tried {len(candidates)}: {listed}")


def positioning_rows(quick: bool) -> list[Row]:
    """4.2.3.1 and 5.1.2.1: closed-loop positioning at 1 ms vs the time-optimal transition."""
    from scan_nodes.analysis.metrics import stick_phases
    from scan_nodes.analysis.undefined_figures import (
        OSCILLATION_WINDOWS_S,
        oscillation_candidates,
        transition_candidates,
        window_label,
    )

    # The window the rows always used: the last 0.15 s of the 0.3 s record.
    primary_oscillation = f"largest |angle - demand| {window_label(*OSCILLATION_WINDOWS_S[-1])}"
    rows: list[Row] = []
    duration = 0.3
    for sec, mirror, phi, wording in (("4.2.3.1, Figures 43-46", "large", 8.35, "very close"),
                                      ("5.1.2.1, Figures 63-66", "small", 3.57, "close")):
        traces = {}
        model = linear_model(mirror, "c0", 3)
        for u0 in (10.0, 20.0):
            plan = time_optimal_plan(model, np.zeros(3), [math.radians(phi), 0, 0], -u0, u0)
            tf = plan.total_time_s
            for friction in (0.0, FRICTION_TC_NM):
                tr = _run(mirror, _scenario(mirror, u0, CONTROL_1MS_S, CONTROL_1MS_S, friction, constant_deg=phi), duration)
                traces[(u0, friction)] = tr
                candidates = transition_candidates(tr, duration, phi, model, plan)
                label = "with friction" if friction else "linear"
                row = tolerance_row(
                    sec, f"{mirror}, u0 = {u0:g} V, {label}: closed loop '{wording}' to the time-optimal transition", tf,
                    candidates[PRIMARY_ARRIVAL], CLOSE_FRACTION * tf, "s",
                    "1 ms control with prediction; first instant within 0.01 deg of the demand vs the plan's total time",
                    f"'{wording}' read as within {CLOSE_FRACTION:.0%} of the transition time")
                explains, text = transition_explanation(tf, phi, candidates)
                rows.append(explain(row, explains, text, candidates))
                if friction:
                    rows.append(equal_row(sec, f"{mirror}, u0 = {u0:g} V, with friction: only one sticking phase, at the beginning", 1,
                                          len(stick_phases(tr.t, tr.stuck)), "count", "runs of stuck plant samples over 0.3 s"))
        if mirror == "small":
            d = "1 ms control, linear plant; largest |angle - demand| (deg) and |velocity| (deg/s) over 0.15-0.3 s"
            for u0, vel_printed in SMALL_MIRROR_OSCILLATION_VELOCITY_DEG_S.items():
                vel = float(vel_printed)
                tr, tr_f = traces[(u0, 0.0)], traces[(u0, FRICTION_TC_NM)]
                steady = tr.t >= 0.15
                oscillations = oscillation_candidates(tr, phi)
                amp = oscillations[primary_oscillation]
                row = tolerance_row("5.1.2.1", f"small, u0 = {u0:g} V, linear: steady oscillation 'around {SMALL_MIRROR_OSCILLATION_DEG} deg'",
                                    float(SMALL_MIRROR_OSCILLATION_DEG), amp,
                                    half_unit(SMALL_MIRROR_OSCILLATION_DEG), "deg", d,
                                    "'around 0.5' read as what prints as 0.5: half a unit of its last printed digit")
                explains, text = printed_candidates_explanation(SMALL_MIRROR_OSCILLATION_DEG, oscillations, "deg")
                rows.append(explain(row, explains, text, oscillations))
                v = float(np.max(np.abs(np.degrees(tr.velocity[steady]))))
                rows.append(tolerance_row("5.1.2.1", f"small, u0 = {u0:g} V, linear: velocity oscillation {vel:g} deg/s", vel, v, 0.5 * vel,
                                          "deg/s", d, "'around' read as +/- 50 %"))
                amp_f = float(np.max(np.abs(np.degrees(tr_f.angle[tr_f.t >= 0.15]) - phi)))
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
    for u0, printed in LARGE_MIRROR_TRACKING.items():
        b_1_vs_dual, steady_dual_vs_4 = float(printed[0]), float(printed[2])
        max_dual_vs_4 = printed[1]
        one = _run("large", _scenario("large", u0, CONTROL_1MS_S, CONTROL_1MS_S, FRICTION_TC_NM), duration)
        dual = _run("large", _scenario("large", u0, CONTROL_1MS_S, DEMAND_HOLD_S, FRICTION_TC_NM), duration)
        four = _run("large", _scenario("large", u0, CONTROL_4MS_S, DEMAND_HOLD_S, FRICTION_TC_NM), duration)
        if not (np.array_equal(one.t, dual.t) and np.array_equal(dual.t, four.t)):  # not an assert: python -O
            raise RuntimeError("the 1 ms, dual-rate and 4 ms runs must share their sample instants to be compared")
        steady = one.t >= steady_from
        d1 = np.degrees(np.abs(dual.angle - one.angle))
        d4 = np.degrees(np.abs(dual.angle - four.angle))
        base = f"large mirror, c0 with friction, u0 = {u0:g} V, sine 8.35 deg 2.5 Hz, 0-{duration:g} s; |angle difference| at 0.1 ms samples"
        rows.append(bound_row("4.2.3.2, Figures 53-54", f"u0 = {u0:g} V: max |dual 4/1 ms - 1 ms| < {b_1_vs_dual} deg", b_1_vs_dual,
                              float(np.max(d1)), "deg", base, "inequality as printed"))
        rows.append(printed_row("4.2.3.2, Figures 59-60", f"u0 = {u0:g} V: max |dual 4/1 ms - 4 ms| = {max_dual_vs_4} deg",
                                max_dual_vs_4, float(np.max(d4)), "deg", base))
        rows.append(bound_row("4.2.3.2, Figures 59-60", f"u0 = {u0:g} V: in steady sliding mode |dual - 4 ms| < {steady_dual_vs_4} deg",
                              steady_dual_vs_4, float(np.max(d4[steady])), "deg", base + f", from {steady_from} s", "inequality as printed"))
        rows.append(equal_row("4.2.3.2, Figures 47-48", f"u0 = {u0:g} V, 1 ms: only one sticking phase, at the beginning", 1,
                              len(stick_phases(one.t, one.stuck)), "count", base))
    return rows


def small_accuracy_rows(quick: bool) -> list[Row]:
    """5.1.2.2: the small mirror's undefined 'accuracy' figures against every candidate definition.

    The same runs in a quick and a full reproduction (the small mirror's loop is cheap): the
    candidates are ``analyze``'s metrics over the windows of the report's small-mirror figures
    (see :mod:`scan_nodes.analysis.undefined_figures`).
    """
    from scan_nodes.analysis.undefined_figures import ACCURACY_WINDOWS_S, accuracy_candidates, window_label

    # The row's own value: peak excess over the project's steady window (model-facts: the closest
    # candidate found for 0.0217 deg); the other candidates may explain the row.
    primary = f"peak_excess {window_label(*ACCURACY_WINDOWS_S[-1])}"
    rows: list[Row] = []
    windows = ", ".join(f"[{a:g}, {b:g}] s" for a, b in ACCURACY_WINDOWS_S)
    for label, control, demand, friction, printed in SMALL_MIRROR_ACCURACY:
        scenario = _scenario("small", 20.0, control, demand, FRICTION_TC_NM if friction else 0.0)
        candidates = accuracy_candidates(scenario)
        d = (f"u0 = 20 V, control {control * 1e3:g} ms, demand sampled {demand * 1e3:g} ms; peak_excess_deg (largest |angle| "
             f"minus 3.57 deg) over the steady window from 0.4 s of a 1.2 s record; candidates: every analyze metric over {windows}")
        row = printed_row("5.1.2.2, Figures 68-72", f"small mirror accuracy, {label} = {printed} deg", printed,
                          candidates[primary], "deg", d)
        row.tolerance_reason = ("the report does not define 'accuracy': a candidate must print as the figure "
                                "(half a unit of its last digit)")
        explains, text = printed_candidates_explanation(printed, candidates, "deg")
        rows.append(explain(row, explains, text, candidates))
    return rows


def _single(trace, duration: float):
    """A ClosedLoopResult-like wrapper of one mirror's trace (for run_from_closedloop)."""
    from scan_nodes.core.closedloop import ClosedLoopResult

    return ClosedLoopResult(mirrors={trace.name: trace}, scan=None, duration_s=duration, dt_s=PLANT_PERIOD_S)


# ----------------------------------------------------------------------------------- 6, 7, 8


def section6_config(duration: float, large_shift: float = 0.0, small_shift: float = 0.0, *, control_large: float = CONTROL_4MS_S,
                    control_small: float = CONTROL_1MS_S) -> ScenarioConfig:
    """The section-6 system: large 4 ms, small dual rate 4/1 ms, u0 = 20 V, friction, demand held 4 ms."""
    return ScenarioConfig(
        mirrors={
            "large": _scenario("large", 20.0, control_large, DEMAND_HOLD_S, FRICTION_TC_NM, shift_deg=large_shift),
            "small": _scenario("small", 20.0, control_small, DEMAND_HOLD_S, FRICTION_TC_NM, shift_deg=small_shift),
        },
        duration_s=duration,
    )


LEAD_TOLERANCE_DEG = 0.05


def matching_readings(study: dict[str, list[Any]], printed: dict[str, str], attribute: str = "lead_deg",
                      tolerance_deg: float = LEAD_TOLERANCE_DEG) -> list[Any]:
    """The readings whose ``attribute`` is within ``tolerance_deg`` of the printed lead for every mirror."""
    by_reading: dict[Any, list[bool]] = {}
    for mirror, results in study.items():
        for r in results:
            value = getattr(r, attribute)
            by_reading.setdefault(r.reading, []).append(bool(math.isfinite(value) and abs(value - float(printed[mirror])) <= tolerance_deg))
    return [reading for reading, ok in by_reading.items() if len(ok) == len(study) and all(ok)]


def lead_rows() -> tuple[list[Row], dict[str, list[Any]]]:
    """7.2: the printed leads against the automatic lead, explained by the reading that reproduces both.

    The evidence is :func:`scan_nodes.analysis.lead_readings.lead_study` of each mirror's 0.1 ms
    loop: every reading's synchronising lead and open delay. A row is explained only by a reading
    that gives both mirrors' printed leads within the tolerance (one method for both).
    """
    from scan_nodes.analysis.lead_readings import lead_study

    study = {mirror: lead_study(_scenario(mirror, 20.0, CONTROL_0_1MS_S, DEMAND_HOLD_S, FRICTION_TC_NM)) for mirror in PHASE_LEADS_7_2}
    matches = matching_readings(study, PHASE_LEADS_7_2)
    open_matches = matching_readings(study, PHASE_LEADS_7_2, "open_delay_deg")
    # How far the best non-matching reading is from reproducing both leads: what the tolerance must separate.
    readings = [r.reading for r in next(iter(study.values()))]  # a list: deterministic order, unlike a set
    miss = {reading: max(abs(r.lead_deg - float(PHASE_LEADS_7_2[m])) for m, results in study.items() for r in results
                         if r.reading == reading) for reading in readings}
    runner_up = min((reading for reading in miss if reading not in matches), key=lambda reading: miss[reading])
    rows = []
    for mirror, printed in PHASE_LEADS_7_2.items():
        results = study[mirror]
        auto = next(r for r in results if r.reading.is_automatic and r.reading.friction)
        by_reading = {r.reading: r for r in results}
        evidence = {f"lead, {r.reading.label}": r.lead_deg for r in results}
        evidence.update({f"open delay, {r.reading.label}": r.open_delay_deg for r in results})
        alone = [r for r in results if r.reading not in matches and abs(r.lead_deg - float(printed)) <= LEAD_TOLERANCE_DEG]
        found = "; ".join(f"{m.label} (lead {by_reading[m].lead_deg:.3f} deg, fixed-point residual {by_reading[m].residual_deg:+.3f}, "
                          f"standard error {by_reading[m].standard_error_deg:.3f}; {by_reading[m].open_delay_deg:.3f} deg measured "
                          "without a lead)" for m in matches)
        if matches:
            text = (f"of {len(results)} readings, {'only one gives' if len(matches) == 1 else f'{len(matches)} give'} both mirrors' "
                    f"printed leads within {LEAD_TOLERANCE_DEG} deg: {found}")
        else:
            text = f"none of {len(results)} readings gives both mirrors' printed leads within {LEAD_TOLERANCE_DEG} deg (tried: see the lead table)"
        if alone:
            text += "; for this mirror alone also " + "; ".join(f"{r.reading.label} ({r.lead_deg:.3f})" for r in alone)
        text += (f"; the {'next' if matches else 'nearest'} reading for both mirrors, {runner_up.label}, misses one printed lead "
                 f"by {miss[runner_up]:.3f} deg; measured without a lead, "
                 f"{', '.join(m.label for m in open_matches) or 'no reading'} gives both within {LEAD_TOLERANCE_DEG} deg; "
                 f"the automatic lead fits the phase: {auto.lead_deg:.3f} deg")
        errors = [by_reading[m].standard_error_deg for m in matches]
        reason = (f"{LEAD_TOLERANCE_DEG} deg: about 2 standard errors of the matching measurement over 1.6 s of steady output "
                  f"(here {max(errors):.3f} deg)" if errors else f"{LEAD_TOLERANCE_DEG} deg, to tell the readings apart")
        reason += (f"; the next reading misses by {miss[runner_up]:.2f} deg; the former 1 deg hid the "
                   f"{abs(auto.lead_deg - float(printed)):.2f} deg between the fitted phase and the report")
        row = tolerance_row(
            "7.2, Figures 90, 92", f"phase shift of the {mirror} mirror at 0.1 ms control = {printed} deg", float(printed),
            auto.lead_deg, LEAD_TOLERANCE_DEG, "deg",
            "auto_phase_shift_deg: closed loop alone, u0 = 20 V, 0.1 ms control, demand held 4 ms, friction; steady "
            "output's fitted phase brought to the ideal one by root finding", reason)
        rows.append(explain(row, bool(matches), text, evidence))
    return rows, study


def lead_table(study: dict[str, list[Any]]) -> list[dict[str, Any]]:
    """The lead study as rows: per reading, each mirror's lead, residual, standard error and open delay (deg)."""
    table: dict[Any, dict[str, Any]] = {}
    for mirror, results in study.items():
        for r in results:
            entry = table.setdefault(r.reading, {"reading": r.reading.label})
            entry[f"{mirror} lead"] = r.lead_deg
            entry[f"{mirror} residual"] = r.residual_deg
            entry[f"{mirror} standard error"] = r.standard_error_deg
            entry[f"{mirror} open delay"] = r.open_delay_deg
    return list(table.values())


def phase_and_transition_rows(quick: bool, out_dir: Path | None) -> tuple[list[Row], dict[str, Any]]:
    """7.2 phase shifts (automatic vs printed) and the '< 0.2 s' transition claims of 6, 7.1, 7.2, 8."""
    from scan_nodes.analysis.report import analyze_run
    from scan_nodes.core.phaselead import auto_phase_shift_deg

    rows: list[Row] = []
    extras: dict[str, Any] = {}
    iters = 2 if quick else 8
    lead_study_rows, study = lead_rows()
    rows += lead_study_rows
    shifts = {mirror: next(r.lead_deg for r in results if r.reading.is_automatic and r.reading.friction)
              for mirror, results in study.items()}
    extras["lead_readings"] = lead_table(study)
    duration = 1.0 if quick else 2.0
    # 7.2 with the report's own shifts.
    for mirror, bound in (("large", 0.2), ("small", 0.1)):
        printed = float(PHASE_LEADS_7_2[mirror])
        tr = _run(mirror, _scenario(mirror, 20.0, CONTROL_0_1MS_S, DEMAND_HOLD_S, FRICTION_TC_NM, shift_deg=printed), duration)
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
            rows.append(bound_row(sec, f"{label}: {mirror} mirror transition to steady tracking in less than {TRANSITION_TIME_BOUND_S} s",
                                  float(TRANSITION_TIME_BOUND_S),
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


def run_reproduction(quick: bool = False, out_dir: str | Path | None = None,
                     should_stop: Callable[[], bool] = lambda: False) -> tuple[list[Row], dict[str, Any]]:
    """Every claim; ``quick`` shortens the closed-loop runs (same claims, less settling).

    ``should_stop`` is asked between the groups of claims (a signal came): the rows so far are returned.
    """
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    groups: list[Callable[[], list[Row]]] = [
        table_2_rows, model_rows, lambda: friction_rows(quick), table_rows, lambda: positioning_rows(quick),
        lambda: large_tracking_rows(quick), lambda: small_accuracy_rows(quick),
    ]
    rows: list[Row] = []
    for group in groups:
        if should_stop():
            return rows, {}
        rows += group()
    if should_stop():
        return rows, {}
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


def status_counts(rows: list[Row]) -> dict[str, int]:
    """How many rows are within, explained and outside."""
    return {status: sum(r.status == status for r in rows) for status in STATUSES}


def counts_line(rows: list[Row]) -> str:
    c = status_counts(rows)
    return f"{c['within']} within their tolerance, {c['explained']} explained, {c['outside']} outside, of {len(rows)} claims."


def _lead_table_markdown(table: list[dict[str, Any]]) -> list[str]:
    keys = [k for k in table[0] if k != "reading"]
    lines = ["## Section 7.2: the phase leads under each reading", "",
             "Lead: the fixed point 'lead = delay measured with it applied' (residual: delay minus lead); open delay: "
             "measured without a lead; standard error over the steady window's zero crossings or periods; all in deg. "
             "Against the demand sinusoid the lead is the one that puts the output in phase with the ideal sinusoid, "
             "and the open delay is the lag behind it. At the 4 ms demand instants the held demand is the demand's own "
             "samples, so the two fitted readings at 4 ms coincide.", "",
             "| reading | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    lines += ["| " + row["reading"] + " | " + " | ".join(f"{row[k]:.3f}" for k in keys) + " |" for row in table]
    return lines


def format_markdown(rows: list[Row], extras: dict[str, Any] | None = None, quick: bool = False) -> str:
    """The rows as a markdown table with the three counts, then the lead study and the extras."""
    lines = [f"# Reproduction of the report's claims{' (quick run)' if quick else ''}", "", counts_line(rows), "",
             "| section | claim | report | project | unit | difference | tolerance | status | definition | explanation |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    esc = lambda text: str(text).replace("|", "\\|")  # noqa: E731 -- a literal | would end the cell
    for r in rows:
        tol = {"lt": "< bound", "eq": "equal"}.get(r.comparison, _fmt(r.tolerance))
        status = r.status if r.status != "outside" else "**outside**"
        lines.append(f"| {esc(r.section)} | {esc(r.claim)} | {_fmt(r.report)} | {_fmt(r.project)} | {r.unit} | {_fmt(r.difference)} | "
                     f"{tol} | {status} | {esc(r.definition)} | {esc(r.explanation)} |")
    extras = dict(extras or {})
    table = extras.pop("lead_readings", None)
    if table:
        lines += [""] + _lead_table_markdown(table)
    if extras:
        lines += ["", "## Extras", "", "```json", json.dumps(extras, indent=2, default=float), "```"]
    return "\n".join(lines) + "\n"


def rows_json(rows: list[Row]) -> list[dict[str, Any]]:
    """Each row as a JSON-ready dict: its fields, ``status`` and ``explanation`` (non-finite numbers as null)."""
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return v

    out = []
    for r in rows:
        d = {k: clean(v) for k, v in asdict(r).items() if k != "explained"}
        d["status"] = r.status
        out.append(d)
    return out
