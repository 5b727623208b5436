"""The sensing study (issue 18): its design space, the 'integers' draws of noise seeds, and the
threshold its summary states, on hand-made rows whose answer is known."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros


def small_study(threshold: dict) -> object:
    from scan_nodes.study.spec import parse_study

    data = {
        "base": "section7.2-sensed",
        "grid": {
            "encoder": {"8 bit": {"large_sensor.angle_resolution_bits": 8}, "12 bit": {"large_sensor.angle_resolution_bits": 12},
                        "16 bit": {"large_sensor.angle_resolution_bits": 16}},
            "estimator": {"estimate": {"large_controller.feedback": "estimate"}, "true state": {"large_controller.feedback": "state"}},
        },
        "monte_carlo": {"samples": 3, "seed": 5, "params": {"large_sensor.seed": {"integers": [0, 1000]}}},
        "threshold": threshold,
    }
    return parse_study(data, "test.yaml", "test")


THRESHOLD = {"axis": "encoder", "reference": {"estimator": "true state"}, "within": 0.1, "metrics": ["scan.steady.rms_m"]}


def test_integers_draw_whole_numbers_from_the_samples_stream() -> None:
    study = small_study(THRESHOLD)
    points = study.points()
    seeds = [p.values["large_sensor.seed"] for p in points[:3]]
    assert seeds == [int(np.random.default_rng([5, s]).integers(0, 1000)) for s in range(3)]
    assert all(isinstance(v, int) for v in seeds)
    # Common random numbers: every grid point gets the same seeds.
    assert [p.values["large_sensor.seed"] for p in points[3:6]] == seeds


@pytest.mark.parametrize(("spec", "words"), [
    ({"integers": [5, 5]}, "integers takes two whole numbers [lo, hi) with lo < hi"),
    ({"integers": [0.5, 3]}, "integers takes two whole numbers"),
    ({"integers": [0, 3], "relative": True}, "relative applies to uniform and normal, not integers"),
])
def test_bad_integers_are_refused(spec: dict, words: str) -> None:
    from scan_nodes.study.errors import StudyError
    from scan_nodes.study.spec import _distribution

    with pytest.raises(StudyError, match=None) as info:
        _distribution("s.yaml", "monte_carlo.params.x", spec)
    assert words in str(info.value)


@pytest.mark.parametrize(("threshold", "words"), [
    ({**THRESHOLD, "axis": "bits"}, "threshold.axis must name a grid axis"),
    ({**THRESHOLD, "reference": {"estimator": "kalman"}}, "'kalman' is not one of its values"),
    ({**THRESHOLD, "reference": {"encoder": "8 bit"}}, "other than encoder"),
    ({**THRESHOLD, "within": -1}, "threshold.within must be a number >= 0"),
    ({**THRESHOLD, "by": "x"}, "unknown key(s) by"),
])
def test_bad_thresholds_are_refused(threshold: dict, words: str) -> None:
    from scan_nodes.study.errors import StudyError

    with pytest.raises(StudyError) as info:
        small_study(threshold)
    assert words in str(info.value)


def test_threshold_is_the_first_value_from_which_every_finer_one_is_within() -> None:
    from scan_nodes.study.summary import threshold_answers

    study = small_study(THRESHOLD)
    # Reference 1.0 everywhere; the estimate: 8 bit [2, 2, 2], 12 bit [1.05, 1.05, 1.5], 16 bit [1.0, 1.0, 1.0]:
    # median within from 12 bit, 95 % quantile (1.455 at 12 bit) only from 16 bit.
    values = {("8 bit", "estimate"): [2.0] * 3, ("12 bit", "estimate"): [1.05, 1.05, 1.5], ("16 bit", "estimate"): [1.0] * 3}
    rows = []
    for p in study.points():
        key = (p.labels["encoder"], p.labels["estimator"])
        sample = int(p.id.split("-m")[1])
        rows.append({"id": p.id, "status": "ok", **p.labels, "scan.steady.rms_m": values.get(key, [1.0] * 3)[sample]})
    answers = {a["statistic"]: a for a in threshold_answers(study, rows)}
    assert answers["median"]["from"] == "12 bit" and answers["95 % quantile"]["from"] == "16 bit"
    assert answers["median"]["ratios"] == [2.0, 1.05, 1.0]
    assert answers["95 % quantile"]["ratios"][1] == pytest.approx(np.percentile([1.05, 1.05, 1.5], 95))
    # A value that falls out again resets the answer: 'never' when the finest is not within.
    values[("16 bit", "estimate")] = [1.2] * 3
    rows = [{**r, "scan.steady.rms_m": values.get((r["encoder"], r["estimator"]), [1.0] * 3)[int(r["id"].split("-m")[1])]}
            for r in rows]
    assert {a["from"] for a in threshold_answers(study, rows)} == {None}


@pytest.fixture(scope="module")
def sensing_plan():
    """The shipped sensing study, checked once for the tests of this file (its many points)."""
    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import load_study

    return check_study(load_study("sensing"), "core")


@requires_ros
def test_the_sensing_study_spans_the_issues_design_space(sensing_plan) -> None:
    plan = sensing_plan
    study = plan.study
    assert study.base == "section7.2-sensed" and study.monte_carlo is not None and study.monte_carlo.samples == 8
    seen = set()
    for p in plan.points:
        v = p.values
        bits = v["large_sensor.angle_resolution_bits"]
        assert v["small_sensor.angle_resolution_bits"] == bits
        # 0.5 LSB of noise over +/-15 deg.
        assert v["large_sensor.angle_noise_deg"] == v["small_sensor.angle_noise_deg"] == pytest.approx(0.5 * 30.0 / 2**bits, rel=1e-15)
        feedback = v["large_controller.feedback"]
        estimator = "true state" if feedback == "state" else v["large_estimator.disturbance"]
        assert v["small_sensor.measure_current"] == v["large_sensor.measure_current"]
        seen.add((bits, estimator, v["large_sensor.measure_current"], v["large_plant.disturbance_sine_nm"], v["large_plant.disturbance_sine_hz"]))
    assert seen == {(b, e, c, a, 50.0) for b in (8, 10, 12, 14, 16, 20) for e in ("none", "torque", "true state")
                    for c in (True, False) for a in (0.0, 0.005)}
    assert study.threshold is not None and study.threshold.within == 0.1


@requires_ros
def test_a_sensing_point_has_every_metric_the_study_names(sensing_plan, tmp_path: Path) -> None:
    from scan_nodes.study.run import PointTask, run_point

    plan = sensing_plan
    point = plan.points[0]
    row = run_point(PointTask(point.id, plan.study.base, point.overrides(plan.study.fixed), 0.6, "core"))
    assert row["status"] == "ok", row["error"]
    assert sorted(set(plan.study.metrics) - set(row)) == []
    assert math.isfinite(row["mirrors.small.estimation_error.angle.steady.rms_deg"])
