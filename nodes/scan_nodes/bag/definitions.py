"""Message definitions and type hashes as rosbag2 stores them, read from the installed interfaces.

rosbag2 (Jazzy) embeds for each topic the ``ros2msg`` text of its type as installed: the type's
``share/<pkg>/msg/<Name>.msg`` verbatim (comments, and so the units, included), then for each
type it depends on, depth first and each once, a line of 80 ``=``, ``MSG: <pkg>/<Name>`` and that
type's ``.msg`` text (its ``LocalMessageDefinitionSource``). The type hash (RIHS01) is the one
rosidl generated at build time: ``type_hashes`` of ``share/<pkg>/msg/<Name>.json``.

Both are read through the ament index (``get_package_share_directory``), so whatever prefix the
interfaces are installed under is found; scan_msgs is also found in the repository's source tree
(:func:`~.typesys.scan_msgs_msg_dir`), without its generated ``.json`` there. A type whose files
are not installed is described by the typestore instead (rosbags' definition and hash, without
comments): :func:`rosbag2_definition` says which it used.
"""

from __future__ import annotations

import json
import re
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import BagError
from .typesys import SCAN_MSGS_PACKAGE, scan_msgs_msg_dir

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

# rosbag2's separator line before each dependency's text.
SEPARATOR = "=" * 80
PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
# The type of a field line: an optional package, the type name, then array or bound suffixes.
_FIELD_TYPE = re.compile(r"^\s*(?:([A-Za-z][A-Za-z0-9_]*)/)?([A-Za-z][A-Za-z0-9_]*)(?:<=\d+)?(?:\[[^\]]*\])?\s+\S")


def _share_dir(package: str) -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (KeyError, LookupError, OSError, ValueError):
        return None  # PackageNotFoundError is a KeyError; OSError/ValueError: AMENT_PREFIX_PATH unset/bad


def _split(msgtype: str) -> tuple[str, str]:
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"message type must be 'pkg/msg/Name', got {msgtype!r}")


def _interface_file(msgtype: str, suffix: str) -> Path | None:
    package, name = _split(msgtype)
    share = _share_dir(package)
    if share is not None and (share / "msg" / f"{name}{suffix}").is_file():
        return share / "msg" / f"{name}{suffix}"
    if package == SCAN_MSGS_PACKAGE and suffix == ".msg":
        try:
            path = scan_msgs_msg_dir() / f"{name}.msg"
        except BagError:
            return None
        return path if path.is_file() else None
    return None


def msg_dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types of a ``.msg`` text as ``pkg/Name``, sorted, each once.

    As rosbag2 parses them: a type without a package is of ``package``; ``Header`` alone is
    ``std_msgs/Header``; constants and comments are skipped (their types are primitive).
    """
    found: set[str] = set()
    for line in text.splitlines():
        match = _FIELD_TYPE.match(line.split("#", 1)[0])
        if match is None:
            continue
        pkg, name = match.group(1), match.group(2)
        if pkg is None and name in PRIMITIVE_TYPES:
            continue
        if pkg is None:
            pkg = "std_msgs" if name == "Header" else package
        found.add(f"{pkg}/{name}")
    return sorted(found)


@lru_cache(maxsize=64)
def installed_definition(msgtype: str) -> str | None:
    """The ``ros2msg`` text rosbag2 embeds for ``msgtype``, from the installed ``.msg`` files.

    ``None`` when the type or one of its dependencies is not installed.
    """
    seen: set[str] = set()

    def text_of(pkg_name: str) -> str | None:
        path = _interface_file(pkg_name, ".msg")
        if path is None:
            return None
        try:
            return path.read_text(encoding="utf-8")
        except OSError:
            return None

    def append(pkg_name: str) -> str | None:
        text = text_of(pkg_name)
        if text is None:
            return None
        result = text
        for dependency in msg_dependencies(text, _split(pkg_name)[0]):
            if dependency in seen:
                continue
            seen.add(dependency)
            below = append(dependency)
            if below is None:
                return None
            result += f"\n{SEPARATOR}\nMSG: {dependency}\n{below}"
        return result

    return append(msgtype)


@lru_cache(maxsize=64)
def installed_type_hash(msgtype: str) -> str | None:
    """The RIHS01 hash rosidl generated for ``msgtype`` (its installed ``.json``); None if absent."""
    path = _interface_file(msgtype, ".json")
    if path is None:
        return None
    package, name = _split(msgtype)
    full = f"{package}/msg/{name}"
    try:
        hashes = json.loads(path.read_text(encoding="utf-8"))["type_hashes"]
        return next(str(h["hash_string"]) for h in hashes if h["type_name"] == full)
    except (OSError, ValueError, KeyError, TypeError, StopIteration) as err:
        raise BagError(f"{path} holds no type hash of {full}: {err}") from err


def installed_rosbag2_definition(msgtype: str) -> tuple[str, str] | None:
    """``(ros2msg text, RIHS01 hash)`` of ``msgtype`` from its installed files alone, as rosbag2
    records it; None when its ``.msg`` text (or a dependency's) or its generated hash is not
    installed (scan_msgs in the source tree has no ``.json``)."""
    text = installed_definition(msgtype)
    digest = installed_type_hash(msgtype) if text is not None else None
    return (text, digest) if text is not None and digest is not None else None


def rosbag2_definition(msgtype: str, typestore: Typestore) -> tuple[str, str, bool]:
    """``(ros2msg text, RIHS01 hash, installed)`` of ``msgtype`` as rosbag2 records it.

    From the installed interface files when they are there (``installed`` True), else from
    ``typestore`` (rosbags' text without comments, and its hash of the same type).
    """
    installed = installed_rosbag2_definition(msgtype)
    if installed is not None:
        return installed[0], installed[1], True
    text = installed_definition(msgtype)
    if text is not None:  # scan_msgs from the source tree: its text, but no generated .json
        return text, typestore.hash_rihs01(msgtype), True
    generated, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    return generated, typestore.hash_rihs01(msgtype), False
