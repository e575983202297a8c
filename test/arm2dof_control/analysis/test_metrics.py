"""Metrics on signals with known answers; tolerances follow from the trapezoid rule's error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm2dof_control.analysis import metrics as m

A = 0.03  # rad, error amplitude
F = 2.0  # Hz
W = 2.0 * math.pi * F
DT = 1e-3  # s
T = 3.0  # s: 6 whole periods


def _sine(dt: float = DT, total: float = T) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(total / dt) + 1) * dt
    return t, A * np.sin(W * t)


def test_sine_error_rmse_is_amplitude_over_sqrt2() -> None:
    t, e = _sine()
    # sin^2 over whole periods: the trapezoid rule is exact up to rounding.
    assert m.rmse(t, e) == pytest.approx(A / math.sqrt(2.0), rel=1e-9)
    assert m.ise(t, e) == pytest.approx(A * A * T / 2.0, rel=1e-9)


@pytest.mark.parametrize("dt", [1e-3, 1.25e-3, 2e-3])
def test_rmse_of_a_part_period_sine_is_exact_within_the_trapezoid_bound(dt: float) -> None:
    t = np.arange(round(1.3 / dt) + 1) * dt  # 2.6 periods: the tail is no whole period
    e = A * np.sin(W * t)
    span = float(t[-1])
    exact = A * math.sqrt(0.5 - math.sin(2.0 * W * span) / (4.0 * W * span))
    # Trapezoid rule on e^2 (|(e^2)''| <= 2 A^2 w^2): |mean-square error| <= dt^2 A^2 w^2 / 6,
    # and d(rmse) = d(mean square) / (2 rmse).
    tol = dt**2 * A * A * W * W / 6.0 / (2.0 * exact)
    assert m.rmse(t, e) == pytest.approx(exact, abs=tol)
    assert abs(exact - A / math.sqrt(2.0)) > 10.0 * tol  # the tail really matters here


def test_sine_error_mae_and_iae_match_2a_over_pi() -> None:
    t, e = _sine()
    # |sin| has a kink at each zero crossing: the trapezoid rule errs by at most
    # A w dt^2 (1/4 + 1/6) per crossing (kink + Euler-Maclaurin end terms of each arc).
    crossings = 2 * F * T
    tol = crossings * A * W * DT**2
    assert m.iae(t, e) == pytest.approx(2.0 * A * T / math.pi, abs=tol)
    assert m.mae(t, e) == pytest.approx(2.0 * A / math.pi, abs=tol / T)
    assert m.max_abs_error(t, e) == pytest.approx(A, abs=A * (W * DT) ** 2 / 2.0)


def test_itae_of_constant_is_c_t_squared_over_2() -> None:
    t = np.linspace(5.0, 7.0, 201)  # time weight counts from the first sample
    c = -0.2
    assert m.itae(t, np.full_like(t, c)) == pytest.approx(abs(c) * 2.0**2 / 2.0, rel=1e-12)


def test_total_variation_of_a_sine_is_4af_per_second() -> None:
    t, e = _sine()
    # Sampling can miss each extremum by at most A (w dt)^2 / 2; there are 2 F T extrema.
    tol = 2.0 * F * T * A * (W * DT) ** 2 / 2.0 / T
    assert m.tv_torque(t, e) == pytest.approx(4.0 * A * F, abs=tol)


def test_torque_rms_peak_and_effort_of_offset_sine() -> None:
    t = np.arange(2001) * DT  # 2 s = 4 periods
    tau = 1.5 + 0.5 * np.sin(W * t)
    assert m.rms_torque(t, tau) == pytest.approx(math.sqrt(1.5**2 + 0.5**2 / 2.0), rel=1e-9)
    assert m.effort(t, tau) == pytest.approx((1.5**2 + 0.5**2 / 2.0) * 2.0, rel=1e-9)
    assert m.peak_torque(t, tau) == pytest.approx(2.0, abs=0.5 * (W * DT) ** 2)


def test_uneven_stamps_are_time_weighted() -> None:
    rng = np.random.default_rng(3)
    steps = rng.uniform(0.5e-3, 1.5e-3, size=4000)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    e = A * np.sin(W * t)
    h = steps.max()
    span = t[-1] - t[0]
    # Trapezoid error on sin^2 (second derivative <= 2 A^2 w^2): <= span h^2 A^2 w^2 / 6,
    # plus the part-period tail, whose mean-square differs from A^2/2 by <= A^2/(2 w span).
    exact_ise = A * A * (span / 2.0 - math.sin(2.0 * W * span) / (4.0 * W))
    tol = span * h**2 * A**2 * W**2 / 6.0
    assert m.ise(t, e) == pytest.approx(exact_ise, abs=tol)
    # rmse = sqrt(ise / span): d(rmse) = d(ise) / (2 span rmse).
    exact_rmse = math.sqrt(exact_ise / span)
    assert m.rmse(t, e) == pytest.approx(exact_rmse, abs=tol / (2.0 * span * exact_rmse))


def test_dense_and_sparse_halves_weigh_by_duration_not_count() -> None:
    # 0 for one second sampled at 1 kHz, then 1 for one second sampled at 10 Hz.
    t1 = np.arange(1000) * 1e-3
    t2 = 1.0 + np.arange(11) * 0.1
    t = np.concatenate([t1, t2])
    e = np.concatenate([np.zeros(1000), np.ones(11)])
    # The one ramp interval (0.999 .. 1.0 s) adds 1e-3 / 2 to both trapezoids (e = e^2 here).
    assert m.iae(t, e) == pytest.approx(1.0 + 0.5e-3, rel=1e-12)
    assert m.mae(t, e) == pytest.approx((1.0 + 0.5e-3) / 2.0, rel=1e-12)
    assert m.rmse(t, e) == pytest.approx(math.sqrt((1.0 + 0.5e-3) / 2.0), rel=1e-12)
    assert float(np.mean(e)) < 0.02  # the sample mean would call this almost error-free


def test_pure_5hz_sine_has_no_power_above_20hz_and_50hz_has_all() -> None:
    t = np.arange(2000) * DT
    assert m.hf_power_share(t, 3.0 + np.sin(2 * math.pi * 5.0 * t)) < 1e-4
    assert m.hf_power_share(t, 3.0 + np.sin(2 * math.pi * 50.0 * t)) > 1.0 - 1e-4


def test_hf_share_of_a_mix_is_its_power_ratio() -> None:
    t = np.arange(4000) * DT
    x = np.sin(2 * math.pi * 5.0 * t) + 0.5 * np.sin(2 * math.pi * 80.0 * t)
    # Power 1/2 at 5 Hz and 1/8 at 80 Hz: share 0.2; Hann leakage across 20 Hz is < 1e-4.
    assert m.hf_power_share(t, x, cutoff_hz=20.0) == pytest.approx(0.2, abs=1e-3)
    assert m.hf_power_share(t, np.full_like(t, 4.0)) == 0.0


def test_hf_share_resamples_uneven_stamps() -> None:
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, size=3000))
    assert m.hf_power_share(t, np.sin(2 * math.pi * 50.0 * t)) > 0.99
    assert m.hf_power_share(t, np.sin(2 * math.pi * 5.0 * t)) < 1e-3


def test_hf_share_refuses_cutoff_above_nyquist() -> None:
    t = np.arange(100) * 0.05  # 20 Hz sampling, Nyquist 10 Hz
    with pytest.raises(m.MetricError, match="Nyquist"):
        m.hf_power_share(t, np.sin(t), cutoff_hz=20.0)


@pytest.mark.parametrize(
    ("t", "x", "match"),
    [
        ([], [], "at least 2"),
        ([0.0], [1.0], "at least 2"),
        ([0.0, 1.0, 2.0], [1.0, 2.0], "samples"),
        ([0.0, 1.0, 1.0], [1.0, 2.0, 3.0], "increasing"),
        ([0.0, 2.0, 1.0], [1.0, 2.0, 3.0], "increasing"),
        ([0.0, 1.0, 2.0], [1.0, float("nan"), 3.0], "NaN"),
        ([[0.0, 1.0]], [[1.0, 2.0]], "1-D"),
    ],
)
def test_bad_input_raises_a_clear_error(t: list, x: list, match: str) -> None:
    for fn in (m.rmse, m.mae, m.iae, m.ise, m.itae, m.max_abs_error, m.tv_torque, m.effort):
        with pytest.raises(m.MetricError, match=match):
            fn(t, x)


def test_window_excludes_the_transient() -> None:
    t = np.arange(11) * 0.1
    mask = m.window(t, transient=0.5)
    assert t[mask][0] == pytest.approx(0.5)
    assert int(mask.sum()) == 6
    with pytest.raises(m.MetricError):
        m.window(t, transient=-1.0)


def test_saturation_fraction_from_limit_and_from_flags() -> None:
    tau = np.array([0.0, 5.0, -5.0, 4.9, 5.0 - 1e-12])
    assert m.saturation_fraction(tau=tau, limit=5.0) == pytest.approx(3 / 5)
    assert m.saturation_fraction(flags=[True, False, False, False]) == pytest.approx(0.25)
    with pytest.raises(m.MetricError):
        m.saturation_fraction(tau=tau)


def test_loop_timing_from_stamps() -> None:
    period = 1_250_000
    n = 1000
    samples = np.arange(n, dtype=np.int64) * period
    sent = samples + 200_000  # 0.2 ms latency
    sent[::100] += 1_200_000  # 10 commands answered late: 1.4 ms > one period
    lt = m.loop_timing(sent, samples, samples, nominal_period_ns=period)
    assert lt.n_commands == n
    assert lt.latency_p50 == pytest.approx(0.2e-3, abs=1e-12)
    assert lt.late_fraction == pytest.approx(10 / n)
    assert lt.period_p50 == pytest.approx(1.25e-3, abs=1e-12)
    assert lt.period_max == pytest.approx(1.25e-3 + 1.2e-3, abs=1e-12)
    assert lt.sample_period_p50 == pytest.approx(1.25e-3, abs=1e-12)


def test_loop_timing_drops_latency_across_clocks() -> None:
    samples = np.arange(10, dtype=np.int64) * 1_000_000  # sim time from 0
    sent = 1_700_000_000_000_000_000 + samples  # wall clock
    lt = m.loop_timing(sent, samples)
    assert lt.latency_p50 is None and lt.late_fraction is None
    assert lt.period_p50 == pytest.approx(1e-3)
    with pytest.raises(m.MetricError):
        m.loop_timing([1, 2])


def test_describe_gives_each_metric_its_docstring_line() -> None:
    for name in m.METRIC_NAMES:
        text = m.describe(name)
        assert text and "\n" not in text and "``" not in text and not text.endswith(".")
        assert text.split()[0].lower() in " ".join(getattr(m, name).__doc__.split()).lower()
    assert m.describe("tv_torque").startswith("Total variation of the torque per second")
    with pytest.raises(KeyError, match="no metric 'loop_timing'"):
        m.describe("loop_timing")
