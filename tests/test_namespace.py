"""A run under a ROS namespace: every node and topic under it, the values those of the plain run.

Topic names are relative to the node's namespace (``large/state``; ``/clock`` global), so
``./scanner sim --namespace /sc1`` (``scanner_run.namespace`` in a run description) and a node
started alone with ``-r __ns:=/sc1`` put the graph under ``/sc1``; the bag stores the full names
and the namespace, and the readers (analysis, replay into nodes) find the topics under it.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import requires_ros
from test_graph_determinism import differences

from scan_nodes.core.topics import GRAPH_RELATIVE_TOPICS, infer_namespace, relative_name, resolve_topic

NS = "/sc1"


def test_relative_names_resolve_under_the_namespace_and_clock_stays_global() -> None:
    assert resolve_topic(NS, "large/state") == "/sc1/large/state"
    assert resolve_topic("", "large/state") == "/large/state"
    assert resolve_topic("/", "scan/point") == "/scan/point"
    assert resolve_topic("/a/b", "/clock") == "/clock"
    assert relative_name(NS, "/sc1/small/command") == "small/command"
    assert relative_name(NS, "/clock") is None
    assert relative_name("", "/large/state") == "large/state"


def test_the_namespace_is_inferred_from_the_topic_names() -> None:
    assert infer_namespace(["/clock", "/sc1/a/large/state"]) == "/sc1/a"
    assert infer_namespace(["/clock", "/large/demand"]) == ""
    assert infer_namespace(["/clock", "/other"]) == ""
    assert all(not t.startswith("/") for t in GRAPH_RELATIVE_TOPICS)


@requires_ros
@pytest.mark.parametrize("given, expected", [("/sc1", "/sc1"), ("sc1", "/sc1"), ("/", ""), ("", ""), ("/a/b_2", "/a/b_2")])
def test_a_namespace_is_taken_as_rcl_takes_it(given: str, expected: str) -> None:
    from scan_nodes.sim.graph import check_namespace

    assert check_namespace(given) == expected


@requires_ros
@pytest.mark.parametrize(
    "bad, reason",
    [
        ("/sc1/", "must not end with a '/'"),
        ("/1x", "must not have a token that starts with a number"),
        ("/a b", "must not contain characters other than alphanumerics"),
        ("/a//b", "must not contain repeated '/'"),
    ],
)
def test_a_bad_namespace_is_refused_in_one_line_with_rcls_reason(bad: str, reason: str, capsys) -> None:
    from scan_nodes.cli.sim import main

    assert main(["--scenario", "section6", "--namespace", bad, "--dump-params"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--namespace" in err and reason in err and repr(bad) in err


@requires_ros
def test_the_run_description_holds_the_namespace_and_runs_it_again(tmp_path: Path) -> None:
    from scan_nodes.sim.run import resolve_run

    run = resolve_run("section6", namespace="sc1", duration_s=0.1)
    assert run.spec.namespace == NS
    assert "-r" in run.spec.ros_args("large_plant") and "__ns:=/sc1" in run.spec.ros_args("large_plant")
    assert "__ns:=" not in " ".join(resolve_run("section6").spec.ros_args("large_plant"))
    dumped = tmp_path / "run.yaml"
    dumped.write_text(run.to_yaml(), encoding="utf-8")
    again = resolve_run(str(dumped))
    assert again.spec == run.spec and again.spec.namespace == NS
    assert resolve_run(str(dumped), namespace="/").spec.namespace == ""  # --namespace wins over the file


@requires_ros
def test_a_node_started_alone_with_a_namespace_remap_follows_it() -> None:
    from scan_nodes.nodes.plant import PlantNode
    from scan_nodes.sim.inprocess import private_context

    with private_context() as context:
        node = PlantNode(context=context, cli_args=["--ros-args", "-r", "__node:=large_plant", "-r", f"__ns:={NS}",
                                                    "-p", "mirror:=large", "-p", "use_sim_time:=true"])
        try:
            published = {p.topic_name for p in node.publishers}
            subscribed = {s.topic_name for s in node.subscriptions}
        finally:
            node.destroy_node()
    assert "/sc1/large/state" in published and "/sc1/large/command" in subscribed
    assert "/clock" in subscribed  # the time source's: global


def _strip(data, namespace: str):
    """A decoded bag with its topics renamed as in the root namespace."""
    from scan_nodes.bag.reader import BagData

    def plain(topic: str) -> str:
        rel = relative_name(namespace, topic)
        return topic if rel is None else f"/{rel}"

    return BagData(data.path, {plain(t): m for t, m in data.msgtypes.items()}, {plain(t): c for t, c in data.topics.items()})


@requires_ros
def test_a_namespaced_run_records_the_plain_runs_values_under_the_namespace(tmp_path: Path) -> None:
    from scan_nodes.analysis.runs import run_from_bag
    from scan_nodes.bag import bag_namespace, load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    plain = resolve_run("section6", duration_s=0.1).spec
    spaced = resolve_run("section6", duration_s=0.1, namespace=NS).spec
    run_in_process(plain, str(tmp_path / "plain"))
    summary = run_in_process(spaced, str(tmp_path / "spaced"))
    a, b = load_bag(tmp_path / "plain"), load_bag(tmp_path / "spaced")
    graph_topics = [t for t in b.topics if t != "/clock"]
    assert graph_topics and all(t.startswith("/sc1/") for t in graph_topics)
    assert set(summary.received) == set(b.topics)
    assert bag_namespace(tmp_path / "spaced") == NS and bag_namespace(tmp_path / "plain") == ""
    stripped = _strip(b, NS)
    assert {t: a.count(t) for t in a.topics} == {t: stripped.count(t) for t in stripped.topics}
    assert differences(a, stripped) == []
    # The analysis reads the namespaced bag as the plain one.
    ra, rb = run_from_bag(tmp_path / "plain"), run_from_bag(tmp_path / "spaced")
    assert set(ra.mirrors) == set(rb.mirrors) == {"large", "small"}
    for m in ra.mirrors:
        assert (ra.mirrors[m].angle == rb.mirrors[m].angle).all() and (ra.mirrors[m].t_state == rb.mirrors[m].t_state).all()
    assert (ra.scan.x == rb.scan.x).all()


@requires_ros
def test_replay_into_a_node_of_a_namespaced_bag_reproduces_it(tmp_path: Path) -> None:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.replay_into import replay_into
    from scan_nodes.sim.run import recorded_run, resolve_run

    run_in_process(resolve_run("section6", duration_s=0.05, namespace=NS).spec, str(tmp_path / "bag"))
    spec = recorded_run(tmp_path / "bag").spec
    assert spec.namespace == NS
    comparison = replay_into(tmp_path / "bag", ["large_controller", "scan_geometry"], spec)
    assert comparison.identical
    assert {t.topic for t in comparison.topics} == {
        "/sc1/large/command", "/sc1/large/controller_status", "/sc1/scan/point", "/sc1/joint_states", "/sc1/scan/trail", "/sc1/scan/ideal",
    }
    changed = replay_into(tmp_path / "bag", "large_controller", spec, params={"large_controller.u0_v": 10.0})
    assert not changed["/sc1/large/command"].identical


@requires_ros
def test_the_multi_process_run_under_a_namespace_equals_the_plain_in_process_run(tmp_path: Path) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.multiprocess import run_in_processes
    from scan_nodes.sim.run import resolve_run

    plain = resolve_run("section6", duration_s=0.015).spec
    run_in_process(plain, str(tmp_path / "plain"))
    summary = run_in_processes(resolve_run("section6", duration_s=0.015, namespace=NS).spec, str(tmp_path / "spaced"))
    assert summary.steps == 16 and "/sc1/large/state" in summary.received
    a, b = load_bag(tmp_path / "plain"), _strip(load_bag(tmp_path / "spaced"), NS)
    assert {t: a.count(t) for t in a.topics} == {t: b.count(t) for t in b.topics}
    assert differences(a, b) == []


@requires_ros
def test_the_testing_fixture_runs_a_graph_under_a_namespace(scanner_graph) -> None:
    run = scanner_graph(scenario="section6", duration_s=0.02, namespace=NS)
    assert run.count("/sc1/large/state") == 6 and run.count("/clock") == 21
