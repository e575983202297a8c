"""Tracking, torque and loop-timing metrics on raw arrays (numpy only).

The one definition of every metric the analysis and the offline engine report; what each
means and why the averages are over time: docs/metrics.md. Conventions (all functions):

- ``t`` holds sample times in seconds, strictly increasing, possibly unevenly spaced
  (a real-time controller at 800 Hz answers 4 of every 5 samples of a 1 kHz sensor).
- Integrals use the trapezoid rule on the actual stamps. The mean-type metrics (RMSE, MAE,
  RMS torque) are *time* averages, integral / duration.
- A series is 1-D (one joint). Too short, mismatched or non-finite input raises
  :class:`MetricError` with a one-line reason.
- :func:`window` selects the samples after a transient to exclude. Every metric is reported
  twice: over the whole run (window ``all``) and over ``t >= t0 + transient`` (window
  ``after``, default :data:`DEFAULT_TRANSIENT_S`), see docs/metrics.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from itertools import pairwise
from typing import Any

import numpy as np
import numpy.typing as npt

from arm2dof_control.errors import Arm2dofError

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

#: Default cut-off (Hz) of the high-frequency torque power share (chattering index).
HF_CUTOFF_HZ = 20.0
#: Default start (s after the first sample) of the ``after`` window: the start transient
#: (arm at rest, reference moving; docs/scenario.md) is over by then.
DEFAULT_TRANSIENT_S = 1.0
#: The two windows every metric is reported over: the whole run, and after the transient.
WINDOWS: tuple[str, ...] = ("all", "after")


class MetricError(Arm2dofError, ValueError):
    """Input that no metric can be computed on (empty, too short, mismatched, non-finite)."""


def _series(t: ArrayLike, x: ArrayLike, name: str = "x") -> tuple[FloatArray, FloatArray]:
    tt = np.asarray(t, dtype=np.float64)
    xx = np.asarray(x, dtype=np.float64)
    if tt.ndim != 1 or xx.ndim != 1:
        raise MetricError(f"t and {name} must be 1-D, got shapes {tt.shape} and {xx.shape}")
    if tt.size != xx.size:
        raise MetricError(f"t has {tt.size} samples but {name} has {xx.size}")
    if tt.size < 2:
        raise MetricError(f"need at least 2 samples, got {tt.size}")
    if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(xx))):
        raise MetricError(f"t or {name} holds NaN or Inf")
    if np.any(np.diff(tt) <= 0.0):
        raise MetricError("time stamps must be strictly increasing")
    return tt, xx


def _trapz(t: FloatArray, y: FloatArray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def window(t: ArrayLike, transient: float = 0.0, t0: float | None = None) -> npt.NDArray[np.bool_]:
    """Mask of the samples with ``t >= t0 + transient`` (``t0`` defaults to ``t[0]``)."""
    tt = np.asarray(t, dtype=np.float64)
    if not (math.isfinite(transient) and transient >= 0.0):
        raise MetricError(f"transient must be >= 0, got {transient!r}")
    if tt.size == 0:
        return np.zeros(0, dtype=np.bool_)
    start = float(tt[0]) if t0 is None else float(t0)
    return np.asarray(tt >= start + transient - 1e-12, dtype=np.bool_)


def duration(t: ArrayLike) -> float:
    """``t[-1] - t[0]`` (s) of a valid time vector."""
    tt, _ = _series(t, np.zeros(np.asarray(t).shape), "t")
    return float(tt[-1] - tt[0])


def ise(t: ArrayLike, e: ArrayLike) -> float:
    """Integral of squared error, ``int e^2 dt`` (trapezoid)."""
    tt, ee = _series(t, e, "e")
    return _trapz(tt, ee * ee)


def iae(t: ArrayLike, e: ArrayLike) -> float:
    """Integral of absolute error, ``int |e| dt`` (trapezoid)."""
    tt, ee = _series(t, e, "e")
    return _trapz(tt, np.abs(ee))


def itae(t: ArrayLike, e: ArrayLike) -> float:
    """Integral of time-weighted absolute error, ``int (t - t[0]) |e| dt`` (trapezoid).

    The time weight counts from the first sample of the series given (after any transient
    window the caller applied).
    """
    tt, ee = _series(t, e, "e")
    return _trapz(tt, (tt - tt[0]) * np.abs(ee))


def rmse(t: ArrayLike, e: ArrayLike) -> float:
    """Root mean square error over time, ``sqrt(ISE / T)``."""
    tt, ee = _series(t, e, "e")
    return math.sqrt(_trapz(tt, ee * ee) / float(tt[-1] - tt[0]))


def mae(t: ArrayLike, e: ArrayLike) -> float:
    """Mean absolute error over time, ``IAE / T``."""
    tt, ee = _series(t, e, "e")
    return _trapz(tt, np.abs(ee)) / float(tt[-1] - tt[0])


def max_abs_error(t: ArrayLike, e: ArrayLike) -> float:
    """Largest ``|e|`` over the samples."""
    _, ee = _series(t, e, "e")
    return float(np.max(np.abs(ee)))


def rms_torque(t: ArrayLike, tau: ArrayLike) -> float:
    """RMS of the torque over time, ``sqrt(int tau^2 dt / T)`` (N m)."""
    tt, uu = _series(t, tau, "tau")
    return math.sqrt(_trapz(tt, uu * uu) / float(tt[-1] - tt[0]))


def peak_torque(t: ArrayLike, tau: ArrayLike) -> float:
    """Largest ``|tau|`` (N m)."""
    _, uu = _series(t, tau, "tau")
    return float(np.max(np.abs(uu)))


def effort(t: ArrayLike, tau: ArrayLike) -> float:
    """Control effort ``int tau^2 dt`` (N^2 m^2 s, trapezoid)."""
    tt, uu = _series(t, tau, "tau")
    return _trapz(tt, uu * uu)


def tv_torque(t: ArrayLike, tau: ArrayLike) -> float:
    """Total variation of the torque per second, ``sum |tau[k+1] - tau[k]| / T`` (N m/s).

    A chattering index: a sine of amplitude A and frequency f gives 4 A f.
    """
    tt, uu = _series(t, tau, "tau")
    return float(np.sum(np.abs(np.diff(uu)))) / float(tt[-1] - tt[0])


def hf_power_share(
    t: ArrayLike, x: ArrayLike, cutoff_hz: float = HF_CUTOFF_HZ, fs: float | None = None
) -> float:
    """Share of the signal's power above ``cutoff_hz``, in [0, 1] (chattering index).

    Method: resample ``x`` linearly onto a uniform grid at ``fs`` (default: 1 / median
    sample interval) spanning ``[t[0], t[-1]]``, remove the mean (the DC part, e.g. gravity
    torque, is not chattering), apply a Hann window (limits leakage from a non-integer
    number of periods), and sum ``|rfft|^2`` over the bins with ``f > cutoff_hz`` divided
    by the sum over all bins with ``f > 0``. A constant signal gives 0. Raises
    :class:`MetricError` when the cut-off is not below the Nyquist frequency or the series
    is shorter than 8 samples.
    """
    tt, xx = _series(t, x, "x")
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
        raise MetricError(f"cutoff_hz must be > 0, got {cutoff_hz!r}")
    rate = 1.0 / float(np.median(np.diff(tt))) if fs is None else float(fs)
    if not (math.isfinite(rate) and rate > 0.0):
        raise MetricError(f"sampling rate must be > 0, got {rate!r}")
    if cutoff_hz >= 0.5 * rate:
        raise MetricError(f"cut-off {cutoff_hz} Hz is not below the Nyquist {0.5 * rate} Hz")
    n = math.floor((tt[-1] - tt[0]) * rate) + 1
    if n < 8:
        raise MetricError(f"need at least 8 uniform samples for a spectrum, got {n}")
    grid = tt[0] + np.arange(n) / rate
    y = np.interp(grid, tt, xx)
    y = (y - np.mean(y)) * np.hanning(n)
    power = np.abs(np.fft.rfft(y)) ** 2
    freq = np.fft.rfftfreq(n, d=1.0 / rate)
    total = float(np.sum(power[freq > 0.0]))
    if total <= 1e-300:
        return 0.0
    return float(np.sum(power[freq > cutoff_hz])) / total


def saturation_fraction(
    tau: ArrayLike | None = None,
    limit: float | None = None,
    flags: ArrayLike | None = None,
    eps: float = 1e-9,
) -> float:
    """Fraction of samples at the torque limit, in [0, 1].

    Either ``flags`` (a boolean saturation series, e.g. ``tau != tau_raw``) or ``tau`` with
    ``limit``: a sample counts when ``|tau| >= limit - eps``.
    """
    if flags is not None:
        ff = np.asarray(flags, dtype=np.bool_)
        if ff.ndim != 1 or ff.size == 0:
            raise MetricError("flags must be a non-empty 1-D series")
        return float(np.mean(ff))
    if tau is None or limit is None:
        raise MetricError("give either flags, or tau and limit")
    uu = np.asarray(tau, dtype=np.float64)
    if uu.ndim != 1 or uu.size == 0:
        raise MetricError("tau must be a non-empty 1-D series")
    if not (math.isfinite(limit) and limit > 0.0):
        raise MetricError(f"limit must be > 0, got {limit!r}")
    return float(np.mean(np.abs(uu) >= limit - eps))


def saturation_flags(
    tau: ArrayLike, tau_raw: ArrayLike, offset: ArrayLike = 0.0
) -> npt.NDArray[np.bool_]:
    """Samples whose torque was clipped: ``|tau - (tau_raw + offset)| > 1e-9 (1 + |tau|)``.

    ``tau_raw`` is the law's unclipped torque and ``offset`` the bumpless offset added to it
    (the ``~/state`` columns ``tau``, ``tau_raw``, ``bumpless``).
    """
    uu = np.asarray(tau, dtype=np.float64)
    raw = np.asarray(tau_raw, dtype=np.float64) + np.asarray(offset, dtype=np.float64)
    return np.asarray(np.abs(uu - raw) > 1e-9 * (1.0 + np.abs(uu)), dtype=np.bool_)


def combined_rmse(per_joint: ArrayLike) -> float:
    """RMSE over both joints from the per-joint RMSEs: ``sqrt(mean(rmse_j^2))``.

    Over a common time base this is the time RMS of ``|e| / sqrt(n)``, the error vector's
    norm; one number per run for verdicts (docs/metrics.md).
    """
    vv = np.asarray(per_joint, dtype=np.float64)
    if vv.ndim != 1 or vv.size == 0:
        raise MetricError("need a non-empty 1-D series of per-joint RMSEs")
    return math.sqrt(float(np.mean(vv * vv)))


@dataclass(frozen=True)
class LoopTiming:
    """Loop timing of a ROS run from message stamps (seconds; fractions in [0, 1]).

    ``period_*``: intervals between consecutive command send times. ``latency_*``: command
    send time minus the stamp of the sample it answers (None when the two are on different
    clocks, e.g. lockstep sim time vs. wall time). ``late_fraction``: share of commands
    whose latency exceeds one nominal period. ``overrun_fraction``: share of intervals
    longer than 1.5 nominal periods. ``sample_period_*``: intervals between sample stamps.
    """

    n_commands: int
    nominal_period: float
    period_p50: float
    period_p99: float
    period_max: float
    overrun_fraction: float
    latency_p50: float | None
    latency_p99: float | None
    late_fraction: float | None
    sample_period_p50: float | None
    sample_period_p99: float | None

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return asdict(self)


def loop_timing(
    command_times_ns: ArrayLike,
    answered_stamps_ns: ArrayLike | None = None,
    sample_stamps_ns: ArrayLike | None = None,
    nominal_period_ns: int | None = None,
) -> LoopTiming:
    """Loop timing from integer-ns stamps (see :class:`LoopTiming`).

    ``command_times_ns``: send (publish) time of each command; ``answered_stamps_ns``: for
    each command the stamp of the sample it answers; ``sample_stamps_ns``: all sample
    stamps. ``nominal_period_ns`` defaults to the median command interval. Latency is
    reported only when every latency lies in [0, 10 s), i.e. both stamps share a clock.
    """
    c = np.asarray(command_times_ns, dtype=np.int64)
    if c.ndim != 1 or c.size < 3:
        raise MetricError(f"need at least 3 commands for loop timing, got {c.size}")
    c = np.sort(c)
    dt = np.diff(c).astype(np.float64) * 1e-9
    nominal = (
        float(np.median(dt)) if nominal_period_ns is None else float(nominal_period_ns) * 1e-9
    )
    if not nominal > 0.0:
        raise MetricError("nominal period must be > 0")
    lat_p50: float | None = None
    lat_p99: float | None = None
    late: float | None = None
    if answered_stamps_ns is not None:
        a = np.asarray(answered_stamps_ns, dtype=np.int64)
        raw = np.asarray(command_times_ns, dtype=np.int64)
        if a.shape != raw.shape:
            raise MetricError("answered_stamps_ns must match command_times_ns")
        lat = (raw - a).astype(np.float64) * 1e-9
        if lat.size and np.all(lat >= 0.0) and np.all(lat < 10.0):
            lat_p50 = float(np.percentile(lat, 50))
            lat_p99 = float(np.percentile(lat, 99))
            late = float(np.mean(lat > nominal))
    sp50: float | None = None
    sp99: float | None = None
    if sample_stamps_ns is not None:
        s = np.unique(np.asarray(sample_stamps_ns, dtype=np.int64))
        if s.size >= 2:
            sd = np.diff(s).astype(np.float64) * 1e-9
            sp50 = float(np.percentile(sd, 50))
            sp99 = float(np.percentile(sd, 99))
    return LoopTiming(
        n_commands=int(c.size),
        nominal_period=nominal,
        period_p50=float(np.percentile(dt, 50)),
        period_p99=float(np.percentile(dt, 99)),
        period_max=float(np.max(dt)),
        overrun_fraction=float(np.mean(dt > 1.5 * nominal)),
        latency_p50=lat_p50,
        latency_p99=lat_p99,
        late_fraction=late,
        sample_period_p50=sp50,
        sample_period_p99=sp99,
    )


#: Names of the per-joint metrics, in report order (keys of :func:`joint_metrics`).
ERROR_METRICS: tuple[str, ...] = ("rmse", "mae", "max_abs_error", "iae", "ise", "itae")
TORQUE_METRICS: tuple[str, ...] = (
    "rms_torque",
    "peak_torque",
    "effort",
    "tv_torque",
    "hf_power_share",
    "saturation_fraction",
)
METRIC_NAMES: tuple[str, ...] = ERROR_METRICS + TORQUE_METRICS
#: The two errors a run's error metrics can be of (docs/metrics.md, "True and measured").
ERROR_BASES: dict[str, str] = {
    "true": "q_d - q_true, the simulator's true angle",
    "meas": "q_d - q, the measured angle (a bag without the true state)",
}


def describe(name: str) -> str:
    """What metric ``name`` (one of :data:`METRIC_NAMES`) is, in one line: the first
    paragraph of its function's docstring without markup (what console legends print)."""
    if name not in METRIC_NAMES:
        raise KeyError(f"no metric {name!r}; metrics: {', '.join(METRIC_NAMES)}")
    doc = globals()[name].__doc__ or ""
    first = " ".join(doc.strip().split("\n\n")[0].split())
    return first.replace("``", "").removesuffix(".")


def error_metrics(t: ArrayLike, e: ArrayLike) -> dict[str, float]:
    """All of :data:`ERROR_METRICS` for one joint's error series."""
    return {
        "rmse": rmse(t, e),
        "mae": mae(t, e),
        "max_abs_error": max_abs_error(t, e),
        "iae": iae(t, e),
        "ise": ise(t, e),
        "itae": itae(t, e),
    }


def torque_metrics(
    t: ArrayLike,
    tau: ArrayLike,
    cutoff_hz: float = HF_CUTOFF_HZ,
    limit: float | None = None,
    flags: ArrayLike | None = None,
) -> dict[str, float | None]:
    """All of :data:`TORQUE_METRICS` for one joint's torque series.

    ``hf_power_share`` is None when the series is too short or too slowly sampled for the
    cut-off; ``saturation_fraction`` is None without ``flags`` or ``limit``.
    """
    out: dict[str, float | None] = {
        "rms_torque": rms_torque(t, tau),
        "peak_torque": peak_torque(t, tau),
        "effort": effort(t, tau),
        "tv_torque": tv_torque(t, tau),
    }
    try:
        out["hf_power_share"] = hf_power_share(t, tau, cutoff_hz)
    except MetricError:
        out["hf_power_share"] = None
    if flags is not None or limit is not None:
        out["saturation_fraction"] = saturation_fraction(tau=tau, limit=limit, flags=flags)
    else:
        out["saturation_fraction"] = None
    return out


# --- tracking error per trajectory segment -------------------------------------------------

#: Goal outcomes of :func:`goal_outcome`.
GOAL_REACHED, GOAL_MISSED, GOAL_REPLACED, GOAL_UNKNOWN = (
    "reached",
    "missed",
    "replaced",
    "not recorded",
)


@dataclass(frozen=True)
class TrajectoryWindow:
    """One accepted trajectory on a run's time base (s): its knots ``t0, t0 + time[0], ...,
    t_end`` (segment ``k`` runs from ``knots[k]`` to ``knots[k + 1]``), when the next
    trajectory or an abort ended it (``end``; None: nothing did within the run) and the
    tolerances in force (rad, rad, s; a tolerance of 0 is not checked)."""

    index: int
    knots: tuple[float, ...]
    end: float | None
    path_tolerance: tuple[float, float]
    goal_tolerance: tuple[float, float]
    goal_time: float

    def __post_init__(self) -> None:
        k = self.knots
        if len(k) < 2 or not all(math.isfinite(x) for x in k):
            raise MetricError(f"trajectory {self.index}: needs 2 or more finite knots, got {k}")
        if any(b <= a for a, b in pairwise(k)):
            raise MetricError(f"trajectory {self.index}: knots must increase, got {k}")

    @property
    def t_end(self) -> float:
        """Time of the last point."""
        return self.knots[-1]


@dataclass(frozen=True)
class SegmentError:
    """The tracking error over one segment ``[t_start, t_to]`` of a trajectory (samples at
    both ends included; ``t_to`` is ``t_end`` unless the trajectory was replaced inside the
    segment, ``cut``). ``rmse`` is the time RMS (:func:`rmse`), ``max_abs`` the largest
    ``|e|``, per joint; ``path_violated`` is None when no path tolerance is checked, else
    whether ``|e|`` exceeded a checked joint's tolerance at a sample."""

    trajectory: int
    segment: int
    t_start: float
    t_end: float
    t_to: float
    cut: bool
    n_samples: int
    rmse: tuple[float, float] | None
    max_abs: tuple[float, float] | None
    path_violated: bool | None


def _joint_pair(values: list[float]) -> tuple[float, float]:
    return float(values[0]), float(values[1])


def segment_errors(t: ArrayLike, e: ArrayLike, traj: TrajectoryWindow) -> list[SegmentError]:
    """:class:`SegmentError` of every segment of ``traj`` that started before it ended, from
    the error ``e`` (shape ``(n, 2)``) at the strictly increasing sample times ``t``. A
    segment with fewer than 2 samples has no RMSE and no maximum (None)."""
    tt = np.asarray(t, dtype=np.float64)
    ee = np.asarray(e, dtype=np.float64)
    if tt.ndim != 1 or ee.shape != (tt.size, 2):
        raise MetricError(f"t must be 1-D and e (n, 2), got shapes {tt.shape} and {ee.shape}")
    tol = traj.path_tolerance
    checked = [j for j in range(2) if tol[j] > 0.0]
    out: list[SegmentError] = []
    stop = traj.end if traj.end is not None else math.inf
    for k, (a, b) in enumerate(pairwise(traj.knots)):
        if a >= stop:
            break
        to = min(b, stop)
        m = (tt >= a) & (tt <= to)
        n = int(np.count_nonzero(m))
        rms = peak = None
        violated: bool | None = None
        if n >= 2:
            ts, es = tt[m], ee[m]
            rms = _joint_pair([rmse(ts, es[:, j]) for j in range(2)])
            peak = _joint_pair([max_abs_error(ts, es[:, j]) for j in range(2)])
        if checked:
            sel = np.abs(ee[m])
            violated = bool(any(np.any(sel[:, j] > tol[j]) for j in checked))
        out.append(SegmentError(traj.index, k, a, b, to, to < b, n, rms, peak, violated))
    return out


def goal_outcome(t: ArrayLike, e: ArrayLike, traj: TrajectoryWindow) -> tuple[str, float | None]:
    """Whether ``traj`` reached its goal: the first sample at or after ``t_end`` with every
    checked joint's ``|e|`` within ``goal_tolerance`` (:data:`GOAL_REACHED`, its time), as
    the controller's monitor judges it, by ``t_end + goal_time``; :data:`GOAL_MISSED` if no
    sample was within it by then; :data:`GOAL_REPLACED` if the trajectory ended before it
    was decided; :data:`GOAL_UNKNOWN` if the samples end first."""
    tt = np.asarray(t, dtype=np.float64)
    ee = np.abs(np.asarray(e, dtype=np.float64))
    deadline = traj.t_end + traj.goal_time
    stop = traj.end if traj.end is not None else math.inf
    tol = traj.goal_tolerance
    for i in np.flatnonzero(tt >= traj.t_end):
        ti = float(tt[i])
        if ti >= stop:
            return GOAL_REPLACED, None
        if all(tol[j] <= 0.0 or ee[i, j] <= tol[j] for j in range(2)):
            return GOAL_REACHED, ti
        if ti > deadline:
            return GOAL_MISSED, None
    if stop <= traj.t_end:
        return GOAL_REPLACED, None
    return GOAL_UNKNOWN, None
