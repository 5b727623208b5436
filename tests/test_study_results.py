"""The results table: every finished point is in the file at once, once, in plan order; never lost.

Rows here are hand-made (no run needed): what is checked is the table, not the metrics.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ORDER = {f"g{i:03d}": i for i in range(4)}
META = {"name": "t", "fingerprint": "abc", "engine": "core"}


def _row(i: int, **metrics: object) -> dict:
    return {"id": f"g{i:03d}", "large_controller.u0_v": 10 + i, "status": "ok", "error": None, "wall_s": 0.5, **metrics}


def _table(path: Path, resume: bool = False, meta: dict | None = None):
    from scan_nodes.study.results import ResultsTable

    return ResultsTable(path, leading=["large_controller.u0_v"], order=ORDER, metadata=meta or META, resume=resume)


def test_each_add_is_in_the_file_at_once(tmp_path: Path) -> None:
    from scan_nodes.study.results import read_results

    path = tmp_path / "results.parquet"
    with _table(path) as table:
        table.add([_row(2, **{"scan.steady.rms_m": 1.5})])
        rows, meta = read_results(path)
        assert [r["id"] for r in rows] == ["g002"] and rows[0]["scan.steady.rms_m"] == 1.5
        assert meta == META
        table.add([_row(0, **{"scan.steady.rms_m": 2.5})])
        assert [r["id"] for r in read_results(path)[0]] == ["g000", "g002"]  # plan order, not arrival order


def test_a_point_added_twice_is_kept_once(tmp_path: Path) -> None:
    from scan_nodes.study.results import read_results

    path = tmp_path / "results.parquet"
    with _table(path) as table:
        assert table.add([_row(1, **{"x": 1.0})]) == 1
        assert table.add([_row(1, **{"x": 2.0}), _row(3)]) == 1
    rows = read_results(path)[0]
    assert [r["id"] for r in rows] == ["g001", "g003"] and rows[0]["x"] == 1.0


def test_columns_order_and_types(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "results.parquet"
    with _table(path) as table:
        table.add([_row(0, **{"b.metric": 1, "a.metric": 0.5, "c.flag": True}),
                   {"id": "g001", "large_controller.u0_v": 11, "status": "failed", "error": "ValueError: x", "wall_s": 0.1}])
    schema = pq.read_schema(path)
    assert schema.names == ["id", "large_controller.u0_v", "status", "error", "wall_s", "a.metric", "b.metric", "c.flag"]
    assert schema.field("b.metric").type == pa.int64() and schema.field("a.metric").type == pa.float64()
    assert schema.field("c.flag").type == pa.bool_() and schema.field("error").type == pa.string()
    failed = pq.read_table(path).to_pylist()[1]
    assert failed["status"] == "failed" and failed["a.metric"] is None and failed["error"] == "ValueError: x"


def test_an_existing_table_needs_resume(tmp_path: Path) -> None:
    from scan_nodes.study.errors import StudyError

    path = tmp_path / "results.parquet"
    with _table(path) as table:
        table.add([_row(0)])
    with pytest.raises(StudyError, match="exists: --resume continues that study"):
        _table(path)
    with _table(path, resume=True) as table:
        assert table.done_ids == {"g000"}


def test_resume_refuses_the_table_of_another_study(tmp_path: Path) -> None:
    from scan_nodes.study.errors import StudyError

    path = tmp_path / "results.parquet"
    with _table(path) as table:
        table.add([_row(0)])
    with pytest.raises(StudyError, match="holds the results of another study"):
        _table(path, resume=True, meta={**META, "fingerprint": "other"})


def test_resumed_table_equals_the_one_written_straight_through(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    rows = [_row(i, **{"m.x": float(i), "m.none": None, "m.text": "cosine"}) for i in range(4)]
    with _table(tmp_path / "straight.parquet") as table:
        table.add(rows)
    with _table(tmp_path / "resumed.parquet") as table:
        table.add([rows[3], rows[1]])
    with _table(tmp_path / "resumed.parquet", resume=True) as table:
        table.add([rows[0], rows[2]])
    assert pq.read_table(tmp_path / "resumed.parquet").equals(pq.read_table(tmp_path / "straight.parquet"), check_metadata=True)


def test_a_write_that_fails_leaves_the_previous_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pyarrow.parquet as pq

    from scan_nodes.study.results import read_results

    path = tmp_path / "results.parquet"
    with pytest.raises(OSError), _table(path) as table:  # leaving tries the write again: still full
        table.add([_row(0)])

        def half_write(table_: object, where: object, **kwargs: object) -> None:
            where.write(b"PAR1 half a file")  # type: ignore[attr-defined]  # pyarrow hands the open file as where
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(pq, "write_table", half_write)
        with pytest.raises(OSError):
            table.add([_row(1)])
    assert [r["id"] for r in read_results(path)[0]] == ["g000"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.parquet"]  # no temporary file left


def _paced_table(path: Path, monkeypatch: pytest.MonkeyPatch, clock: list[float]):
    """A table writing at most every 1 s, on a clock the test moves (no wall-clock wait)."""
    import scan_nodes.study.results as results

    monkeypatch.setattr(results.time, "monotonic", lambda: clock[0])
    return results.ResultsTable(path, leading=["large_controller.u0_v"], order=ORDER, metadata=META, resume=False,
                                write_every_s=1.0)


def test_with_an_interval_rows_wait_for_it_and_the_table_stays_complete(tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from scan_nodes.study.results import read_results

    path, clock = tmp_path / "results.parquet", [100.0]
    with _paced_table(path, monkeypatch, clock) as table:
        table.add([_row(0)])  # the first add writes at once
        assert [r["id"] for r in read_results(path)[0]] == ["g000"]
        clock[0] += 0.5
        table.add([_row(1)])  # within the interval: kept in memory, the file as it was
        assert [r["id"] for r in read_results(path)[0]] == ["g000"]
        clock[0] += 0.6
        table.add([_row(2, status="failed", error="E: x")])  # the interval is over: both rows written
        assert [r["id"] for r in read_results(path)[0]] == ["g000", "g001", "g002"]
        clock[0] += 0.1
        table.add([_row(3)])
        assert table.failed == 1 and len(read_results(path)[0]) == 3
    assert [r["id"] for r in read_results(path)[0]] == ["g000", "g001", "g002", "g003"]  # leaving writes the rest


def test_an_interval_must_not_be_negative(tmp_path: Path) -> None:
    from scan_nodes.study.results import ResultsTable

    with pytest.raises(ValueError, match="write_every_s must be >= 0 s, got -1"):
        ResultsTable(tmp_path / "r.parquet", leading=[], order=ORDER, metadata=META, resume=False, write_every_s=-1)


def test_a_row_packed_by_a_worker_is_the_row_unpacked_by_the_client() -> None:
    """A point's row travels as one pickled value (one frame), not as a dict that ``distributed``
    would send value by value; every value comes back as it was, types included."""
    import math
    import pickle

    from scan_nodes.study.run import PointTask, run_point_packed, unpack_row

    task = PointTask("g000", "no-such-scenario", (), 0.1, "core")  # a failed row: no ROS needed
    row = unpack_row(run_point_packed(task))
    assert row["id"] == "g000" and row["status"] == "failed" and "no-such-scenario" in row["error"]
    assert isinstance(run_point_packed(task), bytes)
    values = {"id": "g001", "status": "ok", "error": None, "wall_s": 0.5, "n": 3, "flag": True, "x": -0.0, "nan": math.nan}
    back = unpack_row(pickle.dumps(values))
    assert {k: type(v) for k, v in back.items()} == {k: type(v) for k, v in values.items()}
    assert math.copysign(1.0, back["x"]) == -1.0 and math.isnan(back["nan"])
    with pytest.raises(TypeError, match="must be a row"):
        unpack_row(pickle.dumps([1, 2]))
