"""The pure part of the ``control_msgs/action/FollowJointTrajectory`` server: result codes,
the check of a goal's joints, the goal's outcome from the trajectory monitor, and the
feedback's three points (no ROS, no control_msgs).

The action shell (:mod:`arm2dof_control.ros.follow_trajectory`) hands a goal's trajectory to
the same acceptance path as ``~/joint_trajectory``; a refused one ends the goal at once
(aborted, :data:`INVALID_GOAL` or :data:`INVALID_JOINTS` and the refusal's line). Once
accepted, the goal ends when the :class:`~arm2dof_control.core.trajectory.TrajectoryMonitor`
has judged it (:func:`outcome`); the tolerances are the node's ``trajectory.*`` parameters
(the goal's own tolerance fields are not applied). A path tolerance broken on the way ends
the goal (as the action defines) and the reference holds the measured position; on the
topic the same tolerance is only reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from arm2dof_control.core.trajectory import ABORTED, GOAL_MISSED, SUCCEEDED

# ``error_code`` of the result, as the action definition numbers them.
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5


class Outcome(NamedTuple):
    """How a goal ends: ``succeeded`` (else aborted), ``error_code`` and ``error_string``."""

    succeeded: bool
    error_code: int
    error_string: str


def joints_error(names: Sequence[str], joints: Sequence[str]) -> Outcome | None:
    """:data:`INVALID_JOINTS` unless ``names`` are exactly ``joints`` in some order."""
    if len(names) == len(joints) and set(names) == set(joints):
        return None
    return Outcome(False, INVALID_JOINTS, f"joint names {list(names)}, expected {list(joints)}")


def refused(why: str) -> Outcome:
    """A goal whose trajectory was refused (``why``: the refusal's one line)."""
    return Outcome(False, INVALID_GOAL, why)


def replaced() -> Outcome:
    """A goal whose trajectory a newer one (goal or topic) replaced."""
    return Outcome(False, INVALID_GOAL, "replaced by a newer trajectory")


def canceled() -> Outcome:
    """A canceled goal: its trajectory aborted, the measured position held."""
    return Outcome(False, SUCCESSFUL, "canceled: holding the measured position")


def outcome(state: str, path_violations: int) -> Outcome | None:
    """The end of a goal from the monitor's ``state`` and the path-tolerance violations
    counted since its trajectory started (None: not decided yet). A broken path tolerance
    ends it first, as the action defines (:data:`PATH_TOLERANCE_VIOLATED`; the server then
    holds the measured position if the trajectory was still running)."""
    if path_violations:
        return Outcome(
            False,
            PATH_TOLERANCE_VIOLATED,
            f"path tolerance broken ({path_violations} steps): holding the measured position",
        )
    if state == SUCCEEDED:
        return Outcome(True, SUCCESSFUL, "goal reached")
    if state == GOAL_MISSED:
        return Outcome(False, GOAL_TOLERANCE_VIOLATED, "goal not reached within goal_time")
    if state == ABORTED:
        return Outcome(False, INVALID_GOAL, "aborted: holding the measured position")
    return None


class FeedbackPoints(NamedTuple):
    """``desired``, ``actual`` and ``error`` of the feedback: (positions, velocities)."""

    desired: tuple[tuple[float, float], tuple[float, float]]
    actual: tuple[tuple[float, float], tuple[float, float]]
    error: tuple[tuple[float, float], tuple[float, float]]


def feedback_points(
    ref_q: Sequence[float], ref_qd: Sequence[float], q: Sequence[float], qd: Sequence[float]
) -> FeedbackPoints:
    """The feedback's points from the latest reference and measured sample (error =
    desired - actual, as joint_trajectory_controller reports it)."""
    d = ((ref_q[0], ref_q[1]), (ref_qd[0], ref_qd[1]))
    a = ((q[0], q[1]), (qd[0], qd[1]))
    e = tuple((x[0] - y[0], x[1] - y[1]) for x, y in zip(d, a, strict=True))
    return FeedbackPoints(d, a, (e[0], e[1]))
