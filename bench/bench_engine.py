"""Offline engine real-time factor on the default scenario, against a solve_ivp loop.

Fast path: ``arm2dof_sim.offline.engine.run(default_scenario(law))``, the whole tick compiled with
numba (fixed 50 us sub-steps: RK4 for the arm, exact electrical update for each drive),
one process pinned to one core; its first baseline is the Python path of the same run
(``compiled=False``: ``Controller.step`` in Python, the simulator's numba sub-step kernel),
goal >= 300x real time. Second baseline (goal: the engine >= 1000x faster, issue 20): the
same closed loop with the continuous plant integrated by ``scipy.integrate.solve_ivp``
(RK45) over each 50 us current-loop period, the discrete parts being the very same
objects (Controller, the drives' PI current controller, Hall sensors + filters, ZOH of the
torque per 1.25 ms control period).
The baseline's state is ``(q, qd, i_motor)``: arm + friction + disturbance + motor
electrics (``L di/dt = V - R i - ke ratio qd``) as one ODE. Not modelled in the baseline:
the command watchdog (it never fires here, a command arrives every 1.25 ms).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, replace

import common
import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from arm2dof_control.core.controller import Controller
from arm2dof_control.core.estimator import JointSensor
from arm2dof_control.core.model import forward_dynamics_terms
from arm2dof_sim.actuator import Drive
from arm2dof_sim.offline import engine
from arm2dof_sim.plant import Plant

Arr = NDArray[np.float64]
BENCH = "engine"


@dataclass
class ScipyResult:
    """Per control tick: tick time (s), true q and qd at the used sample's stamp."""

    t: Arr
    q_true: Arr
    qd_true: Arr
    wall_time: float
    rhs_calls: int
    segments: int


def scipy_run(scenario: engine.Scenario, rtol: float, atol: float) -> ScipyResult:
    """The engine's closed loop with the continuous plant integrated by solve_ivp.

    Event order per 50 us boundary ``t`` is the engine's: sample (at multiples of the sensor
    period), control tick (at multiples of the control period: controller step on the
    latest sample, torque -> drive set-points), drive PI controller, then integrate.
    """
    wall0 = time.perf_counter()
    sc = scenario.sim
    plant = Plant(sc.plant, sc.q0, sc.qd0)  # used for friction and disturbance only
    arm = sc.plant.arm
    drives = (Drive(sc.drives[0], sc.substep_ns), Drive(sc.drives[1], sc.substep_ns))
    ratio = [d.gear_ratio for d in sc.drives]
    ke = [d.motor.back_emf_constant for d in sc.drives]
    res = [d.motor.resistance for d in sc.drives]
    ind = [d.motor.inductance for d in sc.drives]
    tpa = [d.constants.torque_per_amp for d in sc.drives]
    ts_ns = sc.sensor_period_ns
    sensors = (
        JointSensor(sc.sensors, sc.drives[0].gear_ratio, ts_ns * 1e-9),
        JointSensor(sc.sensors, sc.drives[1].gear_ratio, ts_ns * 1e-9),
    )
    ctrl = Controller(scenario.controller)
    loop_ns = sc.drives[0].loop.period_ns
    if sc.drives[1].loop.period_ns != loop_ns:
        raise ValueError("baseline assumes both current loops share one period")
    period_ns = scenario.control_period_ns
    end_ns = (scenario.n_ticks - 1) * period_ns
    s1 = sensors[0].reset(sc.q0[0], sc.qd0[0])
    s2 = sensors[1].reset(sc.q0[1], sc.qd0[1])
    sample = (0, (s1[0], s2[0]), (s1[1], s2[1]))
    true_at_sample = (sc.q0, sc.qd0)
    y = np.array([sc.q0[0], sc.q0[1], sc.qd0[0], sc.qd0[1], 0.0, 0.0])
    volts = [0.0, 0.0]
    held = [0.0, 0.0]
    calls = [0]

    def rhs(t: float, x: Arr) -> list[float]:
        calls[0] += 1
        q1, q2, v1, v2, i1, i2 = x
        f1, f2 = plant.friction(v1, v2)
        d1, d2 = plant.sine_disturbance(t)
        a1, a2 = forward_dynamics_terms(
            arm,
            q1,
            q2,
            v1,
            v2,
            tpa[0] * i1 - f1 + held[0] + d1,
            tpa[1] * i2 - f2 + held[1] + d2,
        )
        di1 = (volts[0] - res[0] * i1 - ke[0] * ratio[0] * v1) / ind[0]
        di2 = (volts[1] - res[1] * i2 - ke[1] * ratio[1] * v2) / ind[1]
        return [v1, v2, a1, a2, di1, di2]

    origin = 0
    last_stamp: int | None = None
    rows_t: list[float] = []
    rows_q: list[tuple[float, float]] = []
    rows_qd: list[tuple[float, float]] = []
    segments = 0
    t_ns = 0
    while True:
        if t_ns % ts_ns == 0 and t_ns > 0:
            m1 = sensors[0].sample(float(y[0]))
            m2 = sensors[1].sample(float(y[1]))
            sample = (t_ns, (m1[0], m2[0]), (m1[1], m2[1]))
            true_at_sample = ((float(y[0]), float(y[1])), (float(y[2]), float(y[3])))
        if t_ns % period_ns == 0:
            if sample[0] != last_stamp:
                step = ctrl.step((sample[0] - origin) * 1e-9, sample[1], sample[2])
                last_stamp = sample[0]
                drives[0].set_torque(step.tau[0])
                drives[1].set_torque(step.tau[1])
            rows_t.append(t_ns * 1e-9)
            rows_q.append(true_at_sample[0])
            rows_qd.append(true_at_sample[1])
            if t_ns >= end_ns:
                break
        for j in range(2):
            drives[j].current = float(y[4 + j])
            volts[j] = drives[j].control(float(y[2 + j]))
        held[0], held[1] = plant.held_disturbance(t_ns)
        t0 = t_ns * 1e-9
        t1 = (t_ns + loop_ns) * 1e-9
        sol = solve_ivp(rhs, (t0, t1), y, method="RK45", rtol=rtol, atol=atol, first_step=t1 - t0)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at t = {t0}: {sol.message}")
        y = sol.y[:, -1]
        segments += 1
        t_ns += loop_ns
    return ScipyResult(
        np.array(rows_t),
        np.array(rows_q),
        np.array(rows_qd),
        time.perf_counter() - wall0,
        calls[0],
        segments,
    )


def ideal_encoder(scenario: engine.Scenario) -> engine.Scenario:
    """``scenario`` with unquantised angles: tiny state differences cannot flip a Hall state."""
    sim = replace(scenario.sim, sensors=replace(scenario.sim.sensors, quantise=False))
    return replace(scenario, sim=sim)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; write bench/results/engine.json."""
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--law", default="smc", choices=("smc", "nismc", "hnismc"))
    ap.add_argument("--rtol", type=float, default=1e-6, help="solve_ivp rtol of the baseline")
    ap.add_argument("--atol", type=float, default=1e-9, help="solve_ivp atol of the baseline")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})  # one core
    duration = 0.5 if args.quick else 10.0
    scenario = engine.default_scenario(args.law, duration=duration)
    runs = 2 if args.quick else 7
    engine.run(engine.default_scenario(args.law, duration=0.05))  # warm-up (imports, caches)
    engine.run(engine.default_scenario(args.law, duration=0.05), compiled=False)
    walls: list[float] = []
    cpus: list[float] = []
    result = None
    for _ in range(runs):
        c0 = time.process_time()
        result = engine.run(scenario)
        cpus.append(time.process_time() - c0)
        walls.append(result.wall_time)
    assert result is not None
    wall = min(walls)
    py_walls = []
    for _ in range(1 if args.quick else 2):
        py = engine.run(scenario, compiled=False)
        py_walls.append(py.wall_time)
    for name, a in result.arrays().items():
        if not np.array_equal(a, py.arrays()[name]):
            raise AssertionError(f"compiled and Python paths differ in {name}")
    py_wall = min(py_walls)
    cpu0 = time.process_time()
    base = scipy_run(scenario, args.rtol, args.atol)
    base_cpu = time.process_time() - cpu0
    if base.t.shape != result.t.shape or not np.array_equal(base.t, result.t):
        raise AssertionError("baseline and engine ticks differ")
    dq = float(np.max(np.abs(base.q_true - result.q_true)))
    dqd = float(np.max(np.abs(base.qd_true - result.qd_true)))
    # Accuracy on a window with an ideal encoder, against a converged solve_ivp solution.
    window = 0.25 if args.quick else 1.0
    acc = ideal_encoder(engine.default_scenario(args.law, duration=window))
    e_acc = engine.run(acc)
    b_acc = scipy_run(acc, args.rtol, args.atol)
    ref = scipy_run(acc, 1e-11, 1e-13)
    err_engine = float(np.max(np.abs(e_acc.q_true - ref.q_true)))
    err_base = float(np.max(np.abs(b_acc.q_true - ref.q_true)))
    rtf = duration / wall
    rtf_base = duration / base.wall_time
    n_sub = round(duration * 1e9) // scenario.sim.substep_ns
    figures = [
        common.Figure(
            f"compiled engine real-time factor ({args.law}, {duration:g} s, one core)",
            rtf,
            "x real time",
            duration / py_wall,
            common.goal("value >= 300"),
            note="baseline: the Python path (compiled=False) of the same run, bit-identical; "
            f"best of {runs} wall times; CPU-time factor {duration / min(cpus):.0f}x",
        ),
        common.Figure(
            f"engine real-time factor vs scipy ({args.law}, {duration:g} s)",
            rtf,
            "x real time",
            rtf_base,
            common.goal("ratio >= 1000"),
            note=f"baseline: solve_ivp RK45 rtol {args.rtol:g} atol {args.atol:g}",
        ),
        common.Figure(
            f"engine CPU-time factor vs scipy's ({args.law}, {duration:g} s)",
            duration / min(cpus),
            "x real time",
            duration / base_cpu,
            note="both CPU times of this process on one core: less moved by other work on "
            "the machine than the wall times (the goal is the wall-time ratio's)",
        ),
        common.Figure("engine wall time", wall, "s", base.wall_time),
        common.Figure(
            "engine cost per plant sub-step",
            wall / n_sub * 1e6,
            "us",
            base.wall_time / base.segments * 1e6,
            note="baseline: per solve_ivp call (one 50 us current-loop period)",
        ),
        common.Figure(
            "closed-loop max |q_engine - q_scipy|",
            dq,
            "rad",
            None,
            note="Hall-quantised default scenario: includes Hall-state flips (1 state 1.3e-3 rad)",
        ),
        common.Figure("closed-loop max |qd_engine - qd_scipy|", dqd, "rad/s", None),
        common.Figure(
            f"engine error vs converged ({window:g} s, ideal encoder)",
            err_engine,
            "rad",
            err_base,
            note="baseline = solve_ivp at the benchmark tolerance; reference rtol 1e-11",
        ),
    ]
    extra = {
        "law": args.law,
        "duration_s": duration,
        "engine_wall_s": walls,
        "engine_cpu_s": cpus,
        "python_path_wall_s": py_walls,
        "scipy_wall_s": base.wall_time,
        "scipy_cpu_s": base_cpu,
        "scipy_rhs_calls": base.rhs_calls,
        "scipy_segments": base.segments,
        "scipy_rhs_calls_per_segment": base.rhs_calls / base.segments,
        "accuracy_window_s": window,
    }
    common.write_results(BENCH, figures, args.out, quick=args.quick, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
