"""The numba kernel computes what the Python path computes, from the same functions.

Equality is exact, not within a tolerance: both paths run the same IEEE-754 operations in
the same order (numba without fastmath neither reassociates nor contracts ``a * b + c``
into an FMA) and call the same libm for sin, cos, tanh and exp. Any difference, however
small, would also flip Hall states sooner or later and is a bug.
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from arm2dof_control.core import estimator, model
from arm2dof_sim import actuator, plant
from arm2dof_sim.actuator import CurrentLoopParams, DriveParams
from arm2dof_sim.offline.engine import default_scenario, run
from arm2dof_sim.plant import DisturbanceParams, FrictionParams, PlantParams, default_arm
from arm2dof_sim.simulator import SimConfig, Simulator, fast_kernel

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def kernel() -> ModuleType:
    k = fast_kernel()
    if k is None:
        pytest.skip("numba is not installed")
    return k


def _python(cfg: SimConfig) -> SimConfig:
    return replace(cfg, fast=False)


# --- same functions ---------------------------------------------------------------------------

PAIRS: list[tuple[str, str]] = [
    ("model", "mass_matrix_cos"),
    ("model", "mass_matrix_scalar"),
    ("model", "coriolis_sin"),
    ("model", "coriolis_scalar"),
    ("model", "gravity_sin"),
    ("model", "gravity_scalar"),
    ("model", "forward_dynamics_trig"),
    ("model", "forward_dynamics_scalar"),
    ("plant", "smooth_sign"),
    ("plant", "friction_torque"),
    ("plant", "held_torque"),
    ("plant", "sine_torque"),
    ("plant", "turned"),
    ("plant", "nudged"),
    ("plant", "sine_torques"),
    ("plant", "rk4_step"),
    ("plant", "plant_substep"),
    ("estimator", "lowpass_step"),
    ("actuator", "current_control"),
    ("actuator", "electrical_step"),
]
MODULES = {"model": model, "plant": plant, "estimator": estimator, "actuator": actuator}


@pytest.mark.parametrize(("module", "name"), PAIRS)
def test_each_kernel_function_is_compiled_from_the_python_functions_code(
    kernel: ModuleType, module: str, name: str
) -> None:
    py = getattr(MODULES[module], name)
    fast = getattr(kernel, name)
    assert fast.py_func.__code__ is py.__code__


def test_compiled_scalar_functions_equal_the_python_ones_on_random_inputs(
    kernel: ModuleType,
) -> None:
    rng = np.random.default_rng(7)
    arm = (0.32, 0.36, 0.46, 0.87, 9.81, 0.18, 0.18)
    fr = (0.3, 0.2, 0.2, 0.1, 0.15, 0.1, 0.1, 0.05, 0.005)
    for row in rng.normal(0.0, 2.0, (300, 8)).tolist():
        q1, q2, v1, v2, u1, u2, s, z = row
        for paper in (False, True):
            args = (*arm, paper, q1, q2, v1, v2, u1, u2)
            assert kernel.forward_dynamics_scalar(*args) == model.forward_dynamics_scalar(*args)
        assert kernel.friction_torque(0.3, 0.2, 0.15, 0.1, 0.005, v1) == plant.friction_torque(
            0.3, 0.2, 0.15, 0.1, 0.005, v1
        )
        trig = (math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2))
        rk = ((*arm, False), fr, q1, q2, v1, v2, u1, u2, s, z, s, z, z, s, 5e-5, *trig)
        assert kernel.rk4_step(*rk) == plant.rk4_step(*rk)
        for e in (s * 1e-5, z * 1e-3):  # the short series and the fallback beyond it
            nd = (trig[0], trig[1], e, trig[0], trig[1], e, q1 + e)
            assert kernel.nudged(*nd) == plant.nudged(*nd)
        # Saturating and linear PI periods, with and without the hard current limit.
        for hard in (False, True):
            cc = (u1, s, z, v2, v1 * 0.3, 0.35, 420.0, 5e-5, 0.0369, 100.0, 0.608, 0.94, 5.0)
            assert kernel.current_control(*cc, 24.0, hard) == actuator.current_control(
                *cc, 24.0, hard
            )
        es = (u1 * 10.0, u2, v1, 0.0369, 100.0, 0.608, 0.94, 0.97, 2.77)
        assert kernel.electrical_step(*es) == actuator.electrical_step(*es)


# --- same closed loop ---------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["smc", "nismc", "hnismc"])
def test_fast_engine_equals_the_python_engine_on_the_default_scenario(
    kernel: ModuleType, law: str
) -> None:
    sc = default_scenario(law, duration=1.0)
    fast = run(sc)
    slow = run(replace(sc, sim=_python(sc.sim)))
    # The state after 1 s first (the headline figure), then every signal at every tick.
    assert np.max(np.abs(fast.q_true[-1] - slow.q_true[-1])) == 0.0
    for name, a in fast.arrays().items():
        np.testing.assert_array_equal(a, slow.arrays()[name], err_msg=name)


def test_fast_runs_are_deterministic(kernel: ModuleType) -> None:
    sc = default_scenario("hnismc", duration=0.5)
    a, b = run(sc), run(sc)
    for name, arr in a.arrays().items():
        np.testing.assert_array_equal(arr, b.arrays()[name], err_msg=name)


# --- same simulator, option by option -----------------------------------------------------------

NOISY = DisturbanceParams(
    sine_amplitude=(0.3, 0.2), sine_frequency=(0.7, 1.1), noise_std=(0.05, 0.05), seed=3
)
CONFIGS: dict[str, SimConfig] = {
    "default": SimConfig(),
    "noise_sine": SimConfig(plant=PlantParams(disturbance=NOISY)),
    # 50 us noise cells: a 4096-cell noise chunk ends at 0.2048 s, inside the run.
    "fine_noise_and_step_off_grid": SimConfig(
        plant=PlantParams(
            disturbance=replace(
                NOISY, noise_period_ns=50_000, step_amplitude=(0.4, -0.3), step_time=0.01234
            )
        )
    ),
    "stribeck_paper_coriolis_mass": SimConfig(
        plant=PlantParams(
            arm=replace(default_arm(), coriolis=model.CoriolisForm.PAPER).scaled(mass=1.3),
            friction=FrictionParams(stribeck=(0.2, 0.0), stribeck_velocity=(0.05, 0.1)),
        ),
        q0=(0.4, -0.3),
        qd0=(0.5, -0.2),
    ),
    "loops_differ_decimated_p_only": SimConfig(
        drives=(
            DriveParams(loop=CurrentLoopParams(period_ns=100_000, feedback_decimation=20)),
            DriveParams(loop=CurrentLoopParams(ki=0.0, hard_limit=False), gear_ratio=80.0),
        )
    ),
    "substep_25us_sensor_2ms_watchdog_off_grid": SimConfig(
        substep_ns=25_000, sensor_period_ns=2_000_000, command_timeout=0.01234
    ),
    "no_watchdog": SimConfig(command_timeout=math.inf),
}

#: (advance by ns, command or None): short, off-sample and long steps (> 64 samples), a
#: gap longer than every watchdog timeout, saturating commands and current commands.
SCHEDULE: list[tuple[int, tuple[str, float, float] | None]] = [
    (0, ("tau", 2.0, -1.0)),
    (350_000, None),
    (1_250_000, ("tau", 6.0, 3.0)),
    (1_250_000, ("cur", 7.0, -7.0)),
    (3_000_000, ("tau", -4.0, 0.5)),
    (100_000_000, None),
    (150_000_000, ("cur", 1.0, 2.0)),
    (50_000, ("tau", 0.5, -0.5)),
    (20_000_000, None),
]


def _observe(sim: Simulator) -> tuple[Any, ...]:
    d0, d1 = sim.drives
    drives = tuple(
        (d.current, d.voltage, d.setpoint, d.feedback, d.integral, d.saturated, d.ticks)
        for d in (d0, d1)
    )
    filters = tuple((d.feedback_filter.x0, d.feedback_filter.x1) for d in (d0, d1))
    return (
        sim.t_ns,
        sim.latest_sample(),
        sim.latest_true_sample(),
        sim.true_state(),
        sim.watchdog_tripped,
        drives,
        filters,
    )


def _trace(cfg: SimConfig) -> list[tuple[Any, ...]]:
    sim = Simulator(cfg)
    out = []
    for _pass in range(2):  # the second pass checks reset()
        sim.reset()
        t = 0
        for dt, cmd in SCHEDULE:
            h = cfg.substep_ns
            t += -(-dt // h) * h
            sim.advance_to(t)
            if cmd is not None:
                kind, a, b = cmd
                if kind == "tau":
                    sim.set_torque_command((a, b), t)
                else:
                    sim.set_current_command((a, b), t)
            out.append(_observe(sim))
    return out


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_fast_simulator_equals_the_python_one_state_by_state(
    kernel: ModuleType, name: str
) -> None:
    cfg = CONFIGS[name]
    fast, slow = Simulator(cfg), Simulator(_python(cfg))
    assert fast.fast and not slow.fast
    a, b = _trace(cfg), _trace(_python(cfg))
    assert len(a) == len(b) == 2 * len(SCHEDULE)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x == y, f"{name}: step {i}"
    assert a[: len(SCHEDULE)] == a[len(SCHEDULE) :]  # reset() really restarts
    if cfg.command_timeout < 0.1:
        assert any(obs[4] for obs in a)  # the watchdog tripped at least once


def test_watchdog_trips_at_the_same_sub_step_on_both_paths(kernel: ModuleType) -> None:
    # Deadline 12.34 ms after the last command, off the 50 us grid: the first sub-step
    # with zero set-points is the one starting at 12.35 ms.
    cfg = SimConfig(command_timeout=0.01234)
    trips = []
    for c in (cfg, _python(cfg)):
        sim = Simulator(c)
        sim.set_torque_command((1.0, 1.0), 0)
        seen = []
        for t in range(12_000_000, 12_600_001, 50_000):
            sim.advance_to(t)
            seen.append((t, sim.watchdog_tripped, sim.setpoints()))
        trips.append(seen)
    assert trips[0] == trips[1]
    first = next(t for t, tripped, _ in trips[0] if tripped)
    assert first == 12_400_000  # visible once that sub-step has run


# --- switches and fallback ----------------------------------------------------------------------


def test_fast_false_and_the_environment_switch_select_the_python_path(
    kernel: ModuleType, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert Simulator(SimConfig()).fast
    assert not Simulator(SimConfig(fast=False)).fast
    monkeypatch.setenv("ARM2DOF_SIM_FAST", "0")
    assert not Simulator(SimConfig()).fast


def test_without_numba_the_simulator_warns_once_and_runs_in_python() -> None:
    code = (
        "import sys, warnings\n"
        "sys.modules['numba'] = None\n"
        "from arm2dof_sim.simulator import SimConfig, Simulator\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    a, b = Simulator(SimConfig()), Simulator(SimConfig())\n"
        "a.set_torque_command((1.0, 0.0), 0)\n"
        "a.advance_to(5_000_000)\n"
        "print(a.fast, b.fast, len(w), w[0].category.__name__, a.latest_sample().stamp_ns)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "ARM2DOF_SIM_FAST"}
    out = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False", "1", "RuntimeWarning", "5000000"]


# --- the disk cache follows every source ---------------------------------------------------------


def test_the_sources_digest_changes_with_any_one_source(
    kernel: ModuleType, tmp_path: Path
) -> None:
    names = {Path(p).name for p in kernel._SOURCES}
    assert names == {
        "model.py",
        "plant.py",
        "actuator.py",
        "estimator.py",
        "kernel.py",
        "laws.py",
        "controller.py",
        "reference.py",
        "transmission.py",
        "tick.py",
    }
    assert kernel.sources_digest() == kernel.DIGEST
    paths = []
    for i in range(3):
        p = tmp_path / f"m{i}.py"
        p.write_text(f"x = {i}\n")
        paths.append(str(p))
    before = kernel.sources_digest(tuple(paths))
    Path(paths[1]).write_text("x = 10\n")
    assert kernel.sources_digest(tuple(paths)) != before


def _cache_stats(pkg: Path, cache: Path, code: str, timeout: float) -> tuple[int, int]:
    """(cache hits, cache misses) that ``code`` prints, run in a fresh process on ``pkg``."""
    env = {k: v for k, v in os.environ.items() if k != "ARM2DOF_SIM_FAST"}
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(pkg))
    out = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        cwd=pkg,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert out.returncode == 0, out.stderr
    hits, misses = out.stdout.split()
    return int(hits), int(misses)


def _start_kernel(pkg: Path, cache: Path) -> tuple[int, int]:
    """(cache hits, cache misses) of ``advance_substeps`` in a fresh process on ``pkg``."""
    code = (
        "from arm2dof_sim.simulator import fast_kernel\n"
        "s = fast_kernel().advance_substeps.stats\n"
        "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n"
    )
    return _cache_stats(pkg, cache, code, 240)


def _start_tick(pkg: Path, cache: Path) -> tuple[int, int]:
    """(cache hits, cache misses) of the compiled tick's ``run_loop`` in a fresh process on
    ``pkg``, the kernel warmed up first (as a fast ``Simulator`` does before any offline run)."""
    code = (
        "from arm2dof_sim.simulator import fast_kernel\n"
        "from arm2dof_sim.offline import engine\n"
        "fast_kernel().warm_up()\n"
        "s = engine.compiled_tick().run_loop.stats\n"
        "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n"
    )
    return _cache_stats(pkg, cache, code, 600)


@pytest.mark.slow
def test_editing_a_callee_source_recompiles_the_kernel_and_the_compiled_tick(
    kernel: ModuleType, tmp_path: Path
) -> None:
    # One package copy and one cache for both (a cold kernel compile less).
    pkg, cache = tmp_path / "pkg", tmp_path / "cache"
    for name in ("arm2dof_control", "arm2dof_sim"):
        shutil.copytree(ROOT / name, pkg / name, ignore=shutil.ignore_patterns("__pycache__"))
    # numba alone would load advance_substeps from its cache after model.py changes (its own
    # file, _fast.py, did not), with the old model code linked in; the stamp must prevent it.
    assert _start_kernel(pkg, cache) == (0, 1)  # cold: compiled
    assert _start_kernel(pkg, cache) == (1, 0)  # loaded from the cache
    with (pkg / "arm2dof_control" / "core" / "model.py").open("a") as f:
        f.write("# edited\n")
    assert _start_kernel(pkg, cache) == (0, 1)  # a callee's source changed: compiled again
    # NUMBA_CACHE_DIR holds the whole cache and the stamp; nothing lands in the package.
    assert len(list(cache.rglob(kernel.STAMP_NAME))) == 1
    assert not list(pkg.rglob("*.nbi"))
    # The kernel's stamp is fresh once the kernel is recompiled, before the tick is imported;
    # without the tick's own stamp numba loads run_loop with the old plant linked in.
    assert _start_tick(pkg, cache) == (0, 1)  # cold: compiled
    assert _start_tick(pkg, cache) == (1, 0)  # loaded from the cache
    with (pkg / "arm2dof_sim" / "plant.py").open("a") as f:
        f.write("# edited\n")
    assert _start_tick(pkg, cache) == (0, 1)  # a callee's source changed: compiled again
    assert not list(pkg.rglob("*.nbi"))


# --- the existing simulator tests, on the Python path -------------------------------------------


def _load_simulator_tests() -> list[Callable[[], None]]:
    path = Path(__file__).with_name("test_simulator.py")
    spec = importlib.util.spec_from_file_location("_simulator_tests_python_path", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return [
        f
        for n, f in inspect.getmembers(mod, inspect.isfunction)
        if n.startswith("test_") and not inspect.signature(f).parameters
    ]


@pytest.mark.parametrize("test", _load_simulator_tests(), ids=lambda f: f.__name__)
def test_existing_simulator_test_passes_on_the_python_path(
    test: Callable[[], None], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ARM2DOF_SIM_FAST", "0")
    test()
