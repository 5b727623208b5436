"""Rewrite the build-container include paths that the ROS 2 PyPI wheels leave in CMake exports.

The wheels were built in a manylinux container whose Python lived in /opt/python/cp311-cp311.
Twenty ``share/*/cmake/export_*__rosidl_generator_pyExport.cmake`` files still name that
interpreter's include directory and its numpy include directory; CMake refuses non-existent
include directories, so interface packages cannot be built until the paths point at this
interpreter. Idempotent; exits non-zero if a container path is left afterwards.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

CONTAINER_PREFIX = "/opt/python/cp311-cp311"
PYTHON_INCLUDE = re.compile(re.escape(CONTAINER_PREFIX) + r"/include/python3\.\d+")
NUMPY_INCLUDE = re.compile(
    re.escape(CONTAINER_PREFIX) + r"/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include"
)


def fix(prefix: Path) -> int:
    """Rewrite every export file under ``prefix``; return the number of files changed."""
    python_include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()
    changed = 0
    for path in sorted(prefix.glob("share/*/cmake/export_*__rosidl_generator_pyExport.cmake")):
        text = path.read_text()
        new = NUMPY_INCLUDE.sub(numpy_include, PYTHON_INCLUDE.sub(python_include, text))
        if new != text:
            path.write_text(new)
            changed += 1
    left = [p for p in prefix.glob("share/*/cmake/*.cmake") if CONTAINER_PREFIX in p.read_text()]
    if left:
        print(f"fix_wheel_cmake: container paths left in {', '.join(map(str, left))}", file=sys.stderr)
        raise SystemExit(1)
    return changed


if __name__ == "__main__":
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(sys.prefix)
    print(f"fix_wheel_cmake: rewrote {fix(root)} CMake export files under {root}")
