"""Session-wide test environment: ROS stays on loopback and writes nothing to ~/.ros.

Applies to every test and every process a test starts (children inherit os.environ).
The per-test ROS_DOMAIN_ID lives in test/ros/conftest.py.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

_TMP = Path(tempfile.mkdtemp(prefix="arm2dof-test-ros-"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("ROS_DOMAIN_ID", "69")
os.environ["ROS_LOG_DIR"] = str(_TMP / "log")
os.environ["ROS_HOME"] = str(_TMP / "home")


@pytest.fixture(scope="session", autouse=True)
def _ros_tmp_dir() -> Iterator[Path]:
    """The session's ROS_LOG_DIR/ROS_HOME parent (removed at the end)."""
    yield _TMP
    import shutil

    shutil.rmtree(_TMP, ignore_errors=True)
