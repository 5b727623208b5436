"""bag_info / ``./scanner bag info``: files, size, storage, duration, times, topics, counts."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from conftest import folder_state

from scan_nodes.bag import SCAN_TOPICS, BagWriter, bag_info, format_bag_info, repair_bag
from scan_nodes.bag.samples import sample_stream
from scan_nodes.cli.bag import main

COUNT = 250  # 25 per topic


@pytest.fixture()
def bag(tmp_path: Path) -> Path:
    path = tmp_path / "run1"
    # 1_000 ns + i * 100_000 ns: start 1 us, end 1 us + 249 * 0.1 ms = 24.901 ms
    with BagWriter(path, SCAN_TOPICS, chunk_size=4096, custom_data={"scenario": "sine"}) as w:
        for sample in sample_stream(COUNT):
            w.write_message(*sample)
    return path


def test_bag_info_facts(bag: Path) -> None:
    info = bag_info(bag)
    assert info["files"] == ["run1.mcap"]
    assert info["bag_size_bytes"] == (bag / "run1.mcap").stat().st_size
    assert info["storage_id"] == "mcap"
    assert info["message_count"] == COUNT
    assert (info["start_ns"], info["end_ns"]) == (1_000, 1_000 + 249 * 100_000)
    assert info["duration_ns"] == 249 * 100_000
    assert info["topics"] == [
        {"name": t, "type": m, "count": COUNT // 10, "serialization_format": "cdr"}
        for t, m in SCAN_TOPICS.items()
    ]
    assert info["custom_data"] == {"scenario": "sine"} and info["repair"] is None
    assert info["intact"] and info["integrity"].verified


def test_formatted_text_like_ros2_bag_info(bag: Path) -> None:
    text = format_bag_info(bag_info(bag))
    lines = text.splitlines()
    assert lines[0] == "Files:             run1.mcap"
    assert "Storage id:        mcap" in lines
    assert "Duration:          0.024900000s" in lines
    assert "Start:             Jan  1 1970 00:00:00.000001000 (0.000001000)" in lines
    assert "End:               Jan  1 1970 00:00:00.024901000 (0.024901000)" in lines
    assert "Messages:          250" in lines
    topic_lines = [line for line in lines if "Topic: " in line]
    assert len(topic_lines) == len(SCAN_TOPICS)
    assert topic_lines[0].startswith("Topic information: Topic: /clock ")
    for line, (topic, msgtype) in zip(topic_lines, SCAN_TOPICS.items(), strict=True):
        fields = [part.strip() for part in line.split("|")]
        assert fields[0].endswith(f"Topic: {topic}")
        assert fields[1:] == [f"Type: {msgtype}", "Count: 25", "Serialization Format: cdr"]
    assert "Custom data:       scenario: sine" in lines


def test_cli_prints_info(bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Messages:          250" in out and "scan_msgs/msg/ControllerStatus" in out
    assert main(["info", str(bag / "run1.mcap")]) == 0  # the .mcap file works too
    assert "Messages:          250" in capsys.readouterr().out


@pytest.mark.parametrize("make_bad", ["missing", "plain_file", "empty_dir"])
def test_cli_bad_path_is_a_clear_error(tmp_path: Path, make_bad: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "target"
    if make_bad == "plain_file":
        target.write_text("not a bag")
    elif make_bad == "empty_dir":
        target.mkdir()
    assert main(["info", str(target)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("scanner bag info: error: bag ")
    assert "Traceback" not in captured.err and len(captured.err.splitlines()) == 1


def test_cli_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert main(["info"]) == 2
    assert main(["--help"]) == 0
    assert "info" in capsys.readouterr().out


def test_info_of_a_killed_recorders_bag_shows_what_repair_would_recover_and_writes_nothing(
    bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "killed" / "run1"
    shutil.copytree(bag, broken)
    (broken / "metadata.yaml").unlink()
    mcap = broken / "run1.mcap"
    with mcap.open("r+b") as stream:
        stream.truncate(mcap.stat().st_size // 2)
    before = folder_state(broken.parent)
    assert main(["info", "--no-repair", str(broken)]) == 2
    assert "incomplete" in capsys.readouterr().err
    assert main(["info", str(broken)]) == 1  # shown, but the bag needs repair
    out = capsys.readouterr().out
    assert out.startswith(f"bag {broken} needs repair: metadata.yaml is missing; "
                          "run1.mcap is truncated (no footer)")
    assert "the bag itself was not changed" in out and "Topic information: " in out
    assert "Integrity:         DAMAGED: the MCAP file is truncated (no footer)" in out
    assert folder_state(broken.parent) == before  # nothing written, nothing renamed
    shown = bag_info(broken)
    assert not shown["intact"] and 0 < shown["message_count"] < COUNT
    # What was shown is what the repair then recovers.
    report = repair_bag(broken)
    assert report.total_recovered == shown["message_count"]
    after = bag_info(broken)
    assert after["intact"] and after["repair"] is None
    assert after["topics"] == shown["topics"]
