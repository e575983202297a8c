"""Offline closed loop: the controller core against the simulator, no ROS.

Per control tick ``j`` (``t_ns = j * control_period_ns``, 1.25 ms by default):

    sim.advance_to(t_ns); s = sim.latest_sample()
    step = controller.step((s.stamp_ns - origin_ns) * 1e-9, s.q, s.qd)
    sim.set_torque_command(step.tau, t_ns)

with ``origin_ns`` the first sample's stamp. The torque is thus held between ticks (ZOH).
The ROS lockstep mode does exactly this arithmetic, so both give the same numbers. If a tick
sees no new sample (control period shorter than the sensor period) the previous command is
held. Mid-run law switches are ``(time_s, ControllerConfig)`` events applied through
:meth:`Controller.reconfigure` at the first tick with ``t_ns >= round(time_s * 1e9)``.

:func:`metrics` gives the RMSE and max |e| per law and joint over the whole run and after
the transient window (``arm2dof simulate`` prints them for the default scenario,
docs/scenario.md); :func:`run_metrics` gives every metric of a run (docs/metrics.md).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from arm2dof_control.analysis.metrics import (
    DEFAULT_TRANSIENT_S,
    ERROR_METRICS,
    HF_CUTOFF_HZ,
    TORQUE_METRICS,
    WINDOWS,
    MetricError,
    combined_rmse,
    error_metrics,
    max_abs_error,
    rmse,
    saturation_flags,
    torque_metrics,
    window,
)
from arm2dof_control.core.controller import (
    CONTROL_PERIOD_NS,
    Controller,
    ControllerConfig,
)
from arm2dof_control.core.laws import (
    DEFAULT_READING,
    LawConfig,
    LawError,
    preset_config,
    reading_matters,
)
from arm2dof_control.core.model import ArmParams
from arm2dof_control.core.reference import Sine
from arm2dof_control.core.trajectory import (
    Trajectory,
    TrajectoryConfig,
    TrajectoryMonitor,
    monitor_columns,
)
from arm2dof_control.errors import Arm2dofError
from arm2dof_control.ros_interface import STATE_LABELS, STEP_STATE_LABELS
from arm2dof_sim.plant import DisturbanceParams, FrictionParams, PlantParams, default_arm
from arm2dof_sim.simulator import SimConfig, Simulator, fast_kernel

FloatArray = NDArray[np.float64]


class ScenarioError(Arm2dofError, ValueError):
    """A scenario is inconsistent."""


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment: duration (s), controller, simulator, control period;
    ``trajectory``: the controller node's ``trajectory.*`` tolerances (the ``~/state``
    trajectory columns of a :class:`~arm2dof_control.core.trajectory.Trajectory`
    reference)."""

    duration: float = 10.0
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    control_period_ns: int = CONTROL_PERIOD_NS
    events: tuple[tuple[float, ControllerConfig], ...] = ()
    name: str = ""
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ScenarioError(f"duration must be > 0, got {self.duration!r}")
        p = self.control_period_ns
        h = self.sim.substep_ns
        if not (isinstance(p, int) and p > 0 and p % h == 0):
            raise ScenarioError(f"control_period_ns ({p!r}) must be a positive multiple of {h}")
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda ev: ev[0])))

    @property
    def n_ticks(self) -> int:
        """Number of control ticks, ``t = 0`` to ``duration`` inclusive."""
        return round(self.duration * 1e9) // self.control_period_ns + 1


@dataclass(frozen=True)
class RunResult:
    """Every signal at every control tick (row ``j`` is tick ``j``); SI units.

    ``t`` tick time (s); ``stamp`` the used sample's stamp (s since the first sample, the
    law's time); ``q``/``qd`` measured; ``q_true``/``qd_true`` the true state at that
    sample's stamp; ``q_d``/``qd_d``/``qdd_d`` the reference; ``tau`` joint torque and
    ``current`` the controller's commands; ``motor_current`` the actual motor currents at
    the tick; ``state`` the ``~/state`` rows (``STATE_LABELS``: ``ControlStep.state_vector()``,
    then :func:`trajectory_columns`).
    """

    scenario: Scenario
    t: FloatArray
    stamp: FloatArray
    q: FloatArray
    qd: FloatArray
    q_true: FloatArray
    qd_true: FloatArray
    q_d: FloatArray
    qd_d: FloatArray
    qdd_d: FloatArray
    tau: FloatArray
    current: FloatArray
    motor_current: FloatArray
    state: FloatArray
    law_id: NDArray[np.int64]
    labels: tuple[str, ...] = STATE_LABELS
    wall_time: float = 0.0

    def arrays(self) -> dict[str, NDArray[np.generic]]:
        """All arrays by name (for comparisons and saving)."""
        names = "t stamp q qd q_true qd_true q_d qd_d qdd_d tau current motor_current state law_id"
        return {n: getattr(self, n) for n in names.split()}

    def error(self, measured: bool = False) -> FloatArray:
        """Tracking error ``q_d - q`` per tick, of the true position (default) or measured."""
        return self.q_d - (self.q if measured else self.q_true)


def trajectory_columns(scenario: Scenario, step_state: FloatArray) -> FloatArray:
    """The trajectory columns of ``~/state`` for the step rows ``step_state``
    (``STEP_STATE_LABELS``) of a run of ``scenario``: those a node publishes for the same
    reference taken as a trajectory before the first sample
    (:func:`~arm2dof_control.core.trajectory.monitor_columns`; idle unless the reference
    is a :class:`~arm2dof_control.core.trajectory.Trajectory`, which an event replacing
    the reference aborts)."""
    traj = scenario.controller.reference
    if not isinstance(traj, Trajectory):  # the idle columns on every row (cheap: no replay)
        idle = TrajectoryMonitor(scenario.trajectory).columns()
        return np.tile(np.array(idle, dtype=float), (step_state.shape[0], 1))
    col = {k: i for i, k in enumerate(STEP_STATE_LABELS)}
    t = step_state[:, col["t"]]
    t_abort = math.inf
    period = scenario.control_period_ns
    for when, cfg in scenario.events:
        if cfg.reference != traj:
            # the first step at or after the event's tick (a tick may repeat a step)
            j = -(-round(when * 1e9) // period)
            while 0 < j < t.shape[0] and t[j] <= t[j - 1]:
                j += 1
            if j < t.shape[0]:
                t_abort = float(t[j])
            break
    e = step_state[:, [col["e1"], col["e2"]]]
    cols = monitor_columns(t.tolist(), e.tolist(), traj, scenario.trajectory, t_abort)
    return np.array(cols, dtype=float).reshape(len(cols), 2)


def _full_state(scenario: Scenario, step_state: FloatArray) -> FloatArray:
    """``step_state`` with :func:`trajectory_columns` appended (``STATE_LABELS``)."""
    return np.hstack([step_state, trajectory_columns(scenario, step_state)])


#: Environment variable: ``0`` runs every engine tick on the Python path (as ``compiled=False``).
COMPILED_ENV = "ARM2DOF_ENGINE_COMPILED"


def compiled_available(scenario: Scenario) -> bool:
    """True if ``run(scenario)`` takes the compiled tick by default: numba imports, the
    simulator is on its fast kernel (``SimConfig.fast``, ``ARM2DOF_SIM_FAST`` not ``0``),
    ``ARM2DOF_ENGINE_COMPILED`` is not ``0`` and every controller configuration has a
    compiled form (the three paper laws, the five analytic built-in references)."""
    if not scenario.sim.fast or os.environ.get("ARM2DOF_SIM_FAST", "1") == "0":
        return False
    if os.environ.get(COMPILED_ENV, "1") == "0":
        return False
    fe = compiled_tick()
    return fe is not None and fe.packable(scenario)


def compiled_tick() -> ModuleType | None:
    """:mod:`arm2dof_sim.offline.tick` (compiled once per process), or None without numba."""
    if fast_kernel() is None:
        return None
    from arm2dof_sim.offline import tick as fe

    fe.warm_up()
    return fe


#: Ticks between two calls of :func:`run`'s ``progress`` (10 s of sim time at 800 Hz).
PROGRESS_TICKS = 8000
#: ``progress(ticks done, ticks in all)``.
ProgressFn = Callable[[int, int], None]


def run(
    scenario: Scenario, compiled: bool | None = None, progress: ProgressFn | None = None
) -> RunResult:
    """Run the closed loop of ``scenario``; deterministic (same scenario, same arrays).

    ``compiled``: None (default) runs the whole tick compiled with numba when
    :func:`compiled_available`, else on the Python path; False forces the Python path
    (``Controller`` + ``Simulator``, the ROS nodes' code); True requires the compiled tick.
    Both give bit-identical arrays (test_fast_engine.py). ``progress`` is called after
    every :data:`PROGRESS_TICKS` ticks and after the last one (the compiled loop then runs
    in chunks of that many ticks; same arrays).
    """
    if compiled is None:
        compiled = compiled_available(scenario)
    if compiled:
        return _run_compiled(scenario, progress)
    return _run_python(scenario, progress)


def _run_compiled(scenario: Scenario, progress: ProgressFn | None = None) -> RunResult:
    """:func:`run` by :mod:`arm2dof_sim.offline.tick` (ValueError if it cannot)."""
    wall0 = time.perf_counter()
    fe = compiled_tick()
    if fe is None or not fe.packable(scenario):
        raise ValueError(
            "this scenario has no compiled form (numba missing, or a law or "
            "reference without one); run it with compiled=False"
        )
    loop = fe.Loop(scenario)
    if progress is None:
        loop.run()
    else:
        while loop.next_tick < loop.n_ticks:
            loop.run(PROGRESS_TICKS)
            progress(loop.next_tick, loop.n_ticks)
    a = loop.arrays()
    state = a["state"] = _full_state(scenario, a["state"])
    return RunResult(
        scenario=scenario,
        **a,
        law_id=state[:, STATE_LABELS.index("law_id")].astype(np.int64),
        wall_time=time.perf_counter() - wall0,
    )


def _run_python(scenario: Scenario, progress: ProgressFn | None = None) -> RunResult:
    """:func:`run` on the Python path (``Controller.step`` and ``Simulator``)."""
    wall0 = time.perf_counter()
    sim = Simulator(scenario.sim)
    ctrl = Controller(scenario.controller)
    period = scenario.control_period_ns
    events = [(round(t * 1e9), cfg) for t, cfg in scenario.events]
    ev_i = 0
    origin_ns = sim.latest_sample().stamp_ns
    last_stamp: int | None = None
    step = None
    rows_t: list[float] = []
    rows_stamp: list[float] = []
    rows_q: list[tuple[float, float]] = []
    rows_qd: list[tuple[float, float]] = []
    rows_qt: list[tuple[float, float]] = []
    rows_qdt: list[tuple[float, float]] = []
    rows_ref: list[tuple[float, ...]] = []
    rows_cmd: list[tuple[float, ...]] = []
    rows_state: list[list[float]] = []
    n_ticks = scenario.n_ticks
    for j in range(n_ticks):
        if progress is not None and j and j % PROGRESS_TICKS == 0:
            progress(j, n_ticks)
        t_ns = j * period
        sim.advance_to(t_ns)
        s = sim.latest_sample()
        while ev_i < len(events) and events[ev_i][0] <= t_ns:
            ctrl.reconfigure(events[ev_i][1])
            ev_i += 1
        if s.stamp_ns != last_stamp:
            step = ctrl.step((s.stamp_ns - origin_ns) * 1e-9, s.q, s.qd)
            last_stamp = s.stamp_ns
        assert step is not None
        sim.set_torque_command(step.tau, t_ns)
        true = sim.latest_true_sample()
        i1, i2 = sim.currents()
        ref = step.ref
        rows_t.append(t_ns * 1e-9)
        rows_stamp.append(step.t)
        rows_q.append(s.q)
        rows_qd.append(s.qd)
        rows_qt.append(true.q)
        rows_qdt.append(true.qd)
        rows_ref.append((*ref.q, *ref.qd, *ref.qdd))
        rows_cmd.append((*step.tau, *step.current, i1, i2))
        rows_state.append(step.state_vector())
    if progress is not None:
        progress(n_ticks, n_ticks)
    ref_a = np.array(rows_ref, dtype=float)
    cmd_a = np.array(rows_cmd, dtype=float)
    state = _full_state(scenario, np.array(rows_state, dtype=float))
    return RunResult(
        scenario=scenario,
        t=np.array(rows_t),
        stamp=np.array(rows_stamp),
        q=np.array(rows_q),
        qd=np.array(rows_qd),
        q_true=np.array(rows_qt),
        qd_true=np.array(rows_qdt),
        q_d=ref_a[:, 0:2],
        qd_d=ref_a[:, 2:4],
        qdd_d=ref_a[:, 4:6],
        tau=cmd_a[:, 0:2],
        current=cmd_a[:, 2:4],
        motor_current=cmd_a[:, 4:6],
        state=state,
        law_id=state[:, STATE_LABELS.index("law_id")].astype(np.int64),
        wall_time=time.perf_counter() - wall0,
    )


# --- the default scenario -------------------------------------------------------------------

#: Mass factor of the true plant against the nominal model (docs/scenario.md).
DEFAULT_MASS_MISMATCH = 1.2


def default_law_config(
    law: str = "smc", reading: str = DEFAULT_READING, model: ArmParams | None = None
) -> LawConfig:
    """The paper's gains for ``law`` under NISMC gain ``reading`` (``laws.READINGS``)."""
    try:
        return preset_config(law, reading, model=model or ArmParams())
    except LawError as exc:
        raise ScenarioError(str(exc)) from None


def default_scenario(
    law: str = "smc",
    reading: str = DEFAULT_READING,
    *,
    duration: float = 10.0,
    nominal_rotor_inertia: bool = True,
    sim: SimConfig | None = None,
) -> Scenario:
    """The documented default experiment (docs/scenario.md) for one law.

    Sine reference (0.5 rad, 0.25 Hz, both joints) from rest at ``q = 0``; true link masses
    +20% against the nominal model; friction (FrictionParams defaults); disturbance: sines of
    0.3 / 0.2 N m at 0.7 / 1.1 Hz plus seeded noise of 0.05 N m std on a 1 ms grid.
    ``nominal_rotor_inertia``: the nominal model includes the reflected rotor inertia.
    """
    nominal_arm = default_arm() if nominal_rotor_inertia else ArmParams()
    if sim is None:
        plant = PlantParams(
            arm=default_arm().scaled(mass=DEFAULT_MASS_MISMATCH),
            friction=FrictionParams(),
            disturbance=DisturbanceParams(
                sine_amplitude=(0.3, 0.2),
                sine_frequency=(0.7, 1.1),
                noise_std=(0.05, 0.05),
                seed=1,
            ),
        )
        sim = SimConfig(plant=plant)
    controller = ControllerConfig(
        law=default_law_config(law, reading, nominal_arm),
        reference=Sine(amplitude=(0.5, 0.5), frequency=(0.25, 0.25)),
        drives=(sim.drives[0].constants, sim.drives[1].constants),
    )
    name = f"{law} ({reading})" if reading_matters(law) else law
    return Scenario(duration=duration, controller=controller, sim=sim, name=name)


# --- comparison -----------------------------------------------------------------------------


@dataclass(frozen=True)
class MetricsRow:
    """Tracking metrics of one law and joint (rad), whole run and after the transient.

    ``*_after`` are over ``t >= transient`` (s after the first sample; NaN when the run is
    shorter); ``saturation`` is the share of samples whose torque was clipped (whole run).
    """

    law: str
    joint: int
    rmse_true: float
    max_true: float
    rmse_measured: float
    max_measured: float
    wall_time: float
    rmse_true_after: float = math.nan
    max_true_after: float = math.nan
    rmse_measured_after: float = math.nan
    max_measured_after: float = math.nan
    saturation: float = math.nan
    transient: float = DEFAULT_TRANSIENT_S


def _samples(result: RunResult) -> NDArray[np.intp]:
    """Row of each distinct sample (a tick that saw no new sample repeats the previous)."""
    _, first = np.unique(result.stamp, return_index=True)
    return np.asarray(first, dtype=np.intp)


def _after(t: FloatArray, transient: float) -> NDArray[np.bool_] | None:
    """Mask of the ``after`` window, or None when it holds fewer than 2 samples."""
    mask = window(t, transient)
    return mask if int(np.sum(mask)) >= 2 else None


def _clipped(result: RunResult) -> FloatArray:
    """Per-row clip flags of both joints (metrics.saturation_flags on the ~/state columns)."""
    col = {k: i for i, k in enumerate(result.labels)}
    st = result.state
    return np.column_stack(
        [
            saturation_flags(
                st[:, col[f"tau{k}"]], st[:, col[f"tau_raw{k}"]], st[:, col[f"bumpless{k}"]]
            )
            for k in (1, 2)
        ]
    )


def metrics(result: RunResult, transient: float = DEFAULT_TRANSIENT_S) -> list[MetricsRow]:
    """RMSE and max |e| per joint, of the true and of the measured position vs q_d.

    The analysis' definitions (:func:`~arm2dof_control.analysis.metrics.rmse`, time-weighted,
    docs/metrics.md) on the samples' stamps, each sample once (a tick that saw no new sample
    repeats the previous one), so a bag of the run analyses to the same numbers; over the
    whole run and over ``t >= transient``.
    """
    first = _samples(result)
    t = result.stamp[first]
    et = result.error()[first]
    em = result.error(measured=True)[first]
    same_rows = result.state.shape[0] == result.stamp.shape[0]
    sat = _clipped(result)[first] if same_rows else None
    after = _after(t, transient)
    rows = []
    for j in range(2):
        late = (math.nan,) * 4
        if after is not None:
            ta = t[after]
            late = (
                rmse(ta, et[after, j]),
                max_abs_error(ta, et[after, j]),
                rmse(ta, em[after, j]),
                max_abs_error(ta, em[after, j]),
            )
        rows.append(
            MetricsRow(
                result.scenario.name,
                j + 1,
                rmse(t, et[:, j]),
                max_abs_error(t, et[:, j]),
                rmse(t, em[:, j]),
                max_abs_error(t, em[:, j]),
                result.wall_time,
                *late,
                saturation=math.nan if sat is None else float(np.mean(sat[:, j])),
                transient=transient,
            )
        )
    return rows


#: Error series of :func:`run_metrics`: the true and the measured position against q_d.
ERROR_SERIES: tuple[str, ...] = ("true", "meas")


def metric_names() -> tuple[str, ...]:
    """Keys of :func:`run_metrics`, in order (docs/metrics.md, "Names in sweeps")."""
    names = [
        f"{m}_{s}_j{j}_{w}"
        for w in WINDOWS
        for s in ERROR_SERIES
        for j in (1, 2)
        for m in ERROR_METRICS
    ]
    names += [f"rmse_{s}_both_{w}" for w in WINDOWS for s in ERROR_SERIES]
    names += [f"{m}_j{j}_{w}" for w in WINDOWS for j in (1, 2) for m in TORQUE_METRICS]
    return tuple(names)


def run_metrics(
    result: RunResult, transient: float = DEFAULT_TRANSIENT_S, cutoff_hz: float = HF_CUTOFF_HZ
) -> dict[str, float]:
    """Every metric of a run by :func:`metric_names` (NaN where a window is too short).

    Error metrics of the true (``true``) and measured (``meas``) error on the samples'
    stamps (as :func:`metrics`), torque metrics of the commanded torque on the same stamps
    (the analysis' command times) with the ~/state clip flags; each over the whole run
    (``all``) and over ``t >= transient`` (``after``).
    """
    out = dict.fromkeys(metric_names(), math.nan)
    first = _samples(result)
    t = result.stamp[first]
    errors = {"true": result.error()[first], "meas": result.error(measured=True)[first]}
    tau = result.tau[first]
    sat = _clipped(result)[first]
    masks = {"all": np.ones(t.size, dtype=np.bool_), "after": _after(t, transient)}
    for w, mask in masks.items():
        if mask is None or int(np.sum(mask)) < 2:
            continue
        tw = t[mask]
        for s, e in errors.items():
            per_joint = []
            for j in (1, 2):
                vals = error_metrics(tw, e[mask, j - 1])
                per_joint.append(vals["rmse"])
                for m, v in vals.items():
                    out[f"{m}_{s}_j{j}_{w}"] = v
            out[f"rmse_{s}_both_{w}"] = combined_rmse(per_joint)
        for j in (1, 2):
            try:
                tv = torque_metrics(tw, tau[mask, j - 1], cutoff_hz, flags=sat[mask, j - 1])
            except MetricError:
                continue
            for m, tv_m in tv.items():
                out[f"{m}_j{j}_{w}"] = math.nan if tv_m is None else tv_m
    return out


def compare(
    laws: Iterable[str],
    scenario_factory: Callable[[str], Scenario] = default_scenario,
    transient: float = DEFAULT_TRANSIENT_S,
) -> list[MetricsRow]:
    """Run ``scenario_factory(law)`` for each law; return the metrics rows."""
    rows: list[MetricsRow] = []
    for law in laws:
        rows.extend(metrics(run(scenario_factory(law)), transient))
    return rows
