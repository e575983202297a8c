"""The offline engine: the loop contract, determinism, convergence, sub-step independence."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from arm2dof_control.core.controller import Controller, ControllerConfig
from arm2dof_control.core.estimator import SensorParams, hall_step
from arm2dof_control.core.laws import SwitchFunction, Switching, law_id
from arm2dof_control.core.reference import Hold
from arm2dof_control.ros_interface import STATE_LABELS
from arm2dof_sim.offline.engine import (
    RunResult,
    Scenario,
    ScenarioError,
    compare,
    default_law_config,
    default_scenario,
    metrics,
    run,
)
from arm2dof_sim.plant import DisturbanceParams, FrictionParams, PlantParams, default_arm
from arm2dof_sim.simulator import SimConfig, Simulator

HALL = hall_step(100.0)
IDEAL = SensorParams(quantise=False, filter_velocity=False)


def test_run_follows_the_documented_loop_exactly() -> None:
    # The ROS lockstep mode replicates this loop; any change of arithmetic shows up here.
    sc = default_scenario("hnismc", duration=0.1)
    res = run(sc)
    sim, ctrl = Simulator(sc.sim), Controller(sc.controller)
    taus = []
    for j in range(sc.n_ticks):
        t_ns = j * sc.control_period_ns
        sim.advance_to(t_ns)
        s = sim.latest_sample()
        step = ctrl.step((s.stamp_ns - 0) * 1e-9, s.q, s.qd)
        sim.set_torque_command(step.tau, t_ns)
        taus.append(step.tau)
    assert np.array_equal(res.tau, np.array(taus))
    assert res.t.shape == (81,) and res.state.shape == (81, len(STATE_LABELS))
    assert np.array_equal(res.t, np.arange(81) * 1_250_000 * 1e-9)
    # The law's time is the stamp of the latest 1 ms sample.
    stamps_ns = (np.arange(81) * 1_250_000 // 1_000_000) * 1_000_000
    assert np.array_equal(res.stamp, stamps_ns * 1e-9)
    assert np.array_equal(res.state[:, STATE_LABELS.index("tau1")], res.tau[:, 0])


def test_same_scenario_gives_identical_arrays() -> None:
    sc = default_scenario("nismc", "b", duration=1.0)
    a, b = run(sc), run(sc)
    for name, arr in a.arrays().items():
        assert np.array_equal(arr, b.arrays()[name]), name


@pytest.mark.parametrize("compiled", [True, False])
def test_progress_runs_in_chunks_and_gives_the_same_arrays_bit_for_bit(
    compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    from arm2dof_sim.offline import engine

    if compiled and not engine.compiled_available(default_scenario("smc")):
        pytest.skip("numba is not available")
    sc = default_scenario("hnismc", "b", duration=0.5)  # 401 ticks
    whole = run(sc, compiled=compiled)
    monkeypatch.setattr(engine, "PROGRESS_TICKS", 150)
    calls: list[tuple[int, int]] = []
    chunked = run(sc, compiled=compiled, progress=lambda done, n: calls.append((done, n)))
    assert calls == [(150, 401), (300, 401), (401, 401)]
    for name, arr in whole.arrays().items():
        other = chunked.arrays()[name]
        assert arr.dtype == other.dtype and arr.tobytes() == other.tobytes(), name


def _nominal(law: str, reading: str, sensors: SensorParams, duration: float) -> RunResult:
    """Nominal plant (= the controller's model), no friction or disturbance, 0.1 rad off."""
    plant = PlantParams(arm=default_arm(), friction=FrictionParams.none())
    sim = SimConfig(plant=plant, sensors=sensors, q0=(0.1, -0.1))
    sc = default_scenario(law, reading, duration=duration, sim=sim)
    return run(replace(sc, controller=replace(sc.controller, reference=Hold((0.0, 0.0)))))


@pytest.mark.parametrize(("law", "reading"), [("smc", "a"), ("nismc", "b"), ("hnismc", "b")])
def test_closed_loop_converges_to_the_hall_resolution_on_the_nominal_plant(
    law: str, reading: str
) -> None:
    res = _nominal(law, reading, SensorParams(), 3.0)
    e = np.abs(res.error())
    # From 0.1 rad to within 1.5 Hall steps (1.96 mrad): what the sensor can resolve.
    assert e[-400:].max() < 1.5 * HALL
    assert np.all(e <= 0.1 + 1e-3)  # no overshoot beyond the start


@pytest.mark.parametrize("law", ["nismc", "hnismc"])
def test_reading_a_converges_along_its_slow_sliding_dynamics(law: str) -> None:
    # On the nominal plant reading (a) gives e'' + beta e' + alpha e + Gamma sw(e) = 0 with
    # beta = 800: after a ~5 ms fast mode, beta e' = -(alpha e + Gamma), so from e0 = 0.1:
    # |e|(t) = (|e0| + Gamma/alpha) exp(-alpha t / beta) - Gamma/alpha (docs/errata.md, E5).
    res = _nominal(law, "a", IDEAL, 3.0)
    alpha, beta, gamma = 50.0, 800.0, 10.0
    predicted = (0.1 + gamma / alpha) * np.exp(-alpha * res.stamp / beta) - gamma / alpha
    e = res.error()
    late = res.stamp > 0.05
    # 1 mrad: the current loop (~1 ms) and the 1.25 ms period lag the ideal sliding motion
    # of speed ~0.02 rad/s by a few ms, i.e. by < 0.1 mrad; xi terms (HNISMC) shift Gamma by
    # 0.5%, i.e. by < 0.2 mrad over 3 s.
    assert np.abs(e[late, 0] + predicted[late]).max() < 1e-3  # e0 = -0.1 (q0 = 0.1)
    assert np.abs(e[late, 1] - predicted[late]).max() < 1e-3


def test_reading_a_stays_bounded_with_hall_sensing() -> None:
    res = _nominal("nismc", "a", SensorParams(), 3.0)
    e = np.abs(res.error())
    assert np.all(np.isfinite(e)) and e.max() < 0.11
    assert e[-400:].max() < 0.08  # still on its way down (slow pole), not diverging


def test_law_switch_events_are_applied_at_the_right_tick() -> None:
    sc = default_scenario("smc", duration=1.0)
    other = ControllerConfig(
        law=default_law_config("nismc", "b", sc.controller.law.model),
        reference=sc.controller.reference,
        drives=sc.controller.drives,
    )
    res = run(replace(sc, events=((0.5, other),)))
    k = int(np.argmax(res.t >= 0.5))
    assert np.all(res.law_id[:k] == law_id("smc")) and np.all(res.law_id[k:] == law_id("nismc"))
    switches = res.state[:, STATE_LABELS.index("switch_count")]
    assert switches[k - 1] == 0 and switches[k] == 1
    # Bumpless: the step across the switch is no larger than the usual tick-to-tick change.
    jump = np.abs(res.tau[k] - res.tau[k - 1])
    typical = np.percentile(np.abs(np.diff(res.tau[: k - 1], axis=0)), 99, axis=0)
    assert np.all(jump <= typical + 1e-9)


def _halved(sc: Scenario) -> tuple[RunResult, RunResult]:
    return run(sc), run(replace(sc, sim=replace(sc.sim, substep_ns=25_000)))


@pytest.mark.slow
def test_halving_the_sub_step_leaves_a_smooth_closed_loop_unchanged() -> None:
    # Ideal encoder and tanh switching make the closed loop a smooth function of the state,
    # so the difference is integration error only: O(h) from holding speed (back-EMF) and
    # torque over a sub-step (measured 7e-7 rad). Tolerance: 1% of one Hall step.
    sc = default_scenario("smc")
    law = replace(
        sc.controller.law,
        switching=Switching(function=SwitchFunction.TANH, boundary_layer=(0.01, 0.01)),
    )
    sc = replace(
        sc,
        controller=replace(sc.controller, law=law),
        sim=replace(sc.sim, sensors=SensorParams(quantise=False)),
    )
    a, b = _halved(sc)
    assert np.abs(a.q_true - b.q_true).max() < 0.01 * HALL


@pytest.mark.slow
def test_halving_the_sub_step_leaves_the_default_metrics_unchanged() -> None:
    # With sign switching on Hall-quantised angles one Hall state's difference flips the
    # reaching term, so trajectories decorrelate at the tick level and only statistics
    # converge. Changing the disturbance seed alone moves the RMSE by 0.8% (joint 1) and
    # 4.3% (joint 2) across seeds 1-4; the sub-step effect must stay within 10%, about twice
    # that spread (measured: 0.4% and 3%).
    a, b = _halved(default_scenario("smc"))
    for ma, mb in zip(metrics(a), metrics(b), strict=True):
        assert mb.rmse_true == pytest.approx(ma.rmse_true, rel=0.10)
    assert np.abs(a.q_true - b.q_true).max() < 3 * HALL


def _with_error(res: RunResult, stamp: np.ndarray, e_true: np.ndarray) -> RunResult:
    """``res`` with its rows replaced by ``stamp``, q_d = 0, true error ``e_true`` (both
    joints) and a measured error of twice that."""
    zeros = np.zeros((stamp.size, 2))
    e = np.column_stack([e_true, e_true])
    return replace(res, t=stamp, stamp=stamp, q_d=zeros, q_true=-e, q=-2.0 * e)


def test_metrics_of_a_cosine_error_are_the_time_rms_a_over_sqrt2() -> None:
    res = run(default_scenario("smc", duration=0.01))
    a, w, dt = 0.01, 2.0 * math.pi * 2.0, 1.25e-3
    stamp = np.arange(801) * dt  # 1 s: two whole periods, e = +-a at both ends
    rows = metrics(_with_error(res, stamp, a * np.cos(w * stamp)))
    # Trapezoid rule on e^2 (|(e^2)''| <= 2 a^2 w^2): relative RMSE error <= (w dt)^2 / 6.
    # A sample mean would count the two end points fully: + 1 / (2 * 801), 15x that.
    tol = (w * dt) ** 2 / 6.0
    sample_mean_rms = math.sqrt(np.mean((a * np.cos(w * stamp)) ** 2))
    assert abs(sample_mean_rms / (a / math.sqrt(2.0)) - 1.0) > 10.0 * tol
    for r in rows:
        assert r.rmse_true == pytest.approx(a / math.sqrt(2.0), rel=tol)
        assert r.rmse_measured == pytest.approx(2.0 * a / math.sqrt(2.0), rel=tol)
        assert r.max_true == pytest.approx(a, rel=1e-12)
        assert r.max_measured == pytest.approx(2.0 * a, rel=1e-12)


def test_metrics_weigh_time_not_ticks_and_count_a_repeated_sample_once() -> None:
    res = run(default_scenario("smc", duration=0.01))
    # 1 s of zero error sampled every ms, then 1 s of 0.01 rad every 100 ms; each sample
    # appears twice, as when the control period is shorter than the sensor period.
    stamp = np.concatenate([np.arange(1000) * 1e-3, 1.0 + np.arange(11) * 0.1])
    e = np.concatenate([np.zeros(1000), np.full(11, 0.01)])
    twice = _with_error(res, np.repeat(stamp, 2), np.repeat(e, 2))
    # Trapezoid: e^2 integrates to 1e-4 (1 + 0.5e-3) over 2 s (one 1 ms ramp interval).
    expected = math.sqrt(1e-4 * (1.0 + 0.5e-3) / 2.0)
    for r in metrics(twice):
        assert r.rmse_true == pytest.approx(expected, rel=1e-12)  # sample mean: 0.0010 rad
        assert r.max_true == 0.01


def test_compare_runs_each_law_of_the_factory() -> None:
    rows = compare(["smc", "nismc"], lambda law: default_scenario(law, duration=0.05))
    assert [(r.law, r.joint) for r in rows] == [
        ("smc", 1),
        ("smc", 2),
        ("nismc (a)", 1),
        ("nismc (a)", 2),
    ]
    assert all(r.rmse_true <= r.max_true and math.isfinite(r.rmse_measured) for r in rows)


def test_metrics_after_the_transient_window_and_every_metric_by_name() -> None:
    from arm2dof_control.analysis import metrics as am
    from arm2dof_sim.offline.engine import metric_names, run_metrics

    res = run(default_scenario("smc", duration=1.5))
    rows = metrics(res, transient=1.0)
    first = np.unique(res.stamp, return_index=True)[1]
    t, e = res.stamp[first], res.error()[first]
    late = t >= 1.0
    for j, r in enumerate(rows):
        assert r.rmse_true_after == am.rmse(t[late], e[late, j])
        assert r.rmse_true_after < r.rmse_true  # the start transient is excluded
        assert 0.0 <= r.saturation <= 1.0
    flat = run_metrics(res, transient=1.0)
    assert tuple(flat) == metric_names() and len(flat) == 76
    assert flat["rmse_true_j1_all"] == rows[0].rmse_true
    assert flat["rmse_true_j2_after"] == rows[1].rmse_true_after
    assert flat["rmse_meas_j1_after"] == rows[0].rmse_measured_after
    assert flat["rmse_true_both_after"] == pytest.approx(
        math.sqrt((rows[0].rmse_true_after ** 2 + rows[1].rmse_true_after ** 2) / 2), rel=1e-15
    )
    assert flat["saturation_fraction_j1_all"] == rows[0].saturation
    assert all(math.isfinite(v) for v in flat.values())
    # A run shorter than the window: the 'after' metrics are NaN, the whole-run ones are not.
    short = run_metrics(res, transient=5.0)
    assert math.isnan(short["rmse_true_j1_after"]) and math.isfinite(short["rmse_true_j1_all"])
    assert math.isnan(metrics(res, transient=5.0)[0].rmse_true_after)


def test_scenario_validation() -> None:
    with pytest.raises(ScenarioError):
        Scenario(duration=0.0)
    with pytest.raises(ScenarioError):
        Scenario(control_period_ns=1_260_000)  # not a multiple of the 50 us sub-step
    with pytest.raises(ScenarioError):
        default_scenario("pid")
    assert Scenario(duration=10.0).n_ticks == 8001


def test_default_scenario_is_the_documented_one() -> None:
    sc = default_scenario("smc")
    plant = sc.sim.plant
    nominal = sc.controller.law.model
    assert plant.arm.m1 == pytest.approx(1.2 * nominal.m1)
    assert plant.arm.m2 == pytest.approx(1.2 * nominal.m2)
    assert plant.arm.rotor_inertia == nominal.rotor_inertia == default_arm().rotor_inertia
    assert plant.disturbance == DisturbanceParams(
        sine_amplitude=(0.3, 0.2), sine_frequency=(0.7, 1.1), noise_std=(0.05, 0.05), seed=1
    )
    assert plant.friction == FrictionParams()
    assert (sc.duration, sc.control_period_ns, sc.sim.q0, sc.sim.qd0) == (
        10.0,
        1_250_000,
        (0.0, 0.0),
        (0.0, 0.0),
    )
    assert sc.controller.drives == (sc.sim.drives[0].constants, sc.sim.drives[1].constants)


def test_state_rows_end_with_the_trajectory_columns_a_node_would_publish() -> None:
    # The step's columns, then the monitor's (core.trajectory.monitor_columns), as a node
    # publishes them for the same trajectory taken before the first sample.
    from arm2dof_control.core import trajectory as tj
    from arm2dof_control.ros_interface import STEP_STATE_LABELS, TRAJECTORY_STATE_LABELS

    base = default_scenario("smc", duration=0.6)
    hold = Hold((0.0, 0.0))
    tr = tj.Trajectory(0.0, hold.sample(0.0), (0.3,), ((0.05, -0.05),), prior=hold)
    cfg = tj.TrajectoryConfig(path_tolerance=(1e-4, 1e-4), goal_time=0.2)
    sc = replace(base, controller=replace(base.controller, reference=tr), trajectory=cfg)
    res = run(sc)
    n_step = len(STEP_STATE_LABELS)
    assert res.state.shape == (sc.n_ticks, n_step + len(TRAJECTORY_STATE_LABELS))
    ctrl, m = Controller(sc.controller), tj.TrajectoryMonitor(cfg)
    m.start(tr)
    for j, t in enumerate(res.stamp):  # every tick a new sample here (stamps increase)
        step = ctrl.step(float(t), res.q[j], res.qd[j])
        m.update(step.t, step.law.e)
        assert res.state[j].tolist() == [*step.state_vector(), *m.columns()], j
    codes = res.state[:, STATE_LABELS.index("trajectory")]
    assert codes[0] == tj.STATE_CODES[tj.RUNNING] and codes[-1] != tj.STATE_CODES[tj.RUNNING]
    assert res.state[-1, STATE_LABELS.index("path_violations")] > 0
    # No trajectory: idle columns. An event replacing the trajectory aborts it there.
    assert (run(base).state[:, n_step:] == (tj.STATE_CODES[tj.IDLE], 0.0)).all()
    ev = replace(sc, events=((0.1, replace(sc.controller, reference=hold)),))
    aborted = run(ev).state
    after = aborted[:, STATE_LABELS.index("t")] >= 0.1
    assert (aborted[after, n_step] == tj.STATE_CODES[tj.ABORTED]).all()
    assert np.array_equal(aborted[~after, n_step:], res.state[~after, n_step:])
