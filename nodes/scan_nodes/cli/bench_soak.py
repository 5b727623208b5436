"""``./scanner bench soak``: a long study interrupted and resumed gives the table of one run straight through.

A study of ``--points`` short points (default 2,000: a 40 x 50 grid of the two controllers'
``u0_v`` over ``sine-4ms-u20``, 0.02 s simulated each, core engine) runs as ``./scanner study``
on a local cluster of ``--workers`` workers (default 2). Once it has recorded a quarter of the points
(a state the table shows, not a time), SIGINT; then ``--resume``, again a quarter, SIGINT; three
interruptions in all, then a last ``--resume`` to the end. The same study then runs once straight through. Printed:
each segment's exit status and points; whether the two tables hold every point once and are
equal (wall-clock columns aside); the resident memory (RSS) of the study's client process and of
each worker, sampled every 0.5 s, at the first sample after its first points and at its last
sample, per segment: flat means the last is within a few MB of the first.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

INTERRUPTIONS = 3
SAMPLE_S = 0.5


def study_text(points: int, duration_s: float) -> tuple[str, int]:
    """The study file's text and its number of points (``points`` rounded down to a grid)."""
    large = max(1, min(40, points))
    small = max(1, points // large)
    u_large = [round(5.0 + 15.0 * i / max(large - 1, 1), 6) for i in range(large)]
    u_small = [round(5.0 + 25.0 * i / max(small - 1, 1), 6) for i in range(small)]
    text = (f"description: soak of {large * small} short points\nbase: sine-4ms-u20\nduration_s: {duration_s}\n"
            f"grid:\n  large_controller.u0_v: {json.dumps(u_large)}\n  small_controller.u0_v: {json.dumps(u_small)}\n")
    return text, large * small


def rows_done(table: Path) -> int:
    import pyarrow.parquet as pq

    try:
        return pq.read_metadata(table).num_rows if table.exists() else 0
    except (OSError, ValueError):
        return 0  # being replaced at this instant


def _rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _workers(pid: int) -> list[int]:
    """The processes below ``pid`` (the local cluster's workers), the resource tracker left out."""
    from scan_nodes.sim.proctree import command_line, descendants

    return [child for child in descendants(pid)
            if (args := command_line(child)) and not any(b"resource_tracker" in a for a in args)]


def segment(cmd: list[str], table: Path, stop_after: int | None) -> dict[str, Any]:
    """One ``./scanner study`` run, SIGINT once it has recorded ``stop_after`` points (it has its
    handlers by then); its status, and the RSS of its processes from its first points to its last
    (the summary and plots written after the last point are left out)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    memory: dict[str, list[float]] = {}
    start_rows = rows_done(table)
    last_rows = start_rows
    sent = False
    from scan_nodes.sim.signals import active_request

    request = active_request()
    while proc.poll() is None:
        if request is not None and request.requested and not sent:  # the soak itself was told to stop
            proc.send_signal(signal.SIGINT)
            sent = True
        done = rows_done(table)
        if done > last_rows or (done > start_rows and not sent):  # points are coming: sample
            last_rows = done
            for name, pid in [("client", proc.pid)] + [(f"worker {i + 1}", w) for i, w in enumerate(sorted(_workers(proc.pid)))]:
                rss = _rss_mb(pid)
                if rss is not None:
                    memory.setdefault(name, []).append(rss)
        if stop_after is not None and not sent and done >= start_rows + stop_after:
            proc.send_signal(signal.SIGINT)
            sent = True
        time.sleep(SAMPLE_S)
    err = proc.stderr.read() if proc.stderr else ""
    return {"status": proc.returncode, "rows": rows_done(table), "memory": memory,
            "last_line": (err.strip().splitlines() or [""])[-1]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./scanner bench soak", description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=2000, help="points of the study (default 2000)")
    parser.add_argument("--duration", type=float, default=0.02, metavar="S", help="simulated seconds a point (default 0.02)")
    parser.add_argument("--workers", type=int, default=2, help="local workers (default 2)")
    parser.add_argument("--keep", metavar="DIR", help="keep the study folders in DIR")
    args = parser.parse_args(argv)
    from scan_nodes.sim.signals import active_request

    cli = [sys.executable, "-m", "scan_nodes.cli.main", "study"]
    with tempfile.TemporaryDirectory(prefix="scanner-soak-") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        study = root / "soak.yaml"
        text, total = study_text(args.points, args.duration)
        study.write_text(text)
        soaked, straight = root / "soaked", root / "straight"
        base = [str(study), "--workers", str(args.workers), "--yes"]
        segments = []
        started = time.monotonic()
        for k in range(INTERRUPTIONS + 1):
            resume = ["--resume"] if k else []
            stop_after = total // (INTERRUPTIONS + 1) if k < INTERRUPTIONS else None
            segments.append(segment(cli + base + ["--out", str(soaked), *resume], soaked / "results.parquet", stop_after))
            request = active_request()
            if request is not None and request.requested:
                return request.exit_code
        soak_s = time.monotonic() - started
        reference = segment(cli + base + ["--out", str(straight)], straight / "results.parquet", None)
        once, equal = compare(soaked / "results.parquet", straight / "results.parquet", total)
        print(f"study soak: {total} points of {args.duration:g} s (core engine) on {args.workers} local workers, "
              f"interrupted {INTERRUPTIONS} times and resumed ({soak_s:.0f} s), then straight through")
        for k, s in enumerate(segments + [reference]):
            label = "straight" if k == len(segments) else f"segment {k + 1}"
            print(f"  {label}: exit {s['status']}, {s['rows']} points recorded")
            for name, values in s["memory"].items():
                if values:
                    print(f"    {name:<9} RSS {values[0]:7.1f} MB at its first points, {values[-1]:7.1f} MB at its last "
                          f"(max {max(values):.1f}, {len(values)} samples)")
        print(f"  every point once: {once}; equal to the straight run (wall-clock columns aside): {equal}")
        ok = once and equal and [s["status"] for s in segments] == [130] * INTERRUPTIONS + [0] and reference["status"] == 0
        return 0 if ok else 1


def compare(soaked: Path, straight: Path, total: int) -> tuple[bool, bool]:
    """(every point once, the tables equal without the wall-clock columns)."""
    import math

    import pyarrow.parquet as pq

    from scan_nodes.study.run import is_wall_clock

    def rows(path: Path) -> tuple[Any, list[dict[str, Any]]]:
        table = pq.read_table(path)
        table = table.select([c for c in table.column_names if not is_wall_clock(c)])

        def nan(v: Any) -> Any:
            return "NaN" if isinstance(v, float) and math.isnan(v) else v

        return table.schema, [{k: nan(v) for k, v in r.items()} for r in table.to_pylist()]

    (schema_a, a), (schema_b, b) = rows(soaked), rows(straight)
    ids = [r["id"] for r in a]
    once = len(ids) == total == len(set(ids))
    return once, schema_a.equals(schema_b, check_metadata=True) and a == b


if __name__ == "__main__":
    sys.exit(main())
