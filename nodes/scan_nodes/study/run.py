"""One point of a study: its run and its metrics, as one row of the results table.

:func:`run_point` is what a Dask worker executes. It gets a :class:`PointTask` (plain data: the
base run, the point's ``node.param=value`` overrides, the engine) and returns a row, never
raising for a failure of the point itself: a point that cannot run or whose analysis fails is
a row with ``status: failed`` and its error, so the other points go on.

Engines (the metrics are those of ``./scanner analyze --json``, equal for both):

- ``core``: the pure closed loop ``scan_nodes.core.closedloop.simulate`` of the point's graph
  (``scan_nodes.sim.reference.closedloop_config``), analysed from its trace
  (``analysis.runs.run_from_closedloop`` + ``analysis.report.analyze_run``);
- ``graph``: the real node graph in this process (``scan_nodes.sim.inprocess.run_in_process``),
  recorded to ``DIR/bags/<id>/`` and analysed from the bag alone (``analyze_bag``). The bag is
  written under a temporary name and renamed when the run ends, so a worker killed mid-run
  leaves no bag that looks finished.
"""

from __future__ import annotations

import os
import pickle
import shutil
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from scan_nodes.study.base import resolve_base

# Parts of analyze's result that are not metrics of the run: where it came from, the metric
# definitions (the same for every row), plot files.
NOT_METRICS = ("source", "definitions", "plots")
# Lists of events, summarised by their own count and total (e.g. sticking.count): one column
# per event would make the table as wide as the longest run.
EVENT_LISTS = ("phases",)


def is_wall_clock(column: str) -> bool:
    """True for the columns measured with a wall clock (the point's time, the controllers' solve
    times): they differ from run to run; every other column must not."""
    return column == "wall_s" or (".controller.solve_time." in column and not column.endswith(".count"))


@dataclass(frozen=True)
class PointTask:
    """Everything a worker needs to run one point (picklable plain data)."""

    id: str
    base: str
    overrides: tuple[str, ...]
    duration_s: float | None
    engine: str  # "core" or "graph"
    bags_dir: str | None = None  # graph engine: the study's DIR/bags


def flatten_metrics(result: dict[str, Any]) -> dict[str, Any]:
    """``analyze``'s result as ``dotted.name -> scalar`` (see the module constants for what is left out).

    Lists of records are numbered by their ``number`` field when they have one (scan passes:
    ``scan.passes.3.rms_m``), else from 1.
    """
    flat: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        elif isinstance(value, (list, tuple)):
            if prefix.rsplit(".", 1)[-1] in EVENT_LISTS:
                return
            for n, item in enumerate(value, 1):
                if isinstance(item, dict) and "number" in item:
                    walk(f"{prefix}.{item['number']}", {k: v for k, v in item.items() if k != "number"})
                else:
                    walk(f"{prefix}.{n}", item)
        else:
            flat[prefix] = value

    walk("", {k: v for k, v in result.items() if k not in NOT_METRICS})
    return flat


def core_metrics(spec: Any) -> dict[str, Any]:
    """``analyze``'s metrics of ``spec`` run as the pure closed loop."""
    from scan_nodes.analysis.report import analyze_run
    from scan_nodes.analysis.runs import run_from_closedloop
    from scan_nodes.core.closedloop import simulate
    from scan_nodes.sim.reference import closedloop_config

    return analyze_run(run_from_closedloop(simulate(closedloop_config(spec))))


def _isolate_ros_traffic() -> None:
    # Several workers may run graphs on one host at once: each graph's traffic must stay in its
    # process. ROS_LOCALHOST_ONLY=1 would override the discovery range and let them cross-talk
    # (platform notes, "Discovery and concurrent runs").
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"


def _quiet_recorder() -> None:
    # The recorder logs one INFO line per bag: a study's bags are listed in its table instead.
    import rclpy.logging

    rclpy.logging.set_logger_level("recorder", rclpy.logging.LoggingSeverity.WARN)


def graph_metrics(spec: Any, bags_dir: str, point_id: str) -> dict[str, Any]:
    """Run ``spec`` as the node graph, bag in ``bags_dir/point_id``; ``analyze``'s metrics of the bag."""
    from scan_nodes.analysis.report import analyze_bag
    from scan_nodes.sim.inprocess import run_in_process

    _isolate_ros_traffic()
    _quiet_recorder()
    final = Path(bags_dir) / point_id
    # Recorded as <partial>/<id> (the bag's files are named after its directory), moved when done.
    partial_dir = Path(bags_dir) / f".partial-{point_id}-{uuid.uuid4().hex[:8]}"
    partial = partial_dir / point_id
    partial_dir.mkdir(parents=True)
    try:
        summary = run_in_process(spec, str(partial))
        if summary.interrupted:
            raise RuntimeError(f"the run was interrupted at {summary.simulated_s:.4f} s simulated")
        metrics = analyze_bag(partial)
    finally:
        if partial.exists():
            # An earlier attempt of this point (its row lost with the client) may have left a bag:
            # the newer one replaces it (the same values: runs are deterministic).
            if final.exists():
                shutil.rmtree(final)
            os.replace(partial, final)
        shutil.rmtree(partial_dir, ignore_errors=True)
    return metrics


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "(no message)"
    return f"{type(exc).__name__}: {text}"


def run_point(task: PointTask) -> dict[str, Any]:
    """Run one point; its row: ``id``, ``status``, ``error``, ``wall_s`` and the flattened metrics."""
    start = time.perf_counter()
    row: dict[str, Any] = {"id": task.id}
    try:
        # The graph's recorder stores the run's parameter file in its bag; the pure loop records nothing.
        spec = resolve_base(task.base, task.overrides, task.duration_s, describe=task.engine == "graph").spec
        if task.engine == "core":
            metrics = core_metrics(spec)
        elif task.engine == "graph":
            if task.bags_dir is None:
                raise ValueError("the graph engine needs a bags directory")
            metrics = graph_metrics(spec, task.bags_dir, task.id)
        else:
            raise ValueError(f"engine must be core or graph, got {task.engine!r}")
        row.update(status="ok", error=None)
        row.update(flatten_metrics(metrics))
    except Exception as exc:  # the point failed; the study goes on
        row.update(status="failed", error=_one_line(exc))
    row["wall_s"] = time.perf_counter() - start
    return row


def run_point_packed(task: PointTask) -> bytes:
    """:func:`run_point`'s row as one pickled value: what a Dask worker runs and sends back.

    A dict result is sent by ``distributed`` value by value (each of its 100-odd metrics pickled
    and framed on its own, then read and unpickled one by one by the client: about 9 ms a row
    measured on this project's 2-core machine, on the client's core); one bytes value is one
    frame (about 0.4 ms). :func:`unpack_row` reads it."""
    return pickle.dumps(run_point(task), protocol=pickle.HIGHEST_PROTOCOL)


def unpack_row(packed: bytes) -> dict[str, Any]:
    """The row :func:`run_point_packed` packed (from a worker of this study's own cluster)."""
    row = pickle.loads(packed)
    if not isinstance(row, dict):
        raise TypeError(f"a study point's result must be a row (a dict), got {type(row).__name__}")
    return row
