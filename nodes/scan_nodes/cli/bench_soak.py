"""``./scanner bench soak``: a long study interrupted and resumed gives the table of one run straight through.

A study of ``--points`` short points (default 2,000: a 40 x 50 grid of the two controllers'
``u0_v`` over ``sine-4ms-u20``, 0.02 s simulated each, core engine; its summary plots one
metric) runs as ``./scanner study`` on a local cluster of ``--workers`` workers (default 2), its
table written after every batch of points (``--write-every 0``), so that the table shows what is
done. Once the table shows the next quarter of the points (a quarter, a half, three quarters of
them; at least one point more than the segment started with: a state, not a time), the study's
workers are stopped (SIGSTOP: no point can finish meanwhile, so the study is surely mid-way),
the study gets SIGINT, the workers go on (SIGCONT): a real interruption, which must end with
exit 130, every point the table showed still there and points left to run. Then ``--resume``,
and so on: three interruptions, then a last ``--resume`` to the end. The same study then runs
once straight through. Printed: per segment its exit status, the points in the table when it
started, when it got SIGINT and when it ended, the seconds to its first new points (the study's
start: the check of every point, the cluster) and the load average; whether the two tables hold
every point once and are equal (wall-clock columns aside); the resident memory (RSS) of the
study's client process and of each worker, sampled every 0.5 s while points come (the summary
and plots written after the last point left out), at the first sample and at the last: flat
means the last is within a few MB of the first.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from scan_nodes.sim.proctree import command_line, descendants

INTERRUPTIONS = 3
SAMPLE_S = 0.5  # between two samples of the processes' memory
POLL_S = 0.02  # between two looks at the table's row count (its footer: about a millisecond)


def study_text(points: int, duration_s: float) -> tuple[str, int]:
    """The study file's text and its number of points (``points`` rounded down to a grid)."""
    large = max(1, min(40, points))
    small = max(1, points // large)
    u_large = [round(5.0 + 15.0 * i / max(large - 1, 1), 6) for i in range(large)]
    u_small = [round(5.0 + 25.0 * i / max(small - 1, 1), 6) for i in range(small)]
    # One metric in the summary, not the five by default: the soak compares tables, and each of its
    # five studies draws the summary's figures as it ends (a third of a second of a core a figure).
    text = (f"description: soak of {large * small} short points\nbase: sine-4ms-u20\nduration_s: {duration_s}\n"
            "metrics: [scan.steady.rms_m]\n"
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
    return [child for child in descendants(pid)
            if (args := command_line(child)) and not any(b"resource_tracker" in a for a in args)]


def _signal_each(pids: list[int], signum: int) -> None:
    for pid in pids:
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass


def interrupt(proc: subprocess.Popen[str]) -> None:
    """SIGINT to the study with its workers stopped meanwhile (no point finishes in between)."""
    stopped = descendants(proc.pid)
    _signal_each(stopped, signal.SIGSTOP)
    try:
        proc.send_signal(signal.SIGINT)
    finally:
        _signal_each(stopped, signal.SIGCONT)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def segment(cmd: list[str], table: Path, total: int, stop_at: int | None) -> dict[str, Any]:
    """One ``./scanner study`` run, interrupted (:func:`interrupt`) once its table shows
    ``stop_at`` points and more than it started with; its status, the table's points when it
    started, at the signal and at its end, and the RSS of its processes while points came."""
    started = time.monotonic()
    load_before = _load()
    start_rows = rows_done(table)
    # Its stderr to a file, not a pipe this loop would not read: a full pipe stops the study.
    err_file = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err_file, text=True)
    memory: dict[str, list[float]] = {}
    last_rows, first_rows_s, signalled_at = start_rows, None, None
    next_sample = 0.0
    from scan_nodes.sim.signals import active_request

    request = active_request()
    while proc.poll() is None:
        if request is not None and request.requested and signalled_at is None:  # the soak itself was told to stop
            interrupt(proc)
            signalled_at = rows_done(table)
        done = rows_done(table)
        if done > start_rows and first_rows_s is None:
            first_rows_s = time.monotonic() - started
        # Sampled while points come: from the first new points to the last (not the summary after).
        coming = done > start_rows and (done > last_rows or (done < total and signalled_at is None))
        if coming and time.monotonic() >= next_sample:
            next_sample = time.monotonic() + SAMPLE_S
            for name, pid in [("client", proc.pid)] + [(f"worker {i + 1}", w) for i, w in enumerate(sorted(_workers(proc.pid)))]:
                rss = _rss_mb(pid)
                if rss is not None:
                    memory.setdefault(name, []).append(rss)
        last_rows = max(last_rows, done)
        if stop_at is not None and signalled_at is None and done >= stop_at and done > start_rows:
            interrupt(proc)
            signalled_at = done
        time.sleep(POLL_S)
    err_file.seek(0)
    err = err_file.read()
    err_file.close()
    return {"status": proc.returncode, "start_rows": start_rows, "signalled_at": signalled_at, "rows": rows_done(table),
            "first_rows_s": first_rows_s, "wall_s": time.monotonic() - started, "load": (load_before, _load()),
            "memory": memory, "last_line": (err.strip().splitlines() or [""])[-1]}


def real_interruption(s: dict[str, Any], total: int) -> bool:
    """Exit 130, every point the table showed at the signal kept, points left to run."""
    return s["status"] == 130 and s["signalled_at"] is not None and s["signalled_at"] <= s["rows"] < total


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="./scanner bench soak", description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=2000, help="points of the study (default 2000)")
    parser.add_argument("--duration", type=float, default=0.02, metavar="S", help="simulated seconds a point (default 0.02)")
    parser.add_argument("--workers", type=int, default=2, help="local workers (default 2)")
    parser.add_argument("--write-every", type=float, default=0.0, metavar="S",
                        help="the study's --write-every (default 0: the table after every batch, so it shows what is done)")
    parser.add_argument("--keep", metavar="DIR", help="keep the study folders in DIR")
    args = parser.parse_args(argv)
    if args.points < INTERRUPTIONS + 2:
        print(f"scanner bench soak: --points must be >= {INTERRUPTIONS + 2} (three interruptions mid-way), got {args.points}",
              file=sys.stderr)
        return 2
    from scan_nodes.sim.signals import active_request

    cli = [sys.executable, "-m", "scan_nodes.cli.main", "study"]
    with tempfile.TemporaryDirectory(prefix="scanner-soak-") as tmp:
        root = Path(args.keep) if args.keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        study = root / "soak.yaml"
        text, total = study_text(args.points, args.duration)
        study.write_text(text)
        soaked, straight = root / "soaked", root / "straight"
        base = [str(study), "--workers", str(args.workers), "--yes", "--write-every", f"{args.write_every:g}"]
        segments = []
        started = time.monotonic()
        for k in range(INTERRUPTIONS + 1):
            resume = ["--resume"] if k else []
            # The next quarter of all the points, not a quarter more than the segment started with:
            # the points a signal finds finished pile up over the segments, and three quarters
            # more would reach the end before the third interruption.
            stop_at = total * (k + 1) // (INTERRUPTIONS + 1) if k < INTERRUPTIONS else None
            segments.append(segment(cli + base + ["--out", str(soaked), *resume], soaked / "results.parquet", total, stop_at))
            request = active_request()
            if request is not None and request.requested:
                return request.exit_code
        soak_s = time.monotonic() - started
        reference = segment(cli + base + ["--out", str(straight)], straight / "results.parquet", total, None)
        once, equal = compare(soaked / "results.parquet", straight / "results.parquet", total)
        print(f"study soak: {total} points of {args.duration:g} s (core engine) on {args.workers} local workers, "
              f"interrupted {INTERRUPTIONS} times and resumed ({soak_s:.0f} s), then straight through ({reference['wall_s']:.0f} s)")
        for k, s in enumerate(segments + [reference]):
            label = "straight" if k == len(segments) else f"segment {k + 1}"
            at = f", SIGINT at {s['signalled_at']}" if s["signalled_at"] is not None else ""
            first = f"first new points after {s['first_rows_s']:.1f} s" if s["first_rows_s"] is not None else "no new points"
            print(f"  {label}: exit {s['status']}, points {s['start_rows']} at start{at}, {s['rows']} at exit; {first}, "
                  f"{s['wall_s']:.0f} s in all; load average {s['load'][0]} -> {s['load'][1]}")
            for name, values in s["memory"].items():
                if values:
                    print(f"    {name:<9} RSS {values[0]:7.1f} MB at its first points, {values[-1]:7.1f} MB at its last "
                          f"(max {max(values):.1f}, {len(values)} samples)")
            if s["status"] not in (0, 130):
                print(f"    its last line: {s['last_line']}")
        real = sum(real_interruption(s, total) for s in segments[:INTERRUPTIONS])
        print(f"  real interruptions (exit 130, every point shown kept, points left): {real} of {INTERRUPTIONS}; "
              f"every point once: {once}; equal to the straight run (wall-clock columns aside): {equal}")
        ok = (once and equal and real == INTERRUPTIONS and segments[-1]["status"] == 0 and reference["status"] == 0)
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
