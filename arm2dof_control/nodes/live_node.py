"""ROS 2 node ``arm2dof_live`` (``arm2dof live``, ``live_node``): a run, live in Foxglove.

Subscribes (best effort, so a viewer never blocks a publisher) to ``/joint_states``,
``~/reference``, ``/effort_controller/commands``, the controller's ``~/state`` and
``/diagnostics``, and serves them with the Foxglove SDK's WebSocket server (bound to
``host``, 127.0.0.1 by default): joint states, reference and commands as
``foxglove.JointStates``, the arm's pose as ``foxglove.FrameTransforms`` on ``/tf`` (from
the model's kinematics, :func:`arm2dof_control.analysis.live_view.arm_transforms`) with its links
drawn on ``/arm2dof/scene`` (``foxglove.SceneUpdate``), ``~/state``, the active law, the torque
with its bounds and the diagnostics as JSON with JSON schemas
(:mod:`arm2dof_control.analysis.live_view`).
The link lengths, the torque bounds and the requested law are the controller's parameters,
read over its parameter services and followed on ``/parameter_events``.

Every Foxglove message is logged at the node's clock when it arrives (wall clock, or sim
time with ``use_sim_time``); the transforms carry that time too, the joint states their ROS
header stamp. Joint-rate topics are thinned to ``max_rate_hz`` per topic (steady clock); a
topic nobody subscribed to in Foxglove is not even deserialised.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from typing import Any

import foxglove
from diagnostic_msgs.msg import DiagnosticArray
from foxglove.channels import FrameTransformsChannel, JointStatesChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    JointState,
    JointStates,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)
from rcl_interfaces.msg import ParameterEvent
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_parameter_events
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState as RosJointState
from std_msgs.msg import Float64MultiArray

from arm2dof_control import ros, schema
from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis import live_view
from arm2dof_control.analysis.live_view import LiveConfig
from arm2dof_control.core import controller_params as params
from arm2dof_control.core.controller import ControllerConfig
from arm2dof_control.core.model import ArmParams

#: Subscriptions of the viewer: best effort, shallow (it shows the latest; no backpressure).
VIEW_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
#: Period of the slow work: scene, law repeat, reading the controller's parameters, s.
SLOW_PERIOD = 1.0
_LINK_RADIUS = 0.02
#: Where ``law_id``, ``switch_count`` and ``t`` sit in a ``~/state`` row.
_LAW_FIELDS = tuple(ifc.STATE_LABELS.index(k) for k in ("law_id", "switch_count", "t"))
_ARM_COLORS = {
    "": Color(r=0.3, g=0.6, b=0.9, a=1.0),
    live_view.REFERENCE_PREFIX: Color(r=0.96, g=0.47, b=0.3, a=0.45),
}


def _stamp(ns: int) -> Timestamp:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return Timestamp(sec, nsec)


#: The SDK's channel class of each schema of ``live_view.PROTOBUF_SCHEMAS``.
_PROTOBUF_CHANNELS: dict[str, Any] = {
    "foxglove.JointStates": JointStatesChannel,
    "foxglove.FrameTransforms": FrameTransformsChannel,
    "foxglove.SceneUpdate": SceneUpdateChannel,
}


def _protobuf_channel(topic: str) -> Any:
    return _PROTOBUF_CHANNELS[live_view.PROTOBUF_SCHEMAS[topic]](topic)


def _json_channel(topic: str) -> foxglove.Channel:
    name, body = live_view.json_schemas()[topic]
    data = json.dumps(body).encode()
    return foxglove.Channel(
        topic,
        schema=foxglove.Schema(name=name, encoding="jsonschema", data=data),
        message_encoding="json",
    )


def _level(raw: Any) -> int:
    """A DiagnosticStatus level (rclpy gives a one-byte ``bytes``) as an int."""
    return int.from_bytes(raw, "little") if isinstance(raw, bytes) else int(raw)


class LiveNode(Node):
    """The ``arm2dof_live`` node (see the module docstring); ``close()`` stops the server."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(ifc.LIVE_NODE, **kwargs)
        self._binding = ros.ParamBinding(self, live_view.live_params(), live_view.live_config)
        cfg: LiveConfig = self._binding.config
        self.cfg = cfg
        # What the controller's parameters say (defaults until they are read).
        self.arm = ArmParams()
        self.limits: tuple[float, float] | None = None
        self.requested: str | None = None
        self._controller_values: dict[str, Any] = {}
        # The controller core's parameters: what controller_node and the drive node (internal
        # control) both declare (GetParameters answers nothing if one name is undeclared).
        self._controller_names = [s.name for s in schema.specs(ControllerConfig())]
        name = cfg.controller
        self._controller_fqn = (
            name if name.startswith("/") else (f"{self.get_namespace().rstrip('/')}/{name}")
        )
        try:
            self.server = foxglove.start_server(name="arm2dof", host=cfg.host, port=cfg.port)
        except (RuntimeError, ValueError, OSError) as exc:
            raise ros.StartupError(
                f"cannot serve Foxglove WebSocket on {cfg.host}:{cfg.port}: {exc}"
            ) from None
        self.ch_joints = _protobuf_channel(live_view.JOINT_STATES)
        self.ch_reference = _protobuf_channel(live_view.REFERENCE)
        self.ch_commands = _protobuf_channel(live_view.COMMANDS)
        self.ch_tf = _protobuf_channel(live_view.TF)
        self.ch_scene = _protobuf_channel(live_view.SCENE)
        self.ch_state = _json_channel(live_view.STATE)
        self.ch_law = _json_channel(live_view.LAW)
        self.ch_torque = _json_channel(live_view.TORQUE)
        self.ch_diagnostics = _json_channel(live_view.DIAGNOSTICS)
        self._q_ref: list[float] | None = None
        self._law: dict[str, Any] | None = None
        self.forwarded = dict.fromkeys(("joint_states", "reference", "commands", "state"), 0)
        self._throttles = {k: live_view.Throttle(cfg.max_rate_hz) for k in self.forwarded}

        sub = self.create_subscription
        sub(RosJointState, ifc.JOINT_STATES.name, self._on_joint_states, VIEW_QOS, raw=True)
        sub(RosJointState, ifc.REFERENCE.name, self._on_reference, VIEW_QOS, raw=True)
        sub(Float64MultiArray, ifc.EFFORT_COMMANDS.name, self._on_commands, VIEW_QOS, raw=True)
        sub(Float64MultiArray, ifc.STATE.name, self._on_state, VIEW_QOS, raw=True)
        sub(DiagnosticArray, ifc.DIAGNOSTICS.name, self._on_diagnostics, VIEW_QOS)
        sub(
            ParameterEvent,
            "/parameter_events",
            self._on_parameter_event,
            qos_profile_parameter_events,
        )
        self._params_client = self.create_client(
            GetParameters, f"{self._controller_fqn}/get_parameters"
        )
        self._params_pending = False
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.create_timer(SLOW_PERIOD, self._slow, clock=steady)
        rate = (
            f"at most {cfg.max_rate_hz:g} msg/s per joint-rate topic"
            if cfg.max_rate_hz > 0
            else "every message"
        )
        self.get_logger().info(
            f"serving Foxglove WebSocket on ws://{cfg.host}:{self.server.port} "
            f"({rate}; controller "
            f"{self._controller_fqn}); Foxglove layout: {live_view.layout_path()}"
        )

    # ---------------------------------------------------------------- helpers
    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _take(self, key: str, *channels: Any) -> bool:
        """True if a message of ``key`` is to be forwarded now (someone listens, not too soon)."""
        if not any(c.has_sinks() for c in channels):
            return False
        if not self._throttles[key].due(time.monotonic_ns()):
            return False
        self.forwarded[key] += 1
        return True

    def _joint_states(self, msg: RosJointState) -> JointStates:
        joints, names = self.cfg.joints, list(msg.name)
        pos = live_view.by_joint(names, msg.position, joints)
        vel = live_view.by_joint(names, msg.velocity, joints)
        eff = live_view.by_joint(names, msg.effort, joints)
        return JointStates(
            timestamp=_stamp(ros.stamp_ns(msg)),
            joints=[
                JointState(name=j, position=p, velocity=v, effort=e)
                for j, p, v, e in zip(joints, pos, vel, eff, strict=True)
            ],
        )

    def _transforms(self, q: Sequence[float], now_ns: int) -> FrameTransforms:
        arms = [live_view.arm_transforms(self.arm, q, self.cfg.base_frame)]
        if self.cfg.reference_arm and self._q_ref is not None:
            arms.append(
                live_view.arm_transforms(
                    self.arm, self._q_ref, self.cfg.base_frame, live_view.REFERENCE_PREFIX
                )
            )
        ts = _stamp(now_ns)
        return FrameTransforms(
            transforms=[
                FrameTransform(
                    timestamp=ts,
                    parent_frame_id=t.parent,
                    child_frame_id=t.child,
                    translation=Vector3(
                        x=t.translation[0], y=t.translation[1], z=t.translation[2]
                    ),
                    rotation=Quaternion(
                        x=t.rotation[0], y=t.rotation[1], z=t.rotation[2], w=t.rotation[3]
                    ),
                )
                for arm in arms
                for t in arm
            ]
        )

    def _scene(self, now_ns: int) -> SceneUpdate:
        """Each link as a cylinder along its frame's z, a sphere at each joint and the tip."""
        ts = _stamp(now_ns)
        prefixes = ["", live_view.REFERENCE_PREFIX] if self.cfg.reference_arm else [""]
        link1, link2, tip = live_view.LINK_FRAMES
        d = 2.0 * _LINK_RADIUS
        entities = []
        for prefix in prefixes:
            color = _ARM_COLORS[prefix]
            ball = SpherePrimitive(
                pose=Pose(), size=Vector3(x=1.5 * d, y=1.5 * d, z=1.5 * d), color=color
            )
            for frame, length in ((link1, self.arm.l1), (link2, self.arm.l2), (tip, 0.0)):
                rod = CylinderPrimitive(
                    pose=Pose(position=Vector3(z=0.5 * length)),
                    size=Vector3(x=d, y=d, z=length),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=color,
                )
                entities.append(
                    SceneEntity(
                        timestamp=ts,
                        frame_id=prefix + frame,
                        id=prefix + frame,
                        frame_locked=True,
                        spheres=[ball],
                        cylinders=[rod] if length > 0.0 else [],
                    )
                )
        return SceneUpdate(entities=entities)

    # ---------------------------------------------------------------- callbacks
    def _on_joint_states(self, raw: bytes) -> None:
        if not self._take("joint_states", self.ch_joints, self.ch_tf):
            return
        msg = deserialize_message(raw, RosJointState)
        now = self._now_ns()
        self.ch_joints.log(self._joint_states(msg), log_time=now)
        q = live_view.by_joint(list(msg.name), msg.position, self.cfg.joints)
        if q[0] is not None and q[1] is not None:
            self.ch_tf.log(self._transforms([q[0], q[1]], now), log_time=now)

    def _on_reference(self, raw: bytes) -> None:
        if not self._take("reference", self.ch_reference, self.ch_tf):
            return
        msg = deserialize_message(raw, RosJointState)
        self.ch_reference.log(self._joint_states(msg), log_time=self._now_ns())
        q = live_view.by_joint(list(msg.name), msg.position, self.cfg.joints)
        if q[0] is not None and q[1] is not None:
            self._q_ref = [q[0], q[1]]

    def _on_commands(self, raw: bytes) -> None:
        if not self._take("commands", self.ch_commands, self.ch_torque):
            return
        tau = [float(x) for x in deserialize_message(raw, Float64MultiArray).data]
        now = self._now_ns()
        joints = [
            JointState(name=j, effort=live_view.finite(t))
            for j, t in zip(self.cfg.joints, tau, strict=False)
        ]
        self.ch_commands.log(JointStates(timestamp=_stamp(now), joints=joints), log_time=now)
        self.ch_torque.log(live_view.torque_payload(tau, self.limits), log_time=now)

    def _on_state(self, raw: bytes) -> None:
        if not self._take("state", self.ch_state, self.ch_law):
            return
        data = list(deserialize_message(raw, Float64MultiArray).data)
        try:
            row = live_view.state_payload(data)
        except ValueError as exc:
            self.get_logger().warning(str(exc), throttle_duration_sec=5.0)
            return
        now = self._now_ns()
        self.ch_state.log(row, log_time=now)
        law_id, switches, t = (data[i] for i in _LAW_FIELDS)
        law = live_view.law_payload(law_id, switches, t, self.requested)
        if self._law is None or law["law"] != self._law["law"]:
            self.ch_law.log(law, log_time=now)
        self._law = law

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        statuses = [
            live_view.Status(
                _level(s.level),
                s.name,
                s.message,
                s.hardware_id,
                tuple((kv.key, kv.value) for kv in s.values),
            )
            for s in msg.status
        ]
        payload = live_view.diagnostics_payload(ros.stamp_ns(msg), statuses)
        self.ch_diagnostics.log(payload, log_time=self._now_ns())

    # ---------------------------------------------------------------- controller parameters
    def _on_parameter_event(self, event: ParameterEvent) -> None:
        if event.node != self._controller_fqn:
            return
        changed = {p.name: p.value for p in [*event.new_parameters, *event.changed_parameters]}
        self._use_controller_values(changed)

    def _request_parameters(self) -> None:
        if self._params_pending or not self._params_client.service_is_ready():
            return
        self._params_pending = True
        future = self._params_client.call_async(
            GetParameters.Request(names=self._controller_names)
        )
        future.add_done_callback(self._on_parameters)

    def _on_parameters(self, future: Any) -> None:
        self._params_pending = False
        result = future.result()
        if result is not None:
            self._use_controller_values(
                dict(zip(self._controller_names, result.values, strict=False))
            )

    def _use_controller_values(self, values: dict[str, Any]) -> None:
        """Merge ParameterValue messages of the controller; rebuild what depends on them."""
        plain = {}
        for name, value in values.items():
            v = parameter_value_to_python(value)
            if name in self._controller_names and v is not None:
                plain[name] = ros.plain(v)
        if not plain:
            return
        merged = {**self._controller_values, **plain}
        try:
            cfg = params.controller_config(merged)
        except ValueError as exc:
            self.get_logger().warning(f"controller parameters not usable: {exc}")
            return
        first = not self._controller_values
        self._controller_values = merged
        self.arm = cfg.core.law.model
        self.limits = live_view.torque_limits(cfg.core)
        self.requested = cfg.core.law.law
        if first:
            self.get_logger().info(
                f"read {self._controller_fqn}: law {self.requested}, links "
                f"{self.arm.l1:g}/{self.arm.l2:g} m, torque bounds "
                f"{self.limits[0]:.4g}/{self.limits[1]:.4g} N m"
            )

    # ---------------------------------------------------------------- slow work
    def _slow(self) -> None:
        if not self._controller_values:
            self._request_parameters()
        now = self._now_ns()
        self.ch_scene.log(self._scene(now), log_time=now)
        if self._law is not None:
            self._law["requested"] = self.requested or ""
            self.ch_law.log(self._law, log_time=now)

    def close(self) -> None:
        """Stop the WebSocket server (idempotent)."""
        if hasattr(self, "server"):
            self.server.stop()


def _run(node: LiveNode, stop: ros.StopFlag) -> int:
    # Raw subscriptions: the single-threaded executor (see recorder_node).
    ros.spin(node, "single", until=stop)
    return 0


def _finish(node: LiveNode) -> None:
    node.close()
    counts = ", ".join(f"{k} {v}" for k, v in node.forwarded.items())
    print(f"{ifc.LIVE_NODE}: forwarded {counts}", file=sys.stderr, flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``live_node`` (accepts ``--ros-args``); 2 on startup errors."""
    return ros.run_node(ifc.LIVE_NODE, args, LiveNode, _run, finish=_finish)


if __name__ == "__main__":
    sys.exit(main())
