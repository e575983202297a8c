"""Desired joint trajectories: each gives ``q_d, q_d', q_d''`` consistently at any time.

The paper does not give its trajectory; these are ours (documented in docs/scenario.md).
All are pure functions of time, so the same reference gives the same numbers in the
offline engine, the sim and the controller node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from arm2dof_control import schema
from arm2dof_control.laws import Pair, RefSample

#: Accepted ranges: angles (rad) and times (s) of a reference; generous physical bounds.
ANGLE_MAX = 100.0
TIME_MAX = 1e6


class ReferenceError(ValueError):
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
        schema.check(self, ReferenceError)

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
        schema.check(self, ReferenceError)

    def sample(self, t: float) -> RefSample:
        """Analytic position, velocity and acceleration of the sine."""
        q: list[float] = []
        v: list[float] = []
        a: list[float] = []
        for i in range(2):
            w = 2.0 * math.pi * self.frequency[i]
            arg = w * t + self.phase[i]
            amp = self.amplitude[i]
            s, c = math.sin(arg), math.cos(arg)
            q.append(self.offset[i] + amp * s)
            v.append(amp * w * c)
            a.append(-amp * w * w * s)
        return RefSample((q[0], q[1]), (v[0], v[1]), (a[0], a[1]))


def _quintic(s: float) -> tuple[float, float, float]:
    """Minimum-jerk blend ``10 s^3 - 15 s^4 + 6 s^5`` and its first two derivatives in s."""
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    s2 = s * s
    return (
        s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        30.0 * s2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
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
        schema.check(self, ReferenceError)

    def sample(self, t: float) -> RefSample:
        """Quintic blend; at rest before ``t0`` and after ``t0 + duration``."""
        T = self.duration
        b, bd, bdd = _quintic((t - self.t0) / T)
        q = tuple(a + (g - a) * b for a, g in zip(self.start, self.goal, strict=True))
        v = tuple((g - a) * bd / T for a, g in zip(self.start, self.goal, strict=True))
        acc = tuple((g - a) * bdd / (T * T) for a, g in zip(self.start, self.goal, strict=True))
        return RefSample((q[0], q[1]), (v[0], v[1]), (acc[0], acc[1]))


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
        schema.check(self, ReferenceError)

    def _mj(self) -> MinimumJerk:
        return MinimumJerk(self.start, self.goal, self.t0, self.rise)

    def sample(self, t: float) -> RefSample:
        """Position, velocity and acceleration of the smoothed step."""
        return self._mj().sample(t)


REFERENCE_TYPES: dict[str, type] = {
    "hold": Hold,
    "sine": Sine,
    "min_jerk": MinimumJerk,
    "smooth_step": SmoothStep,
}
