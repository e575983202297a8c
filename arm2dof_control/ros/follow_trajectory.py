"""``control_msgs/action/FollowJointTrajectory`` on the controller's trajectory reference,
where control_msgs is importable (a full ROS install; the PyPI stack has none).

:func:`action_type` is the action class, or None without control_msgs.
:class:`FollowTrajectoryServer` serves ``~/follow_joint_trajectory``
(:data:`arm2dof_control.ros_interface.FOLLOW_JOINT_TRAJECTORY`). A goal is rejected while
the node is not active, and for joint names other than the node's or no points; an accepted
goal's trajectory goes through ``take`` (the ``~/joint_trajectory`` path: the same checks,
the same spline) and is aborted at once with the refusal's line if refused
(:mod:`arm2dof_control.core.follow_trajectory` has the codes and outcomes). While it runs,
a steady timer every ``period`` s sends feedback (desired = the latest reference, actual =
the latest measured sample, error = their difference) and ends the goal when the monitor
has judged it, when a newer trajectory replaced it, or on a cancel; a cancel and a broken
path tolerance abort the trajectory (``hold``: the reference holds the measured
position). The execute callback awaits a future that the timer completes, so no executor
thread is blocked.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core import follow_trajectory as fjt
from arm2dof_control.core.trajectory import RUNNING, TrajectoryMonitor

#: How often feedback goes out and the goal's end is checked (s, steady clock).
FEEDBACK_PERIOD = 0.05


def action_type() -> Any | None:
    """``control_msgs.action.FollowJointTrajectory``, or None where it is not importable."""
    try:
        from control_msgs.action import FollowJointTrajectory
    except ImportError:
        return None
    return FollowJointTrajectory


@dataclass
class _Goal:
    handle: Any
    number: int  # the monitor's accepted count for this goal's trajectory
    violations: int  # the monitor's path violations when it started
    done: Future


class FollowTrajectoryServer:
    """The action server (module docstring). ``take(trajectory_msg)`` is the topic's
    acceptance path; ``active()`` whether the node commands; ``sample()`` the latest
    ``(ref_q, ref_qd, q, qd)`` or None; ``hold(why)`` aborts the trajectory in force."""

    def __init__(
        self,
        node: Node,
        action: Any,
        joints: tuple[str, str],
        monitor: Callable[[], TrajectoryMonitor],
        take: Callable[[Any], None],
        active: Callable[[], bool],
        sample: Callable[[], tuple[Any, Any, Any, Any] | None],
        hold: Callable[[str], None],
        period: float = FEEDBACK_PERIOD,
    ) -> None:
        self._node, self._action, self._joints = node, action, joints
        self._monitor, self._take, self._active = monitor, take, active
        self._sample, self._hold = sample, hold
        self._goal: _Goal | None = None
        self.server = ActionServer(
            node,
            action,
            ifc.FOLLOW_JOINT_TRAJECTORY.private,
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=self._on_cancel,
        )
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(period, self._tick, clock=steady)

    def destroy(self) -> None:
        """Destroy the server and its timer."""
        self._node.destroy_timer(self.timer)
        self.server.destroy()

    # ---------------------------------------------------------------- callbacks
    def _on_goal(self, goal: Any) -> GoalResponse:
        names = list(goal.trajectory.joint_names)
        bad = fjt.joints_error(names, self._joints)
        log = self._node.get_logger()
        if not self._active():
            log.error("trajectory goal rejected: the node is not active")
            return GoalResponse.REJECT
        if bad is not None or not goal.trajectory.points:
            why = bad.error_string if bad is not None else "no points"
            log.error(f"trajectory goal rejected: {why}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_cancel(self, handle: Any) -> CancelResponse:
        return CancelResponse.ACCEPT

    async def _execute(self, handle: Any) -> Any:
        m = self._monitor()
        before = m.accepted
        self._take(handle.request.trajectory)
        m = self._monitor()
        if m.accepted == before:
            return self._end(handle, fjt.refused(m.last_refusal or "trajectory refused"))
        if self._goal is not None:  # the older goal's trajectory is replaced now
            self._finish(self._goal, fjt.replaced())
        done = Future()
        self._goal = _Goal(handle, m.accepted, m.path_violations, done)
        outcome: fjt.Outcome = await done
        return self._end(handle, outcome)

    # ---------------------------------------------------------------- the running goal
    def _tick(self) -> None:
        g = self._goal
        if g is None:
            return
        m = self._monitor()
        if g.handle.is_cancel_requested:
            self._hold("trajectory goal canceled")
            return self._finish(g, fjt.canceled())
        if m.accepted != g.number:
            return self._finish(g, fjt.replaced())
        end = fjt.outcome(m.state, m.path_violations - g.violations)
        if end is not None:
            if end.error_code == fjt.PATH_TOLERANCE_VIOLATED and m.state == RUNNING:
                self._hold("trajectory goal aborted: path tolerance broken")
            return self._finish(g, end)
        self._feedback(g)
        return None

    def _finish(self, g: _Goal, outcome: fjt.Outcome) -> None:
        if self._goal is g:
            self._goal = None
        if not g.done.done():
            g.done.set_result(outcome)

    def _feedback(self, g: _Goal) -> None:
        got = self._sample()
        if got is None:
            return
        pts = fjt.feedback_points(*got)
        fb = self._action.Feedback()
        fb.header.stamp = self._node.get_clock().now().to_msg()
        fb.joint_names = list(self._joints)
        for point, (pos, vel) in zip(
            (fb.desired, fb.actual, fb.error), (pts.desired, pts.actual, pts.error), strict=True
        ):
            point.positions, point.velocities = list(pos), list(vel)
        g.handle.publish_feedback(fb)

    def _end(self, handle: Any, outcome: fjt.Outcome) -> Any:
        result = self._action.Result()
        result.error_code = outcome.error_code
        result.error_string = outcome.error_string
        if handle.is_cancel_requested and outcome == fjt.canceled():
            handle.canceled()
        elif outcome.succeeded:
            handle.succeed()
        else:
            handle.abort()
        level = (
            self._node.get_logger().info if outcome.succeeded else self._node.get_logger().warning
        )
        level(f"trajectory goal ended ({outcome.error_code}): {outcome.error_string}")
        return result
