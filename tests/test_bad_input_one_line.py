"""Every bad input of issue 17 is one line naming it, exit 2, before anything else is printed.

The commands run in this process (their ``main``), as ``./scanner`` calls them; none of these
cases reaches a run, so no node starts.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import requires_ros

pytestmark = requires_ros

STUDY = """\
description: a study for the tests
base: sine-0.1ms-u20
duration_s: 0.05
grid:
  large_controller.u0_v: [1e1, 1.5e1]
"""
MEGABYTE = "x" * 1_000_000


def one_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and captured.out == "", captured
    assert "Traceback" not in captured.err
    return lines[0]


def test_a_parameter_file_that_is_not_utf8(tmp_path: Path, capsys) -> None:
    from scan_nodes.cli.sim import main

    bad = tmp_path / "b.yaml"
    bad.write_bytes(b"\x00\xff\xfe")
    assert main(["--params-file", str(bad), "--bag", str(tmp_path / "bag")]) == 2
    line = one_line(capsys)
    assert line.startswith("scanner sim: parameter file") and "is not UTF-8 text" in line, line
    assert not (tmp_path / "bag").exists()


def test_a_bag_below_a_regular_file(tmp_path: Path, capsys) -> None:
    from scan_nodes.cli.sim import main

    (tmp_path / "file").write_text("not a folder")
    bag = tmp_path / "file" / "bag"
    assert main(["--duration", "0.01", "--bag", str(bag)]) == 2
    assert one_line(capsys) == f"scanner sim: --bag {bag}: {tmp_path / 'file'} is a file, not a directory; give a directory path"


def test_a_domain_another_run_holds_is_refused_before_anything_is_printed(tmp_path: Path, capsys) -> None:
    from scan_nodes.cli.sim import main
    from scan_nodes.sim.isolation import DomainReservation

    with DomainReservation() as held:
        assert main(["--duration", "0.01", "--domain-id", str(held), "--bag", str(tmp_path / "bag")]) == 2
    line = one_line(capsys)  # no run header, no "recording to" a bag never made
    assert f"ROS domain {held} is in use by another scanner run" in line, line
    assert not (tmp_path / "bag").exists()


def test_a_megabyte_value_is_not_echoed_whole(capsys) -> None:
    from scan_nodes.cli.sim import main
    from scan_nodes.core.params import ECHO_LIMIT

    assert main(["-p", f"large_controller.u0_v={MEGABYTE}"]) == 2
    line = one_line(capsys)
    assert "large_controller.u0_v" in line and "(1000002 characters)" in line, line[:300]
    assert len(line) < 4 * ECHO_LIMIT + 200  # the names, the rule and the cut value
    assert main(["-p", MEGABYTE]) == 2  # not even node.param=value
    assert len(one_line(capsys)) < 4 * ECHO_LIMIT + 200


def test_echo_and_shorten_cut_at_the_stated_length() -> None:
    from scan_nodes.core.params import ECHO_LIMIT, TEXT_LIMIT, echo, shorten

    assert echo(-3) == "-3" and echo("abc") == "'abc'"
    assert echo("y" * 1000) == repr("y" * 1000)[:ECHO_LIMIT] + "... (1002 characters)"
    assert shorten("z" * (TEXT_LIMIT + 1)) == "z" * TEXT_LIMIT + f"... ({TEXT_LIMIT + 1} characters)"
    assert shorten("a run description of a hundred characters or so, as the shipped scenarios have them" * 2) \
        .startswith("a run description")
    assert shorten("short") == "short"


def test_p_takes_the_wildcard_node_as_parameter_files_do() -> None:
    from scan_nodes.sim.run import resolve_run

    run = resolve_run("section7.2", overrides=["/**.u0_v=15"])
    assert run.spec.parameters["large_controller"]["u0_v"] == 15.0
    assert run.spec.parameters["small_controller"]["u0_v"] == 15.0


def test_p_wildcard_with_a_parameter_no_node_has_is_refused() -> None:
    from scan_nodes.sim.graph import GraphError
    from scan_nodes.sim.run import resolve_run

    with pytest.raises(GraphError, match=r"no node of the graph has a parameter nonesuch"):
        resolve_run("section7.2", overrides=["/**.nonesuch=1"])


def test_a_study_file_types_values_as_rcl_does(tmp_path: Path) -> None:
    from scan_nodes.study.spec import load_study

    path = tmp_path / "s.yaml"
    path.write_text(STUDY)
    axis = load_study(str(path)).grid[0]
    assert [s["large_controller.u0_v"] for s in axis.settings] == [10.0, 15.0], axis


def test_a_study_file_that_is_not_utf8(tmp_path: Path, capsys) -> None:
    from scan_nodes.cli.study import main

    path = tmp_path / "s.yaml"
    path.write_bytes(b"description: \xff\xfe\n")
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    line = one_line(capsys)
    assert line.startswith("scanner study: study file") and "is not UTF-8 text" in line, line


def test_resume_on_a_truncated_results_table(tmp_path: Path, capsys) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from scan_nodes.cli.study import main

    study = tmp_path / "s.yaml"
    study.write_text(STUDY)
    out = tmp_path / "out"
    out.mkdir()
    table = out / "results.parquet"
    pq.write_table(pa.table({"id": ["a", "b"], "status": ["ok", "ok"]}), table)
    table.write_bytes(table.read_bytes()[: table.stat().st_size * 6 // 10])  # cut at 60 %
    before = table.read_bytes()
    assert main([str(study), "--out", str(out), "--resume"]) == 2
    line = one_line(capsys)
    assert line.startswith(f"scanner study: {table} is not a readable results table"), line
    assert table.read_bytes() == before


@pytest.mark.parametrize("value", ["-1", "nan", "1e9"])
def test_a_study_write_interval_outside_its_range(tmp_path: Path, capsys, value: str) -> None:
    from scan_nodes.cli.study import main

    path = tmp_path / "s.yaml"
    path.write_text(STUDY)
    assert main([str(path), "--out", str(tmp_path / "out"), "--write-every", value]) == 2
    line = one_line(capsys)
    assert line.startswith("scanner study: --write-every must be 0..3600 s"), line
    assert not (tmp_path / "out").exists()
