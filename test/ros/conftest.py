"""Fixtures for ROS process tests: loopback-only env, a unique domain per test, node starter.

Every test gets its own ``ROS_DOMAIN_ID`` (from ``ARM2DOF_TEST_DOMAINS``, default 70-99),
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``ROS_LOG_DIR``/``ROS_HOME`` in its tmp dir and
``AMENT_PREFIX_PATH`` (the user's, else ``sys.prefix``). ``probe`` is an in-process rclpy
node in its own context on that domain; ``nodes`` starts processes and ends them by PID.
"""

from __future__ import annotations

import itertools
import os
import sys
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rosproc import Nodes, Probe

REPO = Path(__file__).resolve().parents[2]


#: The highest domain ID with valid UDP ports (RTPS port = 7400 + 250 x domain + offset);
#: docs.ros.org/en/jazzy/Concepts/Intermediate/About-Domain-ID.html. Fast DDS refuses more
#: ("Calculated port number is too high").
MAX_DOMAIN_ID = 232


def _domains() -> list[int]:
    spec = os.environ.get("ARM2DOF_TEST_DOMAINS", "70-99")
    lo, _, hi = spec.partition("-")
    try:
        domains = list(range(int(lo), int(hi or lo) + 1))
    except ValueError:
        raise pytest.UsageError(f"ARM2DOF_TEST_DOMAINS={spec!r}: expected N or N-M") from None
    if not domains or domains[0] < 0 or domains[-1] > MAX_DOMAIN_ID:
        raise pytest.UsageError(
            f"ARM2DOF_TEST_DOMAINS={spec!r}: need a non-empty range within 0-{MAX_DOMAIN_ID}"
            " (Fast DDS refuses higher domain IDs and the ROS tests would die silently)"
        )
    return domains


_DOMAINS = _domains()
_NEXT = itertools.cycle(_DOMAINS[os.getpid() % len(_DOMAINS) :] + _DOMAINS)


@pytest.fixture
def ros_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Environment for ROS children (and, via monkeypatch, for this process)."""
    domain = str(next(_NEXT))
    values = {
        "ROS_DOMAIN_ID": domain,
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOG_DIR": str(tmp_path / "ros_log"),
        "ROS_HOME": str(tmp_path / "ros_home"),
        "AMENT_PREFIX_PATH": os.environ.get("AMENT_PREFIX_PATH") or sys.prefix,
        "PYTHONUNBUFFERED": "1",
        "RCUTILS_LOGGING_BUFFERED_STREAM": "0",
    }
    for k, v in values.items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return env


@pytest.fixture
def probe(ros_env: dict[str, str]) -> Iterator[Probe]:
    """An in-process node on the test's domain."""
    p = Probe(int(ros_env["ROS_DOMAIN_ID"]))
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def nodes(
    ros_env: dict[str, str], tmp_path: Path, request: pytest.FixtureRequest
) -> Iterator[Nodes]:
    """Node starter; every child is ended by PID at teardown (logs printed on failure)."""
    n = Nodes(tmp_path / "proc_logs", env=ros_env, cwd=REPO)
    try:
        yield n
    finally:
        n.stop_all()
        rep = getattr(request.node, "rep_call", None)
        if rep is not None and rep.failed:
            print(n.logs())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[Any]
) -> Generator[None, Any, None]:
    """Remember each phase's report on the item (so fixtures can see a failure)."""
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f"rep_{rep.when}", rep)
