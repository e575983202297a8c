"""Joint trajectories as a reference: points in time, a C2 quintic spline through them.

A :class:`Trajectory` starts at law time ``t0`` from a start state (the reference in force at
``t0``: position, velocity and acceleration, so there is no step) and passes through its
points at ``t0 + time``. Every segment is the quintic Hermite polynomial that matches
position, velocity and acceleration at both ends; neighbouring segments share their knot's
three values, so ``q_d``, ``q_d'`` and ``q_d''`` are continuous (C2) wherever the point
gives them or not:

- velocities not given: at an inner point the mean of the two neighbouring chord slopes,
  0 where they differ in sign (no overshoot of a turning point); at the last point 0;
- accelerations not given: the mean of the neighbouring velocity slopes at an inner
  point, 0 at the last point.

The last point must be at rest (given velocities and accelerations 0 there), and after it
the reference holds its position with zero velocity and acceleration. Before ``t0`` the
reference is ``prior`` (the one it replaced), or the start state held.

:func:`check` is the acceptance test (position, velocity and the nominal model's torque
with a margin, sampled every control period); :class:`TrajectoryConfig` holds its margin
and the tracking tolerances. Pure (no ROS).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from arm2dof_control import schema
from arm2dof_control.core.laws import Pair, RefSample
from arm2dof_control.core.model import (
    ArmParams,
    coriolis_scalar,
    gravity_scalar,
    mass_matrix_scalar,
    scalar_args,
)
from arm2dof_control.core.reference import (
    ANGLE_MAX,
    REFERENCE_TYPES,
    TIME_MAX,
    Reference,
    ReferenceSpecError,
)
from arm2dof_control.errors import Arm2dofError

#: Longest trajectory accepted (s from its start to its last point).
DURATION_MAX = 3600.0
#: Most points per trajectory.
POINTS_MAX = 10_000
#: Most samples :func:`check` takes between the knots (bounded work per trajectory).
CHECK_SAMPLES_MAX = 2000


class TrajectoryRefused(Arm2dofError, ValueError):
    """A trajectory was refused as a whole (the message names the point and the limit)."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """Acceptance margin and tracking tolerances of the ``trajectory`` reference.

    A tolerance of 0 is not checked (as in ros2_controllers' joint_trajectory_controller).
    """

    torque_margin: float = schema.value(
        0.8,
        "a trajectory is refused if the nominal model needs more than this fraction of the "
        "torque limit for it",
        low=0.01,
        high=1.0,
    )
    path_tolerance: Pair = schema.nonnegative(
        (0.0, 0.0), "largest |e| while a trajectory runs (0 = not checked)", "rad", high=ANGLE_MAX
    )
    goal_tolerance: Pair = schema.nonnegative(
        (0.02, 0.02),
        "largest |e| once goal_time after a trajectory's last point has passed (0 = not "
        "checked); also the hold tolerance",
        "rad",
        high=ANGLE_MAX,
    )
    goal_time: float = schema.nonnegative(
        0.5, "time after the last point to be within goal_tolerance", "s", high=TIME_MAX
    )

    def __post_init__(self) -> None:
        schema.check(self)


def quintic_coefficients(
    p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, h: float
) -> tuple[float, float, float, float, float, float]:
    """Coefficients ``c0..c5`` of ``p(s) = sum c_k s^k`` on ``[0, h]`` matching position,
    velocity and acceleration at both ends."""
    d = p1 - p0
    h2 = h * h
    return (
        p0,
        v0,
        0.5 * a0,
        (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h2) / (2.0 * h2 * h),
        (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h2) / (2.0 * h2 * h2),
        (12.0 * d - 6.0 * (v1 + v0) * h - (a0 - a1) * h2) / (2.0 * h2 * h2 * h),
    )


def _poly(c: Sequence[float], s: float) -> tuple[float, float, float]:
    c0, c1, c2, c3, c4, c5 = c
    q = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    v = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
    a = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
    return q, v, a


def _estimate(knots_t: list[float], x: list[float]) -> list[float]:
    """Derivative estimates at inner knots (mean of neighbouring slopes, 0 at a sign
    change); the caller sets both ends."""
    out = [0.0] * len(x)
    for k in range(1, len(x) - 1):
        s0 = (x[k] - x[k - 1]) / (knots_t[k] - knots_t[k - 1])
        s1 = (x[k + 1] - x[k]) / (knots_t[k + 1] - knots_t[k])
        out[k] = 0.0 if s0 * s1 <= 0.0 else 0.5 * (s0 + s1)
    return out


@dataclass(frozen=True)
class Trajectory:
    """A C2 quintic spline from a start state through points (module docstring).

    ``times`` (s after ``t0``, increasing, > 0) and ``positions`` (one pair per point) are
    required; ``velocities`` and ``accelerations`` are either empty (estimated) or one pair
    per point.
    """

    t0: float
    start: RefSample
    times: tuple[float, ...]
    positions: tuple[Pair, ...]
    velocities: tuple[Pair, ...] = ()
    accelerations: tuple[Pair, ...] = ()
    prior: Reference | None = None
    _knots: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _coef: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...] = field(
        init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        n = len(self.times)
        if n == 0:
            raise ReferenceSpecError("a trajectory needs at least one point")
        if n > POINTS_MAX:
            raise ReferenceSpecError(f"a trajectory has at most {POINTS_MAX} points, got {n}")
        if len(self.positions) != n:
            raise ReferenceSpecError(f"{len(self.positions)} positions for {n} points")
        for name, given in (
            ("velocities", self.velocities),
            ("accelerations", self.accelerations),
        ):
            if given and len(given) != n:
                raise ReferenceSpecError(f"{len(given)} {name} for {n} points (0 or {n})")
        if not (math.isfinite(self.t0) and abs(self.t0) <= TIME_MAX):
            raise ReferenceSpecError(f"t0 {self.t0!r} is not a finite time within {TIME_MAX} s")
        if not all(math.isfinite(x) for x in (*self.start.q, *self.start.qd, *self.start.qdd)):
            raise ReferenceSpecError(f"start state is not finite: {self.start}")
        last = 0.0
        for k, t in enumerate(self.times):
            if not (math.isfinite(t) and t > last):
                raise ReferenceSpecError(
                    f"point {k}: time_from_start {t!r} s is not after {last!r} s (increasing, > 0)"
                )
            last = t
        if last > DURATION_MAX:
            raise ReferenceSpecError(f"point {n - 1}: {last} s is beyond {DURATION_MAX} s")
        for name, rows in (
            ("position", self.positions),
            ("velocity", self.velocities),
            ("acceleration", self.accelerations),
        ):
            for k, row in enumerate(rows):
                if len(row) != 2 or not all(math.isfinite(x) for x in row):
                    raise ReferenceSpecError(
                        f"point {k}: {name} {list(row)} is not 2 finite values"
                    )
        for name, rows in (("velocity", self.velocities), ("acceleration", self.accelerations)):
            if rows and rows[-1] != (0.0, 0.0):
                raise ReferenceSpecError(
                    f"point {n - 1}: the last point must be at rest to be held, {name} "
                    f"{list(rows[-1])}"
                )
        knots = (self.t0, *(self.t0 + t for t in self.times))
        coef = []
        for j in range(2):
            x = [self.start.q[j], *(p[j] for p in self.positions)]
            rel = [0.0, *self.times]
            v = (
                [self.start.qd[j], *(r[j] for r in self.velocities)]
                if self.velocities
                else _estimate(rel, x)
            )
            v[0], v[-1] = self.start.qd[j], (self.velocities[-1][j] if self.velocities else 0.0)
            a = (
                [self.start.qdd[j], *(r[j] for r in self.accelerations)]
                if self.accelerations
                else _estimate(rel, v)
            )
            a[0], a[-1] = self.start.qdd[j], 0.0
            coef.append(
                tuple(
                    quintic_coefficients(
                        x[k], v[k], a[k], x[k + 1], v[k + 1], a[k + 1], rel[k + 1] - rel[k]
                    )
                    for k in range(n)
                )
            )
        object.__setattr__(self, "_knots", knots)
        object.__setattr__(self, "_coef", tuple(zip(coef[0], coef[1], strict=True)))

    @property
    def t_end(self) -> float:
        """Law time of the last point."""
        return self._knots[-1]

    @property
    def goal(self) -> Pair:
        """Position of the last point (held after it)."""
        return self.positions[-1]

    def sample(self, t: float) -> RefSample:
        """The spline at ``t``; ``prior`` (or the start held) before ``t0``, the goal held
        after the last point."""
        knots = self._knots
        if t < knots[0]:
            if self.prior is not None:
                return self.prior.sample(t)
            return RefSample(self.start.q, (0.0, 0.0), (0.0, 0.0))
        if t >= knots[-1]:
            return RefSample(self.goal, (0.0, 0.0), (0.0, 0.0))
        lo, hi = 0, len(knots) - 1  # knots[lo] <= t < knots[hi]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if knots[mid] <= t:
                lo = mid
            else:
                hi = mid
        c1, c2 = self._coef[lo]
        s = t - knots[lo]
        q1, v1, a1 = _poly(c1, s)
        q2, v2, a2 = _poly(c2, s)
        return RefSample((q1, q2), (v1, v2), (a1, a2))

    def without_prior(self) -> Trajectory:
        """The same trajectory with no prior (holding the start before ``t0``)."""
        if self.prior is None:
            return self
        return Trajectory(
            self.t0, self.start, self.times, self.positions, self.velocities, self.accelerations
        )


@dataclass(frozen=True)
class Waypoints:
    """A trajectory from parameters (``reference.type: trajectory``): from ``start`` at rest
    at law time ``t0`` through ``(positions1[k], positions2[k])`` at ``t0 + times[k]``,
    velocities and accelerations estimated (:class:`Trajectory`), the last point held."""

    start: Pair = schema.value(
        (0.0, 0.0), "start position, at rest", "rad", low=-ANGLE_MAX, high=ANGLE_MAX
    )
    t0: float = schema.value(0.0, "law time of the start", "s", low=-TIME_MAX, high=TIME_MAX)
    times: tuple[float, ...] = schema.positive(
        (1.0, 2.0),
        "time of each point after t0 (increasing)",
        "s",
        high=DURATION_MAX,
        fixed_length=False,
    )
    positions1: tuple[float, ...] = schema.value(
        (0.3, 0.0),
        "joint 1 position of each point",
        "rad",
        low=-ANGLE_MAX,
        high=ANGLE_MAX,
        fixed_length=False,
    )
    positions2: tuple[float, ...] = schema.value(
        (-0.2, 0.0),
        "joint 2 position of each point",
        "rad",
        low=-ANGLE_MAX,
        high=ANGLE_MAX,
        fixed_length=False,
    )
    _traj: Trajectory = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        schema.check(self, ReferenceSpecError)
        n = len(self.times)
        if not (len(self.positions1) == len(self.positions2) == n):
            raise ReferenceSpecError(
                f"times, positions1 and positions2 need one value per point: {n}, "
                f"{len(self.positions1)}, {len(self.positions2)}"
            )
        start = RefSample(self.start, (0.0, 0.0), (0.0, 0.0))
        pos = tuple(zip(self.positions1, self.positions2, strict=True))
        object.__setattr__(self, "_traj", Trajectory(self.t0, start, self.times, pos))

    def trajectory(self) -> Trajectory:
        """The spline."""
        return self._traj

    def sample(self, t: float) -> RefSample:
        """The spline at ``t`` (the start held before ``t0``)."""
        return self._traj.sample(t)


def replacing(
    current: Reference,
    t_last: float | None,
    t_start: float | None,
    times: Sequence[float],
    positions: Sequence[Pair],
    velocities: Sequence[Pair] = (),
    accelerations: Sequence[Pair] = (),
    lead: float = 0.0,
) -> Trajectory:
    """The trajectory through the points that replaces ``current`` (the reference in force,
    last stepped at law time ``t_last``; None: not stepped yet, law time 0) from ``t_start``
    (None, or a time before ``t_last + lead``: from ``t_last + lead``, "now"). It starts
    from ``current``'s position, velocity and acceleration there and keeps ``current`` as
    the reference before it, so a step at any time sees no jump (a trajectory already under
    way drops its own prior: one level deep). ReferenceSpecError if the points are
    malformed."""
    now = (t_last if t_last is not None else 0.0) + lead
    t0 = now if t_start is None else max(t_start, now)
    prior = current
    if isinstance(current, Trajectory) and t_last is not None and t_last >= current.t0:
        prior = current.without_prior()
    return Trajectory(
        t0,
        current.sample(t0),
        tuple(times),
        tuple(positions),
        tuple(velocities),
        tuple(accelerations),
        prior,
    )


#: Every reference type by its ``reference.type`` name: the analytic ones
#: (:data:`~arm2dof_control.core.reference.REFERENCE_TYPES`) and ``trajectory``.
ALL_REFERENCE_TYPES: dict[str, type] = {**REFERENCE_TYPES, "trajectory": Waypoints}


def check(
    traj: Trajectory,
    model: ArmParams,
    position_limit: float,
    velocity_limit: float,
    torque_limits: Pair,
    margin: float,
    dt: float,
) -> None:
    """Refuse ``traj`` (:class:`TrajectoryRefused`, one line naming the point and the limit)
    if, sampled every ``dt`` within each segment (coarser if the whole would take more than
    :data:`CHECK_SAMPLES_MAX` samples) and at every point, it leaves
    ``|q| <= position_limit`` or ``|q'| <= velocity_limit``, or needs a nominal torque
    ``M(q) q'' + N(q, q') + G(q)`` beyond ``margin`` times the torque limit."""
    knots = traj._knots
    dt = max(dt, (knots[-1] - knots[0]) / CHECK_SAMPLES_MAX)
    l1, l2, m1, m2, g, j1, j2, paper = scalar_args(model)
    lim = (margin * torque_limits[0], margin * torque_limits[1])
    for seg, (c1, c2) in enumerate(traj._coef):
        h = knots[seg + 1] - knots[seg]
        steps = math.ceil(h / dt)
        for i in range(steps + 1):
            s = min(i * dt, h)
            q1, v1, a1 = _poly(c1, s)
            q2, v2, a2 = _poly(c2, s)
            q, v = (q1, q2), (v1, v2)
            point = f"point {seg} (t = {knots[seg] + s - knots[0]:.4f} s from start)"
            for j in range(2):
                if not abs(q[j]) <= position_limit:
                    raise TrajectoryRefused(
                        f"trajectory refused: {point}: joint {j + 1} position {q[j]:.4g} rad "
                        f"beyond position_limit {position_limit:g} rad"
                    )
                if not abs(v[j]) <= velocity_limit:
                    raise TrajectoryRefused(
                        f"trajectory refused: {point}: joint {j + 1} velocity {v[j]:.4g} rad/s "
                        f"beyond velocity_limit {velocity_limit:g} rad/s"
                    )
            m11, m12, m22 = mass_matrix_scalar(l1, l2, m1, m2, j1, j2, q2)
            n1, n2 = coriolis_scalar(l1, l2, m2, paper, q2, v1, v2)
            g1, g2 = gravity_scalar(l1, l2, m1, m2, g, q1, q2)
            tau = (m11 * a1 + m12 * a2 + n1 + g1, m12 * a1 + m22 * a2 + n2 + g2)
            for j in range(2):
                if not abs(tau[j]) <= lim[j]:
                    raise TrajectoryRefused(
                        f"trajectory refused: {point}: joint {j + 1} nominal torque "
                        f"{tau[j]:.4g} N m beyond {margin:g} x torque limit "
                        f"{torque_limits[j]:g} N m"
                    )


#: States of :class:`TrajectoryMonitor`.
IDLE, RUNNING, SETTLING, SUCCEEDED, GOAL_MISSED, ABORTED = (
    "idle",
    "running",
    "settling",
    "succeeded",
    "goal_missed",
    "aborted",
)
#: The number of each state in ``~/state``'s ``trajectory`` column (docs/ros_interface.md).
STATE_CODES: dict[str, int] = {
    IDLE: 0,
    RUNNING: 1,
    SETTLING: 2,
    SUCCEEDED: 3,
    GOAL_MISSED: 4,
    ABORTED: 5,
}


class TrajectoryMonitor:
    """The tolerances of the trajectory in force, judged on every step.

    While it runs, the largest ``|e|`` per joint is kept and compared with
    ``path_tolerance``; from its last point on, ``goal_tolerance`` must hold by
    ``goal_time`` after it (``succeeded`` at the first step within it, else
    ``goal_missed``). A tolerance of 0 is not checked. Reported, not enforced: the reference
    goes on to hold the goal either way.
    """

    def __init__(self, cfg: TrajectoryConfig) -> None:
        self.cfg = cfg
        self.traj: Trajectory | None = None
        self.state = IDLE
        self.max_error: list[float] = [0.0, 0.0]
        self.path_violations = 0
        self.accepted = 0
        self.refused = 0
        self.last_refusal = ""
        #: Law times of the start and the last point of the latest accepted trajectory.
        self.t0: float | None = None
        self.t_end: float | None = None

    def start(self, traj: Trajectory) -> None:
        """A newly accepted trajectory (replacing the one in force)."""
        self.traj, self.state, self.max_error = traj, RUNNING, [0.0, 0.0]
        self.accepted += 1
        self.t0, self.t_end = traj.t0, traj.t_end

    def abort(self) -> None:
        """The trajectory in force was aborted (the reference holds)."""
        self.traj, self.state = None, ABORTED

    def refuse(self, why: str) -> None:
        """A trajectory was refused (``why``: the one line)."""
        self.refused += 1
        self.last_refusal = why

    def update(self, t: float, e: Pair) -> None:
        """Judge the tracking error ``e`` at law time ``t``."""
        tr = self.traj
        if tr is None or self.state in (SUCCEEDED, GOAL_MISSED) or t < tr.t0:
            return
        cfg = self.cfg
        a = (abs(e[0]), abs(e[1]))
        if t < tr.t_end:
            m = self.max_error
            m[0], m[1] = max(m[0], a[0]), max(m[1], a[1])
            if any(tol > 0.0 and x > tol for x, tol in zip(a, cfg.path_tolerance, strict=True)):
                self.path_violations += 1
            return
        self.state = SETTLING
        if all(tol <= 0.0 or x <= tol for x, tol in zip(a, cfg.goal_tolerance, strict=True)):
            self.state = SUCCEEDED
        elif t > tr.t_end + cfg.goal_time:
            self.state = GOAL_MISSED

    def columns(self) -> tuple[float, float]:
        """The trajectory columns of ``~/state``
        (:data:`arm2dof_control.ros_interface.TRAJECTORY_STATE_LABELS`): the state's code in
        :data:`STATE_CODES` and the count of steps outside the path tolerance."""
        return float(STATE_CODES[self.state]), float(self.path_violations)

    def values(self) -> dict[str, str]:
        """Key/value pairs for /diagnostics (``trajectory_t0``/``trajectory_t_end``: law times
        of the latest accepted trajectory, exact ``repr``; "" before the first)."""
        cfg = self.cfg
        return {
            "trajectory": self.state,
            "trajectories_accepted": str(self.accepted),
            "trajectories_refused": str(self.refused),
            "trajectory_last_refusal": self.last_refusal,
            "trajectory_max_error": f"{self.max_error[0]:.6g},{self.max_error[1]:.6g}",
            "trajectory_path_violations": str(self.path_violations),
            "trajectory_t0": "" if self.t0 is None else repr(self.t0),
            "trajectory_t_end": "" if self.t_end is None else repr(self.t_end),
            "path_tolerance": ",".join(f"{x:g}" for x in cfg.path_tolerance),
            "goal_tolerance": ",".join(f"{x:g}" for x in cfg.goal_tolerance),
            "goal_time": f"{cfg.goal_time:g}",
        }


def monitor_columns(
    t: Sequence[float],
    e: Sequence[Pair],
    traj: Trajectory | None,
    cfg: TrajectoryConfig,
    t_abort: float = math.inf,
) -> list[tuple[float, float]]:
    """The trajectory columns of ``~/state`` (:meth:`TrajectoryMonitor.columns`) of a run
    whose steps have law times ``t`` and tracking errors ``e``, ``traj`` accepted before the
    first step (None: no trajectory, the idle columns): a :class:`TrajectoryMonitor` judging
    every step as a node does, the trajectory aborted before the first step at or after
    ``t_abort`` (another reference set). A row whose time is not after the previous row's
    repeats it (a tick that saw no new sample, no step)."""
    if len(t) != len(e):
        raise ValueError(f"{len(t)} times for {len(e)} errors")
    m = TrajectoryMonitor(cfg)
    if traj is None:
        return [m.columns()] * len(t)
    m.start(traj)
    out: list[tuple[float, float]] = []
    last = -math.inf
    cols = m.columns()
    for k, (tk, ek) in enumerate(zip(t, e, strict=True)):
        if m.traj is None:  # aborted: nothing changes any more
            out.extend([cols] * (len(t) - k))
            break
        if tk > last:
            if tk >= t_abort:
                m.abort()
            else:
                m.update(tk, (ek[0], ek[1]))
            last = tk
            cols = m.columns()
        out.append(cols)
    return out
