"""``./scanner replay``: bounded arguments, the bound in a one-line error, exit 2; a bag that
cannot be read is one line too.

``--clock-period 1e-12`` used to mean a /clock tick per nanosecond (a replay that never
ended), ``inf`` a traceback. The argument checks run before ROS starts, so these tests need
no ROS; a nonexistent bag path shows that an accepted value got past them.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import requires_ros

from scan_nodes.cli import replay

NO_BAG = "/nonexistent/bag"


@pytest.mark.parametrize("args, message", [
    (["--clock-period", "1e-12"], "--clock-period must be 1e-05..1 s, got 1e-12"),
    (["--clock-period", "inf"], "--clock-period must be 1e-05..1 s, got inf"),
    (["--clock-period", "nan"], "--clock-period must be 1e-05..1 s, got nan"),
    (["--clock-period", "0"], "--clock-period must be 1e-05..1 s, got 0"),
    (["--clock-period", "-0.001"], "--clock-period must be 1e-05..1 s, got -0.001"),
    (["--clock-period", "1.5"], "--clock-period must be 1e-05..1 s, got 1.5"),
    (["--rate", "-1"], "--rate must be 0 (as fast as possible) or 0.01..1000 x real time, got -1"),
    (["--rate", "1e-9"], "--rate must be 0 (as fast as possible) or 0.01..1000 x real time, got 1e-09"),
    (["--rate", "inf"], "--rate must be 0 (as fast as possible) or 0.01..1000 x real time, got inf"),
    (["--rate", "nan"], "--rate must be 0 (as fast as possible) or 0.01..1000 x real time, got nan"),
    (["--rate", "1e4"], "--rate must be 0 (as fast as possible) or 0.01..1000 x real time, got 10000"),
])
def test_out_of_range_arguments_name_the_bound(args: list[str], message: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    assert replay.main([NO_BAG, *args]) == 2
    assert capsys.readouterr().err == f"scanner replay: {message}\n"


@pytest.mark.parametrize("args", [
    ["--clock-period", "1e-5"], ["--clock-period", "1"], ["--rate", "0"], ["--rate", "0.01"],
    ["--rate", "1000"], [],
])
def test_values_at_the_bounds_are_accepted(args: list[str], capsys) -> None:
    assert replay.main([NO_BAG, *args]) == 2  # refused only for the missing bag
    assert capsys.readouterr().err == f"scanner replay: no bag at {NO_BAG}\n"


def test_the_bounds_are_the_named_constants() -> None:
    low, high = replay.CLOCK_PERIOD_RANGE_S
    namespace = argparse.Namespace(rate=1.0, clock_period=low * 0.999)
    assert replay.argument_problem(namespace) is not None
    namespace.clock_period = high
    assert replay.argument_problem(namespace) is None


def test_a_duration_is_not_an_argument_of_replay(capsys) -> None:
    with pytest.raises(SystemExit) as exit_request:
        replay.main([NO_BAG, "--duration", "1e12"])
    assert exit_request.value.code == 2
    assert "unrecognized arguments: --duration 1e12" in capsys.readouterr().err


@requires_ros
@pytest.mark.parametrize("damage", ["metadata", "random"])
def test_a_bag_that_cannot_be_read_is_one_line(tmp_path: Path, damage: str) -> None:
    from scan_nodes.bag import SCAN_TOPICS, BagWriter

    bag = tmp_path / "run"
    with BagWriter(bag, SCAN_TOPICS):
        pass
    if damage == "metadata":
        (bag / "metadata.yaml").write_text("this: is: not [valid yaml")
        expected = "metadata.yaml is not valid YAML"
    else:
        shutil.rmtree(bag)
        bag.mkdir()
        (bag / "x.mcap").write_bytes(bytes(range(256)) * 4)
        expected = "is not an MCAP file (bad magic"
    proc = subprocess.run([sys.executable, "-m", "scan_nodes.cli.replay", str(bag), "--rate", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and expected in proc.stderr, proc.stderr
