"""Deterministic sample messages of every scanner topic, for tests and benchmarks.

The values are chosen to exercise the serialisation: negative and huge numbers, the
smallest subnormal, signed zero, infinities, NaN, the extremes of the integer types, empty
and non-empty sequences, empty and non-ASCII strings.  Same ``count``, same messages.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .errors import BagArgumentError
from .typesys import GRAPH_TOPIC_TYPES, SCAN_TOPICS, SCANNER_TOPICS, scanner_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

# Awkward float64 values cycled through the float fields; 11 of them, coprime with the 10
# topics, so that every topic sees every value.
SPECIAL_FLOATS = (
    -1.5, 0.0, -0.0, 1e300, -1e-300, 5e-324, math.inf, -math.inf, math.nan, 2.0**52 + 1.0,
    -2.5e-8,
)
WAVEFORMS = ("sine", "cosine", "square", "constant", "")
FRAMES = ("large", "small", "scan_plane", "gro\u00dfer Spiegel \u2192 \u03c6")


class SampleMessage(NamedTuple):
    """One message to record: topic, bag time, message object (typestore type)."""

    topic: str
    timestamp_ns: int
    message: object


def _special(index: int) -> float:
    return SPECIAL_FLOATS[index % len(SPECIAL_FLOATS)]


def sample_message(msgtype: str, index: int, typestore: Typestore | None = None) -> object:
    """The ``index``-th sample message of ``msgtype`` (values depend only on the index)."""
    store = typestore if typestore is not None else scanner_typestore()
    types = store.types
    time = types["builtin_interfaces/msg/Time"](
        sec=index * 7 % (2**31), nanosec=(index * 999_999_937) % 1_000_000_000
    )
    header = types["std_msgs/msg/Header"](stamp=time, frame_id=FRAMES[index % len(FRAMES)])
    value = float(index) * 0.001 - 1.0  # a plain, index-identifying value
    if msgtype == "rosgraph_msgs/msg/Clock":
        return types[msgtype](clock=time)
    if msgtype == "scan_msgs/msg/MirrorDemand":
        return types[msgtype](
            header=header, angle=value, waveform=WAVEFORMS[index % len(WAVEFORMS)],
            amplitude=_special(index), frequency=-value, phase_shift=_special(index + 3),
            sample_period=1e-4,
        )
    if msgtype == "scan_msgs/msg/MirrorCommand":
        return types[msgtype](header=header, voltage=value, saturated=index % 3 == 0)
    if msgtype == "scan_msgs/msg/MirrorState":
        return types[msgtype](
            header=header, angle=value, velocity=_special(index), current=-value * 1e6,
            voltage=_special(index + 1), friction_torque=-1e-12 * index, stuck=index % 2 == 1,
        )
    if msgtype == "scan_msgs/msg/ControllerStatus":
        length = index % 4  # 0..3: empty sequences too
        return types[msgtype](
            header=header, first_sign=(-128, -1, 0, 1, 127)[index % 5],
            intervals=np.array([_special(index + k) for k in range(length)], dtype=np.float64),
            total_time=value, solved_from=np.array([value, -value, _special(index)][:length]),
            predicted=index % 2 == 0, target=np.array([_special(index + 5)] * (3 - length)),
            demand_angle=value, u_min=-10.0, u_max=10.0, solve_time=_special(index + 7),
            terminal_error=1e-15, fallback=index % 5 == 0, failed=index % 7 == 0,
            rejected_inputs=(0, 1, 2**32 - 1)[index % 3],
        )
    if msgtype == "scan_msgs/msg/MirrorMeasurement":
        return types[msgtype](header=header, angle=value, current=_special(index), angle_valid=index % 2 == 0,
                              current_valid=index % 3 == 0)
    if msgtype == "scan_msgs/msg/MirrorEstimate":
        return types[msgtype](
            header=header, angle=value, velocity=_special(index), current=-value, disturbance_torque=_special(index + 1),
            angle_variance=1e-12, velocity_variance=_special(index + 2), current_variance=0.0,
            disturbance_torque_variance=-0.0, measurement_used=index % 2 == 1,
        )
    if msgtype == "scan_msgs/msg/ScanPoint":
        return types[msgtype](
            header=header, x=value, y=_special(index), range=1000.0 + index,
            large_angle=-value, small_angle=_special(index + 2),
        )
    if msgtype == "sensor_msgs/msg/JointState":
        length = index % 3  # 0..2 joints
        return types[msgtype](
            header=header, name=[FRAMES[(index + k) % len(FRAMES)] for k in range(length)],
            position=np.array([_special(index + k) for k in range(length)], dtype=np.float64),
            velocity=np.array([value] * length, dtype=np.float64), effort=np.array([-value] * (2 - length), dtype=np.float64),
        )
    if msgtype == "sensor_msgs/msg/PointCloud2":
        width = index % 4  # 0..3 points of (x, y, z) float32
        field = types["sensor_msgs/msg/PointField"]
        with np.errstate(over="ignore"):  # 1e300 as float32 is inf: one more awkward value
            xyz = np.array([_special(index + k) for k in range(3 * width)], dtype="<f4")
        return types[msgtype](
            header=header, height=1, width=width,
            fields=[field(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")],
            is_bigendian=False, point_step=12, row_step=12 * width, data=xyz.view(np.uint8), is_dense=index % 2 == 0,
        )
    raise BagArgumentError(f"msgtype must be one of the graph's types {sorted(set({**GRAPH_TOPIC_TYPES, **SCANNER_TOPICS}.values()))}, "
                     f"got {msgtype!r}")


def sample_stream(
    count: int, topics: dict[str, str] | None = None, typestore: Typestore | None = None,
    *, start_ns: int = 1_000, step_ns: int = 100_000,
) -> list[SampleMessage]:
    """``count`` messages cycling over ``topics`` (default all of :data:`SCAN_TOPICS`), strictly increasing times."""
    if count < 0:
        raise BagArgumentError(f"count must be >= 0, got {count}")
    chosen = list((topics or SCAN_TOPICS).items())
    return [
        SampleMessage(
            chosen[i % len(chosen)][0],
            start_ns + i * step_ns,
            sample_message(chosen[i % len(chosen)][1], i, typestore),
        )
        for i in range(count)
    ]
