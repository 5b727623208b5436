"""Signals as events (``scan_nodes.sim.signals``): a flag the loops check, never an exception.

Issue 17: a SIGINT that arrived while ``distributed``'s ``Future.__del__`` ran was swallowed
(``Exception ignored in ... KeyboardInterrupt``) and the study ran on to exit 0; a study started
with ``&`` from a script (SIGINT ignored on entry) ignored ``kill -INT``. The commands' own tests
(``test_graph_interruption.py``, ``test_study_dask.py``) send the signals to real runs.
"""

from __future__ import annotations

import os
import signal

import pytest

from scan_nodes.sim.signals import STOP_SIGNALS, active_request, exit_code_of, stop_on_signals


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=[s.name for s in STOP_SIGNALS])
def test_a_signal_sets_the_flag_and_raises_nothing(signum: int) -> None:
    with stop_on_signals() as stop:
        os.kill(os.getpid(), signum)  # delivered to this (the main) thread before kill returns
        for _ in range(1000):  # the handler runs between two bytecodes
            if stop.requested:
                break
        assert stop.signal == signum and stop.count == 1
        assert stop.exit_code == 128 + signum == exit_code_of(signum)
        assert stop.name == signal.Signals(signum).name


def test_the_exit_codes_are_the_shells() -> None:
    assert (exit_code_of(signal.SIGINT), exit_code_of(signal.SIGTERM), exit_code_of(signal.SIGHUP)) == (130, 143, 129)


def test_an_ignored_sigint_is_handled_too_and_restored_after() -> None:
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a command started with & inherits it
    try:
        with stop_on_signals() as stop:
            assert signal.getsignal(signal.SIGINT) is stop
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                if stop.requested:
                    break
            assert stop.signal == signal.SIGINT
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_nested_blocks_share_one_request() -> None:
    assert active_request() is None
    with stop_on_signals() as outer:
        with stop_on_signals() as inner:  # a run started by a command that handles signals
            assert inner is outer and active_request() is outer
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):
                if outer.requested:
                    break
        assert outer.signal == signal.SIGTERM  # the command sees what came during the run
        assert signal.getsignal(signal.SIGTERM) is outer
    assert active_request() is None


def test_a_second_signal_is_counted_and_the_first_kept() -> None:
    with stop_on_signals() as stop:
        stop(signal.SIGINT, None)
        stop(signal.SIGTERM, None)
        assert stop.signal == signal.SIGINT and stop.count == 2 and stop.exit_code == 130


def test_reproduce_stops_between_groups_of_claims() -> None:
    from scan_nodes.analysis.reproduce import run_reproduction, table_2_rows

    asked = []

    def after_first_group() -> bool:
        asked.append(1)
        return len(asked) > 1

    rows, extras = run_reproduction(quick=True, should_stop=after_first_group)
    assert [r.claim for r in rows] == [r.claim for r in table_2_rows()] and extras == {}
