"""Compiled writers of little-endian CDR fields into a byte buffer (private).

A kernel that computes a message's values at every control instant can write them straight into
the message's CDR bytes, in the same call, instead of returning a tuple that Python packs (the
controller: :func:`scan_nodes.core._controller_kernel.control_step_cdr`). The layout rules are
those of :mod:`scan_nodes.nodes.fastcdr` (XCDR1, little endian, as Fast DDS writes): offsets are
counted from the payload start, 4 bytes into the buffer (after the encapsulation header), and
each primitive is aligned to its size, padding bytes zero; a sequence is a ``uint32`` count, its
elements aligned to their size. The node tests hold every message a kernel writes to the codec's
bytes for the same values.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit as _jit

PAYLOAD = 4  # the encapsulation header before the payload


@_jit
def align(buf, off, size):
    """``off`` rounded up to a multiple of ``size``, the padding bytes in between zeroed."""
    end = off + (-off % size)
    for k in range(off, end):
        buf[PAYLOAD + k] = 0
    return end


@_jit
def put_f64(buf, off, value):
    """A ``float64`` at ``off`` (aligned here); the offset after it."""
    off = align(buf, off, 8)
    buf[PAYLOAD + off : PAYLOAD + off + 8].view(np.float64)[0] = value
    return off + 8


@_jit
def put_u32(buf, off, value):
    """A ``uint32`` at ``off`` (aligned here); the offset after it."""
    off = align(buf, off, 4)
    buf[PAYLOAD + off : PAYLOAD + off + 4].view(np.uint32)[0] = value
    return off + 4


@_jit
def put_i32(buf, off, value):
    """An ``int32`` at ``off`` (aligned here); the offset after it."""
    off = align(buf, off, 4)
    buf[PAYLOAD + off : PAYLOAD + off + 4].view(np.int32)[0] = value
    return off + 4


@_jit
def put_u8(buf, off, value):
    """A one-byte field (``bool``, ``int8`` as its two's complement, ``uint8``) at ``off``."""
    buf[PAYLOAD + off] = value & 0xFF
    return off + 1


@_jit
def put_f64_sequence3(buf, off, count, v0, v1, v2):
    """A ``sequence<float64>`` of the first ``count`` (0..3) of ``v0, v1, v2``."""
    off = put_u32(buf, off, count)
    if count > 0:
        off = put_f64(buf, off, v0)
    if count > 1:
        off = put_f64(buf, off, v1)
    if count > 2:
        off = put_f64(buf, off, v2)
    return off
