"""The whole offline tick compiled with numba, from the Python path's own functions.

Importing this module imports numba (an ``ImportError`` tells the engine to use the Python
path). Like :mod:`arm2dof_sim.kernel`, every formula is the Python path's own: the scalar
functions of :mod:`arm2dof_control.core.laws`, :mod:`~arm2dof_control.core.controller`,
:mod:`~arm2dof_control.core.reference`, :mod:`~arm2dof_control.core.transmission` and
:mod:`arm2dof_control.core.estimator` are compiled from their code objects by
:func:`kernel.jit`, and the plant sub-steps are :func:`kernel.advance_substeps`. What is
written here is the order of events only, the same as the Python path's:

- :func:`controller_step` is
  :meth:`Controller.step <arm2dof_control.core.controller.Controller.step>`
  (input checks, reference, law, a pending switch with its bumpless offset, limits,
  current, the output guard, the latched fault and its safe command; an exception in the
  reference, as ``ArithmeticError`` in Python, trips the guard);
- :func:`run_loop` is :func:`arm2dof_sim.offline.engine.run`'s tick loop with ``Simulator``'s
  ``advance_to`` (watchdog, kernel call, sensor samples) and ``set_torque_command``.

:class:`Loop` packs a :class:`~arm2dof_sim.offline.engine.Scenario` into the arrays the loop runs
on (controller configurations as rows of ``C``, the simulator's state as built by
``Simulator``), runs it and unpacks a :class:`~arm2dof_sim.offline.engine.RunResult`;
``test/arm2dof_sim/offline/test_tick.py`` checks every array against the Python path bit for
bit, for every law and option. A configuration it cannot pack (a law or reference without
a compiled form, e.g. one registered by a user) makes :func:`pack_config` return None, and
the engine then runs the Python path.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from arm2dof_control.core import controller as _controller
from arm2dof_control.core import estimator as _estimator
from arm2dof_control.core import laws as _laws
from arm2dof_control.core import reference as _reference
from arm2dof_control.core import transmission as _actuation
from arm2dof_control.core.controller import ControllerConfig, InputRejected, is_law_switch
from arm2dof_control.core.model import scalar_args
from arm2dof_control.ros_interface import STEP_STATE_LABELS
from arm2dof_sim import kernel
from arm2dof_sim.kernel import jit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# --- compiled scalar functions (callees first) -----------------------------------------------
switch_scalar = jit(_laws.switch_scalar)
smc_continuous = jit(_laws.smc_continuous)
nismc_continuous = jit(_laws.nismc_continuous)
reaching_scalar = jit(_laws.reaching_scalar)
hnismc_hybrid = jit(_laws.hnismc_hybrid)
law_torque = jit(_laws.law_torque)
sine_joint = jit(_reference.sine_joint)
sine_scalar = jit(_reference.sine_scalar)
quintic_blend = jit(_reference.quintic_blend)
min_jerk_scalar = jit(_reference.min_jerk_scalar)
fourier_joint = jit(_reference.fourier_joint)
fourier_scalar = jit(_reference.fourier_scalar)
current_for_scalar = jit(_actuation.current_for_scalar)
input_status = jit(_controller.input_status)
bumpless_offset = jit(_controller.bumpless_offset)
command_scalar = jit(_controller.command_scalar)
guard_ok = jit(_controller.guard_ok)
switching_torque_scalar = jit(_controller.switching_torque_scalar)
switch_offset_scalar = jit(_controller.switch_offset_scalar)
safe_torque_scalar = jit(_controller.safe_torque_scalar)
quantise = jit(_estimator.quantise)
velocity_estimate = jit(_estimator.velocity_estimate)
lowpass_step = kernel.lowpass_step
advance_substeps = kernel.advance_substeps

# --- layout of a controller configuration row C[r] (float64) ---------------------------------
K_SMC, K_NISMC, K_HNISMC = 1, 2, 3
R_HOLD, R_SINE, R_MIN_JERK, R_FOURIER = 0, 1, 2, 3
C_KIND, C_ID = 0, 1
C_LAM = 2  # smc lambda (2)
C_GAMMA = 4  # the law's Gamma (2): smc.gamma for SMC, nismc.gamma otherwise
C_ALPHA, C_BETA = 6, 8  # nismc alpha, beta (2 each)
C_XI1, C_XI2, C_K = 10, 12, 14  # hnismc xi1, xi2 (2 each), sign of u_H (-1 paper, +1 flipped)
C_FN, C_ON_SIGMA, C_PHI, C_PHID = 15, 16, 17, 19  # switching: code, surface, layers (2 each)
C_ARM = 21  # model.scalar_args of the nominal model (8, paper as 0/1)
C_LLIM = 29  # law torque_limit (2)
C_LIM = 31  # controller limits min(torque_limit, drive max torque) (2)
C_ILIM, C_TPA = 33, 35  # drive current limit, torque per amp (2 each)
C_QMAX, C_VMAX, C_TAUB, C_HOLD = 37, 38, 39, 40
C_REF, C_REFP = 41, 42  # reference type code, its parameters (N_REFP)
N_HARM = _reference.HARMONICS
N_REFP = 3 + 4 * N_HARM  # the largest: Fourier's base frequency, offsets, a1, b1, a2, b2
C_LAWKEY = C_REFP + N_REFP  # rows with equal keys differ only in limits/settings (no switch)
N_C = C_LAWKEY + 1

# --- controller state cs (float64) -------------------------------------------------------------
S_HAS_TPREV, S_TPREV, S_Z1, S_Z2 = 0, 1, 2, 3  # the law's state (cs[0:4])
S_HAS_TLAST, S_TLAST = 4, 5
S_OFF1, S_OFF2, S_TSWITCH = 6, 7, 8
S_SWITCHES, S_FAULT, S_FAULTS = 9, 10, 11
S_ACTIVE, S_PENDING = 12, 13
N_S = 14

# --- a law output lo (18): LawOutput's numbers in ~/state order, then tau --------------------
L_E, L_ED, L_SIG, L_UEQ, L_UR, L_UH, L_U, L_TRAW, L_TAU = 0, 2, 4, 6, 8, 10, 12, 14, 16
N_L = 18

# --- a step row sr (35): ControlStep.state_vector() (25), tau, current, reference q qd qdd ---
N_STATE = len(STEP_STATE_LABELS)
R_TAU, R_CUR, R_REF = N_STATE, N_STATE + 2, N_STATE + 4
N_R = N_STATE + 10
SV_TAU, SV_OFF, SV_QDD, SV_ID, SV_SWITCHES, SV_T = 16, 18, 20, 22, 23, 24

# --- sensors: params sp (float64), state ss (2 x 4), ring of angles hist (2 x n) ----------------
P_STEP, P_QUANT, P_WTIME, P_VEL, P_POS, P_VF, P_PF = 0, 2, 3, 4, 5, 6, 12
N_P = 18
F_V0, F_V1, F_P0, F_P1 = 0, 1, 2, 3

# --- loop integers iv (int64) and sample smp (float64) -----------------------------------------
I_STAMP, I_LAST_STAMP, I_LAST_CMD, I_TRIPPED, I_TIMEOUT, I_HEAD, I_EV, I_T_SIM = range(8)
N_I = 8
M_Q, M_QD, M_TQ, M_TQD = 0, 2, 4, 6
N_M = 8

# --- output rows (float64): t, stamp, q, qd, q_true, qd_true, q_d, qd_d, qdd_d, tau, current,
# motor current, state -------------------------------------------------------------------------
O_T, O_STAMP, O_Q, O_QD, O_TQ, O_TQD, O_REF, O_TAU, O_CUR, O_MOTOR, O_STATE = (
    0,
    1,
    2,
    4,
    6,
    8,
    10,
    16,
    18,
    20,
    22,
)
N_O = O_STATE + N_STATE


@numba.njit(cache=True)
def _reference_at(
    C: FloatArray, r: int, t: float
) -> tuple[float, float, float, float, float, float]:
    """``Reference.sample(t)`` of configuration row ``r``: ``(q1, q2, qd1, qd2, qdd1, qdd2)``."""
    kind = int(C[r, C_REF])
    p = C_REFP
    if kind == R_SINE:
        return sine_scalar(
            C[r, p], C[r, p + 1], C[r, p + 2], C[r, p + 3], C[r, p + 4], C[r, p + 5],
            C[r, p + 6], C[r, p + 7], t,
        )  # fmt: skip
    if kind == R_MIN_JERK:
        return min_jerk_scalar(
            C[r, p], C[r, p + 1], C[r, p + 2], C[r, p + 3], C[r, p + 4], C[r, p + 5], t
        )
    if kind == R_FOURIER:
        a, n = p + 3, N_HARM
        return fourier_scalar(
            C[r, p], C[r, p + 1], C[r, p + 2], C[r, a : a + n], C[r, a + n : a + 2 * n],
            C[r, a + 2 * n : a + 3 * n], C[r, a + 3 * n : a + 4 * n], t,
        )  # fmt: skip
    return C[r, p], C[r, p + 1], 0.0, 0.0, 0.0, 0.0


@numba.njit(cache=True)
def _law_eval(
    C: FloatArray,
    r: int,
    ls: FloatArray,
    t: float,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    rq1: float,
    rq2: float,
    rv1: float,
    rv2: float,
    ra1: float,
    ra2: float,
    lo: FloatArray,
) -> None:
    """``SlidingModeLaw.step`` of row ``r`` on law state ``ls`` (updated); outputs in ``lo``."""
    kind = int(C[r, C_KIND])
    e1, e2 = rq1 - q1, rq2 - q2
    ed1, ed2 = rv1 - v1, rv2 - v2
    dt = t - ls[1] if ls[0] != 0.0 else 0.0
    ls[0] = 1.0
    ls[1] = t
    if kind == K_SMC:
        c1, c2, s1, s2 = smc_continuous(C[r, C_LAM], C[r, C_LAM + 1], e1, e2, ed1, ed2)
    else:
        c1, c2, s1, s2, z1, z2 = nismc_continuous(
            C[r, C_ALPHA], C[r, C_ALPHA + 1], C[r, C_BETA], C[r, C_BETA + 1], ls[2], ls[3],
            e1, e2, ed1, ed2, dt,
        )  # fmt: skip
        ls[2] = z1
        ls[3] = z2
    code = int(C[r, C_FN])
    phi1, phi2 = C[r, C_PHI], C[r, C_PHI + 1]
    ur1, ur2 = reaching_scalar(
        code, C[r, C_ON_SIGMA] != 0.0, C[r, C_GAMMA], C[r, C_GAMMA + 1], e1, e2, s1, s2,
        phi1, phi2,
    )  # fmt: skip
    uh1 = uh2 = 0.0
    if kind == K_HNISMC:
        uh1, uh2 = hnismc_hybrid(
            code, C[r, C_K], C[r, C_XI1], C[r, C_XI1 + 1], C[r, C_XI2], C[r, C_XI2 + 1],
            e1, e2, ed1, ed2, phi1, phi2, C[r, C_PHID], C[r, C_PHID + 1],
        )  # fmt: skip
    a = C_ARM
    ueq1, ueq2, u1, u2, t1, t2, tc1, tc2 = law_torque(
        C[r, a], C[r, a + 1], C[r, a + 2], C[r, a + 3], C[r, a + 4], C[r, a + 5], C[r, a + 6],
        C[r, a + 7] != 0.0, q1, q2, v1, v2, ra1, ra2, c1, c2, ur1, ur2, uh1, uh2,
        C[r, C_LLIM], C[r, C_LLIM + 1],
    )  # fmt: skip
    lo[L_E], lo[L_E + 1], lo[L_ED], lo[L_ED + 1] = e1, e2, ed1, ed2
    lo[L_SIG], lo[L_SIG + 1], lo[L_UEQ], lo[L_UEQ + 1] = s1, s2, ueq1, ueq2
    lo[L_UR], lo[L_UR + 1], lo[L_UH], lo[L_UH + 1] = ur1, ur2, uh1, uh2
    lo[L_U], lo[L_U + 1], lo[L_TRAW], lo[L_TRAW + 1] = u1, u2, t1, t2
    lo[L_TAU], lo[L_TAU + 1] = tc1, tc2


@numba.njit(cache=True)
def _switching_torque(C: FloatArray, r: int, q2: float, lo: FloatArray) -> tuple[float, float]:
    """``Controller._switching_torque``: ``M(q) (u_r + u_h)`` with row ``r``'s model."""
    a = C_ARM
    return switching_torque_scalar(
        C[r, a], C[r, a + 1], C[r, a + 2], C[r, a + 3], C[r, a + 5], C[r, a + 6], q2,
        lo[L_UR], lo[L_UR + 1], lo[L_UH], lo[L_UH + 1],
    )  # fmt: skip


@numba.njit(cache=True)
def _trip(cs: FloatArray) -> None:
    """``Controller._trip`` without the safe step: latch, count, reset the law and offset."""
    cs[S_FAULT] = 1.0
    cs[S_FAULTS] += 1.0
    cs[S_HAS_TPREV] = cs[S_TPREV] = cs[S_Z1] = cs[S_Z2] = 0.0
    cs[S_OFF1] = cs[S_OFF2] = 0.0


@numba.njit(cache=True)
def _safe_step(
    C: FloatArray,
    r: int,
    cs: FloatArray,
    t: float,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    sr: FloatArray,
) -> None:
    """``Controller._safe_step``: the safe command of row ``r``, its ``~/state`` row in ``sr``."""
    a = C_ARM
    lim1, lim2 = C[r, C_LIM], C[r, C_LIM + 1]
    tau1, tau2 = safe_torque_scalar(
        C[r, C_HOLD] != 0.0, C[r, a], C[r, a + 1], C[r, a + 2], C[r, a + 3], C[r, a + 4],
        q1, q2, lim1, lim2,
    )  # fmt: skip
    ok = True
    rq1 = rq2 = rv1 = rv2 = ra1 = ra2 = 0.0
    try:
        rq1, rq2, rv1, rv2, ra1, ra2 = _reference_at(C, r, t)
    except Exception:
        ok = False
    if not ok or not (
        math.isfinite(rq1)
        and math.isfinite(rq2)
        and math.isfinite(rv1)
        and math.isfinite(rv2)
        and math.isfinite(ra1)
        and math.isfinite(ra2)
    ):
        rq1 = rq2 = rv1 = rv2 = ra1 = ra2 = 0.0
    sr[:] = 0.0
    sr[L_E], sr[L_E + 1], sr[L_ED], sr[L_ED + 1] = rq1 - q1, rq2 - q2, rv1 - v1, rv2 - v2
    sr[L_TRAW], sr[L_TRAW + 1], sr[SV_TAU], sr[SV_TAU + 1] = tau1, tau2, tau1, tau2
    sr[SV_QDD], sr[SV_QDD + 1] = ra1, ra2
    sr[SV_ID], sr[SV_SWITCHES], sr[SV_T] = C[r, C_ID], cs[S_SWITCHES], t
    sr[R_TAU], sr[R_TAU + 1] = tau1, tau2
    sr[R_CUR] = current_for_scalar(tau1, C[r, C_TPA], C[r, C_ILIM])
    sr[R_CUR + 1] = current_for_scalar(tau2, C[r, C_TPA + 1], C[r, C_ILIM + 1])
    sr[R_REF], sr[R_REF + 1], sr[R_REF + 2] = rq1, rq2, rv1
    sr[R_REF + 3], sr[R_REF + 4], sr[R_REF + 5] = rv2, ra1, ra2


@numba.njit(cache=True)
def _switch(
    C: FloatArray,
    cs: FloatArray,
    r_old: int,
    r_new: int,
    t: float,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    old: FloatArray,
    new: FloatArray,
    ls_new: FloatArray,
) -> None:
    """``Controller._switch`` from row ``r_old`` (output ``old``) to ``r_new`` (into ``new``)."""
    cs[S_PENDING] = -1.0
    o1, o2 = bumpless_offset(cs[S_OFF1], cs[S_OFF2], t, cs[S_TSWITCH], C[r_old, C_TAUB])
    swo1, swo2 = _switching_torque(C, r_old, q2, old)
    # make_law(new).initialise(t, old.e, old.ed, old.sigma)
    ls_new[0] = 1.0
    ls_new[1] = t
    if int(C[r_new, C_KIND]) == K_SMC:
        ls_new[2] = ls_new[3] = 0.0
    else:
        ls_new[2] = old[L_SIG] - old[L_ED]
        ls_new[3] = old[L_SIG + 1] - old[L_ED + 1]
    cs[S_ACTIVE] = float(r_new)
    rq1, rq2, rv1, rv2, ra1, ra2 = _reference_at(C, r_new, t)
    _law_eval(C, r_new, ls_new, t, q1, q2, v1, v2, rq1, rq2, rv1, rv2, ra1, ra2, new)
    cs[0:4] = ls_new
    swn1, swn2 = _switching_torque(C, r_new, q2, new)
    if C[r_new, C_TAUB] > 0.0:
        cs[S_OFF1], cs[S_OFF2] = switch_offset_scalar(
            old[L_TRAW], old[L_TRAW + 1], swo1, swo2, o1, o2, new[L_TRAW], new[L_TRAW + 1],
            swn1, swn2,
        )  # fmt: skip
    else:
        cs[S_OFF1] = cs[S_OFF2] = 0.0
    cs[S_TSWITCH] = t
    if C[r_old, C_LAWKEY] != C[r_new, C_LAWKEY]:  # controller.is_law_switch
        cs[S_SWITCHES] += 1.0


@numba.njit(cache=True)
def controller_step(
    C: FloatArray,
    cs: FloatArray,
    t: float,
    q1: float,
    q2: float,
    v1: float,
    v2: float,
    lo_old: FloatArray,
    lo_new: FloatArray,
    ls_new: FloatArray,
    sr: FloatArray,
) -> int:
    """``Controller.step(t, q, qd)``: 0 with the step in ``sr``, or the input_status code of a
    rejected sample (then nothing changed)."""
    r = int(cs[S_ACTIVE])
    status = input_status(
        t, cs[S_HAS_TLAST] != 0.0, cs[S_TLAST], q1, q2, v1, v2, C[r, C_QMAX], C[r, C_VMAX]
    )
    if status != 0:
        return status
    if cs[S_FAULT] != 0.0:
        cs[S_HAS_TLAST] = 1.0
        cs[S_TLAST] = t
        p = int(cs[S_PENDING])
        if p >= 0:
            cs[S_ACTIVE] = float(p)
            cs[S_PENDING] = -1.0
            cs[S_HAS_TPREV] = cs[S_TPREV] = cs[S_Z1] = cs[S_Z2] = 0.0  # make_law: fresh
            r = p
        _safe_step(C, r, cs, t, q1, q2, v1, v2, sr)
        return 0
    ok = True
    out = lo_old
    rq1 = rq2 = rv1 = rv2 = ra1 = ra2 = 0.0
    off1 = off2 = 0.0
    try:
        rq1, rq2, rv1, rv2, ra1, ra2 = _reference_at(C, r, t)
        _law_eval(C, r, cs[0:4], t, q1, q2, v1, v2, rq1, rq2, rv1, rv2, ra1, ra2, lo_old)
        p = int(cs[S_PENDING])
        if p >= 0:
            _switch(C, cs, r, p, t, q1, q2, v1, v2, lo_old, lo_new, ls_new)
            out = lo_new
            r = p
            rq1, rq2, rv1, rv2, ra1, ra2 = _reference_at(C, r, t)
        cs[S_HAS_TLAST] = 1.0
        cs[S_TLAST] = t
        off1, off2 = bumpless_offset(cs[S_OFF1], cs[S_OFF2], t, cs[S_TSWITCH], C[r, C_TAUB])
    except Exception:
        ok = False
    if not ok:
        cs[S_HAS_TLAST] = 1.0
        cs[S_TLAST] = t
        _trip(cs)
        _safe_step(C, int(cs[S_ACTIVE]), cs, t, q1, q2, v1, v2, sr)
        return 0
    lim1, lim2 = C[r, C_LIM], C[r, C_LIM + 1]
    il1, il2 = C[r, C_ILIM], C[r, C_ILIM + 1]
    _, _, val1, val2, cur1, cur2 = command_scalar(
        out[L_TRAW], out[L_TRAW + 1], off1, off2, lim1, lim2, C[r, C_TPA], C[r, C_TPA + 1],
        il1, il2,
    )  # fmt: skip
    if not guard_ok(val1, val2, cur1, cur2, lim1, lim2, il1, il2):
        _trip(cs)
        _safe_step(C, r, cs, t, q1, q2, v1, v2, sr)
        return 0
    sr[0:L_TAU] = out[0:L_TAU]
    sr[SV_TAU], sr[SV_TAU + 1], sr[SV_OFF], sr[SV_OFF + 1] = val1, val2, off1, off2
    sr[SV_QDD], sr[SV_QDD + 1] = ra1, ra2
    sr[SV_ID], sr[SV_SWITCHES], sr[SV_T] = C[r, C_ID], cs[S_SWITCHES], t
    sr[R_TAU], sr[R_TAU + 1], sr[R_CUR], sr[R_CUR + 1] = val1, val2, cur1, cur2
    sr[R_REF], sr[R_REF + 1], sr[R_REF + 2] = rq1, rq2, rv1
    sr[R_REF + 3], sr[R_REF + 4], sr[R_REF + 5] = rv2, ra1, ra2
    return 0


@numba.njit(cache=True)
def _sample_joint(
    sp: FloatArray, ss: FloatArray, hist: FloatArray, j: int, head: int, q_true: float
) -> tuple[float, float]:
    """``JointSensor.sample(q_true)`` of joint ``j`` (ring ``hist[j]``, oldest at ``head``)."""
    qm = quantise(q_true, sp[P_STEP + j]) if sp[P_QUANT] != 0.0 else q_true
    oldest = hist[j, head]
    hist[j, head] = qm
    v = velocity_estimate(qm, oldest, sp[P_WTIME])
    qd = v
    if sp[P_VEL] != 0.0:
        f = P_VF
        x0, x1 = lowpass_step(
            sp[f],
            sp[f + 1],
            sp[f + 2],
            sp[f + 3],
            sp[f + 4],
            sp[f + 5],
            ss[j, F_V0],
            ss[j, F_V1],
            v,
        )
        ss[j, F_V0] = x0
        ss[j, F_V1] = x1
        qd = x0
    q = qm
    if sp[P_POS] != 0.0:
        f = P_PF
        x0, x1 = lowpass_step(
            sp[f],
            sp[f + 1],
            sp[f + 2],
            sp[f + 3],
            sp[f + 4],
            sp[f + 5],
            ss[j, F_P0],
            ss[j, F_P1],
            qm,
        )
        ss[j, F_P0] = x0
        ss[j, F_P1] = x1
        q = x0
    return q, qd


@numba.njit(cache=True)
def run_loop(
    c: FloatArray,
    k: IntArray,
    x: FloatArray,
    noise: FloatArray,
    rows: FloatArray,
    sp: FloatArray,
    ss: FloatArray,
    hist: FloatArray,
    C: FloatArray,
    cs: FloatArray,
    ev_t: IntArray,
    ev_row: IntArray,
    iv: IntArray,
    smp: FloatArray,
    cmd: FloatArray,
    j0: int,
    j1: int,
    period: int,
    origin_ns: int,
    scratch: FloatArray,
    out: FloatArray,
) -> tuple[int, int]:
    """Ticks ``j0 .. j1 - 1`` of ``engine.run``'s loop on the packed state (in place).

    Per tick: advance the plant to ``t_ns = j period`` (watchdog, kernel, a sensor sample at
    every sample time), apply events due, step the controller on a new sample, command the
    drives (``current_for`` with the sim's constants ``cmd``) and write row ``j`` of ``out``.
    Return ``(0, j1)``, or ``(input_status code, j)`` at a rejected sample.
    """
    h = k[kernel.K_H]
    ts = k[kernel.K_TS]
    n_hist = hist.shape[1]
    lo_old = scratch[0:N_L]
    lo_new = scratch[N_L : 2 * N_L]
    ls_new = scratch[2 * N_L : 2 * N_L + 4]
    sr = scratch[2 * N_L + 4 : 2 * N_L + 4 + N_R]
    sp0 = kernel.X_DRIVE0 + kernel.X_SP
    sp1 = kernel.X_DRIVE0 + kernel.X_DRIVE_SIZE + kernel.X_SP
    cur0 = kernel.X_DRIVE0 + kernel.X_CUR
    cur1 = kernel.X_DRIVE0 + kernel.X_DRIVE_SIZE + kernel.X_CUR
    for j in range(j0, j1):
        t_ns = j * period
        t_sim = iv[I_T_SIM]
        if t_sim < t_ns:
            if iv[I_TRIPPED] != 0 or iv[I_TIMEOUT] < 0:
                k[kernel.K_TRIP] = -1
            else:
                deadline = iv[I_LAST_CMD] + iv[I_TIMEOUT]
                k[kernel.K_TRIP] = -(-deadline // h) * h
            k[kernel.K_TRIPPED] = 0
            n = advance_substeps(c, k, x, t_sim, t_ns, noise, 0, rows)
            stamp = (t_sim // ts) * ts
            head = iv[I_HEAD]
            for i in range(n):
                stamp += ts
                tq1, tq2 = rows[i, 0], rows[i, 1]
                m1, d1 = _sample_joint(sp, ss, hist, 0, head, tq1)
                m2, d2 = _sample_joint(sp, ss, hist, 1, head, tq2)
                head = head + 1 if head + 1 < n_hist else 0
                iv[I_STAMP] = stamp
                smp[M_Q], smp[M_Q + 1], smp[M_QD], smp[M_QD + 1] = m1, m2, d1, d2
                smp[M_TQ], smp[M_TQ + 1] = tq1, tq2
                smp[M_TQD], smp[M_TQD + 1] = rows[i, 2], rows[i, 3]
            iv[I_HEAD] = head
            if k[kernel.K_TRIPPED] != 0:
                iv[I_TRIPPED] = 1
            iv[I_T_SIM] = t_ns
        e = iv[I_EV]
        while e < ev_t.shape[0] and ev_t[e] <= t_ns:
            cs[S_PENDING] = float(ev_row[e])
            e += 1
        iv[I_EV] = e
        if iv[I_STAMP] != iv[I_LAST_STAMP]:
            status = controller_step(
                C, cs, (iv[I_STAMP] - origin_ns) * 1e-9, smp[M_Q], smp[M_Q + 1], smp[M_QD],
                smp[M_QD + 1], lo_old, lo_new, ls_new, sr,
            )  # fmt: skip
            if status != 0:
                return status, j
            iv[I_LAST_STAMP] = iv[I_STAMP]
        iv[I_LAST_CMD] = t_ns
        iv[I_TRIPPED] = 0
        x[sp0] = current_for_scalar(sr[R_TAU], cmd[0], cmd[2])
        x[sp1] = current_for_scalar(sr[R_TAU + 1], cmd[1], cmd[3])
        row = out[j]
        row[O_T] = t_ns * 1e-9
        row[O_STAMP] = sr[SV_T]
        row[O_Q : O_Q + 2] = smp[M_Q : M_Q + 2]
        row[O_QD : O_QD + 2] = smp[M_QD : M_QD + 2]
        row[O_TQ : O_TQ + 2] = smp[M_TQ : M_TQ + 2]
        row[O_TQD : O_TQD + 2] = smp[M_TQD : M_TQD + 2]
        row[O_REF : O_REF + 6] = sr[R_REF : R_REF + 6]
        row[O_TAU : O_TAU + 2] = sr[R_TAU : R_TAU + 2]
        row[O_CUR : O_CUR + 2] = sr[R_CUR : R_CUR + 2]
        row[O_MOTOR] = x[cur0]
        row[O_MOTOR + 1] = x[cur1]
        row[O_STATE:] = sr[0:N_STATE]
    return 0, j1


# --- packing -------------------------------------------------------------------------------------

_LAW_KINDS: dict[type, int] = {_laws.Smc: K_SMC, _laws.Nismc: K_NISMC, _laws.Hnismc: K_HNISMC}


def pack_config(cfg: ControllerConfig) -> FloatArray | None:
    """One row ``C[r]`` for ``cfg``, or None when a part has no compiled form (a law class
    other than the three paper laws, or a reference type other than the five analytic
    built-in ones: a trajectory of waypoints has none)."""
    law = cfg.law
    kind = _LAW_KINDS.get(_laws.LAW_REGISTRY[law.law].law)
    ref = cfg.reference
    if kind is None:
        return None
    row = np.zeros(N_C)
    p = C_REFP
    if type(ref) is _reference.Sine:
        row[C_REF] = R_SINE
        row[p : p + 8] = (*ref.amplitude, *ref.frequency, *ref.offset, *ref.phase)
    elif type(ref) is _reference.Hold:
        row[C_REF] = R_HOLD
        row[p : p + 2] = ref.q
    elif type(ref) is _reference.MinimumJerk:
        row[C_REF] = R_MIN_JERK
        row[p : p + 6] = (*ref.start, *ref.goal, ref.t0, ref.duration)
    elif type(ref) is _reference.SmoothStep:
        row[C_REF] = R_MIN_JERK
        row[p : p + 6] = (*ref.start, *ref.goal, ref.t0, ref.rise)
    elif type(ref) is _reference.Fourier:
        row[C_REF] = R_FOURIER
        row[p : p + N_REFP] = (
            ref.base_frequency, *ref.offset, *ref.sin1, *ref.cos1, *ref.sin2, *ref.cos2,
        )  # fmt: skip
    else:
        return None
    g = law.gains
    smc, nismc, hnismc = g["smc"], g["nismc"], g["hnismc"]
    sw = law.switching
    row[C_KIND] = kind
    row[C_ID] = _laws.law_id(law.law)
    row[C_LAM : C_LAM + 2] = smc.lam
    row[C_GAMMA : C_GAMMA + 2] = smc.gamma if kind == K_SMC else nismc.gamma
    row[C_ALPHA : C_ALPHA + 2] = nismc.alpha
    row[C_BETA : C_BETA + 2] = nismc.beta
    row[C_XI1 : C_XI1 + 2] = hnismc.xi1
    row[C_XI2 : C_XI2 + 2] = hnismc.xi2
    row[C_K] = -1.0 if hnismc.sign is _laws.HybridSign.PAPER else 1.0
    row[C_FN] = _laws.SWITCH_CODES[sw.function]
    row[C_ON_SIGMA] = 1.0 if sw.surface is _laws.Surface.SIGMA else 0.0
    row[C_PHI : C_PHI + 2] = sw.boundary_layer
    row[C_PHID : C_PHID + 2] = sw.derivative_boundary_layer
    row[C_ARM : C_ARM + 8] = [float(v) for v in scalar_args(law.model)]
    row[C_LLIM : C_LLIM + 2] = law.torque_limit
    d = cfg.drives
    row[C_LIM : C_LIM + 2] = [min(law.torque_limit[j], d[j].max_torque) for j in range(2)]
    row[C_ILIM : C_ILIM + 2] = [d[j].current_limit for j in range(2)]
    row[C_TPA : C_TPA + 2] = [d[j].torque_per_amp for j in range(2)]
    row[C_QMAX] = cfg.position_limit
    row[C_VMAX] = cfg.velocity_limit
    row[C_TAUB] = cfg.bumpless_tau
    row[C_HOLD] = 1.0 if cfg.on_fault == "hold" else 0.0
    return row


class Loop:
    """A scenario packed for :func:`run_loop`: every array the compiled tick works on.

    Built from a fresh ``Simulator`` (its reset state, kernel constants, noise and sensors)
    and the scenario's controller configurations; :meth:`run` runs ticks and
    :meth:`result` unpacks a ``RunResult``. Raises ValueError if a configuration cannot be
    packed (check with :func:`packable` first).
    """

    def __init__(self, scenario: Any) -> None:
        from arm2dof_sim.plant import NoiseSequence
        from arm2dof_sim.simulator import Simulator

        self.scenario = scenario
        cfgs = [scenario.controller, *(cfg for _, cfg in scenario.events)]
        rows = [pack_config(cfg) for cfg in cfgs]
        if any(r is None for r in rows):
            raise ValueError("a controller configuration has no compiled form")
        self.C = np.array(rows, dtype=np.float64)
        for r, cfg in enumerate(cfgs):  # the first row with the same law is its key
            self.C[r, C_LAWKEY] = next(
                k for k, other in enumerate(cfgs) if not is_law_switch(other, cfg)
            )
        self.ev_t = np.array([round(t * 1e9) for t, _ in scenario.events], dtype=np.int64)
        self.ev_row = np.arange(1, len(cfgs), dtype=np.int64)
        sc = scenario.sim
        sim = Simulator(sc)
        self.n_ticks = scenario.n_ticks
        self.period = scenario.control_period_ns
        self.c, self.k = kernel.constants(
            sim.plant, sim.drives, sc.substep_ns, sc.sensor_period_ns
        )
        self.x = np.zeros(kernel.N_STATE)
        kernel.pack_state(sim.plant, sim.drives, self.x, self.k)
        end_ns = (self.n_ticks - 1) * self.period
        seq = sim.plant.noise_sequence
        if seq is None:
            self.noise = np.zeros((2, 1))
        else:
            span = sc.plant.disturbance.noise_period_ns * NoiseSequence.CHUNK
            chunks = end_ns // span + 1
            self.noise = np.ascontiguousarray(np.hstack([seq.chunk(i) for i in range(chunks)]))
        per_tick = self.period // sc.sensor_period_ns + 2
        self.rows = np.zeros((per_tick, 4))
        s0, s1 = sim.sensors
        self.sp = np.zeros(N_P)
        self.sp[P_STEP : P_STEP + 2] = (s0.step, s1.step)
        self.sp[P_QUANT] = 1.0 if sc.sensors.quantise else 0.0
        self.sp[P_WTIME] = s0.window_time
        self.sp[P_VEL] = 1.0 if sc.sensors.filter_velocity else 0.0
        self.sp[P_POS] = 1.0 if sc.sensors.filter_position else 0.0
        self.sp[P_VF : P_VF + 6] = s0.velocity_filter.coefficients
        self.sp[P_PF : P_PF + 6] = s0.position_filter.coefficients
        self.ss = np.array(
            [
                (
                    s.velocity_filter.x0,
                    s.velocity_filter.x1,
                    s.position_filter.x0,
                    s.position_filter.x1,
                )
                for s in (s0, s1)
            ]
        )
        self.hist = np.array([s0.history, s1.history], dtype=np.float64)
        self.cs = np.zeros(N_S)
        self.cs[S_PENDING] = -1.0
        smp = sim.latest_sample()
        true = sim.latest_true_sample()
        self.smp = np.array([*smp.q, *smp.qd, *true.q, *true.qd], dtype=np.float64)
        timeout = sc.command_timeout
        self.iv = np.zeros(N_I, dtype=np.int64)
        self.iv[I_STAMP] = smp.stamp_ns
        self.iv[I_LAST_STAMP] = -1
        self.iv[I_TIMEOUT] = -1 if math.isinf(timeout) else round(timeout * 1e9)
        self.origin_ns = smp.stamp_ns
        d0, d1 = sim.drives
        self.cmd = np.array(
            [
                d0.constants.torque_per_amp,
                d1.constants.torque_per_amp,
                d0.params.current_limit,
                d1.params.current_limit,
            ]
        )
        self.scratch = np.zeros(2 * N_L + 4 + N_R)
        self.out = np.zeros((self.n_ticks, N_O))
        self.next_tick = 0

    def run(self, ticks: int | None = None) -> None:
        """Run ``ticks`` more ticks (all remaining by default); InputRejected as the Python
        path raises it (same message) when the controller rejects a sample."""
        j0 = self.next_tick
        j1 = self.n_ticks if ticks is None else min(self.n_ticks, j0 + ticks)
        status, j = run_loop(
            self.c, self.k, self.x, self.noise, self.rows, self.sp, self.ss, self.hist,
            self.C, self.cs, self.ev_t, self.ev_row, self.iv, self.smp, self.cmd, j0, j1,
            self.period, self.origin_ns, self.scratch, self.out,
        )  # fmt: skip
        self.next_tick = j
        if status != 0:
            self._raise_rejected()

    def _raise_rejected(self) -> None:
        """Raise the InputRejected the Python Controller raises for the current sample."""
        r = int(self.cs[S_ACTIVE])
        cfgs = [self.scenario.controller, *(cfg for _, cfg in self.scenario.events)]
        ctrl = _controller.Controller(cfgs[r])
        if self.cs[S_HAS_TLAST] != 0.0:
            ctrl._t_last = float(self.cs[S_TLAST])
        t = (int(self.iv[I_STAMP]) - self.origin_ns) * 1e-9
        ctrl.check_input(t, self.smp[M_Q : M_Q + 2].tolist(), self.smp[M_QD : M_QD + 2].tolist())
        raise InputRejected("sample rejected")  # pragma: no cover - check_input raised

    def arrays(self) -> dict[str, FloatArray]:
        """The RunResult arrays of the ticks run so far (views of the output rows)."""
        o = self.out[: self.next_tick]
        return {
            "t": o[:, O_T],
            "stamp": o[:, O_STAMP],
            "q": o[:, O_Q : O_Q + 2],
            "qd": o[:, O_QD : O_QD + 2],
            "q_true": o[:, O_TQ : O_TQ + 2],
            "qd_true": o[:, O_TQD : O_TQD + 2],
            "q_d": o[:, O_REF : O_REF + 2],
            "qd_d": o[:, O_REF + 2 : O_REF + 4],
            "qdd_d": o[:, O_REF + 4 : O_REF + 6],
            "tau": o[:, O_TAU : O_TAU + 2],
            "current": o[:, O_CUR : O_CUR + 2],
            "motor_current": o[:, O_MOTOR : O_MOTOR + 2],
            "state": o[:, O_STATE:],
        }


def packable(scenario: Any) -> bool:
    """True if every controller configuration of ``scenario`` has a compiled form."""
    cfgs = [scenario.controller, *(cfg for _, cfg in scenario.events)]
    return all(pack_config(cfg) is not None for cfg in cfgs)


_warm = False


def warm_up_report() -> str:
    """Compile or load the kernel and the whole tick; one line saying which and how long."""
    import time

    line = kernel.warm_up_report()
    t0 = time.perf_counter()
    warm_up()
    return f"{line}; compiled tick ready in {time.perf_counter() - t0:.1f} s"


#: The tick's own stamp, next to its cache: :func:`kernel.warm_up` clears only the kernel's
#: cache, and may have run (fresh) before this module was imported.
TICK_STAMP_NAME = "arm2dof_tick.sha256"


def warm_up() -> None:
    """Compile (or load from the cache) the kernel and the tick loop, once per process.

    The tick's cache has its own stamp (:data:`TICK_STAMP_NAME`, the kernel's digest): numba
    would load a ``run_loop`` compiled with an older ``model.py`` or ``plant.py`` inside.
    """
    global _warm
    if _warm:
        return
    kernel.warm_up()
    stamp = kernel.cache_dir(run_loop) / TICK_STAMP_NAME
    fresh = kernel.cache_is_fresh(stamp)
    if not fresh:
        mine = [f for f in globals().values() if isinstance(f, numba.core.registry.CPUDispatcher)]
        kernel.clear_cache({kernel.cache_dir(f) for f in mine}, stamp)
    from types import SimpleNamespace

    from arm2dof_sim.simulator import SimConfig

    law = _laws.preset_config("hnismc")
    tiny = SimpleNamespace(
        controller=ControllerConfig(law=law),
        events=(),
        sim=SimConfig(),
        n_ticks=4,
        control_period_ns=1_250_000,
    )
    Loop(tiny).run()
    if not fresh:
        kernel.write_stamp(stamp)
    _warm = True
