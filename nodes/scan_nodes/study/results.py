"""The results table of a study: ``DIR/results.parquet``, one row per point, never lost.

Columns: ``id``; one per named grid axis (the value's name); one per study parameter, named
``node.param``; ``status`` (``ok`` or ``failed``), ``error`` (one line, or null), ``wall_s`` (the
point's wall-clock time in its worker); then every metric of ``./scanner analyze --json``
flattened with dots (``mirrors.large.phase_lag_deg``, ``scan.steady.rms_m``; see
:func:`scan_nodes.study.run.flatten_metrics`), in name order. Rows are in plan order, whatever
order the points finished in, so an interrupted and resumed study gives the same table as one
run straight through. The schema metadata ``scanner.study`` (JSON) names the study, its base,
engine and the fingerprint that ``--resume`` checks.

How rows are appended: the whole table is rewritten, to a temporary file in the same directory
which is then renamed over ``results.parquet`` (``os.replace``, atomic on POSIX) after an
``fsync``. So the file is at every instant a complete table of the points written so far, and
any tool reads it at any time (pyarrow, pandas, polars, DuckDB). By default every :meth:`add`
rewrites it; with ``write_every_s`` (a study run passes one second) rows that arrive sooner after
the last write wait in memory for the next add after that interval, and :meth:`flush` (called on
leaving the context: the study's end, SIGINT, a lost cluster) writes them. A rewrite costs
O(rows), so writing after every point of a long study made the client's work per point grow
with the table, on a core the workers need. What an interruption loses: with SIGINT or a lost
cluster nothing finished; with the client itself killed (SIGKILL, power) at most the points
finished within the last interval, which ``--resume`` runs again. A Parquet dataset directory (one file
per point) would append without rewriting, but leaves thousands of small files whose schemas
differ (a failed point has no metric columns) and that readers must unify; rewriting costs
about 25 ms at a thousand rows of 189 columns (measured on this project's 2-core machine kind,
best of ten), small against a point's run (0.1-2 s for report-design's points). Rows are keyed by ``id``: a point that arrives twice
(a task re-run after its worker died) is kept once.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from scan_nodes.core.params import shorten
from scan_nodes.study.errors import StudyError

METADATA_KEY = b"scanner.study"
FIXED_BEFORE = ("id",)
FIXED_AFTER = ("status", "error", "wall_s")


def _column(values: Sequence[Any], text: bool = False) -> Any:
    """One column as an Arrow array: bool, int64 or float64 when its values are all of that kind
    (a column of nulls only is float64: metrics are numbers), else text (numbers as ``-p`` writes
    them). pyarrow's own inference does the common cases at C speed."""
    import pyarrow as pa

    if not text:
        try:
            array = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            array = None
        if array is not None:
            if pa.types.is_null(array.type):
                return array.cast(pa.float64())
            if array.type in (pa.bool_(), pa.int64(), pa.float64(), pa.string()):
                return array
    from scan_nodes.sim.graph import format_value

    return pa.array([v if v is None or isinstance(v, str) else format_value(v) for v in values], type=pa.string())


class ResultsTable:
    """``DIR/results.parquet`` of one study (a context manager; see the module docstring).

    ``leading`` are the label and parameter columns in order; ``order`` gives each point id's
    place in the plan; ``metadata`` is stored in the file and ``metadata['fingerprint']`` must
    match an existing file's for ``resume``.
    """

    def __init__(self, path: str | Path, *, leading: Sequence[str], order: Mapping[str, int],
                 metadata: Mapping[str, Any], resume: bool, write_every_s: float = 0.0) -> None:
        if not write_every_s >= 0.0:
            raise ValueError(f"write_every_s must be >= 0 s, got {write_every_s!r}")
        self.path = Path(path)
        self._write_every_s = write_every_s
        self._written_at = -math.inf
        self._unwritten = 0
        self.failed = 0  # rows whose status is not ok
        self._leading = tuple(leading)
        self._order = dict(order)
        self._metadata = dict(metadata)
        self._rows: dict[str, dict[str, Any]] = {}
        if self.path.exists():
            if not resume:
                raise StudyError(f"{self.path} exists: --resume continues that study, or give another --out")
            self._load()

    def _load(self) -> None:
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(self.path)
            meta = json.loads((table.schema.metadata or {}).get(METADATA_KEY, b"{}"))
        except (OSError, ValueError) as exc:  # pyarrow's ArrowInvalid is a ValueError
            why = shorten(" ".join(str(exc).split()), 200)
            raise StudyError(f"{self.path} is not a readable results table ({why}); "
                             "give another --out, or remove it to run the study again") from None
        if not isinstance(meta, dict):
            meta = {}
        if meta.get("fingerprint") != self._metadata.get("fingerprint"):
            raise StudyError(f"{self.path} holds the results of another study, engine or parameters "
                             f"({meta.get('source', 'unknown')}, engine {meta.get('engine', '?')}); "
                             "--resume needs the same study file and engine, or give another --out")
        for row in table.to_pylist():
            self._rows[row["id"]] = row
        self.failed = sum(1 for row in self._rows.values() if row.get("status") != "ok")

    def __enter__(self) -> ResultsTable:
        return self

    def __exit__(self, *exc: object) -> None:
        self.flush()

    def flush(self) -> None:
        """Write the rows added since the last write, if any."""
        if self._unwritten:
            self._write()

    @property
    def done_ids(self) -> set[str]:
        return set(self._rows)

    def rows(self) -> list[dict[str, Any]]:
        """Every row, in plan order."""
        return [self._rows[i] for i in sorted(self._rows, key=lambda i: (self._order.get(i, len(self._order)), i))]

    def add(self, rows: Iterable[Mapping[str, Any]]) -> int:
        """Add finished points (a point already present is kept as it is) and rewrite the file
        (or, with ``write_every_s``, at the first add that interval after the last write); the
        number added."""
        added = 0
        for row in rows:
            if row["id"] not in self._rows:
                self._rows[row["id"]] = dict(row)
                added += 1
                self.failed += row.get("status") != "ok"
        self._unwritten += added
        if added and time.monotonic() - self._written_at >= self._write_every_s:
            self._write()
        return added

    def columns(self) -> list[str]:
        names: set[str] = set()
        for row in self._rows.values():
            names.update(row)
        fixed = set(FIXED_BEFORE) | set(FIXED_AFTER) | set(self._leading)
        return [*FIXED_BEFORE, *self._leading, *FIXED_AFTER, *sorted(names - fixed)]

    def to_arrow(self) -> Any:
        import pyarrow as pa

        rows = self.rows()
        arrays, fields = [], []
        for name in self.columns():
            array = _column([row.get(name) for row in rows], text=name in ("id", "status", "error"))
            arrays.append(array)
            fields.append(pa.field(name, array.type))
        meta: dict[bytes | str, bytes | str] = {METADATA_KEY: json.dumps(self._metadata, sort_keys=True).encode()}
        return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))

    def _write(self) -> None:
        import pyarrow.parquet as pq

        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "wb") as handle:
                pq.write_table(self.to_arrow(), handle)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, self.path)
            self._unwritten, self._written_at = 0, time.monotonic()
        finally:
            if tmp.exists():
                tmp.unlink()
        dir_fd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)  # the rename itself survives a crash
        finally:
            os.close(dir_fd)


def read_results(path: str | Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows and the ``scanner.study`` metadata of a results table."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    return table.to_pylist(), json.loads((table.schema.metadata or {}).get(METADATA_KEY, b"{}"))
