"""The live Foxglove view: ``./scanner sim --foxglove`` and ``./scanner replay --foxglove``.

A real client of the Foxglove WebSocket protocol (the ``websockets`` package, subprotocol
``foxglove.sdk.v1``) subscribes to every channel it is advertised and collects the binary
message frames (opcode 0x01, subscription id u32, log time u64, payload). The independent values
are the bag the same run recorded, read with mcap, and mcap-ros2-support's decoder fed the schema
text the server advertised.
"""

from __future__ import annotations

import asyncio
import json
import re
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest
import websockets
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

SUBPROTOCOL = "foxglove.sdk.v1"
URL = re.compile(r"(ws://127\.0\.0\.1:\d+)")
_FRAME = struct.Struct("<BIQ")


def wait_for_url(log: Path, proc: subprocess.Popen, timeout_s: float = 300.0) -> str:
    """The URL the command prints once its server listens (waits for that line, not for a time)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        match = URL.search(log.read_text(errors="replace"))
        if match:
            return match.group(1)
        if proc.poll() is not None:
            raise AssertionError(f"exited {proc.returncode} before serving: {log.read_text()}")
        time.sleep(0.05)
    raise AssertionError(f"no live view URL printed: {log.read_text()}")


async def _collect(url: str) -> tuple[dict[int, dict], list[tuple[str, int, bytes]]]:
    channels: dict[int, dict] = {}
    subscriptions: dict[int, int] = {}
    frames: list[tuple[str, int, bytes]] = []
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        try:
            async for message in ws:
                if isinstance(message, str):
                    op = json.loads(message)
                    if op["op"] == "advertise":
                        wanted = []
                        for channel in op["channels"]:
                            channels[channel["id"]] = channel
                            subscriptions[len(subscriptions) + 1] = channel["id"]
                            wanted.append({"id": len(subscriptions), "channelId": channel["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": wanted}))
                elif message[0] == 0x01:
                    _, subscription, log_time = _FRAME.unpack_from(message)
                    frames.append((channels[subscriptions[subscription]]["topic"], log_time, bytes(message[_FRAME.size:])))
        except websockets.ConnectionClosed:
            pass  # the run ended: the server stopped
    return channels, frames


def collect(url: str) -> tuple[dict[int, dict], list[tuple[str, int, bytes]]]:
    return asyncio.run(_collect(url))


def bag_messages(bag: Path) -> tuple[dict[str, list[tuple[int, bytes]]], dict[str, tuple[str, str]]]:
    """Topic -> [(log time, payload)] in order, and topic -> (schema name, schema text)."""
    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    with next(bag.glob("*.mcap")).open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {c.topic: (summary.schemas[c.schema_id].name, summary.schemas[c.schema_id].data.decode())
                   for c in summary.channels.values()}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
    return by_topic, schemas


def check_frames_are_the_bags(channels: dict[int, dict], frames: list, bag: Path, topics: set[str]) -> None:
    recorded, schemas = bag_messages(bag)
    advertised = {c["topic"]: c for c in channels.values()}
    assert set(advertised) == topics
    for topic, channel in advertised.items():
        assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg"), topic
        assert (channel["schemaName"], channel["schema"]) == schemas[topic], topic
        assert "# mechanical angle phi [rad]" in advertised["/large/state"]["schema"]
    received: dict[str, list[tuple[int, bytes]]] = {}
    for topic, log_time, payload in frames:
        received.setdefault(topic, []).append((log_time, payload))
    for topic in ("/large/state", "/small/state", "/scan/point"):
        got = received.get(topic, [])
        assert got, f"no frame on {topic}"
        # A contiguous stretch of what the bag holds: the same times, the same bytes, none lost.
        start = recorded[topic].index(got[0])
        assert recorded[topic][start:start + len(got)] == got, topic
    # Decoded with the advertised schema text, the values are the bag's as rosbags reads them.
    decode = DecoderFactory().decoder_for("cdr", _schema(advertised["/large/state"]))
    assert decode is not None
    with AnyReader([bag]) as reader:
        states = {t: reader.deserialize(raw, c.msgtype) for c, t, raw in
                  reader.messages(connections=[c for c in reader.connections if c.topic == "/large/state"])}
    for log_time, payload in received["/large/state"]:
        live, stored = decode(payload), states[log_time]
        assert (live.angle, live.velocity, live.voltage, live.header.stamp.nanosec) == (
            stored.angle, stored.velocity, stored.voltage, stored.header.stamp.nanosec)


def _schema(channel: dict):
    from mcap.records import Schema

    return Schema(id=1, name=channel["schemaName"], encoding=channel["schemaEncoding"], data=channel["schema"].encode())


def test_a_paced_run_is_seen_live_as_the_bag_records_it(repo: Path, tmp_path: Path) -> None:
    bag, log = tmp_path / "live", tmp_path / "stderr.txt"
    with log.open("w") as err:
        proc = subprocess.Popen([str(repo / "scanner"), "sim", "--scenario", "section6", "--duration", "1",
                                 "--foxglove", "127.0.0.1:0", "--rate", "1", "--bag", str(bag), "--no-analysis"],
                                stdout=subprocess.DEVNULL, stderr=err)
        try:
            channels, frames = collect(wait_for_url(log, proc))
            assert proc.wait(timeout=600) == 0, log.read_text()
        finally:
            proc.kill()
    recorded, _ = bag_messages(bag)
    check_frames_are_the_bags(channels, frames, bag, set(recorded))


def test_a_bag_replayed_is_served_from_the_first_subscription(repo: Path, tmp_path: Path) -> None:
    bag = tmp_path / "recorded"
    subprocess.run([str(repo / "scanner"), "sim", "--scenario", "section6", "--duration", "0.2", "--bag", str(bag),
                    "--no-analysis"], check=True, capture_output=True, timeout=600)
    log = tmp_path / "stderr.txt"
    with log.open("w") as err:
        proc = subprocess.Popen([str(repo / "scanner"), "replay", str(bag), "--foxglove", "127.0.0.1:0", "--rate", "0"],
                                stdout=subprocess.DEVNULL, stderr=err)
        try:
            channels, frames = collect(wait_for_url(log, proc))
            assert proc.wait(timeout=600) == 0, log.read_text()
        finally:
            proc.kill()
    recorded, _ = bag_messages(bag)
    check_frames_are_the_bags(channels, frames, bag, set(recorded))


def test_a_port_in_use_is_one_line_naming_foxglove(repo: Path, tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = subprocess.run([str(repo / "scanner"), "sim", "--duration", "0.01", "--foxglove", f"127.0.0.1:{port}",
                               "--bag", str(tmp_path / "b"), "--no-analysis"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"scanner sim: --foxglove 127.0.0.1:{port}: cannot serve Foxglove")
    assert len(proc.stderr.strip().splitlines()) == 1 and not (tmp_path / "b").exists()


@pytest.mark.parametrize("argv, message", [
    (["--foxglove", "70000"], "--foxglove must be [HOST:]PORT with PORT 0..65535"),
    (["--foxglove", "0", "--processes"], "--foxglove: only for a run in one process"),
    (["--rate", "0"], "--rate must be 0.01..1000 x real time, got 0"),
])
def test_bad_live_options_are_refused(repo: Path, argv: list[str], message: str) -> None:
    proc = subprocess.run([str(repo / "scanner"), "sim", "--duration", "0.01", *argv], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 2 and message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
