"""The compiled offline tick equals the Python path bit for bit, for every law and option.

The Python path is ``engine.run(scenario, compiled=False)``: ``Controller.step`` and
``Simulator`` (the ROS nodes' code), itself checked against the pure-Python simulator by
test_fastpath.py. Equality is exact (``np.array_equal`` on every array of the result).
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import ModuleType

import numpy as np
import pytest

from arm2dof_control.core import laws
from arm2dof_control.core.controller import ControllerConfig, InputRejected
from arm2dof_control.core.estimator import SensorParams
from arm2dof_control.core.laws import (
    HnismcGains,
    HybridSign,
    Surface,
    SwitchFunction,
    Switching,
    preset_config,
)
from arm2dof_control.core.model import ArmParams, CoriolisForm
from arm2dof_control.core.reference import Fourier, Hold, MinimumJerk, Sine, SmoothStep
from arm2dof_sim.offline import engine
from arm2dof_sim.offline.engine import Scenario, default_scenario, run
from arm2dof_sim.plant import DisturbanceParams
from arm2dof_sim.simulator import SimConfig


@pytest.fixture(scope="module")
def fe() -> ModuleType:
    mod = engine.compiled_tick()
    if mod is None:
        pytest.skip("numba is not installed")
    return mod


def assert_same(sc: Scenario) -> engine.RunResult:
    """Run ``sc`` both ways; every array equal; return the compiled result."""
    fast = run(sc, compiled=True)
    slow = run(sc, compiled=False)
    for name, a in fast.arrays().items():
        b = slow.arrays()[name]
        assert a.shape == b.shape and a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    return fast


def _with_law(sc: Scenario, law: laws.LawConfig) -> Scenario:
    return replace(sc, controller=replace(sc.controller, law=law))


LAWS = {
    "smc": preset_config("smc"),
    "nismc_a": preset_config("nismc"),
    "nismc_b": preset_config("nismc", "b"),
    "hnismc_a": preset_config("hnismc"),
    "hnismc_b": preset_config("hnismc", "b"),
    "hnismc_b_flipped_big_xi": preset_config(
        "hnismc",
        "b",
        hnismc=HnismcGains(xi1=(2.0, 1.5), xi2=(0.5, 0.7), sign=HybridSign.FLIPPED),
    ),
}
SWITCHING = {
    "sign_error": Switching(),
    "sat_sigma": Switching(
        surface=Surface.SIGMA, function=SwitchFunction.SAT, boundary_layer=(0.02, 0.01)
    ),
    "tanh_error_dlayer": Switching(
        function=SwitchFunction.TANH,
        boundary_layer=(0.003, 0.002),
        derivative_boundary_layer=(0.05, 0.08),
    ),
    "sat_error_dlayer_only": Switching(
        function=SwitchFunction.SAT, derivative_boundary_layer=(0.1, 0.1)
    ),
}


@pytest.mark.parametrize("law", sorted(LAWS))
def test_every_law_on_the_default_scenario(fe: ModuleType, law: str) -> None:
    sc = default_scenario("smc", duration=0.4)
    res = assert_same(_with_law(sc, replace(LAWS[law], model=sc.controller.law.model)))
    assert np.all(np.isfinite(res.state))


@pytest.mark.parametrize("sw", sorted(SWITCHING))
@pytest.mark.parametrize("law", ["smc", "nismc_b", "hnismc_a"])
def test_every_switching_option(fe: ModuleType, law: str, sw: str) -> None:
    sc = default_scenario("smc", duration=0.25)
    cfg = replace(LAWS[law], switching=SWITCHING[sw], model=sc.controller.law.model)
    assert_same(_with_law(sc, cfg))


REFERENCES: dict[str, Hold | Sine | MinimumJerk | SmoothStep | Fourier] = {
    "hold": Hold((0.1, -0.2)),
    "sine_offset_phase": Sine((0.3, 0.2), (0.5, 1.2), (0.1, -0.1), (-math.pi / 2, 0.3)),
    "min_jerk": MinimumJerk((0.0, 0.0), (0.4, -0.3), 0.05, 0.2),
    "smooth_step": SmoothStep((0.0, 0.0), (0.2, 0.3), 0.1, 0.05),
    "fourier": Fourier(
        0.7,
        (0.1, -0.2),
        (0.05, -0.04, 0.03, -0.02, 0.01),
        (0.02, 0.03, -0.01, 0.004, -0.003),
        (-0.06, 0.02, 0.01, 0.005, -0.002),
        (0.01, -0.02, 0.015, -0.005, 0.001),
    ),
}


@pytest.mark.parametrize("ref", sorted(REFERENCES))
def test_every_reference(fe: ModuleType, ref: str) -> None:
    sc = default_scenario("hnismc", "b", duration=0.35)
    sc = replace(sc, controller=replace(sc.controller, reference=REFERENCES[ref]))
    assert engine.compiled_available(sc)  # the compiled tick runs it, not the fallback
    res = assert_same(sc)
    want = [REFERENCES[ref].sample(t).q for t in res.stamp]
    np.testing.assert_array_equal(res.q_d, np.array(want))


def test_limits_model_options_and_a_noisy_step_disturbance(fe: ModuleType) -> None:
    sc = default_scenario("nismc", duration=0.3)
    law = replace(
        sc.controller.law,
        torque_limit=(2.5, 1.0),
        model=ArmParams(coriolis=CoriolisForm.PAPER, rotor_inertia=(0.1, 0.2)),
    )
    dist = DisturbanceParams(
        sine_amplitude=(1.0, -0.5),
        step_amplitude=(0.4, -0.3),
        step_time=0.1234,
        noise_std=(0.2, 0.1),
        seed=7,
        noise_period_ns=50_000,
    )
    sim = replace(sc.sim, plant=replace(sc.sim.plant, disturbance=dist), q0=(0.2, -0.1))
    res = assert_same(
        replace(sc, controller=replace(sc.controller, law=law, bumpless_tau=0.0), sim=sim)
    )
    assert np.any(res.tau[:, 1] == 1.0) or np.any(res.tau[:, 1] == -1.0)  # the limit binds


@pytest.mark.parametrize(
    "sensors",
    [
        SensorParams(quantise=False, filter_velocity=False),
        SensorParams(velocity_window=4, filter_position=True, filter_omega0=120.0),
        SensorParams.paper(),
    ],
    ids=["ideal", "window4_pos_filter", "paper"],
)
def test_sensor_options(fe: ModuleType, sensors: SensorParams) -> None:
    sc = default_scenario("smc", duration=0.3)
    assert_same(replace(sc, sim=replace(sc.sim, sensors=sensors)))


def test_timing_options(fe: ModuleType) -> None:
    # Control faster than the sensor (ticks without a new sample hold the command), a
    # watchdog shorter than the control period (it trips between commands), 2 ms samples.
    sc = default_scenario("hnismc", duration=0.2)
    fast_ctrl = replace(sc, control_period_ns=500_000)
    assert_same(fast_ctrl)
    slow = replace(
        sc,
        control_period_ns=5_000_000,
        sim=replace(sc.sim, command_timeout=0.002, sensor_period_ns=2_000_000),
    )
    assert_same(slow)


def test_law_switch_events_bumpless_and_not(fe: ModuleType) -> None:
    sc = default_scenario("smc", duration=0.6)
    model = sc.controller.law.model
    to_nismc = replace(sc.controller, law=preset_config("nismc", "b", model=model))
    to_hnismc = replace(
        sc.controller,
        law=preset_config("hnismc", "a", model=model),
        bumpless_tau=0.0,
        reference=Sine((0.4, 0.4), (0.25, 0.25)),
    )
    back = replace(sc.controller, bumpless_tau=0.2)
    events = ((0.1, to_nismc), (0.1, to_hnismc), (0.2501, back), (0.4, to_nismc))
    res = assert_same(replace(sc, events=events))
    sw = res.state[:, list(res.labels).index("switch_count")]
    assert sw[-1] == 3  # two events at 0.1 s: the last one wins


def test_a_latched_fault_and_its_safe_command(fe: ModuleType) -> None:
    # A reference whose acceleration divides by zero (rise^2 underflows): Python raises
    # ZeroDivisionError inside the step, the guard trips; then hold = nominal G(q).
    sc = default_scenario("smc", duration=0.05)
    bad = SmoothStep((0.0, 0.0), (0.1, 0.1), 0.0, 1e-200)
    for on_fault in ("zero", "hold"):
        ctrl = replace(sc.controller, reference=bad, on_fault=on_fault)
        res = assert_same(replace(sc, controller=ctrl))
        assert np.all(res.state[:, list(res.labels).index("sigma1")] == 0.0)
    # A switch into the faulty reference while running: the fault path with a pending switch.
    ev = replace(sc.controller, reference=bad)
    assert_same(replace(sc, duration=0.05, events=((0.02, ev), (0.03, sc.controller))))


def test_a_rejected_sample_raises_the_python_paths_error(fe: ModuleType) -> None:
    sc = default_scenario("smc", duration=0.2)
    tight = replace(sc.controller, velocity_limit=0.05)
    sc = replace(sc, controller=tight)
    errors = []
    for compiled in (True, False):
        with pytest.raises(InputRejected) as exc:
            run(sc, compiled=compiled)
        errors.append(str(exc.value))
    assert errors[0] == errors[1] and "velocity_limit" in errors[0]


def test_the_default_is_compiled_and_falls_back_for_a_law_without_a_compiled_form(
    fe: ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    sc = default_scenario("smc", duration=0.05)
    assert engine.compiled_available(sc)
    assert not engine.compiled_available(replace(sc, sim=replace(sc.sim, fast=False)))
    monkeypatch.setenv(engine.COMPILED_ENV, "0")
    assert not engine.compiled_available(sc)
    monkeypatch.delenv(engine.COMPILED_ENV)

    class Custom(laws.Smc):
        """A user's subclass: its methods may differ, so it is never compiled."""

    monkeypatch.setattr(laws, "LAW_REGISTRY", dict(laws.LAW_REGISTRY))
    laws.LAW_REGISTRY["smc"] = replace(laws.LAW_REGISTRY["smc"], law=Custom)
    assert fe.pack_config(sc.controller) is None and not engine.compiled_available(sc)
    with pytest.raises(ValueError, match="no compiled form"):
        run(sc, compiled=True)
    assert run(sc).t.shape == (41,)  # the Python path ran


def test_a_config_with_a_user_reference_is_not_compiled(fe: ModuleType) -> None:
    class Ramp:
        def sample(self, t: float) -> laws.RefSample:
            return laws.RefSample((0.1 * t, 0.0), (0.1, 0.0), (0.0, 0.0))

    cfg = object.__new__(ControllerConfig)
    for f in ("law", "drives", "bumpless_tau", "position_limit", "velocity_limit", "on_fault"):
        object.__setattr__(cfg, f, getattr(ControllerConfig(), f))
    object.__setattr__(cfg, "reference", Ramp())
    assert fe.pack_config(cfg) is None


def test_the_compiled_run_is_much_faster_than_the_python_one(fe: ModuleType) -> None:
    # Not a benchmark (bench/bench_engine.py measures); a gross regression check only.
    sc = default_scenario("smc", duration=1.0)
    fast = min(run(sc).wall_time for _ in range(3))
    slow = run(sc, compiled=False).wall_time
    assert fast < slow / 2.0


def test_sim_config_default_is_fast() -> None:
    assert SimConfig().fast
