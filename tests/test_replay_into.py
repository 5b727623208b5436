"""Replaying a recorded bag into nodes of the graph (``sim/replay_into.py``).

Unchanged nodes reproduce their recorded outputs bit for bit, for every node kind, in section 6
(4 ms / dual rate 4-1 ms) and section 7.2 (0.1 ms); a changed controller bound shows exactly
where and how much the commands change, checked against the core controller run open-loop on
the recorded states and demands (an independent path: no ROS, no engine, no bag replay).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

DURATION_S = 0.1
# Node kinds and the nodes replayed for each (both mirrors at once where there are two).
KINDS = {
    "demand_generator": ("demand_generator",),
    "plant": ("large_plant", "small_plant"),
    "controller": ("large_controller", "small_controller"),
    "scan_geometry": ("scan_geometry",),
}


def spec_of(name: str):
    from scan_nodes.sim.run import resolve_run

    return resolve_run(name, duration_s=DURATION_S).spec


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from scan_nodes.sim.inprocess import run_in_process

    out = {}
    for name in ("section6", "section7.2"):
        bag = tmp_path_factory.mktemp("replay_into") / name
        run_in_process(spec_of(name), str(bag))
        out[name] = bag
    return out


@pytest.fixture(scope="module")
def recorded(bags: dict[str, Path]) -> dict[str, Any]:
    """The two recorded bags, loaded once for the file's tests (each load reads and decodes every message)."""
    from scan_nodes.bag import load_bag

    return {name: load_bag(bag) for name, bag in bags.items()}


@pytest.mark.parametrize("scenario_name", ["section6", "section7.2"])
@pytest.mark.parametrize("kind", list(KINDS))
def test_unchanged_nodes_reproduce_their_recorded_outputs(bags: dict[str, Path], recorded: dict[str, Any],
                                                          scenario_name: str, kind: str) -> None:
    from scan_nodes.sim.replay_into import replay_into

    comparison = replay_into(bags[scenario_name], KINDS[kind], spec_of(scenario_name))
    recording = recorded[scenario_name]
    assert comparison.identical, [t for t in comparison.topics if not t.identical]
    assert comparison.steps == recording.count("/clock")
    for topic in comparison.topics:
        n = recording.count(topic.topic)
        assert n > 0 and topic.recorded == topic.replayed == topic.equal == n, topic
        assert topic.fields == () and topic.first_difference_ns is None


def test_replayed_loop_records_a_bag_equal_to_the_recording(bags: dict[str, Path], recorded: dict[str, Any],
                                                            tmp_path: Path) -> None:
    """Plants and controllers replayed together (they feed each other; only the demand comes from the
    bag): the whole new bag, stand-ins' topics included, equals the recorded one but for wall-clock times."""
    from scan_nodes.bag import load_bag
    from scan_nodes.bag.columns import compare_columns
    from scan_nodes.sim.replay_into import replay_into

    out = tmp_path / "out"
    nodes = KINDS["plant"] + KINDS["controller"]
    comparison = replay_into(bags["section7.2"], nodes, spec_of("section7.2"), out)
    assert comparison.identical and comparison.out_bag == out
    differences = compare_columns(recorded["section7.2"].topics, load_bag(out).topics)
    assert [d for d in differences if ".solve_time:" not in d] == []
    # The check can fail: the solve times are wall-clock, so they do differ.
    assert any(".solve_time:" in d for d in differences)


def open_loop_commands(recorded, mirror: str, u0_v: float, control_period_s: float) -> np.ndarray:
    """The core controller stepped at the recorded control instants on the recorded inputs:
    the latest state and demand sample stamped at or before each instant."""
    from scan_nodes.core.controller import ControllerConfig, TrackingController

    state, demand = recorded[f"/{mirror}/state"], recorded[f"/{mirror}/demand"]
    controller = TrackingController(ControllerConfig(mirror, u0_v=u0_v, control_period_s=control_period_s))
    voltages = []
    for t in recorded[f"/{mirror}/command"]["stamp_ns"]:
        i = np.searchsorted(state["stamp_ns"], t, side="right") - 1
        j = np.searchsorted(demand["stamp_ns"], t, side="right") - 1
        x = (state["angle"][i], state["velocity"][i], state["current"][i])
        voltages.append(controller.step(x, demand["angle"][j]).voltage)
    return np.asarray(voltages)


def test_open_loop_core_controller_reproduces_the_recorded_commands(recorded: dict[str, Any]) -> None:
    """The reference of the next test is right: at the recorded bound it gives the recorded voltages."""
    bag = recorded["section6"]
    np.testing.assert_array_equal(open_loop_commands(bag, "large", 20.0, 0.004), bag["/large/command"]["voltage"])


def test_changed_bound_differs_where_the_open_loop_core_controller_says(bags: dict[str, Path], recorded: dict[str, Any],
                                                                       tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.replay_into import format_comparison, replay_into

    out = tmp_path / "u10"
    comparison = replay_into(bags["section6"], "large_controller", spec_of("section6"), out,
                             params={"large_controller.u0_v": 10})
    command = recorded["section6"]["/large/command"]
    expected = open_loop_commands(recorded["section6"], "large", 10.0, 0.004)
    differ = expected != command["voltage"]
    assert differ.any() and not differ.all()  # the first period's 0 V is common to both bounds

    np.testing.assert_array_equal(load_bag(out)["/large/command"]["voltage"], expected)
    result = comparison["/large/command"]
    assert result.first_difference_ns == command["stamp_ns"][np.argmax(differ)]
    assert result.equal == np.count_nonzero(~differ)
    voltage = {f.field: f for f in result.fields}["voltage"]
    assert voltage.differing == np.count_nonzero(differ)
    assert voltage.largest == np.max(np.abs(expected - command["voltage"]))
    assert [f.field for f in result.fields] == ["voltage"]  # saturated: +/- u0 either way
    # The status says the bound at once: u_min/u_max differ from the first instant.
    status = comparison["/large/controller_status"]
    assert status.first_difference_ns == 0 == comparison.first_difference_ns
    assert {f.field: f.largest for f in status.fields}["u_max"] == 10.0
    # The small mirror's loop is not replayed: not compared.
    assert {t.topic for t in comparison.topics} == {"/large/command", "/large/controller_status"}
    text = format_comparison(comparison)
    assert f"voltage: {voltage.differing} differ from t = 0.004 s, largest |difference| 30" in text
    assert "DIFFERENT: first at t = 0 s" in text


@pytest.mark.parametrize("name", ["section6", "section7.2-sensed"])
def test_node_outputs_table_matches_the_nodes_publishers(name: str) -> None:
    from scan_nodes.sim.graph import NODE_NAMES, SENSING_NODES
    from scan_nodes.sim.inprocess import build_nodes, close_nodes, private_context
    from scan_nodes.sim.replay_into import graph_topics, node_outputs

    spec = spec_of(name)
    sensing = set(SENSING_NODES) if spec.sensed_mirrors() else set()
    with private_context() as context:
        nodes = build_nodes(spec, context, bag_path=None)
        try:
            assert set(nodes) == set(NODE_NAMES) - {"recorder"} - (set(SENSING_NODES) - sensing)
            for name, node in nodes.items():
                assert set(node_outputs(name, spec)) == graph_topics(node)[0], name
        finally:
            close_nodes(nodes)


def test_bag_stores_the_run_it_was_recorded_from(bags: dict[str, Path]) -> None:
    """The replay's run comes from the bag: the stored file gives back every parameter of the recorded spec."""
    from scan_nodes.sim.run import recorded_run

    for name, bag in bags.items():
        recorded = recorded_run(bag).spec
        assert recorded.parameters == spec_of(name).parameters, name
        assert recorded.duration_s == DURATION_S


def test_the_recorded_bag_is_opened_once(bags: dict[str, Path], monkeypatch: pytest.MonkeyPatch) -> None:
    """One reader of the input bag serves the recorded /clock, the recorded outputs and every
    stand-in (five for one replayed controller); the replay's own bag is read once to compare."""
    from scan_nodes.bag.reader import BagReader
    from scan_nodes.sim.replay_into import replay_into

    opened: list[Path] = []
    original_open = BagReader.open

    def counting_open(self: BagReader) -> BagReader:
        opened.append(Path(self.path).resolve())
        return original_open(self)

    monkeypatch.setattr(BagReader, "open", counting_open)
    comparison = replay_into(bags["section6"], "large_controller", spec_of("section6"))
    assert comparison.identical
    assert opened.count(bags["section6"].resolve()) == 1, opened
    assert len(opened) == 2, opened
