"""control_msgs/action/FollowJointTrajectory on the controller, end to end over DDS.

control_msgs is not in the PyPI stack: where it is not importable, it is built for the test
session from test/data/control_msgs (interface files written from the action's documented
fields) with the venv's rosidl generators and gcc (test/helpers/control_msgs_build.py,
about 30 s); the test is skipped, saying why, where those tools are absent.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from typing import Any

import pytest
from rosproc import Nodes, Probe
from test_lockstep import CONFIG, SCENARIO, Streams
from test_trajectory import POINTS, TIMES, lines, message

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core import follow_trajectory as fjt

pytestmark = pytest.mark.ros

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "helpers"))
import control_msgs_build  # noqa: E402


@pytest.fixture(scope="module")
def control_msgs_prefix(tmp_path_factory: pytest.TempPathFactory) -> Path | None:
    """None where control_msgs is installed, else the prefix it was built into."""
    try:
        importlib.import_module("control_msgs.action")
        return None
    except ImportError:
        pass
    try:
        control_msgs_build.check_tools()
    except control_msgs_build.Unavailable as exc:
        pytest.skip(f"control_msgs is not importable and cannot be built here: {exc}")
    return control_msgs_build.build(tmp_path_factory.mktemp("control_msgs"))


@pytest.fixture
def action(
    control_msgs_prefix: Path | None, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> Any:
    """The action class, importable here and in the nodes started after this fixture."""
    p = control_msgs_prefix
    if p is not None:
        for key, value in (
            ("PYTHONPATH", p / "python"),
            ("AMENT_PREFIX_PATH", p),
            ("LD_LIBRARY_PATH", p / "lib"),
        ):
            ros_env[key] = os.pathsep.join(filter(None, [str(value), ros_env.get(key)]))
        monkeypatch.setenv("AMENT_PREFIX_PATH", ros_env["AMENT_PREFIX_PATH"])
        monkeypatch.syspath_prepend(str(p / "python"))
        control_msgs_build.preload(p)
    from control_msgs.action import FollowJointTrajectory

    return FollowJointTrajectory


def _wait(probe: Probe, future: Any, timeout: float) -> Any:
    assert probe.spin_until(future.done, timeout), "no answer"
    return future.result()


def test_a_goal_is_tracked_refused_or_canceled_as_the_action_defines(
    action: Any, nodes: Nodes, probe: Probe
) -> None:
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    Streams(probe)  # the second /joint_states reader the sim waits for
    ctrl = nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / "smc.yaml"),
        "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true", "-p", "reference.type:=hold",
    )  # fmt: skip
    Streams.wait_controller(probe, ctrl.output)
    client = ActionClient(probe.node, action, ifc.FOLLOW_JOINT_TRAJECTORY.path)
    assert probe.spin_until(client.server_is_ready, 30.0), ctrl.output()

    def send(traj: Any, feedback: list[Any] | None = None) -> Any:
        goal = action.Goal(trajectory=traj)
        cb = feedback.append if feedback is not None else None
        handle = _wait(probe, client.send_goal_async(goal, feedback_callback=cb), 20.0)
        assert handle.accepted, ctrl.output()
        return handle

    # Refused by the acceptance check (torque): aborted at once, INVALID_GOAL, its line.
    res = _wait(probe, send(message((0.05,), ((1.0, 1.0),))).get_result_async(), 20.0)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == fjt.INVALID_GOAL == action.Result.INVALID_GOAL
    assert "torque limit" in res.result.error_string, res.result.error_string
    # Wrong joints: rejected by the goal callback.
    bad = message(TIMES, POINTS)
    bad.joint_names = ["shoulder", "wrist"]
    handle = _wait(probe, client.send_goal_async(action.Goal(trajectory=bad)), 20.0)
    assert not handle.accepted
    # Accepted before the run, tracked in lockstep: feedback on the way, SUCCESSFUL.
    feedback: list[Any] = []
    handle = send(message(TIMES, POINTS, swap=True), feedback)
    result = handle.get_result_async()
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", f"duration:={TIMES[-1] + 1.0}",
        "-p", "start_subscribers:=2",
    )  # fmt: skip
    res = _wait(probe, result, 300.0)
    assert res.status == GoalStatus.STATUS_SUCCEEDED, (res.result.error_string, ctrl.output())
    assert res.result.error_code == fjt.SUCCESSFUL == action.Result.SUCCESSFUL
    assert probe.spin_until(lambda: sim.poll() is not None, 120.0) and sim.poll() == 0
    assert feedback, "no feedback"
    for fb in (f.feedback for f in feedback):
        assert list(fb.joint_names) == list(ifc.DEFAULT_JOINTS)
        for k in range(2):
            err = fb.desired.positions[k] - fb.actual.positions[k]
            assert fb.error.positions[k] == err
    # Canceled: the trajectory aborts, the measured position is held.
    handle = send(message((5.0,), ((0.0, 0.0),)))
    _wait(probe, handle.cancel_goal_async(), 20.0)
    res = _wait(probe, handle.get_result_async(), 20.0)
    assert res.status == GoalStatus.STATUS_CANCELED, res.result.error_string
    assert res.result.error_string == fjt.canceled().error_string
    assert probe.spin_until(lambda: lines(ctrl, "trajectory goal canceled: holding"), 10.0)


def test_a_broken_path_tolerance_aborts_the_goal_and_holds(
    action: Any, nodes: Nodes, probe: Probe
) -> None:
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient

    s = Streams(probe)
    ctrl = nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / "smc.yaml"),
        "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true", "-p", "reference.type:=hold",
        "-p", "trajectory.path_tolerance:=[1.0e-6, 0.0]",
    )  # fmt: skip
    Streams.wait_controller(probe, ctrl.output)
    client = ActionClient(probe.node, action, ifc.FOLLOW_JOINT_TRAJECTORY.path)
    assert probe.spin_until(client.server_is_ready, 30.0), ctrl.output()
    goal = action.Goal(trajectory=message((2.0, 4.0), ((0.5, 0.3), (0.0, -0.3))))
    handle = _wait(probe, client.send_goal_async(goal), 20.0)
    assert handle.accepted
    result = handle.get_result_async()
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", "duration:=3.0",
        "-p", "start_subscribers:=2",
    )  # fmt: skip
    res = _wait(probe, result, 300.0)
    assert res.status == GoalStatus.STATUS_ABORTED, res.result.error_string
    assert res.result.error_code == fjt.PATH_TOLERANCE_VIOLATED
    assert probe.spin_until(lambda: sim.poll() is not None, 120.0) and sim.poll() == 0
    held = lines(ctrl, "path tolerance broken: holding the measured position")
    assert held, ctrl.output()
    # From the hold on, the reference stands still at rest, well before the last point.
    vel = [tuple(m.velocity) for m in s.ref]
    k = max(i for i, v in enumerate(vel) if v != (0.0, 0.0)) + 1
    assert k < len(s.ref) and stamp_s(s.ref[k]) < 2.0
    assert all(tuple(m.position) == tuple(s.ref[k].position) for m in s.ref[k:])


def stamp_s(msg: Any) -> float:
    st = msg.header.stamp
    return float(st.sec + st.nanosec * 1e-9)
