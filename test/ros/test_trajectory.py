"""Trajectories on ~/joint_trajectory, tracked in lockstep with the sim.

A trajectory published before the run is tracked exactly as the offline engine tracks the
same reference (every stream bit-identical); a refused one changes nothing; the end and an
abort hold position with gravity on.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosproc import FakeSim, Nodes, Probe, diag_of
from test_lockstep import CONFIG, SCENARIO, Streams, assert_equal_to_engine, stamp
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.processes import Process
from arm2dof_control.core.controller_params import ControllerNodeConfig
from arm2dof_control.core.reference import Hold
from arm2dof_control.core.trajectory import (
    RUNNING,
    STATE_CODES,
    SUCCEEDED,
    Trajectory,
    TrajectoryConfig,
)
from arm2dof_sim.offline.engine import default_scenario, run

pytestmark = pytest.mark.ros

DT = 1.25e-3
TIMES = (0.6, 1.2)
POINTS = ((0.3, -0.2), (0.4, 0.1))
#: The hold tolerance: the default goal tolerance.
HOLD_TOL = ControllerNodeConfig().trajectory.goal_tolerance
#: A path tolerance (rad) the tracked move breaks at some steps.
PATH_TOL = (0.001, 0.001)


def message(
    times: tuple[float, ...], points: tuple[tuple[float, float], ...], swap: bool = False
) -> JointTrajectory:
    """A JointTrajectory of positions only (stamp 0 = now); ``swap``: joints in reverse."""
    names = list(ifc.DEFAULT_JOINTS)
    msg = JointTrajectory(joint_names=names[::-1] if swap else names)
    for t, p in zip(times, points, strict=True):
        ns = round(t * 1e9)
        d = Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        pos = list(p)[::-1] if swap else list(p)
        msg.points.append(JointTrajectoryPoint(positions=pos, time_from_start=d))
    return msg


def expected(times: tuple[float, ...], points: tuple[tuple[float, float], ...]) -> Trajectory:
    """The reference the controller builds for ``message(times, points)`` before the first
    sample: from the configured hold at q = 0, law time 0."""
    hold = Hold((0.0, 0.0))
    return Trajectory(0.0, hold.sample(0.0), times, points, prior=hold)


def start_controller(nodes: Nodes, probe: Probe, *args: str) -> tuple[Process, Any]:
    ctrl = nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / "smc.yaml"),
        "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true", "-p", "reference.type:=hold", *args,
    )  # fmt: skip
    Streams.wait_controller(probe, ctrl.output)
    pub = probe.publisher(JointTrajectory, ifc.JOINT_TRAJECTORY.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 20.0), ctrl.output()
    return ctrl, pub


def lines(ctrl: Process, words: str) -> list[str]:
    return [ln for ln in ctrl.output().splitlines() if words in ln]


def test_a_trajectory_is_tracked_as_the_engine_tracks_it_and_its_goal_is_held(
    nodes: Nodes, probe: Probe
) -> None:
    duration = TIMES[-1] + 2.1
    s = Streams(probe)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    # A path tolerance the move breaks now and then: ~/state's count of those steps is the
    # engine's too.
    tol = f"trajectory.path_tolerance:={list(PATH_TOL)}"
    ctrl, pub = start_controller(nodes, probe, "-p", tol)
    pub.publish(message(TIMES, POINTS, swap=True))  # matched by name, not by order
    assert probe.spin_until(lambda: lines(ctrl, "trajectory accepted"), 10.0), ctrl.output()
    # Refused (far too fast for the torque limit): one line naming the point and the limit,
    # and the run below is still the accepted trajectory's, bit for bit.
    pub.publish(message((0.05,), ((1.0, 1.0),)))
    assert probe.spin_until(lambda: lines(ctrl, "trajectory refused"), 10.0), ctrl.output()
    (refusal,) = lines(ctrl, "trajectory refused")
    assert "point 0" in refusal and "torque limit" in refusal, refusal
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", f"duration:={duration}",
        "-p", "start_subscribers:=2",
    )  # fmt: skip
    probe.spin_until(lambda: sim.poll() is not None, 300.0)
    assert sim.poll() == 0, sim.output()
    n = round(duration * 800) + 1
    every = (s.js, s.cmd, s.true, s.ref, s.state, s.cur)
    probe.spin_until(lambda: min(len(x) for x in every) >= n, 10)
    assert " 0 timeouts" in sim.output(), sim.output()
    sc = default_scenario("smc", "a", duration=duration)
    sc = replace(
        sc,
        controller=replace(sc.controller, reference=expected(TIMES, POINTS)),
        trajectory=TrajectoryConfig(path_tolerance=PATH_TOL),
    )
    r = run(sc)
    assert_equal_to_engine(s, r)  # every ~/state column, the trajectory's too
    # ~/state's trajectory columns: running during the move, succeeded after it; some steps
    # outside the path tolerance, counted once each.
    col = {k: i for i, k in enumerate(ifc.STATE_LABELS)}
    state = np.array([list(m.data) for m in s.state])
    code, violations = state[:, col["trajectory"]], state[:, col["path_violations"]]
    law_t = state[:, col["t"]]
    assert (code[law_t < TIMES[-1]] == STATE_CODES[RUNNING]).all()
    assert code[-1] == STATE_CODES[SUCCEEDED]
    assert violations[-1] > 0 and (np.diff(violations) >= 0).all()
    assert (np.diff(violations) <= 1).all()
    assert (violations[law_t >= TIMES[-1]] == violations[-1]).all()
    # The goal held for 2 s after the last point (gravity on: the default scenario's g).
    assert sc.sim.plant.arm.g > 9.0
    t = np.array([stamp(m) for m in s.ref]) * 1e-9
    after = t >= TIMES[-1]
    assert (t[after][-1] - TIMES[-1]) >= 2.0
    ref = Streams.arr(s.ref, "position")[after]
    assert (ref == POINTS[-1]).all() and (Streams.arr(s.ref, "velocity")[after] == 0).all()
    e = np.abs(ref - Streams.arr(s.true, "position")[after]).max(axis=0)
    assert (e < HOLD_TOL).all(), e
    # During the move the error stays small too (the engine's number, here the stream's).
    assert np.abs(r.q_d - r.q_true).max() < 0.05
    assert probe.spin_until(
        lambda: diag_of(diag, "arm2dof").get("trajectory") == "succeeded", 10.0
    ), diag_of(diag, "arm2dof")


def test_an_abort_holds_the_measured_position_and_a_refusal_changes_nothing(
    nodes: Nodes, probe: Probe
) -> None:
    times, points = (2.0, 4.0), ((0.5, 0.3), (0.0, -0.3))
    # The abort must land before times[-1] - 2 s and be followed by 2 s of hold: the run
    # needs to reach times[-1] (0.1 s more against rounding), no further.
    duration = times[-1] + 0.1
    s = Streams(probe)
    ctrl, pub = start_controller(nodes, probe)
    pub.publish(message(times, points))
    assert probe.spin_until(lambda: lines(ctrl, "trajectory accepted"), 10.0), ctrl.output()
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", f"duration:={duration}",
        "-p", "start_subscribers:=2",
    )  # fmt: skip
    # Mid-move: a refused trajectory (beyond position_limit), then an abort.
    assert probe.spin_until(lambda: bool(s.ref) and stamp(s.ref[-1]) > 0.5e9, 120.0)
    pub.publish(message((10.0,), ((20.0, 0.0),)))
    assert probe.spin_until(lambda: lines(ctrl, "trajectory refused"), 10.0), ctrl.output()
    assert "position_limit" in lines(ctrl, "trajectory refused")[0]
    pub.publish(JointTrajectory(joint_names=list(ifc.DEFAULT_JOINTS)))
    assert probe.spin_until(lambda: lines(ctrl, "trajectory aborted"), 10.0), ctrl.output()
    probe.spin_until(lambda: sim.poll() is not None, 300.0)
    assert sim.poll() == 0, sim.output()
    n = round(duration * 800) + 1
    probe.spin_until(lambda: min(len(s.ref), len(s.true), len(s.js)) >= n, 10)
    assert len(s.ref) == len(s.true) == len(s.js) == n
    t = np.array([stamp(m) for m in s.ref]) * 1e-9
    ref = Streams.arr(s.ref, "position")
    vel = Streams.arr(s.ref, "velocity")
    # Until the abort the reference is the accepted trajectory's, exactly (the refusal
    # changed nothing); from it on, a measured position held at rest.
    tr = expected(times, points)
    want = np.array([tr.sample(x).q for x in t])
    k = int(np.flatnonzero(np.any(ref != want, axis=1))[0])
    assert 0.5 < t[k] < times[-1] - 2.0, f"abort at t = {t[k]} s: too late to judge 2 s of hold"
    assert (ref[k:] == ref[k]).all() and (vel[k:] == 0.0).all()
    measured = Streams.arr(s.js, "position")
    assert any((measured[j] == ref[k]).all() for j in range(k - 50, k)), "not a measured q"
    held = t >= t[k]
    assert t[held][-1] - t[k] >= 2.0
    e = np.abs(ref[held] - Streams.arr(s.true, "position")[held]).max(axis=0)
    assert (e < HOLD_TOL).all(), e


def test_goto_and_trajectory_commands_reach_the_controller(
    nodes: Nodes, probe: Probe, ros_env: dict[str, str], tmp_path: Path
) -> None:
    Streams(probe)  # the readers start_controller waits to be matched with
    ctrl, _ = start_controller(nodes, probe)

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "arm2dof_control.apps.cli", *args],
            env=ros_env, capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip

    res = cli("goto", "0.3", "-0.2", "--time", "2")
    assert res.returncode == 0, res.stderr
    assert probe.spin_until(lambda: lines(ctrl, "trajectory accepted"), 10.0), ctrl.output()
    assert "goal [0.3, -0.2]" in lines(ctrl, "trajectory accepted")[0]
    path = tmp_path / "move.yaml"
    path.write_text(
        "joint_names: [elbow, shoulder]\n"
        "points:\n"
        "  - {time_from_start: 1.0, positions: [0.1, 0.2]}\n"
        "  - {time_from_start: 2.0, positions: [0.0, -0.1]}\n"
    )
    res = cli("trajectory", str(path))
    assert res.returncode == 0, res.stderr
    assert probe.spin_until(lambda: len(lines(ctrl, "trajectory accepted")) == 2, 10.0)
    assert "goal [-0.1, 0.0]" in lines(ctrl, "trajectory accepted")[1]  # by name
    path.write_text("points: [{time_from_start: 0, positions: [0, 0]}]\n")
    res = cli("trajectory", str(path))
    assert res.returncode == 2 and "point 0: time_from_start" in res.stderr, res.stderr


def test_reactivation_holds_the_measured_position_not_the_trajectory(
    nodes: Nodes, probe: Probe
) -> None:
    # ros2_control #674: after deactivate/activate the reference must not jump to where the
    # trajectory would be by now; it holds the latest measured position at rest.
    ctrl = nodes.controller("-p", "rate_hz:=0.0", "-p", "input_timeout:=10.0")
    sim = FakeSim(probe)
    sim.connect()
    pub = probe.publisher(JointTrajectory, ifc.JOINT_TRAJECTORY.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 20.0)
    for k in range(5):
        sim.step(k)
    pub.publish(message((2.0,), ((0.5, 0.5),)))
    assert probe.spin_until(lambda: lines(ctrl, "trajectory accepted"), 10.0), ctrl.output()
    for k in range(5, 40):
        sim.step(k)
    sim.settle()
    moving = sim.ref[-1]
    assert any(abs(v) > 1e-3 for v in moving.velocity), moving  # on the trajectory
    assert probe.change_state(ifc.CONTROLLER_NODE, "deactivate")
    assert probe.change_state(ifc.CONTROLLER_NODE, "activate")
    assert probe.spin_until(lambda: lines(ctrl, "law restarted: holding"), 10.0), ctrl.output()
    sim.step(40)
    sim.settle()
    last_q = sim.sent[39][1]  # the latest measured sample before the activation
    assert tuple(sim.ref[-1].position) == last_q and tuple(sim.ref[-1].velocity) == (0.0, 0.0)


def test_a_recorded_trajectory_is_analysed_per_segment_as_the_engine_tracked_it(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    # controller + recorder + lockstep sim: the bag holds the trajectory messages and the
    # controller's statuses (the tolerances in force); the analysis finds the accepted one
    # (not the refused one) at its exact law times and gives the error per segment that the
    # offline engine's run of the same reference gives.
    from arm2dof_control.analysis.extract import load_run
    from arm2dof_control.analysis.metrics import segment_errors
    from arm2dof_control.analysis.report import trajectory_entry, trajectory_markdown
    from arm2dof_control.ros.start_barrier import STATUS_QOS, RecorderStatus

    out = tmp_path / "run"
    rec = nodes.node(
        "arm2dof_control.nodes.recorder_node", "-p", f"output:={out}",
        "-p", "use_sim_time:=true", "-p", "discovery_period:=0.1",
    )  # fmt: skip
    rec.wait_ready(log_line="recording to", timeout=30.0)
    path_tol, goal_tol, goal_time = (0.05, 1e-6), (0.03, 0.02), 0.4
    ctrl = nodes.controller(
        "--params-file", SCENARIO, "--params-file", str(CONFIG / "smc.yaml"),
        "-p", "rate_hz:=0.0", "-p", "use_sim_time:=true", "-p", "reference.type:=hold",
        "-p", f"trajectory.path_tolerance:={list(path_tol)}",
        "-p", f"trajectory.goal_tolerance:={list(goal_tol)}",
        "-p", f"trajectory.goal_time:={goal_time}",
    )  # fmt: skip
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    pub = probe.publisher(JointTrajectory, ifc.JOINT_TRAJECTORY.path)
    # Both readers (controller, recorder) matched our writer, and the recorder's readers
    # matched it and the controller's /diagnostics writer (its status says so), so neither
    # the trajectories nor the statuses they cause are lost to discovery.
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 2, 30.0), rec.output()
    status: list[DiagnosticStatus] = []
    probe.subscriptions["status"] = probe.node.create_subscription(
        DiagnosticStatus, ifc.RECORDER_STATUS.path, status.append, STATUS_QOS
    )

    def recorder_matched() -> bool:
        st = RecorderStatus.from_msg(status[-1]) if status else None
        m = {} if st is None else st.matched
        need = (ifc.DIAGNOSTICS.path, ifc.JOINT_TRAJECTORY.path)
        return all(m.get(t, (0, 0))[0] >= 1 for t in need)

    assert probe.spin_until(recorder_matched, 30.0), rec.output()
    probe.spin_for(0.5)  # (the writers' side of the same matches: not visible from here)
    pub.publish(message((0.05,), ((1.0, 1.0),)))  # refused (torque), recorded all the same
    assert probe.spin_until(lambda: lines(ctrl, "trajectory refused"), 10.0), ctrl.output()
    pub.publish(message(TIMES, POINTS))
    assert probe.spin_until(lambda: lines(ctrl, "trajectory accepted"), 10.0), ctrl.output()
    duration = TIMES[-1] + 1.0
    sim = nodes.sim(
        "--params-file", SCENARIO, "-p", "mode:=lockstep", "-p", f"duration:={duration}",
        "-p", "start_subscribers:=2", "-p", "start_recorder:=true",
    )  # fmt: skip
    probe.spin_until(lambda: sim.poll() is not None, 300.0)
    assert sim.poll() == 0, sim.output()
    assert probe.spin_until(
        lambda: diag_of(diag, "arm2dof_controller").get("trajectory") == "succeeded", 10.0
    ), diag_of(diag, "arm2dof_controller")
    violations = int(diag_of(diag, "arm2dof_controller")["trajectory_path_violations"])
    assert rec.stop(timeout=20.0) == 0, rec.output()

    run_ = load_run(out)
    assert run_.counts[ifc.JOINT_TRAJECTORY.path] == 2
    (tr,) = run_.trajectories  # the refused one is not there
    assert tr.knots == (0.0, *TIMES) and tr.end is None  # law time 0 = the first sample
    assert tr.path_tolerance == path_tol and tr.goal_tolerance == goal_tol
    assert tr.goal_time == goal_time
    entry = trajectory_entry(run_, tr)
    assert entry["goal"] == "reached" and TIMES[-1] <= entry["goal_t"] <= TIMES[-1] + goal_time
    segs = entry["segments"]
    assert [(g["t_start"], g["t_end"]) for g in segs] == [(0.0, TIMES[0]), TIMES]
    # Joint 2's path tolerance of 1e-6 rad is broken in both segments, as the controller
    # counted; joint 1's 0.05 rad alone would hold.
    assert violations > 0 and all(g["path_violated"] for g in segs)
    # The engine's run of the same reference: the same error per segment.
    sc = default_scenario("smc", "a", duration=duration)
    sc = replace(sc, controller=replace(sc.controller, reference=expected(TIMES, POINTS)))
    r = run(sc)
    t_eng = r.stamp - r.stamp[0]
    want = segment_errors(t_eng, r.q_d - r.q, tr)
    assert len(want) == len(segs) == 2
    for g, w in zip(segs, want, strict=True):
        assert g["n_samples"] == w.n_samples > 100
        assert w.rmse is not None and w.max_abs is not None
        for k, joint in enumerate(ifc.DEFAULT_JOINTS):
            assert abs(g["rmse"][joint] - w.rmse[k]) <= 1e-9
            assert abs(g["max_abs_error"][joint] - w.max_abs[k]) <= 1e-9
        assert max(w.max_abs) < 0.05
    table = trajectory_markdown({"runs": [{"name": "run", "trajectories": [entry]}]})
    assert table.count("\n| run | 0 |") == 2 and "reached at" in table, table
    assert "max \\|e\\| shoulder" in table  # a pipe in a Markdown cell is escaped
