"""The core's parameter table: typing as rcl types values, refusals in one sentence, exact round trips.

Independent values: rcl's own rules written out case by case (checked against rcl itself in
test_run_description.py), hand-written refusals, and PyYAML (YAML 1.1) as a second reader of
what :func:`format_value` writes.
"""

from __future__ import annotations

import math
import random

import pytest
import yaml

from scan_nodes.core.controller import BANG_TIE_S, ControllerConfig
from scan_nodes.core.demand import DEMAND_SAMPLE_PERIOD_S, REPORT_DEMANDS, DemandConfig
from scan_nodes.core.geometry import DEFAULT_MIRROR_DISTANCE_M, DEFAULT_RANGE_M
from scan_nodes.core.nodeparams import GRAPH_TOPICS, NODE_KINDS, build_config, node_params
from scan_nodes.core.params import (
    FLOAT,
    INT,
    Param,
    ParameterError,
    declared,
    did_you_mean,
    format_value,
    parse_scalar,
)
from scan_nodes.core.stickslip import DEFAULT_FRICTION_TC_NM


@pytest.mark.parametrize("text, value", [
    ("1e1", 10.0), ("1.0e-05", 1e-05), ("-.5", -0.5), ("5.", 5.0), (".inf", math.inf), ("-.Inf", -math.inf),
    ("10", 10), ("+3", 3), ("0x10", 16), ("010", 8),  # C strtol with base 0
    ("true", True), ("yes", True), ("y", True), ("Off", False),
    ("1_0", "1_0"), ("sine", "sine"), ("auto", "auto"), ("1e", "1e"),
])
def test_plain_scalars_are_typed_as_rcl_types_them(text: str, value: object) -> None:
    got = parse_scalar(text)
    assert type(got) is type(value) and got == value, (text, got)


def test_quoted_scalars_are_strings() -> None:
    assert parse_scalar("10", quoted=True) == "10" and parse_scalar("true", quoted=True) == "true"


def test_nan_is_read_as_nan() -> None:
    assert math.isnan(parse_scalar(".nan")) and math.isnan(parse_scalar("nan"))


def test_format_value_reads_back_exactly_in_rcl_and_yaml11() -> None:
    rng = random.Random(8)
    values = [1e-05, 0.004, 1e-4, 2.0, 1e20, -3.57, 5e-07, 0.1 + 0.2] + [rng.uniform(-1e3, 1e3) * 10 ** rng.randint(-12, 12) for _ in range(500)]
    for v in values:
        text = format_value(v)
        assert parse_scalar(text) == v, text
        back = yaml.safe_load(text)
        assert isinstance(back, float) and back == v, text  # YAML 1.1 needs a dot and a signed exponent
    from scan_nodes.sim.paramfile import parse_value  # the run description's reader of -p values

    for v in (True, False, 3, "sine", "10", "yes", "a b", "x'y", 'multi\nline "quoted"', ["/clock", "/scan/point"]):
        text = format_value(v)
        assert yaml.safe_load(text) == v, text
        back = parse_value(text, "test")
        assert (list(v) if isinstance(v, list) else v) == back and type(back) is type(v), text


def test_refusals_say_what_is_allowed() -> None:
    u0 = Param("u0_v", FLOAT, 20.0, "bound", unit="V", low=0.0, high=100.0, low_open=True)
    with pytest.raises(ParameterError, match=r"^parameter u0_v must be a number in \(0, 100\] V, got 0\.0$"):
        u0.check(0.0)
    with pytest.raises(ParameterError, match=r"must be a number in \(0, 100\] V, got inf"):
        u0.check(math.inf)
    with pytest.raises(ParameterError, match=r"^large_controller\.u0_v must be"):
        u0.check("abc", label="large_controller.u0_v")
    assert u0.check(20) == 20.0 and isinstance(u0.check(20), float)  # an integer for a double
    with pytest.raises(ParameterError, match="got True"):
        u0.check(True)
    order = Param("order", INT, 3, "order", choices=(2, 3))
    with pytest.raises(ParameterError, match="must be one of 2, 3, got 2.5"):
        order.check(2.5)
    lead = declared(DemandConfig, ["phase_shift_deg"])[0]
    assert lead.check("auto", words=True) == "auto"
    with pytest.raises(ParameterError, match=r"\[-360, 360\] deg or 'auto'"):
        lead.check("auto")  # a node takes only a number


def test_did_you_mean_names_the_closest() -> None:
    assert did_you_mean("u0", ["u0_v", "order", "aim"]) == "; did you mean u0_v?"
    assert did_you_mean("zzz", ["u0_v"]) == ""


def test_the_report_facts_are_the_tables_defaults() -> None:
    # Each against the report's number (model-facts): T_C = 0.1 N m, e = 0.30 m, R = 200 m, 4 ms, 0.5 us.
    table = {kind: {p.name: p.default for p in node_params(kind, "large")} for kind in NODE_KINDS}
    assert table["plant"]["friction_tc_nm"] == DEFAULT_FRICTION_TC_NM == 0.1
    assert table["scan_geometry"]["mirror_distance_m"] == DEFAULT_MIRROR_DISTANCE_M == 0.30
    assert table["scan_geometry"]["range_m"] == DEFAULT_RANGE_M == 200.0
    assert table["scan_geometry"]["period_s"] == table["demand_generator"]["sample_period_s"] == DEMAND_SAMPLE_PERIOD_S == 0.004
    assert table["controller"]["tie_s"] == BANG_TIE_S == 0.5e-6
    assert table["plant"]["inertia_kg_m2"] == 4.9e-3 and node_params("plant", "small")[8].default == 0.7e-3  # sections 3.4.1, 3.3
    demand = {p.name: p.default for p in node_params("demand_generator")}
    assert (demand["large.waveform"], demand["large.amplitude_deg"], demand["large.frequency_hz"]) == ("cosine", 8.35, 2.5)
    assert (demand["small.waveform"], demand["small.amplitude_deg"], demand["small.frequency_hz"]) == ("sine", -3.57, 20.0)
    assert REPORT_DEMANDS["small"]["amplitude_deg"] == -3.57
    assert tuple(table["recorder"]["topics"]) == GRAPH_TOPICS


def test_every_default_passes_its_own_check_and_builds_its_config() -> None:
    for kind in NODE_KINDS:
        params = node_params(kind, "small")
        values = {p.name: p.check(p.default) for p in params}
        if "mirror" in values:
            values["mirror"] = "small"  # the physical defaults asked for are the small mirror's
        build_config(kind, values)


def test_config_defaults_are_the_declared_ones() -> None:
    config = ControllerConfig()
    for p in declared(ControllerConfig):
        assert getattr(config, p.name) == p.default


def test_a_rule_between_parameters_is_refused_as_a_parameter_error() -> None:
    values = {p.name: p.default for p in node_params("controller")}
    with pytest.raises(ParameterError, match="prediction must be False when computation_delay is False"):
        build_config("controller", {**values, "computation_delay": False})
    plant = {p.name: p.default for p in node_params("plant", "large")}
    with pytest.raises(ParameterError, match="stiffness_nm_per_rad has no effect with design c0"):
        build_config("plant", {**plant, "stiffness_nm_per_rad": 3.0})
    demand = {p.name: p.default for p in node_params("demand_generator")}
    with pytest.raises(ParameterError, match=r"^small\.frequency_hz must be > 0 Hz for a sine demand"):
        build_config("demand_generator", {**demand, "small.frequency_hz": 0.0})
