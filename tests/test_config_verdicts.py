"""One verdict per value: each core configuration refuses exactly what the parameter table refuses.

For every parameter a core configuration declares (``core/params.py``: the only place a bound
lives), values just inside and just outside each bound, and a value outside the choices, are
given to the table (:meth:`Param.check`) and to the configuration built with that one value
changed: both accept or both refuse. Issue 17: ``DemandConfig('sine', 40.0, 2.5)`` was accepted
by the core where the table refuses amplitudes outside [-30, 30] deg, and
``ControllerConfig(control_period_s=0.5)`` where the table's bound is 0.1 s.

Each configuration keeps its rules between fields; the base values below put every field's
range clear of them (a constant demand for any frequency; ``tie_s`` below the longest control
period; a stiffness with a design that uses it).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest

from scan_nodes.core.controller import ControllerConfig
from scan_nodes.core.demand import DemandConfig
from scan_nodes.core.geometry import GeometryConfig
from scan_nodes.core.nodeparams import RecorderConfig
from scan_nodes.core.params import BOOL, FLOAT, INT, STRING, STRING_LIST, Param, ParameterError, declared
from scan_nodes.core.plant import PlantConfig

# Base values of each configuration: clear of its rules between fields for every tested value.
BASES: dict[type, dict[str, Any]] = {
    DemandConfig: {"waveform": "constant", "amplitude_deg": 10.0, "frequency_hz": 10.0},
    ControllerConfig: {"control_period_s": 0.1, "tie_s": 0.0},
    PlantConfig: {"design": "nominal", "mirror": "large"},
    GeometryConfig: {},
    RecorderConfig: {},
}
# A relative step that moves a bound's value to the other side (bounds are of order 1e-5..1e3).
STEP = 1e-9


def probes(p: Param) -> Iterator[tuple[str, Any]]:
    """``(what, value)``: values on both sides of each of ``p``'s limits."""
    if p.type == BOOL:
        yield "true", True
        yield "a number", 1
    elif p.type in (STRING, STRING_LIST) or p.choices:
        for choice in p.choices:
            yield f"choice {choice!r}", (choice,) if p.type == STRING_LIST else choice
        yield "outside the choices", ("nonesuch",) if p.type == STRING_LIST else ("nonesuch" if p.type == STRING else 12345)
    if p.type in (FLOAT, INT) and not p.choices:
        for bound, side in ((p.low, -1), (p.high, +1)):
            if bound is None:
                continue
            delta = max(abs(bound), 1.0) * STEP
            yield f"at {bound:g}", float(bound)
            yield f"inside {bound:g}", float(bound) - side * delta
            yield f"outside {bound:g}", float(bound) + side * delta
        yield "not finite", math.nan
    if p.type == FLOAT:
        yield "a text", "1.0"


CASES = [(cls, p, what, value) for cls in BASES for p in declared(cls) for what, value in probes(p)]


def verdict(call) -> bool:
    try:
        call()
    except ParameterError:
        return False
    return True


@pytest.mark.parametrize(("cls", "p", "what", "value"), CASES,
                         ids=[f"{c.__name__}.{p.name}-{w}" for c, p, w, _ in CASES])
def test_the_configuration_refuses_exactly_what_the_table_refuses(cls: type, p: Param, what: str, value: Any) -> None:
    table = verdict(lambda: p.check(value))
    config = verdict(lambda: cls(**{**BASES[cls], p.name: value}))
    assert config == table, f"{cls.__name__}({p.name}={value!r}): table {'accepts' if table else 'refuses'}, " \
                            f"configuration {'accepts' if config else 'refuses'}"


def test_every_configuration_declares_parameters() -> None:
    assert all(declared(cls) for cls in BASES)
    assert len(CASES) > 200


def test_the_issues_two_examples_are_refused_in_the_tables_words() -> None:
    with pytest.raises(ParameterError, match=r"amplitude_deg must be a number in \[-30, 30\] deg, got 40.0"):
        DemandConfig("sine", 40.0, 2.5)
    with pytest.raises(ParameterError, match=r"control_period_s must be a number in \[1e-05, 0.1\] s, got 0.5"):
        ControllerConfig("large", control_period_s=0.5)


def test_rules_between_fields_stay_with_the_configuration() -> None:
    with pytest.raises(ParameterError, match="frequency_hz must be > 0 Hz for a sine demand"):
        DemandConfig("sine", 10.0, 0.0)
    DemandConfig("constant", 10.0, 0.0)
    with pytest.raises(ParameterError, match=r"tie_s must be < control_period_s"):
        ControllerConfig(control_period_s=1e-3, tie_s=2e-3)
    with pytest.raises(ParameterError, match="prediction must be False when computation_delay is False"):
        ControllerConfig(prediction=True, computation_delay=False)
