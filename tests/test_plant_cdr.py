"""The plant node's compiled step writes the bytes the codec writes for the state it reached.

``StickSlipPlant.step_cdr`` (the plant node's hot path: the exact step and the ``MirrorState``
CDR in one compiled call) against ``step`` then ``outputs`` encoded by the fast codec, as the
node encodes them on its other path: byte for byte, for both model orders and mirrors, voltages
that stick, break away and reverse (events recorded: the same events too), a change of step
length, stamps beyond 2**31 ns; and the plant node's two paths in one running graph.
"""

from __future__ import annotations

import random

import pytest
from conftest import requires_ros

pytestmark = requires_ros


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("mirror", ["large", "small"])
def test_step_cdr_writes_the_codecs_bytes_of_step_and_outputs(order, mirror):
    from scan_nodes.core.actuator import linear_model
    from scan_nodes.core.stickslip import DEFAULT_FRICTION_TC_NM, StickSlipPlant
    from scan_nodes.nodes.fastcdr import stamped_buffer
    from scan_nodes.nodes.plant import STATE

    model = linear_model(mirror, "c0", order)
    reference = StickSlipPlant(model, DEFAULT_FRICTION_TC_NM)
    compiled = StickSlipPlant(model, DEFAULT_FRICTION_TC_NM)
    state, start = stamped_buffer(STATE, mirror)
    rng = random.Random(order + 7 * len(mirror))
    stuck_seen = moving_seen = False
    for k in range(400):
        volts = rng.choice([0.0, 0.05, -0.05, rng.uniform(-20.0, 20.0), 20.0, -20.0])
        dt = 1e-4 if k < 300 else 2.5e-4
        t_ns = 2**31 + k * 100_000
        sec, nanosec = divmod(t_ns, 1_000_000_000)
        reference.step(volts, dt)
        size = compiled.step_cdr(volts, dt, state, start, sec, nanosec)
        angle, velocity, current, friction, stuck = reference.outputs()
        want = STATE.encode((sec, nanosec, mirror, angle, velocity, current, volts, friction, stuck))
        assert state[:size].tobytes() == want, k
        stuck_seen |= stuck
        moving_seen |= not stuck
    assert stuck_seen and moving_seen  # both regimes were written
    assert compiled.events == reference.events and reference.events
    assert compiled.time == reference.time


def test_plant_node_fast_and_general_ticks_publish_the_same_states():
    """One running graph's plants on their compiled path, beside plants that take the general
    path (``_integrate``, ``outputs``, the codec) for the same commands: the same states."""
    from scan_nodes.nodes.plant import PlantNode
    from scan_nodes.sim.inprocess import graph_in_process
    from scan_nodes.sim.scenarios import scenario

    spec = scenario("section7.2").spec.with_overrides({}, 0.05)
    states: dict[str, list[bytes]] = {}
    for general in (False, True):
        original = PlantNode.tick_at
        if general:
            PlantNode.tick_at = PlantNode.tick_general  # type: ignore[method-assign]
        try:
            with graph_in_process(spec) as (executor, nodes):
                seen: list[bytes] = []
                pub = nodes["large_plant"].state_pub
                publish = pub.publish
                def recording(data, seen=seen, publish=publish):
                    seen.append(data)
                    publish(data)
                pub.publish = recording
                for k in range(spec.n_steps()):
                    executor.step(k * spec.step_ns())
                states[str(general)] = seen
        finally:
            PlantNode.tick_at = original  # type: ignore[method-assign]
    assert len(states["False"]) == spec.n_steps() and states["False"] == states["True"]
