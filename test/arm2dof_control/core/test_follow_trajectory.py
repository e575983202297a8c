"""The pure part of the FollowJointTrajectory server: codes, joints, outcomes, feedback."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from arm2dof_control.core import follow_trajectory as fjt
from arm2dof_control.core.laws import RefSample
from arm2dof_control.core.trajectory import (
    GOAL_MISSED,
    RUNNING,
    SETTLING,
    SUCCEEDED,
    Trajectory,
    TrajectoryConfig,
    TrajectoryMonitor,
)

ACTION = Path(__file__).resolve().parents[2] / "data" / "control_msgs" / "action"


def test_result_codes_are_the_action_definitions() -> None:
    text = (ACTION / "FollowJointTrajectory.action").read_text()
    result = text.split("---")[1]
    defined = {m[1]: int(m[2]) for m in re.finditer(r"int32 (\w+)\s*=\s*(-?\d+)", result)}
    assert defined == {
        name: getattr(fjt, name)
        for name in ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP",
                     "PATH_TOLERANCE_VIOLATED", "GOAL_TOLERANCE_VIOLATED")
    }  # fmt: skip


def test_joints_are_matched_by_name_in_any_order() -> None:
    joints = ("shoulder", "elbow")
    assert fjt.joints_error(["elbow", "shoulder"], joints) is None
    for names in (["shoulder"], ["shoulder", "wrist"], ["shoulder", "elbow", "wrist"]):
        got = fjt.joints_error(names, joints)
        assert got is not None and got.error_code == fjt.INVALID_JOINTS and not got.succeeded


def _monitor(cfg: TrajectoryConfig) -> TrajectoryMonitor:
    m = TrajectoryMonitor(cfg)
    start = RefSample((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    m.start(Trajectory(0.0, start, (1.0,), ((0.1, 0.0),)))
    return m


def test_the_outcome_follows_the_monitor() -> None:
    m = _monitor(TrajectoryConfig(path_tolerance=(0.01, 0.0), goal_time=0.5))
    m.update(0.5, (0.0, 0.0))
    assert m.state == RUNNING and fjt.outcome(m.state, m.path_violations) is None
    m.update(1.0, (0.05, 0.0))  # at the last point, outside the goal tolerance (0.02)
    assert m.state == SETTLING and fjt.outcome(m.state, m.path_violations) is None
    m.update(1.2, (0.001, 0.0))
    assert fjt.outcome(m.state, m.path_violations) == fjt.Outcome(
        True, fjt.SUCCESSFUL, "goal reached"
    )
    # A path tolerance broken on the way ends the goal at once (and later, whatever state).
    m = _monitor(TrajectoryConfig(path_tolerance=(0.01, 0.0)))
    m.update(0.5, (0.02, 0.0))
    assert m.state == RUNNING
    got = fjt.outcome(m.state, m.path_violations)
    assert got is not None and got.error_code == fjt.PATH_TOLERANCE_VIOLATED and not got.succeeded
    m.update(1.0, (0.0, 0.0))
    assert m.state == SUCCEEDED and fjt.outcome(m.state, m.path_violations) == got
    # The goal missed by goal_time.
    m = _monitor(TrajectoryConfig(goal_time=0.5))
    m.update(1.0, (0.1, 0.0))
    m.update(1.6, (0.1, 0.0))
    assert m.state == GOAL_MISSED
    assert fjt.outcome(m.state, 0).error_code == fjt.GOAL_TOLERANCE_VIOLATED  # type: ignore[union-attr]
    m.abort()
    assert fjt.outcome(m.state, 0).error_code == fjt.INVALID_GOAL  # type: ignore[union-attr]


def test_feedback_error_is_desired_minus_actual() -> None:
    pts = fjt.feedback_points((0.3, -0.2), (0.1, 0.0), (0.25, -0.1), (0.2, 0.5))
    assert pts.desired == ((0.3, -0.2), (0.1, 0.0))
    assert pts.actual == ((0.25, -0.1), (0.2, 0.5))
    assert pts.error[0] == pytest.approx((0.05, -0.1)) and pts.error[1] == pytest.approx(
        (-0.1, -0.5)
    )
    assert fjt.canceled().error_code == fjt.SUCCESSFUL and not fjt.canceled().succeeded
    assert fjt.refused("trajectory refused: x").error_code == fjt.INVALID_GOAL
