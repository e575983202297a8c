"""ROS 2 node ``arm2dof_controller``: a thin rclpy shell around :class:`Controller`.

Subscribes ``/joint_states``; publishes ``/effort_controller/commands``, ``~/command``,
``~/current_commands``, ``~/reference``, ``~/state`` and ``/diagnostics`` (topic and
parameter tables: docs/ros_interface.md). Parameters are declared from
:data:`arm2dof_control.params.CONTROLLER_PARAMS`; the on-set callback (registered before the
declarations) validates the whole new set and reconfigures the core bumplessly.

Law time is ``t = (stamp_ns - origin_ns) * 1e-9`` with ``origin_ns`` the stamp of the first
accepted sample, exactly as in the offline engine (docs/architecture.md, "Time base").
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if not os.environ.get("AMENT_PREFIX_PATH") and (Path(sys.prefix) / "share/ament_index").is_dir():
    # A plain venv with ROS from PyPI: the message packages live under sys.prefix.
    os.environ["AMENT_PREFIX_PATH"] = sys.prefix

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rcl_interfaces.msg import ParameterType as RosParamType
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from arm2dof_control import params
from arm2dof_control.controller import (
    STATE_LABELS,
    Controller,
    ControlStep,
    InputRejected,
)
from arm2dof_control.params import ControllerNodeConfig, ParamError, ParamSpec

NODE_NAME = "arm2dof_controller"
_ROS_TYPES: dict[params.ParamType, int] = {
    params.ParamType.BOOL: RosParamType.PARAMETER_BOOL,
    params.ParamType.INTEGER: RosParamType.PARAMETER_INTEGER,
    params.ParamType.DOUBLE: RosParamType.PARAMETER_DOUBLE,
    params.ParamType.STRING: RosParamType.PARAMETER_STRING,
    params.ParamType.DOUBLE_ARRAY: RosParamType.PARAMETER_DOUBLE_ARRAY,
    params.ParamType.STRING_ARRAY: RosParamType.PARAMETER_STRING_ARRAY,
}
_INT64_MAX = 2**63 - 1
#: Reasons a joint-state sample is rejected (diagnostics keys ``rejected_<reason>``).
REJECT_REASONS: tuple[str, ...] = ("names", "size", "nonfinite", "stamp")
#: QoS of every publisher: reliable, volatile, keep last 1000. The deep history lets a slower
#: reader (a recorder, a test probe) fall up to 1000 messages behind a lockstep run without
#: losing any; the subscriptions' depth is :data:`SUB_QOS`.
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
SUB_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS parameter descriptor of ``spec`` (ranges only where ROS can express them)."""
    desc = spec.description
    if spec.unit:
        desc += f" [{spec.unit}]"
    if spec.range_text():
        desc += f"; range {spec.range_text()}"
    d = ParameterDescriptor(
        name=spec.name,
        type=_ROS_TYPES[spec.type],
        description=desc,
        read_only=spec.read_only,
        additional_constraints=spec.range_text(),
    )
    if spec.type is params.ParamType.DOUBLE and (spec.low is not None or spec.high is not None):
        lo = -math.inf if spec.low is None else spec.low
        hi = math.inf if spec.high is None else spec.high
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if spec.type is params.ParamType.INTEGER and (spec.low is not None or spec.high is not None):
        lo_i = -_INT64_MAX - 1 if spec.low is None else math.ceil(spec.low)
        hi_i = _INT64_MAX if spec.high is None else math.floor(spec.high)
        d.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=0)]
    return d


def plain(value: Any) -> Any:
    """A ROS parameter value as a plain Python value (arrays -> lists)."""
    if isinstance(value, str | bytes | bool | int | float) or value is None:
        return value
    return list(value)


def unknown_overrides(node: Node, specs: Sequence[ParamSpec]) -> list[str]:
    """Names given on the command line / params files that are not declared parameters."""
    known = {s.name for s in specs} | set(params.ROS_BUILTIN_PARAMS)
    overrides: dict[str, Any] = getattr(node, "_parameter_overrides", {})
    return sorted(n for n in overrides if n not in known and not n.startswith("qos_overrides."))


class ParamBinding:
    """Declares ``specs`` on ``node`` and validates every change as a whole set.

    ``build`` turns a complete ``{name: value}`` set into a configuration (raising
    :class:`ParamError`); ``apply`` receives each accepted configuration after startup.
    """

    def __init__(
        self,
        node: Node,
        specs: Sequence[ParamSpec],
        build: Callable[[dict[str, Any]], Any],
        apply: Callable[[Any, list[str]], None],
    ) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._apply = apply
        self._declaring = True
        # Registered BEFORE declaring, so bad values from params files are rejected too.
        node.add_on_set_parameters_callback(self._on_set)
        self.last_reason = ""
        try:
            node.declare_parameters(
                "", [(s.name, self._ros_default(s), descriptor(s)) for s in specs]
            )
        except InvalidParameterValueException as exc:
            raise ParamError(self.last_reason or str(exc)) from exc
        except InvalidParameterTypeException as exc:
            text = str(exc.args[0]) if exc.args else str(exc)
            name = text.rsplit(": ", 1)[-1]
            want = self._specs[name].type.value if name in self._specs else "?"
            raise ParamError(
                f"{name}: wrong type, expected {want} ({text.rsplit(': ', 1)[0]}; write doubles "
                "with a decimal point)"
            ) from exc
        self._declaring = False
        unknown = unknown_overrides(node, specs)
        if unknown:
            raise ParamError(f"unknown parameter(s): {', '.join(unknown)}")
        self.values = {n: plain(node.get_parameter(n).value) for n in self._specs}
        self.config = build(self.values)

    @staticmethod
    def _ros_default(spec: ParamSpec) -> Any:
        return spec.default

    def _on_set(self, changes: list[Parameter]) -> SetParametersResult:
        try:
            ours = [p for p in changes if p.name in self._specs]
            for p in ours:
                if p.type_ == Parameter.Type.NOT_SET:
                    raise ParamError(f"{p.name}: cannot be undeclared")
                self._specs[p.name].check(plain(p.value))
            if self._declaring or not ours:
                return SetParametersResult(successful=True)
            new_values = dict(self.values)
            new_values.update({p.name: plain(p.value) for p in ours})
            cfg = self._build(new_values)
        except ParamError as exc:
            self.last_reason = str(exc)
            return SetParametersResult(successful=False, reason=str(exc))
        names = [p.name for p in ours]
        self.values = new_values
        self.config = cfg
        self._apply(cfg, names)
        return SetParametersResult(successful=True)


@dataclass(slots=True)
class Sample:
    """One accepted joint-state sample, in ``joints`` order."""

    stamp_ns: int
    q: tuple[float, float]
    qd: tuple[float, float]
    rx_ns: int


def stamp_ns(msg: JointState) -> int:
    """Header stamp of ``msg`` in integer nanoseconds."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def set_stamp(msg: Any, t_ns: int) -> None:
    """Write integer nanoseconds into ``msg.header.stamp``."""
    msg.header.stamp.sec = t_ns // 1_000_000_000
    msg.header.stamp.nanosec = t_ns % 1_000_000_000


class ControllerNode(Node):
    """The ``arm2dof_controller`` node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.controller: Controller | None = None
        self._binding = ParamBinding(
            self, params.controller_params(), params.controller_config, self._reconfigure
        )
        cfg: ControllerNodeConfig = self._binding.config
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

        self.pub_effort = self.create_publisher(
            Float64MultiArray, "effort_controller/commands", QOS
        )
        self.pub_command = self.create_publisher(JointState, "~/command", QOS)
        self.pub_current = self.create_publisher(Float64MultiArray, "~/current_commands", QOS)
        self.pub_reference = self.create_publisher(JointState, "~/reference", QOS)
        self.pub_state = self.create_publisher(Float64MultiArray, "~/state", QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", QOS)
        self.sub = self.create_subscription(
            JointState, "joint_states", self._on_joint_state, SUB_QOS
        )

        self._state_layout = MultiArrayDimension(
            label=",".join(STATE_LABELS), size=len(STATE_LABELS), stride=len(STATE_LABELS)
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
        self._msg_state = Float64MultiArray()
        self._msg_state.layout.dim = [self._state_layout]
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg.rate_hz > 0.0:
            self._period = 1.0 / cfg.rate_hz
            self.timer = self.create_timer(self._period, self._on_timer, clock=steady)
        else:
            self._period = 0.0
            watch = min(0.01, cfg.input_timeout / 4.0)
            self.timer = self.create_timer(watch, self._check_stale)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        mode = f"{cfg.rate_hz:g} Hz timer" if cfg.rate_hz > 0 else "every new sample"
        self.get_logger().info(
            f"law {self.controller.law_name}, stepping on {mode}, joints {list(self.joints)}"
        )

    # ---------------------------------------------------------------- parameters
    def _reconfigure(self, cfg: ControllerNodeConfig, names: list[str]) -> None:
        old = self.cfg
        self.cfg = cfg
        if self.controller is not None and cfg.core != old.core:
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
        st = stamp_ns(msg)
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
        assert self.controller is not None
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
        assert sample is not None and self.controller is not None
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
        assert self.controller is not None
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

    def _publish_diagnostics(self) -> None:
        vals = self.diagnostic_values()
        if self.stale:
            level, message = DiagnosticStatus.ERROR, "input stale: safe torque"
        elif sum(self.rejected.values()) or self.overruns:
            level, message = DiagnosticStatus.WARN, "running; inputs rejected or overruns"
        elif self._latest is None:
            level, message = DiagnosticStatus.WARN, "waiting for /joint_states"
        else:
            level, message = DiagnosticStatus.OK, "running"
        status = DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: control loop",
            message=message,
            hardware_id="arm2dof",
            values=[KeyValue(key=k, value=v) for k, v in vals.items()],
        )
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


def make_executor(name: str) -> Any:
    """``single`` -> SingleThreadedExecutor, ``events`` -> rclpy's experimental EventsExecutor."""
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def spin_once(executor: Any, timeout: float) -> bool:
    """One spin bounded by ``timeout`` s; False once the context is shut down.

    A SIGINT/SIGTERM shuts the context down asynchronously, so a callback running at that
    moment may fail to publish; that error is the shutdown, not a fault.
    """
    try:
        executor.spin_once(timeout_sec=timeout)
    except ExternalShutdownException:
        return False
    except Exception:
        if rclpy.ok():
            raise
        return False
    return rclpy.ok()


def spin(node: Node, executor_name: str, until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` until shutdown (or ``until()``); every spin has a finite timeout."""
    ex = make_executor(executor_name)
    ex.add_node(node)
    try:
        while not (until is not None and until()) and spin_once(ex, 0.1):
            pass
    finally:
        ex.remove_node(node)
        ex.shutdown()


def shutdown() -> None:
    """``rclpy.try_shutdown()``, tolerating the race with a signal handler that shut the
    context down between its ``ok()`` check and its ``shutdown()`` (RCLError "rcl_shutdown
    already called")."""
    try:
        rclpy.try_shutdown()
    except RuntimeError:
        if rclpy.ok():
            raise


def fail(node_name: str, exc: BaseException, what: str = "parameters") -> int:
    """Print a one-line startup error and return the exit code (2)."""
    msg = " ".join(str(exc).split())
    print(f"{node_name}: bad {what}: {msg}", file=sys.stderr)
    return 2


def init(node_name: str, args: list[str] | None) -> bool:
    """``rclpy.init``; on bad ``--ros-args`` print one line and return False."""
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rclpy raises RCLError subclasses for bad arguments
        fail(node_name, exc, "arguments")
        return False
    return True


def main(args: list[str] | None = None) -> int:
    """Entry point of ``controller_node`` (accepts ``--ros-args``)."""
    if not init(NODE_NAME, args):
        return 2
    node: ControllerNode | None = None
    try:
        node = ControllerNode()
        spin(node, node.cfg.executor)
    except (ParamError, ParameterException) as exc:
        return fail(NODE_NAME, exc)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # else: SIGINT/SIGTERM shut the context down under a publish; a clean stop.
    finally:
        if node is not None:
            node.destroy_node()
        shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
