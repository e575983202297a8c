"""The true arm: rigid-body dynamics, joint friction, external disturbance, RK4 sub-steps.

The dynamics are :func:`arm2dof_control.core.model.forward_dynamics_trig` (Eq. 2) with the
plant's own :class:`~arm2dof_control.core.model.ArmParams` (so mass or length mismatch against the
controller's nominal model is a parameter; the reflected rotor inertia ``ratio^2 J_rotor``
is part of the true plant). The net joint torque is

    tau_net = tau_motor - f(qd) + d(t)

with friction ``f`` (Coulomb + viscous + optional Stribeck, smoothed by ``tanh(v / v_eps)``
so RK4 stays accurate) and disturbance ``d`` (sinusoid + step + seeded noise; the paper's
``E(t)``, Eq. 4). The motor torque is held constant over a sub-step.

The arithmetic is in module-level functions of plain floats (:func:`friction_torque`,
:func:`held_torque`, :func:`sine_torque`, :func:`sine_torques`, :func:`turned`,
:func:`nudged`, :func:`rk4_step`, :func:`plant_substep`) that the classes call and
:mod:`arm2dof_sim.kernel` compiles with numba, so both paths share every formula. A
sub-step takes the sin and cos of each joint angle and of each disturbance phase at its
start from the previous sub-step's end (:data:`Trig`, carried with the state), or from libm
at the first sub-step of every :data:`ANCHOR_NS` interval and whenever the carried values
belong to another angle; its later RK4 stages and its end turn them by their small angle
increments (docs/architecture.md, "The plant's trig").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from arm2dof_control import schema
from arm2dof_control.core.model import (
    ArmArgs,
    ArmParams,
    forward_dynamics_trig,
    scalar_args,
    total_energy,
)
from arm2dof_control.errors import Arm2dofError
from arm2dof_sim.actuator import DriveParams

Pair = tuple[float, float]


class PlantError(Arm2dofError, ValueError):
    """Plant parameters or inputs are invalid."""


def _pair(name: str, value: Sequence[float], *, positive: bool = False) -> Pair:
    items = [float(v) for v in value]
    if len(items) != 2 or not all(math.isfinite(v) for v in items):
        raise PlantError(f"{name} must be 2 finite numbers, got {list(value)!r}")
    if positive and not all(v > 0.0 for v in items):
        raise PlantError(f"{name} must be > 0, got {items}")
    return items[0], items[1]


#: ``(coulomb1, coulomb2, viscous1, viscous2, stribeck1, stribeck2, stribeck_rate1,
#: stribeck_rate2, smoothing_rate)``: :func:`rk4_step`'s friction argument (a rate is
#: 1 / the velocity, so that the sub-steps multiply instead of divide).
FrictionArgs = tuple[float, float, float, float, float, float, float, float, float]
#: ``(sine_amplitude1, sine_amplitude2, omega1, omega2, sine_phase1, sine_phase2,
#: step_amplitude1, step_amplitude2, step_time, noise_std1, noise_std2)`` (omega in rad/s).
DisturbanceArgs = tuple[
    float, float, float, float, float, float, float, float, float, float, float
]


#: Above this |x|, ``tanh(x)`` is 1 in double precision (``1 - tanh(22) = 1.6e-19``, below
#: half an ulp of 1, 1.1e-16; libm returns exactly +-1 from |x| = 19.06 on).
TANH_ONE = 22.0


def smooth_sign(x: float) -> float:
    """``tanh(x)``, without the libm call where its value is exactly +-1 (``|x| >= 22``)."""
    if x >= TANH_ONE:
        return 1.0
    if x <= -TANH_ONE:
        return -1.0
    return math.tanh(x)


def friction_torque(
    coulomb: float,
    viscous: float,
    stribeck: float,
    stribeck_rate: float,
    smoothing_rate: float,
    v: float,
) -> float:
    """``(Fc + Fs exp(-(v/vs)^2)) tanh(v/v_eps) + Fv v`` at joint speed ``v``; opposes motion.

    ``stribeck_rate`` is ``1 / vs``, ``smoothing_rate`` is ``1 / v_eps``.
    """
    fc = coulomb
    if stribeck > 0.0:
        x = v * stribeck_rate
        fc += stribeck * math.exp(-x * x)
    return fc * smooth_sign(v * smoothing_rate) + viscous * v


def held_torque(t: float, step_time: float, step: float, noise_std: float, noise: float) -> float:
    """Step + noise part of one joint's ``d`` at ``t`` (s); ``noise`` is the cell's N(0, 1)."""
    d = step if t >= step_time else 0.0
    return d + noise_std * noise


def sine_torque(amplitude: float, omega: float, phase: float, t: float) -> float:
    """Sinusoidal part of one joint's ``d`` at ``t`` (s): ``a sin(omega t + phase)``."""
    return amplitude * math.sin(omega * t + phase)


#: The sin and cos a sub-step carries to the next (:func:`plant_substep`): ``(q1, sin q1,
#: cos q1, q2, sin q2, cos q2, t_ns, sin x1, cos x1, sin x2, cos x2)``, each joint's pair
#: with the angle it belongs to, and the disturbance phases' ``x = omega t + phase`` with
#: the start time (ns, as a float) of the sub-step they belong to.
Trig = tuple[float, float, float, float, float, float, float, float, float, float, float]
#: No carried trig (every key NaN: the next sub-step calls libm).
NO_TRIG: Trig = (
    math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan,
    math.nan, math.nan,
)  # fmt: skip
#: A sub-step starting in a new interval of this length (ns) takes its sin and cos from
#: libm, not from the previous sub-step (so turning errors cannot accumulate beyond it).
ANCHOR_NS = 1_000_000


def is_anchor(t_ns: int, h_ns: int) -> bool:
    """True if the sub-step ``[t_ns, t_ns + h_ns]`` is the first to start in an interval of
    :data:`ANCHOR_NS` (it then takes its sin and cos from libm)."""
    return t_ns % ANCHOR_NS < h_ns


#: Largest angle increment (rad) that :func:`turned` takes by its series: the series' first
#: omitted terms are then below 1e-21 relative, far under half an ulp (1.1e-16).
SMALL_ANGLE = 0.01


def turned(s: float, c: float, d: float, x: float) -> tuple[float, float]:
    """``(sin, cos)`` of ``x = x0 + d`` from ``s = sin(x0)``, ``c = cos(x0)`` without libm.

    Angle sum with ``sin(d)`` and ``1 - cos(d)`` by their Taylor series (to ``d^7`` and
    ``d^8``) while ``|d| <= SMALL_ANGLE``; beyond it, libm at ``x``.
    """
    if -SMALL_ANGLE <= d <= SMALL_ANGLE:
        d2 = d * d
        sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0)))
        omc = d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0 - d2 * (1.0 / 40320.0))))
        return s - (s * omc - c * sd), c - (c * omc + s * sd)
    return math.sin(x), math.cos(x)


#: Largest angle increment (rad) that :func:`nudged` takes by its short series (first
#: omitted terms below 1e-18 relative).
TINY_ANGLE = 1e-4


def nudged(
    s: float, c: float, e: float, s0: float, c0: float, d: float, x: float
) -> tuple[float, float]:
    """``(sin, cos)`` of ``x``, an angle ``e`` past the one of ``s``, ``c`` and ``d`` past the
    one of ``s0``, ``c0``.

    While ``|e| <= TINY_ANGLE``, the angle sum with ``sin(e) = e - e^3/6`` and ``1 - cos(e)
    = e^2/2 - e^4/24`` (a shorter chain of operations than :func:`turned`'s); beyond it,
    :func:`turned` from ``s0``, ``c0`` by ``d``.
    """
    if -TINY_ANGLE <= e <= TINY_ANGLE:
        e2 = e * e
        se = e - e * e2 * (1.0 / 6.0)
        omc = e2 * (0.5 - e2 * (1.0 / 24.0))
        return s - (s * omc - c * se), c - (c * omc + s * se)
    return turned(s0, c0, d, x)


def sine_torques(
    amplitude: float, omega: float, phase: float, t0: float, h: float, s0: float, c0: float
) -> tuple[float, float, float, float, float]:
    """:func:`sine_torque` at a sub-step's start ``t0``, middle and end (``h`` s long), and
    the sin and cos of the phase at the end.

    ``s0``, ``c0``: sin and cos of the phase ``omega t0 + phase``; the middle and the end
    turn them by ``omega h / 2`` and ``omega h`` (:func:`turned`).
    """
    hh = 0.5 * h
    sm = turned(s0, c0, omega * hh, omega * (t0 + hh) + phase)[0]
    se, ce = turned(s0, c0, omega * h, omega * (t0 + h) + phase)
    return amplitude * s0, amplitude * sm, amplitude * se, se, ce


def rk4_step(
    arm: ArmArgs,
    fr: FrictionArgs,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    u1: float,
    u2: float,
    s0a: float,
    s0b: float,
    sma: float,
    smb: float,
    s1a: float,
    s1b: float,
    h: float,
    sa: float,
    ca: float,
    sb: float,
    cb: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    """Classic RK4 over ``h`` s of Eq. 2 with ``tau = u + s - f(qd)``; return ``(q, qd)`` and
    the sin and cos of each new angle, ``(q1, q2, qd1, qd2, sin q1, cos q1, sin q2, cos q2)``.

    ``arm`` is :func:`~arm2dof_control.core.model.scalar_args`; ``u`` is held over the step and
    ``s`` is given at its start (``s0``), middle (``sm``) and end (``s1``). ``sa, ca`` and
    ``sb, cb`` are the sin and cos of ``q1`` and ``q2``; the k2 angle and ``q + h v`` are
    turned from them (:func:`turned`), the k3 angle from the k2 one and the k4 angle and the
    end from ``q + h v`` (:func:`nudged`), and ``sin(q1 + q2)`` is the angle sum of the two.
    """
    fc1, fc2, fv1, fv2, fs1, fs2, rs1, rs2, rv = fr
    # k1
    f1 = friction_torque(fc1, fv1, fs1, rs1, rv, v1)
    f2 = friction_torque(fc2, fv2, fs2, rs2, rv, v2)
    r1, r2 = u1 + s0a - f1, u2 + s0b - f2
    a1, a2 = forward_dynamics_trig(*arm, sa, sa * cb + ca * sb, sb, cb, v1, v2, r1, r2)
    hh = 0.5 * h
    hq, hh2 = h * hh, hh * hh
    # k2 at q + hh v; k4 and the end near q + h v (both turned from the start)
    bq1, bq2 = q1 + hh * v1, q2 + hh * v2
    bv1, bv2 = v1 + hh * a1, v2 + hh * a2
    ms1, mc1 = turned(sa, ca, hh * v1, bq1)
    ms2, mc2 = turned(sb, cb, hh * v2, bq2)
    hv1, hv2 = h * v1, h * v2
    es1, ec1 = turned(sa, ca, hv1, q1 + hv1)
    es2, ec2 = turned(sb, cb, hv2, q2 + hv2)
    f1 = friction_torque(fc1, fv1, fs1, rs1, rv, bv1)
    f2 = friction_torque(fc2, fv2, fs2, rs2, rv, bv2)
    r1, r2 = u1 + sma - f1, u2 + smb - f2
    s12 = ms1 * mc2 + mc1 * ms2
    b1, b2 = forward_dynamics_trig(*arm, ms1, s12, ms2, mc2, bv1, bv2, r1, r2)
    # k3 at q + hh bv = (q + hh v) + hh^2 a
    cq1, cq2 = q1 + hh * bv1, q2 + hh * bv2
    cv1, cv2 = v1 + hh * b1, v2 + hh * b2
    sn1, cs1 = nudged(ms1, mc1, hh2 * a1, sa, ca, hh * bv1, cq1)
    sn2, cs2 = nudged(ms2, mc2, hh2 * a2, sb, cb, hh * bv2, cq2)
    f1 = friction_torque(fc1, fv1, fs1, rs1, rv, cv1)
    f2 = friction_torque(fc2, fv2, fs2, rs2, rv, cv2)
    r1, r2 = u1 + sma - f1, u2 + smb - f2
    s12 = sn1 * cs2 + cs1 * sn2
    c1, c2 = forward_dynamics_trig(*arm, sn1, s12, sn2, cs2, cv1, cv2, r1, r2)
    # k4 at q + h cv = (q + h v) + h hh b
    dq1, dq2 = q1 + h * cv1, q2 + h * cv2
    dv1, dv2 = v1 + h * c1, v2 + h * c2
    sn1, cs1 = nudged(es1, ec1, hq * b1, sa, ca, h * cv1, dq1)
    sn2, cs2 = nudged(es2, ec2, hq * b2, sb, cb, h * cv2, dq2)
    f1 = friction_torque(fc1, fv1, fs1, rs1, rv, dv1)
    f2 = friction_torque(fc2, fv2, fs2, rs2, rv, dv2)
    r1, r2 = u1 + s1a - f1, u2 + s1b - f2
    s12 = sn1 * cs2 + cs1 * sn2
    d1, d2 = forward_dynamics_trig(*arm, sn1, s12, sn2, cs2, dv1, dv2, r1, r2)
    h6 = h / 6.0
    e1 = q1 + h6 * (v1 + 2.0 * (bv1 + cv1) + dv1)
    e2 = q2 + h6 * (v2 + 2.0 * (bv2 + cv2) + dv2)
    # the new angle is (q + h v) + the rest of the increment
    sn1, cs1 = nudged(es1, ec1, (e1 - q1) - hv1, sa, ca, e1 - q1, e1)
    sn2, cs2 = nudged(es2, ec2, (e2 - q2) - hv2, sb, cb, e2 - q2, e2)
    return (
        e1,
        e2,
        v1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
        v2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
        sn1,
        cs1,
        sn2,
        cs2,
    )


def plant_substep(
    arm: ArmArgs,
    fr: FrictionArgs,
    dist: DisturbanceArgs,
    held: bool,
    sine: bool,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    tau1: float,
    tau2: float,
    noise1: float,
    noise2: float,
    t_ns: int,
    h_ns: int,
    trig: Trig,
    anchor: bool,
) -> tuple[float, float, float, float, Trig]:
    """One sub-step ``[t_ns, t_ns + h_ns]``: disturbance (Eq. 4) + :func:`rk4_step`; return
    the new ``(q1, q2, qd1, qd2)`` and the :data:`Trig` to carry to the next sub-step.

    ``held``/``sine``: whether the step + noise / the sinusoid are non-zero; ``noise`` is
    the standard normal pair of the noise cell containing ``t_ns``; ``trig`` the previous
    sub-step's (:data:`NO_TRIG` at first). A carried sin and cos is used only for the angle
    (or the start time) it belongs to, and never when ``anchor`` (:func:`is_anchor`): libm
    then, so rounding cannot accumulate beyond one :data:`ANCHOR_NS` interval.
    """
    h = h_ns * 1e-9
    qa, sa, ca, qb, sb, cb, tx, sx1, cx1, sx2, cx2 = trig
    if anchor or q1 != qa:
        sa, ca = math.sin(q1), math.cos(q1)
    if anchor or q2 != qb:
        sb, cb = math.sin(q2), math.cos(q2)
    u1, u2 = tau1, tau2
    if held:
        t = t_ns * 1e-9
        u1 += held_torque(t, dist[8], dist[6], dist[9], noise1)
        u2 += held_torque(t, dist[8], dist[7], dist[10], noise2)
    s0a = s0b = sma = smb = s1a = s1b = 0.0
    if sine:
        t0 = t_ns * 1e-9
        if anchor or tx != t_ns:
            x1 = dist[2] * t0 + dist[4]
            x2 = dist[3] * t0 + dist[5]
            sx1, cx1 = math.sin(x1), math.cos(x1)
            sx2, cx2 = math.sin(x2), math.cos(x2)
        s0a, sma, s1a, sx1, cx1 = sine_torques(dist[0], dist[2], dist[4], t0, h, sx1, cx1)
        s0b, smb, s1b, sx2, cx2 = sine_torques(dist[1], dist[3], dist[5], t0, h, sx2, cx2)
    e1, e2, w1, w2, sa, ca, sb, cb = rk4_step(
        arm, fr, q1, q2, v1, v2, u1, u2, s0a, s0b, sma, smb, s1a, s1b, h, sa, ca, sb, cb
    )
    end = float(t_ns + h_ns)
    return e1, e2, w1, w2, (e1, sa, ca, e2, sb, cb, end, sx1, cx1, sx2, cx2)


@dataclass(frozen=True)
class FrictionParams:
    """Joint friction (our assumption; N m, N m s/rad, rad/s per joint).

    ``f(v) = (coulomb + stribeck exp(-(v/stribeck_velocity)^2)) tanh(v/smoothing_velocity)
    + viscous v``; ``stribeck`` is the breakaway torque above Coulomb (0 = no Stribeck).
    """

    coulomb: Pair = schema.nonnegative((0.3, 0.2), "Coulomb friction (assumption)", "N m")
    viscous: Pair = schema.nonnegative((0.2, 0.1), "viscous friction (assumption)", "N m s/rad")
    stribeck: Pair = schema.nonnegative(
        (0.0, 0.0), "Stribeck breakaway above Coulomb (0 = none)", "N m"
    )
    stribeck_velocity: Pair = schema.positive((0.1, 0.1), "Stribeck velocity", "rad/s")
    smoothing_velocity: float = schema.positive(
        0.005, "tanh smoothing velocity of the Coulomb term", "rad/s"
    )

    def __post_init__(self) -> None:
        schema.check(self, PlantError)

    @classmethod
    def none(cls) -> FrictionParams:
        """No friction at all."""
        return cls(coulomb=(0.0, 0.0), viscous=(0.0, 0.0), stribeck=(0.0, 0.0))

    def torque(self, joint: int, v: float) -> float:
        """Friction torque of ``joint`` (0 or 1) at joint speed ``v``; opposes motion."""
        return friction_torque(
            self.coulomb[joint],
            self.viscous[joint],
            self.stribeck[joint],
            1.0 / self.stribeck_velocity[joint],
            1.0 / self.smoothing_velocity,
            v,
        )

    def args(self) -> FrictionArgs:
        """The friction argument of :func:`rk4_step`."""
        (c1, c2), (v1, v2), (s1, s2) = self.coulomb, self.viscous, self.stribeck
        w1, w2 = self.stribeck_velocity
        return c1, c2, v1, v2, s1, s2, 1.0 / w1, 1.0 / w2, 1.0 / self.smoothing_velocity


@dataclass(frozen=True)
class DisturbanceParams:
    """External joint torque ``d(t)`` (N m): sum of a sinusoid, a step and seeded noise.

    Noise: zero-mean Gaussian with ``noise_std`` per joint, constant over each cell of a
    fixed grid of ``noise_period_ns``; cell ``k``'s value is a function of ``(seed, k)``
    only, so it does not depend on the plant sub-step. Everything zero = no disturbance.
    """

    sine_amplitude: Pair = schema.value(
        (0.0, 0.0), "sinusoidal disturbance torque amplitude", "N m"
    )
    sine_frequency: Pair = schema.positive((1.0, 1.0), "sinusoidal disturbance frequency", "Hz")
    sine_phase: Pair = schema.value((0.0, 0.0), "sinusoidal disturbance phase", "rad")
    step_amplitude: Pair = schema.value((0.0, 0.0), "step disturbance torque", "N m")
    step_time: float = schema.value(0.0, "time of the step disturbance", "s")
    noise_std: Pair = schema.nonnegative(
        (0.0, 0.0), "std of the seeded Gaussian noise torque", "N m"
    )
    seed: int = schema.nonnegative(0, "seed of the disturbance noise")
    noise_period_ns: int = schema.value(
        1_000_000, "noise is constant over cells of this length", "ns", low=1.0
    )

    def __post_init__(self) -> None:
        schema.check(self, PlantError)

    @property
    def has_sine(self) -> bool:
        """True if the sinusoid is non-zero."""
        return self.sine_amplitude != (0.0, 0.0)

    @property
    def has_noise(self) -> bool:
        """True if the noise is non-zero."""
        return self.noise_std != (0.0, 0.0)

    @property
    def has_held(self) -> bool:
        """True if the step or the noise is non-zero (held over each sub-step)."""
        return self.has_noise or self.step_amplitude != (0.0, 0.0)

    def args(self) -> DisturbanceArgs:
        """The disturbance argument of :func:`plant_substep` (omega = 2 pi frequency)."""
        w1 = 2.0 * math.pi * self.sine_frequency[0]
        w2 = 2.0 * math.pi * self.sine_frequency[1]
        return (
            *self.sine_amplitude,
            w1,
            w2,
            *self.sine_phase,
            *self.step_amplitude,
            self.step_time,
            *self.noise_std,
        )


class NoiseSequence:
    """Standard normal pairs ``n(k)``, a pure function of ``(seed, k)`` (cached by chunk)."""

    CHUNK = 4096

    def __init__(self, seed: int) -> None:
        self.seed = seed
        self._chunk_index = -1
        self._draws: NDArray[np.float64] = np.zeros((2, self.CHUNK))
        self._a: list[float] = []
        self._b: list[float] = []

    def chunk(self, c: int) -> NDArray[np.float64]:
        """Pairs of cells ``c CHUNK`` to ``(c + 1) CHUNK - 1`` as a (2, CHUNK) array."""
        if c != self._chunk_index:
            draws = np.random.default_rng([self.seed, c]).standard_normal((2, self.CHUNK))
            self._draws = draws
            self._a, self._b = draws[0].tolist(), draws[1].tolist()
            self._chunk_index = c
        return self._draws

    def value(self, k: int) -> Pair:
        """The pair for grid cell ``k`` >= 0."""
        c, r = divmod(k, self.CHUNK)
        if c != self._chunk_index:
            self.chunk(c)
        return self._a[r], self._b[r]


def default_arm() -> ArmParams:
    """The paper's arm plus the reflected rotor inertia of the default drives."""
    j = DriveParams().reflected_inertia
    return ArmParams(rotor_inertia=(j, j))


@dataclass(frozen=True)
class PlantParams:
    """The true plant: arm (with reflected rotor inertia), friction, disturbance."""

    arm: ArmParams = schema.group(default_arm, name="plant", label="true plant")
    friction: FrictionParams = schema.group(FrictionParams)
    disturbance: DisturbanceParams = schema.group(DisturbanceParams)


class Plant:
    """State ``(q, qd)`` of the true arm, advanced by :meth:`step` (classic RK4)."""

    def __init__(self, params: PlantParams, q0: Sequence[float], qd0: Sequence[float]) -> None:
        self.params = params
        self._arm = params.arm
        d = params.disturbance
        self._dist = d
        self._noise = NoiseSequence(d.seed) if d.has_noise else None
        self._held = d.has_held
        self._sine = d.has_sine
        self.arm_args = scalar_args(params.arm)
        self.friction_args = params.friction.args()
        self.disturbance_args = d.args()
        self.reset(q0, qd0)

    def reset(self, q0: Sequence[float], qd0: Sequence[float]) -> None:
        """Set the state."""
        self.q1, self.q2 = _pair("q0", q0)
        self.v1, self.v2 = _pair("qd0", qd0)
        #: The sin and cos carried from the last sub-step (:data:`Trig`; not state: a
        #: carried pair is used only for the angle it belongs to).
        self.trig: Trig = NO_TRIG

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
        fc1, fc2, fv1, fv2, fs1, fs2, rs1, rs2, rv = self.friction_args
        return (
            friction_torque(fc1, fv1, fs1, rs1, rv, v1),
            friction_torque(fc2, fv2, fs2, rs2, rv, v2),
        )

    @property
    def noise_sequence(self) -> NoiseSequence | None:
        """The seeded noise cells (None without noise)."""
        return self._noise

    def noise(self, t_ns: int) -> Pair:
        """Standard normal pair of the noise cell containing ``t_ns`` (0, 0 without noise)."""
        if self._noise is None:
            return 0.0, 0.0
        return self._noise.value(t_ns // self._dist.noise_period_ns)

    def held_disturbance(self, t_ns: int) -> Pair:
        """Step + noise part of ``d`` for the sub-step starting at ``t_ns`` (held over it)."""
        n1, n2 = self.noise(t_ns)
        a = self.disturbance_args
        t = t_ns * 1e-9
        return held_torque(t, a[8], a[6], a[9], n1), held_torque(t, a[8], a[7], a[10], n2)

    def sine_disturbance(self, t: float) -> Pair:
        """Sinusoidal part of ``d`` at time ``t`` (s)."""
        a = self.disturbance_args
        return sine_torque(a[0], a[2], a[4], t), sine_torque(a[1], a[3], a[5], t)

    def disturbance(self, t_ns: int) -> Pair:
        """Total disturbance torque at the start of the sub-step at ``t_ns``."""
        h1, h2 = self.held_disturbance(t_ns)
        s1, s2 = self.sine_disturbance(t_ns * 1e-9)
        return h1 + s1, h2 + s2

    def step(self, tau1: float, tau2: float, t_ns: int, h_ns: int) -> None:
        """Advance by ``h_ns`` from time ``t_ns`` with motor torques ``tau`` held (RK4)."""
        n1, n2 = self.noise(t_ns) if self._held else (0.0, 0.0)
        self.q1, self.q2, self.v1, self.v2, self.trig = plant_substep(
            self.arm_args,
            self.friction_args,
            self.disturbance_args,
            self._held,
            self._sine,
            self.q1,
            self.q2,
            self.v1,
            self.v2,
            tau1,
            tau2,
            n1,
            n2,
            t_ns,
            h_ns,
            self.trig,
            is_anchor(t_ns, h_ns),
        )
