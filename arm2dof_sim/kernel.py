"""numba-compiled simulator kernel built from the Python path's own functions.

Importing this module imports numba (an ``ImportError`` tells the caller to use the Python
path). Each scalar function of :mod:`arm2dof_control.core.model`, :mod:`arm2dof_sim.plant`,
:mod:`arm2dof_sim.actuator` and :mod:`arm2dof_control.core.estimator` that the sub-step loop
needs is compiled from its own code object by :func:`jit`, with its calls to the other kernel
functions bound to their compiled versions; no formula exists here a second time
(:mod:`arm2dof_sim.offline.tick` compiles the controller side the same way and runs the
whole offline tick).
:func:`advance_substeps` is the body of ``Simulator.advance_to``'s sub-step loop (drive
controllers every current-loop period, exact electrical step, RK4 with friction and
disturbance) for ``n`` sub-steps in one call; the watchdog, the seeded noise cells and the
sensor samples stay in Python at the chunk boundaries (docs/architecture.md).

Compilation uses numba's documented disk cache (``cache=True``): next to each source in
``__pycache__``, or numba's user-wide cache directory when that is read-only (an installed
venv, a colcon install), or ``NUMBA_CACHE_DIR`` when set. numba checks only a function's
own source file ("cache invalidation fails to recognize changes in symbols defined in a
different file", numba's caching notes), while every kernel function is linked with its
callees from other files. One piece is therefore ours: :func:`warm_up` keeps a stamp, the
SHA-256 of all kernel sources (:data:`DIGEST`, the compiled tick's sources included),
next to the cached kernel, and when it
differs removes the kernel's cache files (numba's documented way to clear a cache) before
compiling, so editing e.g. ``model.py`` recompiles ``advance_substeps`` too
(docs/architecture.md, "Fast kernel and its cache").
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

import arm2dof_control.core.controller as _controller
import arm2dof_control.core.laws as _laws
import arm2dof_control.core.model as _model
import arm2dof_control.core.reference as _reference
import arm2dof_control.core.transmission as _actuation
from arm2dof_control.core import estimator as _estimator
from arm2dof_sim import actuator as _actuator
from arm2dof_sim import plant as _plant

#: Every source a compiled function comes from: this kernel's and the whole tick's
#: (:mod:`arm2dof_sim.offline.tick`, which compiles the control side with :func:`jit`).
_SOURCES = (
    *(
        os.path.realpath(m.__file__ or "")
        for m in (
            _model,
            _plant,
            _actuator,
            _estimator,
            _laws,
            _controller,
            _reference,
            _actuation,
            sys.modules[__name__],
        )
    ),
    os.path.join(os.path.dirname(os.path.realpath(__file__)), "offline", "tick.py"),
)


def sources_digest(paths: tuple[str, ...] = _SOURCES) -> str:
    """SHA-256 over the bytes of ``paths`` (default: every kernel source), in order."""
    h = hashlib.sha256()
    for path in paths:
        with open(path, "rb") as f:
            h.update(f.read())
    return h.hexdigest()


#: Digest of the kernel sources this process imported (the stamp of a fresh cache).
DIGEST = sources_digest()
#: File next to ``advance_substeps``' cache holding the digest its cache was compiled from.
STAMP_NAME = "arm2dof_kernel.sha256"

_compiled: dict[Callable[..., Any], Any] = {}


def jit(func: Callable[..., Any], *, inline: bool = False) -> Any:
    """``numba.njit(cache=True)`` of ``func``'s own code; calls to compiled kernel functions
    (looked up by global name) go to their compiled versions. Callees first. ``inline``:
    numba inlines the function into its compiled callers (``inline="always"``; a large
    function called once per sub-step, which LLVM would leave a call)."""
    glb = dict(func.__globals__)
    for name in func.__code__.co_names:
        target = glb.get(name)
        if callable(target) and target in _compiled:
            glb[name] = _compiled[target]
    clone = types.FunctionType(
        func.__code__, glb, func.__name__, func.__defaults__, func.__closure__
    )
    clone.__qualname__ = func.__qualname__
    clone.__module__ = func.__module__
    clone.__doc__ = func.__doc__
    fast = numba.njit(cache=True, inline="always" if inline else "never")(clone)
    _compiled[func] = fast
    return fast


# Dependency order: every callee before its callers.
mass_matrix_cos = jit(_model.mass_matrix_cos)
mass_matrix_scalar = jit(_model.mass_matrix_scalar)
coriolis_sin = jit(_model.coriolis_sin)
coriolis_scalar = jit(_model.coriolis_scalar)
gravity_sin = jit(_model.gravity_sin)
gravity_scalar = jit(_model.gravity_scalar)
forward_dynamics_trig = jit(_model.forward_dynamics_trig)
forward_dynamics_scalar = jit(_model.forward_dynamics_scalar)
smooth_sign = jit(_plant.smooth_sign)
friction_torque = jit(_plant.friction_torque)
held_torque = jit(_plant.held_torque)
sine_torque = jit(_plant.sine_torque)
turned = jit(_plant.turned)
nudged = jit(_plant.nudged)
sine_torques = jit(_plant.sine_torques)
rk4_step = jit(_plant.rk4_step)
plant_substep = jit(_plant.plant_substep, inline=True)
lowpass_step = jit(_estimator.lowpass_step)
current_control = jit(_actuator.current_control)
electrical_step = jit(_actuator.electrical_step)

# --- packed layout of advance_substeps' arrays -----------------------------------------------
# Constants c (float64): arm (8, paper as 0/1), friction (9), disturbance (11), then per
# drive: current_control's constants (10, hard as 0/1), electrical_step's (6), the feedback
# filter's coefficients (6).
ARM, FR, DIST = 0, 8, 17
DRIVE0 = 28
CTRL, ELEC, FILT = 0, 10, 16
DRIVE_SIZE = 22
N_CONST = DRIVE0 + 2 * DRIVE_SIZE
# Integers k (int64): sub-step, sensor period, noise cell period (0 = no noise),
# current-loop periods, decimations, held/sine flags (config); each drive's controller tick
# counter, the watchdog's trip time (-1 = none) and whether it tripped in the call (state).
K_H, K_TS, K_CELL, K_TC0, K_TC1, K_DEC0, K_DEC1, K_HELD, K_SINE = range(9)
K_TICKS0, K_TICKS1, K_TRIP, K_TRIPPED = range(9, 13)
N_INT = 13
# State x (float64): q1, q2, qd1, qd2, then per drive: current, voltage, setpoint, feedback,
# integral, filter x0, filter x1, saturated (0/1); then the plant's carried trig (plant.Trig).
X_DRIVE0 = 4
X_CUR, X_VOLT, X_SP, X_FB, X_INT, X_F0, X_F1, X_SAT = range(8)
X_DRIVE_SIZE = 8
X_TRIG = X_DRIVE0 + 2 * X_DRIVE_SIZE
N_TRIG = len(_plant.NO_TRIG)
N_STATE = X_TRIG + N_TRIG


@numba.njit(cache=True, inline="always")
def _drive_period(
    c: NDArray[np.float64], b: int, x: NDArray[np.float64], s: int, ticks: int, dec: int, v: float
) -> int:
    """Run one current-loop period of the drive at constants ``b``, state ``s``; new ticks."""
    if dec == 1 or ticks % dec == 0:
        f0, f1 = lowpass_step(
            c[b + FILT],
            c[b + FILT + 1],
            c[b + FILT + 2],
            c[b + FILT + 3],
            c[b + FILT + 4],
            c[b + FILT + 5],
            x[s + X_F0],
            x[s + X_F1],
            x[s + X_CUR],
        )
        x[s + X_F0] = f0
        x[s + X_F1] = f1
        x[s + X_FB] = f0
    k = b + CTRL
    volt, integral, sat = current_control(
        x[s + X_SP],
        x[s + X_FB],
        x[s + X_INT],
        x[s + X_CUR],
        v,
        c[k],
        c[k + 1],
        c[k + 2],
        c[k + 3],
        c[k + 4],
        c[k + 5],
        c[k + 6],
        c[k + 7],
        c[k + 8],
        c[k + 9] != 0.0,
    )
    x[s + X_VOLT] = volt
    x[s + X_INT] = integral
    x[s + X_SAT] = 1.0 if sat else 0.0
    return ticks + 1


@numba.njit(cache=True, inline="always")
def _drive_torque(
    c: NDArray[np.float64], b: int, x: NDArray[np.float64], s: int, v: float
) -> float:
    """Advance the drive's current over one sub-step; return its joint torque."""
    e = b + ELEC
    cur, tau = electrical_step(
        x[s + X_VOLT], x[s + X_CUR], v, c[e], c[e + 1], c[e + 2], c[e + 3], c[e + 4], c[e + 5]
    )
    x[s + X_CUR] = cur
    return tau


@numba.njit(cache=True)
def advance_substeps(
    c: NDArray[np.float64],
    k: NDArray[np.int64],
    x: NDArray[np.float64],
    t_ns: int,
    end_ns: int,
    noise: NDArray[np.float64],
    noise_cell0: int,
    out: NDArray[np.float64],
) -> int:
    """Sub-steps from ``t_ns`` to ``end_ns`` on state ``x`` in place (``Simulator.advance_to``).

    Per sub-step at ``t``: the watchdog zeroes both set-points if ``t >= k[K_TRIP] >= 0``;
    each drive whose current-loop period starts runs its controller; each drive's current
    advances and gives a held torque; the arm advances by RK4
    (:func:`~arm2dof_sim.plant.plant_substep`, its carried trig kept in ``x``) with noise
    pair ``noise[:, cell - noise_cell0]``. After each sub-step ending on a sensor sample the
    true ``(q, qd)`` is written to the next row of ``out``; return the number of rows
    written.
    """
    a, f, d = ARM, FR, DIST
    arm = (c[a], c[a + 1], c[a + 2], c[a + 3], c[a + 4], c[a + 5], c[a + 6], c[a + 7] != 0.0)
    fr = (c[f], c[f + 1], c[f + 2], c[f + 3], c[f + 4], c[f + 5], c[f + 6], c[f + 7], c[f + 8])
    dist = (
        c[d],
        c[d + 1],
        c[d + 2],
        c[d + 3],
        c[d + 4],
        c[d + 5],
        c[d + 6],
        c[d + 7],
        c[d + 8],
        c[d + 9],
        c[d + 10],
    )
    h = k[K_H]
    ts = k[K_TS]
    cell = k[K_CELL]
    tc0, tc1 = k[K_TC0], k[K_TC1]
    dec0, dec1 = k[K_DEC0], k[K_DEC1]
    held, sine = k[K_HELD] != 0, k[K_SINE] != 0
    ticks0, ticks1 = k[K_TICKS0], k[K_TICKS1]
    trip = k[K_TRIP]
    b0, b1 = DRIVE0, DRIVE0 + DRIVE_SIZE
    s0, s1 = X_DRIVE0, X_DRIVE0 + X_DRIVE_SIZE
    q1, q2, v1, v2 = x[0], x[1], x[2], x[3]
    g = X_TRIG
    trig = (
        x[g], x[g + 1], x[g + 2], x[g + 3], x[g + 4], x[g + 5], x[g + 6], x[g + 7], x[g + 8],
        x[g + 9], x[g + 10],
    )  # fmt: skip
    # Next event times replace per-sub-step modulo tests (t steps by h, h divides them all).
    t = t_ns
    next0 = -(-t // tc0) * tc0
    next1 = -(-t // tc1) * tc1
    next_sample = (t // ts + 1) * ts
    # The first sub-step starting at or after each multiple of ANCHOR_NS (plant.is_anchor).
    next_anchor = -(-t // _plant.ANCHOR_NS) * _plant.ANCHOR_NS
    if t - (t // _plant.ANCHOR_NS) * _plant.ANCHOR_NS < h:
        next_anchor = t
    n1 = n2 = 0.0
    j = 0
    next_cell = end_ns
    if cell > 0:
        j = t // cell - noise_cell0
        n1, n2 = noise[0, j], noise[1, j]
        next_cell = (t // cell + 1) * cell
    rows = 0
    while t < end_ns:
        if trip >= 0 and t >= trip:
            x[s0 + X_SP] = 0.0
            x[s1 + X_SP] = 0.0
            trip = -1
            k[K_TRIPPED] = 1
        if t == next_cell:
            j += 1
            n1, n2 = noise[0, j], noise[1, j]
            next_cell += cell
        if t == next0:
            ticks0 = _drive_period(c, b0, x, s0, ticks0, dec0, v1)
            next0 += tc0
        if t == next1:
            ticks1 = _drive_period(c, b1, x, s1, ticks1, dec1, v2)
            next1 += tc1
        tau1 = _drive_torque(c, b0, x, s0, v1)
        tau2 = _drive_torque(c, b1, x, s1, v2)
        anchor = t >= next_anchor
        if anchor:
            next_anchor = -(-(t + 1) // _plant.ANCHOR_NS) * _plant.ANCHOR_NS
        q1, q2, v1, v2, trig = plant_substep(
            arm, fr, dist, held, sine, q1, q2, v1, v2, tau1, tau2, n1, n2, t, h, trig, anchor
        )
        t += h
        if t == next_sample:
            out[rows, 0], out[rows, 1], out[rows, 2], out[rows, 3] = q1, q2, v1, v2
            rows += 1
            next_sample += ts
    x[0], x[1], x[2], x[3] = q1, q2, v1, v2
    for i in range(N_TRIG):
        x[g + i] = trig[i]
    k[K_TICKS0], k[K_TICKS1], k[K_TRIP] = ticks0, ticks1, trip
    return rows


def constants(
    plant: _plant.Plant,
    drives: tuple[_actuator.Drive, _actuator.Drive],
    substep_ns: int,
    sensor_period_ns: int,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """:func:`advance_substeps`' arrays ``(c, k)``: constants, zero ticks, no watchdog trip."""
    c = [*plant.arm_args, *plant.friction_args, *plant.disturbance_args]
    for d in drives:
        c += [*d.control_args, *d.electrical_args, *d.feedback_filter.coefficients]
    ca = np.array([float(v) for v in c], dtype=np.float64)
    assert ca.size == N_CONST
    p = plant.params.disturbance
    ka = np.zeros(N_INT, dtype=np.int64)
    ka[K_H] = substep_ns
    ka[K_TS] = sensor_period_ns
    ka[K_CELL] = p.noise_period_ns if p.has_noise else 0
    ka[K_TC0] = drives[0].params.loop.period_ns
    ka[K_TC1] = drives[1].params.loop.period_ns
    ka[K_DEC0] = drives[0].decimation
    ka[K_DEC1] = drives[1].decimation
    ka[K_HELD] = p.has_held
    ka[K_SINE] = p.has_sine
    ka[K_TRIP] = -1
    return ca, ka


def pack_state(
    plant: _plant.Plant,
    drives: tuple[_actuator.Drive, _actuator.Drive],
    x: NDArray[np.float64],
    k: NDArray[np.int64],
) -> None:
    """Copy the plant and drive states (with the plant's carried trig) into ``x`` and the
    tick counters into ``k``."""
    d0, d1 = drives
    f0, f1 = d0.feedback_filter, d1.feedback_filter
    x[X_TRIG:] = plant.trig
    x[:X_TRIG] = (
        plant.q1,
        plant.q2,
        plant.v1,
        plant.v2,
        d0.current,
        d0.voltage,
        d0.setpoint,
        d0.feedback,
        d0.integral,
        f0.x0,
        f0.x1,
        1.0 if d0.saturated else 0.0,
        d1.current,
        d1.voltage,
        d1.setpoint,
        d1.feedback,
        d1.integral,
        f1.x0,
        f1.x1,
        1.0 if d1.saturated else 0.0,
    )
    k[K_TICKS0] = d0.ticks
    k[K_TICKS1] = d1.ticks


def unpack_state(
    plant: _plant.Plant,
    drives: tuple[_actuator.Drive, _actuator.Drive],
    x: NDArray[np.float64],
    k: NDArray[np.int64],
) -> None:
    """Copy ``x`` and ``k`` back into the plant and drive objects (inverse of pack_state)."""
    d0, d1 = drives
    f0, f1 = d0.feedback_filter, d1.feedback_filter
    (
        plant.q1,
        plant.q2,
        plant.v1,
        plant.v2,
        d0.current,
        d0.voltage,
        d0.setpoint,
        d0.feedback,
        d0.integral,
        f0.x0,
        f0.x1,
        sat0,
        d1.current,
        d1.voltage,
        d1.setpoint,
        d1.feedback,
        d1.integral,
        f1.x0,
        f1.x1,
        sat1,
        *trig,
    ) = x.tolist()
    plant.trig = (*trig,)
    d0.saturated = sat0 != 0.0
    d1.saturated = sat1 != 0.0
    ints = k.tolist()
    d0.ticks = ints[K_TICKS0]
    d1.ticks = ints[K_TICKS1]


def cache_dir(dispatcher: Any) -> Path:
    """The directory numba caches ``dispatcher`` in (chosen when it was decorated)."""
    return Path(str(dispatcher.stats.cache_path))


def _stamp_path() -> Path:
    """The kernel's stamp file, next to ``advance_substeps``' cache."""
    return cache_dir(advance_substeps) / STAMP_NAME


def _cache_dirs() -> set[Path]:
    """The directories numba caches the kernel functions in (one per source directory)."""
    kernel = (*_compiled.values(), _drive_period, _drive_torque, advance_substeps)
    return {cache_dir(d) for d in kernel}


def cache_is_fresh(stamp: Path | None = None) -> bool:
    """True if ``stamp`` (default the kernel's) holds :data:`DIGEST` (cached code is current)."""
    try:
        return (stamp or _stamp_path()).read_text().strip() == DIGEST
    except OSError:
        return False


def clear_cache(dirs: set[Path], stamp: Path) -> None:
    """Remove the cache files (``*.nbi`` index, ``*.nbc`` code) in ``dirs`` and ``stamp``."""
    for directory in dirs:
        for path in (*directory.glob("*.nbi"), *directory.glob("*.nbc")):
            path.unlink(missing_ok=True)
    stamp.unlink(missing_ok=True)


def write_stamp(stamp: Path | None = None) -> None:
    """Record :data:`DIGEST` in ``stamp`` (default the kernel's) as the sources of the cache
    just written (atomic replace)."""
    stamp = stamp or _stamp_path()
    tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(DIGEST + "\n")
        os.replace(tmp, stamp)
    except OSError:  # pragma: no cover - the next start recompiles
        tmp.unlink(missing_ok=True)


def warm_up() -> float:
    """Compile (or load from the cache) every kernel function; return the seconds taken.

    A stale stamp (some kernel source changed since the cache was written) clears the cache
    first, so nothing compiled from older sources is ever loaded.
    """
    t0 = time.perf_counter()
    fresh = cache_is_fresh()
    if not fresh:
        clear_cache(_cache_dirs(), _stamp_path())
    c = np.zeros(N_CONST)
    c[0:4] = 1.0  # lengths, masses: a regular mass matrix
    c[DRIVE0 + CTRL + 5] = c[DRIVE0 + DRIVE_SIZE + CTRL + 5] = 1.0  # resistances
    c[DRIVE0 + ELEC + 2] = c[DRIVE0 + DRIVE_SIZE + ELEC + 2] = 1.0
    c[FR + 6 : FR + 9] = 1.0  # friction rates (1 / velocity)
    k = np.ones(N_INT, dtype=np.int64)
    k[K_TICKS0] = k[K_TICKS1] = k[K_TRIPPED] = 0
    k[K_TRIP] = -1
    advance_substeps(c, k, np.zeros(N_STATE), 0, 1, np.zeros((2, 1)), 0, np.zeros((1, 4)))
    if not fresh:
        write_stamp()
    return time.perf_counter() - t0


def warm_up_report() -> str:
    """Compile or load the kernel (:func:`warm_up`); one line saying which, how long, where."""
    cached = cache_is_fresh() and any(d.is_dir() and any(d.glob("*.nbi")) for d in _cache_dirs())
    seconds = warm_up()
    how = "loaded from the cache" if cached else "compiled once"
    where = cache_dir(advance_substeps)
    return f"numba simulator kernel {how} in {seconds:.1f} s ({where})"
