"""The drive node's cycle: one SYNC, the drives' answer, a command, its safety checks. No ROS.

Per cycle ``k`` (``t_ns = k * period``, the SYNC period):

1. :meth:`Master.sync`: SYNC out, wait (``tpdo_timeout``) for every drive's TPDO1;
   ``max_missed`` missed cycles in a row are a fault;
2. the sample: joint angles from the Hall increments, velocities from them by the sim's
   own estimator (:class:`arm2dof_control.core.estimator.JointSensor`: backward difference and
   low-pass, the paper's sensing), measured torque from torque actual;
3. faults (:meth:`Master.health`, a statusword fault bit, a drive that left *Operation
   enabled*, a joint beyond its position limits while the drives are commanded or a fresh
   command would enable them): target 0, quick stop, the loop ends with
   :attr:`DriveLoop.fault` set; a joint beyond its limits while nothing is commanded (the
   drives disabled, waiting for a command or stopped) is :attr:`DriveLoop.outside` only;
   the sample's time is the SYNC count times the period (a missed cycle is a gap);
4. the command: ``internal`` steps the :class:`~arm2dof_control.core.controller.Controller`
   on the sample (no DDS hop; with ``hold_start`` its reference is, from cycle 0 on, a
   hold of the position measured in cycle 0, at rest); ``external`` takes the latest
   command given to :meth:`DriveLoop.command` if it is younger than ``command_timeout``,
   else target 0 and quick stop (and, unless ``reenable``, the drives stay stopped);
5. limits (the controller's torque limit, the drive's current limit as per mille), RPDO1
   (targets) and, on change, RPDO2 (controlwords); ``on_cycle`` gets everything;
6. with ``pace`` the next SYNC waits for its wall-clock time (a sleep: no busy-wait, which
   took CPU from the emulated drives and, under SCHED_FIFO, a whole core; a cycle over its
   time is counted late and the next SYNC goes out at once, without catching up), else it
   follows at once (lockstep with the emulator: deterministic, never for a real drive);
7. with ``duration_ns`` > 0 the cycle whose sample time reaches it is the last: target 0
   and quick stop are sent and the loop ends in phase ``done`` (a run of fixed length, as
   the offline engine's ``duration``: samples at ``t = 0, period, ..., duration``).

``external`` enables the drives in the cycle (RPDO2) once a fresh command is there;
``internal`` expects them enabled before the first cycle (:meth:`Master.enable_sdo`), so
the loop is closed from cycle 0 as in the offline engine.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from arm2dof_control.core.controller import Controller, ControlStep, InputRejected
from arm2dof_control.core.estimator import JointSensor, SensorParams
from arm2dof_control.core.reference import Hold, ReferenceSpecError
from arm2dof_control.drive import cia402
from arm2dof_control.drive.canopen.master import Fault, Master
from arm2dof_control.drive.cia402 import State

Pair = tuple[float, float]
#: Command kinds :meth:`DriveLoop.command` takes: joint torque (N m) or motor current (A).
TORQUE, CURRENT = "torque", "current"
#: Loop phases (``DriveLoop.phase``).
ARMED, RUNNING, TIMED_OUT, FAULTED, STOPPED = "armed", "running", "timed_out", "fault", "stopped"
DONE = "done"
#: Cycle latencies kept for the percentiles (a ring).
LATENCY_RING = 4096

#: Warn/error levels of the cycle's timing on /diagnostics: ros2_control's controller
#: manager defaults (ros-controls/ros2_control, controller_manager/src/
#: controller_manager_parameters.yaml, ``diagnostics.threshold.controllers.*``):
#: periodicity mean error and standard deviation (Hz) warn 5 / error 10, execution time
#: mean (us) warn 1000 / error 2000, its standard deviation (us) warn 100 / error 200.
TIMING_LEVELS: dict[str, tuple[float, float]] = {
    "periodicity_mean_error_hz": (5.0, 10.0),
    "periodicity_stddev_hz": (5.0, 10.0),
    "execution_time_mean_us": (1000.0, 2000.0),
    "execution_time_stddev_us": (100.0, 200.0),
}


@dataclass(frozen=True)
class TimingStats:
    """The cycle's timing over the kept cycles, as ros2_control's controller manager reports
    an update loop's: the cycle period (between SYNC sends) and its rate, and the execution
    time (cycle start to the end of its work: SYNC, TPDO wait, command, RPDOs)."""

    cycles: int
    period_mean_us: float
    period_jitter_us: float  # standard deviation of the period
    periodicity_mean_hz: float
    periodicity_mean_error_hz: float  # |mean rate - SYNC rate|
    periodicity_stddev_hz: float
    execution_time_mean_us: float
    execution_time_stddev_us: float

    def levels(self) -> tuple[int, list[str]]:
        """0 ok, 1 warn, 2 error (:data:`TIMING_LEVELS`), and a phrase per exceeded level."""
        worst, why = 0, []
        for key, (warn, error) in TIMING_LEVELS.items():
            x = float(getattr(self, key))
            level = 2 if x > error else 1 if x > warn else 0
            if level:
                name = ("error" if level == 2 else "warn") + f" {error if level == 2 else warn:g}"
                why.append(f"{key} {x:.1f} > {name}")
            worst = max(worst, level)
        return worst, why


def _mean_std(xs: list[float]) -> tuple[float, float]:
    n = len(xs)
    if n == 0:
        return 0.0, 0.0
    m = sum(xs) / n
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / n)


@dataclass(frozen=True)
class LoopConfig:
    """Timing and safety settings of the cycle (see the module docstring); times in s.
    :attr:`DriveLoop.cfg` may be replaced while the loop runs: each cycle reads it anew
    (``period_ns``, ``pace`` and ``duration_ns`` are read once, at the start)."""

    period_ns: int = 1_000_000
    pace: bool = True
    tpdo_timeout: float = 0.01
    max_missed: int = 10
    command_timeout: float = 0.05
    enable_timeout: float = 1.0
    reenable: bool = False
    torque_limit: tuple[float, float] = (math.inf, math.inf)
    duration_ns: int = 0


@dataclass
class Cycle:
    """What one cycle measured and wrote (SI units, joint order)."""

    k: int
    t_ns: int
    q: tuple[float, float]
    qd: tuple[float, float]
    effort: tuple[float, float]
    velocity: tuple[float, float]
    current: tuple[float, float]
    states: tuple[State, State]
    targets: tuple[int, int]
    tau: tuple[float, float]
    step: ControlStep | None
    latency: float


class DriveLoop:
    """The cycle of :mod:`arm2dof_control.drive.canopen.loop` on ``master``; :meth:`run` blocks."""

    def __init__(
        self,
        master: Master,
        cfg: LoopConfig,
        sensors: SensorParams,
        controller: Controller | None,
        on_cycle: Callable[[Cycle], None] | None = None,
        hold_start: bool = False,
    ) -> None:
        self.master = master
        self.cfg = cfg
        self.controller = controller
        #: Internal: the reference holds the position measured in cycle 0 (module docstring).
        self.hold_start = hold_start
        #: Held while the controller steps (another thread replaces its reference under it).
        self.step_lock = threading.Lock()
        self.on_cycle = on_cycle
        self.units = master.units
        period = cfg.period_ns * 1e-9
        self._sensors = [JointSensor(sensors, u.drive.gear_ratio, period) for u in self.units]
        self.phase = RUNNING if controller is not None else ARMED
        self.fault: Fault | None = None
        #: The joint beyond its position limits in the latest cycle, (joint, 0, text), while
        #: nothing is commanded (then it is no fault: a disabled arm may rest anywhere).
        self.outside: tuple[int, int, str] | None = None
        #: The SYNC time (ns, as ``Cycle.t_ns``) of the cycle that wrote the fault's zero targets.
        self.fault_t_ns = 0
        self.k = 0
        self.missed = 0
        self.missed_in_row = 0
        self.late = 0
        self.timeouts = 0
        self.latencies = [0.0] * LATENCY_RING
        #: Cycle periods (between cycle starts) and execution times (s), the last
        #: LATENCY_RING cycles of the run (:meth:`timing`).
        self.periods: deque[float] = deque(maxlen=LATENCY_RING)
        self.exec_times: deque[float] = deque(maxlen=LATENCY_RING)
        self.last: Cycle | None = None
        self._cmd: tuple[str, tuple[float, float], float] | None = None
        # Internal: the drives were enabled by SDO, so the controlword stays enable operation.
        first = cia402.ENABLE_OPERATION if controller is not None else cia402.SHUTDOWN
        self._words = [first, first]
        self._enable_deadline = 0.0
        self._stop = threading.Event()
        self._halt = threading.Event()
        self._sync0 = master.syncs + 1  # the first SYNC of this loop is t = 0

    # ------------------------------------------------------------------ inputs
    def command(self, kind: str, values: tuple[float, float]) -> None:
        """External mode: the latest valid command (finite values; checked by the caller),
        stamped with the monotonic clock now."""
        self._cmd = (kind, values, time.monotonic())

    def stop(self) -> None:
        """Ask :meth:`run` to end after the current cycle."""
        self._stop.set()

    def halt(self) -> None:
        """Ask :meth:`run` to end the run after the current cycle as a run of
        ``duration_ns`` ends: target 0 and quick stop, phase ``done``."""
        self._halt.set()

    def _fresh(self, now: float) -> tuple[str, tuple[float, float]] | None:
        cmd = self._cmd
        if cmd is None or now - cmd[2] > self.cfg.command_timeout:
            return None
        return cmd[0], cmd[1]

    # ------------------------------------------------------------------ the cycle
    def run(self) -> None:
        """Cycle until :meth:`stop` or a fault (then targets 0 and quick stop are sent)."""
        cfg = self.cfg
        period = cfg.period_ns * 1e-9
        next_t = time.perf_counter()
        prev: float | None = None
        while not self._stop.is_set():
            t0 = time.perf_counter()
            ok = self._cycle(t0)
            self._time(prev, t0, time.perf_counter())
            prev = t0
            if not ok:
                break
            last = self.last
            done = cfg.duration_ns > 0 and last is not None and last.t_ns >= cfg.duration_ns
            if done or self._halt.is_set():
                self._finish()
                break
            if cfg.pace:
                next_t += period
                now = time.perf_counter()
                if now > next_t:
                    self.late += 1
                    next_t = now  # no burst of SYNCs to catch up
                else:
                    time.sleep(next_t - now)
        if self.phase not in (FAULTED, DONE):
            self.phase = STOPPED

    def _time(self, prev: float | None, t0: float, t1: float) -> None:
        """Keep this cycle's period and execution time (the last LATENCY_RING of each)."""
        if prev is not None:
            self.periods.append(t0 - prev)
        self.exec_times.append(t1 - t0)

    def timing(self) -> TimingStats:
        """Period, rate and execution time statistics of the kept cycles."""
        periods, execs = list(self.periods), list(self.exec_times)
        p_mean, p_std = _mean_std(periods)
        rates = [1.0 / p for p in periods if p > 0.0]
        r_mean, r_std = _mean_std(rates)
        e_mean, e_std = _mean_std(execs)
        want = 1e9 / self.cfg.period_ns
        return TimingStats(
            cycles=len(execs),
            period_mean_us=p_mean * 1e6,
            period_jitter_us=p_std * 1e6,
            periodicity_mean_hz=r_mean,
            periodicity_mean_error_hz=abs(r_mean - want) if rates else 0.0,
            periodicity_stddev_hz=r_std,
            execution_time_mean_us=e_mean * 1e6,
            execution_time_stddev_us=e_std * 1e6,
        )

    def _finish(self) -> None:
        """The end of a run of ``duration_ns``: target 0 and quick stop, phase ``done``."""
        self.phase = DONE
        n = len(self.units)
        self.master.write_targets([0] * n)
        self.master.write_controlwords([cia402.QUICK_STOP] * n)
        self.master.release()

    def _fail(self, fault: Fault) -> bool:
        self.fault = fault
        self.fault_t_ns = (self.master.syncs - self._sync0) * self.cfg.period_ns
        self.phase = FAULTED
        n = len(self.units)
        self.master.write_targets([0] * n)
        self.master.write_controlwords([cia402.QUICK_STOP] * n)
        self.master.release()
        return False

    def _cycle(self, t0: float) -> bool:
        m, cfg = self.master, self.cfg
        got = m.sync(cfg.tpdo_timeout)
        fault = m.health()
        if fault is not None:
            return self._fail(fault)
        if not got:
            self.missed += 1
            self.missed_in_row += 1
            if self.missed_in_row >= cfg.max_missed:
                # A silent drive is named; both silent: the bus.
                gone = m.missing
                joint = gone[0] if len(gone) == 1 else None
                which = "" if joint is not None else " from any drive"
                text = f"no TPDO1{which} in {self.missed_in_row} cycles in a row"
                return self._fail(Fault("pdo", joint, 0, text))
            return True
        self.missed_in_row = 0
        fb = m.feedback
        u0, u1 = self.units
        q = (u0.position(fb.position[0]), u1.position(fb.position[1]))
        if self.k == 0:
            meas = [s.reset(x, 0.0) for s, x in zip(self._sensors, q, strict=True)]
        else:
            meas = [s.sample(x) for s, x in zip(self._sensors, q, strict=True)]
        qm = (meas[0][0], meas[1][0])
        qd = (meas[0][1], meas[1][1])
        states = (cia402.decode_state(fb.statusword[0]), cia402.decode_state(fb.statusword[1]))
        for j, (sw, st) in enumerate(zip(fb.statusword, states, strict=True)):
            if sw & cia402.SW_FAULT:
                return self._fail(Fault("statusword", j, 0, f"statusword 0x{sw:04X}: {st.value}"))
        fresh = None if self.controller is not None else self._fresh(time.monotonic())
        self.outside = self._outside(q)
        if self.outside is not None and self._commanding(fresh):
            return self._fail(Fault("limit", *self.outside))
        # Time is the SYNC count: a missed cycle leaves a gap in the stamps (and is counted).
        t_ns = (m.syncs - self._sync0) * cfg.period_ns
        step: ControlStep | None = None
        tau = (0.0, 0.0)
        targets = (0, 0)
        if self.phase == RUNNING and any(s is not State.OPERATION_ENABLED for s in states):
            bad = next(j for j, s in enumerate(states) if s is not State.OPERATION_ENABLED)
            text = f"drive left operation enabled: {states[bad].value}"
            return self._fail(Fault("enable", bad, 0, text))
        if self.controller is not None:
            try:
                with self.step_lock:
                    if self.k == 0 and self.hold_start:
                        self.controller.set_reference(Hold(qm))
                    step = self.controller.step(t_ns * 1e-9, qm, qd)
            except (InputRejected, ReferenceSpecError) as exc:
                return self._fail(Fault("input", None, 0, str(exc)))
            tau = step.tau
            targets = (u0.per_mille_for_torque(tau[0]), u1.per_mille_for_torque(tau[1]))
        else:
            targets, tau = self._external(fresh, states, t0)
            if self.phase == FAULTED:
                return False
        m.write_targets(targets)
        m.write_controlwords(self._words)
        latency = time.perf_counter() - t0
        self.latencies[self.k % LATENCY_RING] = latency
        vel = (u0.velocity(fb.velocity[0]), u1.velocity(fb.velocity[1]))
        cur = (u0.current_of_raw(fb.current[0]), u1.current_of_raw(fb.current[1]))
        effort = (u0.torque(fb.torque[0]), u1.torque(fb.torque[1]))
        cyc = Cycle(self.k, t_ns, qm, qd, effort, vel, cur, states, targets, tau, step, latency)
        self.last = cyc
        self.k += 1
        if self.on_cycle is not None:
            self.on_cycle(cyc)
        return True

    def _outside(self, q: Pair) -> tuple[int, int, str] | None:
        """The first joint beyond its position limits as (joint, code 0, text), else None."""
        for j, u in enumerate(self.units):
            if not u.within_limits(q[j]):
                jd = u.joint
                text = f"q = {q[j]:.4f} rad beyond [{jd.position_min:g}, {jd.position_max:g}]"
                return j, 0, text
        return None

    def _commanding(self, fresh: tuple[str, tuple[float, float]] | None) -> bool:
        """True if this cycle commands the drives or starts enabling them: running, or a
        fresh command that would enable them (armed, or timed out with ``reenable``)."""
        if self.phase == RUNNING:
            return True
        if fresh is None:
            return False
        return self.phase == ARMED or (self.phase == TIMED_OUT and self.cfg.reenable)

    def _limited(self, kind: str, values: tuple[float, float]) -> tuple[tuple[int, int], Pair]:
        """Per mille targets and the joint torques they mean, after every limit."""
        out, tau = [], []
        for u, x, lim in zip(self.units, values, self.cfg.torque_limit, strict=True):
            if kind == CURRENT:
                pm = u.per_mille_for_current(x)
            else:
                pm = u.per_mille_for_torque(min(max(x, -lim), lim))
            out.append(pm)
            tau.append(u.torque(pm))
        return (out[0], out[1]), (tau[0], tau[1])

    def _external(
        self,
        fresh: tuple[str, tuple[float, float]] | None,
        states: tuple[State, State],
        t0: float,
    ) -> tuple[tuple[int, int], Pair]:
        """Targets, torques and controlwords of an external-mode cycle."""
        zero = ((0, 0), (0.0, 0.0))
        if self.phase == RUNNING and fresh is None:
            self.phase = TIMED_OUT
            self.timeouts += 1
            self._words = [cia402.QUICK_STOP, cia402.QUICK_STOP]
            return zero
        if self.phase == TIMED_OUT:
            if fresh is None or not self.cfg.reenable:
                return zero
            self.phase = ARMED
        if self.phase == ARMED:
            if fresh is None:
                self._enable_deadline = 0.0
                self._words = [cia402.SHUTDOWN, cia402.SHUTDOWN]
                return zero
            if self._enable_deadline == 0.0:
                self._enable_deadline = t0 + self.cfg.enable_timeout
            if all(s is State.OPERATION_ENABLED for s in states):
                self.phase = RUNNING
            elif t0 > self._enable_deadline:
                bad = next(j for j, s in enumerate(states) if s is not State.OPERATION_ENABLED)
                text = (
                    f"did not reach operation enabled within {self.cfg.enable_timeout:g} s "
                    f"(state {states[bad].value})"
                )
                self._fail(Fault("enable", bad, 0, text))
                return zero
            else:
                self._words = [
                    cia402.next_controlword(s, fault_reset_high=bool(w & cia402.CW_FAULT_RESET))
                    or cia402.ENABLE_OPERATION
                    for s, w in zip(states, self._words, strict=True)
                ]
                return zero
        assert fresh is not None
        self._words = [cia402.ENABLE_OPERATION, cia402.ENABLE_OPERATION]
        return self._limited(*fresh)

    # ------------------------------------------------------------------ figures
    def latency_percentiles(self) -> tuple[float, float, float]:
        """p50, p99 and max of the kept cycle latencies (s; SYNC out to RPDO written)."""
        n = min(self.k, LATENCY_RING)
        if n == 0:
            return 0.0, 0.0, 0.0
        xs = sorted(self.latencies[:n])
        return xs[n // 2], xs[min(n - 1, (99 * n) // 100)], xs[-1]
