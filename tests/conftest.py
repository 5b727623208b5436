"""Shared fixtures: an isolated ROS environment for every test session."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

# Keep in-process traffic inside the process and multi-process runs on this host; a domain id of
# our own keeps parallel sessions apart.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + uuid.uuid4().int % 100))


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


def ros_available() -> bool:
    try:
        import rclpy  # noqa: F401
        from ament_index_python.packages import get_package_prefix

        get_package_prefix("scan_nodes")
    except Exception:
        return False
    return True


requires_ros = pytest.mark.skipif(not ros_available(), reason="needs the built workspace: run ./scanner test")
