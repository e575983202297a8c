"""The sim node as a process: realtime publishing, command inputs, watchdog, startup errors."""

from __future__ import annotations

import importlib.util
import itertools
import math
import py_compile
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosproc import Nodes, Probe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core import urdf
from arm2dof_control.core.transmission import DriveConstants
from arm2dof_control.progress import sim_time_of
from arm2dof_sim.actuator import DriveParams
from arm2dof_sim.sim_params import sim_config

pytestmark = pytest.mark.ros

D = {name: i for i, name in enumerate(ifc.DRIVE_LABELS)}
TPA = DriveConstants().torque_per_amp  # the sim's default drive: 2.7675 N m/A


def stamp(msg: JointState) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def wait_for(probe: Probe, box: list, n: int, timeout: float = 15.0) -> None:
    assert probe.spin_until(lambda: len(box) >= n, timeout), f"{len(box)} < {n} messages"


def test_realtime_publishes_samples_on_the_sensor_grid(nodes: Nodes, probe: Probe) -> None:
    js = probe.collect(JointState, ifc.JOINT_STATES.path)
    true = probe.collect(JointState, ifc.TRUE_JOINT_STATES.path)
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path)
    nodes.sim("-p", "initial.q:=[0.3, -0.2]", "-p", "command_timeout:=.inf")
    wait_for(probe, js, 200)
    wait_for(probe, drive, 5)
    assert all(list(m.name) == list(ifc.DEFAULT_JOINTS) for m in js)
    # The default frame_id; no command yet: set-point 0, so only the back EMF of the
    # falling arm drives a small current (the PI loop holds it near 0).
    assert all(m.header.frame_id == ifc.BASE_FRAME for m in (*js, *true))
    small = 0.01 * DriveConstants().max_torque  # 1% of the torque at the current limit
    assert all(len(m.effort) == 2 and max(map(abs, m.effort)) < small for m in js)
    stamps = [stamp(m) for m in js]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    # Every stamp is t_start + a whole number of 1 ms sensor periods.
    assert all((s - stamps[0]) % 1_000_000 == 0 for s in stamps)
    assert {stamp(m) for m in true[: len(js)]} <= set(stamps)
    assert drive[0].layout.dim[0].label == ",".join(ifc.DRIVE_LABELS)
    # No command yet: zero set-points; the unactuated arm falls under gravity from q0.
    assert all(m.data[D["setpoint1"]] == 0.0 for m in drive)
    # (q0 = 0.3 rad from the upward vertical: gravity beats Coulomb friction, q1 grows.)
    q1 = [m.position[0] for m in true]
    assert 0.3 <= q1[0] < q1[-1] < 0.6
    assert all(b >= a for a, b in itertools.pairwise(q1))
    hall_step = 2 * math.pi / (48 * 100)
    k = js[0].position[0] / hall_step
    assert k == pytest.approx(round(k), abs=1e-6)  # Hall-quantised angle


def test_robot_description_reaches_a_late_subscriber_with_the_plants_parameters(
    nodes: Nodes, probe: Probe
) -> None:
    import xml.etree.ElementTree as ET

    import pinocchio as pin
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    nodes.sim("-p", "plant.l1:=0.45", "-p", "plant.m2:=1.25", "-p", "start_subscribers:=0")
    # The node published its description at start; a second later it has sent diagnostics.
    assert probe.spin_until(lambda: len(diag) >= 1, 15.0)
    box: list[String] = []
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    probe.node.create_subscription(String, ifc.ROBOT_DESCRIPTION.path, box.append, latched)
    assert probe.spin_until(lambda: len(box) >= 1, 10.0), "no latched /robot_description"
    probe.spin_for(0.3)
    assert len(box) == 1  # once
    text = box[0].data
    cfg = sim_config({"plant.l1": 0.45, "plant.m2": 1.25, "start_subscribers": 0})
    assert text == cfg.robot_description()
    m = pin.buildModelFromXML(text)
    assert m.jointPlacements[2].translation[2] == 0.45  # the elbow at L1
    assert m.inertias[2].mass == 1.25
    armature = {
        float(e.get("value") or "nan")
        for e in ET.fromstring(text).iter(f"{{{urdf.NAMESPACE}}}armature")
    }
    assert armature == {DriveParams().reflected_inertia}  # the true plant's rotor inertia


@pytest.mark.parametrize(
    ("command_input", "topic"),
    [
        ("effort", ifc.EFFORT_COMMANDS.path),
        ("command", ifc.COMMAND.path),
        ("current", ifc.CURRENT_COMMANDS.path),
    ],
)
def test_command_inputs_set_the_drive_and_the_watchdog_clears_them(
    nodes: Nodes, probe: Probe, command_input: str, topic: str
) -> None:
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path)
    nodes.sim(
        "-p", f"command_input:={command_input}", "-p", "command_timeout:=0.2",
        "-p", "start_subscribers:=0",
    )  # fmt: skip
    msg_type = JointState if command_input == "command" else Float64MultiArray
    pub = probe.publisher(msg_type, topic)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 1 and len(drive) > 0, 15.0)
    value = [1.0, -0.5]  # N m, or A for current
    for _ in range(15):  # 15 commands 10 ms apart: well inside the 0.2 s watchdog
        if msg_type is JointState:
            names = list(reversed(ifc.DEFAULT_JOINTS))
            pub.publish(JointState(name=names, effort=value[::-1]))
        else:
            pub.publish(Float64MultiArray(data=value))
        probe.spin_for(0.01)
    t_sent = drive[-1].data[D["t"]]  # sim time when the last command was sent
    expected = value if command_input == "current" else [v / TPA for v in value]
    active = [m for m in drive if m.data[D["setpoint1"]] != 0.0]
    assert active, "commands never reached the drive"
    assert active[-1].data[D["setpoint1"]] == pytest.approx(expected[0], rel=1e-12)
    assert active[-1].data[D["setpoint2"]] == pytest.approx(expected[1], rel=1e-12)
    assert all(m.data[D["watchdog_tripped"]] == 0.0 for m in active)
    # Silence: the drive's watchdog zeroes the set-points command_timeout (0.2 s) of sim
    # time after the last command; +-50 ms for delivery and the probe's view of "now".
    assert probe.spin_until(lambda: drive[-1].data[D["watchdog_tripped"]] == 1.0, 5.0)
    after = drive[drive.index(active[-1]) :]
    tripped = next(m for m in after if m.data[D["watchdog_tripped"]] == 1.0)
    assert tripped.data[D["setpoint1"]] == 0.0 and tripped.data[D["setpoint2"]] == 0.0
    assert 0.15 <= tripped.data[D["t"]] - t_sent <= 0.25


def test_joint_states_effort_is_the_measured_torque_in_frame_id(
    nodes: Nodes, probe: Probe
) -> None:
    js = probe.collect(JointState, ifc.JOINT_STATES.path)
    true = probe.collect(JointState, ifc.TRUE_JOINT_STATES.path)
    nodes.sim("-p", "command_timeout:=.inf", "-p", "frame_id:=arm_base")
    pub = probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 1 and len(js) > 0, 15.0)
    probe.spin_for(0.5)  # the sim's reader must match our writer too (volatile QoS)
    tau = [1.5, -0.8]  # N m, well inside the current limit (5 A = 13.8 N m)
    pub.publish(Float64MultiArray(data=tau))
    assert probe.spin_until(lambda: js[-1].effort[0] != 0.0, 5.0)
    n = len(js)
    wait_for(probe, js, n + 100)  # 100 ms more: the 50 us current loop has long settled
    assert all(m.header.frame_id == "arm_base" for m in (*js, *true))
    assert all(len(m.effort) == 2 and all(map(math.isfinite, m.effort)) for m in js)
    late = js[n + 20 :]
    for i in (0, 1):
        # The command's sign and nearly its magnitude: the PI current loop lags the rising
        # back EMF of the accelerating arm by a few per cent (5% and 12% here), never more.
        assert all(0.8 <= m.effort[i] / tau[i] <= 1.0 for m in late), i
    by_stamp = {stamp(m): list(m.effort) for m in true}
    assert all(list(m.effort) == by_stamp[stamp(m)] for m in late if stamp(m) in by_stamp)


def test_bad_commands_are_rejected_and_counted(nodes: Nodes, probe: Probe) -> None:
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    nodes.sim("-p", "command_timeout:=.inf", "-p", "start_subscribers:=0")
    pub = probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 1 and len(drive) > 0, 15.0)
    probe.spin_for(0.5)  # the sim's reader must match our writer too (volatile QoS)
    pub.publish(Float64MultiArray(data=[2.0, 1.0]))
    assert probe.spin_until(lambda: drive[-1].data[D["setpoint1"]] != 0.0, 5.0)
    for bad in ([math.nan, 1.0], [1.0, math.inf], [1.0], [1.0, 2.0, 3.0]):
        pub.publish(Float64MultiArray(data=bad))
    probe.spin_for(0.3)
    assert drive[-1].data[D["setpoint1"]] == pytest.approx(2.0 / TPA, rel=1e-12)
    assert all(math.isfinite(x) for m in drive for x in m.data)
    n = len(diag)
    assert probe.spin_until(lambda: len(diag) > n, 3.0)
    vals = {kv.key: kv.value for kv in diag[-1].status[-1].values}
    assert vals["rejected_commands"] == "4"
    assert vals["commands"] == "1"


def test_realtime_duration_ends_the_node(nodes: Nodes) -> None:
    proc = nodes.sim("-p", "duration:=0.3", "-p", "start_subscribers:=0")
    assert proc.wait(timeout=20.0) == 0
    out = proc.output()
    # The log says how it starts, how it got its kernel, and how the run ended.
    assert "realtime mode, sensor 1000 Hz, command input effort, duration 0.3 s" in out
    (before,) = [ln for ln in out.splitlines() if "numba simulator kernel: compiling" in ln]
    (after,) = [ln for ln in out.splitlines() if "numba simulator kernel loaded" in ln]
    assert "from the cache in" in after or "compiled once in" in after
    assert out.index(before) < out.index(after)
    assert "realtime done (duration reached): sim time 0.300000 s, 300 sensor steps" in out
    assert sim_time_of(out) is not None  # the periodic line the demo follows


def test_lockstep_logs_its_sim_time_and_the_end_of_its_run(nodes: Nodes, probe: Probe) -> None:
    sim = nodes.sim(
        "-p", "mode:=lockstep", "-p", "duration:=0.2", "-p", "start_subscribers:=0",
        "-p", "lockstep_timeout:=0.001", "-p", "command_timeout:=.inf",
    )  # fmt: skip
    # No controller: a publisher on the command topics lets the start barrier pass, and
    # every tick waits its 1 ms lockstep timeout.
    pubs = [
        probe.publisher(JointState, ifc.COMMAND.path),
        probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path),
    ]
    assert sim.wait(timeout=40.0) == 0, sim.output()
    assert pubs
    out = sim.output()
    assert "lockstep mode, sensor 1000 Hz, control 800 Hz, command input" in out
    assert "duration 0.2 s" in out
    assert "lockstep done (duration reached): 161 ticks" in out
    assert "sim t = 0.200000 s" in out
    assert "sim time 0.099 s of 0.2 s" in out  # tick 80 (the first check), sim t 98.75 ms


def test_lockstep_without_a_controller_gives_up_after_start_timeout(nodes: Nodes) -> None:
    proc = nodes.sim("-p", "mode:=lockstep", "-p", "start_timeout:=0.5")
    assert proc.wait(timeout=20.0) == 1
    (line,) = [ln for ln in proc.output().splitlines() if "not started" in ln]
    assert line.startswith(f"{ifc.SIM_NODE}: lockstep: not started after 0.5 s: ")
    assert f"{ifc.COMMAND.path}: no publisher matched" in line
    assert f"{ifc.EFFORT_COMMANDS.path}: no publisher matched" in line
    assert f"{ifc.JOINT_STATES.path}: 0 of 1 subscribers matched" in line


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_start_barrier_without_the_recorder_names_its_status(nodes: Nodes, mode: str) -> None:
    proc = nodes.sim(
        "-p", f"mode:={mode}", "-p", "start_recorder:=true", "-p", "start_timeout:=1.5",
        "-p", "start_subscribers:=0",
    )  # fmt: skip
    assert proc.wait(timeout=30.0) == 1, proc.output()
    (line,) = [ln for ln in proc.output().splitlines() if "not started" in ln]
    assert line.startswith(f"{ifc.SIM_NODE}: {mode}: not started after 1.5 s: ")
    assert f"{ifc.RECORDER_STATUS.path}: no status from {ifc.RECORDER_NODE} yet" in line
    assert "Traceback" not in proc.output()


def test_start_barrier_names_a_recorded_topic_the_recorder_has_not_matched(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    # A latched writer on ~/state first: the recorder adapts its reader to it (transient
    # local), which the controller's volatile writer then cannot match.
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    odd = probe.node.create_publisher(Float64MultiArray, ifc.STATE.path, latched)
    rec = nodes.node(
        "arm2dof_control.nodes.recorder_node", "-p", f"output:={tmp_path / 'b.mcap'}",
        "-p", "discovery_period:=0.1", name="recorder",
    )  # fmt: skip
    assert probe.spin_until(lambda: odd.get_subscription_count() >= 1, 20.0), rec.output()
    nodes.controller("-p", "rate_hz:=0.0", "-p", "use_sim_time:=true")
    sim = nodes.sim(
        "-p", "mode:=lockstep", "-p", "start_recorder:=true", "-p", "start_timeout:=4.0",
        "-p", "start_subscribers:=2", "-p", "duration:=0.1",
    )  # fmt: skip
    assert sim.wait(timeout=40.0) == 1, sim.output()
    (line,) = [ln for ln in sim.output().splitlines() if "not started" in ln]
    assert f"{ifc.STATE.path}: {ifc.RECORDER_NODE} matched 1 of 2 publishers" in line, line
    assert ifc.JOINT_STATES.path not in line  # everything else was matched


def test_sigterm_and_sigint_shut_down_cleanly(nodes: Nodes, probe: Probe) -> None:
    import signal

    js = probe.collect(JointState, ifc.JOINT_STATES.path)
    a = nodes.sim()
    wait_for(probe, js, 10)
    assert a.stop(sig=signal.SIGTERM) == 0
    b = nodes.controller()
    assert probe.spin_until(lambda: probe.node.count_subscribers(ifc.JOINT_STATES.path) >= 2, 15.0)
    assert b.stop(sig=signal.SIGINT) == 0
    assert "Traceback" not in a.output() + b.output()


@pytest.mark.parametrize(
    ("arg", "fragment"),
    [
        ("mode:=turbo", "mode: 'turbo' is not one of realtime, lockstep"),
        ("sensor_rate_hz:=3.0", "sensor_rate_hz"),
        ("friction.viscous:=[0.1, -0.1]", "friction.viscous: must be >= 0"),
        ("plant.mass:=1.0", "unknown parameter(s): plant.mass"),
    ],
)
def test_bad_startup_parameters_exit_nonzero(
    nodes: Nodes, tmp_path: Path, arg: str, fragment: str
) -> None:
    proc = nodes.sim("-p", arg)
    assert proc.wait(timeout=20.0) == 2
    lines = [ln for ln in proc.output().splitlines() if "bad parameters" in ln]
    assert len(lines) == 1 and lines[0].startswith(f"{ifc.SIM_NODE}: bad parameters:")
    assert fragment in lines[0]


LAUNCH = Path(__file__).resolve().parents[2] / "launch" / "bringup.launch.py"


def test_launch_files_compile() -> None:
    # launch/launch_ros are not on PyPI: CI can only check that the files are valid Python
    # (test/launch builds their node sets with launch faked).
    for path in sorted(LAUNCH.parent.glob("*.launch.py")):
        py_compile.compile(str(path), doraise=True)


def test_launch_file_describes_sim_controller_and_recorder() -> None:
    # (importorskip on launch.actions: the repo's launch/ dir is a namespace package "launch")
    actions = pytest.importorskip("launch.actions")
    pytest.importorskip("launch_ros")
    LaunchContext = importlib.import_module("launch").LaunchContext
    DeclareLaunchArgument, OpaqueFunction = actions.DeclareLaunchArgument, actions.OpaqueFunction

    spec = importlib.util.spec_from_file_location("bringup_launch", LAUNCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    ctx = LaunchContext()
    given = {"law": "hnismc", "reading": "b", "mode": "lockstep", "record": "true"}
    for a in ld.entities:
        if isinstance(a, DeclareLaunchArgument):
            default = "".join(s.perform(ctx) for s in a.default_value)
            ctx.launch_configurations[a.name] = given.get(a.name, default)
    (fn,) = [a for a in ld.entities if isinstance(a, OpaqueFunction)]
    names = [getattr(n, "node_executable", None) for n in fn.execute(ctx)]
    assert {"controller_node", "sim_node", "recorder_node"} <= set(names)


def test_realtime_waiting_for_a_joint_states_reader_says_so_and_repeats(
    nodes: Nodes, probe: Probe
) -> None:
    """No /joint_states reader (start_subscribers 1, the default): the log names what the
    start waits for within a few seconds, and again every few seconds; a reader starts it."""
    proc = nodes.sim("-p", "command_timeout:=.inf")

    def waits() -> list[str]:
        return [ln for ln in proc.output().splitlines() if "waiting for the start" in ln]

    assert probe.spin_until(lambda: len(waits()) >= 2, 40.0), proc.output()
    first = waits()[0]
    assert ifc.JOINT_STATES.path in first and "subscriber" in first, first
    assert "realtime clock started" not in proc.output()
    js = probe.collect(JointState, ifc.JOINT_STATES.path)
    wait_for(probe, js, 10, timeout=30.0)
    assert "realtime clock started" in proc.output()
