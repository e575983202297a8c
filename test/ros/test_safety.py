"""Safety with real processes: drive watchdog, stale input, injected NaN, limits.

Sim in real time on the default scenario, the controller on its 800 Hz timer. Deadlines are
the safety contract (command_timeout, input_timeout); their margins cover message delivery
and timer granularity only, and the drive deadline is measured in the sim's own time.
"""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosproc import Nodes, Probe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm2dof_control import interface as ifc
from arm2dof_control.model import ArmParams, gravity_terms
from arm2dof_control.processes import Process

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / "config"
SCENARIO = str(CONFIG / "sim_default.yaml")
D = {name: i for i, name in enumerate(ifc.DRIVE_LABELS)}
#: Second element of the injected NaN commands, so this probe can skip its own messages.
SENTINEL = 0.123456789


def stamp(msg: JointState) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def diag_of(diag: list[DiagnosticArray], prefix: str) -> dict[str, str]:
    """Key/values of the latest status whose name starts with ``prefix``."""
    for arr in reversed(diag):
        for st in arr.status:
            if st.name.startswith(prefix):
                return {kv.key: kv.value for kv in st.values}
    return {}


def drain(probe: Probe, received: list[Any], quiet: float = 0.5, timeout: float = 20.0) -> bool:
    """Spin until ``received`` stops growing for ``quiet`` s (bounded by ``timeout``)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        n = len(received)
        probe.spin_for(quiet)
        if len(received) == n:
            return True
    return False


def start_loop(
    nodes: Nodes, probe: Probe, ctrl_args: tuple[str, ...] = (), sim_args: tuple[str, ...] = ()
) -> tuple[Process, Process]:
    """Controller (smc preset) then sim; returns once the controller answers samples (not
    only safe commands: its subscription may match the sim's writer late) and its commands
    drive the motors."""
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path)
    answers = probe.collect(JointState, ifc.COMMAND.path, depth=10000)
    samples = probe.collect(JointState, ifc.JOINT_STATES.path, depth=10000)
    ctrl = nodes.controller("--params-file", SCENARIO, "--params-file",
                            str(CONFIG / "smc.yaml"), *ctrl_args)  # fmt: skip
    assert probe.spin_until(lambda: probe.node.count_subscribers(ifc.JOINT_STATES.path) >= 1, 20.0)
    sim = nodes.sim("--params-file", SCENARIO, "-p", "duration:=0.0", *sim_args)
    assert probe.wait_matched([ifc.DRIVE_STATE.path], 20.0), sim.output()
    assert probe.spin_until(
        lambda: len(drive) > 50 and drive[-1].data[D["watchdog_tripped"]] == 0.0, 20.0
    ), ctrl.output() + sim.output()

    seen: set[int] = set()
    done = [0, 0]  # samples, answers looked at so far (incremental: pred runs per message)
    hits = [0]

    def answering() -> bool:
        seen.update(stamp(m) for m in samples[done[0] :])
        done[0] = len(samples)
        hits[0] += sum(stamp(m) in seen for m in answers[done[1] :])
        done[1] = len(answers)
        return hits[0] >= 20

    assert probe.spin_until(answering, 20.0), ctrl.output() + sim.output()
    probe.spin_for(0.3)
    return ctrl, sim


def test_kill_9_controller_zeroes_the_drive_within_command_timeout(
    nodes: Nodes, probe: Probe
) -> None:
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path)
    ctrl, _sim = start_loop(nodes, probe, sim_args=("-p", "command_timeout:=0.1"))
    running = drive[-200:]
    assert all(m.data[D["watchdog_tripped"]] == 0.0 for m in running)
    assert any(m.data[D["setpoint1"]] != 0.0 for m in running)
    t_kill = drive[-1].data[D["t"]]  # sim time when SIGKILL is sent, as this probe sees it
    ctrl.kill()
    assert probe.spin_until(lambda: drive[-1].data[D["watchdog_tripped"]] == 1.0, 5.0)
    after = drive[drive.index(next(m for m in reversed(drive) if m.data[D["t"]] <= t_kill)) :]
    trip = next(m for m in after if m.data[D["watchdog_tripped"]] == 1.0)
    # In sim time, on every drive_state sample (robust to a stalled realtime sim publishing
    # late): the watchdog never trips before (last command) + 0.1 s and has always tripped
    # one 1 ms sample after it.
    for m in after:
        age = m.data[D["t"]] - m.data[D["last_command_t"]]
        if age < 0.1 - 1e-9:
            assert m.data[D["watchdog_tripped"]] == 0.0, age
        elif age >= 0.1 + 0.001:
            assert m.data[D["watchdog_tripped"]] == 1.0, age
    # The last command came after the kill was sent only by delivery lag to this probe.
    assert abs(trip.data[D["last_command_t"]] - t_kill) < 2.0
    assert trip.data[D["setpoint1"]] == 0.0 and trip.data[D["setpoint2"]] == 0.0
    probe.spin_until(lambda: drive[-1].data[D["t"]] > trip.data[D["t"]] + 0.05, 5.0)
    # The 50 us current loop then holds the motor current at 0 up to its tracking error
    # against the falling arm's back-EMF (offline: ~0.045 A at 1 rad/s, 1% of the 5 A
    # limit, 2 ms after the trip); 0.1 A bounds it with margin.
    settled = [m for m in drive if m.data[D["t"]] >= trip.data[D["t"]] + 0.005]
    assert settled
    for m in settled:
        assert m.data[D["setpoint1"]] == 0.0 and m.data[D["setpoint2"]] == 0.0
        assert abs(m.data[D["current1"]]) < 0.1 and abs(m.data[D["current2"]]) < 0.1


@pytest.mark.parametrize("mode", ["zero", "hold"])
def test_silenced_sim_makes_the_controller_safe_within_input_timeout(
    nodes: Nodes, probe: Probe, mode: str
) -> None:
    cmd = probe.collect(JointState, ifc.COMMAND.path, depth=10000)
    js = probe.collect(JointState, ifc.JOINT_STATES.path, depth=10000)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    _ctrl, sim = start_loop(
        nodes, probe, ctrl_args=("-p", "input_timeout:=0.2", "-p", f"on_timeout:={mode}")
    )
    sim.send(signal.SIGSTOP)  # the sim is alive but silent
    try:
        probe.spin_for(0.2 + 0.1)  # past input_timeout

        # This probe may lag behind the nodes on a loaded machine: drain (bounded) every
        # sample the stopped sim sent, then wait for a command answering none of them.
        assert drain(probe, js), "the probe kept receiving samples from a stopped sim"
        top = max(stamp(m) for m in js)
        assert probe.spin_until(lambda: any(stamp(m) > top for m in cmd[-100:]), 10.0), (
            "no safe command after the sim went silent"
        )
        probe.spin_for(0.1)
        sample_stamps = {stamp(m): m for m in js}
        last = [m for m in cmd if stamp(m) in sample_stamps][-1]
        safe = cmd[cmd.index(last) + 1 :]
        assert safe, "no safe command after the sim went silent"
        assert all(stamp(m) not in sample_stamps and stamp(m) > stamp(last) for m in safe)
        first_safe = safe[0]
        # Stamps: the last sample's time vs the controller's clock at the first safe command
        # (one clock: both are this machine's ROS time). +100 ms: delivery, one tick and the
        # scheduling jitter of a loaded 2-core machine (50 ms failed once under full load).
        assert (stamp(first_safe) - stamp(last)) * 1e-9 <= 0.2 + 0.1
        if mode == "zero":
            expected = [0.0, 0.0]
        else:  # nominal gravity at the last accepted position, within the limits
            q = sample_stamps[stamp(last)].position
            expected = list(gravity_terms(ArmParams(), q[0], q[1]))  # G ignores rotor inertia
        for m in safe:
            assert list(m.effort) == pytest.approx(expected, abs=1e-12)
        assert probe.spin_until(
            lambda: diag_of(diag, ifc.CONTROLLER_NODE).get("stale") == "true", 3.0
        )
        # >= 1: a loaded machine may also stall the sim for 0.2 s before the SIGSTOP.
        assert int(diag_of(diag, ifc.CONTROLLER_NODE)["stale_events"]) >= 1
    finally:
        sim.send(signal.SIGCONT)
    # Samples again: control resumes (commands answer samples).
    n = len(js)
    assert probe.spin_until(lambda: len(js) > n + 20, 10.0)
    new = {stamp(m) for m in js[n:]}
    assert probe.spin_until(lambda: any(stamp(m) in new for m in cmd[-20:]), 5.0)


def test_injected_nan_never_reaches_any_output(nodes: Nodes, probe: Probe) -> None:
    topics = {
        ifc.EFFORT_COMMANDS.path: Float64MultiArray,
        ifc.COMMAND.path: JointState,
        ifc.CURRENT_COMMANDS.path: Float64MultiArray,
        ifc.REFERENCE.path: JointState,
        ifc.STATE.path: Float64MultiArray,
        ifc.TRUE_JOINT_STATES.path: JointState,
        ifc.DRIVE_STATE.path: Float64MultiArray,
    }
    outputs = {t: probe.collect(kind, t) for t, kind in topics.items()}
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    start_loop(nodes, probe)
    bad_js = probe.publisher(JointState, ifc.JOINT_STATES.path)
    bad_cmd = probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path)
    assert probe.spin_until(
        lambda: bad_js.get_subscription_count() >= 1 and bad_cmd.get_subscription_count() >= 1,
        20.0,
    )
    probe.spin_for(0.5)  # the nodes' readers must match our writers too (volatile QoS)
    values = [math.nan, math.inf, -math.inf]
    n_js = n_cmd = 0
    for i in range(60):
        x = values[i % 3]
        m = JointState(name=list(ifc.DEFAULT_JOINTS), position=[x, 0.0], velocity=[0.0, 0.0])
        if i % 2:
            m.position, m.velocity = [0.0, 0.0], [0.0, x]
        m.header.stamp = probe.node.get_clock().now().to_msg()
        bad_js.publish(m)
        bad_cmd.publish(Float64MultiArray(data=[x, SENTINEL]))
        n_js, n_cmd = n_js + 1, n_cmd + 1
        probe.spin_for(0.01)
    probe.spin_for(1.2)  # the next diagnostics of both nodes
    for topic, box in outputs.items():
        assert box, f"nothing on {topic}"
        for m in box:
            if hasattr(m, "data") and len(m.data) == 2 and m.data[1] == SENTINEL:
                continue  # our own injection on /effort_controller/commands (sim's input)
            data = list(m.data) if hasattr(m, "data") else [*m.position, *m.velocity, *m.effort]
            assert all(math.isfinite(v) for v in data), topic
    assert diag_of(diag, ifc.CONTROLLER_NODE)["rejected_nonfinite"] == str(n_js)
    assert diag_of(diag, ifc.SIM_NODE)["rejected_commands"] == str(n_cmd)


def test_torque_and_current_limits_always_hold(nodes: Nodes, probe: Probe) -> None:
    cmd = probe.collect(JointState, ifc.COMMAND.path)
    cur = probe.collect(Float64MultiArray, ifc.CURRENT_COMMANDS.path)
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    # 0.3 rad off the reference: the law asks for more than the limits allow.
    start_loop(
        nodes, probe,
        ctrl_args=("-p", "torque_limit:=[2.0, 0.8]", "-p", "drive.current_limit:=[0.5, 0.5]"),
        sim_args=("-p", "initial.q:=[0.3, -0.3]", "-p", "drive.current_limit:=[0.6, 0.6]"),
    )  # fmt: skip
    probe.spin_for(1.2)
    tpa = 100 * 0.75 * 0.0369
    lim = [min(2.0, 0.5 * tpa), min(0.8, 0.5 * tpa)]
    assert cmd and cur and drive
    for m in cmd:
        assert abs(m.effort[0]) <= lim[0] + 1e-12 and abs(m.effort[1]) <= lim[1] + 1e-12
    for m in cur:
        assert abs(m.data[0]) <= 0.5 + 1e-12 and abs(m.data[1]) <= 0.5 + 1e-12
    for m in drive:
        assert abs(m.data[D["setpoint1"]]) <= 0.6 and abs(m.data[D["setpoint2"]]) <= 0.6
    assert any(abs(m.effort[0]) == pytest.approx(lim[0], rel=1e-12) for m in cmd)
    assert int(diag_of(diag, ifc.CONTROLLER_NODE)["saturation_joint1"]) > 0
