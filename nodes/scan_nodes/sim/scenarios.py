"""Named scenarios: the report's experiments (sections 4-7) as graph parameters.

Every scenario runs the full graph (both mirrors); a scenario about one mirror gives the other
its report demand with the same controller settings. Defaults of the nodes are the report's
reading (model-facts): ``c0`` design, 3rd-order models, one-step prediction, ``+/- u0`` output,
stick-slip plant with ``T_C = 0.1 N m``, demand sampled every 4 ms.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from scan_nodes.sim.graph import GraphError, GraphSpec

# Phase leads of section 7: 7.1's are not printed; these reproduce its run (model-facts).
PHASE_SHIFT_7_1_DEG = {"large": 11.85, "small": 51.2}
PHASE_SHIFT_7_2_DEG = {"large": 9.58, "small": 49.11}


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    spec: GraphSpec


def _graph(
    *,
    duration_s: float,
    control_s: dict[str, float],
    u0_v: float = 20.0,
    friction_tc_nm: float = 0.1,
    demand_s: float = 0.004,
    phase_deg: dict[str, float | str] | None = None,
    waveform: dict[str, tuple[str, float]] | None = None,
    design: str = "c0",
) -> GraphSpec:
    params: dict[str, dict[str, Any]] = {"demand_generator": {"sample_period_s": demand_s}}
    for mirror in ("large", "small"):
        period = control_s[mirror]
        params[f"{mirror}_controller"] = {"control_period_s": period, "u0_v": u0_v}
        params[f"{mirror}_plant"] = {"period_s": period, "friction_tc_nm": friction_tc_nm}
        if phase_deg:
            params["demand_generator"][f"{mirror}.phase_shift_deg"] = phase_deg[mirror]
        if waveform and mirror in waveform:
            kind, amplitude = waveform[mirror]
            params["demand_generator"][f"{mirror}.waveform"] = kind
            params["demand_generator"][f"{mirror}.amplitude_deg"] = amplitude
    if design != "c0":
        params["large_controller"]["design"] = design
        params["large_plant"]["design"] = design
    return GraphSpec(params, duration_s)


def _build() -> dict[str, Scenario]:
    s: dict[str, Scenario] = {}

    def add(name: str, description: str, spec: GraphSpec) -> None:
        s[name] = Scenario(name, description, spec)

    add("section6", "section 6: large mirror controlled at 4 ms, small mirror dual rate 4/1 ms, u0 = 20 V, friction, no phase shift, 2 s",
        _graph(duration_s=2.0, control_s={"large": 0.004, "small": 0.001}))
    add("section7.1", "section 7.1: as section6 with the phase leads that reproduce Table 10 (11.85 / 51.2 deg)",
        _graph(duration_s=2.0, control_s={"large": 0.004, "small": 0.001}, phase_deg=PHASE_SHIFT_7_1_DEG))
    add("section7.2", "section 7.2: control at 0.1 ms, demand every 4 ms, phase leads 9.58 / 49.11 deg, friction, 2 s",
        _graph(duration_s=2.0, control_s={"large": 1e-4, "small": 1e-4}, phase_deg=PHASE_SHIFT_7_2_DEG))
    add("section7.2-auto", "section 7.2 with the phase leads computed automatically for this loop (phase_shift_deg: auto)",
        _graph(duration_s=2.0, control_s={"large": 1e-4, "small": 1e-4}, phase_deg={"large": "auto", "small": "auto"}))
    add("section7.1-auto", "section 6's loops with automatic phase leads (section 7.1's idea, computed rather than printed)",
        _graph(duration_s=2.0, control_s={"large": 0.004, "small": 0.001}, phase_deg={"large": "auto", "small": "auto"}))
    for u0 in (10, 20):
        constant = {"large": ("constant", 8.35), "small": ("constant", 3.57)}
        add(f"positioning-u{u0}", f"sections 4.2.3.1/5.1.2.1: positioning from rest to 8.35 / 3.57 deg, 1 ms control, u0 = {u0} V, friction",
            _graph(duration_s=0.3, control_s={"large": 0.001, "small": 0.001}, u0_v=u0, waveform=constant, demand_s=0.001))
        add(f"positioning-u{u0}-linear", f"positioning to 8.35 / 3.57 deg, 1 ms control, u0 = {u0} V, linear plants (no friction)",
            _graph(duration_s=0.3, control_s={"large": 0.001, "small": 0.001}, u0_v=u0, waveform=constant, demand_s=0.001, friction_tc_nm=0.0))
        add(f"square-u{u0}", f"section 4.2 (Figures 33-34): large mirror square wave 8.35 deg 2.5 Hz, 1 ms control, u0 = {u0} V, friction",
            _graph(duration_s=1.0, control_s={"large": 0.001, "small": 0.001}, u0_v=u0, waveform={"large": ("square", 8.35)}, demand_s=0.001))
        for label, control, demand in (("4ms", 0.004, 0.004), ("1ms", 0.001, 0.001), ("0.1ms", 1e-4, 1e-4), ("dual4-1ms", 0.001, 0.004)):
            for linear in (False, True):
                name = f"sine-{label}-u{u0}" + ("-linear" if linear else "")
                kind = "linear plants" if linear else "friction"
                add(name, f"sections 4.2.3.2/5.1.2.2: sine tracking, demand every {demand * 1e3:g} ms, control every {control * 1e3:g} ms, u0 = {u0} V, {kind}",
                    _graph(duration_s=1.0, control_s={"large": control, "small": control}, u0_v=u0, demand_s=demand,
                           friction_tc_nm=0.0 if linear else 0.1))
    add("damped-sine-1ms-u20", "section 4.1: large mirror with damping x10 (equilibrium target, shifted bounds), sine at 1 ms, u0 = 20 V, friction",
        _graph(duration_s=1.0, control_s={"large": 0.001, "small": 0.001}, demand_s=0.001, design="damped"))
    add("damped-positioning-u20", "section 4.1: large mirror with damping x10, positioning to 8.35 deg at 1 ms, u0 = 20 V, friction",
        _graph(duration_s=0.3, control_s={"large": 0.001, "small": 0.001}, demand_s=0.001, design="damped",
               waveform={"large": ("constant", 8.35), "small": ("constant", 3.57)}))
    return s


SCENARIOS: dict[str, Scenario] = _build()
DEFAULT_SCENARIO = "section7.2"


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise GraphError(f"unknown scenario {name!r}; './scanner sim --list' lists them") from None
