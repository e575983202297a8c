"""``~/joint_trajectory`` of a node that hosts the controller core: the one place that takes,
refuses or aborts a ``trajectory_msgs/JointTrajectory``, holds the measured position and
judges the tolerances.

Used by controller_node and by the drive node with ``control: internal``
(:class:`TrajectoryInput`; the node is its :class:`TrajectoryHost`). A trajectory is taken
only while the host says so (:meth:`TrajectoryHost.trajectory_refusal` is None): joint
names matched by name in any order; ``header.stamp`` 0 = now, else the ROS time of the
start (one in the past = now); the spline
(:func:`arm2dof_control.core.trajectory.replacing`) starts from the reference in force at
the last stepped sample, so the next step sees no jump, and replaces the rest of the old
one. It is checked as a whole before anything of it is tracked
(:func:`arm2dof_control.core.trajectory.check` with the host's limits and
``trajectory.torque_margin``); a refused one leaves the reference unchanged and logs one
line naming the point and the limit. An empty trajectory aborts: the reference holds the
latest measured position at rest (:meth:`TrajectoryInput.hold_measured`, which the hosts
also call where they restart the law). The tolerances (``trajectory.*``) are judged on
every step (:meth:`TrajectoryInput.update`, before the step is published: it gives the
step's trajectory columns of ``~/state``) and reported by :meth:`TrajectoryInput.values`;
``changed`` (the host's /diagnostics publish) is called at once on every acceptance,
refusal and abort and on a change of the tolerances, so a bag of /diagnostics holds each.

The subscription callback may run in another thread than the steps (the drive node steps
in its cycle thread, which goes on while a trajectory is checked). The reference is
replaced while no step runs (:meth:`TrajectoryHost.stepping`) and only if no step came
after the new trajectory's start: before its start the new trajectory is the old
reference (its prior), so whenever the next step comes it sees no jump. If a cycle
overtook the start while the trajectory was checked, a new try starts it later, by twice
the law time the check took (law time: right for a paced cycle and a lockstep one); at
most :data:`ATTEMPTS` tries, then it is refused. A host that steps in the callback's own
thread (controller_node) always takes the first try, starting now. The monitor's state
changes under a lock of its own.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from typing import Protocol

from rclpy.node import Node
from trajectory_msgs.msg import JointTrajectory

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core.controller import Controller, ControllerConfig, ControlStep
from arm2dof_control.core.laws import Pair
from arm2dof_control.core.reference import Hold, ReferenceSpecError
from arm2dof_control.core.trajectory import (
    Trajectory,
    TrajectoryConfig,
    TrajectoryMonitor,
    TrajectoryRefused,
    check,
    replacing,
)
from arm2dof_control.ros.messages import stamp_ns
from arm2dof_control.ros.parameters import short_reason

#: Depth of the trajectory subscription (reliable, volatile).
DEPTH = 10
#: Most tries to start a trajectory ahead of a cycle that runs on while it is checked.
ATTEMPTS = 4

Points = tuple[tuple[float, ...], tuple[Pair, ...], tuple[Pair, ...], tuple[Pair, ...]]


class TrajectoryHost(Protocol):
    """What a node hosting the controller core tells its :class:`TrajectoryInput`."""

    def trajectory_refusal(self) -> str | None:
        """Why a trajectory is not taken now (one line), or None."""

    def controller_core(self) -> Controller | None:
        """The controller core that tracks the trajectory (None: none running)."""

    def measured_position(self) -> Pair | None:
        """The latest measured joint position (None: none yet)."""

    def stamp_origin_ns(self) -> int | None:
        """The ROS time (ns) of law time 0 (None: not known yet)."""

    def core_config(self) -> ControllerConfig:
        """The controller core's configuration a trajectory is checked against."""

    def stepping(self) -> AbstractContextManager[object]:
        """Held while the controller core steps: entered, no step runs."""


def points_of(msg: JointTrajectory, joints: Sequence[str]) -> Points:
    """Times (s from the start), positions, velocities and accelerations of ``msg`` in
    ``joints`` order (velocities, accelerations: empty if not given); ReferenceSpecError
    naming what is malformed."""
    names = list(msg.joint_names)
    if len(names) != 2 or set(names) != set(joints):
        raise ReferenceSpecError(f"joint names {names}, expected {list(joints)}")
    idx = (names.index(joints[0]), names.index(joints[1]))
    times: list[float] = []
    rows: dict[str, list[Pair]] = {"positions": [], "velocities": [], "accelerations": []}
    for k, p in enumerate(msg.points):
        d = p.time_from_start
        # ns / 1e9: the double nearest to the time given (0.6 s is 0.6, as in a file)
        times.append((d.sec * 1_000_000_000 + d.nanosec) / 1e9)
        for name, out in rows.items():
            arr = getattr(p, name)
            if len(arr) == 0 and name != "positions":
                continue
            if len(arr) != 2:
                raise ReferenceSpecError(f"point {k}: {len(arr)} {name} for 2 joints")
            out.append((float(arr[idx[0]]), float(arr[idx[1]])))
    n = len(times)
    for name in ("velocities", "accelerations"):
        if rows[name] and len(rows[name]) != n:
            raise ReferenceSpecError(f"{name} given for {len(rows[name])} of {n} points")
    return (
        tuple(times),
        tuple(rows["positions"]),
        tuple(rows["velocities"]),
        tuple(rows["accelerations"]),
    )


class TrajectoryInput:
    """The ``topic`` subscription of ``node`` and the trajectory state of its controller
    core (module docstring); ``period`` (s) is the control period the check samples at,
    ``changed`` is called after each change of the reported state."""

    def __init__(
        self,
        node: Node,
        host: TrajectoryHost,
        topic: ifc.Topic,
        joints: Sequence[str],
        cfg: TrajectoryConfig,
        period: float,
        changed: Callable[[], None] = lambda: None,
    ) -> None:
        self._node = node
        self._host = host
        self._changed = changed
        self.joints = tuple(joints)
        self.period = period
        self.monitor = TrajectoryMonitor(cfg)
        self._lock = threading.Lock()
        self.sub = node.create_subscription(JointTrajectory, topic.private, self.on_message, DEPTH)

    def reconfigure(self, cfg: TrajectoryConfig) -> None:
        """New margin and tolerances (judged from the next step on)."""
        if cfg != self.monitor.cfg:
            self.monitor.cfg = cfg
            self._changed()

    def on_message(self, msg: JointTrajectory) -> None:
        """Accept a whole trajectory, abort (no points) or refuse it."""
        host = self._host
        why = host.trajectory_refusal()
        c = host.controller_core()
        if why is None and c is None:
            why = "no controller core running"
        if why is not None or c is None:
            return self.refuse(why or "")
        if not msg.points:
            return self.hold_measured("trajectory aborted (no points)")
        try:
            times, pos, vel, acc = points_of(msg, self.joints)
            st, origin = stamp_ns(msg), host.stamp_origin_ns()
            start = None if st == 0 or origin is None else (st - origin) * 1e-9
            lead, tries = 0.0, 0
            for _ in range(ATTEMPTS):
                tries += 1
                ref, t_last = c.reference, c.t_last
                tr = replacing(ref, t_last, start, times, pos, vel, acc, lead)
                self._check(tr)
                with host.stepping():
                    now = c.t_last
                    if c.reference is ref and (now is None or now <= tr.t0):
                        with self._lock:
                            c.set_reference(tr)
                            self.monitor.start(tr)
                        break
                # Overtaken: start later, by twice the law time this check took (and at
                # least twice the last lead), so a slower next check is covered too.
                elapsed = (now or 0.0) - (t_last or 0.0)
                lead = 2.0 * max(lead, elapsed) + self.period
            else:
                return self.refuse(
                    f"the control cycle passed its start while it was checked ({ATTEMPTS} tries)"
                )
        except (ReferenceSpecError, TrajectoryRefused) as exc:
            return self.refuse(str(exc))
        self._node.get_logger().info(
            f"trajectory accepted: {len(tr.times)} points from t = {tr.t0:.6f} s to "
            f"{tr.t_end:.6f} s (law time), goal {list(tr.goal)}"
            + (f" (try {tries}: the cycle ran on during the check)" if tries > 1 else "")
        )
        self._changed()
        return None

    def _check(self, tr: Trajectory) -> None:
        """TrajectoryRefused if ``tr`` breaks a limit of the host's controller core."""
        core = self._host.core_config()
        check(
            tr,
            core.law.model,
            core.position_limit,
            core.velocity_limit,
            core.torque_limits,
            self.monitor.cfg.torque_margin,
            self.period,
        )

    def refuse(self, why: str) -> None:
        """Count and log one refusal (one line)."""
        line = why if why.startswith("trajectory refused") else f"trajectory refused: {why}"
        line = short_reason(line)
        with self._lock:
            self.monitor.refuse(line)
        self._node.get_logger().error(line)
        self._changed()

    def hold_measured(self, why: str) -> None:
        """Hold the latest measured position at rest (the reference's position if no sample
        came yet); a trajectory in force is aborted. Nothing without a controller core."""
        c = self._host.controller_core()
        if c is None:
            return
        q = self._host.measured_position()
        if q is None:
            q = c.reference.sample(c.t_last or 0.0).q
        try:
            hold = Hold(q)
        except ReferenceSpecError as exc:  # |q| beyond the reference's own bound
            self._node.get_logger().error(f"{why}: cannot hold {list(q)}: {exc}")
            return
        with self._host.stepping(), self._lock:
            c.set_reference(hold)
            aborted = self.monitor.traj is not None
            if aborted:
                self.monitor.abort()
        self._node.get_logger().info(f"{why}: holding the measured position {list(q)} at rest")
        if aborted:
            self._changed()

    def end(self) -> None:
        """The trajectory in force (if any) ends aborted: the host set another reference."""
        with self._lock:
            aborted = self.monitor.traj is not None
            if aborted:
                self.monitor.abort()
        if aborted:
            self._changed()

    def update(self, step: ControlStep) -> tuple[float, float]:
        """Judge the tolerances on ``step`` (nothing while no trajectory is in force); the
        trajectory columns of its ``~/state`` row (:meth:`TrajectoryMonitor.columns`)."""
        with self._lock:
            m = self.monitor
            if m.traj is not None:
                m.update(step.t, step.law.e)
            return m.columns()

    def values(self) -> dict[str, str]:
        """The trajectory's key/value pairs for /diagnostics."""
        with self._lock:
            return self.monitor.values()
