"""The true arm: rigid-body dynamics, joint friction, external disturbance, RK4 sub-steps.

The dynamics are :func:`arm2dof_control.model.forward_dynamics_terms` (Eq. 2) with the
plant's own :class:`~arm2dof_control.model.ArmParams` (so mass or length mismatch against the
controller's nominal model is a parameter; the reflected rotor inertia ``ratio^2 J_rotor``
is part of the true plant). The net joint torque is

    tau_net = tau_motor - f(qd) + d(t)

with friction ``f`` (Coulomb + viscous + optional Stribeck, smoothed by ``tanh(v / v_eps)``
so RK4 stays accurate) and disturbance ``d`` (sinusoid + step + seeded noise; the paper's
``E(t)``, Eq. 4). The motor torque is held constant over a sub-step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arm2dof_control.model import ArmParams, forward_dynamics_terms, total_energy
from arm2dof_sim.actuator import DriveParams

Pair = tuple[float, float]


class PlantError(ValueError):
    """Plant parameters or inputs are invalid."""


def _pair(name: str, value: Sequence[float], *, positive: bool = False) -> Pair:
    items = [float(v) for v in value]
    if len(items) != 2 or not all(math.isfinite(v) for v in items):
        raise PlantError(f"{name} must be 2 finite numbers, got {list(value)!r}")
    if positive and not all(v > 0.0 for v in items):
        raise PlantError(f"{name} must be > 0, got {items}")
    return items[0], items[1]


def _nonneg(name: str, value: Pair) -> None:
    if min(value) < 0.0:
        raise PlantError(f"{name} must be >= 0, got {value}")


@dataclass(frozen=True)
class FrictionParams:
    """Joint friction (our assumption; N m, N m s/rad, rad/s per joint).

    ``f(v) = (coulomb + stribeck exp(-(v/stribeck_velocity)^2)) tanh(v/smoothing_velocity)
    + viscous v``; ``stribeck`` is the breakaway torque above Coulomb (0 = no Stribeck).
    """

    coulomb: Pair = (0.3, 0.2)
    viscous: Pair = (0.2, 0.1)
    stribeck: Pair = (0.0, 0.0)
    stribeck_velocity: Pair = (0.1, 0.1)
    smoothing_velocity: float = 0.005

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous", "stribeck"):
            object.__setattr__(self, name, _pair(f"friction.{name}", getattr(self, name)))
            _nonneg(f"friction.{name}", getattr(self, name))
        object.__setattr__(
            self,
            "stribeck_velocity",
            _pair("friction.stribeck_velocity", self.stribeck_velocity, positive=True),
        )
        if not (math.isfinite(self.smoothing_velocity) and self.smoothing_velocity > 0.0):
            raise PlantError(f"smoothing_velocity must be > 0, got {self.smoothing_velocity!r}")

    @classmethod
    def none(cls) -> FrictionParams:
        """No friction at all."""
        return cls(coulomb=(0.0, 0.0), viscous=(0.0, 0.0), stribeck=(0.0, 0.0))

    def torque(self, joint: int, v: float) -> float:
        """Friction torque of ``joint`` (0 or 1) at joint speed ``v``; opposes motion."""
        fc = self.coulomb[joint]
        fs = self.stribeck[joint]
        if fs > 0.0:
            x = v / self.stribeck_velocity[joint]
            fc += fs * math.exp(-x * x)
        return fc * math.tanh(v / self.smoothing_velocity) + self.viscous[joint] * v


@dataclass(frozen=True)
class DisturbanceParams:
    """External joint torque ``d(t)`` (N m): sum of a sinusoid, a step and seeded noise.

    Noise: zero-mean Gaussian with ``noise_std`` per joint, constant over each cell of a
    fixed grid of ``noise_period_ns``; cell ``k``'s value is a function of ``(seed, k)``
    only, so it does not depend on the plant sub-step. Everything zero = no disturbance.
    """

    sine_amplitude: Pair = (0.0, 0.0)
    sine_frequency: Pair = (1.0, 1.0)
    sine_phase: Pair = (0.0, 0.0)
    step_amplitude: Pair = (0.0, 0.0)
    step_time: float = 0.0
    noise_std: Pair = (0.0, 0.0)
    seed: int = 0
    noise_period_ns: int = 1_000_000

    def __post_init__(self) -> None:
        for name in ("sine_amplitude", "sine_phase", "step_amplitude", "noise_std"):
            object.__setattr__(self, name, _pair(f"disturbance.{name}", getattr(self, name)))
        _nonneg("disturbance.noise_std", self.noise_std)
        object.__setattr__(
            self,
            "sine_frequency",
            _pair("disturbance.sine_frequency", self.sine_frequency, positive=True),
        )
        if not math.isfinite(self.step_time):
            raise PlantError(f"step_time must be finite, got {self.step_time!r}")
        if self.noise_period_ns <= 0:
            raise PlantError(f"noise_period_ns must be > 0, got {self.noise_period_ns!r}")
        if self.seed < 0:
            raise PlantError(f"seed must be >= 0, got {self.seed!r}")

    @property
    def has_sine(self) -> bool:
        """True if the sinusoid is non-zero."""
        return self.sine_amplitude != (0.0, 0.0)

    @property
    def has_noise(self) -> bool:
        """True if the noise is non-zero."""
        return self.noise_std != (0.0, 0.0)


class NoiseSequence:
    """Standard normal pairs ``n(k)``, a pure function of ``(seed, k)`` (cached by chunk)."""

    CHUNK = 4096

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self._chunk_index = -1
        self._a: list[float] = []
        self._b: list[float] = []

    def value(self, k: int) -> Pair:
        """The pair for grid cell ``k`` >= 0."""
        c, r = divmod(k, self.CHUNK)
        if c != self._chunk_index:
            draws = np.random.default_rng([self.seed, c]).standard_normal((2, self.CHUNK))
            self._a, self._b = draws[0].tolist(), draws[1].tolist()
            self._chunk_index = c
        return self._a[r], self._b[r]


def default_arm() -> ArmParams:
    """The paper's arm plus the reflected rotor inertia of the default drives."""
    j = DriveParams().reflected_inertia
    return ArmParams(rotor_inertia=(j, j))


@dataclass(frozen=True)
class PlantParams:
    """The true plant: arm (with reflected rotor inertia), friction, disturbance."""

    arm: ArmParams = field(default_factory=default_arm)
    friction: FrictionParams = field(default_factory=FrictionParams)
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)


class Plant:
    """State ``(q, qd)`` of the true arm, advanced by :meth:`step` (classic RK4)."""

    def __init__(self, params: PlantParams, q0: Sequence[float], qd0: Sequence[float]) -> None:
        self.params = params
        self._arm = params.arm
        fr = params.friction
        self._fc = fr.coulomb
        self._fv = fr.viscous
        self._fs = fr.stribeck
        self._vs = fr.stribeck_velocity
        self._veps = fr.smoothing_velocity
        self._stribeck = fr.stribeck != (0.0, 0.0)
        self._friction = self._stribeck or fr.coulomb != (0.0, 0.0) or fr.viscous != (0.0, 0.0)
        d = params.disturbance
        self._dist = d
        self._noise = NoiseSequence(d.seed) if d.has_noise else None
        self._held = d.has_noise or d.step_amplitude != (0.0, 0.0)
        self._w = (2.0 * math.pi * d.sine_frequency[0], 2.0 * math.pi * d.sine_frequency[1])
        self.reset(q0, qd0)

    def reset(self, q0: Sequence[float], qd0: Sequence[float]) -> None:
        """Set the state."""
        self.q1, self.q2 = _pair("q0", q0)
        self.v1, self.v2 = _pair("qd0", qd0)

    @property
    def q(self) -> Pair:
        """Joint positions (rad)."""
        return self.q1, self.q2

    @property
    def qd(self) -> Pair:
        """Joint velocities (rad/s)."""
        return self.v1, self.v2

    def energy(self) -> float:
        """Total mechanical energy of the arm (J)."""
        return total_energy(self._arm, (self.q1, self.q2), (self.v1, self.v2))

    def friction(self, v1: float, v2: float) -> Pair:
        """Friction torques at joint speeds ``(v1, v2)``."""
        if not self._friction:
            return 0.0, 0.0
        fc1, fc2 = self._fc
        if self._stribeck:
            x1 = v1 / self._vs[0]
            x2 = v2 / self._vs[1]
            fc1 += self._fs[0] * math.exp(-x1 * x1)
            fc2 += self._fs[1] * math.exp(-x2 * x2)
        e = self._veps
        return (
            fc1 * math.tanh(v1 / e) + self._fv[0] * v1,
            fc2 * math.tanh(v2 / e) + self._fv[1] * v2,
        )

    def held_disturbance(self, t_ns: int) -> Pair:
        """Step + noise part of ``d`` for the sub-step starting at ``t_ns`` (held over it)."""
        d = self._dist
        d1 = d2 = 0.0
        if t_ns * 1e-9 >= d.step_time:
            d1, d2 = d.step_amplitude
        if self._noise is not None:
            n1, n2 = self._noise.value(t_ns // d.noise_period_ns)
            d1 += d.noise_std[0] * n1
            d2 += d.noise_std[1] * n2
        return d1, d2

    def sine_disturbance(self, t: float) -> Pair:
        """Sinusoidal part of ``d`` at time ``t`` (s)."""
        d = self._dist
        a1, a2 = d.sine_amplitude
        return (
            a1 * math.sin(self._w[0] * t + d.sine_phase[0]),
            a2 * math.sin(self._w[1] * t + d.sine_phase[1]),
        )

    def disturbance(self, t_ns: int) -> Pair:
        """Total disturbance torque at the start of the sub-step at ``t_ns``."""
        h1, h2 = self.held_disturbance(t_ns)
        s1, s2 = self.sine_disturbance(t_ns * 1e-9)
        return h1 + s1, h2 + s2

    def step(self, tau1: float, tau2: float, t_ns: int, h_ns: int) -> None:
        """Advance by ``h_ns`` from time ``t_ns`` with motor torques ``tau`` held (RK4)."""
        h = h_ns * 1e-9
        u1, u2 = tau1, tau2
        if self._held:
            e1, e2 = self.held_disturbance(t_ns)
            u1 += e1
            u2 += e2
        arm = self._arm
        fric = self.friction
        sine = self._dist.has_sine
        q1, q2, v1, v2 = self.q1, self.q2, self.v1, self.v2
        if sine:
            t0 = t_ns * 1e-9
            s0 = self.sine_disturbance(t0)
            sm = self.sine_disturbance(t0 + 0.5 * h)
            s1 = self.sine_disturbance(t0 + h)
        else:
            s0 = sm = s1 = (0.0, 0.0)
        # k1
        f1, f2 = fric(v1, v2)
        a1, a2 = forward_dynamics_terms(arm, q1, q2, v1, v2, u1 + s0[0] - f1, u2 + s0[1] - f2)
        hh = 0.5 * h
        # k2
        bq1, bq2 = q1 + hh * v1, q2 + hh * v2
        bv1, bv2 = v1 + hh * a1, v2 + hh * a2
        f1, f2 = fric(bv1, bv2)
        b1, b2 = forward_dynamics_terms(arm, bq1, bq2, bv1, bv2, u1 + sm[0] - f1, u2 + sm[1] - f2)
        # k3
        cq1, cq2 = q1 + hh * bv1, q2 + hh * bv2
        cv1, cv2 = v1 + hh * b1, v2 + hh * b2
        f1, f2 = fric(cv1, cv2)
        c1, c2 = forward_dynamics_terms(arm, cq1, cq2, cv1, cv2, u1 + sm[0] - f1, u2 + sm[1] - f2)
        # k4
        dq1, dq2 = q1 + h * cv1, q2 + h * cv2
        dv1, dv2 = v1 + h * c1, v2 + h * c2
        f1, f2 = fric(dv1, dv2)
        d1, d2 = forward_dynamics_terms(arm, dq1, dq2, dv1, dv2, u1 + s1[0] - f1, u2 + s1[1] - f2)
        h6 = h / 6.0
        self.q1 = q1 + h6 * (v1 + 2.0 * (bv1 + cv1) + dv1)
        self.q2 = q2 + h6 * (v2 + 2.0 * (bv2 + cv2) + dv2)
        self.v1 = v1 + h6 * (a1 + 2.0 * (b1 + c1) + d1)
        self.v2 = v2 + h6 * (a2 + 2.0 * (b2 + c2) + d2)
