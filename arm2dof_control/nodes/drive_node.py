"""ROS 2 lifecycle node ``arm2dof_drive``: the real arm's two CiA 402 drives over CANopen.

A thin shell around :class:`arm2dof_control.drive.canopen.master.Master` (CANopen) and
:class:`arm2dof_control.drive.canopen.loop.DriveLoop` (the per-SYNC cycle); parameters:
:class:`arm2dof_control.drive.canopen.node_config.DriveNodeConfig` through
:class:`arm2dof_control.ros.parameters.ParamBinding` (the controller core's parameters change
live, bumplessly, as on controller_node, and the cycle's timeouts and ``torque_limit`` at the
next cycle; with ``control: external`` a change of the core's law, gains or reference is
refused with the reason, as the law runs elsewhere; everything else is read-only). Nothing is
armed until
the node is activated (``arm2dof lifecycle set /arm2dof_drive configure`` then
``activate``, or ``ros2 lifecycle set``).

At start, in any lifecycle state, the node publishes ``robot_description`` (latched): the
URDF of its controller core's nominal model with the profile's and the core's limits
(:meth:`~arm2dof_control.drive.canopen.node_config.DriveNodeConfig.robot_description`),
again whenever a live parameter change alters that text.

- configure: open the bus, :meth:`Master.configure` (identity, CST, units, limits, SYNC
  period, heartbeat, PDO mapping); a failure returns FAILURE (unconfigured) with the reason
  in the log and on /diagnostics.
- activate: NMT operational; a drive in *Fault* fails it, naming the EMCY code and the
  EPOS4's text (a latched fault is never cleared here); ``internal``: the drives to
  *Operation enabled* by SDO with target 0, then the cycle; ``external``: the cycle,
  enabling the drives only once a fresh, valid command arrived.
- ``~/recover`` (std_srvs/Trigger, when not active): acknowledge the drives' faults
  (fault reset, a few tries), logging each EMCY code and text acknowledged; unconfigured,
  it opens the bus for that alone. ``~/halt`` (active): end the run at once, target 0 and
  quick stop, the node stays active (phase done; deactivate disables).
- each cycle (its own thread): ``/joint_states`` (the sim's contract; stamp = activation
  time + k SYNC periods) and, internal, ``~/command``, ``~/reference``, ``~/state``.
- ``~/joint_trajectory`` (trajectory_msgs/JointTrajectory): with ``control: internal``
  and the cycle running, taken, refused or aborted as by controller_node
  (:class:`arm2dof_control.ros.trajectory_input.TrajectoryInput`; law time 0 = the
  activation's stamp), tolerances judged on every cycle before its step is published and
  reported on /diagnostics and in ``~/state``'s trajectory columns; with
  ``control: external`` every trajectory is refused with that reason (the law runs in the
  node that sends the commands). An activation (also after a fault and ``~/recover``) while
  a trajectory or hold was in force holds the position measured in its first cycle, at
  rest (:class:`~arm2dof_control.drive.canopen.loop.DriveLoop` ``hold_start``), not where
  the trajectory would be by now.
- deactivate: the cycle ends, quick stop, disable voltage, the statusword read back (the
  states are on /diagnostics); cleanup: close the bus.
- a fault (EMCY, heartbeat, NMT, statusword, missed PDOs, position limit, enable): target 0
  and quick stop at once (in the cycle), an ERROR status naming the joint, code and text,
  then the lifecycle error path: deactivate returns ERROR, on_error disables what still
  answers and closes the bus, and the node is unconfigured again.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Mapping
from contextlib import AbstractContextManager, nullcontext
from typing import Any

import canopen
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from arm2dof_control import ros as rosnode
from arm2dof_control import ros_interface as ifc
from arm2dof_control.core.controller import Controller, ControllerConfig
from arm2dof_control.drive.canopen.bus import connect, open_bus
from arm2dof_control.drive.canopen.loop import (
    CURRENT,
    DONE,
    FAULTED,
    RUNNING,
    STOPPED,
    TORQUE,
    Cycle,
    DriveLoop,
    TimingStats,
)
from arm2dof_control.drive.canopen.master import Fault, Master, MasterError
from arm2dof_control.drive.canopen.node_config import (
    LIVE_LOOP,
    DriveNodeConfig,
    drive_config,
    drive_params,
)
from arm2dof_control.drive.eds import eds_path
from arm2dof_control.progress import sim_time_line
from arm2dof_control.ros import PUB_QOS, SUB_QOS
from arm2dof_control.ros.step_publisher import StepPublisher
from arm2dof_control.ros.trajectory_input import TrajectoryInput

OK = TransitionCallbackReturn.SUCCESS
FAILURE = TransitionCallbackReturn.FAILURE
ERROR = TransitionCallbackReturn.ERROR


class DriveNode(LifecycleNode):
    """The ``arm2dof_drive`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ifc.DRIVE_NODE, **kwargs)
        self._binding = rosnode.ParamBinding(self, drive_params(), drive_config, self._reconfigure)
        cfg: DriveNodeConfig = self._binding.config
        self.add_on_set_parameters_callback(self._refuse_unused)
        self.cfg = cfg
        # Before the bus and the cycle exist: their threads inherit SCHED_FIFO (Linux).
        rosnode.apply_realtime(self, cfg.realtime)
        self.joints = cfg.joints
        self.master: Master | None = None
        self.loop: DriveLoop | None = None
        self.controller: Controller | None = None
        self._hold_next = False  # the next activation holds (a trajectory was in force)
        self._thread: threading.Thread | None = None
        self.fault: Fault | None = None
        self.problem = ""  # the last configure/activate failure
        self.disabled_states: list[str] = []
        self.rejected = 0
        self._done_logged = False
        self._next_time_log = 0.0
        self._t0_ns = 0
        self.pub_js = self.create_publisher(JointState, ifc.JOINT_STATES.name, PUB_QOS)
        # Latched: the URDF of the controller core's nominal model, at start and again when a
        # live parameter change alters it (DriveNodeConfig.robot_description).
        self._description = cfg.robot_description()
        self.pub_description = rosnode.publish_robot_description(self, self._description)
        self._js = rosnode.joint_state(cfg.joints, cfg.frame_id)
        self.steps = StepPublisher(
            self, cfg.joints, ifc.DRIVE_COMMAND, ifc.DRIVE_REFERENCE, ifc.DRIVE_CONTROL_STATE
        )
        self.sub = None
        if cfg.control == "external":
            self.sub = self._subscribe(cfg.command_input)
        self.trajectory = TrajectoryInput(
            self,
            self,
            ifc.DRIVE_JOINT_TRAJECTORY,
            cfg.joints,
            cfg.trajectory,
            cfg.sync_period_ns * 1e-9,
            self._trajectory_changed,
        )
        self.diagnostics = rosnode.Diagnostics(self, "drives", "arm2dof_drive", self._diagnose)
        # The cycle's timing as its own status, as ros2_control's controller manager reports
        # periodicity and execution time apart from the hardware's state: a slow cycle is
        # a warning or an error there, never a drive fault.
        self.timing_diagnostics = rosnode.Diagnostics(
            self, "cycle timing", "arm2dof_drive", self._diagnose_timing
        )
        self.watch = self.create_timer(0.02, self._watch)
        self.srv_recover = self.create_service(Trigger, ifc.RECOVER.private, self._on_recover)
        self.srv_halt = self.create_service(Trigger, ifc.HALT.private, self._on_halt)
        self.get_logger().info(
            f"control {cfg.control}, bus {cfg.can.interface}:{cfg.can.channel}, drives "
            f"{list(cfg.profile.node_ids)}, SYNC {1e9 / cfg.sync_period_ns:g} Hz; unconfigured"
        )

    # ---------------------------------------------------------------- parameters, input
    def _refuse_unused(self, changes: list[Parameter]) -> SetParametersResult:
        """On-set callback: with ``control: external`` the law runs where the commands come
        from, so a change of the controller core this node does not use (a gain, the
        reference, ...) is refused with that reason instead of being stored and ignored;
        ``torque_limit`` (the cycle's limit), ``model.*`` (the URDF) and the cycle's
        timeouts apply here."""
        if self.cfg.control != "external":
            return SetParametersResult(successful=True)
        core = {s.name for s in drive_params() if not s.read_only} - set(LIVE_LOOP)
        now = self._binding.values
        unused = [
            p.name
            for p in changes
            if p.name in core
            and p.name != "torque_limit"
            and not p.name.startswith("model.")
            and rosnode.plain(p.value) != now.get(p.name)  # (a dump loaded back changes none)
        ]
        if not unused:
            return SetParametersResult(successful=True)
        return SetParametersResult(
            successful=False,
            reason=f"{', '.join(unused)}: not used with control: external (the law runs in the "
            "node that sends the commands; set it there); torque_limit, model.* and the "
            f"timeouts ({', '.join(LIVE_LOOP)}) apply here",
        )

    def _reconfigure(self, cfg: DriveNodeConfig, names: list[str]) -> None:
        old, self.cfg = self.cfg, cfg
        text = cfg.robot_description()
        if text != self._description:
            self._description = text
            rosnode.publish_robot_description(self, text, self.pub_description)
        if self.controller is not None and cfg.core != old.core:
            self.controller.reconfigure(cfg.core)
        self.trajectory.reconfigure(cfg.trajectory)
        loop = self.loop
        running = loop is not None and loop.phase not in (FAULTED, DONE, STOPPED)
        if loop is not None and running:
            loop.cfg = cfg.loop_config()  # read anew by the cycle thread at its next cycle
        when = "at the next cycle" if running else "at the next activation"
        self.get_logger().info(f"reconfigure ({', '.join(names)}): {when}")

    def _subscribe(self, inp: str) -> Any:
        if inp == "command":
            return self.create_subscription(JointState, ifc.COMMAND.name, self._on_cmd, SUB_QOS)
        topic = ifc.CURRENT_COMMANDS if inp == "current" else ifc.EFFORT_COMMANDS
        return self.create_subscription(Float64MultiArray, topic.name, self._on_array, SUB_QOS)

    def _accept(self, values: tuple[float, float] | None) -> None:
        loop = self.loop
        if values is None or not (math.isfinite(values[0]) and math.isfinite(values[1])):
            self.rejected += 1
            self.get_logger().warning(f"rejected command {values}", throttle_duration_sec=1.0)
            return
        if loop is not None:
            loop.command(CURRENT if self.cfg.command_input == "current" else TORQUE, values)

    def _on_array(self, msg: Float64MultiArray) -> None:
        d = msg.data
        self._accept((float(d[0]), float(d[1])) if len(d) == 2 else None)

    def _on_cmd(self, msg: JointState) -> None:
        names, eff = list(msg.name), list(msg.effort)
        if names and len(names) == len(eff) and all(j in names for j in self.joints):
            self._accept(tuple(float(eff[names.index(j)]) for j in self.joints))  # type: ignore[arg-type]
        else:
            self._accept(None)

    # ---------------------------------------------------------------- cycle output
    def _on_cycle(self, c: Cycle) -> None:
        st = self._t0_ns + c.t_ns
        self.pub_js.publish(rosnode.fill_joint_state(self._js, st, c.q, c.qd, c.effort))
        if c.step is not None:
            self.steps.publish(st, c.step, self.trajectory.update(c.step))

    # ---------------------------------------------------------------- trajectories
    def _trajectory_changed(self) -> None:
        """A trajectory accepted, refused or aborted, or new tolerances: /diagnostics now."""
        self.diagnostics.publish()

    def trajectory_refusal(self) -> str | None:
        """Trajectories are taken with internal control while the cycle runs
        (TrajectoryHost)."""
        if self.cfg.control == "external":
            return (
                "control: external: the law runs in the node that sends the commands (send "
                f"it to {ifc.JOINT_TRAJECTORY.path})"
            )
        if rosnode.lifecycle_state(self) != "active":
            return f"the node is {rosnode.lifecycle_state(self)}, not active"
        loop = self.loop
        if loop is None or loop.phase != RUNNING:
            return f"the cycle is {loop.phase if loop is not None else 'not started'}"
        if loop.last is None:
            return "the cycle has not run yet"
        return None

    def controller_core(self) -> Controller | None:
        """The controller core of this activation (TrajectoryHost)."""
        return self.controller

    def measured_position(self) -> tuple[float, float] | None:
        """The latest cycle's joint position (TrajectoryHost)."""
        last = self.loop.last if self.loop is not None else None
        return last.q if last is not None else None

    def stamp_origin_ns(self) -> int | None:
        """The stamp of law time 0: the activation's (TrajectoryHost)."""
        return self._t0_ns if self.loop is not None else None

    def core_config(self) -> ControllerConfig:
        """The configured controller core (TrajectoryHost)."""
        return self.cfg.core

    def stepping(self) -> AbstractContextManager[object]:
        """The cycle's step lock (TrajectoryHost): the core steps in the cycle thread."""
        return self.loop.step_lock if self.loop is not None else nullcontext()

    # ---------------------------------------------------------------- lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg = self.cfg
        # A new configuration: the previous cycle and its fault (already reported, and
        # handled by the error path) are history, not this configuration's state.
        self.fault, self.problem = None, ""
        self.loop, self.disabled_states = None, []
        try:
            bus = open_bus(cfg.can.interface, cfg.can.channel, cfg.can.bitrate, cfg.can.hop_limit)
        except Exception as exc:
            return self._refuse("configure", str(exc))
        network = canopen.Network(bus)
        connect(network)  # a failing bus ends the receive thread quietly: a bus fault
        try:
            self.master = Master(
                network,
                cfg.profile,
                cfg.core.drives,
                self._od_file(),
                cfg.sync_period_ns,
                watchdog=cfg.watchdog,
            )
            self.master.configure()
        except (MasterError, OSError) as exc:
            self._close()
            return self._refuse("configure", str(exc))
        wd = cfg.watchdog
        watch = (
            f"watchdog: drives watch master heartbeat (timeout {wd.consumer_timeout_ms} ms, "
            f"0x{wd.heartbeat_cob_id:03X} every {wd.heartbeat_ms} ms), then {wd.abort_option}"
            if wd.enabled
            else "no drive-side watchdog (watchdog.consumer_timeout_ms 0)"
        )
        self.get_logger().info(
            f"configured: identity, CST, units, limits, PDOs and heartbeat set; {watch}"
        )
        return OK

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        cfg, m = self.cfg, self.master
        assert m is not None
        self.fault, self.problem = None, ""
        # A trajectory or hold in force before (deactivate, a fault): hold where the arm is
        # at the first cycle, not where the trajectory would be by now (ros2_control #674).
        if self.controller is not None and self.controller.override is not None:
            self._hold_next = True
        try:
            m.start()
            m.refuse_faults()  # a latched fault is acknowledged only by ~/recover
            self.controller = None
            if cfg.control == "internal":
                self.controller = Controller(cfg.core)
                m.enable_sdo(cfg.sdo_timeout)
        except (MasterError, OSError) as exc:
            self._safe_disable()
            m.stop_operational()
            return self._refuse("activate", str(exc))
        hold, self._hold_next = self._hold_next and self.controller is not None, False
        self.loop = DriveLoop(
            m,
            cfg.loop_config(),
            cfg.sensors,
            self.controller,
            on_cycle=self._on_cycle,
            hold_start=hold,
        )
        if hold:
            self.trajectory.end()
            self.get_logger().info(
                "law restarted: holding the position measured in the first cycle at rest"
            )
        self._done_logged = False
        self._t0_ns = int(self.get_clock().now().nanoseconds)
        self._thread = threading.Thread(target=self._run_loop, name="drive-cycle", daemon=True)
        self._thread.start()
        how = "enabled" if cfg.control == "internal" else "armed (enable on a fresh command)"
        self.get_logger().info(f"active: drives {how}, SYNC running")
        return OK

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        if self.fault is not None:
            return ERROR  # -> on_error
        self._safe_disable()
        if self.master is not None:
            self.master.stop_operational()
        self.get_logger().info(f"inactive: drives {', '.join(self.disabled_states)}")
        return OK

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return OK

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.shutdown_drives()
        return OK

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop_loop()
        self._safe_disable()
        self._close()
        self.get_logger().error(f"error processing done: bus closed; {self._fault_text()}")
        return OK

    # ---------------------------------------------------------------- services
    def _on_recover(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """``~/recover``: acknowledge every drive's fault (not while active)."""
        if rosnode.lifecycle_state(self) == "active":
            response.success = False
            response.message = "active: deactivate before acknowledging drive faults"
            return response
        m, own = self.master, None
        try:
            if m is None:  # unconfigured (e.g. after the error path): the bus for this alone
                cfg = self.cfg
                own = canopen.Network(
                    open_bus(cfg.can.interface, cfg.can.channel, cfg.can.bitrate)
                )
                own.connect()
                m = Master(own, cfg.profile, cfg.core.drives, self._od_file(), cfg.sync_period_ns)
            lines = m.recover(self.cfg.sdo_timeout)
        except Exception as exc:  # MasterError, a bus that does not open, ...
            response.success = False
            response.message = f"recover failed: {rosnode.one_line(exc)}"
            self.get_logger().error(response.message)
            return response
        finally:
            if own is not None and m is not None:
                m.close()
        self.fault = None
        response.success = True
        response.message = "; ".join(lines) if lines else "no drive in Fault"
        self.get_logger().info(f"recover: {response.message}")
        return response

    def _on_halt(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """``~/halt``: end the active run now (target 0, quick stop); the node stays active."""
        loop = self.loop
        if rosnode.lifecycle_state(self) != "active" or loop is None:
            response.success = False
            response.message = "not active: nothing to halt"
            return response
        loop.halt()
        response.success = True
        response.message = "halt: target 0 and quick stop at the next cycle"
        self.get_logger().info(response.message)
        return response

    # ---------------------------------------------------------------- helpers
    def _od_file(self) -> str:
        return self.cfg.od_file or eds_path()

    def _refuse(self, what: str, why: str) -> TransitionCallbackReturn:
        self.problem = f"{what} failed: {why}"
        self.get_logger().error(self.problem)
        self.diagnostics.publish()
        return FAILURE

    def _run_loop(self) -> None:
        loop = self.loop
        assert loop is not None
        try:
            loop.run()
        except Exception as exc:  # a bus error while sending: the chain is broken
            loop.fault = Fault("bus", None, 0, f"{type(exc).__name__}: {exc}")
            loop.phase = FAULTED
        if loop.phase == FAULTED and loop.controller is not None:
            # The fault wrote target 0: the last ~/command is what the drives got (after the
            # last cycle's, in this thread), one SYNC period after it at the earliest.
            last = loop.last.t_ns if loop.last is not None else -loop.cfg.period_ns
            t_ns = max(loop.fault_t_ns, last + loop.cfg.period_ns)
            self.steps.publish_zero_command(self._t0_ns + t_ns)

    def _stop_loop(self) -> None:
        if self.loop is not None:
            self.loop.stop()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        if self.loop is not None and self.loop.fault is not None:
            self.fault = self.loop.fault

    def _safe_disable(self) -> None:
        """Quick stop and disable voltage by SDO, best effort (a silent drive cannot)."""
        m = self.master
        if m is None:
            return
        try:
            m.write_targets([0, 0])
            states = m.disable_sdo(self.cfg.sdo_timeout)
            self.disabled_states = [s.value for s in states]
        except Exception as exc:
            self.disabled_states = [f"unknown ({rosnode.one_line(exc)})"]

    def _close(self) -> None:
        if self.master is not None:
            self.master.close()
            self.master = None

    def shutdown_drives(self) -> None:
        """Stop the cycle, disable the drives and close the bus (process exit)."""
        self._stop_loop()
        self._safe_disable()
        self._close()

    def _fault_text(self) -> str:
        return self.fault.describe(self.joints) if self.fault is not None else "no fault"

    def _watch(self) -> None:
        """Executor timer: a fault seen by the cycle takes the lifecycle error path; the end
        of a run of ``duration`` is logged (``run done: ...``), its SYNC time every 2 s of wall
        time before that (:func:`~arm2dof_control.progress.sim_time_line`; the demo follows
        it)."""
        loop = self.loop
        now = time.monotonic()
        if (
            loop is not None
            and loop.phase != DONE
            and self.cfg.duration > 0.0
            and loop.last is not None
            and now >= self._next_time_log
        ):
            self._next_time_log = now + 2.0
            self.get_logger().info(sim_time_line(loop.last.t_ns * 1e-9, self.cfg.duration))
        if loop is not None and loop.phase == DONE and not self._done_logged:
            self._done_logged = True
            t = loop.last.t_ns * 1e-9 if loop.last is not None else 0.0
            self.get_logger().info(
                f"run done: {loop.k} cycles, t = {t:.6f} s; target 0, quick stop "
                "(deactivate disables the drives)"
            )
        if loop is None or loop.fault is None or self.fault is not None:
            return
        self.fault = loop.fault
        self.get_logger().error(f"{self._fault_text()}: target 0, quick stop; error path")
        self.diagnostics.publish()
        if rosnode.lifecycle_state(self) == "active":
            self.trigger_deactivate()

    # ---------------------------------------------------------------- diagnostics
    def diagnostic_values(self) -> dict[str, str]:
        """The key/value pairs published on /diagnostics."""
        vals = {
            "lifecycle": rosnode.lifecycle_state(self),
            "control": self.cfg.control,
            "rejected_commands": str(self.rejected),
            **self.trajectory.values(),
        }
        loop = self.loop
        if loop is not None:
            p50, p99, mx = loop.latency_percentiles()
            vals.update(
                {
                    "phase": loop.phase,
                    "cycles": str(loop.k),
                    "missed_cycles": str(loop.missed),
                    "late_cycles": str(loop.late),
                    "command_timeouts": str(loop.timeouts),
                    "latency_p50_us": f"{p50 * 1e6:.0f}",
                    "latency_p99_us": f"{p99 * 1e6:.0f}",
                    "latency_max_us": f"{mx * 1e6:.0f}",
                }
            )
            vals.update(_timing_values(loop.timing()))
            if loop.last is not None:
                for name, st in zip(self.joints, loop.last.states, strict=True):
                    vals[f"state_{name}"] = st.value
            if loop.outside is not None:
                vals["out_of_range"] = f"{self.joints[loop.outside[0]]}: {loop.outside[2]}"
        if self.master is not None:
            for name, nmt in zip(self.joints, self.master.nmt_states(), strict=True):
                vals[f"nmt_{name}"] = nmt
            vals["frames_sent"] = str(self.master.frames_sent)
            vals["tpdo_received"] = str(self.master.tpdo_received)
            vals["bad_frames"] = str(self.master.bad_frames)
            if self.master.last_bad_frame:
                vals["last_bad_frame"] = self.master.last_bad_frame
        if self.disabled_states:
            vals["disabled_states"] = ",".join(self.disabled_states)
        f = self.fault or (loop.fault if loop is not None else None)
        if f is not None:
            vals.update(
                {
                    "fault_kind": f.kind,
                    "fault_joint": "" if f.joint is None else self.joints[f.joint],
                    "fault_code": f"0x{f.code:04X}",
                    "fault_text": f.text,
                }
            )
        if self.problem:
            vals["problem"] = self.problem
        return vals

    def _diagnose(self) -> tuple[bytes, str, Mapping[str, str]]:
        vals = self.diagnostic_values()
        loop = self.loop
        f = self.fault or (loop.fault if loop is not None else None)
        if f is not None:
            return rosnode.ERROR, f.describe(self.joints), vals
        if self.problem:
            return rosnode.ERROR, self.problem, vals
        if loop is not None and loop.phase == "timed_out":
            return rosnode.ERROR, "command timeout: target 0, quick stop", vals
        if loop is not None and loop.phase == DONE:
            return rosnode.OK, f"run done after {loop.k} cycles: target 0, quick stop", vals
        if loop is not None and loop.outside is not None and loop.phase != "running":
            text = f"{vals['out_of_range']}: drives disabled; a command there is a limit fault"
            return rosnode.WARN, text, vals
        if loop is not None and loop.phase == "armed":
            return rosnode.WARN, "active, drives disabled until a fresh command arrives", vals
        if loop is not None and loop.phase == "running":
            if loop.missed or loop.late:
                return rosnode.WARN, "running; missed or late cycles", vals
            return rosnode.OK, "running", vals
        return rosnode.OK, f"{vals['lifecycle']}", vals

    def _diagnose_timing(self) -> tuple[bytes, str, Mapping[str, str]]:
        """The cycle timing status: ros2_control's levels on a paced running cycle
        (:data:`~arm2dof_control.drive.canopen.loop.TIMING_LEVELS`); a lockstep cycle runs as
        fast as it can and is not judged."""
        loop = self.loop
        if loop is None or loop.phase != "running":
            return rosnode.OK, "no cycle running", {}
        vals = _timing_values(loop.timing())
        if not self.cfg.pace:
            return rosnode.OK, "lockstep (pace false): not judged", vals
        level, why = loop.timing().levels()
        if level == 2:
            return rosnode.ERROR, "cycle timing: " + ", ".join(why), vals
        if level == 1:
            return rosnode.WARN, "cycle timing: " + ", ".join(why), vals
        return rosnode.OK, "cycle timing within ros2_control's default levels", vals


def _timing_values(t: TimingStats) -> dict[str, str]:
    """The cycle timing keys of /diagnostics (ros2_control's controller manager's figures)."""
    return {
        "period_mean_us": f"{t.period_mean_us:.1f}",
        "period_jitter_us": f"{t.period_jitter_us:.1f}",
        "periodicity_mean_hz": f"{t.periodicity_mean_hz:.2f}",
        "periodicity_mean_error_hz": f"{t.periodicity_mean_error_hz:.2f}",
        "periodicity_stddev_hz": f"{t.periodicity_stddev_hz:.2f}",
        "execution_time_mean_us": f"{t.execution_time_mean_us:.1f}",
        "execution_time_stddev_us": f"{t.execution_time_stddev_us:.1f}",
    }


def _spin(node: DriveNode, stop: rosnode.StopFlag) -> int:
    rosnode.spin(node, node.cfg.executor)
    return 0


def main(args: list[str] | None = None) -> int:
    """Entry point of ``drive_node`` (accepts ``--ros-args``)."""
    return rosnode.run_node(
        ifc.DRIVE_NODE, args, DriveNode, _spin, finish=lambda n: n.shutdown_drives()
    )


if __name__ == "__main__":
    sys.exit(main())
