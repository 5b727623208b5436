"""``./scanner bench study``: the study it times by default, and its bad input refused in one line.

Issue 19 item 6: the bench's study holds at least 200 points, each as long as the shipped study
makes it (2 s of section 7.2's loops), so the ratio of 2 workers to 1 measures the points, not the
fixed costs. The timing itself is the bench's, never a test's.
"""

from __future__ import annotations

import pytest

from scan_nodes.cli import bench_study


def test_the_default_study_has_200_points_of_the_studys_own_length() -> None:
    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import load_study

    args = bench_study.build_parser().parse_args([])
    assert args.duration is None  # the study's own duration
    study = load_study(args.study)
    assert study.duration_s == 2.0
    assert len(check_study(study, args.engine).points) >= 200


@pytest.mark.parametrize(("argv", "said"), [
    (["--workers", "0"], "argument --workers: must be a whole number of workers from 1 to 64, got '0'"),
    (["--workers", "two"], "argument --workers: must be a whole number of workers from 1 to 64, got 'two'"),
    (["--duration", "-1"], "argument --duration: must be a number of seconds > 0, got '-1'"),
    (["--duration", "nan"], "argument --duration: must be a number of seconds > 0, got 'nan'"),
])
def test_bad_input_is_one_line_and_exit_2(argv: list[str], said: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stopped:
        bench_study.main(argv)
    assert stopped.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"./scanner bench study: error: {said}"
