"""`arm2dof param` sets, gets and rejects parameters of a running controller over DDS."""

from __future__ import annotations

import subprocess
import sys

from rosproc import Nodes

from arm2dof_control import interface
from arm2dof_control.processes import wait_until

NODE = f"/{interface.CONTROLLER_NODE}"


def param(env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "arm2dof_control.cli", "param", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_set_get_and_reject(nodes: Nodes, ros_env: dict[str, str]) -> None:
    ctrl = nodes.controller()
    assert wait_until(
        lambda: param(ros_env, "--timeout", "1", "list", NODE).returncode == 0,
        timeout=30,
    )
    ok = param(ros_env, "set", NODE, "controller", "hnismc")
    assert ok.returncode == 0 and "successful" in ok.stdout, ok.stderr
    both = param(
        ros_env,
        "set",
        NODE,
        "smc.lambda",
        "[60.0, 61.0]",
        "smc.gamma",
        "[8.0, 8.0]",
    )
    assert both.returncode == 0, both.stderr
    got = param(ros_env, "get", NODE, "controller", "smc.lambda")
    assert "controller: 'hnismc'" in got.stdout and "[60.0, 61.0]" in got.stdout
    bad = param(ros_env, "set", NODE, "controller", "pid")
    assert bad.returncode == 1 and "failed" in bad.stderr
    # Atomic: one bad value rejects the whole set and changes nothing.
    mixed = param(ros_env, "set", NODE, "controller", "smc", "smc.lambda", "[-1.0, 1.0]")
    assert mixed.returncode == 1
    after = param(ros_env, "get", NODE, "controller", "smc.lambda")
    assert "controller: 'hnismc'" in after.stdout and "[60.0, 61.0]" in after.stdout
    assert ctrl.poll() is None


def test_missing_node_is_a_clear_error(ros_env: dict[str, str]) -> None:
    res = param(ros_env, "--timeout", "0.5", "get", "/nobody", "x")
    assert res.returncode == 1 and "not found" in res.stderr
