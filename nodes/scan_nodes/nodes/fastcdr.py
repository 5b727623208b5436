"""CDR encoding and decoding of the graph's hot messages without rclpy's message objects.

At 0.1 ms control every mirror state, command and controller status is published 10,000 times
per simulated second. rclpy converts each message object to C and back (about 13 us for a
typed take, 9 us for a typed publish, most of it building ``Header`` and ``Time`` objects);
the same bytes can be written and read with one precompiled ``struct`` per run of fixed-size
fields (about 1-2 us). Nodes publish the bytes through their ordinary typed publishers
(``publish(bytes)``) and subscribe with ``raw=True``, so on the wire and in the bags nothing
changes: any ROS 2 tool, or rclpy itself, reads these messages as usual.

A :class:`CdrCodec` is compiled from a message class's field types (as rosidl reports them),
so it follows the ``.msg`` files; the tests hold it to rclpy's own serialisation for every
message type, in both directions. Layout rules (XCDR1, little endian, as Fast DDS writes):
a 4-byte encapsulation header ``00 01 00 00``; then each primitive aligned to its size
relative to the payload start; a string as ``uint32`` length (with the NUL) and its bytes; a
sequence as ``uint32`` count followed by its elements, the first aligned to the element size.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

ENCAPSULATION_LE = b"\x00\x01\x00\x00"

# rosidl type name -> (struct code, size)
PRIMITIVES: dict[str, tuple[str, int]] = {
    "boolean": ("?", 1),
    "octet": ("B", 1),
    "uint8": ("B", 1),
    "int8": ("b", 1),
    "char": ("b", 1),
    "uint16": ("H", 2),
    "int16": ("h", 2),
    "uint32": ("I", 4),
    "int32": ("i", 4),
    "uint64": ("Q", 8),
    "int64": ("q", 8),
    "float": ("f", 4),
    "double": ("d", 8),
}
# Nested types of the graph's messages, flattened into their fields.
NESTED: dict[str, list[tuple[str, str]]] = {
    "builtin_interfaces/Time": [("sec", "int32"), ("nanosec", "uint32")],
    "std_msgs/Header": [("stamp.sec", "int32"), ("stamp.nanosec", "uint32"), ("frame_id", "string")],
}


class CdrError(ValueError):
    """Bytes that are not a CDR message of the codec's type, or values that do not fit it."""


def _flatten(fields: dict[str, str], prefix: str = "") -> list[tuple[str, str]]:
    out: list[tuple[str, str]] = []
    for name, kind in fields.items():
        if kind in NESTED:
            out += [(f"{prefix}{name}.{sub}", subkind) for sub, subkind in NESTED[kind]]
        else:
            out.append((f"{prefix}{name}", kind))
    return out


class _FixedRun:
    """Consecutive fixed-size primitives: one struct per possible start offset mod 8."""

    def __init__(self, kinds: list[str]) -> None:
        self.kinds = tuple(kinds)
        self.count = len(kinds)
        self.structs: list[struct.Struct] = []
        for start in range(8):
            fmt, offset = "<", start
            for kind in kinds:
                code, size = PRIMITIVES[kind]
                pad = -offset % size
                fmt += "x" * pad + code
                offset += pad + size
            self.structs.append(struct.Struct(fmt))


class CdrCodec:
    """Encoder and decoder of one message type, values as a flat tuple in field order.

    The flat order is the message's fields in declaration order, nested ``Header``/``Time``
    expanded (``header.stamp.sec, header.stamp.nanosec, header.frame_id, ...``); strings are
    ``str`` and ``sequence<double>`` fields tuples of floats.
    """

    def __init__(self, msg_class: type[Any]) -> None:
        self.msg_class = msg_class
        self.fields = _flatten(msg_class.get_fields_and_field_types())
        self.names = tuple(name for name, _ in self.fields)
        self._ops: list[tuple[str, Any]] = []
        self._strings: dict[str, bytes] = {}
        run: list[str] = []
        for name, kind in self.fields:
            if kind in PRIMITIVES:
                run.append(kind)
                continue
            if run:
                self._ops.append(("fixed", _FixedRun(run)))
                run = []
            if kind == "string":
                self._ops.append(("string", None))
            elif kind.startswith("sequence<") and kind[9:-1] in PRIMITIVES:
                # cache of structs per (offset mod 8, length), and the element's code and size
                self._ops.append(("sequence", {"element": PRIMITIVES[kind[9:-1]]}))
            else:
                raise CdrError(f"{msg_class.__name__}.{name}: field type {kind!r} is not supported by the fast codec")
        if run:
            self._ops.append(("fixed", _FixedRun(run)))
        self.encode = self._compile_encoder()  # type: ignore[method-assign,assignment]  # same bytes, fewer steps
        if all(op != "sequence" for op, _ in self._ops):  # the hot messages: no sequence field
            self.decode = self._compile_decoder()  # type: ignore[method-assign,assignment]  # same values, fewer steps

    def _compile_encoder(self) -> Callable[[Sequence[Any]], bytes]:
        """:meth:`encode` written out for this type (offsets known up to the first string or
        sequence are constants, the struct of each run is picked once): the same bytes as the
        generic loop (a test holds them equal), in about half the time, for a message published
        10,000 times per simulated second."""
        env: dict[str, Any] = {"_ENC": ENCAPSULATION_LE, "_strings": self._strings, "_string": self._string_bytes,
                               "_sequence": _sequence_bytes, "_length_error": self._length_error,
                               "_PADS": (b"", b"\x00", b"\x00\x00", b"\x00\x00\x00"),
                               "_EMPTY": tuple(b"\x00" * (-off % 4) + b"\x00\x00\x00\x00" for off in range(4))}
        n = len(self.names)
        args = ", ".join(f"v{i}" for i in range(n))
        lines = [
            "def encode(values):",
            "    try:",  # the unpacking checks the length (no len() call on the way of every message)
            f"        {args}{',' if n == 1 else ''} = values",
            "    except ValueError:",
            "        _length_error(values)",
        ]
        parts = ["_ENC"]
        static: int | None = 0  # the offset while it is known without the values
        i = 0
        for k, (op, arg) in enumerate(self._ops):
            if op == "fixed":
                values = ", ".join(f"v{j}" for j in range(i, i + arg.count))
                if static is not None:
                    env[f"_F{k}"] = arg.structs[static & 7]
                    lines.append(f"    b{k} = _F{k}.pack({values})")
                    static += arg.structs[static & 7].size
                else:
                    env[f"_F{k}"] = arg.structs
                    env[f"_Z{k}"] = tuple(st.size for st in arg.structs)
                    lines.append(f"    b{k} = _F{k}[off & 7].pack({values})")
                    lines.append(f"    off += _Z{k}[off & 7]")
                parts.append(f"b{k}")
                i += arg.count
            elif op == "string":
                lines.append(f"    b{k} = _strings.get(v{i})")
                lines.append(f"    if b{k} is None:")
                lines.append(f"        b{k} = _string(v{i})")
                if static is not None:
                    pad = -static % 4
                    parts.append(f"_PADS[{pad}]")
                    lines.append(f"    off = {static + pad} + len(b{k})")
                    static = None
                else:
                    lines.append(f"    p{k} = -off & 3")
                    lines.append(f"    off += p{k} + len(b{k})")
                    parts.append(f"_PADS[p{k}]")
                parts.append(f"b{k}")
                i += 1
                tail = self._ops[k + 1 :]
                if any(o == "sequence" for o, _ in tail) and all(o != "string" for o, _ in tail):
                    # Everything after the last string in one struct, picked by the offset and
                    # the sequences' lengths (the controller status: one pack instead of eight).
                    parts.append(self._tail_lines(tail, k + 1, i, lines, env))
                    break
            else:
                env[f"_S{k}"] = arg
                if static is not None:
                    lines.append(f"    off = {static}")
                    static = None
                lines += _sequence_lines(k, i)
                parts.append(f"b{k}")
                i += 1
        lines.append(f"    return b''.join(({', '.join(parts)},))")
        # Code generated from the message's own field list; named so that a profile shows whose it is.
        exec(compile("\n".join(lines), f"<fastcdr {self.msg_class.__name__} encode>", "exec"), env)
        return env["encode"]

    def _tail_lines(self, tail: list[tuple[str, Any]], k: int, i: int, lines: list[str], env: dict[str, Any]) -> str:
        """Code packing ``tail`` (fixed runs and sequences, from value ``v{i}`` on, starting at
        offset ``off``) with one struct per (offset mod 8, sequence lengths); the part's name."""
        args: list[str] = []
        lengths: list[str] = []
        for op, arg in tail:
            if op == "fixed":
                args += [f"v{j}" for j in range(i, i + arg.count)]
                i += arg.count
            else:
                lines.append(f"    n{i} = len(v{i})")
                lengths.append(f"n{i}")
                args += [f"n{i}", f"*v{i}"]
                i += 1
        env[f"_T{k}"] = {}
        env[f"_tail{k}"] = partial(_tail_struct, tail, env[f"_T{k}"])
        lines.append(f"    key = (off & 7, {', '.join(lengths)})")
        lines.append(f"    st = _T{k}.get(key)")
        lines.append("    if st is None:")
        lines.append(f"        st = _tail{k}(key)")
        lines.append(f"    b{k} = st.pack({', '.join(args)})")
        return f"b{k}"

    def _compile_decoder(self, wanted: Sequence[int] | None = None) -> Callable[[bytes], tuple]:
        """:meth:`decode` written out for a type without sequence fields, as
        :meth:`_compile_encoder` does for ``encode`` (a test holds it to the generic loop);
        with ``wanted`` (flat field indices, increasing) the values of those fields only: the
        others are skipped, a string by its length, and nothing after the last wanted is read."""
        env: dict[str, Any] = {"_HEAD": ENCAPSULATION_LE[:2], "_U32": struct.Struct("<I"), "_error": struct.error,
                               "_header_error": self._header_error, "_malformed": self._malformed}
        lines = ["def decode(data):", "    if data[:2] != _HEAD:", "        _header_error(data)", "    try:"]
        parts = []
        static: int | None = 0
        last = len(self.names) - 1 if wanted is None else wanted[-1]
        i = 0  # flat index of the op's first field
        for k, (op, arg) in enumerate(self._ops):
            if i > last:
                break
            count = arg.count if op == "fixed" else 1
            picked = list(range(count)) if wanted is None else [j - i for j in wanted if i <= j < i + count]
            if op == "fixed":
                if static is not None:
                    env[f"_F{k}"] = arg.structs[static & 7]
                    if picked:
                        lines.append(f"        a{k} = _F{k}.unpack_from(data, {4 + static})")
                    static += arg.structs[static & 7].size
                else:
                    env[f"_F{k}"] = arg.structs
                    env[f"_Z{k}"] = tuple(st.size for st in arg.structs)
                    if picked:
                        lines.append(f"        a{k} = _F{k}[off & 7].unpack_from(data, 4 + off)")
                    lines.append(f"        off += _Z{k}[off & 7]")
                if len(picked) == count:
                    parts.append(f"a{k}")
                elif picked:
                    parts.append(f"({''.join(f'a{k}[{j}], ' for j in picked)})")
            else:  # a string
                if static is not None:
                    lines.append(f"        off = {static + -static % 4}")
                    static = None
                else:
                    lines.append("        off += -off % 4")
                lines.append("        (n,) = _U32.unpack_from(data, 4 + off)")
                if picked:
                    lines.append(f"        a{k} = (bytes(data[off + 8 : off + 8 + n - 1]).decode(),)")
                    parts.append(f"a{k}")
                lines.append("        off += 4 + n")
            i += count
        lines += ["    except _error as exc:", "        _malformed(exc)", f"    return {' + '.join(parts) or '()'}"]
        # Code generated from the message's own field list; named so that a profile shows whose it is.
        exec(compile("\n".join(lines), f"<fastcdr {self.msg_class.__name__} decode>", "exec"), env)
        return env["decode"]

    def reader(self, names: Sequence[str]) -> Callable[[bytes], tuple]:
        """A decoder of the fields ``names`` alone (in field order): what :meth:`decode` gives at
        their positions, without building the other values (a node that reads three numbers of a
        message skips its header's text). For types without sequence fields."""
        if any(op == "sequence" for op, _ in self._ops):
            raise CdrError(f"{self.msg_class.__name__}: a reader is compiled for types without sequence fields")
        unknown = [name for name in names if name not in self.names]
        if unknown:
            raise CdrError(f"{self.msg_class.__name__} has no field {unknown[0]!r}; fields: {', '.join(self.names)}")
        wanted = [self.names.index(name) for name in names]
        if not wanted or wanted != sorted(set(wanted)):
            raise CdrError(f"{self.msg_class.__name__}: a reader's fields must be given once each, in field order, got {tuple(names)}")
        return self._compile_decoder(wanted)

    def _header_error(self, data: bytes) -> None:
        raise CdrError(f"{self.msg_class.__name__}: not little-endian CDR (header {bytes(data[:4]).hex()})")

    def _malformed(self, exc: Exception) -> None:
        raise CdrError(f"{self.msg_class.__name__}: truncated or malformed CDR ({exc})") from None

    def _length_error(self, values: Sequence[Any]) -> None:
        raise CdrError(f"{self.msg_class.__name__} takes {len(self.names)} values ({', '.join(self.names)}), got {len(values)}")

    def _string_bytes(self, text: str) -> bytes:
        raw = text.encode() + b"\x00"
        data = struct.pack("<I", len(raw)) + raw
        if len(self._strings) < 64:  # frame ids and waveform names: a handful of values
            self._strings[text] = data
        return data

    def require_fields(self, names: Sequence[str], *, start: int = 0, complete: bool = False, user: str) -> None:
        """Raise CdrError unless the flat fields from ``start`` on begin with ``names`` (with
        ``complete``: are exactly ``names``): a node (``user``) that reads or writes the flat
        tuple by position states the layout it relies on (a check that, unlike ``assert``,
        survives ``python -O``)."""
        found = self.names[start:] if complete else self.names[start : start + len(names)]
        if found != tuple(names):
            raise CdrError(
                f"{user}: {self.msg_class.__name__} fields {start}..{start + len(names) - 1} are {found}, "
                f"the node was written for {tuple(names)}; update the node to the .msg file"
            )

    def encode(self, values: Sequence[Any]) -> bytes:
        """The CDR bytes (with encapsulation header) of the flat ``values``.

        Each codec replaces this with its compiled form (:meth:`_compile_encoder`); this loop
        over the fields is the reference it is tested against (:meth:`encode_generic`)."""
        return self.encode_generic(values)

    def encode_generic(self, values: Sequence[Any]) -> bytes:
        """The CDR bytes of the flat ``values``, by the generic loop over the fields."""
        if len(values) != len(self.names):
            raise CdrError(f"{self.msg_class.__name__} takes {len(self.names)} values ({', '.join(self.names)}), got {len(values)}")
        parts = [ENCAPSULATION_LE]
        offset = 0
        i = 0
        strings = self._strings
        for op, arg in self._ops:
            if op == "fixed":
                st = arg.structs[offset & 7]
                parts.append(st.pack(*values[i : i + arg.count]))
                offset += st.size
                i += arg.count
            elif op == "string":
                text = values[i]
                data = strings.get(text)
                if data is None:
                    raw = text.encode() + b"\x00"
                    data = struct.pack("<I", len(raw)) + raw
                    if len(strings) < 64:  # frame ids and waveform names: a handful of values
                        strings[text] = data
                pad = -offset % 4
                if pad:
                    parts.append(b"\x00" * pad)
                parts.append(data)
                offset += pad + len(data)
                i += 1
            else:
                items = values[i]
                n = len(items)
                pad = -offset % 4
                if n:
                    key = (offset & 7, n)
                    st = arg.get(key)
                    if st is None:
                        code, size = arg["element"]
                        start = offset + pad + 4
                        st = arg[key] = struct.Struct(f"<{pad}xI{-start % size}x{n}{code}")
                    parts.append(st.pack(n, *items))
                    offset += st.size
                else:
                    parts.append(b"\x00" * pad + b"\x00\x00\x00\x00")
                    offset += pad + 4
                i += 1
        return b"".join(parts)

    def decode(self, data: bytes) -> tuple:
        """The flat values of a CDR message (with encapsulation header).

        A codec of a type without sequence fields replaces this with its compiled form
        (:meth:`_compile_decoder`); this loop is the reference (:meth:`decode_generic`)."""
        return self.decode_generic(data)

    def decode_generic(self, data: bytes) -> tuple:
        """The flat values of a CDR message, by the generic loop over the fields."""
        if data[:2] != ENCAPSULATION_LE[:2]:
            raise CdrError(f"{self.msg_class.__name__}: not little-endian CDR (header {bytes(data[:4]).hex()})")
        out: list[Any] = []
        offset = 0
        try:
            for op, arg in self._ops:
                if op == "fixed":
                    st = arg.structs[offset & 7]
                    out.extend(st.unpack_from(data, 4 + offset))
                    offset += st.size
                elif op == "string":
                    offset += -offset % 4
                    (n,) = struct.unpack_from("<I", data, 4 + offset)
                    start = 4 + offset + 4
                    out.append(bytes(data[start : start + n - 1]).decode())
                    offset += 4 + n
                else:
                    code, size = arg["element"]
                    offset += -offset % 4
                    (n,) = struct.unpack_from("<I", data, 4 + offset)
                    offset += 4
                    if n:
                        offset += -offset % size
                        out.append(struct.unpack_from(f"<{n}{code}", data, 4 + offset))
                        offset += n * size
                    else:
                        out.append(())
        except struct.error as exc:
            raise CdrError(f"{self.msg_class.__name__}: truncated or malformed CDR ({exc})") from None
        return tuple(out)


def _sequence_bytes(arg: dict[Any, Any], offset: int, items: Sequence[Any]) -> tuple[bytes, int]:
    """A sequence field at ``offset`` (with its alignment padding) and the offset after it."""
    n = len(items)
    pad = -offset % 4
    if not n:
        return b"\x00" * pad + b"\x00\x00\x00\x00", offset + pad + 4
    key = (offset & 7, n)
    st = arg.get(key)
    if st is None:
        code, size = arg["element"]
        start = offset + pad + 4
        st = arg[key] = struct.Struct(f"<{pad}xI{-start % size}x{n}{code}")
    return st.pack(n, *items), offset + st.size


def _tail_struct(tail: list[tuple[str, Any]], cache: dict[tuple[int, ...], struct.Struct],
                 key: tuple[int, ...]) -> struct.Struct:
    """The struct of fixed runs and sequences ``tail`` from offset ``key[0]`` (mod 8) with the
    sequence lengths ``key[1:]``: each field aligned as :meth:`CdrCodec.encode_generic` aligns it."""
    fmt, offset = "<", key[0]
    lengths = iter(key[1:])
    for op, arg in tail:
        kinds = arg.kinds if op == "fixed" else ()
        if op != "fixed":
            pad = -offset % 4
            fmt += "x" * pad + "I"
            offset += pad + 4
            n = next(lengths)
            if n:
                code, size = arg["element"]
                pad = -offset % size
                fmt += "x" * pad + f"{n}{code}"
                offset += pad + n * size
        for kind in kinds:
            code, size = PRIMITIVES[kind]
            pad = -offset % size
            fmt += "x" * pad + code
            offset += pad + size
    found = struct.Struct(fmt)
    if len(cache) < 256:  # a few lengths per sequence and 8 offsets
        cache[key] = found
    return found


def stamped_buffer(message: CdrCodec, frame_id: str, capacity: int = 256) -> tuple[np.ndarray, int]:
    """A byte buffer holding the CDR of a ``message`` up to its header's frame id (stamp 0), with
    ``capacity`` bytes after it, and the payload offset after the frame id: what a compiled kernel
    writing the stamp and the other fields needs (:mod:`scan_nodes.core._cdr_kernel`)."""
    message.require_fields(("header.stamp.sec", "header.stamp.nanosec", "header.frame_id"), user="stamped_buffer")
    head = ENCAPSULATION_LE + struct.pack("<iI", 0, 0) + message._string_bytes(frame_id)
    buffer = np.zeros(len(head) + capacity, np.uint8)
    buffer[: len(head)] = np.frombuffer(head, np.uint8)
    return buffer, len(head) - len(ENCAPSULATION_LE)


_CODECS: dict[type, CdrCodec] = {}


def codec(msg_class: type) -> CdrCodec:
    """The (cached) codec of ``msg_class``."""
    found = _CODECS.get(msg_class)
    if found is None:
        found = _CODECS[msg_class] = CdrCodec(msg_class)
    return found


def _sequence_lines(k: int, i: int) -> list[str]:
    """The encoder's code for sequence field ``v{i}`` (op ``k``, its struct cache ``_S{k}``,
    from offset ``off``): :func:`_sequence_bytes` written out, a call less per sequence field
    (the controller status has three, 20,000 statuses per simulated second)."""
    return [
        f"    n{k} = len(v{i})",
        f"    if n{k}:",
        f"        st{k} = _S{k}.get((off & 7, n{k}))",
        f"        if st{k} is None:",
        f"            b{k}, off = _sequence(_S{k}, off, v{i})",
        "        else:",
        f"            b{k} = st{k}.pack(n{k}, *v{i})",
        f"            off += st{k}.size",
        "    else:",
        f"        b{k} = _EMPTY[off & 3]",
        "        off += (-off & 3) + 4",
    ]
