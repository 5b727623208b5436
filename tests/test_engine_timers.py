"""The engine calls a timer only when rcl has it due, and notices when it would not be.

The engine calls each timer through its rcl handle at the step its next call falls on, and
takes the next call time from rcl after the call. A timer called before rcl has it ready ends
the run with an :class:`EngineError` (rcl then moves its next call a period past the one that
was due: the engine reads that instead of asking ``is_timer_ready`` before every call); a
callback that changes its timer's period is no such error.
"""

from __future__ import annotations

import pytest
from conftest import requires_ros

pytestmark = requires_ros

STEP_NS = 100_000


def stepped_timer(steps: int, tamper=None, period_steps: int = 4) -> list[int]:
    from rclpy.node import Node

    from scan_nodes.sim.engine import LockstepExecutor
    from scan_nodes.sim.inprocess import private_context

    with private_context() as context:
        executor = LockstepExecutor(context=context)
        node = Node("timed", context=context, cli_args=["--ros-args", "-p", "use_sim_time:=true"])
        calls: list[int] = []
        timer = node.create_timer(period_steps * STEP_NS * 1e-9, lambda: calls.append(executor.now_ns or 0))
        executor.add_node(node)
        try:
            for k in range(steps):
                if tamper is not None:
                    tamper(k, executor, timer)
                executor.step(k * STEP_NS)
        finally:
            executor.shutdown()
            node.destroy_node()
    return calls


def test_a_timer_fires_at_its_due_steps_only() -> None:
    assert stepped_timer(13) == [0, 4 * STEP_NS, 8 * STEP_NS, 12 * STEP_NS]


def test_a_timer_called_before_rcl_has_it_ready_ends_the_run() -> None:
    from scan_nodes.sim.engine import EngineError

    def early(k, executor, _timer) -> None:
        if k == 6:  # the engine's next call moved to a step where rcl has the timer not due
            entry = executor._entries[-1]
            entry.next_ns = entry.timers[0].next_ns = 6 * STEP_NS

    with pytest.raises(EngineError, match=r"timer of timed expected at 600000 ns is not ready in rcl"):
        stepped_timer(13, early)


def test_a_period_changed_by_its_callback_is_followed() -> None:
    def longer(k, _executor, timer) -> None:
        if k == 5:
            timer.timer_period_ns = 2 * 4 * STEP_NS  # from the next call on: every 8 steps

    assert stepped_timer(30, longer) == [0, 4 * STEP_NS, 8 * STEP_NS, 16 * STEP_NS, 24 * STEP_NS]
