"""The engines reach rclpy's private parts through one adapter, which fails loudly without them.

- every internal the adapter lists exists in the installed rclpy (the list is checked against
  rclpy, not against itself: a bogus entry is reported);
- an rclpy without one of them (simulated by removing it before the import) makes the import of
  the adapter raise an error naming the attribute;
- no other module of the package names those internals.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from conftest import requires_ros

pytestmark = requires_ros

PACKAGE_DIR = Path(__file__).resolve().parent.parent / "nodes" / "scan_nodes"
# rclpy internals the engines rely on (node-side code keeps its own documented exceptions).
INTERNALS = re.compile(
    r"implementation_singleton|\._callback_type\b|\._time_source\b|\._clock_sub\b|\._time_handle\b|\.take_message\("
)


def test_every_internal_the_adapter_needs_is_in_the_installed_rclpy() -> None:
    from scan_nodes.sim.rclpy_internals import REQUIRED, missing_internals

    assert REQUIRED
    assert missing_internals() == []


def test_a_missing_internal_is_reported_by_name() -> None:
    from scan_nodes.sim.rclpy_internals import missing_internals

    bogus = (
        ("rclpy.time_source", "TimeSource.__init__", "_clock_subscription"),
        ("rclpy.impl.implementation_singleton", "rclpy_implementation.Subscription", "take_raw"),
        ("rclpy.no_such_module", "", "x"),
    )
    assert missing_internals(bogus) == [
        "rclpy.time_source:TimeSource.__init__._clock_subscription",
        "rclpy.impl.implementation_singleton:rclpy_implementation.Subscription.take_raw",
        "rclpy.no_such_module:x",
    ]


def test_the_adapter_refuses_to_import_on_an_rclpy_without_an_internal() -> None:
    # An rclpy whose TimeSource no longer has _clock_sub (its __init__ replaced by one without it).
    code = (
        "import rclpy.time_source as ts\n"
        "def init(self, *, node=None):\n    self._clock_subscription = None\n"
        "ts.TimeSource.__init__ = init\n"
        "try:\n    import scan_nodes.sim.rclpy_internals\n"
        "except ImportError as exc:\n    print(type(exc).__name__, exc)\n"
        "else:\n    print('imported')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.startswith("RclpyInternalsError"), out
    assert "rclpy.time_source:TimeSource.__init__._clock_sub" in out, out


def test_no_other_module_touches_the_internals() -> None:
    offenders = []
    for path in sorted(PACKAGE_DIR.rglob("*.py")):
        if path.name == "rclpy_internals.py":
            continue
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if INTERNALS.search(line):
                offenders.append(f"{path.relative_to(PACKAGE_DIR)}:{number}: {line.strip()}")
    assert offenders == [], offenders
