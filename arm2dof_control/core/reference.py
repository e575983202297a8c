"""Desired joint trajectories: each gives ``q_d, q_d', q_d''`` consistently at any time.

The paper does not give its trajectory; these are ours (documented in docs/scenario.md).
All are pure functions of time, so the same reference gives the same numbers in the
offline engine, the sim and the controller node. The arithmetic is in plain-float functions
(:func:`sine_scalar`, :func:`min_jerk_scalar`, :func:`fourier_scalar`) that the classes call
and :mod:`arm2dof_sim.offline.tick` compiles with numba.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from arm2dof_control import schema
from arm2dof_control.core.laws import Pair, RefSample
from arm2dof_control.errors import Arm2dofError

#: Position, velocity and acceleration of one joint.
Pair3 = tuple[float, float, float]
#: Accepted ranges: angles (rad) and times (s) of a reference; generous physical bounds.
ANGLE_MAX = 100.0
TIME_MAX = 1e6


class ReferenceSpecError(Arm2dofError, ValueError):
    """A reference's parameters are invalid."""


class Reference(Protocol):
    """Anything that samples a desired trajectory."""

    def sample(self, t: float) -> RefSample:
        """Return ``(q_d, q_d', q_d'')`` at time ``t`` (s since the run started)."""
        ...


@dataclass(frozen=True)
class Hold:
    """Constant set-point ``q``."""

    q: Pair = schema.value((0.0, 0.0), "held position", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)

    def __post_init__(self) -> None:
        schema.check(self, ReferenceSpecError)

    def sample(self, t: float) -> RefSample:
        """Constant position, zero velocity and acceleration."""
        return RefSample(self.q, (0.0, 0.0), (0.0, 0.0))


@dataclass(frozen=True)
class Sine:
    """``q_d = offset + amplitude sin(2 pi f t + phase)`` per joint."""

    amplitude: Pair = schema.value(
        (0.5, 0.5), "sine amplitude", "rad", low=-ANGLE_MAX, high=ANGLE_MAX
    )
    frequency: Pair = schema.positive((0.25, 0.25), "sine frequency", "Hz", high=1e3)
    offset: Pair = schema.value((0.0, 0.0), "sine offset", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)
    phase: Pair = schema.value((0.0, 0.0), "sine phase", "rad", low=-1e3, high=1e3)

    def __post_init__(self) -> None:
        schema.check(self, ReferenceSpecError)

    def sample(self, t: float) -> RefSample:
        """Analytic position, velocity and acceleration of the sine."""
        a1, a2 = self.amplitude
        f1, f2 = self.frequency
        o1, o2 = self.offset
        p1, p2 = self.phase
        q1, q2, v1, v2, x1, x2 = sine_scalar(a1, a2, f1, f2, o1, o2, p1, p2, t)
        return RefSample((q1, q2), (v1, v2), (x1, x2))


def sine_joint(amp: float, f: float, offset: float, phase: float, t: float) -> Pair3:
    """Position, velocity and acceleration of one joint's sine at ``t`` (compiled by the
    offline tick with its callers)."""
    w = 2.0 * math.pi * f
    arg = w * t + phase
    s, c = math.sin(arg), math.cos(arg)
    return offset + amp * s, amp * w * c, -amp * w * w * s


def sine_scalar(
    a1: float,
    a2: float,
    f1: float,
    f2: float,
    o1: float,
    o2: float,
    p1: float,
    p2: float,
    t: float,
) -> tuple[float, float, float, float, float, float]:
    """``(q1, q2, qd1, qd2, qdd1, qdd2)`` of :class:`Sine` at ``t`` from plain floats."""
    q1, v1, x1 = sine_joint(a1, f1, o1, p1, t)
    q2, v2, x2 = sine_joint(a2, f2, o2, p2, t)
    return q1, q2, v1, v2, x1, x2


def quintic_blend(s: float) -> Pair3:
    """Minimum-jerk blend ``10 s^3 - 15 s^4 + 6 s^5`` and its first two derivatives in s.

    ``(1 - s)^2`` is the product ``u * u`` (correctly rounded, and what numba computes for it
    too; libm's ``pow(u, 2)`` differs from it in the last bit about once in a thousand).
    """
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = s * s
    u = 1.0 - s
    return (
        s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        30.0 * s2 * (u * u),
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


def min_jerk_scalar(
    s1: float, s2: float, g1: float, g2: float, t0: float, duration: float, t: float
) -> tuple[float, float, float, float, float, float]:
    """``(q1, q2, qd1, qd2, qdd1, qdd2)`` of :class:`MinimumJerk` at ``t`` from plain floats."""
    T = duration
    b, bd, bdd = quintic_blend((t - t0) / T)
    d1, d2 = g1 - s1, g2 - s2
    return (
        s1 + d1 * b,
        s2 + d2 * b,
        d1 * bd / T,
        d2 * bd / T,
        d1 * bdd / (T * T),
        d2 * bdd / (T * T),
    )


@dataclass(frozen=True)
class MinimumJerk:
    """Minimum-jerk point-to-point move from ``start`` to ``goal`` over ``[t0, t0 + duration]``."""

    start: Pair = schema.value((0.0, 0.0), "start position", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)
    goal: Pair = schema.value((0.5, 0.5), "goal position", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)
    t0: float = schema.value(
        0.0, "start time of the move (law time)", "s", low=-TIME_MAX, high=TIME_MAX
    )
    duration: float = schema.positive(2.0, "duration of the move", "s", high=TIME_MAX)

    def __post_init__(self) -> None:
        schema.check(self, ReferenceSpecError)

    def sample(self, t: float) -> RefSample:
        """Quintic blend; at rest before ``t0`` and after ``t0 + duration``."""
        s1, s2 = self.start
        g1, g2 = self.goal
        q1, q2, v1, v2, x1, x2 = min_jerk_scalar(s1, s2, g1, g2, self.t0, self.duration, t)
        return RefSample((q1, q2), (v1, v2), (x1, x2))


@dataclass(frozen=True)
class SmoothStep:
    """A step from ``start`` to ``goal`` at ``t0``, smoothed by a minimum-jerk rise of ``rise``.

    ``rise`` is the 0-to-100% rise time; a pure step is the limit ``rise -> 0`` and is not
    offered, since its derivatives do not exist.
    """

    start: Pair = schema.value((0.0, 0.0), "start position", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)
    goal: Pair = schema.value((0.3, 0.3), "goal position", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)
    t0: float = schema.value(
        0.5, "start time of the step (law time)", "s", low=-TIME_MAX, high=TIME_MAX
    )
    rise: float = schema.positive(0.2, "0-100% rise time", "s", high=TIME_MAX)

    def __post_init__(self) -> None:
        schema.check(self, ReferenceSpecError)

    def _mj(self) -> MinimumJerk:
        return MinimumJerk(self.start, self.goal, self.t0, self.rise)

    def sample(self, t: float) -> RefSample:
        """Position, velocity and acceleration of the smoothed step."""
        s1, s2 = self.start
        g1, g2 = self.goal
        q1, q2, v1, v2, x1, x2 = min_jerk_scalar(s1, s2, g1, g2, self.t0, self.rise, t)
        return RefSample((q1, q2), (v1, v2), (x1, x2))


#: Number of harmonics of :class:`Fourier` per joint.
HARMONICS = 5
Coeffs = tuple[float, float, float, float, float]


def fourier_joint(
    wf: float, offset: float, a: Sequence[float], b: Sequence[float], t: float
) -> Pair3:
    """``offset + sum_k (a_k sin(k wf t) + b_k cos(k wf t))`` and its two derivatives."""
    q, v, x = offset, 0.0, 0.0
    for k in range(len(a)):
        w = (k + 1) * wf
        s, c = math.sin(w * t), math.cos(w * t)
        q += a[k] * s + b[k] * c
        v += w * (a[k] * c - b[k] * s)
        x -= w * w * (a[k] * s + b[k] * c)
    return q, v, x


def fourier_scalar(
    base_frequency: float,
    o1: float,
    o2: float,
    a1: Sequence[float],
    b1: Sequence[float],
    a2: Sequence[float],
    b2: Sequence[float],
    t: float,
) -> tuple[float, float, float, float, float, float]:
    """``(q1, q2, qd1, qd2, qdd1, qdd2)`` of :class:`Fourier` at ``t`` (offsets ``o``,
    sine and cosine coefficients ``a``, ``b`` per joint; compiled by the offline tick)."""
    wf = 2.0 * math.pi * base_frequency
    q1, v1, x1 = fourier_joint(wf, o1, a1, b1, t)
    q2, v2, x2 = fourier_joint(wf, o2, a2, b2, t)
    return q1, q2, v1, v2, x1, x2


@dataclass(frozen=True)
class Fourier:
    """Periodic band-limited excitation (Swevers et al. 1997): per joint ``offset + sum over
    k = 1..HARMONICS of (a_k sin(k wf t) + b_k cos(k wf t))``, ``wf = 2 pi base_frequency``;
    its band is ``base_frequency`` to ``HARMONICS * base_frequency``. ``arm2dof excite``
    chooses the coefficients (docs/identification.md)."""

    base_frequency: float = schema.positive(
        0.1, "fundamental frequency (the period is its inverse)", "Hz", high=100.0
    )
    offset: Pair = schema.value((0.0, 0.0), "mean position", "rad", low=-ANGLE_MAX, high=ANGLE_MAX)
    sin1: Coeffs = schema.value(
        (0.2, -0.1, 0.0, 0.0, 0.0),
        "joint 1 sine coefficients a_k",
        "rad",
        low=-ANGLE_MAX,
        high=ANGLE_MAX,
    )
    cos1: Coeffs = schema.value(
        (0.0, 0.0, 0.0, 0.0, 0.0),
        "joint 1 cosine coefficients b_k",
        "rad",
        low=-ANGLE_MAX,
        high=ANGLE_MAX,
    )
    sin2: Coeffs = schema.value(
        (0.2, -0.1, 0.0, 0.0, 0.0),
        "joint 2 sine coefficients a_k",
        "rad",
        low=-ANGLE_MAX,
        high=ANGLE_MAX,
    )
    cos2: Coeffs = schema.value(
        (0.0, 0.0, 0.0, 0.0, 0.0),
        "joint 2 cosine coefficients b_k",
        "rad",
        low=-ANGLE_MAX,
        high=ANGLE_MAX,
    )

    def __post_init__(self) -> None:
        schema.check(self, ReferenceSpecError)

    def sample(self, t: float) -> RefSample:
        """Analytic position, velocity and acceleration of the two Fourier series."""
        o1, o2 = self.offset
        q1, q2, v1, v2, x1, x2 = fourier_scalar(
            self.base_frequency, o1, o2, self.sin1, self.cos1, self.sin2, self.cos2, t
        )
        return RefSample((q1, q2), (v1, v2), (x1, x2))


REFERENCE_TYPES: dict[str, type] = {
    "hold": Hold,
    "sine": Sine,
    "min_jerk": MinimumJerk,
    "smooth_step": SmoothStep,
    "fourier": Fourier,
}
