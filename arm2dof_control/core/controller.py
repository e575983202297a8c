"""The controller core: law + reference + limits + bumpless switching, no ROS.

The controller node and the offline engine both drive this class, so a lockstep ROS run
and an offline run of the same scenario compute bit-identical commands.

Bumpless switching (law or gains changed; docs/ros_interface.md#the-bumpless-bound): at the switch
step both the old and the new law are evaluated on the same sample; the difference of their
*continuous* torques (everything but the switching terms ``M (u_r + u_h)``) becomes an
offset added to the new law's torque and decays as ``exp(-(t - t_s)/bumpless_tau)``.
Hence at the switch step ``tau_new - tau_old = M(q) (u_r,new + u_h,new - u_r,old - u_h,old)``
exactly (before limits): the torque moves by no more than the laws' own switching terms.

The step's arithmetic (input checks, bumpless offset, limits, current, output guard, the
switching torque, the safe torque) is in plain-float functions (:func:`input_status`,
:func:`bumpless_offset`, :func:`command_scalar`, :func:`guard_ok`,
:func:`switching_torque_scalar`, :func:`switch_offset_scalar`,
:func:`safe_torque_scalar`) that :class:`Controller` calls and
:mod:`arm2dof_sim.offline.tick` compiles with numba for the offline engine.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

from arm2dof_control import schema
from arm2dof_control.core.laws import (
    LawConfig,
    LawOutput,
    Pair,
    RefSample,
    SlidingModeLaw,
    Vec,
    law_id,
    make_law,
)
from arm2dof_control.core.model import gravity_scalar, mass_matrix_scalar, scalar_args
from arm2dof_control.core.reference import Reference, Sine
from arm2dof_control.core.transmission import DriveConstants, current_for_scalar
from arm2dof_control.errors import Arm2dofError

#: The control period: 800 Hz, the paper's control rate (Sec. "Experimental results").
CONTROL_PERIOD_NS = 1_250_000
#: Safe commands: ``zero`` torque, or ``hold`` = the nominal gravity torque at the last q.
SAFE_MODES: tuple[str, ...] = ("zero", "hold")


class InputRejected(Arm2dofError, ValueError):
    """A joint-state sample was rejected (non-finite, wrong size, time not increasing)."""


def _reference_types() -> dict[str, type]:
    from arm2dof_control.core.trajectory import ALL_REFERENCE_TYPES

    return ALL_REFERENCE_TYPES


@dataclass(frozen=True)
class ControllerConfig:
    """A plain snapshot of everything the controller core reads.

    ``bumpless_tau`` (s): decay time of the switching offset; 0 disables bumpless transfer.
    ``drives``: per-joint constants for tau -> current (and the current limit).
    """

    law: LawConfig = schema.group(LawConfig, name="")
    reference: Reference = schema.variants(
        Sine, _reference_types, "desired trajectory; its parameters are reference.<type>.*"
    )
    drives: tuple[DriveConstants, DriveConstants] = schema.joints(
        lambda: (DriveConstants(), DriveConstants()), name="drive", label="tau -> current"
    )
    bumpless_tau: float = schema.nonnegative(
        0.05, "decay time of the bumpless switching offset (0 = off)", "s", high=10.0
    )
    position_limit: float = schema.value(
        10.0,
        "reject samples with |q| above this (physical bound of the input)",
        "rad",
        low=0.01,
        high=1e3,
    )
    velocity_limit: float = schema.value(
        50.0,
        "reject samples with |q'| above this (physical bound of the input)",
        "rad/s",
        low=0.01,
        high=1e4,
    )
    on_fault: str = schema.value(
        "zero",
        "safe command while an output fault is latched: zero, or hold = nominal G(q)",
        choices=SAFE_MODES,
    )

    def __post_init__(self) -> None:
        schema.check(self)
        if len(self.drives) != 2:
            raise ValueError("drives must hold one DriveConstants per joint")

    @property
    def torque_limits(self) -> Pair:
        """Each joint's torque limit (N m): the law's ``torque_limit`` or the drive's current
        limit as torque, whichever is lower."""
        lim, d = self.law.torque_limit, self.drives
        return min(lim[0], d[0].max_torque), min(lim[1], d[1].max_torque)


class ControlStep(NamedTuple):
    """One controller step: the commands and everything behind them."""

    t: float
    tau: Pair
    current: Pair
    ref: RefSample
    law: LawOutput
    offset: Pair
    law_id: int
    switch_count: int
    saturated: tuple[bool, bool]
    #: True if the output guard replaced the commands by the safe command (fault latched).
    fault: bool = False

    def state_vector(self) -> list[float]:
        """Values in :data:`arm2dof_control.ros_interface.STEP_STATE_LABELS` order (the
        step's columns of ``~/state``; the trajectory's follow)."""
        o = self.law
        return [
            *o.e,
            *o.ed,
            *o.sigma,
            *o.u_eq,
            *o.u_r,
            *o.u_h,
            *o.U,
            *o.tau_raw,
            *self.tau,
            *self.offset,
            *self.ref.qdd,
            float(self.law_id),
            float(self.switch_count),
            self.t,
        ]


# --- scalar core of the step (plain floats; also compiled by arm2dof_sim.offline.tick) -----

#: Codes of :func:`input_status`: why a sample is rejected (``INPUT_OK`` = accepted).
INPUT_OK, BAD_POSITION, BAD_VELOCITY, BAD_TIME, OLD_TIME, POSITION_LIMIT, VELOCITY_LIMIT = range(7)


def input_status(
    t: float,
    has_last: bool,
    t_last: float,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    qmax: float,
    vmax: float,
) -> int:
    """The first check a sample fails (non-finite q, qd or t; t not after ``t_last``; q or
    qd beyond its limit), or ``INPUT_OK``."""
    if not (math.isfinite(q1) and math.isfinite(q2)):
        return BAD_POSITION
    if not (math.isfinite(v1) and math.isfinite(v2)):
        return BAD_VELOCITY
    if not math.isfinite(t):
        return BAD_TIME
    if has_last and t <= t_last:
        return OLD_TIME
    if not (-qmax <= q1 <= qmax and -qmax <= q2 <= qmax):
        return POSITION_LIMIT
    if not (-vmax <= v1 <= vmax and -vmax <= v2 <= vmax):
        return VELOCITY_LIMIT
    return INPUT_OK


def bumpless_offset(
    o1: float, o2: float, t: float, t_switch: float, tau_b: float
) -> tuple[float, float]:
    """The switching offset at ``t``: ``o exp(-(t - t_switch) / tau_b)`` (0 when off)."""
    if tau_b <= 0.0 or (o1 == 0.0 and o2 == 0.0):
        return 0.0, 0.0
    k = math.exp(-(t - t_switch) / tau_b)
    return o1 * k, o2 * k


def command_scalar(
    traw1: float,
    traw2: float,
    off1: float,
    off2: float,
    lim1: float,
    lim2: float,
    tpa1: float,
    tpa2: float,
    ilim1: float,
    ilim2: float,
) -> tuple[float, float, float, float, float, float]:
    """``(raw, tau, current)`` per joint: ``raw = tau_raw + offset``, ``tau`` = raw clipped to
    ``+-lim``, ``current`` = tau / torque per amp clipped to ``+-ilim``."""
    raw1 = traw1 + off1
    raw2 = traw2 + off2
    val1 = min(max(raw1, -lim1), lim1)
    val2 = min(max(raw2, -lim2), lim2)
    return (
        raw1,
        raw2,
        val1,
        val2,
        current_for_scalar(val1, tpa1, ilim1),
        current_for_scalar(val2, tpa2, ilim2),
    )


def guard_ok(
    tau1: float,
    tau2: float,
    cur1: float,
    cur2: float,
    l1: float,
    l2: float,
    i1: float,
    i2: float,
) -> bool:
    """True if all four commands are within their limits (NaN fails every comparison, so
    this also proves finiteness)."""
    return -l1 <= tau1 <= l1 and -l2 <= tau2 <= l2 and -i1 <= cur1 <= i1 and -i2 <= cur2 <= i2


def switching_torque_scalar(
    l1: float,
    l2: float,
    m1: float,
    m2: float,
    j1: float,
    j2: float,
    q2: float,
    ur1: float,
    ur2: float,
    uh1: float,
    uh2: float,
) -> tuple[float, float]:
    """``M(q) (u_r + u_h)``: the torque of a law's switching terms (nominal model)."""
    m11, m12, m22 = mass_matrix_scalar(l1, l2, m1, m2, j1, j2, q2)
    a1 = ur1 + uh1
    a2 = ur2 + uh2
    return m11 * a1 + m12 * a2, m12 * a1 + m22 * a2


def switch_offset_scalar(
    old1: float,
    old2: float,
    swo1: float,
    swo2: float,
    off1: float,
    off2: float,
    new1: float,
    new2: float,
    swn1: float,
    swn2: float,
) -> tuple[float, float]:
    """Bumpless offset at a switch: old continuous torque (+ its offset) minus the new one."""
    return (old1 - swo1 + off1) - (new1 - swn1), (old2 - swo2 + off2) - (new2 - swn2)


def safe_torque_scalar(
    hold: bool,
    l1: float,
    l2: float,
    m1: float,
    m2: float,
    g: float,
    q1: float,
    q2: float,
    lim1: float,
    lim2: float,
) -> tuple[float, float]:
    """The safe command: zero, or (``hold``) the nominal ``G(q)`` clipped to ``+-lim``
    (0 where it is not finite)."""
    if not hold:
        return 0.0, 0.0
    g1, g2 = gravity_scalar(l1, l2, m1, m2, g, q1, q2)
    t1 = min(max(g1, -lim1), lim1) if math.isfinite(g1) else 0.0
    t2 = min(max(g2, -lim2), lim2) if math.isfinite(g2) else 0.0
    return t1, t2


def is_law_switch(old: ControllerConfig, new: ControllerConfig) -> bool:
    """Whether going from ``old`` to ``new`` switches the law (its name, gains, switching
    options or nominal model); a change of limits or other settings alone does not."""
    return replace(old.law, torque_limit=new.law.torque_limit) != new.law


def _finite_pair(name: str, x: Vec) -> Pair:
    if len(x) != 2:
        raise InputRejected(f"{name} has {len(x)} values, expected 2")
    a, b = float(x[0]), float(x[1])
    if not (math.isfinite(a) and math.isfinite(b)):
        raise InputRejected(f"{name} is not finite: {[a, b]}")
    return a, b


class Controller:
    """Stateful controller core; call :meth:`step` once per control period.

    Every command passes the output guard last (:meth:`_guard`): all four values finite and
    within the torque and current limits, else the safe command (``on_fault``), the law's
    state and the bumpless offset reset, and a fault latched (:attr:`fault`, counted in
    :attr:`fault_count`) until :meth:`clear_fault`. No input or accepted configuration can
    make :meth:`step` return a non-finite or out-of-limit command.
    """

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self._cache_limits()
        self._law: SlidingModeLaw = make_law(config.law)
        self._pending: ControllerConfig | None = None
        self._t_last: float | None = None
        self._offset0: Pair = (0.0, 0.0)
        self._t_switch = 0.0
        self.switch_count = 0
        #: A reference that replaces the configured one (a trajectory, a hold) until reset.
        self.override: Reference | None = None
        self.last: ControlStep | None = None
        #: Why the output guard tripped (None: no fault latched).
        self.fault: str | None = None
        #: Output-guard trips since start.
        self.fault_count = 0

    def _cache_limits(self) -> None:
        """Per-joint constants of the active config, read on every step."""
        cfg = self.config
        self._drives = cfg.drives
        self._limits = cfg.torque_limits
        self._ilimits = (cfg.drives[0].current_limit, cfg.drives[1].current_limit)
        self._tpa = (cfg.drives[0].torque_per_amp, cfg.drives[1].torque_per_amp)
        self._qmax = cfg.position_limit
        self._vmax = cfg.velocity_limit
        self._law_id = law_id(cfg.law.law)

    @property
    def law_name(self) -> str:
        """Name of the active law."""
        return self.config.law.law

    def reset(self) -> None:
        """Restart from scratch (integral state, time, offsets, fault); keeps the config."""
        if self._pending is not None:
            self.config = self._pending
            self._pending = None
            self._cache_limits()
        self._law = make_law(self.config.law)
        self._t_last = None
        self._offset0 = (0.0, 0.0)
        self.override = None
        self.last = None
        self.fault = None

    def clear_fault(self) -> bool:
        """Unlatch the output fault (the law restarts from zero state); True if one was set."""
        was = self.fault is not None
        self.fault = None
        self._law.reset()
        self._offset0 = (0.0, 0.0)
        return was

    @property
    def reference(self) -> Reference:
        """The reference in force: the override if one is set, else the configured one."""
        return self.override if self.override is not None else self.config.reference

    @property
    def t_last(self) -> float | None:
        """Law time of the last accepted sample (None before the first)."""
        return self._t_last

    def set_reference(self, ref: Reference | None) -> None:
        """Track ``ref`` from the next step on, instead of the configured reference (None:
        the configured one again); the law's state carries on, so a ``ref`` that is
        continuous with the reference it replaces is tracked without a bump."""
        self.override = ref

    def reconfigure(self, config: ControllerConfig) -> None:
        """Apply ``config`` at the next step, bumplessly (see the module docstring)."""
        self._pending = config

    def _offset(self, t: float) -> Pair:
        o1, o2 = self._offset0
        return bumpless_offset(o1, o2, t, self._t_switch, self.config.bumpless_tau)

    def _switching_torque(self, cfg: LawConfig, q2: float, out: LawOutput) -> Pair:
        l1, l2, m1, m2, _, j1, j2, _ = scalar_args(cfg.model)
        (ur1, ur2), (uh1, uh2) = out.u_r, out.u_h
        return switching_torque_scalar(l1, l2, m1, m2, j1, j2, q2, ur1, ur2, uh1, uh2)

    def check_input(self, t: float, q: Vec, qd: Vec) -> tuple[Pair, Pair]:
        """The sample as float pairs, or :class:`InputRejected` (changes nothing)."""
        qq = _finite_pair("position", q)
        vv = _finite_pair("velocity", qd)
        qmax, vmax = self._qmax, self._vmax
        last = self._t_last
        code = input_status(
            t, last is not None, 0.0 if last is None else last, *qq, *vv, qmax, vmax
        )
        if code == BAD_TIME:
            raise InputRejected(f"time is not finite: {t!r}")
        if code == OLD_TIME:
            raise InputRejected(f"sample time {t} is not after the previous one {last}")
        if code == POSITION_LIMIT:
            raise InputRejected(f"position {list(qq)} beyond position_limit {qmax} rad")
        if code == VELOCITY_LIMIT:
            raise InputRejected(f"velocity {list(vv)} beyond velocity_limit {vmax} rad/s")
        return qq, vv

    def step(self, t: float, q: Vec, qd: Vec) -> ControlStep:
        """Compute commands for the sample ``(q, qd)`` taken at ``t`` (s since start).

        Raises :class:`InputRejected` (and changes nothing) for a bad sample.
        """
        qq, vv = self.check_input(t, q, qd)
        if self.fault is not None:
            self._t_last = t
            if self._pending is not None:
                self.config, self._pending = self._pending, None
                self._cache_limits()
                self._law = make_law(self.config.law)
            return self._safe_step(t, qq, vv)
        try:
            ref = self.reference.sample(t)
            out = self._law.step(t, qq, vv, ref)
            if self._pending is not None:
                out = self._switch(t, qq, vv, out)
                ref = self.reference.sample(t)
            self._t_last = t
            off = self._offset(t)
        except ArithmeticError as exc:  # e.g. OverflowError in math.exp: the guard's case too
            self._t_last = t
            return self._trip(t, qq, vv, f"{type(exc).__name__}: {exc}")
        lim1, lim2 = self._limits
        (tpa1, tpa2), (il1, il2) = self._tpa, self._ilimits
        raw1, raw2, val1, val2, cur1, cur2 = command_scalar(
            *out.tau_raw, *off, lim1, lim2, tpa1, tpa2, il1, il2
        )
        cur = (cur1, cur2)
        why = self._guard(val1, val2, cur)
        if why:
            return self._trip(t, qq, vv, why)
        step = ControlStep(
            t,
            (val1, val2),
            cur,
            ref,
            out,
            off,
            self._law_id,
            self.switch_count,
            (val1 != raw1, val2 != raw2),
        )
        self.last = step
        return step

    def _guard(self, tau1: float, tau2: float, cur: Pair) -> str:
        """Why the commands may not leave the controller ('' = they may)."""
        (l1, l2), (i1, i2) = self._limits, self._ilimits
        if guard_ok(tau1, tau2, cur[0], cur[1], l1, l2, i1, i2):
            return ""
        return f"command out of limits or not finite: tau {[tau1, tau2]}, current {list(cur)}"

    def _trip(self, t: float, q: Pair, qd: Pair, why: str) -> ControlStep:
        """Latch a fault, reset the law's state and return the safe command."""
        self.fault = why
        self.fault_count += 1
        self._law.reset()
        self._offset0 = (0.0, 0.0)
        return self._safe_step(t, q, qd)

    def _safe_step(self, t: float, q: Pair, qd: Pair) -> ControlStep:
        """The safe command, with the tracking error and zero law terms for ``~/state``."""
        tau = self.safe_torque(self.config.on_fault, q)
        d1, d2 = self._drives
        ref = self._safe_ref(t)
        zero2 = (0.0, 0.0)
        e = (ref.q[0] - q[0], ref.q[1] - q[1])
        ed = (ref.qd[0] - qd[0], ref.qd[1] - qd[1])
        out = LawOutput(e, ed, zero2, zero2, zero2, zero2, zero2, tau, tau, (False, False))
        step = ControlStep(
            t,
            tau,
            (d1.current_for(tau[0]), d2.current_for(tau[1])),
            ref,
            out,
            zero2,
            self._law_id,
            self.switch_count,
            (False, False),
            True,
        )
        self.last = step
        return step

    def _safe_ref(self, t: float) -> RefSample:
        """The reference at ``t``, or all zeros where it cannot be evaluated finitely."""
        try:
            ref = self.reference.sample(t)
        except ArithmeticError:
            ref = RefSample((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        if not all(math.isfinite(x) for x in (*ref.q, *ref.qd, *ref.qdd)):
            return RefSample((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        return ref

    def _switch(self, t: float, q: Pair, qd: Pair, old: LawOutput) -> LawOutput:
        new_cfg = self._pending
        assert new_cfg is not None
        self._pending = None
        old_cfg = self.config
        old_off = self._offset(t)
        sw_old = self._switching_torque(old_cfg.law, q[1], old)
        law = make_law(new_cfg.law)
        law.initialise(t, old.e, old.ed, old.sigma)
        self.config = new_cfg
        self._cache_limits()
        ref = self.reference.sample(t)
        new = law.step(t, q, qd, ref)
        self._law = law
        sw_new = self._switching_torque(new_cfg.law, q[1], new)
        if new_cfg.bumpless_tau > 0.0:
            self._offset0 = switch_offset_scalar(
                *old.tau_raw, *sw_old, *old_off, *new.tau_raw, *sw_new
            )
        else:
            self._offset0 = (0.0, 0.0)
        self._t_switch = t
        if is_law_switch(old_cfg, new_cfg):
            self.switch_count += 1
        return new

    def safe_torque(self, mode: str, q_last: Sequence[float] | None) -> Pair:
        """Torque to send when input is stale: ``zero``, or ``hold`` = gravity at ``q_last``.

        ``hold`` uses the nominal model's ``G(q)`` at the last valid sample (no feedback, so
        no damping can be computed from stale data); without a sample it is zero.
        """
        if mode == "zero" or q_last is None:
            return 0.0, 0.0
        if mode not in SAFE_MODES:
            raise ValueError(f"unknown timeout mode {mode!r}")
        cfg = self.config
        lim1, lim2 = (min(cfg.law.torque_limit[j], cfg.drives[j].max_torque) for j in range(2))
        l1, l2, m1, m2, g, _, _, _ = scalar_args(cfg.law.model)
        q1, q2 = float(q_last[0]), float(q_last[1])
        return safe_torque_scalar(True, l1, l2, m1, m2, g, q1, q2, lim1, lim2)
