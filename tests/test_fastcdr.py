"""The fast CDR codec writes and reads exactly what rclpy does, for every graph message.

Compared as decoded values (rclpy leaves uninitialised bytes in alignment padding, so raw bytes
may differ there): our bytes deserialised by rclpy give the message's values, and rclpy's
bytes decoded by us give them too. Values include the awkward ones (NaN, infinities, -0.0,
empty and odd-length sequences, frame ids of every length mod 8, non-ASCII text).
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def message_classes():
    from rosgraph_msgs.msg import Clock

    from scan_msgs.msg import ControllerStatus, MirrorCommand, MirrorDemand, MirrorState, ScanPoint

    return [Clock, MirrorDemand, MirrorCommand, MirrorState, ControllerStatus, ScanPoint]


SPECIAL = [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.7976931348623157e308, -20.0, 0.14370260006503519]


def random_values(codec, rng: random.Random) -> list:
    values = []
    for _name, kind in codec.fields:
        if kind == "double":
            values.append(rng.choice(SPECIAL + [rng.uniform(-1e3, 1e3)]))
        elif kind == "boolean":
            values.append(rng.random() < 0.5)
        elif kind == "int8":
            values.append(rng.choice([-1, 0, 1, -128, 127]))
        elif kind == "int32":
            values.append(rng.choice([0, 1, -(2**31), 2**31 - 1]))
        elif kind == "uint32":
            values.append(rng.choice([0, 1, 999_999_999, 2**32 - 1]))
        elif kind == "string":
            values.append(rng.choice(["", "l", "large", "small", "scan_plane", "sine", "cosinus", "é€"]))
        elif kind == "sequence<double>":
            values.append(tuple(rng.choice(SPECIAL) for _ in range(rng.choice([0, 1, 2, 3]))))
        else:
            raise AssertionError(f"untested kind {kind}")
    return values


def same(a, b) -> bool:
    if isinstance(a, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def to_message(cls, codec, values):
    msg = cls()
    for name, value in zip(codec.names, values, strict=True):
        target = msg
        *path, last = name.split(".")
        for part in path:
            target = getattr(target, part)
        setattr(target, last, list(value) if isinstance(value, tuple) else value)
    return msg


def from_message(msg, codec) -> tuple:
    out = []
    for name in codec.names:
        value = msg
        for part in name.split("."):
            value = getattr(value, part)
        out.append(tuple(float(v) for v in value) if not isinstance(value, (str, bool, int, float)) else value)
    return tuple(out)


@pytest.mark.parametrize("cls_index", range(6))
def test_codec_agrees_with_rclpy_both_ways(cls_index: int) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from scan_nodes.nodes.fastcdr import codec

    cls = message_classes()[cls_index]
    c = codec(cls)
    rng = random.Random(cls_index)
    for _ in range(300):
        values = random_values(c, rng)
        ours = c.encode(values)
        theirs = serialize_message(to_message(cls, c, values))
        assert len(ours) == len(theirs), values
        assert same(from_message(deserialize_message(ours, cls), c), tuple(values))
        assert same(c.decode(theirs), tuple(values))


def test_codec_refuses_truncated_and_foreign_bytes() -> None:
    from scan_msgs.msg import MirrorState
    from scan_nodes.nodes.fastcdr import CdrError, codec

    c = codec(MirrorState)
    data = c.encode([1, 2, "large", 0.1, 0.2, 0.3, 0.4, 0.5, True])
    with pytest.raises(CdrError, match="truncated"):
        c.decode(data[:-3])
    with pytest.raises(CdrError, match="little-endian"):
        c.decode(b"\x00\x00\x00\x00" + data[4:])
    with pytest.raises(CdrError, match="takes 9 values"):
        c.encode([1, 2, "large"])


@pytest.mark.parametrize("cls_index", range(6))
def test_compiled_encoder_writes_the_bytes_of_the_generic_one(cls_index: int) -> None:
    """Each codec's compiled ``encode`` gives byte for byte what the loop over the fields gives
    (frame ids of every length mod 8 move the offsets of the fields after them)."""
    from scan_nodes.nodes.fastcdr import codec

    c = codec(message_classes()[cls_index])
    rng = random.Random(100 + cls_index)
    for _ in range(300):
        values = random_values(c, rng)
        assert c.encode(values) == c.encode_generic(values), values
    with pytest.raises(ValueError, match="takes"):
        c.encode([0] * (len(c.names) + 1))


@pytest.mark.parametrize("cls_index", range(6))
def test_compiled_decoder_reads_the_values_of_the_generic_one(cls_index: int) -> None:
    """A compiled ``decode`` (types without sequence fields) gives the generic loop's values,
    and the same error for truncated bytes."""
    from scan_nodes.nodes.fastcdr import CdrError, codec

    c = codec(message_classes()[cls_index])
    rng = random.Random(200 + cls_index)
    for _ in range(300):
        data = c.encode(random_values(c, rng))
        assert same(c.decode(data), c.decode_generic(data))
        for cut in (1, 3, 7):
            outcomes = []
            for decode in (c.decode, c.decode_generic):
                try:
                    outcomes.append(decode(data[:-cut]))
                except CdrError as exc:
                    outcomes.append(str(exc))
            assert isinstance(outcomes[0], str) == isinstance(outcomes[1], str), outcomes
            assert outcomes[0] == outcomes[1] if isinstance(outcomes[0], str) else same(*outcomes), outcomes


@pytest.mark.parametrize("cls_index", [0, 1, 2, 3, 5])  # the types without sequence fields
def test_reader_gives_the_decoded_values_of_its_fields(cls_index: int) -> None:
    """A reader of some fields (what a node reads) gives decode's values at those positions,
    whatever precedes them (frame ids of every length mod 8), and refuses bad bytes alike."""
    from scan_nodes.nodes.fastcdr import CdrError, codec

    c = codec(message_classes()[cls_index])
    rng = random.Random(200 + cls_index)
    choices = [names for names in (c.names, c.names[1:], c.names[-3:], c.names[:1], c.names[::2]) if names]
    readers = [(names, c.reader(names)) for names in choices]
    for _ in range(300):
        data = c.encode(random_values(c, rng))
        decoded = dict(zip(c.names, c.decode(data), strict=True))
        for names, read in readers:
            assert same(read(data), tuple(decoded[name] for name in names)), names
    names, read = readers[0]
    with pytest.raises(CdrError, match="little-endian"):
        read(b"\x00\x00\x00\x00" + data[4:])
    with pytest.raises(CdrError, match="truncated"):
        read(data[:6])
    with pytest.raises(CdrError, match="no field 'nope'"):
        c.reader(["nope"])
    with pytest.raises(CdrError, match="in field order"):
        c.reader(list(reversed(c.names)) if len(c.names) > 1 else c.names * 2)


def test_reader_refuses_a_type_with_sequences() -> None:
    from scan_msgs.msg import ControllerStatus
    from scan_nodes.nodes.fastcdr import CdrError, codec

    with pytest.raises(CdrError, match="without sequence fields"):
        codec(ControllerStatus).reader(["total_time"])
