"""Safety with real processes: drive watchdog, stale input, injected NaN, limits, and the
findings of the fault-injection pass (issue 9) over DDS.

Sim in real time on the default scenario, the controller on its 800 Hz timer (or a probe
playing the sim). Deadlines are the safety contract (command_timeout, input_timeout); their
margins cover message delivery and timer granularity only, and the drive deadline is
measured in the sim's own time.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosproc import D, FakeSim, Nodes, Probe, diag_of, drain, stamp, start_loop
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core.model import ArmParams, gravity_terms

pytestmark = pytest.mark.ros

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
import js_flood  # noqa: E402 (bench/ is not a package)

NODE = f"/{ifc.CONTROLLER_NODE}"
#: The controller's outputs that carry numbers: topic -> type.
OUTPUTS = {
    ifc.EFFORT_COMMANDS.path: Float64MultiArray,
    ifc.COMMAND.path: JointState,
    ifc.CURRENT_COMMANDS.path: Float64MultiArray,
    ifc.REFERENCE.path: JointState,
    ifc.STATE.path: Float64MultiArray,
}

#: Second element of the injected NaN commands, so this probe can skip its own messages.
SENTINEL = 0.123456789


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
    ctrl, sim = start_loop(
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
        # A law command carries its sample's stamp; a sample this probe has not seen (late on
        # a loaded machine) is no later than the sim's stop, within a few cycles of `top`,
        # while the safe commands come input_timeout (0.2 s) after the last sample.
        safe = [m for m in cmd[cmd.index(last) + 1 :] if stamp(m) > top + 150_000_000]
        assert safe, "no safe command after the sim went silent"
        assert all(stamp(m) not in sample_stamps and stamp(m) > stamp(last) for m in safe)
        first_safe = safe[0]
        # Stamps: the last sample's time vs the controller's clock at the first safe command
        # (one clock: both are this machine's ROS time). +100 ms: delivery, one tick and the
        # scheduling jitter of a loaded 2-core machine (50 ms failed once under full load).
        gap = (stamp(first_safe) - stamp(last)) * 1e-9
        if gap > 0.2 + 0.1:
            # The controller's own process was not scheduled for longer than that (seen
            # once: 1.0 s on a loaded 2-core machine); then its loop-rate watchdog must have
            # caught the stall and the safe command be its first act after it.
            out = ctrl.output()
            assert "control loop below" in out, (gap, out[-2000:])
            assert "sending " + mode + " torque" in out, out[-2000:]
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
    # Samples again: control resumes (commands answer samples). This probe may lag behind
    # on a loaded machine, so both lists are compared from the SIGCONT on, as they grow.
    n_js, n_cmd = len(js), len(cmd)

    def resumed() -> bool:
        new = {stamp(m) for m in js[n_js:]}
        return any(stamp(m) in new for m in cmd[n_cmd:])

    assert probe.spin_until(resumed, 15.0), "no command answers a sample after SIGCONT"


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
    # Each sample the controller looked at was rejected; its 10-deep input history overwrites
    # samples unseen during a stall of the loop (> ~9 ms here), so a loaded machine may
    # count fewer than were sent.
    assert 1 <= int(diag_of(diag, ifc.CONTROLLER_NODE)["rejected_nonfinite"]) <= n_js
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


def numbers(msg: Any) -> list[float]:
    """Every number a Float64MultiArray or JointState carries."""
    if hasattr(msg, "data"):
        return list(msg.data)
    return [*msg.position, *msg.velocity, *msg.effort]


def assert_all_finite(outputs: dict[str, list[Any]]) -> None:
    for topic, box in outputs.items():
        assert box, f"nothing on {topic}"
        bad = [m for m in box if not all(math.isfinite(v) for v in numbers(m))]
        assert not bad, f"{len(bad)} non-finite message(s) on {topic}"


def wait_answer(sim: FakeSim, st_ns: int, timeout: float = 5.0) -> Any:
    """The ~/command answering the sample stamped ``st_ns`` (fails after ``timeout``)."""
    assert sim.probe.spin_until(lambda: any(stamp(m) == st_ns for m in sim.cmd), timeout), (
        f"no answer to the sample stamped {st_ns}"
    )
    return next(m for m in sim.cmd if stamp(m) == st_ns)


def test_extreme_parameters_are_rejected_and_no_output_turns_non_finite(
    nodes: Nodes, probe: Probe
) -> None:
    # Findings 1 and 3: model.m1 1e308 made every command NaN (and NaN stayed after the
    # restore); 5e-324 masses crashed the node (det M = 0).
    outputs = {t: probe.collect(kind, t, depth=20000) for t, kind in OUTPUTS.items()}
    ctrl, _sim = start_loop(nodes, probe)
    for change in (
        {"model.m1": 1.0e308},
        {"model.m1": 5e-324, "model.m2": 5e-324, "model.rotor_inertia": [0.0, 0.0]},
        {"smc.lambda": [1e308, 1e308]},
    ):
        res = probe.set_parameters(NODE, change, atomic=True)
        assert not res.successful, change
        assert next(iter(change)) in res.reason, res.reason
    assert probe.get_parameters(NODE, ["model.m1", "model.m2"]) == [0.386, 0.722]
    # The largest accepted mass, then the default back (the old bumpless offset went NaN).
    for m1 in (100.0, 0.386):
        assert probe.set_parameters(NODE, {"model.m1": m1}, atomic=True).successful
        probe.spin_for(0.3)
    n = len(outputs[ifc.COMMAND.path])
    assert probe.spin_until(lambda: len(outputs[ifc.COMMAND.path]) > n + 100, 10.0)
    assert ctrl.poll() is None, ctrl.output()
    assert_all_finite(outputs)


def test_huge_velocity_sample_is_rejected_and_never_reaches_an_output(
    nodes: Nodes, probe: Probe
) -> None:
    # Finding 2: position [0, 0.3], velocity [1e200, -1e200] put NaN on all command topics.
    nodes.controller("-p", "rate_hz:=0.0", "-p", "input_timeout:=10.0")
    sim = FakeSim(probe)
    sim.connect()
    sim.step(0)
    sim.step(1)
    bad = [
        ((0.0, 0.3), (1e200, -1e200)),
        ((1e200, 0.3), (0.0, 0.0)),
        ((0.0, 0.3), (50.5, 0.0)),  # just above velocity_limit (50 rad/s)
    ]
    stamps = []
    for k, (q, qd) in enumerate(bad, start=2):
        st = sim.good(k)[0]
        stamps.append(st)
        sim.publish(st, q, qd)
    sim.step(len(bad) + 2)
    sim.settle()
    assert not any(stamp(m) in stamps for m in sim.cmd)
    vals = sim.diag_values()
    assert vals["rejected_bounds"] == str(len(bad)), vals
    assert vals["rejected"] == str(len(bad))
    outputs = {
        ifc.COMMAND.path: sim.cmd,
        ifc.EFFORT_COMMANDS.path: sim.eff,
        ifc.CURRENT_COMMANDS.path: sim.cur,
        ifc.REFERENCE.path: sim.ref,
        ifc.STATE.path: sim.state,
    }
    assert_all_finite(outputs)


def test_timeout_cannot_be_switched_off_live_and_a_killed_sim_gives_safe_torque(
    nodes: Nodes, probe: Probe
) -> None:
    # Finding 4: use_sim_time:=true and input_timeout:=1e308 were accepted live; after the
    # sim was killed the last non-zero torque stood forever.
    cmd = probe.collect(JointState, ifc.COMMAND.path, depth=20000)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    _ctrl, sim = start_loop(nodes, probe, ctrl_args=("-p", "input_timeout:=0.2"))
    (res,) = probe.set_parameters(NODE, {"use_sim_time": True})
    assert not res.successful and "use_sim_time: fixed at startup" in res.reason, res.reason
    (res,) = probe.set_parameters(NODE, {"input_timeout": 1e308})
    assert not res.successful and "input_timeout" in res.reason, res.reason
    assert probe.get_parameters(NODE, ["use_sim_time", "input_timeout"]) == [False, 0.2]
    assert any(m.effort[0] != 0.0 for m in cmd[-50:]), "no torque before the kill"
    t_kill = int(probe.node.get_clock().now().nanoseconds)  # every sample is older
    sim.kill()
    assert probe.spin_until(lambda: diag_of(diag, ifc.CONTROLLER_NODE).get("stale") == "true", 5)
    probe.spin_for(0.2)
    safe = [m for m in cmd if stamp(m) > t_kill]  # answers carry older sample stamps
    assert len(safe) > 10, "no safe torque after the sim died"
    assert all(list(m.effort) == [0.0, 0.0] for m in safe)
    # +100 ms: delivery, one tick and a loaded machine's jitter (as the silenced-sim test).
    assert (stamp(safe[0]) - t_kill) * 1e-9 <= 0.2 + 0.1


def test_far_future_stamp_is_rejected_and_a_restarted_source_recovers(
    nodes: Nodes, probe: Probe
) -> None:
    # Finding 5: one sample stamped sec = 2^31-1 locked the controller out until restart.
    nodes.controller("-p", "rate_hz:=0.0", "-p", "input_timeout:=0.3")
    sim = FakeSim(probe)
    sim.connect()
    for k in range(100, 104):
        sim.step(k)
    st, q, qd = sim.good(104)
    future = JointState(name=list(ifc.DEFAULT_JOINTS), position=list(q), velocity=list(qd))
    future.header.stamp.sec, future.header.stamp.nanosec = 2**31 - 1, 0
    sim.pub.publish(future)
    st, q, qd = sim.good(105)
    sim.publish(st, q, qd)
    wait_answer(sim, st)  # the baseline did not move to 2^31 s
    assert sim.diag_values()["rejected_future"] == "1"
    # Silence past input_timeout, then a restarted source whose stamps begin again at 0.
    assert sim.probe.spin_until(lambda: sim.diag_values().get("stale") == "true", 5.0)
    for k in range(5):
        st, q, qd = sim.good(k)
        sim.publish(st, q, qd)
        wait_answer(sim, st)
    sim.settle()
    vals = sim.diag_values()
    assert vals["rejected_stamp"] == "0", vals  # (the last sample goes stale again by now)
    # The restarted stamps start a new law time origin: t = 0 at the first of them.
    t_col = ifc.STATE_LABELS.index("t")
    state_by_t = [m.data[t_col] for m in sim.state[-5:]]
    assert state_by_t == pytest.approx([k * PERIOD_S for k in range(5)], abs=1e-12)


#: FakeSim's sample period in seconds.
PERIOD_S = 1e-3


def _publish_for(sim: FakeSim, seconds: float, rate: float) -> list[int]:
    """Publish good samples stamped with the probe's clock at about ``rate`` Hz."""
    sent = []
    end = time.monotonic() + seconds
    k = 0
    clock = sim.probe.node.get_clock()
    while time.monotonic() < end:
        st = int(clock.now().nanoseconds)
        _, q, qd = sim.good(k)
        sim.publish(st, q, qd)
        sent.append(st)
        k += 1
        sim.probe.spin_for(1.0 / rate)
    return sent


def test_a_stalled_loop_goes_safe_with_an_error_and_recovers(nodes: Nodes, probe: Probe) -> None:
    # Finding 6, the watchdog: a loop far below its rate must not keep the last torque.
    ctrl = nodes.controller("-p", "input_timeout:=10.0", "-p", "loop_rate_timeout:=0.2")
    sim = FakeSim(probe)
    sim.connect()
    sent = set(_publish_for(sim, 0.5, 200.0))
    assert any(stamp(m) in sent for m in sim.cmd), "the loop did not run"
    ctrl.send(signal.SIGSTOP)  # the loop makes no tick for 0.6 s
    try:
        sent |= set(_publish_for(sim, 0.6, 200.0))
    finally:
        ctrl.send(signal.SIGCONT)
    n = len(sim.cmd)
    sent |= set(_publish_for(sim, 1.5, 200.0))
    after = sim.cmd[n:]
    safe = [m for m in after if stamp(m) not in sent]
    assert safe, "no safe command after the stall"
    assert all(list(m.effort) == [0.0, 0.0] for m in safe)
    assert any(stamp(m) in sent for m in after[after.index(safe[-1]) :]), "no recovery"

    def recovered() -> bool:
        st = diag_of(sim.diag, ifc.CONTROLLER_NODE)
        return bool(st) and int(st["loop_faults"]) >= 1 and st["loop_fault"] == "false"

    assert probe.spin_until(recovered, 10.0), diag_of(sim.diag, ifc.CONTROLLER_NODE)
    assert diag_of(sim.diag, ifc.CONTROLLER_NODE)["stale_events"] == "0"


def test_a_mixed_flood_lets_no_invalid_value_out_and_the_loop_keeps_answering(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    # Finding 6, the flood: 18 kHz of mixed samples starved the loop and let 2 NaN out.
    # (How fast the loop runs under 20 kHz is bench/bench_flood.py's figure.)
    outputs = {t: probe.collect(kind, t, depth=50000) for t, kind in OUTPUTS.items()}
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    nodes.controller("-p", "input_timeout:=10.0")
    assert probe.wait_matched(list(OUTPUTS), 20.0)
    stats = tmp_path / "flood.json"
    flood = nodes.start(
        "js_flood",
        [sys.executable, str(BENCH / "js_flood.py"), "--rate", "10000", "--duration", "3",
         "--out", str(stats)],
    )  # fmt: skip
    assert probe.spin_until(lambda: flood.poll() is not None, 60.0), flood.output()
    assert flood.poll() == 0, flood.output()
    probe.spin_for(1.5)
    info = json.loads(stats.read_text())
    mix, t0, t1 = info["mix"], info["start_ns"], info["end_ns"]
    assert min(info["published"].values()) >= 9000, info
    assert_all_finite(outputs)
    cmd = outputs[ifc.COMMAND.path]
    # Every command answers a valid sample, or is the safe torque (stamped with the
    # controller's clock) of a loop-rate fault on a loaded machine.
    safe = [m for m in cmd if list(m.effort) == [0.0, 0.0]]
    answers = [stamp(m) for m in cmd if list(m.effort) != [0.0, 0.0]]
    assert all(t0 <= st <= t1 and js_flood.kind_of(st, mix) == "valid" for st in answers)
    assert len(safe) < len(cmd) / 2, f"{len(safe)} of {len(cmd)} commands were safe torque"
    # The loop kept answering: a command in every half second of the flood.
    for k in range(int((t1 - t0) * 1e-9 / 0.5)):
        lo = t0 + k * 500_000_000
        assert any(lo <= st < lo + 500_000_000 for st in answers), (k, len(answers))
    vals = diag_of(diag, ifc.CONTROLLER_NODE)
    assert int(vals["rejected_nonfinite"]) > 0 and int(vals["rejected_bounds"]) > 0, vals
