"""ROS 2 parameter files (the ``--params-file`` YAML), read and written as rcl reads them.

The format: node name (or ``/**`` for every node) -> ``ros__parameters`` -> values, nested
mappings giving dotted names (``large: {waveform: sine}`` is ``large.waveform``)::

    large_controller:
      ros__parameters:
        u0_v: 10.0

Values are typed as rcl types them (:func:`scan_nodes.core.params.parse_scalar`): a plain
``1e1`` is the double 10.0 (PyYAML's YAML 1.1 would read a string), a quoted one a string;
sequences are arrays of one type. Written files read back to the same typed values in rcl and
in YAML 1.1 readers alike (:func:`scan_nodes.core.params.format_value`).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from scan_nodes.core.params import format_value, parse_scalar
from scan_nodes.sim.errors import SimError

__all__ = ["ParamFileError", "RclTypedLoader", "dump_param_yaml", "load_param_file", "parse_param_yaml", "parse_value"]

ROS_PARAMETERS = "ros__parameters"
WILDCARD = "/**"


class ParamFileError(SimError, ValueError):
    """A parameter file (or ``-p`` value) that is not valid ROS 2 parameter YAML; the message says where."""


def _value(node: yaml.Node, where: str) -> Any:
    if isinstance(node, yaml.ScalarNode):
        quoted = node.style in ("'", '"', "|", ">")  # rcl: a quoted (or block) scalar is a string
        if not quoted and node.value in ("", "~", "null", "Null", "NULL"):
            raise ParamFileError(f"{where} has no value")
        return parse_scalar(node.value, quoted=quoted)
    if isinstance(node, yaml.SequenceNode):
        items = [_value(item, f"{where}[{i}]") for i, item in enumerate(node.value)]
        if not items:
            raise ParamFileError(f"{where} is an empty list (a ROS parameter array needs at least one value)")
        kinds = {bool if isinstance(v, bool) else type(v) for v in items}
        if any(isinstance(v, list) for v in items) or len(kinds) > 1:
            raise ParamFileError(f"{where} mixes value types {sorted(k.__name__ for k in kinds)} (a ROS array has one type)")
        return items
    raise ParamFileError(f"{where} must be a value or a list of values, got a mapping")


def _flatten(node: yaml.Node, prefix: str, where: str, out: dict[str, Any]) -> None:
    if not isinstance(node, yaml.MappingNode):
        raise ParamFileError(f"{where} must be a mapping of parameter names to values")
    for key_node, value_node in node.value:
        key = str(key_node.value)
        name = f"{prefix}{key}"
        if isinstance(value_node, yaml.MappingNode):
            _flatten(value_node, f"{name}.", f"{where}.{key}", out)
            continue
        if name in out:
            raise ParamFileError(f"{where}: parameter {name} is given twice")
        out[name] = _value(value_node, f"{where}.{key}")


def parse_param_yaml(text: str, source: str = "<text>") -> dict[str, dict[str, Any]]:
    """``{node name: {parameter: value}}`` of a parameter file's text (``/**`` kept as a node name)."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise ParamFileError(f"{source}: not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None
    if root is None:
        return {}
    if not isinstance(root, yaml.MappingNode):
        raise ParamFileError(f"{source}: a parameter file maps node names to '{ROS_PARAMETERS}'")
    nodes: dict[str, dict[str, Any]] = {}
    for key_node, value_node in root.value:
        name = str(key_node.value)
        where = f"{source}: {name}"
        keys = [k.value for k, _ in value_node.value] if isinstance(value_node, yaml.MappingNode) else []
        if keys != [ROS_PARAMETERS]:
            raise ParamFileError(
                f"{where} must hold exactly '{ROS_PARAMETERS}' (the graph has no namespaces), got {keys or 'a value'}"
            )
        params: dict[str, Any] = {}
        _flatten(value_node.value[0][1], "", f"{where}.{ROS_PARAMETERS}", params)
        node = name if name == WILDCARD else name.removeprefix("/")
        if node in nodes:
            raise ParamFileError(f"{source}: node {node} is given twice")
        nodes[node] = params
    return nodes


# Parsed files by (path, text): a study resolves its base file once a point, and parsing the
# YAML cost more than reading it. Keyed by the text read each time, so an edited file is parsed again.
_PARSED: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
PARSED_FILES_KEPT = 64


def load_param_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """:func:`parse_param_yaml` of the file at ``path`` (a copy the caller may change)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ParamFileError(f"cannot read parameter file {str(path)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ParamFileError(f"parameter file {str(path)!r} is not UTF-8 text (byte {exc.start}: "
                             f"{exc.object[exc.start:exc.start + 1]!r}); ROS 2 parameter files are UTF-8 YAML") from None
    key = (str(path), text)
    parsed = _PARSED.get(key)
    if parsed is None:
        parsed = parse_param_yaml(text, str(path))
        if len(_PARSED) >= PARSED_FILES_KEPT:
            _PARSED.clear()
        _PARSED[key] = parsed
    return {node: dict(params) for node, params in parsed.items()}


class RclTypedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with every plain scalar typed as rcl types it (:func:`parse_scalar`:
    ``1e1`` and ``5e-2`` are doubles, where YAML 1.1 reads strings); quoted scalars stay strings.
    For YAML files that hold parameter values beside other structure (study files), so that a
    value reads the same there as in a parameter file or after ``-p``."""


def _rcl_scalar(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> Any:
    if node.style is None:  # plain
        return parse_scalar(node.value)
    return loader.construct_scalar(node)


for _tag in ("str", "int", "float", "bool"):
    RclTypedLoader.add_constructor(f"tag:yaml.org,2002:{_tag}", _rcl_scalar)


def parse_value(text: str, where: str) -> Any:
    """A ``-p`` value as rcl types it (``1e1`` -> 10.0, ``[a, b]`` -> a string list)."""
    value = _parse_value(text, where)
    return list(value) if isinstance(value, list) else value  # the caller's own list


@functools.lru_cache(maxsize=4096)
def _parse_value(text: str, where: str) -> Any:
    # Cached: a study resolves thousands of points, each a few -p texts, most of them alike, and
    # composing YAML costs far more than the lookup (a refusal is not cached: it raises each time).
    if not text.strip():
        raise ParamFileError(f"{where} has no value")
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise ParamFileError(f"{where}: value is not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
    if node is None:  # only a comment
        raise ParamFileError(f"{where} has no value")
    return _value(node, where)


def _lines(params: Mapping[str, Any], comments: Mapping[str, str], indent: int) -> Iterable[str]:
    tree: dict[str, Any] = {}
    for name, value in params.items():
        *path, leaf = name.split(".")
        level = tree
        for part in path:
            level = level.setdefault(part, {})
        level[leaf] = (name, value)

    def emit(level: dict[str, Any], depth: int) -> Iterable[str]:
        pad = " " * depth
        for key, item in level.items():
            if isinstance(item, dict):
                yield f"{pad}{key}:"
                yield from emit(item, depth + 2)
            else:
                name, value = item
                note = f"  # {comments[name]}" if name in comments else ""
                yield f"{pad}{key}: {format_value(value)}{note}"

    yield from emit(tree, indent)


def dump_param_yaml(
    nodes: Mapping[str, Mapping[str, Any]], header: str = "", comments: Mapping[str, Mapping[str, str]] | None = None
) -> str:
    """The parameter-file text of ``{node: {parameter: value}}`` (dotted names nested), ``header`` as comments."""
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    for node, params in nodes.items():
        out.append(f"{node}:")
        out.append(f"  {ROS_PARAMETERS}:")
        out.extend(_lines(params, (comments or {}).get(node, {}), 4))
    return "\n".join(out) + "\n"
