"""Per topic, the bag holds exactly the messages the periods and the duration call for.

The engine steps t = 0, step, ..., up to the duration inclusive; a node with period P
publishes at every multiple of P in that range (floor(duration / P) + 1 times) and ``/clock``
goes out once per step. Header stamps are those simulated instants, exactly; the recorder
logs each message at the instant it was published (it runs last in the step).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

MS = 1_000_000  # ns

# scenario, duration, and the period (ns) behind every topic, read from the scenario's
# definition in scenarios.py (section 7.2: 0.1 ms control, 4 ms demand and scan points;
# section 6: large mirror 4 ms, small mirror 1 ms).
CASES = {
    "section7.2": (0.02, {"step": MS // 10, "demand": 4 * MS, "large": MS // 10, "small": MS // 10, "scan": 4 * MS, "ideal": 1000 * MS}),
    # a duration that is not a multiple of the demand period: the last sample is at 20 ms
    "section7.2-odd": (0.0205, {"step": MS // 10, "demand": 4 * MS, "large": MS // 10, "small": MS // 10, "scan": 4 * MS, "ideal": 1000 * MS}),
    "section6": (0.04, {"step": MS, "demand": 4 * MS, "large": 4 * MS, "small": MS, "scan": 4 * MS, "ideal": 1000 * MS}),
}
TOPIC_PERIOD = {
    "/clock": "step",
    "/large/demand": "demand",
    "/small/demand": "demand",
    "/large/command": "large",
    "/large/controller_status": "large",
    "/large/state": "large",
    "/small/command": "small",
    "/small/controller_status": "small",
    "/small/state": "small",
    "/scan/point": "scan",
    "/joint_states": "scan",
    "/scan/trail": "scan",
    "/scan/ideal": "ideal",  # at the start, then once a simulated second
}


@pytest.fixture(scope="module", params=sorted(CASES))
def recorded(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.scenarios import scenario

    case = request.param
    duration_s, periods = CASES[case]
    bag = tmp_path_factory.mktemp("counts") / case
    spec = scenario(case.removesuffix("-odd")).spec.with_overrides({}, duration_s)
    summary = run_in_process(spec, str(bag))
    return case, duration_s, periods, summary, load_bag(bag)


def expected_count(duration_s: float, period_ns: int) -> int:
    return int(round(duration_s * 1e9)) // period_ns + 1


def test_every_topic_has_the_count_of_its_period(recorded) -> None:
    case, duration_s, periods, summary, data = recorded
    assert set(data.topics) == set(TOPIC_PERIOD)
    counts = {topic: data.count(topic) for topic in TOPIC_PERIOD}
    expected = {topic: expected_count(duration_s, periods[key]) for topic, key in TOPIC_PERIOD.items()}
    assert counts == expected
    # e.g. section 7.2 for 20 ms: 201 steps, demand 20 ms / 4 ms + 1 = 6
    assert summary.steps == expected["/clock"]
    assert summary.received == counts  # what the recorder received is what is in the bag


def test_stamps_are_the_simulated_instants_and_log_times_equal_them(recorded) -> None:
    case, duration_s, periods, summary, data = recorded
    for topic, key in TOPIC_PERIOD.items():
        columns = data[topic]
        period = periods[key]
        n = expected_count(duration_s, period)
        instants = np.arange(n, dtype=np.int64) * period
        # exact multiples of the period, in order, none missing, none doubled
        np.testing.assert_array_equal(columns["stamp_ns"], instants, err_msg=topic)
        np.testing.assert_array_equal(columns["log_time_ns"], columns["stamp_ns"], err_msg=topic)


def test_frame_ids_name_the_mirror(recorded) -> None:
    _case, _d, _p, _s, data = recorded
    for topic in TOPIC_PERIOD:
        if topic.startswith(("/large/", "/small/")):
            assert set(data[topic]["frame_id"]) == {topic.split("/")[1]}, topic
    assert set(data["/scan/point"]["frame_id"]) == {"scan_plane"}
