"""live_node as a process over DDS (loopback), read by a Foxglove WebSocket client on 127.0.0.1.

The client follows the Foxglove WebSocket protocol (ws-protocol's spec; the SDK's current
subprotocol ``foxglove.sdk.v1``): it reads ``serverInfo`` and ``advertise``, subscribes to
channels, and decodes ``Message Data`` frames (opcode 0x01, uint32 subscription id, uint64
log time, payload) with the advertised schemas: protobuf through the advertised
FileDescriptorSet, JSON as JSON.
"""

from __future__ import annotations

import base64
import json
import math
import re
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("foxglove")
pytest.importorskip("websockets")

import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.json_format import MessageToDict
from rosproc import Nodes, Probe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from websockets.sync.client import connect as ws_connect

from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis import live_view
from arm2dof_control.apps.processes import Process
from arm2dof_control.core import controller_params as params
from arm2dof_control.core.laws import law_names
from arm2dof_control.core.model import ArmParams

pytestmark = pytest.mark.ros
SUBPROTOCOL = "foxglove.sdk.v1"
CONFIG = Path(__file__).resolve().parents[2] / "config"
SCENARIO, SMC = CONFIG / "sim_default.yaml", CONFIG / "smc.yaml"
ALL = (
    live_view.JOINT_STATES,
    live_view.REFERENCE,
    live_view.COMMANDS,
    live_view.TF,
    live_view.SCENE,
    live_view.STATE,
    live_view.LAW,
    live_view.TORQUE,
    live_view.DIAGNOSTICS,
)


class FoxgloveClient:
    """A minimal Foxglove WebSocket client (the test's independent reader of the protocol)."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        assert ws.subprotocol == SUBPROTOCOL
        self.info = json.loads(self.ws.recv(timeout=10))
        assert self.info["op"] == "serverInfo", self.info
        self.channels: dict[str, dict[str, Any]] = {}
        self.by_sub: dict[int, str] = {}
        self.messages: dict[str, list[tuple[int, Any]]] = {}
        self._classes: dict[str, Any] = {}

    def pump_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        """Read frames until ``pred()`` or ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not pred():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                frame = self.ws.recv(timeout=min(left, 0.5))
            except TimeoutError:
                continue
            self._handle(frame)
        return True

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
            return
        if frame[0] != 0x01:  # only Message Data is expected (no time capability)
            return
        sub, log_time = struct.unpack_from("<IQ", frame, 1)
        topic = self.by_sub[sub]
        self.messages.setdefault(topic, []).append((log_time, self.decode(topic, frame[13:])))

    def decode(self, topic: str, payload: bytes) -> Any:
        ch = self.channels[topic]
        if ch["encoding"] == "json":
            return json.loads(payload)
        assert ch["encoding"] == "protobuf" and ch["schemaEncoding"] == "protobuf", ch
        cls = self._classes.get(topic)
        if cls is None:
            fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for f in fds.file:  # dependencies come first in the set
                pool.Add(f)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))
            self._classes[topic] = cls
        return MessageToDict(cls.FromString(payload), preserving_proto_field_name=True)

    def subscribe(self, topics: tuple[str, ...], timeout: float = 10.0) -> None:
        assert self.pump_until(lambda: all(t in self.channels for t in topics), timeout), sorted(
            self.channels
        )
        subs = []
        for k, t in enumerate(topics, start=len(self.by_sub) + 1):
            self.by_sub[k] = t
            subs.append({"id": k, "channelId": self.channels[t]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def got(self, topic: str, pred: Callable[[Any], bool] = lambda m: True) -> list[Any]:
        return [m for _, m in self.messages.get(topic, []) if pred(m)]


def connect(port: int) -> Any:
    """A WebSocket connection to the server on loopback, offering the SDK's subprotocol."""
    url = f"ws://127.0.0.1:{port}"
    protocols: list[Any] = [SUBPROTOCOL]
    return ws_connect(url, subprotocols=protocols, open_timeout=10, max_size=None)


def start_live(nodes: Nodes, *ros_args: str) -> tuple[Process, int]:
    """Start live_node on a free loopback port; return it and the port it logged."""
    proc = nodes.node("arm2dof_control.nodes.live_node", "-p", "port:=0", *ros_args, name="live")
    proc.wait_ready(log_line="serving Foxglove WebSocket on ws://127.0.0.1:", timeout=30)
    m = re.search(r"ws://127\.0\.0\.1:(\d+) ", proc.output())
    assert m is not None, proc.output()
    return proc, int(m.group(1))


def about_y(a: float) -> dict[str, float]:
    """A rotation about +y as MessageToDict gives it (zero fields are omitted)."""
    out = {"y": math.sin(a / 2), "w": math.cos(a / 2)}
    return {k: v for k, v in out.items() if v != 0.0}


def transforms(msg: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {t["child_frame_id"]: t for t in msg["transforms"]}


def test_probe_messages_arrive_decoded_with_frames_and_law(nodes: Nodes, probe: Probe) -> None:
    proc, port = start_live(nodes, "-p", "max_rate_hz:=0.0", "-p", "controller:=not_here")
    with connect(port) as ws:
        client = FoxgloveClient(ws)
        assert client.info["name"] == "arm2dof"
        client.subscribe(ALL)
        ch = client.channels
        assert (ch[live_view.JOINT_STATES]["schemaName"], ch[live_view.TF]["schemaName"]) == (
            "foxglove.JointStates",
            "foxglove.FrameTransforms",
        )
        assert ch[live_view.STATE]["schemaName"] == "arm2dof.ControllerState"
        pubs = {
            "js": probe.publisher(JointState, ifc.JOINT_STATES.path),
            "ref": probe.publisher(JointState, ifc.REFERENCE.path),
            "eff": probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path),
            "state": probe.publisher(Float64MultiArray, ifc.STATE.path),
            "diag": probe.publisher(DiagnosticArray, ifc.DIAGNOSTICS.path),
        }
        assert probe.spin_until(
            lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 20.0
        ), proc.output()
        ref = JointState(name=["elbow", "shoulder"], position=[0.2, -0.4], velocity=[0.0, 0.1])
        js = JointState(
            name=list(ifc.DEFAULT_JOINTS),
            position=[0.3, -0.6],
            velocity=[0.5, -0.25],
            effort=[1.25, -0.75],
        )
        js.header.stamp.sec, js.header.stamp.nanosec = 12, 345
        row = [0.0] * len(ifc.STATE_LABELS)
        row[ifc.STATE_LABELS.index("e1")] = 0.01
        row[ifc.STATE_LABELS.index("law_id")] = 2.0
        state = Float64MultiArray(data=row)
        eff = Float64MultiArray(data=[1.5, -0.5])
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN,
            name="probe: test",
            message="m",
            hardware_id="hw",
            values=[KeyValue(key="k", value="v")],
        )
        diag = DiagnosticArray(status=[status])

        def complete() -> bool:
            tf = client.got(live_view.TF, lambda m: "ref_link1" in transforms(m))
            return bool(
                tf
                and client.got(live_view.LAW)
                and client.got(live_view.DIAGNOSTICS)
                and client.got(live_view.TORQUE)
                and client.got(live_view.SCENE)
            )

        for _ in range(100):  # best effort: send again until everything arrived
            for key, msg in (
                ("ref", ref),
                ("js", js),
                ("state", state),
                ("eff", eff),
                ("diag", diag),
            ):
                pubs[key].publish(msg)
            probe.spin_for(0.02)
            if client.pump_until(complete, 0.1):
                break
        assert complete(), (sorted(client.messages), proc.output())

        joints = client.got(live_view.JOINT_STATES)[0]
        assert joints["timestamp"] == "1970-01-01T00:00:12.000000345Z"  # the header stamp
        assert joints["joints"] == [
            {"name": "shoulder", "position": 0.3, "velocity": 0.5, "effort": 1.25},
            {"name": "elbow", "position": -0.6, "velocity": -0.25, "effort": -0.75},
        ]
        reference = client.got(live_view.REFERENCE)[0]["joints"]
        assert [(j["name"], j["position"]) for j in reference] == [
            ("shoulder", -0.4),
            ("elbow", 0.2),
        ]
        frames = transforms(client.got(live_view.TF, lambda m: "ref_link1" in transforms(m))[0])
        l1 = ArmParams().l1  # no controller to read: the default model
        assert frames["link1"]["parent_frame_id"] == "base_link"
        assert frames["link1"]["rotation"] == pytest.approx(about_y(0.3), rel=1e-15)
        assert frames["link2"]["rotation"] == pytest.approx(about_y(-0.6), rel=1e-15)
        assert frames["link2"]["translation"] == {"z": l1}
        assert frames["ref_link1"]["rotation"] == pytest.approx(about_y(-0.4), rel=1e-15)
        assert frames["ref_link2"]["rotation"] == pytest.approx(about_y(0.2), rel=1e-15)
        assert client.got(live_view.STATE)[0]["e1"] == 0.01
        law = client.got(live_view.LAW)[0]
        assert (law["law"], law["law_id"], law["requested"]) == (law_names()[1], 2, "")
        assert client.got(live_view.TORQUE)[0] == {
            "tau": [1.5, -0.5],
            "upper": [None, None],
            "lower": [None, None],
        }
        commands = client.got(live_view.COMMANDS)[0]["joints"]
        assert [j["effort"] for j in commands] == [1.5, -0.5]
        diag_out = client.got(live_view.DIAGNOSTICS)[0]["status"][0]
        assert (diag_out["level"], diag_out["name"], diag_out["values"]) == (
            1,
            "probe: test",
            [{"key": "k", "value": "v"}],
        )
        scene = client.got(live_view.SCENE)[0]["entities"]
        assert {e["frame_id"] for e in scene} == {
            "link1",
            "link2",
            "tip",
            "ref_link1",
            "ref_link2",
            "ref_tip",
        }
    assert proc.stop() == 0
    assert re.search(r"forwarded joint_states [1-9]", proc.output()), proc.output()


def _controller_cfg(*overrides: tuple[str, Any]) -> params.ControllerNodeConfig:
    """The controller's configuration from the files it is started with (and overrides)."""
    values: dict[str, Any] = {}
    for f in (SCENARIO, SMC):
        values.update(yaml.safe_load(f.read_text())[ifc.CONTROLLER_NODE]["ros__parameters"])
    values.update(overrides)
    return params.controller_config(values)


def test_a_lockstep_run_is_served_with_the_controllers_bounds_and_law(
    nodes: Nodes, probe: Probe
) -> None:
    limit = "torque_limit:=[5.0, 4.0]"
    nodes.controller(
        "--params-file",
        str(SCENARIO),
        "--params-file",
        str(SMC),
        "-p",
        "rate_hz:=0.0",
        "-p",
        "use_sim_time:=true",
        "-p",
        limit,
    )
    proc, port = start_live(nodes)
    with connect(port) as ws:
        client = FoxgloveClient(ws)
        client.subscribe(ALL)
        nodes.sim(
            "--params-file",
            str(SCENARIO),
            "-p",
            "mode:=lockstep",
            "-p",
            "duration:=120.0",
            "-p",
            "start_subscribers:=2",
        )
        cfg = _controller_cfg(("torque_limit", [5.0, 4.0]))
        bounds = list(live_view.torque_limits(cfg.core))
        assert bounds == [5.0, 4.0]

        def torque_has(upper: list[float]) -> Callable[[], bool]:
            return lambda: bool(client.got(live_view.TORQUE, lambda m: m["upper"] == upper))

        t0 = time.monotonic()
        assert client.pump_until(torque_has(bounds), 60.0), (
            sorted(client.messages),
            proc.output(),
            nodes.logs(),
        )
        n0 = len(client.got(live_view.JOINT_STATES))
        client.pump_until(lambda: False, 2.0)  # two more seconds of the stream
        rate = (len(client.got(live_view.JOINT_STATES)) - n0) / 2.0
        assert 5.0 < rate <= 60.0, rate  # max_rate_hz 50 per topic, lockstep runs far faster
        law = client.got(live_view.LAW)[-1]
        assert (law["law"], law["requested"]) == ("smc", "smc")
        names = {s["name"] for d in client.got(live_view.DIAGNOSTICS) for s in d["status"]}
        assert {"arm2dof_controller: control loop", "arm2dof_sim: simulator"} <= names, names

        # A transform and a joint state logged together agree; link2 sits at the model's L1.
        by_time = dict(client.messages[live_view.JOINT_STATES])
        pairs = [(by_time[t], m) for t, m in client.messages[live_view.TF] if t in by_time]
        assert pairs
        js, tf = pairs[-1]
        q1, q2 = (j["position"] for j in js["joints"])
        # (Hall-quantised: a joint near 0 reads exactly 0.0; both at once would be a stuck view.)
        assert abs(q1) < 1.0 and abs(q2) < 1.0 and (q1, q2) != (0.0, 0.0)
        frames = transforms(tf)
        assert frames["link1"]["rotation"] == pytest.approx(about_y(q1), rel=1e-15)
        assert frames["link2"]["rotation"] == pytest.approx(about_y(q2), rel=1e-15)
        assert frames["link2"]["translation"] == {"z": cfg.core.law.model.l1}
        assert "ref_link1" in frames

        # Live changes reach the view through /parameter_events.
        results = probe.set_parameters(
            f"/{ifc.CONTROLLER_NODE}", {"torque_limit": [4.5, 3.5], "controller": "nismc"}
        )
        assert all(r.successful for r in results), results
        assert client.pump_until(torque_has([4.5, 3.5]), 20.0), proc.output()
        assert client.pump_until(
            lambda: bool(client.got(live_view.LAW, lambda m: m["law"] == "nismc")), 20.0
        ), proc.output()
        assert client.got(live_view.LAW)[-1]["requested"] == "nismc"
        print(
            f"lockstep served: first bounds after {time.monotonic() - t0:.1f} s, "
            f"{rate:.0f} joint states/s to Foxglove"
        )
    assert proc.stop() == 0


def test_the_drive_nodes_law_is_read_with_internal_control(nodes: Nodes) -> None:
    # bringup live:=true with internal control: the parameters are the drive node's, which
    # declares the controller core's but not controller_node's own (rate_hz, autostart, ...).
    pytest.importorskip("can")
    nodes.node("arm2dof_control.nodes.drive_node", "-p", "controller:=hnismc", name="drive")
    proc, _ = start_live(nodes, "-p", f"controller:={ifc.DRIVE_NODE}")
    proc.wait_ready(log_line=f"read /{ifc.DRIVE_NODE}: law hnismc,", timeout=60)
    assert proc.stop() == 0


def test_a_busy_port_is_one_line_and_exit_2(nodes: Nodes) -> None:
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = nodes.node("arm2dof_control.nodes.live_node", "-p", f"port:={port}", name="live")
        assert proc.wait(60.0) == 2, proc.output()
    lines = [ln for ln in proc.output().splitlines() if ln.strip()]
    assert lines[-1].startswith(
        f"arm2dof_live: cannot serve Foxglove WebSocket on 127.0.0.1:{port}"
    )
    assert "Traceback" not in proc.output()
