"""``./scanner solve`` (scan_nodes.cli.solve): output, JSON keys, refusals and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from scan_nodes.cli.solve import main


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_table_5_as_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "--mirror", "large", "--design", "c0", "--u0", "10", "--target-deg", "8.35", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert {"first_sign", "intervals_s", "total_time_s", "terminal_error"} <= set(data)
    assert data["first_sign"] == 1
    # Table 5 to its printing (tolerances as in test_timeoptimal.py)
    assert data["intervals_s"][0] == pytest.approx(0.04967, abs=5e-6)
    assert data["intervals_s"][1] == pytest.approx(0.038238, rel=1e-4)
    assert data["intervals_s"][2] == pytest.approx(0.00041643, abs=5e-6)
    assert data["total_time_s"] == pytest.approx(0.088324, rel=1e-4)
    assert data["terminal_error"] <= 1e-9


def test_table_3_second_order_text(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--design", "damped", "--order", "2", "--u0", "10", "--target-deg", "8.35")
    assert code == 0
    assert "first sign: +1" in out
    assert "interval 1: 0.1271" in out and "interval 2: 0.0065" in out and "interval 3" not in out
    assert "total time: 0.1336" in out
    assert "terminal error:" in out


def test_hold_uses_the_equilibrium(capsys: pytest.CaptureFixture[str]) -> None:
    # model-facts: equilibrium target at 8.35 deg, u0 = 10 V -> third interval 0.000959 s
    code, out, _ = run(capsys, "--design", "damped", "--u0", "10", "--target-deg", "8.35", "--hold", "--json")
    assert code == 0
    assert json.loads(out)["intervals_s"][2] == pytest.approx(0.000959, abs=5e-7)
    code, out, _ = run(capsys, "--design", "damped", "--u0", "10", "--target-deg", "8.35", "--hold")
    assert "holding voltage u_e = 5.9478 V" in out


def test_initial_state_and_empty_plan(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--target-deg", "2", "--x0", "2,0,0", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["first_sign"] == 0 and data["intervals_s"] == [] and data["total_time_s"] == 0.0
    code, out, _ = run(capsys, "--mirror", "small", "--target-deg", "-1", "--x0", "1,-200,0.5", "--json")
    assert code == 0 and json.loads(out)["first_sign"] == -1


def test_nominal_is_refused_without_traceback(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "--design", "nominal", "--target-deg", "3")
    assert code == 2 and out == ""
    assert "design 'nominal' has complex eigenvalues" in err and "use 'c0' or 'damped'" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["--target-deg", "3", "--u0", "-5"], "--u0 must be a finite voltage > 0 V"),
        (["--target-deg", "3", "--u0", "nan"], "--u0"),
        (["--target-deg", "inf"], "--target-deg"),
        (["--target-deg", "abc"], "--target-deg"),
        (["--target-deg", "3", "--mirror", "medium"], "--mirror"),
        (["--target-deg", "3", "--design", "stiff"], "--design"),
        (["--target-deg", "3", "--order", "4"], "--order"),
        (["--target-deg", "3", "--x0", "1,2"], "--x0 must be 3 finite numbers"),
        (["--target-deg", "3", "--order", "2", "--x0", "1,2,3"], "--x0 must be 2 finite numbers"),
        (["--target-deg", "3", "--x0", "a,b,c"], "--x0"),
        ([], "--target-deg"),
    ],
)
def test_bad_input_names_the_parameter(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err


def test_module_runs_as_a_program() -> None:
    # The installed package (on the PYTHONPATH that ./scanner sets), whose kernels' compiled cache
    # the build warmed: the source tree's copy would compile every kernel afresh in a clean clone.
    done = subprocess.run(
        [sys.executable, "-m", "scan_nodes.cli.solve", "--mirror", "small", "--u0", "20", "--target-deg", "3.57", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    assert data["total_time_s"] == pytest.approx(0.016257, rel=1e-4)  # Table 8
    bad = subprocess.run(
        [sys.executable, "-m", "scan_nodes.cli.solve", "--design", "nominal", "--target-deg", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
