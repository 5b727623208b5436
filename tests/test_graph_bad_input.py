"""Bad input never gets into the graph.

Parameters: every parameter of every node, given out of range or of the wrong type, stops
the node at construction with a ParameterError naming the parameter and what is allowed.
Messages: a non-finite or out-of-range input message is rejected: the node keeps its last
valid input (its outputs equal those of a run without the bad message), logs once per topic,
and counts it (controller: ControllerStatus.rejected_inputs; every node: node.guard.rejected).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros

# (executable, parameter, bad value as -p text, fragment the message must contain: what is allowed)
BAD_PARAMETERS = [
    ("controller", "mirror", "medium", "one of large, small"),
    ("controller", "mirror", "3", "one of large, small"),
    ("controller", "design", "nominal", "one of c0, damped"),
    ("controller", "order", "4", "one of 2, 3"),
    ("controller", "order", "'3'", "one of 2, 3"),
    ("controller", "u0_v", "0.0", "(0, 100] V"),
    ("controller", "u0_v", "100.5", "(0, 100] V"),
    ("controller", "u0_v", "abc", "(0, 100] V"),
    ("controller", "control_period_s", "1e-6", "[1e-05, 0.1] s"),
    ("controller", "control_period_s", "0.2", "[1e-05, 0.1] s"),
    ("controller", "control_period_s", ".nan", "[1e-05, 0.1] s"),
    ("controller", "prediction", "3", "true or false"),
    ("controller", "computation_delay", "'yes'", "true or false"),
    ("controller", "aim", "previous", "one of"),
    ("controller", "output_rule", "round", "one of"),
    ("controller", "target_mode", "moving", "one of"),
    ("plant", "mirror", "medium", "one of large, small"),
    ("plant", "design", "stiff", "one of nominal, c0, damped"),
    ("plant", "order", "1", "one of 2, 3"),
    ("plant", "order", "2.5", "one of 2, 3"),
    ("plant", "friction_tc_nm", "-0.1", "[0, 10] N m"),
    ("plant", "friction_tc_nm", "11.0", "[0, 10] N m"),
    ("plant", "friction_tc_nm", "abc", "[0, 10] N m"),
    ("plant", "period_s", "0.0", "[1e-05, 0.1] s"),
    ("plant", "period_s", "0.5", "[1e-05, 0.1] s"),
    ("plant", "initial_angle_deg", "-31.0", "[-30, 30] deg"),
    ("plant", "initial_angle_deg", ".inf", "[-30, 30] deg"),
    ("plant", "initial_angle_deg", "true", "[-30, 30] deg"),
    ("demand_generator", "sample_period_s", "0.0", "[1e-05, 1] s"),
    ("demand_generator", "sample_period_s", "2.0", "[1e-05, 1] s"),
    ("demand_generator", "sample_period_s", "[0.004]", "[1e-05, 1] s"),
    ("demand_generator", "large.waveform", "triangle", "one of"),
    ("demand_generator", "small.waveform", "5", "one of"),
    ("demand_generator", "large.amplitude_deg", "30.5", "[-30, 30] deg"),
    ("demand_generator", "small.amplitude_deg", "-45.0", "[-30, 30] deg"),
    ("demand_generator", "large.frequency_hz", "-1.0", "[0, 500] Hz"),
    ("demand_generator", "small.frequency_hz", "501.0", "[0, 500] Hz"),
    ("demand_generator", "large.phase_shift_deg", "361.0", "[-360, 360] deg"),
    ("demand_generator", "small.phase_shift_deg", "'ten'", "[-360, 360] deg"),
    ("scan_geometry", "range_m", "0.0", "(0, 100000] m"),
    ("scan_geometry", "range_m", "1e6", "(0, 100000] m"),
    ("scan_geometry", "mirror_distance_m", "-0.3", "[0, 10] m"),
    ("scan_geometry", "mirror_distance_m", "abc", "[0, 10] m"),
    ("scan_geometry", "period_s", "0.0", "[1e-05, 1] s"),
    ("scan_geometry", "period_s", "1.5", "[1e-05, 1] s"),
    ("scan_geometry", "every_state", "2", "true or false"),
    ("recorder", "bag_path", "''", "bag_path"),
    ("recorder", "bag_path", "5", "string"),
    ("recorder", "topics", "['/nope']", "/large/state"),
    ("recorder", "topics", "[1, 2]", "list of strings"),
]


@pytest.fixture(scope="module")
def context():
    from scan_nodes.sim.inprocess import private_context

    with private_context() as ctx:
        yield ctx


def construct(context, executable: str, args: list[str]):
    from scan_nodes.sim.inprocess import node_class

    return node_class(executable)(context=context, cli_args=["--ros-args", "-r", f"__node:=t_{executable}", *args])


@pytest.mark.parametrize("executable, parameter, value, allowed", BAD_PARAMETERS,
                         ids=[f"{e}-{p}={v}" for e, p, v, _ in BAD_PARAMETERS])
def test_bad_parameter_is_refused_naming_it_and_what_is_allowed(context, tmp_path: Path, executable: str,
                                                                parameter: str, value: str, allowed: str) -> None:
    from scan_nodes.nodes.common import ParameterError

    args = ["-p", f"{parameter}:={value}"]
    if executable == "recorder" and parameter != "bag_path":
        args += ["-p", f"bag_path:={tmp_path / 'bag'}"]
    with pytest.raises(ParameterError) as caught:
        construct(context, executable, args)
    message = str(caught.value)
    assert parameter in message and allowed in message, message
    assert not (tmp_path / "bag").exists()  # a refused recorder creates no bag


def test_recorder_refuses_an_existing_bag_path(context, tmp_path: Path) -> None:
    from scan_nodes.nodes.common import ParameterError

    with pytest.raises(ParameterError, match="bag_path must not exist"):
        construct(context, "recorder", ["-p", f"bag_path:={tmp_path}"])


def timer_period_ns(node) -> int:
    (timer,) = node.timers
    return timer.timer_period_ns


def in_use_controller_at_the_upper_ends(node) -> None:
    # u0_v:=100.0, control_period_s:=1e-5, order:=2, mirror:=small
    config = node.config
    assert (config.u0_v, config.control_period_s, config.order, config.mirror) == (100.0, 1e-5, 2, "small")
    solver = node.controller.solver
    assert (solver.u_min, solver.u_max) == (-100.0, 100.0)  # the bound the plans are solved within
    assert (solver.model.mirror, solver.model.order) == ("small", 2)
    assert timer_period_ns(node) == 10_000
    topics = {s.topic_name for s in node.subscriptions} | {p.topic_name for p in node.publishers}
    assert {"/small/state", "/small/demand", "/small/command", "/small/controller_status"} <= topics


def in_use_controller_slow(node) -> None:
    # u0_v:=20.0, control_period_s:=0.1 (an integer for a double is refused: test_parameter_types)
    assert node.config.u0_v == 20.0 and isinstance(node.config.u0_v, float)
    assert node.controller.solver.u_max == 20.0
    assert timer_period_ns(node) == 100_000_000


def in_use_plant_frictionless_slow_at_the_lower_angle(node) -> None:
    # friction_tc_nm:=0.0, period_s:=0.1, initial_angle_deg:=-30.0
    assert node.plant.friction_tc_nm == 0.0
    assert node.plant.angle == math.radians(-30.0) and node.plant.velocity == 0.0
    assert node.period_s == 0.1 and timer_period_ns(node) == 100_000_000


def in_use_plant_at_the_upper_ends(node) -> None:
    # friction_tc_nm:=10.0, initial_angle_deg:=30.0, design:=nominal
    assert node.plant.friction_tc_nm == 10.0
    assert node.plant.angle == math.radians(30.0)
    assert node.plant.model.design == "nominal" and node.plant.model.mirror == "large"


def in_use_demand_at_the_ends(node) -> None:
    # sample_period_s:=1.0, large.amplitude_deg:=-30.0, small.frequency_hz:=500.0,
    # large.phase_shift_deg:=-360.0, small.waveform:=square
    large, small = node.demands["large"], node.demands["small"]
    assert (large.amplitude_deg, large.phase_shift_deg, large.sample_period_s) == (-30.0, -360.0, 1.0)
    assert (small.waveform, small.frequency_hz, small.sample_period_s) == ("square", 500.0, 1.0)
    assert timer_period_ns(node) == 1_000_000_000
    # and the samples come from them: the large mirror's cosine at t = 0 is its amplitude
    assert large.sample(0) == math.radians(-30.0)


def in_use_geometry_at_the_ends(node) -> None:
    # range_m:=100000.0, mirror_distance_m:=0.0, period_s:=1e-5, every_state:=true
    assert (node.range_m, node.mirror_distance_m, node.period_s, node.every_state) == (100_000.0, 0.0, 1e-5, True)
    assert timer_period_ns(node) == 10_000


@pytest.mark.parametrize("executable, args, in_use", [
    ("controller", ["-p", "u0_v:=100.0", "-p", "control_period_s:=1e-5", "-p", "order:=2", "-p", "mirror:=small"],
     in_use_controller_at_the_upper_ends),
    ("controller", ["-p", "u0_v:=20.0", "-p", "control_period_s:=0.1"], in_use_controller_slow),
    ("plant", ["-p", "friction_tc_nm:=0.0", "-p", "period_s:=0.1", "-p", "initial_angle_deg:=-30.0"],
     in_use_plant_frictionless_slow_at_the_lower_angle),
    ("plant", ["-p", "friction_tc_nm:=10.0", "-p", "initial_angle_deg:=30.0", "-p", "design:=nominal"],
     in_use_plant_at_the_upper_ends),
    ("demand_generator", ["-p", "sample_period_s:=1.0", "-p", "large.amplitude_deg:=-30.0", "-p", "small.frequency_hz:=500.0",
                          "-p", "large.phase_shift_deg:=-360.0", "-p", "small.waveform:=square"], in_use_demand_at_the_ends),
    ("scan_geometry", ["-p", "range_m:=100000.0", "-p", "mirror_distance_m:=0.0", "-p", "period_s:=1e-5", "-p", "every_state:=true"],
     in_use_geometry_at_the_ends),
], ids=lambda v: v.__name__.removeprefix("in_use_") if callable(v) else None)
def test_values_at_the_closed_ends_of_the_ranges_are_accepted_and_in_use(context, executable: str, args: list[str],
                                                                         in_use: Callable) -> None:
    """Each value is the one the node then works with (compared with the literals given), not
    only accepted; a node that clamped a value or kept its default would fail here."""
    node = construct(context, executable, args)
    try:
        in_use(node)
    finally:
        node.destroy_node()


# --- messages ----------------------------------------------------------------------------

@contextmanager
def single_node(node_name: str):
    """``node_name`` of the graph (default parameters) between an injector and a probe node."""
    from rclpy.node import Node

    from scan_nodes.sim.engine import LockstepExecutor
    from scan_nodes.sim.graph import EXECUTABLES, GraphSpec
    from scan_nodes.sim.inprocess import node_class, private_context

    sim_time = ["--ros-args", "-p", "use_sim_time:=true"]
    with private_context() as ctx:
        executor = LockstepExecutor(context=ctx)
        injector = Node("injector", context=ctx, cli_args=sim_time)
        node = node_class(EXECUTABLES[node_name])(context=ctx, cli_args=GraphSpec({}, 1.0).ros_args(node_name))
        probe = Node("probe", context=ctx, cli_args=sim_time)
        for n in (injector, node, probe):
            executor.add_node(n)
        try:
            yield executor, injector, node, probe
        finally:
            for n in (probe, node, injector):
                n.destroy_node()
            executor.shutdown()


def stamped(cls, t_ns: int, **fields):
    from scan_nodes.nodes.common import set_stamp

    msg = cls(**fields)
    set_stamp(msg.header, t_ns)
    return msg


MS = 1_000_000


def run_controller(bad: dict[int, list[tuple[str, dict]]]) -> tuple[list, int]:
    """Steps 0..5 ms of large_controller with a valid state and demand at every step, plus
    the ``bad`` messages (topic, fields) injected at the given step after the valid ones."""
    from scan_msgs.msg import ControllerStatus, MirrorCommand, MirrorDemand, MirrorState
    from scan_nodes.nodes.common import GRAPH_QOS

    types = {"/large/state": MirrorState, "/large/demand": MirrorDemand}
    with single_node("large_controller") as (executor, injector, node, probe):
        pubs = {t: injector.create_publisher(c, t, GRAPH_QOS) for t, c in types.items()}
        out: list = []
        probe.create_subscription(MirrorCommand, "/large/command", lambda m: out.append(("command", m.voltage)), GRAPH_QOS)
        probe.create_subscription(ControllerStatus, "/large/controller_status",
                                  lambda m: out.append(("status", tuple(m.solved_from), m.total_time, m.rejected_inputs)), GRAPH_QOS)
        executor.refresh()
        for k in range(6):
            t = k * MS
            # A state that moves, so that keeping the last valid one is told apart from others.
            pubs["/large/state"].publish(stamped(MirrorState, t, angle=0.001 * k, velocity=0.1 * k, current=0.01 * k))
            pubs["/large/demand"].publish(stamped(MirrorDemand, t, angle=0.1 + 0.01 * k, waveform="constant", sample_period=1e-3))
            for topic, fields in bad.get(k, []):
                pubs[topic].publish(stamped(types[topic], t, **fields))
            executor.step(t)
        return out, node.guard.rejected


def test_controller_rejects_nan_state_and_huge_demand_and_keeps_the_last_valid(capfd) -> None:
    reference, rejected = run_controller({})
    assert rejected == 0
    # At step 2 the valid messages are followed by a NaN state and a 10 rad demand; at step 4 by
    # another NaN state: the controller must use step 2's and 4's valid messages, as without them.
    bad_state = ("/large/state", {"angle": math.nan, "velocity": 0.0, "current": 0.0})
    huge_demand = ("/large/demand", {"angle": 10.0, "waveform": "constant", "sample_period": 1e-3})
    bad_velocity = ("/large/state", {"angle": 0.0, "velocity": math.inf, "current": 0.0})
    out, rejected = run_controller({2: [bad_state, huge_demand], 4: [bad_velocity]})
    assert rejected == 3

    def strip(rows):
        return [r[:3] if r[0] == "status" else r for r in rows]

    assert strip(out) == strip(reference)
    counts = [r[3] for r in out if r[0] == "status"]
    assert counts == [0, 0, 2, 2, 3, 3]
    err = capfd.readouterr().err
    # once per topic, however many rejections follow
    assert err.count("rejected a message on /large/state") == 1, err
    assert err.count("rejected a message on /large/demand") == 1, err
    assert "angle [rad] is nan" in err and "exceeds the allowed" in err


def run_plant(bad: dict[int, list[float]]) -> tuple[list, int]:
    """large_plant for steps 0..5 ms, a valid command at every step, plus ``bad`` voltages."""
    from scan_msgs.msg import MirrorCommand, MirrorState
    from scan_nodes.nodes.common import GRAPH_QOS

    with single_node("large_plant") as (executor, injector, node, probe):
        pub = injector.create_publisher(MirrorCommand, "/large/command", GRAPH_QOS)
        out: list = []
        probe.create_subscription(MirrorState, "/large/state",
                                  lambda m: out.append((m.angle, m.velocity, m.current, m.voltage)), GRAPH_QOS)
        executor.refresh()
        for k in range(6):
            t = k * MS
            pub.publish(stamped(MirrorCommand, t, voltage=20.0 if k % 3 else -20.0))
            for volts in bad.get(k, []):
                pub.publish(stamped(MirrorCommand, t, voltage=volts))
            executor.step(t)
        return out, node.guard.rejected


def test_plant_rejects_inf_and_huge_voltage_and_holds_the_last_valid(capfd) -> None:
    reference, rejected = run_plant({})
    assert rejected == 0 and len(reference) == 6
    assert len({r[0] for r in reference}) > 1  # the mirror moves: the comparison means something
    out, rejected = run_plant({1: [math.inf], 3: [1e6, -math.inf]})
    assert rejected == 3
    assert out == reference
    assert capfd.readouterr().err.count("rejected a message on /large/command") == 1


def run_geometry(bad: dict[int, float]) -> tuple[list, int]:
    """scan_geometry for 5 ticks of 4 ms; at a step in ``bad`` the large state's angle is that."""
    from scan_msgs.msg import MirrorState, ScanPoint
    from scan_nodes.nodes.common import GRAPH_QOS

    with single_node("scan_geometry") as (executor, injector, node, probe):
        large = injector.create_publisher(MirrorState, "/large/state", GRAPH_QOS)
        small = injector.create_publisher(MirrorState, "/small/state", GRAPH_QOS)
        out: list = []
        probe.create_subscription(ScanPoint, "/scan/point", lambda m: out.append((m.x, m.y, m.large_angle, m.small_angle)), GRAPH_QOS)
        executor.refresh()
        for k in range(5):  # every 4 ms: geometry's period
            t = 4 * k * MS
            # (geometry keeps only the latest state of each mirror: one per tick here)
            large.publish(stamped(MirrorState, t, angle=bad.get(k, 0.01 * k)))
            small.publish(stamped(MirrorState, t, angle=-0.02 * k))
            executor.step(t)
        return out, node.guard.rejected


def test_scan_geometry_rejects_nan_and_out_of_range_angles_and_keeps_the_last_valid(capfd) -> None:
    reference, rejected = run_geometry({})
    assert rejected == 0 and len(reference) == 5
    out, rejected = run_geometry({2: math.nan, 3: 1.0})  # 1 rad > 45 deg, beyond either mirror
    assert rejected == 2
    # steps 2 and 3 use step 1's large angle (the last valid one) with their own small angle
    for k in (2, 3):
        assert out[k][2] == reference[1][2] and out[k][3] == reference[k][3]
    assert out[:2] == reference[:2] and out[4:] == reference[4:]
    assert capfd.readouterr().err.count("rejected a message on /large/state") == 1
