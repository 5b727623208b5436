"""A bag says how to run it again: ``bag params`` prints the stored run, ``bag info`` names it.

The stored file is the one ``resolve_run`` wrote; run again with ``--params-file`` it gives the
bag value for value. It is stored as an MCAP metadata record when recording starts, so a bag
whose ``metadata.yaml`` lost it (or never got it: a killed recorder) still knows its run.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from conftest import requires_ros

pytestmark = requires_ros


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    path = tmp_path_factory.mktemp("bag_params") / "b"
    run_in_process(resolve_run("section6", overrides=["large_controller.u0_v=12"], duration_s=0.02).spec, str(path))
    return path


def test_bag_params_prints_the_stored_run_and_it_runs_again(bag: Path, tmp_path: Path, capsys) -> None:
    from scan_nodes.bag import load_bag
    from scan_nodes.bag.columns import compare_columns
    from scan_nodes.cli.bag import main
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    assert main(["params", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "u0_v: 12.0" in text and "-p large_controller.u0_v=12" in text
    stored = tmp_path / "stored.yaml"
    stored.write_text(text)
    again = tmp_path / "again"
    run_in_process(resolve_run(params_files=[stored]).spec, str(again))
    topics = ("/large/command", "/large/state", "/small/state", "/scan/point")
    first, second = load_bag(bag), load_bag(again)
    assert not compare_columns({t: first[t] for t in topics}, {t: second[t] for t in topics})


def test_bag_info_names_the_run_and_its_sources(bag: Path, capsys) -> None:
    from scan_nodes.cli.bag import main

    assert main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Run:               section6" in out
    assert "   from scenario section6" in out and "   from -p large_controller.u0_v=12" in out


def test_the_run_survives_a_metadata_yaml_without_it(bag: Path, tmp_path: Path) -> None:
    import shutil

    from scan_nodes.core.nodeparams import RUN_CUSTOM_DATA_KEY
    from scan_nodes.sim.run import stored_run

    copy = tmp_path / "copy"
    shutil.copytree(bag, copy)
    metadata = yaml.safe_load((copy / "metadata.yaml").read_text())
    del metadata["rosbag2_bagfile_information"]["custom_data"][RUN_CUSTOM_DATA_KEY]
    (copy / "metadata.yaml").write_text(yaml.safe_dump(metadata))
    assert stored_run(copy) == stored_run(bag)  # from the MCAP metadata record


def test_bag_params_of_a_bag_without_a_run_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    from scan_nodes.cli.bag import main
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    bare = tmp_path / "bare"
    run_in_process(resolve_run("section6", duration_s=0.01).spec.with_overrides({}), str(bare))  # made in code: no run stored
    assert main(["params", str(bare)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "holds no run description" in err
