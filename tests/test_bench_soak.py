"""``./scanner bench soak``: three real interruptions, each a state the table shows, then equal tables.

The soak interrupts a study each time its table shows the next quarter of the points (at least one
more than the segment started with), with the study's workers stopped meanwhile (no point can finish between the
look at the table and the signal), so each interruption lands mid-study whatever the machine's
speed, as long as a point takes longer than the study's work on a batch of points (the rewrite of
a table of a few rows): here 30 s simulated a point (0.1 s of a core) on one worker. At 10 s
(0.035 s), a study under load (load average 11 on two cores) had its table show 12 of its 16
points at once, its next segments began past their quarters and the third ran to its end. A run
that the signal reached after its last point (exit 0) would not be one of the three, and the
soak says so (issue 17: its 200-point run was interrupted once, not three times).
"""

from __future__ import annotations

import re
import subprocess
import sys

from conftest import requires_ros

CLI = [sys.executable, "-m", "scan_nodes.cli.main"]


@requires_ros
def test_the_soak_interrupts_three_times_mid_study_and_the_tables_are_equal() -> None:
    run = subprocess.run(CLI + ["bench", "soak", "--points", "16", "--duration", "30", "--workers", "1"],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    segments = [line for line in lines if re.match(r"  segment \d:", line)]
    assert len(segments) == 4, run.stdout
    for line in segments[:3]:
        found = re.match(r"  segment \d: exit (\d+), points (\d+) at start, SIGINT at (\d+), (\d+) at exit", line)
        assert found, line
        status, start, signalled, end = map(int, found.groups())
        assert status == 130 and start < signalled <= end < 16, line  # mid-way, every point shown kept
    assert re.match(r"  segment 4: exit 0, points \d+ at start, 16 at exit", segments[3]), segments[3]
    assert "real interruptions (exit 130, every point shown kept, points left): 3 of 3; every point once: True; " \
           "equal to the straight run (wall-clock columns aside): True" in run.stdout
    assert re.search(r"client +RSS +[\d.]+ MB at its first points", run.stdout)


@requires_ros
def test_the_soak_refuses_too_few_points_in_one_line() -> None:
    run = subprocess.run(CLI + ["bench", "soak", "--points", "3"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == ["scanner bench soak: --points must be >= 5 (three interruptions mid-way), got 3"]
