"""Seeds and spread: means, 95% confidence intervals and when a difference is called.

Pure (numpy and math only; docs/metrics.md, "Seeds and intervals"). A study cell runs the
same scenario with N disturbance seeds (default 8) per law; the seeds are the same for
every law, so two laws are compared seed by seed (paired):

- :func:`mean_ci`: mean and the Student-t interval ``mean +- t(0.975, n - 1) s / sqrt(n)``;
- :func:`compare`: the interval of the mean paired difference ``a_k - b_k``; a difference
  is called (``lower`` / ``higher``) only when that interval excludes 0, otherwise the
  verdict is ``within noise``;
- :func:`ratio_ci`: the interval of the mean paired ratio ``a_k / b_k`` (for "much better").

Non-finite values (a run that diverged, or a window too short) are not averaged: they are
counted in ``n_missing`` and make a comparison ``undecided`` unless they are on one side
only (then that side is the worse one, see :func:`compare`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Confidence level of every interval.
LEVEL = 0.95
#: Default number of seeds per study cell.
DEFAULT_SEEDS = 8
WITHIN_NOISE = "within noise"


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the regularized incomplete beta (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """Regularized incomplete beta ``I_x(a, b)``."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
    bt = math.exp(lbt + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return bt * _betacf(a, b, x) / a
    return 1.0 - bt * _betacf(b, a, 1.0 - x) / b


def t_cdf(x: float, df: float) -> float:
    """CDF of Student's t with ``df`` degrees of freedom."""
    tail = 0.5 * _betainc(0.5 * df, 0.5, df / (df + x * x))
    return 1.0 - tail if x > 0.0 else tail


def t_quantile(p: float, df: float) -> float:
    """Inverse of :func:`t_cdf` (bisection to 1e-12), ``0 < p < 1``."""
    if not (0.0 < p < 1.0 and df > 0.0):
        raise ValueError(f"need 0 < p < 1 and df > 0, got p={p!r}, df={df!r}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class Interval:
    """Mean of the finite values and its two-sided interval (NaN with fewer than 2)."""

    mean: float
    low: float
    high: float
    n: int
    n_missing: int = 0
    level: float = LEVEL

    @property
    def half_width(self) -> float:
        """Half the interval's width."""
        return 0.5 * (self.high - self.low)

    def text(self, scale: float = 1.0, digits: int = 3) -> str:
        """``mean [low, high]`` times ``scale``, e.g. for mrad."""
        if not math.isfinite(self.mean):
            return "n/a"
        f = f"{{:.{digits}g}}"
        return (
            f"{f.format(self.mean * scale)} [{f.format(self.low * scale)}, "
            f"{f.format(self.high * scale)}]"
        )


def mean_ci(values: Sequence[float] | np.ndarray, level: float = LEVEL) -> Interval:
    """Mean and Student-t interval of the finite ``values`` (module docstring)."""
    v = np.asarray(values, dtype=np.float64)
    ok = v[np.isfinite(v)]
    missing = int(v.size - ok.size)
    n = int(ok.size)
    if n == 0:
        return Interval(math.nan, math.nan, math.nan, 0, missing, level)
    m = float(np.mean(ok))
    if n < 2:
        return Interval(m, math.nan, math.nan, n, missing, level)
    half = t_quantile(0.5 + 0.5 * level, n - 1) * float(np.std(ok, ddof=1)) / math.sqrt(n)
    return Interval(m, m - half, m + half, n, missing, level)


@dataclass(frozen=True)
class Comparison:
    """``a`` against ``b`` seed by seed: the difference's interval and the verdict."""

    a: Interval
    b: Interval
    difference: Interval
    verdict: str  # "lower" (a < b), "higher" (a > b), WITHIN_NOISE, or "undecided"


def _paired(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired values need equal 1-D shapes, got {a.shape} and {b.shape}")
    return a, b


def compare(
    a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, level: float = LEVEL
) -> Comparison:
    """Is ``a`` lower or higher than ``b``? Paired by index (same seed), see the module
    docstring. A value non-finite on one side only counts as that side being worse (a
    diverged run); non-finite on both sides drops the pair."""
    av, bv = _paired(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    fa, fb = np.isfinite(av), np.isfinite(bv)
    ia, ib = mean_ci(av, level), mean_ci(bv, level)
    a_lost, b_lost = int(np.sum(~fa & fb)), int(np.sum(fa & ~fb))
    both = fa & fb
    diff = mean_ci(av[both] - bv[both], level)
    if a_lost or b_lost:
        # A run that diverged (no finite metric) is worse than any finished one.
        if b_lost and not a_lost:
            verdict = "lower"
        elif a_lost and not b_lost:
            verdict = "higher"
        else:
            verdict = "undecided"
        return Comparison(ia, ib, diff, verdict)
    if diff.n < 2 or not math.isfinite(diff.low):
        verdict = "undecided"
    elif diff.high < 0.0:
        verdict = "lower"
    elif diff.low > 0.0:
        verdict = "higher"
    else:
        verdict = WITHIN_NOISE
    return Comparison(ia, ib, diff, verdict)


def ratio_ci(
    a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, level: float = LEVEL
) -> Interval:
    """Mean and interval of the paired ratios ``a_k / b_k`` (finite pairs with b_k > 0)."""
    av, bv = _paired(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    ok = np.isfinite(av) & np.isfinite(bv) & (bv > 0.0)
    r = np.full(av.shape, math.nan)
    r[ok] = av[ok] / bv[ok]
    return mean_ci(r, level)
