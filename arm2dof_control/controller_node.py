"""ROS 2 node ``arm2dof_controller``: a thin rclpy shell around :class:`Controller`.

Subscribes ``/joint_states``; publishes ``/effort_controller/commands``, ``~/command``,
``~/current_commands``, ``~/reference``, ``~/state`` and ``/diagnostics`` (names and types:
:mod:`arm2dof_control.interface`; topic and parameter tables: docs/ros_interface.md).
Parameters are declared from :func:`arm2dof_control.params.controller_params` by
:class:`arm2dof_control.rosnode.ParamBinding`: the on-set callback validates the whole new
set, the post-set callback reconfigures the core (bumplessly, at the next step).

Law time is ``t = (stamp_ns - origin_ns) * 1e-9`` with ``origin_ns`` the stamp of the first
accepted sample, exactly as in the offline engine (docs/architecture.md, "Time base").
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm2dof_control import interface as ifc
from arm2dof_control import params, rosnode
from arm2dof_control.controller import Controller, ControlStep, InputRejected
from arm2dof_control.rosnode import PUB_QOS, SUB_QOS

#: Reasons a joint-state sample is rejected (diagnostics keys ``rejected_<reason>``).
REJECT_REASONS: tuple[str, ...] = ("names", "size", "nonfinite", "stamp")


@dataclass(slots=True)
class Sample:
    """One accepted joint-state sample, in ``joints`` order."""

    stamp_ns: int
    q: tuple[float, float]
    qd: tuple[float, float]
    rx_ns: int


class ControllerNode(Node):
    """The ``arm2dof_controller`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ifc.CONTROLLER_NODE, **kwargs)
        self._binding = rosnode.ParamBinding(
            self, params.controller_params(), params.controller_config, self._reconfigure
        )
        cfg: params.ControllerNodeConfig = self._binding.config
        self.cfg = cfg
        self.controller = Controller(cfg.core)
        self.joints = cfg.joints
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.steps = 0
        self.skipped = 0
        self.overruns = 0
        self.stale_events = 0
        self.saturation = [0, 0]
        self.stale = False
        self._origin_ns: int | None = None
        self._last_stamp_ns: int | None = None
        self._latest: Sample | None = None
        self._fresh = False
        self._steps_window = 0
        self._window_start = time.monotonic()
        self._switches_seen = 0

        pub = self.create_publisher
        self.pub_effort = pub(Float64MultiArray, ifc.EFFORT_COMMANDS.name, PUB_QOS)
        self.pub_command = pub(JointState, ifc.COMMAND.private, PUB_QOS)
        self.pub_current = pub(Float64MultiArray, ifc.CURRENT_COMMANDS.private, PUB_QOS)
        self.pub_reference = pub(JointState, ifc.REFERENCE.private, PUB_QOS)
        self.pub_state = pub(Float64MultiArray, ifc.STATE.private, PUB_QOS)
        self.sub = self.create_subscription(
            JointState, ifc.JOINT_STATES.name, self._on_joint_state, SUB_QOS
        )

        # Per-step work, preallocated once: the node clock, the joint names, and one message
        # per output whose double arrays are overwritten in place before each publish
        # (rclpy serialises synchronously in publish(), so reuse cannot alter a sent message).
        self._node_clock = self.get_clock()
        self._names = list(self.joints)
        self._msg_cmd = JointState(name=list(self.joints), effort=[0.0, 0.0])
        self._msg_eff = Float64MultiArray(data=[0.0, 0.0])
        self._msg_cur = Float64MultiArray(data=[0.0, 0.0])
        self._msg_ref = JointState(
            name=list(self.joints), position=[0.0, 0.0], velocity=[0.0, 0.0]
        )
        self._msg_state = rosnode.labelled_array(ifc.STATE_LABELS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg.rate_hz > 0.0:
            self._period = 1.0 / cfg.rate_hz
            self.timer = self.create_timer(self._period, self._on_timer, clock=steady)
        else:
            self._period = 0.0
            watch = min(0.01, cfg.input_timeout / 4.0)
            self.timer = self.create_timer(watch, self._check_stale)
        self.diagnostics = rosnode.Diagnostics(self, "control loop", "arm2dof", self._diagnose)
        mode = f"{cfg.rate_hz:g} Hz timer" if cfg.rate_hz > 0 else "every new sample"
        self.get_logger().info(
            f"law {self.controller.law_name}, stepping on {mode}, joints {list(self.joints)}"
        )

    # ---------------------------------------------------------------- parameters
    def _reconfigure(self, cfg: params.ControllerNodeConfig, names: list[str]) -> None:
        old = self.cfg
        self.cfg = cfg
        if cfg.core != old.core:
            self.controller.reconfigure(cfg.core)
            law = old.core.law.law
            if cfg.core.law.law != law:
                law = f"{law} -> {cfg.core.law.law}"
            self.get_logger().info(
                f"reconfigure requested ({', '.join(names)}), law {law}: applied bumplessly "
                "at the next step"
            )

    # ---------------------------------------------------------------- input
    def _now_ns(self) -> int:
        return int(self._node_clock.now().nanoseconds)

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        self.get_logger().warning(
            f"rejected joint state ({reason}): {detail}", throttle_duration_sec=1.0
        )

    def _parse(self, msg: JointState) -> Sample | None:
        pos, vel = msg.position, msg.velocity
        if msg.name != self._names or len(pos) != 2 or len(vel) != 2:
            return self._parse_slow(msg)  # another name order, or a sample to reject
        # The usual case: exactly our joints, in our order.
        q = (float(pos[0]), float(pos[1]))
        qd = (float(vel[0]), float(vel[1]))
        isfinite = math.isfinite
        if not (isfinite(q[0]) and isfinite(q[1]) and isfinite(qd[0]) and isfinite(qd[1])):
            self._reject("nonfinite", f"position {list(q)}, velocity {list(qd)}")
            return None
        stamp = msg.header.stamp
        st = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        last = self._last_stamp_ns
        if last is not None and st <= last:
            self._reject("stamp", f"stamp {st} ns is not after {last} ns")
            return None
        return Sample(st, q, qd, int(self._node_clock.now().nanoseconds))

    def _parse_slow(self, msg: JointState) -> Sample | None:
        """:meth:`_parse` for any name order (and every rejection of names or sizes)."""
        names = list(msg.name)
        n = len(names)
        if len(set(names)) != n or any(j not in names for j in self.joints):
            self._reject("names", f"expected joints {list(self.joints)}, got {names}")
            return None
        if len(msg.position) != n or len(msg.velocity) != n:
            self._reject(
                "size",
                f"{n} names but {len(msg.position)} positions, {len(msg.velocity)} velocities",
            )
            return None
        i0, i1 = names.index(self.joints[0]), names.index(self.joints[1])
        q = (float(msg.position[i0]), float(msg.position[i1]))
        qd = (float(msg.velocity[i0]), float(msg.velocity[i1]))
        if not all(math.isfinite(x) for x in (*q, *qd)):
            self._reject("nonfinite", f"position {list(q)}, velocity {list(qd)}")
            return None
        st = rosnode.stamp_ns(msg)
        if self._last_stamp_ns is not None and st <= self._last_stamp_ns:
            self._reject("stamp", f"stamp {st} ns is not after {self._last_stamp_ns} ns")
            return None
        return Sample(st, q, qd, self._now_ns())

    def _on_joint_state(self, msg: JointState) -> None:
        sample = self._parse(msg)
        if sample is None:
            return
        self._last_stamp_ns = sample.stamp_ns
        if self._fresh:
            self.skipped += 1
        self._latest = sample
        self._fresh = True
        if self._period == 0.0:
            self._run()

    # ---------------------------------------------------------------- control
    def _on_timer(self) -> None:
        t0 = time.perf_counter()
        if not self._check_stale() and self._fresh:
            self._run()
        if time.perf_counter() - t0 > self._period:
            self.overruns += 1

    def _check_stale(self) -> bool:
        """Publish the safe torque if the input is stale; return True while stale."""
        last = self._latest
        if last is None:
            return False  # nothing to answer yet: publish nothing until the first sample
        age = (self._now_ns() - last.rx_ns) * 1e-9
        if age <= self.cfg.input_timeout:
            return False
        if not self.stale:
            self.stale = True
            self.stale_events += 1
            self.get_logger().warning(
                f"no valid joint state for {age:.3f} s > input_timeout "
                f"{self.cfg.input_timeout:g} s: sending {self.cfg.on_timeout} torque"
            )
        self._publish_safe(last)
        return True

    def _publish_safe(self, last: Sample) -> None:
        tau = self.controller.safe_torque(self.cfg.on_timeout, last.q)
        cur = [d.current_for(x) for d, x in zip(self.cfg.core.drives, tau, strict=True)]
        self._publish_commands(self._now_ns(), tau, cur)

    def _publish_commands(self, st_ns: int, tau: Sequence[float], cur: Sequence[float]) -> None:
        cmd, eff, cur_msg = self._msg_cmd, self._msg_eff, self._msg_cur
        t0, t1 = tau
        a = cmd.effort
        a[0], a[1] = t0, t1
        stamp = cmd.header.stamp
        stamp.sec, stamp.nanosec = divmod(st_ns, 1_000_000_000)
        a = eff.data
        a[0], a[1] = t0, t1
        a = cur_msg.data
        a[0], a[1] = cur
        self.pub_command.publish(cmd)
        self.pub_effort.publish(eff)
        self.pub_current.publish(cur_msg)

    def _run(self) -> None:
        sample = self._latest
        assert sample is not None
        self._fresh = False
        if self.stale:
            self.stale = False
            self.controller.reset()  # the law's integral must not integrate over the gap
            self.get_logger().info("joint states are back: control resumed")
        if self._origin_ns is None:
            self._origin_ns = sample.stamp_ns
        t = (sample.stamp_ns - self._origin_ns) * 1e-9
        try:
            step = self.controller.step(t, sample.q, sample.qd)
        except InputRejected as exc:
            self._reject("stamp", str(exc))
            return
        self._publish_step(sample, step)

    def _publish_step(self, sample: Sample, step: ControlStep) -> None:
        self.steps += 1
        self._steps_window += 1
        sat = step.saturated
        if sat[0]:
            self.saturation[0] += 1
        if sat[1]:
            self.saturation[1] += 1
        st_ns = sample.stamp_ns
        self._publish_commands(st_ns, step.tau, step.current)
        ref, r = self._msg_ref, step.ref
        a = ref.position
        a[0], a[1] = r.q
        a = ref.velocity
        a[0], a[1] = r.qd
        stamp = ref.header.stamp
        stamp.sec, stamp.nanosec = divmod(st_ns, 1_000_000_000)
        self.pub_reference.publish(ref)
        state = self._msg_state
        state.data = step.state_vector()
        self.pub_state.publish(state)
        if step.switch_count != self._switches_seen:
            self._switches_seen = step.switch_count
            self.get_logger().info(
                f"switched to law {self.cfg.core.law.law} (id {step.law_id}) at t = {step.t:.6f} s"
                f" (switch {step.switch_count})"
            )

    # ---------------------------------------------------------------- diagnostics
    def diagnostic_values(self) -> dict[str, str]:
        """The key/value pairs published on /diagnostics."""
        now = time.monotonic()
        dt = max(now - self._window_start, 1e-9)
        rate = self._steps_window / dt
        self._window_start, self._steps_window = now, 0
        vals = {
            "law": self.controller.law_name,
            "law_requested": self.cfg.core.law.law,
            "loop_rate_hz": f"{rate:.1f}",
            "rate_hz": f"{self.cfg.rate_hz:g}",
            "steps": str(self.steps),
            "overruns": str(self.overruns),
            "skipped_samples": str(self.skipped),
            "rejected": str(sum(self.rejected.values())),
            **{f"rejected_{k}": str(v) for k, v in self.rejected.items()},
            "stale": str(self.stale).lower(),
            "stale_events": str(self.stale_events),
            "saturation_joint1": str(self.saturation[0]),
            "saturation_joint2": str(self.saturation[1]),
            "switch_count": str(self.controller.switch_count),
        }
        return vals

    def _diagnose(self) -> tuple[bytes, str, Mapping[str, str]]:
        """Level, message and values of the /diagnostics status."""
        vals = self.diagnostic_values()
        if self.stale:
            return rosnode.ERROR, "input stale: safe torque", vals
        if sum(self.rejected.values()) or self.overruns:
            return rosnode.WARN, "running; inputs rejected or overruns", vals
        if self._latest is None:
            return rosnode.WARN, f"waiting for {ifc.JOINT_STATES.path}", vals
        return rosnode.OK, "running", vals


def _spin(node: ControllerNode, stop: rosnode.StopFlag) -> int:
    rosnode.spin(node, node.cfg.executor)
    return 0


def main(args: list[str] | None = None) -> int:
    """Entry point of ``controller_node`` (accepts ``--ros-args``)."""
    return rosnode.run_node(ifc.CONTROLLER_NODE, args, ControllerNode, _spin)


if __name__ == "__main__":
    sys.exit(main())
