"""The drive node's internal control follows a JointTrajectory on ``~/joint_trajectory``.

``drive_emulator`` + ``drive_node`` (``control: internal``, lockstep: deterministic however
loaded the machine is) in their own processes over the loopback multicast bus, as in
test_drive_node.py; gravity on (the default scenario's arm). Every wait is on a condition;
the trajectory's times are law time (SYNC count), not wall time.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rosproc import Nodes, Probe, diag_of, drain, stamp
from sensor_msgs.msg import JointState
from test_drive_node import lifecycle, start_chain
from test_trajectory import message
from trajectory_msgs.msg import JointTrajectory

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.processes import Process
from arm2dof_control.core.reference import Hold
from arm2dof_control.core.trajectory import Trajectory
from arm2dof_sim.offline.engine import default_scenario

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: The tolerances this test sets (rad): path while the trajectory runs, goal after it
#: (also the hold tolerance), goal_time (s).
PATH_TOL = (0.01, 0.01)
GOAL_TOL = (0.01, 0.01)
GOAL_TIME = 0.5
#: Lockstep: the next SYNC right after each cycle; never skip one.
LOCKSTEP = ("-p", "pace:=false", "-p", "tpdo_timeout:=2.0")
#: Paced (1 kHz on the wall clock, the cycle running on while a trajectory is checked); a
#: late answer of the loaded machine's emulator delays a cycle instead of missing it.
PACED = ("-p", "pace:=true", "-p", "tpdo_timeout:=0.5", "-p", "max_missed_cycles:=1000")
TOLERANCES = (
    *("-p", f"trajectory.path_tolerance:=[{PATH_TOL[0]}, {PATH_TOL[1]}]"),
    *("-p", f"trajectory.goal_tolerance:=[{GOAL_TOL[0]}, {GOAL_TOL[1]}]"),
    *("-p", f"trajectory.goal_time:={GOAL_TIME}"),
)
#: The configured reference: a hold of the emulated arm's start (the scenario's q0 = 0).
HOLD = Hold((0.0, 0.0))
TIMES = (0.8, 1.6, 2.4)
POINTS = ((0.3, -0.2), (0.45, 0.15), (0.2, 0.1))
#: Law time the goal is held for after goal_time (s).
HELD = 2.0
ACCEPTED = re.compile(r"trajectory accepted: \d+ points from t = ([0-9.]+) s to ([0-9.]+) s")


def start(
    nodes: Nodes, probe: Probe, tmp_path: Path, *extra: str, timing: tuple[str, ...] = LOCKSTEP
) -> tuple[Process, Process, Any]:
    """Emulator and drive node (internal, lockstep, hold reference, the test's tolerances),
    configured; the trajectory publisher matched."""
    args = (*timing, "-p", "reference.type:=hold", *TOLERANCES, *extra)
    _, emu, drive = start_chain(nodes, probe, tmp_path, args)
    pub = probe.publisher(JointTrajectory, ifc.DRIVE_JOINT_TRAJECTORY.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 20.0), drive.output()
    return emu, drive, pub


def lines(proc: Process, words: str) -> list[str]:
    return [ln for ln in proc.output().splitlines() if words in ln]


def by_stamp(msgs: list[JointState]) -> dict[int, tuple[float, ...]]:
    """Position by header stamp."""
    return {stamp(m): tuple(m.position) for m in msgs}


@pytest.mark.parametrize("timing", [LOCKSTEP, PACED], ids=["lockstep", "paced"])
def test_internal_control_follows_a_trajectory_holds_its_goal_and_refusals_change_nothing(
    nodes: Nodes, probe: Probe, tmp_path: Path, timing: tuple[str, ...]
) -> None:
    assert default_scenario().sim.plant.arm.g > 9.0  # gravity on: q = 0 is upright
    js = probe.collect(JointState, ifc.JOINT_STATES.path, depth=50000)
    ref = probe.collect(JointState, ifc.DRIVE_REFERENCE.path, depth=50000)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    emu, drive, pub = start(nodes, probe, tmp_path, timing=timing)

    def logs() -> str:
        return drive.output() + emu.output()

    assert lifecycle(probe, "activate"), logs()
    assert probe.spin_until(lambda: len(ref) > 10, 60.0), logs()
    # Refused (beyond position_limit): one line naming the point and the limit.
    pub.publish(message((5.0,), ((20.0, 0.0),)))
    assert probe.spin_until(lambda: lines(drive, "trajectory refused"), 20.0), logs()
    (refusal,) = lines(drive, "trajectory refused")
    assert "point 0" in refusal and "position_limit" in refusal, refusal
    pub.publish(message(TIMES, POINTS, swap=True))  # joints matched by name, not by order
    assert probe.spin_until(lambda: lines(drive, "trajectory accepted"), 20.0), logs()
    (accepted,) = lines(drive, "trajectory accepted")
    got = ACCEPTED.search(accepted)
    assert got is not None, accepted
    t0, t_end = float(got.group(1)), float(got.group(2))
    assert t_end == pytest.approx(t0 + TIMES[-1], abs=2e-6)
    # Refused while the accepted one runs (far too fast for the torque limit).
    pub.publish(message((0.05,), ((1.0, 1.0),)))
    assert probe.spin_until(lambda: len(lines(drive, "trajectory refused")) == 2, 20.0), logs()
    assert "torque limit" in lines(drive, "trajectory refused")[1]
    # Law time from the first cycle's stamp (the SYNC count times the period).
    n = round((t_end + GOAL_TIME + HELD) * 1000) + 1
    assert probe.spin_until(lambda: len(ref) >= n and len(js) >= n, 600.0), logs()
    assert lifecycle(probe, "deactivate"), logs()
    s0 = stamp(js[0])
    t = np.array([(stamp(m) - s0) * 1e-9 for m in ref[:n]])
    assert (np.diff(t) > 0).all() and t[0] == 0.0
    q_ref = np.array([m.position for m in ref[:n]])
    qd_ref = np.array([m.velocity for m in ref[:n]])
    meas = by_stamp(js)
    q = np.array([meas[stamp(m)] for m in ref[:n]])
    # The reference: the hold until t0, then the spline from it (the refusals changed
    # nothing). t0 is logged to 1 us: the spline is compared within what that moves it.
    tr = Trajectory(t0, HOLD.sample(t0), TIMES, POINTS, prior=HOLD)
    want = np.array([tr.sample(x).q for x in t])
    assert (q_ref[t < t0 - 1e-6] == 0.0).all()
    assert np.abs(q_ref - want).max() < 1e-5, np.abs(q_ref - want).max(axis=0)
    # Followed within the path tolerance while it runs, ...
    e = np.abs(q_ref - q)
    running = (t >= t0) & (t < t_end)
    assert running.sum() > 2000
    path_max = e[running].max(axis=0)
    assert (path_max < PATH_TOL).all(), path_max
    # ... within the goal tolerance by goal_time after its end, ...
    settle = (t >= t_end) & (t <= t_end + GOAL_TIME)
    assert (e[settle] < GOAL_TOL).all(axis=1).any(), e[settle].min(axis=0)
    # ... then its goal held at rest below the hold (goal) tolerance for HELD s.
    held = t >= t_end + GOAL_TIME
    assert t[held][-1] - t[held][0] >= HELD - 1e-3
    assert (q_ref[held] == POINTS[-1]).all() and (qd_ref[held] == 0.0).all()
    hold_max = e[held].max(axis=0)
    assert (hold_max < GOAL_TOL).all(), hold_max
    # The node judged the same: no path violation, the goal reached; counted on /diagnostics.
    assert probe.spin_until(
        lambda: diag_of(diag, ifc.DRIVE_NODE + ": drives").get("trajectories_refused") == "2",
        10.0,
    ), diag_of(diag, ifc.DRIVE_NODE + ": drives")
    vals = diag_of(diag, ifc.DRIVE_NODE + ": drives")
    assert vals["trajectory"] == "succeeded", vals
    assert vals["trajectories_accepted"] == "1" and vals["trajectory_path_violations"] == "0"
    assert vals["path_tolerance"] == "0.01,0.01" and vals["goal_tolerance"] == "0.01,0.01"
    reported = [float(x) for x in vals["trajectory_max_error"].split(",")]
    assert np.allclose(reported, path_max, atol=1e-4), (reported, path_max)
    print(f"{accepted}\npath max error {path_max} rad, hold max error {hold_max} rad")


def test_an_abort_and_a_reactivation_hold_the_measured_position(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    js = probe.collect(JointState, ifc.JOINT_STATES.path, depth=50000)
    ref = probe.collect(JointState, ifc.DRIVE_REFERENCE.path, depth=50000)
    emu, drive, pub = start(nodes, probe, tmp_path)

    def logs() -> str:
        return drive.output() + emu.output()

    assert lifecycle(probe, "activate"), logs()
    assert probe.spin_until(lambda: len(ref) > 10, 60.0), logs()
    long = ((6.0, 12.0), ((0.4, 0.3), (0.0, -0.3)))
    pub.publish(message(*long))
    assert probe.spin_until(lambda: lines(drive, "trajectory accepted"), 20.0), logs()
    got = ACCEPTED.search(lines(drive, "trajectory accepted")[0])
    assert got is not None
    t0, t_end = float(got.group(1)), float(got.group(2))
    # Mid-move (moving: the reference's velocity), abort: a trajectory without points.
    assert probe.spin_until(lambda: np.abs(ref[-1].velocity).max() > 0.02, 120.0), logs()
    pub.publish(JointTrajectory(joint_names=list(ifc.DEFAULT_JOINTS)))
    assert probe.spin_until(lambda: lines(drive, "trajectory aborted"), 20.0), logs()
    hold_words = "trajectory aborted (no points): holding the measured position"
    assert lines(drive, hold_words), logs()
    n_abort = len(ref)
    s0 = stamp(js[0])
    # 2 s of law time after the abort.
    assert probe.spin_until(
        lambda: (stamp(ref[-1]) - stamp(ref[n_abort - 1])) * 1e-9 >= 2.5, 300.0
    ), logs()
    q_ref = np.array([m.position for m in ref])
    qd_ref = np.array([m.velocity for m in ref])
    t = np.array([(stamp(m) - s0) * 1e-9 for m in ref])
    # The hold's start: the first sample at rest after the trajectory's (at rest) start.
    k = int(np.flatnonzero((qd_ref == 0.0).all(axis=1) & (t > t0 + 0.01))[0])
    assert t[k] < t_end - 2.0, f"abort at t = {t[k]} s: too late to judge 2 s of hold"
    assert (q_ref[k:] == q_ref[k]).all() and (qd_ref[k:] == 0.0).all()
    meas = by_stamp(js)
    measured = [meas[stamp(m)] for m in ref[k - 50 : k]]
    assert tuple(q_ref[k]) in measured, "not a measured position"
    e = np.abs(np.array([meas[stamp(m)] for m in ref[k:]]) - q_ref[k]).max(axis=0)
    assert (e < GOAL_TOL).all(), e
    # A new trajectory, then deactivate / activate mid-move: the reference does not jump to
    # where the trajectory would be by now (ros2_control #674); it holds the position of
    # the first cycle of the new activation, at rest.
    pub.publish(message((4.0,), ((0.3, 0.3),)))
    assert probe.spin_until(lambda: len(lines(drive, "trajectory accepted")) == 2, 20.0)
    n = len(ref)
    assert probe.spin_until(
        lambda: len(ref) > n + 100 and np.abs(ref[-1].velocity).max() > 0.02, 120.0
    ), logs()
    assert lifecycle(probe, "deactivate"), logs()
    drain(probe, js)
    drain(probe, ref)
    n_js, n_ref = len(js), len(ref)
    assert lifecycle(probe, "activate"), logs()
    assert probe.spin_until(
        lambda: lines(drive, "law restarted: holding the position measured in the first cycle"),
        20.0,
    ), logs()
    assert probe.spin_until(lambda: len(ref) >= n_ref + 1000 and len(js) >= n_js + 1000, 300.0)
    lifecycle(probe, "deactivate")
    first = tuple(js[n_js].position)
    after = ref[n_ref : n_ref + 1000]
    assert stamp(after[0]) == stamp(js[n_js])  # the new activation's cycle 0
    assert all(tuple(m.position) == first and tuple(m.velocity) == (0.0, 0.0) for m in after)
    meas = by_stamp(js)
    e = np.abs(np.array([meas[stamp(m)] for m in after]) - np.array(first)).max(axis=0)
    assert (e < GOAL_TOL).all(), e


@pytest.mark.parametrize(
    ("control", "words"),
    [
        ("external", "trajectory refused: control: external: the law runs in the node that"),
        ("internal", "trajectory refused: the node is unconfigured, not active"),
    ],
)
def test_trajectories_are_refused_with_the_reason_when_not_taken(
    nodes: Nodes, probe: Probe, control: str, words: str
) -> None:
    # No bus is opened before configure, so the node alone suffices (unconfigured).
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    drive = nodes.node("arm2dof_control.nodes.drive_node", "-p", f"control:={control}")
    pub = probe.publisher(JointTrajectory, ifc.DRIVE_JOINT_TRAJECTORY.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() > 0, 30.0), drive.output()
    probe.spin_for(0.5)  # the node's reader matched our writer too
    pub.publish(message((2.0,), ((0.3, -0.2),)))
    assert probe.spin_until(lambda: lines(drive, "trajectory refused"), 20.0), drive.output()
    (line,) = lines(drive, "trajectory refused")
    assert words in line, line
    (res,) = probe.set_parameters("/" + ifc.DRIVE_NODE, {"trajectory.goal_time": 1.0})
    if control == "external":
        assert ifc.JOINT_TRAJECTORY.path in line  # where to send it instead
        assert not res.successful and "not used with control: external" in res.reason
    else:
        assert res.successful, res.reason  # live, as on controller_node
    status = ifc.DRIVE_NODE + ": drives"
    assert probe.spin_until(
        lambda: diag_of(diag, status).get("trajectories_refused") == "1", 10.0
    ), diag_of(diag, status)
    assert diag_of(diag, status)["trajectory"] == "idle"
