"""The shipped Foxglove layout (``docs/foxglove/scanner-layout.json``) names what a run serves.

Every message path of its panels is a recorded topic and a field of that topic's type (or the
output of one of its user scripts, or a standard topic of the graph's visualisation), every
panel of the layout tree is configured, and each user script reads fields its input type has.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from scan_nodes.bag import SCAN_TOPICS, scanner_typestore

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove" / "scanner-layout.json"
# The graph's standard visualisation topics (sensor_msgs/JointState and the scan markers).
STANDARD_TOPICS = {"/joint_states": "sensor_msgs/msg/JointState", "/scan/markers": "visualization_msgs/msg/MarkerArray"}


def layout() -> dict:
    return json.loads(LAYOUT.read_text(encoding="utf-8"))


def panels(tree: object) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    assert isinstance(tree, dict)
    return panels(tree["first"]) + panels(tree["second"])


def message_paths(config: dict) -> list[str]:
    found = []
    for panel in config.values():
        for entry in panel.get("paths", []):
            found.append(entry["value"])
        if "xAxisPath" in panel:
            found.append(panel["xAxisPath"]["value"])
        if "topicPath" in panel:
            found.append(panel["topicPath"])
    return found


def field_exists(msgtype: str, path: list[str]) -> bool:
    fields = scanner_typestore().fielddefs[msgtype][1]
    if not path:
        return True
    names = {name: kind for name, kind in fields}
    if path[0] not in names:
        return False
    kind = names[path[0]]
    if kind[0].name == "NAME":  # a nested message
        return field_exists(kind[1], path[1:])
    return len(path) == 1


def test_every_panel_of_the_tree_is_configured() -> None:
    data = layout()
    assert set(panels(data["layout"])) == set(data["configById"])
    assert any(name.startswith("3D!") for name in data["configById"])


def test_every_message_path_is_a_served_topic_and_field() -> None:
    data = layout()
    outputs = {re.search(r'export const output = "([^"]+)"', n["sourceCode"]).group(1) for n in data["userNodes"].values()}
    for value in message_paths(data["configById"]):
        topic, _, field = value.partition(".")
        if topic in outputs:
            assert field == "angle", value
            continue
        if topic in STANDARD_TOPICS:
            continue  # published by the graph's visualisation node, drawn as a whole
        assert topic in SCAN_TOPICS, value
        assert field_exists(SCAN_TOPICS[topic], field.split(".") if field else []), value


def test_user_scripts_read_fields_of_their_inputs() -> None:
    for node in layout()["userNodes"].values():
        source = node["sourceCode"]
        (inputs,) = re.findall(r"export const inputs = \[([^\]]*)\]", source)
        for topic in re.findall(r'"([^"]+)"', inputs):
            msgtype = SCAN_TOPICS[topic]
            for field in set(re.findall(r"\bd\.([a-z_]+(?:\.[a-z_]+)*)", source)):
                assert field_exists(msgtype, field.split(".")), (topic, field)
