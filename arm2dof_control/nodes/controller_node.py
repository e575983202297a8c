"""ROS 2 lifecycle node ``arm2dof_controller``: a thin rclpy shell around :class:`Controller`.

Subscribes ``/joint_states`` and ``~/joint_trajectory``; publishes
``/effort_controller/commands``, ``~/command``, ``~/current_commands``, ``~/reference``,
``~/state`` and ``/diagnostics``; serves
``~/clear_fault`` and, where control_msgs is importable, the action
``~/follow_joint_trajectory`` (:mod:`arm2dof_control.ros.follow_trajectory`) (names and
types: :mod:`arm2dof_control.ros_interface`; topic and parameter
tables: docs/ros_interface.md). Parameters are declared from
:func:`arm2dof_control.core.controller_params.controller_params` by
:class:`arm2dof_control.ros.parameters.ParamBinding`: the on-set callback validates the whole new
set, the post-set callback reconfigures the core (bumplessly, at the next step).

Lifecycle (``~/change_state``; ``autostart: true``, the default, configures and activates
at start). Only while active does the node step the law and publish on its five command
topics (lifecycle publishers: nothing leaves them otherwise); in every state it reads and
checks ``/joint_states`` (counted on /diagnostics), takes parameters and serves
``~/clear_fault``. activate: the law restarts (a latched output fault stays latched) with
the pending parameters and law time 0 at the next accepted sample; deactivate (and
shutdown from active): one safe command (``on_timeout``) if this activation commanded
anything, then silence; configure and cleanup hold no resources (the node has none to
acquire; cleanup forgets the stamp baseline). SIGINT/SIGTERM end the process through the
shutdown transition (:meth:`ControllerNode.finish`), so an interrupted active node sends
that same one safe command before it exits, and waits (at most :data:`FINAL_ACK_S`) until
its readers have it.

Trajectories (``trajectory_msgs/JointTrajectory`` on ``~/joint_trajectory``, only while
active): :class:`arm2dof_control.ros.trajectory_input.TrajectoryInput` takes, refuses or
aborts them and judges the tolerances (``trajectory.*``, on every step before it is
published: the monitor's state and path violation count end its ``~/state`` row; on
/diagnostics with the law times of the latest accepted trajectory; a status goes out at
once on each acceptance, refusal and abort and on a change of the tolerances, so a bag of
/diagnostics holds every one of them); the node is its host (time origin: the stamp of
the first accepted sample). A law restart (activation, an input gap) or a fault clear
while a trajectory or hold was in force holds the latest measured position at rest. After
its last point a trajectory holds its goal.

Law time is ``t = (stamp_ns - origin_ns) * 1e-9`` with ``origin_ns`` the stamp of the first
accepted sample, exactly as in the offline engine (docs/architecture.md, "Time base").

Input, bounded work per control period: ``/joint_states`` is read raw (CDR bytes, no
rclpy message objects) from a keep-last-10 reader history (``ros.INPUT_QOS``). With the
timer (``rate_hz > 0``) no executor serves that reader: it belongs to a hidden helper node
(``_arm2dof_controller_input``, never spun) and each tick takes what the history holds,
oldest first. An input flood thus costs the node no Python work per message (the DDS layer
overwrites what is not taken, unseen) and at most 10 takes and parses per tick (a few
microseconds each, :func:`arm2dof_control.bag.cdr.read_joint_state`), whatever the input
rate or the executor; the EventsExecutor queues one event per message and runs timers
behind them, so a flood served by callbacks starved the timer. With ``rate_hz = 0`` each
sample is parsed and stepped in its subscription callback.

Supervision (the rules: :mod:`arm2dof_control.core.supervision`): the timer's rate is
watched (``RateMonitor``): below ``loop_rate_min_fraction`` of ``rate_hz`` for
``loop_rate_timeout`` -> safe torque and ERROR until it is back; no accepted sample for
``input_timeout`` -> safe torque until one is stepped again.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration as RclDuration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from arm2dof_control import ros
from arm2dof_control import ros_interface as ifc
from arm2dof_control.bag import cdr
from arm2dof_control.core import controller_params as params
from arm2dof_control.core.controller import (
    CONTROL_PERIOD_NS,
    Controller,
    ControllerConfig,
    ControlStep,
    InputRejected,
    is_law_switch,
)
from arm2dof_control.core.supervision import (
    Change,
    StampGate,
    Supervisor,
    joint_fields,
    nonfinite,
    safe_command,
)
from arm2dof_control.ros import INPUT_QOS, PUB_QOS
from arm2dof_control.ros.follow_trajectory import FollowTrajectoryServer
from arm2dof_control.ros.follow_trajectory import action_type as follow_trajectory_action
from arm2dof_control.ros.trajectory_input import TrajectoryInput

#: Reasons a joint-state sample is rejected (diagnostics keys ``rejected_<reason>``).
REJECT_REASONS: tuple[str, ...] = (
    "decode",
    "names",
    "size",
    "nonfinite",
    "bounds",
    "future",
    "stamp",
)
OK = TransitionCallbackReturn.SUCCESS
#: At exit, the longest wait (s) for every matched reader to acknowledge the final command.
FINAL_ACK_S = 1.0


Pair = tuple[float, float]


@dataclass(slots=True)
class Sample:
    """One accepted joint-state sample, in ``joints`` order."""

    stamp_ns: int
    q: tuple[float, float]
    qd: tuple[float, float]
    rx_ns: int  # node clock when the node parsed it
    rx_steady_ns: int  # steady clock, same moment


class ControllerNode(LifecycleNode):
    """The ``arm2dof_controller`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ifc.CONTROLLER_NODE, **kwargs)
        self._binding = ros.ParamBinding(
            self, params.controller_params(), params.controller_config, self._reconfigure
        )
        cfg: params.ControllerNodeConfig = self._binding.config
        self.cfg = cfg
        ros.apply_realtime(self, cfg.realtime)
        self.controller = Controller(cfg.core)
        self.joints = cfg.joints
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.samples = 0  # accepted, in any lifecycle state
        self.steps = 0
        self.ticks = 0
        self._ticks_window = 0
        self.skipped = 0
        self.overruns = 0
        self.saturation = [0, 0]
        self._faults_seen = 0
        self.stamps = StampGate()
        self._latest: Sample | None = None
        self._fresh = False
        self._active = False  # the law steps and commands only while active
        self._commanded = False  # a command went out during this activation
        self._steps_window = 0
        self._window_start = time.monotonic()
        self._switches_seen = 0
        self._input_node: Node | None = None
        self._log_throttle = ros.LogThrottle(1.0)
        self._use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self.supervisor = Supervisor(cfg, self._use_sim_time)

        pub = self.create_lifecycle_publisher
        self.pub_effort = pub(Float64MultiArray, ifc.EFFORT_COMMANDS.name, PUB_QOS)
        self.pub_command = pub(JointState, ifc.COMMAND.private, PUB_QOS)
        self.pub_current = pub(Float64MultiArray, ifc.CURRENT_COMMANDS.private, PUB_QOS)
        self.pub_reference = pub(JointState, ifc.REFERENCE.private, PUB_QOS)
        self.pub_state = pub(Float64MultiArray, ifc.STATE.private, PUB_QOS)
        self.srv_clear = self.create_service(Trigger, ifc.CLEAR_FAULT.private, self._on_clear)
        self._period = 1.0 / cfg.rate_hz if cfg.rate_hz > 0.0 else 0.0
        self.trajectory = TrajectoryInput(
            self,
            self,
            ifc.JOINT_TRAJECTORY,
            self.joints,
            cfg.trajectory,
            self._period or CONTROL_PERIOD_NS * 1e-9,
            self._trajectory_changed,
        )
        self.follow: FollowTrajectoryServer | None = None
        action = follow_trajectory_action()
        if action is not None:  # control_msgs importable (a full ROS install)
            self.follow = FollowTrajectoryServer(
                self,
                action,
                self.joints,
                lambda: self.trajectory.monitor,
                self.trajectory.on_message,
                lambda: self._active,
                self._feedback_sample,
                self.trajectory.hold_measured,
            )

        # Per-step work, preallocated once: the node clock, the joint names, and one message
        # per output whose double arrays are overwritten in place before each publish
        # (rclpy serialises synchronously in publish(), so reuse cannot alter a sent message).
        self._node_clock = self.get_clock()
        self._names = list(self.joints)
        self._name_bytes = (self.joints[0].encode() + b"\0", self.joints[1].encode() + b"\0")
        self._msg_cmd = JointState(name=list(self.joints), effort=[0.0, 0.0])
        self._msg_eff = Float64MultiArray(data=[0.0, 0.0])
        self._msg_cur = Float64MultiArray(data=[0.0, 0.0])
        self._msg_ref = JointState(
            name=list(self.joints), position=[0.0, 0.0], velocity=[0.0, 0.0]
        )
        self._msg_state = ros.labelled_array(ifc.STATE_LABELS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg.rate_hz > 0.0:
            self.sub = self._polled_input()
            self.timer = self.create_timer(self._period, self._on_timer, clock=steady)
        else:
            self.sub = self.create_subscription(
                JointState, ifc.JOINT_STATES.name, self._on_raw, INPUT_QOS, raw=True
            )
            watch = min(0.01, cfg.input_timeout / 4.0)
            self.timer = self.create_timer(watch, self._check_stale)
        self.diagnostics = ros.Diagnostics(self, "control loop", "arm2dof", self._diagnose)
        mode = f"{cfg.rate_hz:g} Hz timer" if cfg.rate_hz > 0 else "every new sample"
        self.get_logger().info(
            f"law {self.controller.law_name}, stepping on {mode}, joints {list(self.joints)}"
        )
        if cfg.autostart:
            ros.autostart(self)
        else:
            self.get_logger().info(
                f"unconfigured (autostart false): nothing commanded until {self.get_name()}"
                "/change_state configure, then activate"
            )

    def _polled_input(self) -> Any:
        """The ``/joint_states`` reader the timer polls: on a hidden helper node that no
        executor spins (same context, namespace and resolved topic name, none of the
        process' arguments: its own name, no parameters, no rosout)."""
        self._input_node = Node(
            f"_{self.get_name()}_input",
            namespace=self.get_namespace(),
            context=self.context,
            use_global_arguments=False,
            enable_rosout=False,
            start_parameter_services=False,
            parameter_overrides=[Parameter("start_type_description_service", value=False)],
        )
        topic = self.resolve_topic_name(ifc.JOINT_STATES.name)
        return self._input_node.create_subscription(
            JointState, topic, _never_called, INPUT_QOS, raw=True
        )

    def destroy_node(self) -> None:
        """Destroy the helper input node too."""
        if self._input_node is not None:
            self._input_node.destroy_node()
            self._input_node = None
        super().destroy_node()

    # ---------------------------------------------------------------- parameters
    def _reconfigure(self, cfg: params.ControllerNodeConfig, names: list[str]) -> None:
        old = self.cfg
        self.cfg = cfg
        self.supervisor.reconfigure(cfg)
        self.trajectory.reconfigure(cfg.trajectory)  # (a change reaches /diagnostics, bags)
        if cfg.core == old.core:
            return
        self.controller.reconfigure(cfg.core)
        names = params.changed(old, cfg)
        if not self._active:
            self.get_logger().info(
                f"parameters changed ({', '.join(names)}): applied at activation "
                f"(law {cfg.core.law.law})"
            )
        elif is_law_switch(old.core, cfg.core):
            law = old.core.law.law
            if cfg.core.law.law != law:
                law = f"{law} -> {cfg.core.law.law}"
            self.get_logger().info(
                f"reconfigure requested ({', '.join(names)}), law {law}: applied bumplessly "
                "at the next step"
            )
        else:
            self.get_logger().info(
                f"limits or settings changed ({', '.join(names)}): applied at the next step "
                f"(law {cfg.core.law.law} unchanged)"
            )

    # ---------------------------------------------------------------- input
    def _now_ns(self) -> int:
        return int(self._node_clock.now().nanoseconds)

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        if self._log_throttle.ready(reason):
            self.get_logger().warning(
                f"rejected joint state ({reason}): {ros.short_reason(detail)} "
                f"({self.rejected[reason]} so far)"
            )

    def _fields(self, data: bytes) -> tuple[int, Pair, Pair] | None:
        """Stamp (ns), q and q' of a raw sample in ``joints`` order, or None (rejected).

        The usual sample (little-endian CDR, exactly our two joints in order, two positions,
        two velocities) is read by :func:`cdr.read_joint_state`; any other goes through the full
        decoder (:mod:`arm2dof_control.bag.cdr`, else rclpy's for other encodings) and the name,
        size and finiteness checks.
        """
        got = cdr.read_joint_state(data, self._name_bytes)
        if got is not None:
            st, q, qd = got
        else:
            msg = self._decode(data)
            if msg is None:
                return None
            fields = joint_fields(list(msg.name), msg.position, msg.velocity, self.joints)
            if isinstance(fields[0], str):
                self._reject(*fields)
                return None
            q, qd = fields
            st = ros.stamp_ns(msg)
        bad = nonfinite(q, qd)
        if bad is not None:
            self._reject(*bad)
            return None
        return st, q, qd

    def _decode(self, data: bytes) -> Any | None:
        """The message in ``data`` (fields ``header.stamp``, ``name``, ``position``,
        ``velocity``), or None (counted as ``decode``)."""
        try:
            return cdr.deserialize_prefix(ifc.JOINT_STATE_TYPE, data)[0]
        except cdr.CdrError:
            pass
        try:  # e.g. a big-endian writer: rclpy's own deserialiser reads every encoding
            return deserialize_message(data, JointState)
        except Exception as exc:
            self._reject("decode", f"{len(data)} bytes: {exc}")
            return None

    def _parse(self, data: bytes, now_ns: int, now_steady_ns: int) -> Sample | None:
        """Check one raw sample; the accepted one becomes the latest (and the baseline)."""
        got = self._fields(data)
        if got is None:
            return None
        st, q, qd = got
        stamps = self.stamps
        bad = stamps.judge(st, now_ns, self.cfg.max_stamp_ahead)
        if bad is not None:
            self._reject(*bad)
            return None
        try:  # the core's own input check: the position and velocity bounds
            self.controller.check_input(stamps.law_time(st), q, qd)
        except InputRejected as exc:
            self._reject("bounds", str(exc))
            return None
        if stamps.restarts(st) and stamps.origin_ns is not None:
            self.get_logger().info(
                f"stamps restarted ({st} ns after {stamps.before_gap_ns} ns before the "
                "gap): new law time origin"
            )
        stamps.accept(st)
        self.samples += 1
        sample = Sample(st, q, qd, now_ns, now_steady_ns)
        if self._fresh:
            self.skipped += 1
        self._latest = sample
        self._fresh = True
        return sample

    def _on_raw(self, data: bytes) -> None:
        """Sample mode: parse and step on arrival."""
        if self._parse(data, self._now_ns(), time.monotonic_ns()) is not None:
            if self._active:
                self._run()
            else:
                self._fresh = False

    def _drain(self) -> None:
        """Take and parse every sample the polled reader holds, oldest first."""
        handle = self.sub.handle
        now_ns = now_steady = 0
        with handle:
            while True:
                got = handle.take_message(JointState, True)
                if got is None:
                    return
                if not now_ns:
                    now_ns, now_steady = self._now_ns(), time.monotonic_ns()
                self._parse(got[0], now_ns, now_steady)

    # ---------------------------------------------------------------- control
    def _on_timer(self) -> None:
        t0 = time.perf_counter()
        now = time.monotonic_ns()
        self.ticks += 1
        self._ticks_window += 1
        self._drain()
        if not self._active:
            self._fresh = False
            return
        if self._latest is not None:  # judged from the first sample on (nothing to answer before)
            self.supervisor.tick(now)
        if self._check_loop_rate(now):
            self._publish_safe_now()
        elif not self._check_stale() and self._fresh:
            self._run()
        if time.perf_counter() - t0 > self._period:
            self.overruns += 1

    def _check_loop_rate(self, now_ns: int) -> bool:
        """Enter or leave the loop-rate fault (:meth:`Supervisor.check_loop_rate`); True while
        it holds."""
        change = self.supervisor.check_loop_rate(now_ns)
        if change is Change.ENTERED:
            self._log_loop_fault()
        elif change is Change.LEFT:
            self._restart_law()
            self.get_logger().info("loop rate is back: control resumed")
        return self.supervisor.loop_fault

    def _log_loop_fault(self) -> None:
        cfg = self.cfg
        self.get_logger().error(
            f"control loop below {cfg.loop_rate_min_fraction * cfg.rate_hz:g} Hz "
            f"(loop_rate_min_fraction {cfg.loop_rate_min_fraction:g} of {cfg.rate_hz:g} Hz) "
            f"for {cfg.loop_rate_timeout:g} s: sending {cfg.on_timeout} torque"
        )

    def _restart_law(self) -> None:
        """Restart the law (integral, time, offset) after a gap; a latched output fault
        stays latched. A trajectory or hold in force becomes a hold of the latest measured
        position (the restarted law time has no place on its timeline)."""
        fault = self.controller.fault
        held = self.controller.override is not None
        self.controller.reset()
        self.controller.fault = fault
        if held:
            self.trajectory.hold_measured("law restarted")

    # ---------------------------------------------------------------- trajectories
    def _trajectory_changed(self) -> None:
        """A trajectory accepted, refused or aborted, or new tolerances: /diagnostics now."""
        self.diagnostics.publish()

    def trajectory_refusal(self) -> str | None:
        """Trajectories are taken only while active (TrajectoryHost)."""
        return None if self._active else f"the node is {ros.lifecycle_state(self)}, not active"

    def controller_core(self) -> Controller:
        """The controller core (TrajectoryHost)."""
        return self.controller

    def measured_position(self) -> Pair | None:
        """The latest accepted sample's position (TrajectoryHost)."""
        return self._latest.q if self._latest is not None else None

    def stamp_origin_ns(self) -> int | None:
        """The stamp of law time 0 (TrajectoryHost)."""
        return self.stamps.origin_ns

    def core_config(self) -> ControllerConfig:
        """The configured controller core (TrajectoryHost)."""
        return self.cfg.core

    def stepping(self) -> AbstractContextManager[object]:
        """Nothing to wait for: the node steps in its executor's thread (TrajectoryHost)."""
        return nullcontext()

    def _feedback_sample(self) -> tuple[Any, Any, Pair, Pair] | None:
        """The action's feedback source: the latest reference and measured sample."""
        last = self._latest
        if last is None or not self.steps:
            return None
        return self._msg_ref.position, self._msg_ref.velocity, last.q, last.qd

    def _check_stale(self) -> bool:
        """Publish the safe torque if the input is stale; return True while stale.

        Stale: :func:`arm2dof_control.core.supervision.input_stale` of the latest sample's
        steady age and, with ``use_sim_time``, its sim age. Not active: nothing (False)."""
        last = self._latest
        if last is None or not self._active:
            return False  # nothing to answer yet: publish nothing until the first sample
        timeout = self.cfg.input_timeout
        age_steady = (time.monotonic_ns() - last.rx_steady_ns) * 1e-9
        age_sim = (self._now_ns() - last.rx_ns) * 1e-9 if self._use_sim_time else None
        change = self.supervisor.check_input(age_steady, age_sim)
        if change is Change.CLEAR:
            return False
        if change is Change.ENTERED:
            age = age_steady if age_sim is None else age_sim
            # The baseline resets: a restarted source (stamps from 0 again) is accepted.
            self.stamps.gap()
            self._restart_law()  # the law's integral must not integrate over the gap
            self.get_logger().warning(
                f"no valid joint state for {age:.3f} s > input_timeout "
                f"{timeout:g} s: sending {self.cfg.on_timeout} torque"
            )
        self._publish_safe(last)
        return True

    def _publish_safe_now(self) -> None:
        if self._latest is not None:
            self._publish_safe(self._latest)

    def _publish_safe(self, last: Sample) -> None:
        tau, cur = safe_command(self.controller, self.cfg.on_timeout, last.q, self.cfg.core.drives)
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
        self._commanded = True
        self.pub_command.publish(cmd)
        self.pub_effort.publish(eff)
        self.pub_current.publish(cur_msg)

    def _run(self) -> None:
        sample = self._latest
        assert sample is not None and self.stamps.origin_ns is not None
        self._fresh = False
        if self.supervisor.input_back():
            self.get_logger().info("joint states are back: control resumed")
        t = (sample.stamp_ns - self.stamps.origin_ns) * 1e-9
        try:
            step = self.controller.step(t, sample.q, sample.qd)
        except InputRejected as exc:  # a bound lowered between parse and step
            self._reject("bounds", str(exc))
            return
        self._publish_step(sample, step, self.trajectory.update(step))

    def _publish_step(
        self, sample: Sample, step: ControlStep, trajectory: tuple[float, float]
    ) -> None:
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
        state.data = [*step.state_vector(), *trajectory]
        self.pub_state.publish(state)
        if self.controller.fault_count != self._faults_seen:
            self._faults_seen = self.controller.fault_count
            self.get_logger().error(
                f"output fault: {ros.short_reason(self.controller.fault or '')}; sending "
                f"{self.cfg.core.on_fault} torque until {ifc.CLEAR_FAULT.path} is called"
            )
        if step.switch_count != self._switches_seen:
            self._switches_seen = step.switch_count
            self.get_logger().info(
                f"switched to law {self.cfg.core.law.law} (id {step.law_id}) at t = {step.t:.6f} s"
                f" (switch {step.switch_count})"
            )

    # ---------------------------------------------------------------- lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().info(f"configured: law {self.cfg.core.law.law}; inactive")
        return OK

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        # A fresh start: the law (with the pending parameters) and its time origin (the
        # next accepted sample), the stamp baseline and the loop-rate window.
        self._restart_law()
        self.stamps.reset()
        self._fresh = self._commanded = False
        self.supervisor.restart()
        ret = super().on_activate(state)  # enables the lifecycle publishers
        self._active = ret == OK
        if self._active:
            self.get_logger().info(
                f"active: law {self.controller.law_name}, commanding from the next sample"
            )
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_commanding()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.stamps.reset()
        self.get_logger().info("cleaned up: unconfigured")
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._active:  # (rclpy calls no on_deactivate on the way from active)
            self._stop_commanding()
            super().on_deactivate(state)
        return super().on_shutdown(state)

    def _stop_commanding(self) -> None:
        """Leave the active state: one safe command (``on_timeout``) if this activation
        commanded anything, so no downstream drive holds a stale torque, then none."""
        if self._commanded and self._latest is not None:
            self._publish_safe(self._latest)
            msg = f"one {self.cfg.on_timeout} command sent"
        else:
            msg = "nothing had been commanded"
        self._active = self._commanded = self._fresh = False
        self.supervisor.stop()
        self.get_logger().info(f"commanding stopped ({msg})")

    def finish(self) -> None:
        """Process exit (SIGINT, SIGTERM, or spinning ended): the lifecycle shutdown
        transition, which from active sends the one safe command of :meth:`_stop_commanding`;
        then wait (at most :data:`FINAL_ACK_S`) until every matched reader acknowledged it,
        so exiting does not drop it in flight. Nothing if the context is already down or
        the node already finalized."""
        if not self.context.ok() or ros.lifecycle_state(self) not in _SHUTDOWN_FROM:
            return
        pending = self._active and self._commanded and self._latest is not None
        self.trigger_shutdown()
        if pending:
            deadline = time.monotonic() + FINAL_ACK_S
            for pub in (self.pub_command, self.pub_effort, self.pub_current):
                left = max(deadline - time.monotonic(), 0.0)
                pub.wait_for_all_acked(RclDuration(nanoseconds=int(left * 1e9)))

    # ---------------------------------------------------------------- fault latch
    def _on_clear(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """``~/clear_fault``: unlatch the core's output fault (the law restarts from zero)."""
        why = self.controller.fault
        response.success = True
        if self.controller.clear_fault():
            response.message = f"output fault cleared: {ros.short_reason(why or '')}"
            self.get_logger().warning(response.message)
            if self.controller.override is not None:
                self.trajectory.hold_measured("output fault cleared")
        else:
            response.message = "no output fault latched"
        return response

    # ---------------------------------------------------------------- diagnostics
    def diagnostic_values(self) -> dict[str, str]:
        """The key/value pairs published on /diagnostics."""
        now = time.monotonic()
        dt = max(now - self._window_start, 1e-9)
        rate = self._steps_window / dt
        tick_rate = self._ticks_window / dt
        self._window_start, self._steps_window, self._ticks_window = now, 0, 0
        fault = self.controller.fault
        sup = self.supervisor
        vals = {
            "lifecycle": ros.lifecycle_state(self),
            "samples": str(self.samples),
            "law": self.controller.law_name,
            "law_requested": self.cfg.core.law.law,
            "loop_rate_hz": f"{rate:.1f}",
            "tick_rate_hz": f"{tick_rate:.1f}",
            "rate_hz": f"{self.cfg.rate_hz:g}",
            "steps": str(self.steps),
            "ticks": str(self.ticks),
            "overruns": str(self.overruns),
            "skipped_samples": str(self.skipped),
            "rejected": str(sum(self.rejected.values())),
            **{f"rejected_{k}": str(v) for k, v in self.rejected.items()},
            "stale": str(sup.stale).lower(),
            "stale_events": str(sup.stale_events),
            "loop_fault": str(sup.loop_fault).lower(),
            "loop_faults": str(sup.loop_faults),
            "output_fault": ros.short_reason(fault) if fault else "",
            "output_faults": str(self.controller.fault_count),
            "saturation_joint1": str(self.saturation[0]),
            "saturation_joint2": str(self.saturation[1]),
            "switch_count": str(self.controller.switch_count),
            **self.trajectory.values(),
        }
        return vals

    def _diagnose(self) -> tuple[bytes, str, Mapping[str, str]]:
        """Level, message and values of the /diagnostics status."""
        vals = self.diagnostic_values()
        if self.controller.fault is not None:
            return (
                ros.ERROR,
                f"output fault latched ({vals['output_fault']}): {self.cfg.core.on_fault} "
                f"torque until {ifc.CLEAR_FAULT.path}",
                vals,
            )
        if not self._active:
            waiting = "" if self._latest is not None else f"; waiting for {ifc.JOINT_STATES.path}"
            level = ros.WARN if sum(self.rejected.values()) else ros.OK
            return level, f"{vals['lifecycle']}: not commanding{waiting}", vals
        if self.supervisor.loop_fault:
            return ros.ERROR, "control loop below its minimum rate: safe torque", vals
        if self.supervisor.stale:
            return ros.ERROR, "input stale: safe torque", vals
        if sum(self.rejected.values()) or self.overruns:
            return ros.WARN, "running; inputs rejected or overruns", vals
        if self._latest is None:
            return ros.WARN, f"waiting for {ifc.JOINT_STATES.path}", vals
        return ros.OK, "running", vals


#: Lifecycle states with a shutdown transition.
_SHUTDOWN_FROM = ("unconfigured", "inactive", "active")


def _never_called(data: bytes) -> None:
    """Callback of the polled reader, which no executor serves."""


def _spin(node: ControllerNode, stop: ros.StopFlag) -> int:
    ros.spin(node, node.cfg.executor)
    return 0


def main(args: list[str] | None = None) -> int:
    """Entry point of ``controller_node`` (accepts ``--ros-args``)."""
    return ros.run_node(
        ifc.CONTROLLER_NODE, args, ControllerNode, _spin, finish=ControllerNode.finish
    )


if __name__ == "__main__":
    sys.exit(main())
