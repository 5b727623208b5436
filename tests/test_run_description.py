"""One validated run description: scenario files, ``--params-file``, ``-p``, ``--dump-params``.

Each user-facing case of issue 8 has its test here: an unknown name is refused naming the
closest ones; values are typed as rcl types them (checked against rcl itself); non-finite and
out-of-range values, mismatched mirrors, periods that are not multiples of the step and
unbounded durations are refused before any node or bag exists, in one line, exit 2, in both
modes; later files win, then ``-p``; a dumped run runs again to the same bag, value for value.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import requires_ros

from scan_nodes.sim.graph import MAX_DURATION_S, NODE_NAMES, GraphError, GraphSpec
from scan_nodes.sim.run import resolve_run, scenario_dir, scenario_names
from scan_nodes.sim.scenarios import scenario

# Every scenario of the former code-defined list (`./scanner sim --list` before the files).
FORMER_SCENARIOS = {
    "section6", "section7.1", "section7.2", "section7.2-auto", "section7.1-auto", "damped-sine-1ms-u20", "damped-positioning-u20",
    *(f"{kind}-u{u0}{suffix}" for kind in ("positioning", "square") for u0 in (10, 20) for suffix in (("", "-linear") if kind == "positioning" else ("",))),
    *(f"sine-{label}-u{u0}{suffix}" for label in ("4ms", "1ms", "0.1ms", "dual4-1ms") for u0 in (10, 20) for suffix in ("", "-linear")),
}


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("overrides, message", [
    (["large_controller.u0=10"], "unknown parameter large_controller.u0; did you mean u0_v?"),
    (["larg_controller.u0_v=10"], "unknown node larg_controller; did you mean large_controller"),
    (["demand_generator.large.wavefrom=sine"], "did you mean large.waveform"),
    (["small_controller.mirror=large"], "small_controller.mirror must be small"),
    (["large_plant.mirror=small"], "large_plant.mirror must be large"),
    (["large_controller.control_period_s=.inf"], "large_controller.control_period_s must be a number in [1e-05, 0.1] s, got inf"),
    (["large_controller.u0_v=.nan"], "large_controller.u0_v must be a number in (0, 100] V, got nan"),
    (["large_controller.u0_v='10'"], "large_controller.u0_v must be a number in (0, 100] V, got '10'"),
    (["recorder.bag_path=X"], "recorder.bag_path is set by the runner"),
    (["scan_geometry.latest_only=true"], "scan_geometry.latest_only is set by the runner"),
    (["large_controller.control_period_s=0.0015"], "every period must be a whole multiple of the smallest one"),
    (["large_controller.computation_delay=false"], "large_controller: prediction must be False when computation_delay is False"),
    (["demand_generator.large.waveform=square", "demand_generator.large.phase_shift_deg=auto"], "needs a sine or cosine demand"),
    (["large_controller.u0_v"], "-p takes node.param=value"),
    (["large_controller.u0_v="], "has no value"),
    (["scanner_run.duration=2"], "unknown parameter scanner_run.duration; did you mean duration_s"),
])
def test_a_bad_override_is_refused_in_one_line(overrides: list[str], message: str) -> None:
    with pytest.raises(GraphError) as caught:
        resolve_run("section6", overrides=overrides)
    text = str(caught.value)
    assert message in text and "\n" not in text, text


@pytest.mark.parametrize("duration, message", [(0.0, "got 0.0"), (float("inf"), "got inf"), (MAX_DURATION_S * 2, f"(0, {MAX_DURATION_S:g}] s")])
def test_the_duration_is_finite_and_bounded(duration: float, message: str) -> None:
    with pytest.raises(GraphError, match="duration must be a number in"):
        resolve_run("section6", duration_s=duration)
    with pytest.raises(GraphError) as caught:
        resolve_run("section6", duration_s=duration)
    assert message in str(caught.value)


def test_yaml12_numbers_and_integers_for_doubles() -> None:
    run = resolve_run("section6", overrides=["large_controller.u0_v=1e1", "small_controller.u0_v=10"], duration_s=0.1)
    assert run.spec.parameters["large_controller"]["u0_v"] == 10.0
    value = run.spec.parameters["small_controller"]["u0_v"]
    assert value == 10.0 and isinstance(value, float)


def test_later_files_win_then_overrides_then_duration(tmp_path: Path) -> None:
    first = write(tmp_path, "a.yaml", "large_controller:\n  ros__parameters:\n    u0_v: 10.0\n    order: 2\n"
                                      "scanner_run:\n  ros__parameters:\n    duration_s: 0.5\n    description: first\n")
    second = write(tmp_path, "b.yaml", "/large_controller:\n  ros__parameters:\n    u0_v: 15.0\n")
    run = resolve_run(params_files=[first, second])
    assert run.spec.parameters["large_controller"]["u0_v"] == 15.0 and run.spec.parameters["large_controller"]["order"] == 2
    assert (run.name, run.description, run.duration_s) == ("a", "first", 0.5)
    run = resolve_run("section6", [first, second], ["large_controller.u0_v=12"], duration_s=0.2)
    assert run.spec.parameters["large_controller"]["u0_v"] == 12.0 and run.duration_s == 0.2
    assert run.spec.parameters["large_controller"]["control_period_s"] == 0.004  # from the scenario
    assert run.sources == ("scenario section6", f"file {first}", f"file {second}", "-p large_controller.u0_v=12")


def test_a_wildcard_block_sets_every_node_that_has_the_parameter(tmp_path: Path) -> None:
    path = write(tmp_path, "w.yaml", "/**:\n  ros__parameters:\n    u0_v: 12.0\n")
    spec = resolve_run("section6", [path]).spec
    assert spec.parameters["large_controller"]["u0_v"] == spec.parameters["small_controller"]["u0_v"] == 12.0
    bad = write(tmp_path, "x.yaml", "/**:\n  ros__parameters:\n    u0: 12.0\n")
    with pytest.raises(GraphError, match=r"/\*\*\.u0: no node of the graph has a parameter u0"):
        resolve_run("section6", [bad])


@pytest.mark.parametrize("text, message", [
    ("large_controller:\n  u0_v: 10\n", "must hold exactly 'ros__parameters'"),
    ("ns:\n  large_controller:\n    ros__parameters:\n      u0_v: 10\n", "must hold exactly 'ros__parameters'"),
    ("large_controller:\n  ros__parameters:\n    u0_v: [1.0, two]\n", "mixes value types"),
    ("large_controller:\n  ros__parameters:\n    u0_v: [\n", "not valid YAML (line"),
    ("large_controler:\n  ros__parameters:\n    u0_v: 10.0\n", "unknown node large_controler; did you mean large_controller"),
    ("recorder:\n  ros__parameters:\n    topics: []\n", "empty list"),
])
def test_a_bad_file_is_refused_naming_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(GraphError) as caught:
        resolve_run("section6", [path])
    assert message in str(caught.value) and str(path) in str(caught.value), caught.value


def test_unknown_scenario_names_the_closest() -> None:
    with pytest.raises(GraphError, match="unknown scenario 'section7'; did you mean section7.2 or section7.1"):
        resolve_run("section7")


def test_every_former_scenario_is_a_shipped_file_that_checks() -> None:
    assert FORMER_SCENARIOS <= set(scenario_names()), FORMER_SCENARIOS - set(scenario_names())
    for name in scenario_names():
        sc = scenario(name)
        assert sc.description and sc.spec.duration_s > 0, name
        assert (scenario_dir() / f"{name}.yaml").read_text().startswith("# Scenario")


def test_the_dump_holds_every_parameter_and_reads_back_to_the_same_spec(tmp_path: Path) -> None:
    run = resolve_run("section7.1", overrides=["large_plant.inertia_kg_m2=0.005", "small_controller.tie_s=1e-7"], duration_s=0.25)
    text = run.to_yaml()
    again = resolve_run(params_files=[write(tmp_path, "dump.yaml", text)])
    assert again.spec == run.spec and again.name == "section7.1" and again.duration_s == 0.25
    for name in NODE_NAMES:  # every parameter of every node, defaults included
        assert set(again.spec.parameters[name]) == set(GraphSpec().parameters[name])
    assert "bag_path" not in text and "latest_only" not in text


def test_a_spec_made_in_code_is_checked_too() -> None:
    with pytest.raises(GraphError, match="unknown parameter large_controller.u0"):
        GraphSpec({"large_controller": {"u0": 3}})
    with pytest.raises(GraphError, match="unknown node"):
        GraphSpec().with_overrides({"controller": {"u0_v": 3.0}})


def test_an_automatic_lead_is_resolved_once_before_the_run_for_graph_and_loop() -> None:
    from scan_nodes.core.phaselead import auto_phase_shift_deg
    from scan_nodes.sim.reference import closedloop_config

    spec = scenario("section7.1-auto").spec.with_overrides({"large_controller": {"order": 2}}, 0.02)
    assert spec.auto_mirrors() == ("large", "small")
    resolved = spec.resolved()
    leads = spec.auto_leads_deg()
    assert set(leads) == {"large", "small"} and resolved.auto_mirrors() == ()
    for mirror in ("large", "small"):
        assert resolved.parameters["demand_generator"][f"{mirror}.phase_shift_deg"] == leads[mirror]
        # the lead of the loop as it runs: the order-2 controller for the large mirror
        loop = closedloop_config(spec.with_overrides({"demand_generator": {f"{mirror}.phase_shift_deg": 0.0}})).mirrors[mirror]
        assert leads[mirror] == auto_phase_shift_deg(loop)
        assert closedloop_config(spec).mirrors[mirror].demand.phase_shift_deg == leads[mirror]
    order3 = scenario("section7.1-auto").spec.with_overrides({}, 0.02).resolved()
    assert order3.parameters["demand_generator"]["large.phase_shift_deg"] != leads["large"]  # the order matters


# --- the command line ---------------------------------------------------------------------

@pytest.mark.parametrize("processes", [False, True])
def test_cli_refuses_before_any_node_or_bag_exists(tmp_path: Path, capsys, monkeypatch, processes: bool) -> None:
    import scan_nodes.sim.inprocess as inprocess
    import scan_nodes.sim.multiprocess as multiprocess
    from scan_nodes.cli.sim import main

    def must_not_run(*args, **kwargs):
        raise AssertionError("a run started")

    monkeypatch.setattr(inprocess, "run_in_process", must_not_run)
    monkeypatch.setattr(multiprocess, "run_in_processes", must_not_run)
    bag = tmp_path / "bag"
    argv = ["--scenario", "section6", "-p", "large_controller.u0=10", "--bag", str(bag)] + (["--processes"] if processes else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.strip() == "scanner sim: unknown parameter large_controller.u0; did you mean u0_v?"
    assert not bag.exists() and list(tmp_path.iterdir()) == []


def test_cli_lists_the_shipped_files(capsys) -> None:
    from scan_nodes.cli.sim import main

    assert main(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == scenario_names()
    assert any(line.startswith("section7.2 ") and line.endswith("(default)") for line in lines)


# --- with ROS: rcl reads the same files the same way ---------------------------------------

RCL_CASES = """\
scanner_run:
  ros__parameters:
    description: "a: b"
    duration_s: 2.0
t:
  ros__parameters:
    a: 1e1
    b: 10
    c: "10"
    d: yes
    e: .inf
    f: [a, b]
    g: 1.0e-05
    h: 0x10
    i: 010
    k: 1_0
    m: +3
    n: 5.
    nested:
      x: 2.5
"""


@requires_ros
def test_rcl_types_every_value_as_the_run_description_does(tmp_path: Path) -> None:
    from rclpy.node import Node

    from scan_nodes.sim.inprocess import private_context
    from scan_nodes.sim.paramfile import load_param_file

    path = write(tmp_path, "cases.yaml", RCL_CASES)
    ours = load_param_file(path)["t"]
    with private_context() as context:
        node = Node("t", context=context, cli_args=["--ros-args", "--params-file", str(path)],
                    automatically_declare_parameters_from_overrides=True)
        try:
            theirs = {name: node.get_parameter(name).value for name in ours}
        finally:
            node.destroy_node()
    for name, value in ours.items():
        got = list(theirs[name]) if isinstance(theirs[name], (list, tuple)) or hasattr(theirs[name], "tolist") else theirs[name]
        assert type(got) is type(value) and got == value, (name, got, value)


@requires_ros
def test_a_node_reads_its_block_of_a_shipped_scenario_file() -> None:
    from scan_nodes.sim.inprocess import node_class, private_context

    path = scenario_dir() / "section6.yaml"
    with private_context() as context:
        node = node_class("controller")(context=context, cli_args=[
            "--ros-args", "-r", "__node:=small_controller", "-p", "use_sim_time:=true", "--params-file", str(path)])
        try:
            assert (node.config.mirror, node.config.control_period_s, node.config.u0_v) == ("small", 0.001, 20.0)
            described = node.describe_parameter("u0_v")
            assert not described.read_only and described.additional_constraints == "a number in (0, 100] V"
            assert node.describe_parameter("order").read_only  # all but u0_v cannot change while running
            assert (described.floating_point_range[0].from_value, described.floating_point_range[0].to_value) == (0.0, 100.0)
        finally:
            node.destroy_node()


@requires_ros
def test_a_node_given_auto_says_the_run_description_resolves_it() -> None:
    from scan_nodes.nodes.common import ParameterError
    from scan_nodes.sim.inprocess import node_class, private_context

    with private_context() as context, pytest.raises(ParameterError, match="'auto', which a run description resolves"):
        node_class("demand_generator")(context=context, cli_args=["--ros-args", "-p", "large.phase_shift_deg:=auto"])


@requires_ros
def test_dumped_params_run_to_the_same_bag_value_for_value(tmp_path: Path, capsys) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.bag.columns import compare_columns
    from scan_nodes.cli.sim import main

    assert main(["--scenario", "section6", "--duration", "0.2", "--dump-params"]) == 0
    dumped = write(tmp_path, "f.yaml", capsys.readouterr().out)
    assert main(["--scenario", "section6", "--duration", "0.2", "--bag", str(tmp_path / "a"), "--no-analysis"]) == 0
    assert main(["--params-file", str(dumped), "--bag", str(tmp_path / "b"), "--no-analysis"]) == 0
    a, b = load_bag(tmp_path / "a"), load_bag(tmp_path / "b")
    for bag in (a, b):  # the solver's wall-clock time is the one field no two runs share
        for topic in ("/large/controller_status", "/small/controller_status"):
            del bag.topics[topic]["solve_time"]
    assert a.count("/small/state") == 201
    assert compare_columns(a.topics, b.topics) == []


def test_the_readme_example_is_a_valid_run(tmp_path: Path, repo: Path) -> None:
    text = (repo / "README.md").read_text()
    block = text.split("A run of your own, `my-run.yaml`:\n\n```yaml\n", 1)[1].split("```", 1)[0]
    from scan_nodes.sim.run import layer_files

    # Checked as a whole, without computing its automatic lead (that takes a while).
    nodes, settings = layer_files([("README", write(tmp_path, "my-run.yaml", block))])
    spec = GraphSpec(nodes, settings["duration_s"])
    assert spec.parameters["large_plant"]["inertia_kg_m2"] == 5.39e-3 and spec.duration_s == 1.0
    assert spec.auto_mirrors() == ("large",)


@requires_ros
def test_the_bag_holds_its_run_and_the_stored_file_runs_again(tmp_path: Path) -> None:
    from scan_nodes.sim import run_in_process
    from scan_nodes.sim.run import stored_run

    run = resolve_run("section7.1", overrides=["large_controller.u0_v=15"], duration_s=0.02)
    run_in_process(run.spec, str(tmp_path / "bag"))
    text = stored_run(tmp_path / "bag")
    assert text == run.to_yaml() and "-p large_controller.u0_v=15" in text
    again = resolve_run(params_files=[write(tmp_path, "stored.yaml", text)])
    assert again.spec == run.spec and again.name == run.name
    run_in_process(run.spec.with_overrides({}), str(tmp_path / "plain"))  # a spec made in code records none
    with pytest.raises(GraphError, match="holds no run description"):
        stored_run(tmp_path / "plain")
