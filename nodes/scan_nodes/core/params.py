"""Declared parameters: one definition of each parameter's type, default, unit, range and meaning.

In the spirit of ``generate_parameter_library``: a parameter is a :class:`Param` (name, type,
default, SI unit, description, bounds or choices, read-only or changeable while running). The
configuration dataclasses of the core declare theirs on their fields with :func:`param`, so a
field's default, its range and its node parameter are one definition; :func:`declared` reads
them back. The ROS shell (``nodes/common.py``) turns a :class:`Param` into ``declare_parameter``
with a descriptor, the run description (``sim/graph.py``) checks parameter files and ``-p``
overrides against the same objects, so a value is refused with the same words everywhere.

Values are parsed as rcl parses ROS parameter YAML (:func:`parse_scalar`): YAML 1.2-style
numbers (``1e1`` is the double 10.0), ``true``/``false`` (and rcl's ``yes``/``no``/``on``/``off``),
anything quoted a string. No ROS import here.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "BOOL",
    "FLOAT",
    "INT",
    "STRING",
    "STRING_LIST",
    "Param",
    "ParameterError",
    "check_declared",
    "declared",
    "did_you_mean",
    "echo",
    "format_value",
    "param",
    "parse_scalar",
    "shorten",
]

FLOAT, INT, BOOL, STRING, STRING_LIST = "double", "integer", "bool", "string", "string_array"
_TYPES = (FLOAT, INT, BOOL, STRING, STRING_LIST)
_METADATA_KEY = "scan_nodes.param"


class ParameterError(ValueError):
    """A parameter name or value outside what its node (or the graph) allows; the message says what is."""


@dataclass(frozen=True)
class Param:
    """One declared parameter.

    ``low``/``high`` bound a number (``low_open``/``high_open``: the bound itself excluded);
    ``choices`` lists the allowed values of a string or integer (for a string list: of each
    element). ``words`` are keywords accepted besides a number by a run description and resolved
    to a number before the run (``auto`` for a phase lead); a node never sees them.
    ``read_only``: cannot change while the node runs (``ros2 param set`` is refused).
    ``set_by_runner``: the program that starts the node sets it (a bag's path from ``--bag``), so a
    run description does not hold it and refuses it.
    """

    name: str
    type: str
    default: Any
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] = ()
    words: tuple[str, ...] = ()
    read_only: bool = True
    set_by_runner: bool = False

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise ValueError(f"parameter {self.name}: type must be one of {', '.join(_TYPES)}, got {self.type!r}")

    def allowed(self) -> str:
        """What the parameter accepts, in words (used in every refusal)."""
        if self.type == BOOL:
            return "true or false"
        if self.type == STRING_LIST:
            return "a list of strings" + (f" among {', '.join(map(str, self.choices))}" if self.choices else "")
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        if self.type == STRING:
            return "a string"
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        kind = "an integer" if self.type == INT else "a number"
        text = f"{kind} in {left}{lo}, {hi}{right}{' ' + self.unit if self.unit else ''}"
        return text + "".join(f" or {w!r}" for w in self.words)

    def with_default(self, default: Any) -> Param:
        return dataclasses.replace(self, default=default)

    def renamed(self, name: str) -> Param:
        return dataclasses.replace(self, name=name)

    def check(self, value: Any, *, words: bool = False, label: str | None = None) -> Any:
        """``value`` as this parameter's type (an integer is accepted for a double), or ParameterError.

        ``words``: also accept :attr:`words` (run descriptions do; nodes do not). ``label``: how
        the message names the parameter (default ``parameter <name>``).
        """
        if words and isinstance(value, str) and value in self.words:
            return value
        ok, out = _convert(self, value)
        if not ok:
            raise ParameterError(f"{label or 'parameter ' + self.name} must be {self.allowed()}, got {echo(value)}")
        return out


def _in_range(p: Param, x: float) -> bool:
    if p.low is not None and (x < p.low or (p.low_open and x == p.low)):
        return False
    return not (p.high is not None and (x > p.high or (p.high_open and x == p.high)))


def _convert(p: Param, value: Any) -> tuple[bool, Any]:
    if p.type == BOOL:
        return isinstance(value, bool), value
    if p.type == STRING:
        return isinstance(value, str) and (not p.choices or value in p.choices), value
    if p.type == STRING_LIST:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            return False, value
        return (not p.choices or all(v in p.choices for v in value)), tuple(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False, value
    if p.type == INT:
        if not isinstance(value, int):
            return False, value
        return (value in p.choices) if p.choices else _in_range(p, value), int(value)
    x = float(value)
    return math.isfinite(x) and _in_range(p, x), x


def param(default: Any, description: str, *,
          type: str | None = None, **spec: Any) -> Any:
    """A dataclass field declaring its node parameter (name: the field's; default: ``default``)."""
    if type is None:
        type = BOOL if isinstance(default, bool) else INT if isinstance(default, int) else STRING if isinstance(default, str) else FLOAT
    meta = Param(name="", type=type, default=default, description=description, **spec)
    return dataclasses.field(default=default, metadata={_METADATA_KEY: meta})


def declared(cls: type, names: Iterable[str] | None = None) -> tuple[Param, ...]:
    """The parameters the fields of dataclass ``cls`` declare (those named in ``names`` if given, in that order)."""
    found = _declared_by_name(cls)
    if names is None:
        return tuple(found.values())
    return tuple(found[n] for n in names)


@functools.cache
def _declared_by_name(cls: type) -> dict[str, Param]:
    # Once per class: every configuration checks itself against its declarations when built
    # (check_declared), thousands of times in a study's check, and a class's fields do not change.
    return {f.name: f.metadata[_METADATA_KEY].renamed(f.name) for f in dataclasses.fields(cls) if _METADATA_KEY in f.metadata}


# Longest text of a value a message repeats: a value of a megabyte is not echoed whole.
ECHO_LIMIT = 80


def echo(value: Any, limit: int = ECHO_LIMIT) -> str:
    """``repr(value)`` for a message, cut to ``limit`` characters (saying how long it was)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


# Longest text a header repeats (a run's name or description): a line, not a page.
TEXT_LIMIT = 200


def shorten(text: str, limit: int = TEXT_LIMIT) -> str:
    """``text`` (a name, a description) for a message, cut to ``limit`` characters."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def check_declared(config: Any, *, optional: Iterable[str] = ()) -> None:
    """Check every field of dataclass instance ``config`` that declares a parameter against its
    declaration: the table's bound is the configuration's bound, refused in the table's words
    (:class:`ParameterError`). Fields named in ``optional`` may also be None (a default taken
    elsewhere). A configuration keeps only its rules between fields."""
    may_be_none = set(optional)
    for p in declared(type(config)):
        value = getattr(config, p.name)
        if value is None and p.name in may_be_none:
            continue
        p.check(value, label=p.name)


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """``"; did you mean u0_v?"`` for the closest known names, or ``""``."""
    close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    return f"; did you mean {' or '.join(close)}?" if close else ""


# --- values as rcl reads them ---------------------------------------------------------------

_TRUE = {"y", "Y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"n", "N", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_SPECIAL_FLOATS = {
    ".nan": math.nan, ".NaN": math.nan, ".NAN": math.nan,
    ".inf": math.inf, ".Inf": math.inf, ".INF": math.inf,
    "+.inf": math.inf, "+.Inf": math.inf, "+.INF": math.inf,
    "-.inf": -math.inf, "-.Inf": -math.inf, "-.INF": -math.inf,
}
# C strtol with base 0: decimal, 0x hexadecimal, leading-0 octal, whole text consumed.
_INT = re.compile(r"[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
# C strtod (decimal form, inf, nan), whole text consumed.
_FLOAT = re.compile(r"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan)", re.IGNORECASE)


def parse_scalar(text: str, *, quoted: bool = False) -> bool | int | float | str:
    """A plain YAML scalar as rcl's parameter parser types it: bool, int64, double, else string."""
    if quoted:
        return text
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if _INT.fullmatch(text):
        body = text.lstrip("+-")
        sign = -1 if text.startswith("-") else 1
        if body[:2] in ("0x", "0X"):
            number = int(body[2:], 16)
        elif len(body) > 1 and body.startswith("0"):
            number = int(body, 8)
        else:
            number = int(body)
        if -(2**63) <= sign * number < 2**63:
            return sign * number
    if text in _SPECIAL_FLOATS:
        return _SPECIAL_FLOATS[text]
    if _FLOAT.fullmatch(text):
        return float(text)
    return text


def format_value(value: Any) -> str:
    """``value`` as YAML text that rcl (and YAML 1.1 readers) read back as the same typed value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf")
        text = repr(value)  # the shortest text that reads back as exactly this double
        mantissa, e, exponent = text.partition("e")
        if "." not in mantissa:
            mantissa += ".0"
        if e and exponent[0] not in "+-":
            exponent = "+" + exponent  # YAML 1.1 wants a signed exponent
        return mantissa + (("e" + exponent) if e else "")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if isinstance(value, str):
        plain = bool(value) and all(c.isalnum() or c in "._/-+" for c in value)
        if plain and parse_scalar(value) == value and value.lower() not in ("null", "~"):
            return value
        # A JSON string is a YAML double-quoted scalar: newlines and quotes survive as escapes.
        return json.dumps(value, ensure_ascii=False)
    raise TypeError(f"cannot write a {type(value).__name__} as a parameter value")
