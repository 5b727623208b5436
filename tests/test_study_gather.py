"""A batch's results fetched at once must not wait forever for results a dead worker held.

``Client.gather`` of finished futures whose data lived on a worker that died waits for them to be
computed again, which never happens when no worker is left; the study's fetch must keep looking at
the cluster (its ``give_up``) while it waits. Seen once in the suite: the study of
``test_a_cluster_whose_workers_all_died_stops_the_study_and_resume_completes_it`` hung in the gather.
"""

from __future__ import annotations

import pickle
import threading

from scan_nodes.study.distribute import _fetch


class _FinishedFuture:
    status = "finished"


class _StuckClient:
    """A client whose gather blocks until released (the lost data is never computed again)."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.gather_ended = threading.Event()

    def gather(self, futures: list[object]) -> list[dict]:
        try:
            self.release.wait(30.0)  # bounded only so that a broken fetch cannot hang the suite
            raise OSError("released")
        finally:
            self.gather_ended.set()


def test_a_gather_stuck_on_lost_data_is_given_up_when_the_cluster_is_gone() -> None:
    client = _StuckClient()
    asked = []

    def give_up() -> str | None:
        asked.append(True)
        return "no worker for 2 s (all 1 died)"

    try:
        rows = _fetch(client, [_FinishedFuture(), _FinishedFuture()], give_up)
        # Returned while the gather still waits: the fetch gave up, it did not wait the gather out.
        assert not client.gather_ended.is_set()
        assert rows == {} and asked
    finally:
        client.release.set()


def test_a_gather_that_answers_gives_the_rows_of_its_futures() -> None:
    futures = [_FinishedFuture(), _FinishedFuture(), _FinishedFuture()]

    class Client:
        def gather(self, fs: list[object]) -> list[bytes]:
            return [pickle.dumps({"id": f"p{k}"}) for k in range(len(fs))]  # as run_point_packed sends them

    rows = _fetch(Client(), futures, lambda: "never asked while the gather answers")
    assert [rows[f]["id"] for f in futures] == ["p0", "p1", "p2"]
