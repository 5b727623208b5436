"""A node started with ``ros2 run`` stops once its context is shut down, even when the wake-up of
its wait is lost.

Seen once on a clean clone (the recorder, after SIGINT): the main thread in an ``rcl_wait`` with no
timeout, rclpy's signal thread idle, for two minutes, until the test killed it. ``run_node`` spins
with :func:`spin_until_shutdown`, whose waits end every ``SHUTDOWN_CHECK_S`` to look at the context.
The test takes the wake-up away (``Executor.wake`` made a no-op: a shutdown then wakes nothing) and
waits for the spin to return; with rclpy's endless wait it never would.
"""

from __future__ import annotations

import threading

import pytest
from conftest import requires_ros


@requires_ros
def test_the_spin_ends_after_a_shutdown_whose_wake_up_is_lost(monkeypatch: pytest.MonkeyPatch) -> None:
    import rclpy
    from rclpy.executors import Executor, ExternalShutdownException

    from scan_nodes.nodes.common import spin_until_shutdown

    monkeypatch.setattr(Executor, "wake", lambda self: None)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=0)
    node = rclpy.create_node("spin_probe", context=context, enable_rosout=False, start_parameter_services=False)
    spun = threading.Event()

    def once() -> None:  # then nothing more to wake the wait: only the shutdown could
        timer.cancel()
        spun.set()

    timer = node.create_timer(0.01, once)
    done = threading.Event()
    raised: list[BaseException] = []

    def spin() -> None:
        try:
            spin_until_shutdown(node, check_s=0.2)
        except ExternalShutdownException:
            pass  # what rclpy raises for a wait that saw the shutdown (run_node takes it)
        except BaseException as exc:  # noqa: BLE001 - reported by the test below
            raised.append(exc)
        finally:
            done.set()

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        assert spun.wait(60), "the node never spun"
        context.shutdown()
        # A hang guard, not a speed bound: the spin looks at the context every 0.2 s.
        assert done.wait(60), "spin_until_shutdown did not return after the context was shut down"
        assert raised == []
    finally:
        if not done.is_set():
            context.try_shutdown()
        node.destroy_node()
        context.try_shutdown()
