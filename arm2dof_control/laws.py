"""The three sliding-mode laws of the paper: SMC (Eqs. 6-12), NISMC (19-25), HNISMC (31-32).

Notation (paper-notes): ``e = q_d - q``, ``e' = q_d' - q'``. Every law works at the
acceleration level ``U = M^-1 tau`` (Eqs. 4-5) and sends the joint torque ``tau = M(q) U``.
The lumped uncertainty ``d(t)`` is unknown to the controller and drops out of ``u_eq``.

- SMC:    sigma = e' + lambda e                                        (Eq. 6)
          U = q_d'' + M^-1 (N + G) + lambda e' + Gamma sw(s)           (Eqs. 10-12)
- NISMC:  sigma = e' + int_0^t (alpha e + beta e') dt                  (Eq. 19)
          U = q_d'' + M^-1 (N + G) + alpha e + beta e' + Gamma sw(s)   (Eqs. 23-25)
- HNISMC: U = U_NISMC - xi1 sw(e) - xi2 sw(e')                         (Eqs. 31-32)

``s`` is ``e`` with :attr:`Surface.ERROR` (the paper's literal ``sign(e)``, Eqs. 11, 24)
or ``sigma`` with :attr:`Surface.SIGMA` (the textbook law, for which the Lyapunov argument
of Eqs. 13-18 holds). ``sw`` is ``sign`` or, with a boundary layer ``phi > 0``, ``sat(x/phi)``
or ``tanh(x/phi)``; ``phi = 0`` is the pure sign. Laws are small stateful objects:
``reset()``, ``initialise(...)`` and ``step(...)``; they never touch ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from arm2dof_control.model import ArmParams, coriolis_terms, gravity_terms, mass_matrix_terms

Pair = tuple[float, float]
#: A joint vector: any 2-element sequence of floats or a numpy array.
Vec = Sequence[float] | NDArray[np.float64]
INF = math.inf


class LawError(ValueError):
    """A law configuration is invalid (bad name, gain, size or sign)."""


class Surface(str, Enum):
    """What the reaching term switches on: ``error`` (paper, Eqs. 11/24) or ``sigma``."""

    ERROR = "error"
    SIGMA = "sigma"


class SwitchFunction(str, Enum):
    """Switching function: pure ``sign``, or ``sat``/``tanh`` with a boundary layer."""

    SIGN = "sign"
    SAT = "sat"
    TANH = "tanh"


def _sign(x: float, phi: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def _sat(x: float, phi: float) -> float:
    if phi <= 0.0:
        return _sign(x, phi)
    y = x / phi
    return 1.0 if y > 1.0 else (-1.0 if y < -1.0 else y)


def _tanh(x: float, phi: float) -> float:
    if phi <= 0.0:
        return _sign(x, phi)
    return math.tanh(x / phi)


_SWITCH: dict[SwitchFunction, Callable[[float, float], float]] = {
    SwitchFunction.SIGN: _sign,
    SwitchFunction.SAT: _sat,
    SwitchFunction.TANH: _tanh,
}


def switch(function: SwitchFunction | str, x: float, phi: float = 0.0) -> float:
    """Evaluate the switching function ``sw(x)`` with boundary layer ``phi`` (0 = sign)."""
    return _SWITCH[SwitchFunction(function)](x, phi)


def _pair(
    name: str, value: Sequence[float], *, positive: bool = False, allow_inf: bool = False
) -> Pair:
    try:
        items = [float(v) for v in value]
    except (TypeError, ValueError) as exc:
        raise LawError(f"{name} must be 2 numbers, got {value!r}") from exc
    if len(items) != 2:
        raise LawError(f"{name} must have 2 elements (one per joint), got {len(items)}")
    for v in items:
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            raise LawError(f"{name} must be finite, got {items}")
        if v < 0.0 or (positive and v == 0.0):
            raise LawError(f"{name} must be {'> 0' if positive else '>= 0'}, got {items}")
    return items[0], items[1]


@dataclass(frozen=True)
class SmcGains:
    """SMC gains (Eqs. 6, 11): ``lam`` = lambda, ``gamma`` = Gamma, per joint."""

    lam: Pair = (50.0, 50.0)
    gamma: Pair = (10.0, 10.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lam", _pair("smc.lambda", self.lam, positive=True))
        object.__setattr__(self, "gamma", _pair("smc.gamma", self.gamma))


@dataclass(frozen=True)
class NismcGains:
    """NISMC gains (Eqs. 19, 24). Default is reading (a): alpha 50, beta 800 (paper-notes)."""

    alpha: Pair = (50.0, 50.0)
    beta: Pair = (800.0, 800.0)
    gamma: Pair = (10.0, 10.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", _pair("nismc.alpha", self.alpha, positive=True))
        object.__setattr__(self, "beta", _pair("nismc.beta", self.beta, positive=True))
        object.__setattr__(self, "gamma", _pair("nismc.gamma", self.gamma))


@dataclass(frozen=True)
class HnismcGains:
    """HNISMC's extra gains (Eq. 32), added on top of the NISMC gains."""

    xi1: Pair = (0.05, 0.05)
    xi2: Pair = (0.05, 0.05)

    def __post_init__(self) -> None:
        object.__setattr__(self, "xi1", _pair("hnismc.xi1", self.xi1))
        object.__setattr__(self, "xi2", _pair("hnismc.xi2", self.xi2))


@dataclass(frozen=True)
class Switching:
    """Reaching-term options shared by all laws."""

    surface: Surface = Surface.ERROR
    function: SwitchFunction = SwitchFunction.SIGN
    boundary_layer: Pair = (0.0, 0.0)

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "surface", Surface(self.surface))
            object.__setattr__(self, "function", SwitchFunction(self.function))
        except ValueError as exc:
            raise LawError(str(exc)) from exc
        object.__setattr__(
            self, "boundary_layer", _pair("switching.boundary_layer", self.boundary_layer)
        )


LAW_NAMES: tuple[str, ...] = ("smc", "nismc", "hnismc")
#: Numeric id of each law, as logged in the ``~/state`` topic.
LAW_IDS: dict[str, int] = {name: i + 1 for i, name in enumerate(LAW_NAMES)}


@dataclass(frozen=True)
class LawConfig:
    """Everything a law needs: which law, all gains, switching options, limits, model.

    ``torque_limit`` clips ``tau`` per joint (N m, ``inf`` = none). ``model`` is the
    controller's nominal model of the arm (it may differ from the true plant).
    """

    law: str = "smc"
    smc: SmcGains = field(default_factory=SmcGains)
    nismc: NismcGains = field(default_factory=NismcGains)
    hnismc: HnismcGains = field(default_factory=HnismcGains)
    switching: Switching = field(default_factory=Switching)
    torque_limit: Pair = (INF, INF)
    model: ArmParams = field(default_factory=ArmParams)

    def __post_init__(self) -> None:
        if self.law not in LAW_NAMES:
            raise LawError(f"unknown law {self.law!r}; choose one of {', '.join(LAW_NAMES)}")
        object.__setattr__(
            self,
            "torque_limit",
            _pair("torque_limit", self.torque_limit, positive=True, allow_inf=True),
        )

    def with_law(self, law: str) -> LawConfig:
        """Return a copy with another active law."""
        return replace(self, law=law)


class LawOutput(NamedTuple):
    """One law step: the torque and every term of its equation (per joint pairs).

    ``u_eq``, ``u_r``, ``u_h`` and ``U`` are accelerations (rad/s^2, the paper's U-space);
    ``tau_raw`` = M(q) U before the torque limit, ``tau`` after it.
    """

    e: Pair
    ed: Pair
    sigma: Pair
    u_eq: Pair
    u_r: Pair
    u_h: Pair
    U: Pair
    tau_raw: Pair
    tau: Pair
    saturated: tuple[bool, bool]


class RefSample(NamedTuple):
    """Desired position, velocity and acceleration (rad, rad/s, rad/s^2)."""

    q: Pair
    qd: Pair
    qdd: Pair


class SlidingModeLaw:
    """Common machinery of the three laws (state: time of last step, integral, sigma)."""

    name = "base"

    def __init__(self, config: LawConfig) -> None:
        self.config = config
        self._t_prev: float | None = None
        self._z: list[float] = [0.0, 0.0]
        self.sigma: Pair = (0.0, 0.0)

    def reset(self) -> None:
        """Forget all state: the next step starts the integral of Eq. 19 from zero."""
        self._t_prev = None
        self._z = [0.0, 0.0]
        self.sigma = (0.0, 0.0)

    def initialise(self, t: float, e: Pair, ed: Pair, sigma: Pair | None = None) -> None:
        """Start mid-run at time ``t``: choose internal state so ``sigma`` is continuous.

        With ``sigma`` given (the previous law's sliding variable) the integral state is set
        so this law's sigma equals it at ``t``; otherwise the integral starts at zero.
        """
        self._t_prev = t
        self._initialise_state(e, ed, sigma)

    def _initialise_state(self, e: Pair, ed: Pair, sigma: Pair | None) -> None:
        self._z = [0.0, 0.0]

    def _continuous(
        self, e1: float, e2: float, ed1: float, ed2: float, dt: float
    ) -> tuple[float, float, float, float]:
        """Return (c1, c2, sigma1, sigma2): the continuous part of U - q_d'' - M^-1(N+G)."""
        raise NotImplementedError

    def step(self, t: float, q: Vec, qd: Vec, ref: RefSample) -> LawOutput:
        """Compute the torque for the state ``(q, qd)`` sampled at ``t`` and reference ``ref``."""
        cfg = self.config
        p = cfg.model
        q1, q2 = float(q[0]), float(q[1])
        v1, v2 = float(qd[0]), float(qd[1])
        e1, e2 = ref.q[0] - q1, ref.q[1] - q2
        ed1, ed2 = ref.qd[0] - v1, ref.qd[1] - v2
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        if dt < 0.0:
            raise LawError(f"time went backwards: {t} < {self._t_prev}")
        self._t_prev = t
        c1, c2, s1, s2 = self._continuous(e1, e2, ed1, ed2, dt)
        self.sigma = (s1, s2)
        sw = cfg.switching
        fn = _SWITCH[sw.function]
        phi1, phi2 = sw.boundary_layer
        x1, x2 = (e1, e2) if sw.surface is Surface.ERROR else (s1, s2)
        gamma = self._gamma()
        ur1 = gamma[0] * fn(x1, phi1)
        ur2 = gamma[1] * fn(x2, phi2)
        uh1, uh2 = self._hybrid(fn, e1, e2, ed1, ed2, phi1, phi2)
        # Nominal model terms: M, N, G at the measured state.
        m11, m12, m22 = mass_matrix_terms(p, q2)
        n1, n2 = coriolis_terms(p, q2, v1, v2)
        g1, g2 = gravity_terms(p, q1, q2)
        w1, w2 = n1 + g1, n2 + g2
        det = m11 * m22 - m12 * m12
        mw1 = (m22 * w1 - m12 * w2) / det
        mw2 = (m11 * w2 - m12 * w1) / det
        a1 = ref.qdd[0] + c1
        a2 = ref.qdd[1] + c2
        ueq = (a1 + mw1, a2 + mw2)
        # Acceleration demand without the M^-1(N+G) part; tau = M U = M a + N + G exactly.
        b1 = a1 + ur1 + uh1
        b2 = a2 + ur2 + uh2
        u_total = (b1 + mw1, b2 + mw2)
        t1 = m11 * b1 + m12 * b2 + w1
        t2 = m12 * b1 + m22 * b2 + w2
        lim1, lim2 = cfg.torque_limit
        tc1 = min(max(t1, -lim1), lim1)
        tc2 = min(max(t2, -lim2), lim2)
        return LawOutput(
            (e1, e2),
            (ed1, ed2),
            (s1, s2),
            ueq,
            (ur1, ur2),
            (uh1, uh2),
            u_total,
            (t1, t2),
            (tc1, tc2),
            (tc1 != t1, tc2 != t2),
        )

    def _gamma(self) -> Pair:
        raise NotImplementedError

    def _hybrid(
        self,
        fn: Callable[[float, float], float],
        e1: float,
        e2: float,
        ed1: float,
        ed2: float,
        phi1: float,
        phi2: float,
    ) -> Pair:
        return 0.0, 0.0


class Smc(SlidingModeLaw):
    """Conventional SMC, Eqs. 6-12: ``U = q_d'' + M^-1(N+G) + lambda e' + Gamma sw(s)``."""

    name = "smc"

    def _continuous(
        self, e1: float, e2: float, ed1: float, ed2: float, dt: float
    ) -> tuple[float, float, float, float]:
        lam = self.config.smc.lam
        return lam[0] * ed1, lam[1] * ed2, ed1 + lam[0] * e1, ed2 + lam[1] * e2

    def _gamma(self) -> Pair:
        return self.config.smc.gamma


class Nismc(SlidingModeLaw):
    """NISMC, Eqs. 19-25: ``U = q_d'' + M^-1(N+G) + alpha e + beta e' + Gamma sw(s)``.

    The integral of Eq. 19 is accumulated with the backward rectangle rule over the actual
    time between steps; it only affects ``sigma`` (logged, and used with ``Surface.SIGMA``).
    """

    name = "nismc"

    def _initialise_state(self, e: Pair, ed: Pair, sigma: Pair | None) -> None:
        if sigma is None:
            self._z = [0.0, 0.0]
        else:
            self._z = [sigma[0] - ed[0], sigma[1] - ed[1]]

    def _continuous(
        self, e1: float, e2: float, ed1: float, ed2: float, dt: float
    ) -> tuple[float, float, float, float]:
        g = self.config.nismc
        z = self._z
        z[0] += (g.alpha[0] * e1 + g.beta[0] * ed1) * dt
        z[1] += (g.alpha[1] * e2 + g.beta[1] * ed2) * dt
        c1 = g.alpha[0] * e1 + g.beta[0] * ed1
        c2 = g.alpha[1] * e2 + g.beta[1] * ed2
        return c1, c2, ed1 + z[0], ed2 + z[1]

    def _gamma(self) -> Pair:
        return self.config.nismc.gamma


class Hnismc(Nismc):
    """HNISMC, Eqs. 31-32: NISMC plus ``u_H = -xi1 sw(e) - xi2 sw(e')``."""

    name = "hnismc"

    def _hybrid(
        self,
        fn: Callable[[float, float], float],
        e1: float,
        e2: float,
        ed1: float,
        ed2: float,
        phi1: float,
        phi2: float,
    ) -> Pair:
        h = self.config.hnismc
        return (
            -h.xi1[0] * fn(e1, phi1) - h.xi2[0] * fn(ed1, phi1),
            -h.xi1[1] * fn(e2, phi2) - h.xi2[1] * fn(ed2, phi2),
        )


LAWS: dict[str, type[SlidingModeLaw]] = {"smc": Smc, "nismc": Nismc, "hnismc": Hnismc}


def make_law(config: LawConfig) -> SlidingModeLaw:
    """Build the law named by ``config.law`` (the registry by name)."""
    return LAWS[config.law](config)


def _preset(law: str, nismc: NismcGains | None = None) -> LawConfig:
    return LawConfig(law=law, nismc=nismc or NismcGains())


#: Reading (b) of the NISMC gains: alpha 800, beta 50 (paper-notes).
NISMC_B = NismcGains(alpha=(800.0, 800.0), beta=(50.0, 50.0), gamma=(10.0, 10.0))

#: The paper's gain sets as plain data (Sec. "Experimental results"; paper-notes a/b).
PRESETS: dict[str, LawConfig] = {
    "paper_smc": _preset("smc"),
    "paper_nismc_a": _preset("nismc"),
    "paper_nismc_b": _preset("nismc", NISMC_B),
    "paper_hnismc_a": _preset("hnismc"),
    "paper_hnismc_b": _preset("hnismc", NISMC_B),
}
