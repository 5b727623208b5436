"""The controller node's compiled control step writes the bytes the codec writes for its decision.

``TrackingController.step_cdr`` (the node's hot path: the control step and both messages' CDR
in one compiled call) against ``step_fields`` encoded by the fast codec, as the node encoded it
before: the command byte for byte, the status byte for byte with the one field that is not
deterministic (``solve_time``, the solver's wall time) taken from the compiled step's message.
Two controllers fed the same inputs, orders 2 and 3, both mirrors, stamps beyond 2**31 ns, a
failed solve and the fallback after it, a retuned bound.
"""

from __future__ import annotations

import math
import random

import pytest
from conftest import requires_ros

pytestmark = requires_ros

SOLVE_TIME = 12  # index of solve_time in ControllerStatus' flat values


def encoded_pair(reference, compiled, state, demand, t_ns, rejected, buffers):
    from scan_nodes.nodes.controller import COMMAND, STATUS

    mirror = reference.config.mirror
    (command, command_start), (status, status_start) = buffers
    sec, nanosec = divmod(t_ns, 1_000_000_000)
    f = reference.step_fields(state, demand, None)
    n_command, n_status = compiled.step_cdr(state, demand, None, sec, nanosec, rejected,
                                            command, command_start, status, status_start)
    got_command, got_status = command[:n_command].tobytes(), status[:n_status].tobytes()
    want_command = COMMAND.encode((sec, nanosec, mirror, f[0], f[2]))
    values = [sec, nanosec, mirror, f[3], f[4], f[5], f[6], f[7], f[8], f[9], f[10], f[11], f[13], f[14], f[15],
              f[16], rejected]
    values[SOLVE_TIME] = STATUS.decode(got_status)[SOLVE_TIME]
    return got_command, want_command, got_status, STATUS.encode(tuple(values)), f


def buffers_for(mirror):
    from scan_nodes.nodes.controller import COMMAND, STATUS
    from scan_nodes.nodes.fastcdr import stamped_buffer

    return stamped_buffer(COMMAND, mirror), stamped_buffer(STATUS, mirror)


@pytest.mark.parametrize("order", [2, 3])
@pytest.mark.parametrize("mirror", ["large", "small"])
def test_step_cdr_writes_the_codecs_bytes_of_step_fields(order, mirror):
    from scan_nodes.core.controller import ControllerConfig, TrackingController

    config = ControllerConfig(mirror, order=order)
    reference, compiled = TrackingController(config), TrackingController(config)
    buffers = buffers_for(mirror)
    rng = random.Random(order * 10 + len(mirror))
    for k in range(200):
        state = [rng.gauss(0.0, 0.02) for _ in range(order)]
        demand = rng.gauss(0.0, 0.05)
        t_ns = 2**31 + k * 100_000 + rng.randrange(1000)
        got_c, want_c, got_s, want_s, _ = encoded_pair(reference, compiled, state, demand, t_ns, k % 3, buffers)
        assert got_c == want_c, k
        assert got_s == want_s, k
    assert compiled.committed_voltage == reference.committed_voltage


def test_step_cdr_of_a_failed_solve_and_a_new_bound():
    from scan_nodes.core._timeoptimal_kernel import WS_TOL
    from scan_nodes.core.controller import ControllerConfig, TrackingController

    config = ControllerConfig("large", prediction=False, computation_delay=False)
    reference, compiled = TrackingController(config), TrackingController(config)
    buffers = buffers_for("large")
    got_c, want_c, got_s, want_s, f = encoded_pair(reference, compiled, [0.0, 0.0, 0.0], 0.1, 0, 0, buffers)
    assert (got_c, got_s) == (want_c, want_s) and not f[16]
    for controller in (reference, compiled):
        controller.solver.fast_path()[1][WS_TOL] = -1.0  # no plan meets a negative tolerance
    got_c, want_c, got_s, want_s, f = encoded_pair(reference, compiled, [0.0, 0.0, 0.0], 0.1, 100_000, 4, buffers)
    assert f[16] and math.isnan(f[5])  # failed: no plan, total time NaN
    assert (got_c, got_s) == (want_c, want_s)
    for controller in (reference, compiled):
        controller.retune(12.5)
    got_c, want_c, got_s, want_s, f = encoded_pair(reference, compiled, [0.01, 0.0, 0.0], -0.1, 200_000, 4, buffers)
    assert f[10:12] == (-12.5, 12.5)
    assert (got_c, got_s) == (want_c, want_s)


def test_stamped_buffer_holds_the_header_up_to_the_frame_id():
    from scan_nodes.nodes.controller import STATUS
    from scan_nodes.nodes.fastcdr import stamped_buffer

    for frame_id in ("", "a", "large", "seven77", "eight888"):
        buffer, start = stamped_buffer(STATUS, frame_id)
        encoded = STATUS.encode((0, 0, frame_id, 0, (), 0.0, (), False, (), 0.0, 0.0, 0.0, 0.0, 0.0, False, False, 0))
        assert buffer[: 4 + start].tobytes() == encoded[: 4 + start]
        assert start == 12 + len(frame_id) + 1
