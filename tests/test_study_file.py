"""Study files: every bad file is refused before any point runs, with one line and exit 2; points are stable.

Each bad case is a minimal study file with exactly one thing wrong; ``./scanner study`` (its
``main``, in this process) must exit 2 and print exactly one line naming what is wrong. The
cases that need the nodes' own declarations (names, allowed values, periods, what the pure loop
models) build the nodes, so they need the built workspace.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

GOOD_HEAD = "base: sine-1ms-u20\nduration_s: 0.05\n"
GRID = "grid:\n  large_controller.u0_v: [10, 20]\n"

# (case id, file text, text the one line must contain)
BAD_FILES = [
    ("not-a-mapping", "- 1\n- 2\n", "a study file is a mapping"),
    ("invalid-yaml", "base: [unclosed\n", "not valid YAML"),
    ("unknown-top-level-key", GOOD_HEAD + GRID + "grdi: {}\n", "unknown key(s) grdi"),
    ("no-base", "duration_s: 0.05\n" + GRID, "base must name a scenario"),
    ("bad-duration", "base: sine-1ms-u20\nduration_s: -1\n" + GRID, "duration_s must be a number > 0 s, got -1"),
    ("no-points", GOOD_HEAD, "the study has no points"),
    ("name-without-dot", GOOD_HEAD + "grid:\n  u0_v: [10, 20]\n", "'u0_v' is not node.param"),
    ("unknown-node", GOOD_HEAD + "grid:\n  big_controller.u0_v: [10]\n", "unknown node 'big_controller'"),
    ("recorder-parameter", GOOD_HEAD + "grid:\n  recorder.bag_path: [a, b]\n", "cannot be varied: the recorder's parameters"),
    ("mirror-parameter", GOOD_HEAD + "grid:\n  large_plant.mirror: [small]\n", "cannot be varied: a node's mirror"),
    ("empty-values", GOOD_HEAD + "grid:\n  large_controller.u0_v: []\n", "give at least one value"),
    ("value-twice", GOOD_HEAD + "grid:\n  large_controller.u0_v: [10, 10]\n", "a value is listed twice"),
    ("value-not-scalar", GOOD_HEAD + "grid:\n  large_controller.u0_v: [[10]]\n", "values are numbers, true/false or texts"),
    ("grid-not-list", GOOD_HEAD + "grid:\n  large_controller.u0_v: 10\n", "give a list of values"),
    ("named-axis-unequal-parameters",
     GOOD_HEAD + "grid:\n  u0:\n    low: {large_controller.u0_v: 10}\n    high: {small_controller.u0_v: 20}\n",
     "every value must set the same parameters"),
    ("named-axis-boolean-label", GOOD_HEAD + "grid:\n  friction:\n    on: {large_plant.friction_tc_nm: 0.1}\n",
     "quote them"),
    ("named-axis-dotted-name", GOOD_HEAD + "grid:\n  a.b:\n    x: {large_plant.friction_tc_nm: 0.1}\n",
     "a named axis needs a plain name without dots"),
    ("mc-zero-samples", GOOD_HEAD + "monte_carlo:\n  samples: 0\n  seed: 1\n  params:\n    large_plant.friction_tc_nm: {uniform: [0, 1]}\n",
     "monte_carlo.samples must be a whole number >= 1, got 0"),
    ("mc-negative-seed", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: -1\n  params:\n    large_plant.friction_tc_nm: {uniform: [0, 1]}\n",
     "monte_carlo.seed must be a whole number >= 0"),
    ("mc-unknown-distribution", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_plant.friction_tc_nm: {gauss: [0, 1]}\n",
     "give exactly one of uniform, normal, choice"),
    ("mc-uniform-reversed", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_plant.friction_tc_nm: {uniform: [0.2, 0.05]}\n",
     "uniform needs lo < hi, got [0.2, 0.05]"),
    ("mc-uniform-one-number", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_plant.friction_tc_nm: {uniform: [0.2]}\n",
     "uniform takes two finite numbers [lo, hi]"),
    ("mc-normal-zero-sd", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_plant.friction_tc_nm: {normal: [0.1, 0]}\n",
     "normal needs sd > 0"),
    ("mc-empty-choice", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_controller.aim: {choice: []}\n",
     "choice needs at least one option"),
    ("mc-relative-choice", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_controller.aim: {choice: [latest], relative: true}\n",
     "relative applies to uniform and normal"),
    ("mc-unknown-key", GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  sampels: 3\n  params:\n    large_plant.friction_tc_nm: {uniform: [0, 1]}\n",
     "unknown key(s) sampels"),
    ("parameter-twice", GOOD_HEAD + GRID + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_controller.u0_v: {uniform: [5, 20]}\n",
     "large_controller.u0_v is set twice (in grid.large_controller.u0_v and in monte_carlo)"),
    ("claim-unknown-axis", GOOD_HEAD + GRID + "report:\n  - {section: '1', claim: c, metric: m, where: {u0: 10}}\n",
     "where names 'u0', not a grid axis"),
    ("claim-unknown-value", GOOD_HEAD + GRID + "report:\n  - {section: '1', claim: c, metric: m, where: {large_controller.u0_v: 15}}\n",
     "15 is not one of the axis' values"),
    ("claim-without-metric", GOOD_HEAD + GRID + "report:\n  - {section: '1', claim: c}\n", "metric must be a text"),
]

# Cases only the nodes (or the run description) can refuse.
BAD_FOR_THE_NODES = [
    ("unknown-scenario", "base: no-such-scenario\n" + GRID, "unknown scenario 'no-such-scenario'"),
    ("unknown-parameter", GOOD_HEAD + "grid:\n  large_controller.u0: [10, 20]\n",
     "unknown parameter large_controller.u0; did you mean u0_v?"),
    ("value-out-of-range", GOOD_HEAD + "grid:\n  large_controller.u0_v: [10, -3]\n",
     "grid.large_controller.u0_v = -3: large_controller.u0_v must be a number in (0, 100] V, got -3"),
    ("drawn-value-out-of-range",
     GOOD_HEAD + "monte_carlo:\n  samples: 50\n  seed: 1\n  params:\n    large_controller.u0_v: {normal: [95, 10]}\n",
     "large_controller.u0_v must be a number in (0, 100] V"),
    ("periods-do-not-fit", GOOD_HEAD + "grid:\n  large_controller.control_period_s: [0.001, 0.0015]\n",
     "every period must be a whole multiple of the smallest one"),
    ("relative-non-numeric",
     GOOD_HEAD + "monte_carlo:\n  samples: 2\n  seed: 1\n  params:\n    large_controller.aim: {uniform: [0.9, 1.1], relative: true}\n",
     "relative needs a numeric nominal value, the node holds 'latest'"),
    ("not-modelled-by-core", GOOD_HEAD + "grid:\n  large_plant.initial_angle_deg: [0.0, 1.0]\n",
     "the pure closed loop (--engine core) refuses it: large_plant.initial_angle_deg must be 0"),
]


def _run_cli(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, list[str]]:
    from scan_nodes.cli.study import main

    path = tmp_path / "bad.yaml"
    path.write_text(textwrap.dedent(text))
    code = main([str(path), "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


@pytest.mark.parametrize("case, text, expected", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_study_file_is_refused_with_one_line(case: str, text: str, expected: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run_cli(tmp_path, text, capsys)
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith("scanner study: ") and expected in err[0], err[0]
    assert not (tmp_path / "out").exists()  # nothing ran


@requires_ros
@pytest.mark.parametrize("case, text, expected", BAD_FOR_THE_NODES, ids=[c[0] for c in BAD_FOR_THE_NODES])
def test_study_the_nodes_refuse_is_refused_with_one_line(case: str, text: str, expected: str, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run_cli(tmp_path, text, capsys)
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith("scanner study: ") and expected in err[0], err[0]
    assert not (tmp_path / "out").exists()


@requires_ros
def test_a_parameter_the_core_does_not_model_runs_on_the_graph_engine(tmp_path: Path) -> None:
    import yaml

    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import parse_study

    study = parse_study(yaml.safe_load(GOOD_HEAD + "grid:\n  large_plant.initial_angle_deg: [0.0, 1.0]\n"), "x.yaml", "x")
    assert len(check_study(study, "graph").points) == 2


def test_grid_larger_than_the_limit_needs_yes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    from scan_nodes.study.errors import StudyError
    from scan_nodes.study.spec import POINT_LIMIT, parse_study

    values = list(range(1, POINT_LIMIT // 10 + 2))  # 11 x (limit/10 + 1) > limit
    data = yaml.safe_load(GOOD_HEAD + f"grid:\n  large_controller.u0_v: {values}\n  small_controller.u0_v: {list(range(1, 12))}\n")
    study = parse_study(data, "big.yaml", "big")
    assert study.n_points > POINT_LIMIT
    with pytest.raises(StudyError, match=rf"more than the limit of {POINT_LIMIT}; --yes runs it anyway"):
        study.check_size(allow_large=False)
    study.check_size(allow_large=True)
    code, err = _run_cli(tmp_path, GOOD_HEAD + f"grid:\n  large_controller.u0_v: {values}\n  small_controller.u0_v: {list(range(1, 12))}\n",
                         capsys)
    assert code == 2 and len(err) == 1 and "--yes runs it anyway" in err[0]


def test_unknown_study_name_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from scan_nodes.cli.study import main

    assert main(["no-such-study"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown study 'no-such-study'" in err[0]


def _study(text: str):
    import yaml

    from scan_nodes.study.spec import parse_study

    return parse_study(yaml.safe_load(text), "s.yaml", "s")


MIXED = GOOD_HEAD + textwrap.dedent("""\
    grid:
      large_controller.u0_v: [10, 20]
      friction:
        "with": {large_plant.friction_tc_nm: 0.1}
        "without": {large_plant.friction_tc_nm: 0.0}
    monte_carlo:
      samples: 3
      seed: 42
      params:
        small_plant.friction_tc_nm: {uniform: [0.05, 0.2]}
        small_controller.u0_v: {normal: [20, 1]}
        small_controller.aim: {choice: [latest, next]}
    """)


def test_points_are_the_grid_product_times_the_samples_with_stable_ids() -> None:
    points = _study(MIXED).points()
    assert len(points) == 2 * 2 * 3
    assert [p.id for p in points[:4]] == ["g000-m000", "g000-m001", "g000-m002", "g001-m000"]
    # Grid axes in file order, the last varying fastest.
    assert [(p.values["large_controller.u0_v"], p.labels["friction"]) for p in points[::3]] == [
        (10, "with"), (10, "without"), (20, "with"), (20, "without")]
    assert [p.index for p in points] == list(range(12))


def test_monte_carlo_values_come_from_the_seed_and_the_sample_index() -> None:
    # An independent draw in the documented order: default_rng([seed, s]), params in file order.
    points = _study(MIXED).points()
    for s in range(3):
        rng = np.random.default_rng([42, s])
        expected = (rng.uniform(0.05, 0.2), rng.normal(20, 1), ["latest", "next"][int(rng.integers(2))])
        for p in points[s::3]:  # the same sample for every grid point
            assert (p.values["small_plant.friction_tc_nm"], p.values["small_controller.u0_v"],
                    p.values["small_controller.aim"]) == expected


def test_relative_distribution_scales_the_nominal_value() -> None:
    study = _study(GOOD_HEAD + "monte_carlo:\n  samples: 4\n  seed: 3\n  params:\n"
                   "    large_plant.friction_tc_nm: {uniform: [0.9, 1.1], relative: true}\n")
    from scan_nodes.study.errors import StudyError

    with pytest.raises(StudyError, match="need the nominal value of large_plant.friction_tc_nm"):
        study.points()
    points = study.points({"large_plant.friction_tc_nm": 0.1})
    for s, p in enumerate(points):
        assert p.values["large_plant.friction_tc_nm"] == np.random.default_rng([3, s]).uniform(0.9, 1.1) * 0.1


def test_points_and_fingerprint_do_not_change_between_loads(tmp_path: Path) -> None:
    a, b = _study(MIXED), _study(MIXED)
    assert a.points() == b.points()
    assert a.fingerprint(a.points(), "core") == b.fingerprint(b.points(), "core")
    assert a.fingerprint(a.points(), "core") != a.fingerprint(a.points(), "graph")
    changed = _study(MIXED.replace("seed: 42", "seed: 43"))
    assert changed.fingerprint(changed.points(), "core") != a.fingerprint(a.points(), "core")


def test_point_overrides_are_what_sim_p_takes() -> None:
    from scan_nodes.sim.graph import parse_override

    study = _study(GOOD_HEAD + "set:\n  demand_generator.large.phase_shift_deg: 9.58\n" + MIXED.split(GOOD_HEAD)[1])
    point = study.points()[0]
    parsed = {f"{n}.{p}": v for n, p, v in map(parse_override, point.overrides(study.fixed))}
    assert parsed == {"demand_generator.large.phase_shift_deg": 9.58, **point.values}


@requires_ros
def test_the_readmes_example_study_is_valid(repo: Path) -> None:
    import yaml

    from scan_nodes.study.check import check_study
    from scan_nodes.study.spec import parse_study

    readme = (repo / "README.md").read_text()
    block = readme.split("**The study file**", 1)[1].split("```yaml\n", 1)[1].split("```", 1)[0]
    study = parse_study(yaml.safe_load(block), "README.md", "example")
    plan = check_study(study, "core")
    assert len(plan.points) == 2 * 2 * 100
    amplitudes = {p.values["demand_generator.small.amplitude_deg"] for p in plan.points}
    assert all(-3.57 * 1.01 <= a <= -3.57 * 0.99 for a in amplitudes)  # relative to the report's -3.57 deg


@requires_ros
@pytest.mark.parametrize("address, expected", [
    ("localhost:8786", "--scheduler takes an address like tcp://HOST:8786, got 'localhost:8786'"),
    ("tcp://127.0.0.1:9", "--scheduler tcp://127.0.0.1:9: cannot connect"),  # the discard port: nothing listens
], ids=["no-protocol", "nothing-listening"])
def test_a_scheduler_that_cannot_be_used_is_one_line(address: str, expected: str, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    # Dask tries a refused connection again until its timeout (10 s): the message is the same after 1 s.
    monkeypatch.setattr("scan_nodes.study.distribute.CONNECT_TIMEOUT_S", 1.0)
    code, err = _run_cli(tmp_path, GOOD_HEAD + GRID, capsys, "--scheduler", address)
    assert code == 2
    err = [line for line in err if not line.startswith("study ")]  # the line saying what runs where
    assert len(err) == 1 and err[0].startswith("scanner study: ") and expected in err[0], err
