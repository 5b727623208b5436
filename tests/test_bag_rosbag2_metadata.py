"""Bags as rosbag2 writes them: QoS, type hashes, schema text with comments, /rosout and /parameter_events.

The independent values: the type hashes rosidl generated at build time (``share/<pkg>/msg/*.json``,
read here with ``json``), the ``.msg`` files as installed (read here through the ament index), what
the ROS graph reports of its publishers' QoS (``get_publishers_info_by_topic``), and the readers of
the MCAP file other than ours (mcap with mcap-ros2-support, rosbags' AnyReader).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from ruamel.yaml import YAML

from scan_nodes.bag import SCAN_TOPICS, BagWriter, repair_bag
from scan_nodes.bag.samples import sample_stream

RUN_TOPICS = "[/clock,/large/state,/large/command,/rosout,/parameter_events]"
CHANGE_AT_S = 0.02


def installed(msgtype: str, suffix: str) -> Path:
    package, _, name = msgtype.split("/")
    return Path(get_package_share_directory(package)) / "msg" / f"{name}{suffix}"


def rosidl_hash(msgtype: str) -> str:
    hashes = json.loads(installed(msgtype, ".json").read_text())["type_hashes"]
    return next(h["hash_string"] for h in hashes if h["type_name"] == msgtype)


def channels(bag: Path) -> dict:
    with next(bag.glob("*.mcap")).open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}


def topic_metadata(bag: Path) -> dict[str, dict]:
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t["topic_metadata"] for t in info["topics_with_message_count"]}


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("rosbag2") / "written"
    with BagWriter(bag, SCAN_TOPICS, chunk_size=4096, flush_interval_s=None) as writer:
        for s in sample_stream(200):
            writer.write_message(s.topic, s.timestamp_ns, s.message)
    return bag


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short in-process run recording /rosout and /parameter_events, with one parameter change."""
    from scan_nodes.sim.inprocess import run_in_process
    from scan_nodes.sim.run import resolve_run

    root = tmp_path_factory.mktemp("recorded")
    changes = root / "changes.yaml"
    changes.write_text(f'scanner_run:\n  ros__parameters:\n    changes: ["{CHANGE_AT_S} large_controller.u0_v=10.0"]\n')
    run = resolve_run("section6", [str(changes)], [f"recorder.topics={RUN_TOPICS}"], 0.05)
    run_in_process(run.spec, str(root / "bag"))
    return root / "bag"


def test_every_channel_stores_rosidls_type_hash(written: Path) -> None:
    stored = topic_metadata(written)
    for topic, (channel, schema) in channels(written).items():
        assert channel.metadata["topic_type_hash"] == rosidl_hash(schema.name), topic
        assert stored[topic]["type_description_hash"] == rosidl_hash(schema.name), topic


def test_schema_text_is_the_installed_msg_with_its_comments(written: Path) -> None:
    _, schema = channels(written)["/large/state"]
    text = schema.data.decode()
    assert schema.encoding == "ros2msg"
    assert text.startswith(installed("scan_msgs/msg/MirrorState", ".msg").read_text())
    assert "float64 angle            # mechanical angle phi [rad]" in text
    # rosbag2's layout: each dependency once, after a line of 80 '=' and 'MSG: pkg/Name'.
    header = installed("std_msgs/msg/Header", ".msg").read_text()
    assert f"\n{'=' * 80}\nMSG: std_msgs/Header\n{header}" in text
    assert text.count("MSG: builtin_interfaces/Time\n") == 1


def test_readers_decode_the_schema_with_comments(written: Path) -> None:
    """mcap-ros2-support parses the embedded text; rosbags decodes the same values."""
    with next(written.glob("*.mcap")).open("rb") as stream:
        decoded = [(ch.topic, m.log_time, msg) for _, ch, m, msg in
                   make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/large/state"])]
    with AnyReader([written]) as reader:
        connections = [c for c in reader.connections if c.topic == "/large/state"]
        ours = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages(connections=connections)]
    assert len(decoded) == len(ours) > 0
    for (_, t1, a), (t2, b) in zip(decoded, ours, strict=True):
        assert t1 == t2 and a.angle == b.angle and a.header.frame_id == b.header.frame_id


def test_a_recorded_topic_stores_the_qos_its_publisher_offers(recorded: Path) -> None:
    stored = topic_metadata(recorded)
    for topic in ("/clock", "/large/state", "/large/command"):
        (qos,) = stored[topic]["offered_qos_profiles"]
        assert (qos["history"], qos["depth"], qos["reliability"], qos["durability"]) == ("keep_last", 100, "reliable", "volatile")
    (rosout,) = stored["/rosout"]["offered_qos_profiles"]
    assert (rosout["depth"], rosout["durability"], rosout["lifespan"]) == (1000, "transient_local", {"sec": 10, "nsec": 0})
    (events,) = stored["/parameter_events"]["offered_qos_profiles"]
    assert (events["depth"], events["durability"]) == (1000, "volatile")
    for topic, (channel, _) in channels(recorded).items():  # the same in the channel metadata, as rosbag2
        assert YAML(typ="safe").load(channel.metadata["offered_qos_profiles"]) == stored[topic]["offered_qos_profiles"]


def test_the_stored_qos_is_what_the_graph_reports_of_its_publishers(tmp_path: Path) -> None:
    """Every policy discovery can see (not history and depth) equals what the publishers report."""
    from scan_nodes.nodes.recorder import bag_qos, offered_qos
    from scan_nodes.sim.inprocess import graph_in_process
    from scan_nodes.sim.run import resolve_run

    run = resolve_run("section6", [], [], 0.01)
    with graph_in_process(run.spec, bag_path=str(tmp_path / "b")) as (_, nodes):
        recorder = nodes["recorder"]
        for topic in ("/clock", "/large/state", "/scan/point", "/rosout", "/parameter_events"):
            ours = bag_qos(offered_qos(topic))
            infos = recorder.get_publishers_info_by_topic(topic)
            assert infos, topic
            for info in infos:
                theirs = bag_qos(info.qos_profile)
                assert (theirs.reliability, theirs.durability, theirs.deadline, theirs.lifespan, theirs.liveliness,
                        theirs.liveliness_lease_duration) == (ours.reliability, ours.durability, ours.deadline,
                                                              ours.lifespan, ours.liveliness, ours.liveliness_lease_duration), topic


def test_rosout_and_parameter_events_are_recorded(recorded: Path) -> None:
    with AnyReader([recorded]) as reader:
        by_topic: dict[str, list] = {}
        for c, t, raw in reader.messages():
            by_topic.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
    logs = [m for _, m in by_topic["/rosout"]]
    assert any(m.name == "large_controller" and "u0_v = 10.0" in m.msg for m in logs)
    (t_ns, event), = [(t, m) for t, m in by_topic["/parameter_events"] if m.node == "/large_controller"]
    assert t_ns == round(CHANGE_AT_S * 1e9)
    assert [(p.name, p.value.double_value) for p in event.changed_parameters] == [("u0_v", 10.0)]


def test_repair_keeps_the_type_hash_and_the_qos(recorded: Path, tmp_path: Path) -> None:
    rebuilt = tmp_path / "rebuilt" / recorded.name
    shutil.copytree(recorded, rebuilt)
    (rebuilt / "metadata.yaml").unlink()
    repair_bag(rebuilt)
    assert topic_metadata(rebuilt) == topic_metadata(recorded)
    truncated = tmp_path / "truncated" / recorded.name
    truncated.mkdir(parents=True)
    data = next(recorded.glob("*.mcap")).read_bytes()
    (truncated / f"{recorded.name}.mcap").write_bytes(data[: len(data) * 3 // 4])
    repair_bag(truncated)
    for topic, meta in topic_metadata(truncated).items():
        assert meta["type_description_hash"] == topic_metadata(recorded)[topic]["type_description_hash"]
        assert meta["offered_qos_profiles"] == topic_metadata(recorded)[topic]["offered_qos_profiles"]
    for topic, (channel, schema) in channels(truncated).items():
        assert channel.metadata["topic_type_hash"] == rosidl_hash(schema.name), topic
