"""The trajectory reference: C2 at its knots, exact endpoints, whole refusals, holding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm2dof_control.core.controller import CONTROL_PERIOD_NS, Controller, ControllerConfig
from arm2dof_control.core.model import ArmParams
from arm2dof_control.core.reference import Hold, ReferenceSpecError, Sine
from arm2dof_control.core.trajectory import Trajectory, TrajectoryRefused, check

DT = CONTROL_PERIOD_NS * 1e-9
SINE = Sine(amplitude=(0.3, 0.2), frequency=(0.5, 0.7))
POINTS = ((0.4, -0.2), (0.1, 0.3), (0.6, 0.25))
TIMES = (0.8, 1.5, 2.6)


def traj(**kw: object) -> Trajectory:
    t0 = 0.37
    args: dict[str, object] = dict(
        t0=t0, start=SINE.sample(t0), times=TIMES, positions=POINTS, prior=SINE
    )
    args.update(kw)
    return Trajectory(**args)  # type: ignore[arg-type]


def jumps(tr: Trajectory, t: float, eps: float) -> np.ndarray:
    a, b = tr.sample(t - eps), tr.sample(t + eps)
    return np.abs(np.array([a.q, a.qd, a.qdd]) - np.array([b.q, b.qd, b.qdd]))


@pytest.mark.parametrize("given", ["none", "velocities", "both"])
def test_q_qd_qdd_are_continuous_at_every_knot_and_at_the_start(given: str) -> None:
    kw: dict[str, object] = {}
    if given != "none":
        kw["velocities"] = ((0.2, 0.1), (-0.3, 0.0), (0.0, 0.0))
    if given == "both":
        kw["accelerations"] = ((1.0, -1.0), (0.5, 0.2), (0.0, 0.0))
    tr = traj(**kw)
    # Within one control period of a knot, each of q, q', q'' moves by at most the next
    # derivative's bound times 2 dt (jerk bounded by 1e3 rad/s^3 for these points): a jump
    # would show as a difference of order 1 instead.
    bound = np.array([[2 * DT * 10] * 2, [2 * DT * 100] * 2, [2 * DT * 1e3] * 2])
    for k in [tr.t0, *(tr.t0 + t for t in TIMES)]:
        assert (jumps(tr, k, DT) <= bound).all(), (k, jumps(tr, k, DT))
        # and the gap shrinks with the step: it is continuity, not a small step
        assert (jumps(tr, k, DT / 100) <= bound / 50).all()


def test_endpoints_are_exact_and_the_goal_is_held_at_rest() -> None:
    tr = traj(velocities=((0.2, 0.1), (-0.3, 0.0), (0.0, 0.0)))
    assert tr.sample(tr.t0) == SINE.sample(tr.t0)  # from the current reference, no step
    for t, p, v in zip(TIMES, POINTS, tr.velocities, strict=True):
        s = tr.sample(tr.t0 + t)
        assert s.q == pytest.approx(p, abs=1e-12)
        assert s.qd == pytest.approx(v, abs=1e-12)
    for t in (tr.t_end, tr.t_end + 1.0, tr.t_end + 1e5):
        assert tr.sample(t) == (POINTS[-1], (0.0, 0.0), (0.0, 0.0))
    assert tr.sample(0.1) == SINE.sample(0.1)  # before t0: the reference it replaced


def test_estimated_velocity_is_zero_at_a_turning_point() -> None:
    tr = traj()
    # Point 0 (0.4) is a maximum of joint 1 between the start (~0.3 sin) and 0.1.
    assert tr.sample(tr.t0 + TIMES[0]).qd[0] == 0.0


@pytest.mark.parametrize(
    ("kw", "words"),
    [
        (dict(times=(0.8, 0.8, 2.6)), "point 1: time_from_start"),
        (dict(times=(0.0, 1.5, 2.6)), "point 0: time_from_start"),
        (dict(positions=POINTS[:2]), "2 positions for 3 points"),
        (dict(positions=((0.4, math.nan), *POINTS[1:])), "point 0: position"),
        (dict(velocities=((0, 0),) * 2 + ((0.1, 0.0),)), "last point must be at rest"),
        (dict(times=()), "at least one point"),
    ],
)
def test_malformed_trajectories_are_refused_with_the_point(kw: dict, words: str) -> None:
    with pytest.raises(ReferenceSpecError, match=words):
        traj(**kw)


def test_check_refuses_position_velocity_and_torque_naming_point_and_limit() -> None:
    p, lim = ArmParams(), (13.8, 13.8)
    tr = traj()
    check(tr, p, 10.0, 50.0, lim, 0.8, DT)  # accepted
    with pytest.raises(TrajectoryRefused, match=r"point 2 .*joint 1 position .*position_limit"):
        check(traj(positions=(*POINTS[:2], (3.0, 0.2))), p, 2.0, 50.0, lim, 0.8, DT)
    with pytest.raises(TrajectoryRefused, match=r"point 0 .*velocity .*velocity_limit 0.5"):
        check(tr, p, 10.0, 0.5, lim, 0.8, DT)
    fast = traj(times=(0.01, 0.02, 0.03))
    with pytest.raises(TrajectoryRefused, match=r"nominal torque .* beyond 0.8 x torque limit"):
        check(fast, p, 10.0, 1e4, lim, 0.8, DT)
    # Gravity alone: holding the arm out costs G(q); a margin below it refuses even a slow move.
    with pytest.raises(TrajectoryRefused, match="nominal torque"):
        check(tr, p, 10.0, 50.0, (0.5, 0.5), 0.8, DT)


def test_controller_tracks_an_override_and_a_hold_replaces_it_without_a_jump() -> None:
    c = Controller(ControllerConfig(reference=SINE))
    q = (0.0, 0.0)
    for k in range(10):
        c.step(k * DT, q, (0.0, 0.0))
    t_last = c.t_last
    assert t_last is not None
    tr = Trajectory(t_last, c.reference.sample(t_last), TIMES, POINTS)
    c.set_reference(tr)
    step = c.step(t_last + DT, q, (0.0, 0.0))
    assert step.ref == tr.sample(t_last + DT)
    assert np.allclose(step.ref.q, SINE.sample(t_last + DT).q, atol=1e-4)  # no step
    c.set_reference(Hold(q))  # abort: hold the measured position
    assert c.step(t_last + 2 * DT, q, (0.0, 0.0)).ref == ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    c.reset()  # re-activation: the configured reference again
    assert c.override is None


def test_a_parameter_file_trajectory_is_the_same_spline_and_checks_its_lengths() -> None:
    from arm2dof_control.core.controller_params import ParamError, controller_config

    vals = {
        "reference.type": "trajectory",
        "reference.trajectory.start": [0.1, -0.1],
        "reference.trajectory.times": [0.5, 1.0, 1.5],
        "reference.trajectory.positions1": [0.1, 0.2, 0.3],
        "reference.trajectory.positions2": [0.0, 0.1, 0.0],
    }
    ref = controller_config(vals).core.reference
    start = Hold((0.1, -0.1)).sample(0.0)
    same = Trajectory(0.0, start, (0.5, 1.0, 1.5), ((0.1, 0.0), (0.2, 0.1), (0.3, 0.0)))
    assert [ref.sample(t) for t in np.linspace(-1, 2, 301)] == [
        same.sample(t) for t in np.linspace(-1, 2, 301)
    ]
    with pytest.raises((ParamError, ReferenceSpecError), match="one value per point"):
        controller_config({**vals, "reference.trajectory.positions2": [0.0, 0.1]})


def test_monitor_judges_path_and_goal_tolerance() -> None:
    from arm2dof_control.core.trajectory import TrajectoryConfig, TrajectoryMonitor

    cfg = TrajectoryConfig(path_tolerance=(0.05, 0.0), goal_tolerance=(0.01, 0.01), goal_time=0.5)
    tr = Trajectory(0.0, Hold((0.0, 0.0)).sample(0.0), (1.0,), ((0.3, 0.2),))
    m = TrajectoryMonitor(cfg)
    m.start(tr)
    m.update(0.5, (0.06, 0.5))  # joint 2's path tolerance 0 = not checked
    assert (m.state, m.path_violations, m.max_error) == ("running", 1, [0.06, 0.5])
    m.update(1.2, (0.02, 0.0))
    assert m.state == "settling"
    m.update(1.6, (0.005, -0.005))
    assert m.state == "succeeded"
    m.start(tr)
    m.update(1.0, (0.02, 0.0))
    m.update(1.51, (0.02, 0.0))  # goal_time passed outside goal_tolerance
    assert m.state == "goal_missed"
    m.abort()
    assert m.values()["trajectory"] == "aborted" and m.values()["trajectories_accepted"] == "2"


def test_state_codes_are_distinct_for_every_monitor_state_and_columns_carry_them() -> None:
    from arm2dof_control.core import trajectory as tj
    from arm2dof_control.ros_interface import TRAJECTORY_STATE_LABELS

    states = (tj.IDLE, tj.RUNNING, tj.SETTLING, tj.SUCCEEDED, tj.GOAL_MISSED, tj.ABORTED)
    assert set(tj.STATE_CODES) == set(states)
    assert sorted(tj.STATE_CODES.values()) == list(range(len(states)))
    m = tj.TrajectoryMonitor(tj.TrajectoryConfig(path_tolerance=(0.01, 0.01)))
    assert len(m.columns()) == len(TRAJECTORY_STATE_LABELS)
    assert m.columns() == (tj.STATE_CODES[tj.IDLE], 0.0)
    m.start(Trajectory(0.0, Hold((0.0, 0.0)).sample(0.0), (1.0,), ((0.3, 0.2),)))
    m.update(0.1, (0.02, 0.0))
    assert m.columns() == (tj.STATE_CODES[tj.RUNNING], 1.0)
    m.abort()
    assert m.columns() == (tj.STATE_CODES[tj.ABORTED], 1.0)


def test_monitor_columns_replay_the_monitor_step_by_step() -> None:
    from arm2dof_control.core import trajectory as tj

    cfg = tj.TrajectoryConfig(path_tolerance=(0.01, 0.01), goal_tolerance=(0.005, 0.005))
    tr = traj(prior=None, t0=0.2)
    n = round((tr.t_end + 1.0) / DT)
    t = [k * DT for k in range(n)]
    rng = np.random.default_rng(3)
    e = [(float(a), float(b)) for a, b in rng.normal(0.0, 0.006, size=(n, 2))]
    e = [(x, y) if k * DT < tr.t_end + 0.3 else (0.0, 0.0) for k, (x, y) in enumerate(e)]
    m = tj.TrajectoryMonitor(cfg)
    m.start(tr)
    want = []
    for tk, ek in zip(t, e, strict=True):
        m.update(tk, ek)
        want.append(m.columns())
    got = tj.monitor_columns(t, e, tr, cfg)
    assert got == want
    codes = {c for c, _ in got}
    assert {tj.STATE_CODES[x] for x in (tj.RUNNING, tj.SETTLING, tj.SUCCEEDED)} <= codes
    assert 0 < got[-1][1] < n  # some steps outside the path tolerance, not all
    # A repeated row (a tick without a new sample) repeats the columns, counting nothing.
    dup_t = [t[0], *(x for x in t[1:] for _ in range(2))]
    dup_e = [e[0], *(x for x in e[1:] for _ in range(2))]
    dup = tj.monitor_columns(dup_t, dup_e, tr, cfg)
    assert dup[::2] == got[: len(dup[::2])] and dup[-1] == got[-1]
    # No trajectory: idle; an abort: aborted from the first step at or after it.
    assert tj.monitor_columns(t, e, None, cfg) == [(tj.STATE_CODES[tj.IDLE], 0.0)] * n
    k = n // 3
    ab = tj.monitor_columns(t, e, tr, cfg, t_abort=t[k])
    assert ab[:k] == got[:k]
    assert ab[k:] == [(tj.STATE_CODES[tj.ABORTED], got[k - 1][1])] * (n - k)
    with pytest.raises(ValueError, match="2 times for 1 errors"):
        tj.monitor_columns([0.0, 1.0], [(0.0, 0.0)], tr, cfg)


def test_a_replacing_trajectory_takes_over_where_the_reference_in_force_is() -> None:
    from arm2dof_control.core.trajectory import replacing

    # Not stepped yet: from law time 0, the reference there at its start, kept before it.
    first = replacing(SINE, None, None, TIMES, POINTS)
    assert (first.t0, first.start, first.prior) == (0.0, SINE.sample(0.0), SINE)
    # Under way, a start already past is now (t_last): no step there, the old one before it
    # (itself without its own prior: one level deep).
    old = traj()
    now = 1.0
    new = replacing(old, now, 0.2, (0.5,), ((0.0, 0.0),))
    assert new.t0 == now and new.start == old.sample(now)
    assert isinstance(new.prior, Trajectory) and new.prior.prior is None
    assert new.sample(0.9) == old.sample(0.9)
    assert new.sample(now) == old.sample(now)  # q, q', q'' at the take-over: no step
    # A start ahead: the old reference until then.
    later = replacing(old, now, 1.5, (0.5,), ((0.0, 0.0),))
    assert later.t0 == 1.5 and later.sample(1.4) == old.sample(1.4)
    # Before the old one began, its prior is kept (nothing of it ran yet).
    early = replacing(old, 0.1, None, (0.5,), ((0.0, 0.0),))
    assert early.prior is old
    with pytest.raises(ReferenceSpecError, match="point 0"):
        replacing(old, now, None, (0.0,), ((0.0, 0.0),))
