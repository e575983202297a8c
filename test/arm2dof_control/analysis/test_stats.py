"""Intervals against scipy's Student t, and the rules for calling a difference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm2dof_control.analysis import stats


@pytest.mark.parametrize("df", [1, 2, 3, 5, 7, 10, 30, 200])
@pytest.mark.parametrize("p", [0.6, 0.9, 0.975, 0.995])
def test_t_quantile_matches_scipy(df: int, p: float) -> None:
    scipy_stats = pytest.importorskip("scipy.stats")
    assert stats.t_quantile(p, df) == pytest.approx(scipy_stats.t.ppf(p, df), rel=1e-9)
    assert stats.t_quantile(1 - p, df) == pytest.approx(-scipy_stats.t.ppf(p, df), rel=1e-9)
    assert stats.t_cdf(scipy_stats.t.ppf(p, df), df) == pytest.approx(p, abs=1e-12)


def test_mean_ci_of_known_values() -> None:
    v = [1.0, 2.0, 3.0, 4.0]
    ci = stats.mean_ci(v)
    half = stats.t_quantile(0.975, 3) * np.std(v, ddof=1) / 2.0
    assert (ci.mean, ci.n, ci.n_missing) == (2.5, 4, 0)
    assert ci.low == pytest.approx(2.5 - half) and ci.high == pytest.approx(2.5 + half)
    assert half == pytest.approx(3.182446305284263 * 1.2909944487358056 / 2.0)
    with_nan = stats.mean_ci([*v, math.nan])
    assert with_nan.n_missing == 1 and with_nan.mean == 2.5
    assert math.isnan(stats.mean_ci([1.0]).low) and math.isnan(stats.mean_ci([]).mean)


def test_coverage_of_the_interval_is_95_percent() -> None:
    rng = np.random.default_rng(3)
    hits = 0
    trials = 4000
    for _ in range(trials):
        ci = stats.mean_ci(rng.normal(1.0, 2.0, 8))
        hits += ci.low <= 1.0 <= ci.high
    assert abs(hits / trials - 0.95) < 0.012  # 3.5 binomial standard errors


def test_a_difference_is_called_only_when_the_paired_interval_excludes_zero() -> None:
    rng = np.random.default_rng(4)
    base = rng.normal(10.0, 1.0, 8)  # seed-to-seed spread shared by both laws
    noise = rng.normal(0.0, 0.01, 8)
    assert stats.compare(base - 0.1 + noise, base).verdict == "lower"
    assert stats.compare(base + 0.1 + noise, base).verdict == "higher"
    same = stats.compare(base + noise, base)
    assert same.verdict == stats.WITHIN_NOISE and same.difference.low < 0 < same.difference.high
    # Unpaired intervals overlap heavily here; the paired one still separates.
    c = stats.compare(base - 0.1 + noise, base)
    assert c.a.high > c.b.low and c.difference.high < 0


def test_a_diverged_run_counts_as_the_worse_side() -> None:
    a = [1.0, 2.0, math.nan, 1.5]
    b = [1.1, 2.1, 1.0, 1.4]
    assert stats.compare(a, b).verdict == "higher"
    assert stats.compare(b, a).verdict == "lower"
    assert stats.compare([math.nan, 1.0], [1.0, math.nan]).verdict == "undecided"


def test_ratio_interval() -> None:
    r = stats.ratio_ci([1.0, 2.0, 3.0], [2.0, 4.0, 6.0])
    assert r.mean == pytest.approx(0.5) and r.low == pytest.approx(0.5)
    assert stats.Interval(0.5, 0.4, 0.6, 8).text(1e3) == "500 [400, 600]"
