"""Closed loop over DDS: lockstep == offline engine, convergence in lockstep and real time.

The controller and the sim run as processes loading config/sim_default.yaml (the engine's
default scenario) plus a law preset; this test process records the streams.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rosproc import Nodes, Probe
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm2dof_control import ros_interface as ifc
from arm2dof_sim.offline.engine import RunResult, default_scenario, run

pytestmark = pytest.mark.ros

DRIVE_T = ifc.DRIVE_LABELS.index("t")
CONFIG = Path(__file__).resolve().parents[2] / "config"
SCENARIO = str(CONFIG / "sim_default.yaml")
PRESETS = {"smc": ("smc", "a"), "nismc_a": ("nismc", "a"), "hnismc_a": ("hnismc", "a"),
           "nismc_b": ("nismc", "b"), "hnismc_b": ("hnismc", "b")}  # fmt: skip


def stamp(msg: JointState) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Streams:
    """What a lockstep or realtime run published, as arrays."""

    def __init__(self, probe: Probe) -> None:
        self.js = probe.collect(JointState, ifc.JOINT_STATES.path, depth=5000)
        self.true = probe.collect(JointState, ifc.TRUE_JOINT_STATES.path, depth=5000)
        self.cmd = probe.collect(JointState, ifc.COMMAND.path, depth=5000)
        self.ref = probe.collect(JointState, ifc.REFERENCE.path, depth=5000)
        self.state = probe.collect(Float64MultiArray, ifc.STATE.path, depth=5000)
        self.cur = probe.collect(Float64MultiArray, ifc.CURRENT_COMMANDS.path, depth=5000)

    @staticmethod
    def wait_controller(probe: Probe, log: Callable[[], str] = str) -> None:
        """Until the controller's outputs reach this probe (discovery can take seconds)."""
        topics = [ifc.COMMAND.path, ifc.REFERENCE.path]
        assert probe.wait_matched(topics, 20.0), log()

    @staticmethod
    def arr(msgs: list[JointState], field: str) -> np.ndarray:
        return np.array([list(getattr(m, field)) for m in msgs], dtype=float)


def run_lockstep(
    nodes: Nodes, probe: Probe, preset: str, duration: float, *sim_args: str
) -> Streams:
    """One lockstep run of the default scenario with ``preset``; returns the streams."""
    streams = Streams(probe)
    nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / f"{preset}.yaml"),
        "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true",
    )  # fmt: skip
    streams.wait_controller(probe)
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", f"duration:={duration}",
        "-p", "start_subscribers:=2", *sim_args,
    )  # fmt: skip
    probe.spin_until(lambda: sim.poll() is not None, 120.0)
    assert sim.poll() == 0, sim.output()
    n = round(duration * 800) + 1
    every = (streams.js, streams.cmd, streams.true, streams.ref, streams.state, streams.cur)
    probe.spin_until(lambda: min(len(x) for x in every) >= n, 10)
    assert "timeouts" in sim.output() and " 0 timeouts" in sim.output(), sim.output()
    return streams


def assert_equal_to_engine(s: Streams, r: RunResult) -> None:
    """Every sample, true state, command, current, reference and ~/state row equals the
    engine's exactly: both sides run the same float operations in the same order (the
    sim's kernel and the controller's law; the engine's compiled tick is bit-identical to
    its Python path), so any difference, even of one ulp, is a divergence (a dropped or
    extra step, a different law time, dt or integral state)."""
    n = len(r.t)
    got = (len(s.js), len(s.cmd), len(s.true), len(s.ref), len(s.state), len(s.cur))
    assert got == (n,) * 6, f"samples, commands, true, references, states, currents: {got} != {n}"
    stamps = np.array([stamp(m) for m in s.js])
    assert np.array_equal(stamps * 1e-9, r.stamp)  # sample time from 0, every tick a sample
    assert [stamp(m) for m in s.cmd] == list(stamps)
    assert [stamp(m) for m in s.ref] == list(stamps)
    tpa = np.array([d.constants.torque_per_amp for d in r.scenario.sim.drives])
    pairs = {  # signal: (lockstep, engine); effort = the measured joint torque
        "measured position": (Streams.arr(s.js, "position"), r.q),
        "measured velocity": (Streams.arr(s.js, "velocity"), r.qd),
        "measured effort": (Streams.arr(s.js, "effort"), r.motor_current * tpa),
        "true position": (Streams.arr(s.true, "position"), r.q_true),
        "true velocity": (Streams.arr(s.true, "velocity"), r.qd_true),
        "torque command": (Streams.arr(s.cmd, "effort"), r.tau),
        "current command": (np.array([list(m.data) for m in s.cur]), r.current),
        "reference position": (Streams.arr(s.ref, "position"), r.q_d),
        "reference velocity": (Streams.arr(s.ref, "velocity"), r.qd_d),
        # e, e', sigma (the NISMC integral), u_eq, ..., law id, switch count
        "~/state": (np.array([list(m.data) for m in s.state]), r.state),
    }
    first = {k: np.flatnonzero(np.any(a != b, axis=1)) for k, (a, b) in pairs.items()}
    bad = {k: int(v[0]) for k, v in first.items() if v.size}
    if bad:
        j = min(bad.values())
        at = [k for k, v in bad.items() if v == j]
        detail = "; ".join(
            f"{k}[{i}]: {float(pairs[k][0][j, i])!r} != {float(pairs[k][1][j, i])!r}"
            for k in at
            for i in np.flatnonzero(pairs[k][0][j] != pairs[k][1][j])
        )
        raise AssertionError(
            f"first divergence at tick {j} (t = {r.t[j]:.5f} s) in {', '.join(at)} ({detail}); "
            f"ticks differing: { {k: int(first[k].size) for k in bad} }"
        )


# Reading (b) is compared with the engine in the convergence test below (from an offset).
@pytest.mark.parametrize("preset", ["smc", "nismc_a", "hnismc_a"])
def test_lockstep_equals_the_offline_engine(nodes: Nodes, probe: Probe, preset: str) -> None:
    s = run_lockstep(nodes, probe, preset, 0.5)  # torque via /effort_controller/commands
    assert_equal_to_engine(s, run(default_scenario(*PRESETS[preset], duration=0.5)))


@pytest.mark.parametrize("preset", ["smc", "nismc_b", "hnismc_b"])
def test_lockstep_converges_from_an_offset(nodes: Nodes, probe: Probe, preset: str) -> None:
    # Reading (b) of the NISMC gains: reading (a) leaves a tail of several seconds from an
    # offset start (docs/errata.md, E5), too long for a test. Engine: max |e| over the last 0.25 s
    # is 1.7 mrad for all three; 5 mrad leaves room and still shows 20x convergence.
    s = run_lockstep(
        nodes, probe, preset, 1.0, "-p", "initial.q:=[0.1, -0.1]", "-p", "command_input:=command"
    )
    sc = default_scenario(*PRESETS[preset], duration=1.0)
    sc = replace(sc, sim=replace(sc.sim, q0=(0.1, -0.1)))
    assert_equal_to_engine(s, run(sc))
    e = np.abs(Streams.arr(s.ref, "position") - Streams.arr(s.true, "position"))
    assert e[0].max() == pytest.approx(0.1, abs=1e-3)
    assert e[-200:].max() < 5e-3


@pytest.mark.parametrize("preset", ["smc", "nismc_b", "hnismc_b"])
def test_realtime_closed_loop_converges(nodes: Nodes, probe: Probe, preset: str) -> None:
    s = Streams(probe)
    # rate_hz 800 (default): the controller's own timer, latest sample.
    # Timeouts of 0.5 s (not 0.1): a loaded 2-core machine must not trip the safety paths.
    ctrl = nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / f"{preset}.yaml"),
        "-p", "input_timeout:=0.5",
    )  # fmt: skip
    s.wait_controller(probe, ctrl.output)
    # The sim's clock starts once the controller and this probe are matched.
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "duration:=2.0", "-p", "initial.q:=[0.1, -0.1]",
        "-p", "start_subscribers:=2", "-p", "command_timeout:=0.5",
    )  # fmt: skip
    probe.spin_until(lambda: sim.poll() is not None, 30.0)
    assert sim.poll() == 0, sim.output()
    probe.spin_for(0.2)
    # Match the reference (stamped with the answered sample) to the true state at that stamp.
    true_at = {stamp(m): m.position for m in s.true}
    pairs = [(stamp(r), r.position, true_at[stamp(r)]) for r in s.ref if stamp(r) in true_at]
    t_end = pairs[-1][0] if pairs else 0
    late = [np.abs(np.subtract(qd, q)).max() for t, qd, q in pairs if t > t_end - 500_000_000]
    # Enough steps to judge (not a speed check: a loaded machine gives fewer than 800/s).
    assert len(late) >= 50, f"{len(pairs)} steps, {len(late)} in the last 0.5 s"
    # Engine (same scenario, lockstep): about 1.7 mrad. Real time adds a sample or more of
    # delay and timer jitter (more on a loaded machine); 20 mrad still shows convergence
    # from the 100 mrad start.
    assert max(late) < 2e-2, f"max |e| {max(late):.4f} rad over the last 0.5 s"


def test_namespace_and_remaps_move_every_topic(nodes: Nodes, probe: Probe) -> None:
    # Both nodes in /rig2, joint states remapped to /rig2/sensors/joints: lockstep still
    # closes the loop (0 timeouts) and the outputs appear under the namespace.
    cmd = probe.collect(JointState, f"/rig2/{ifc.COMMAND.name}", depth=5000)
    js = probe.collect(JointState, "/rig2/sensors/joints", depth=5000)
    ns = ("-r", "__ns:=/rig2", "-r", f"{ifc.JOINT_STATES.name}:=sensors/joints")
    nodes.controller(*ns, "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true")
    assert probe.wait_matched([f"/rig2/{ifc.COMMAND.name}"], 20.0)
    sim = nodes.sim(
        *ns, "-p", "mode:=lockstep", "-p", "duration:=0.1", "-p", "start_subscribers:=2",
    )  # fmt: skip
    probe.spin_until(lambda: sim.poll() is not None, 60.0)
    assert sim.poll() == 0, sim.output()
    assert " 0 timeouts" in sim.output(), sim.output()
    assert probe.spin_until(lambda: len(cmd) >= 81 and len(js) >= 81, 10.0)
    assert [stamp(m) for m in cmd] == [stamp(m) for m in js]
    assert probe.node.count_publishers(ifc.JOINT_STATES.path) == 0


def test_lockstep_with_current_commands_closes_the_loop(nodes: Nodes, probe: Probe) -> None:
    # command_input current: the stamped command synchronises, the value is the matching
    # /arm2dof_controller/current_commands message (not the engine's torque path).
    cur = probe.collect(Float64MultiArray, ifc.CURRENT_COMMANDS.path, depth=5000)
    drive = probe.collect(Float64MultiArray, ifc.DRIVE_STATE.path, depth=5000)
    s = run_lockstep(nodes, probe, "smc", 0.25, "-p", "command_input:=current")
    n = round(0.25 * 800) + 1
    assert probe.spin_until(lambda: len(cur) >= n and len(drive) >= n // 2, 10.0)
    assert len(cur) == len(s.cmd) == n
    # drive_state of tick j (sim time t = j * 1.25 ms) holds the current for sample j.
    for d in drive:
        j = round(d.data[DRIVE_T] / 1.25e-3)
        assert list(d.data[:2]) == pytest.approx(list(cur[j].data), abs=1e-12)


def test_a_stalled_recorder_slows_lockstep_down_and_loses_nothing(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    # The recorder stopped (SIGSTOP) for 3 s right after the start: without pacing the run
    # goes on and the writers' 1000-message histories overwrite what it has not acknowledged
    # (measured: about 1000 of 2001 messages lost per topic). The sim keeps within
    # RECORDER_LEAD_NS of the recorder's ~/progress, so the bag holds every message.
    from arm2dof_control import bag
    from arm2dof_control.bag import sequence

    out = tmp_path / "run"
    rec = nodes.node(
        "arm2dof_control.nodes.recorder_node", "-p", f"output:={out}", "-p", "use_sim_time:=true"
    )
    rec.wait_ready(log_line="recording to", timeout=30.0)
    nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / "smc.yaml"),
        "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true",
    )  # fmt: skip
    duration = 2.5
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", f"duration:={duration}",
        "-p", "start_subscribers:=2", "-p", "start_recorder:=true",
    )  # fmt: skip
    sim.wait_ready(log_line="start barrier passed", timeout=60.0)
    rec.send(signal.SIGSTOP)
    try:
        probe.spin_for(3.0)
    finally:
        rec.send(signal.SIGCONT)
    assert sim.wait(120.0) == 0, sim.output()
    assert " 0 timeouts" in sim.output(), sim.output()
    assert rec.stop(timeout=20.0) == 0, rec.output()
    if "running on without it" in sim.output():
        # The resumed recorder did not report progress within RECORDER_TIMEOUT_S (DDS
        # resends to it only at the writers' heartbeats; seen once in CI on a loaded
        # machine): the sim ran on by design, so nothing can be said of the bag here.
        pytest.skip("the resumed recorder took longer than the sim waits for it")
    n = round(duration * 800) + 1
    with bag.read_bag(out) as r:
        counts = sequence.decode(r.metadata[sequence.METADATA])
    streams = [
        t.path for t in ifc.RECORDED_TOPICS if t not in (ifc.DIAGNOSTICS, ifc.JOINT_TRAJECTORY)
    ]
    got = {t: (counts[t].received, counts[t].lost, counts[t].complete) for t in streams}
    assert got == dict.fromkeys(streams, (n, 0, True)), rec.output()[-3000:]
