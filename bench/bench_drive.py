"""The drive cycle at 1 kHz SYNC over the loopback multicast bus: timeliness, latency, bus load.

Processes, as on the rig but with the emulated drives, on the loopback-only multicast CAN
bus (:class:`arm2dof_control.drive.canopen.bus.LoopbackMulticastBus`, a channel of the
run's own): ``drive_emulator --timing`` and ``drive_node`` (``pace: true``, 1 kHz SYNC on the wall
clock), configured and activated through its lifecycle services. Set-ups:

- ``internal``: ``control: internal``, the law (SMC) in the drive node at each SYNC;
- ``external``: ``control: external``, ``controller_node`` (``rate_hz: 0``: a step on each
  ``/joint_states`` sample) commanding over DDS (``/effort_controller/commands``);
  (``command_timeout`` 0.25 s with ``reenable``, wide position limits: a command gap
  quick-stops the drives, is counted, and the run goes on);
- both: ``max_missed_cycles`` 1000 and ``profile.heartbeat_timeout`` 2 s, so a stall of
  the shared machine is counted instead of ending the run;
- baseline ``bare``: ``bench/can_echo.py``, the same frames per cycle over the same bus
  between two processes, without CANopen, control or ROS.

Definitions (per SYNC, over the measurement window):

- *answered within the period*: both drives' target torques (RPDO1) reached the drive
  (the emulator) less than one SYNC period after the SYNC did. Measured in the emulator's
  receive thread on CLOCK_MONOTONIC (:class:`arm2dof_sim.drive_emulator.Timing`);
- *cycle latency at the drive*: SYNC arrival to the arrival of the second target torque,
  there (what a drive latching its target at the next SYNC sees); p50 and p99;
- *master: late cycles*: cycles whose next SYNC went out after its time (the drive node's
  ``late_cycles`` on /diagnostics); *master latency*: SYNC handed to the bus to both
  RPDO1 handed to the bus, on the drive node's clock (its ``latency_p50/p99_us``, the last
  4096 cycles); *missed*: cycles without both TPDO1 within ``tpdo_timeout`` (10 ms);
- *CAN frames per cycle*: every frame the drives received or sent between the first and
  the last SYNC, per cycle; *bus load*: their bits on the wire (:func:`pdo.frame_bits`, no
  stuffing) per cycle over 1 Mbit/s x 1 ms; baseline: the mapping's model
  (:func:`pdo.cycle_load`);
- CPU of each process over the window, % of one core (``/proc/<pid>/stat``).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import common
import numpy as np

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.processes import ProcessGroup
from arm2dof_control.drive import pdo
from arm2dof_control.drive.canopen.bus import private_channel

BENCH = "drive"
PERIOD = 1e-3
DRIVE = "/" + ifc.DRIVE_NODE


@dataclass
class CycleRun:
    """What one set-up measured (s, %, counts)."""

    name: str
    cycles: int = 0
    answered: float = math.nan  # fraction
    latency_p50: float = math.nan
    latency_p99: float = math.nan
    sync_interval_p99: float = math.nan
    master_late: float = math.nan  # fraction
    master_p50: float = math.nan
    master_p99: float = math.nan
    missed: float = math.nan
    timeouts: float = math.nan  # external: command timeouts in the window
    frames_per_cycle: float = math.nan
    bus_load: float = math.nan  # fraction
    cpu: dict[str, float] = field(default_factory=dict)
    diagnostics: list[dict[str, str]] = field(default_factory=list)
    load_avg: tuple[float, float] = (math.nan, math.nan)


def drive_side(path: Path, t0: float, t1: float) -> dict[str, float]:
    """The drive-side figures of a ``--timing`` file over SYNCs in ``[t0, t1]``."""
    d = np.load(path)
    sync, rpdo, counters = d["sync"], d["rpdo"], d["counters"]
    n = sync.size
    if n < 10:
        raise RuntimeError(f"{path}: only {n} SYNCs")
    arrival = np.full((n, 2), np.inf)
    for count, j, t in rpdo:  # the first target torque of each drive after SYNC count
        i, jj = int(count) - 1, int(j)
        if 0 <= i < n and arrival[i, jj] == np.inf:
            arrival[i, jj] = t
    lat = arrival.max(axis=1) - sync
    keep = (sync >= t0) & (sync <= t1)
    keep[-1] = False  # the last SYNC's answer may be cut off by the stop
    if keep.sum() < 10:
        raise RuntimeError(f"{path}: only {keep.sum()} SYNCs in the window")
    w = lat[keep]
    dt = np.diff(sync[keep])
    (rx0, tx0, b0), (rx1, tx1, b1) = counters
    per = max(1, n - 1)
    return {
        "cycles": int(keep.sum()),
        "answered": float(np.mean(w < PERIOD)),
        "latency_p50": float(np.percentile(w[np.isfinite(w)], 50)),
        "latency_p99": float(np.percentile(w, 99)) if np.isfinite(w).mean() >= 0.99 else math.inf,
        "sync_interval_p99": float(np.percentile(dt, 99)),
        "frames_per_cycle": float((rx1 - rx0 + tx1 - tx0) / per),
        "bus_load": float((b1 - b0) / per / (1e6 * PERIOD)),
    }


_CHANNELS = iter(range(1000))


def fresh_channel() -> str:
    """A loopback multicast bus of this run's own (each set-up its own port)."""
    return private_channel(next(_CHANNELS))


def measure_cpu(
    procs: list[common.Proc], settle: float, window: float, wait: Any = time.sleep
) -> tuple[float, float, dict[str, float]]:
    """Wait ``settle``, then sample CPU over ``window`` s; the window's monotonic bounds and
    each process's CPU in it (% of a core). ``wait(seconds)`` passes the time (the ROS side
    spins its node in it)."""
    end = time.monotonic() + settle
    while time.monotonic() < end:
        wait(0.1)
    for p in procs:
        p.sample_cpu()
    t0, w0 = time.monotonic(), time.time_ns()
    end = t0 + window
    while time.monotonic() < end:
        wait(min(0.5, max(0.0, end - time.monotonic())))
        for p in procs:
            if not p.running():
                raise RuntimeError(f"{p.name} exited early\n{p.tail()}")
            p.sample_cpu()
    t1, w1 = time.monotonic(), time.time_ns()
    for p in procs:
        p.sample_cpu()
    span = (w1 - w0) * 1e-9
    return t0, t1, {p.name: 100.0 * p.cpu_between(w0, w1) / span for p in procs}


def run_bare(domain: int, settle: float, window: float, tmp: Path, rt: int) -> CycleRun:
    """The baseline: can_echo master and drive over the same bus."""
    d = tmp / f"bare_rt{rt}"
    env = common.ros_env(domain, d)
    out = CycleRun("bare")
    prio = ("--rt-priority", str(rt))
    load0 = os.getloadavg()[0]
    echo = str(common.BENCH_DIR / "can_echo.py")
    with ProcessGroup(d) as group:
        url = fresh_channel()
        drv = group.add(
            common.Proc(
                "drive",
                common.python_argv(echo, "drive", url, str(d / "drive.npz"), *prio),
                env,
                d / "drive.log",
            )
        )
        drv.wait_ready(log_line="ready", timeout=60.0)
        master = group.add(
            common.Proc(
                "master",
                common.python_argv(
                    echo,
                    "master",
                    url,
                    str(d / "master.npz"),
                    "--seconds",
                    f"{settle + window + 1.0:g}",
                    *prio,
                ),
                env,
                d / "master.log",
            )
        )
        t0, t1, out.cpu = measure_cpu([drv, master], settle, window)
        if master.wait(60.0) != 0:
            raise RuntimeError(f"can_echo master failed\n{master.tail()}")
        drv.stop(10.0)
    vars(out).update(drive_side(d / "drive.npz", t0, t1))
    m = np.load(d / "master.npz")
    lat = m["latency"]
    out.master_late = float(m["late"]) / max(1, int(m["cycles"]))
    out.master_p50 = float(np.percentile(lat, 50))
    out.master_p99 = float(np.percentile(lat, 99))
    out.missed = float(m["missed"])
    out.load_avg = (round(load0, 2), round(os.getloadavg()[0], 2))
    return out


class Ros:
    """The bench's own rclpy node on ``domain``: lifecycle calls, /diagnostics of the drive."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.rclpy = rclpy
        rclpy.init(domain_id=domain)
        self.node = rclpy.create_node("bench_drive", start_parameter_services=False)
        self.diag: list[tuple[float, dict[str, str]]] = []
        self.node.create_subscription(DiagnosticArray, ifc.DIAGNOSTICS.path, self._on_diag, 10)

    def _on_diag(self, msg: Any) -> None:
        for st in msg.status:
            if st.name == f"{ifc.DRIVE_NODE}: drives":
                self.diag.append((time.monotonic(), {kv.key: kv.value for kv in st.values}))

    def spin_until(self, pred: Any, timeout: float) -> bool:
        """Spin until ``pred()`` or ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                return False
            self.rclpy.spin_once(self.node, timeout_sec=0.05)
        return True

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds`` (messages are taken as they come: their time is right)."""
        self.spin_until(lambda: False, seconds)

    def diag_after(self, t: float, timeout: float = 10.0) -> dict[str, str]:
        """The first drive-node diagnostics with ``cycles`` received after monotonic ``t``."""
        ok = self.spin_until(lambda: any(ts > t and "cycles" in v for ts, v in self.diag), timeout)
        if not ok:
            raise RuntimeError("no /diagnostics from the drive node")
        return next(v for ts, v in self.diag if ts > t and "cycles" in v)

    def transition(self, label: str) -> None:
        """A lifecycle transition of the drive node; RuntimeError if refused."""
        from arm2dof_control.apps.lifecycle import change_state

        if not change_state(self.node, DRIVE, label, 30.0):
            raise RuntimeError(f"drive node: {label} failed")

    def close(self) -> None:
        """Destroy the node, shut rclpy down."""
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_chain(
    name: str,
    domain: int,
    settle: float,
    window: float,
    tmp: Path,
    drive_args: list[str],
    rt: int,
) -> CycleRun:
    """Emulator, drive node (+ controller_node for ``external``); measure a window.
    ``rt`` > 0: SCHED_FIFO at that priority for each process (the drive node's
    ``rt_priority``)."""
    d = tmp / f"{name}_rt{rt}"
    d.mkdir(parents=True)
    env = common.ros_env(domain, d)
    out = CycleRun(name)
    load0 = os.getloadavg()[0]
    timing = d / "timing.npz"
    ros = Ros(domain)
    try:
        external = "control:=external" in drive_args
        between = []
        if external:
            ctrl_yaml = common.params_file(d / "ctrl.yaml", ifc.CONTROLLER_NODE)
            argv = common.python_argv(
                "arm2dof_control.nodes.controller_node",
                *("--ros-args", "--params-file", str(ctrl_yaml)),
                *("-p", "rate_hz:=0.0", "-p", f"rt_priority:={rt}"),
            )
            between.append(("controller", argv))
        with common.drive_chain(
            d,
            env,
            fresh_channel(),
            rt,
            emulator_args=(
                *("--timing", str(timing)),
                *("--q0", "0", "0"),  # the default scenario's start, not the rest pose
            ),
            drive_args=(
                # A stall of the shared machine is counted, not a fault: the emulator's
                # heartbeat thread (0.36 s gaps seen without SCHED_FIFO, over the 0.35 s
                # timeout).
                *("-p", "profile.heartbeat_timeout:=2.0"),
                # The same for the drives' watchdog of the master (bench_watchdog.py
                # measures the default).
                *("-p", "watchdog.consumer_timeout_ms:=2000"),
                *("-p", f"rt_priority:={rt}"),
                *drive_args,
            ),
            between=between,
        ) as chain:
            emu, drive, procs = chain.emulator, chain.drive, chain.procs
            if external:
                ok = ros.spin_until(
                    lambda: ros.node.count_subscribers(ifc.JOINT_STATES.path) >= 1, 60.0
                )
                if not ok:
                    raise RuntimeError("controller_node did not subscribe /joint_states")
            ros.transition("configure")
            ros.transition("activate")
            t0, t1, out.cpu = measure_cpu(procs, settle, window, ros.spin_for)
            d0, d1 = ros.diag_after(t0 - 1.0), ros.diag_after(t1)
            if d1.get("phase") not in ("running", "armed", "timed_out"):
                raise RuntimeError(f"{name}: drive phase {d1.get('phase')}\n{drive.tail()}")
            ros.transition("deactivate")
            if emu.stop(10.0) != 0:
                raise RuntimeError(f"emulator exit\n{emu.tail()}")
    finally:
        ros.close()
    vars(out).update(drive_side(timing, t0, t1))
    out.diagnostics = [d0, d1]
    dc = int(d1["cycles"]) - int(d0["cycles"])
    out.master_late = (int(d1["late_cycles"]) - int(d0["late_cycles"])) / max(1, dc)
    out.missed = float(int(d1["missed_cycles"]) - int(d0["missed_cycles"]))
    out.timeouts = float(int(d1["command_timeouts"]) - int(d0["command_timeouts"]))
    out.master_p50 = float(d1["latency_p50_us"]) * 1e-6
    out.master_p99 = float(d1["latency_p99_us"]) * 1e-6
    out.load_avg = (round(load0, 2), round(os.getloadavg()[0], 2))
    return out


def figures_for(run: CycleRun, bare: CycleRun) -> list[common.Figure]:
    """The figures of one set-up against the bare echo (frames and load: the model)."""
    us = 1e6
    tag = f"[{run.name}]"
    model_frames = sum(n for _, n in pdo.cycle_frames())
    internal = run.name.startswith("internal")
    answered = "value >= 99.5" if internal else "value >= 95"  # issue 18's goals
    figs = [
        common.Figure(
            f"{tag} cycles answered within the period (at the drive)",
            run.answered * 100,
            "%",
            bare.answered * 100,
            common.goal(answered),
        ),
        common.Figure(
            f"{tag} cycle latency at the drive p50",
            run.latency_p50 * us,
            "us",
            bare.latency_p50 * us,
        ),
        common.Figure(
            f"{tag} cycle latency at the drive p99",
            run.latency_p99 * us,
            "us",
            bare.latency_p99 * us,
            common.goal("value <= 1000") if internal else (),
        ),
        common.Figure(
            f"{tag} SYNC interval p99 (at the drive)",
            run.sync_interval_p99 * us,
            "us",
            bare.sync_interval_p99 * us,
        ),
        common.Figure(
            f"{tag} master: late cycles",
            run.master_late * 100,
            "%",
            bare.master_late * 100,
            common.goal("value <= 1"),
        ),
        common.Figure(
            f"{tag} master: SYNC -> RPDO written p50",
            run.master_p50 * us,
            "us",
            bare.master_p50 * us,
        ),
        common.Figure(
            f"{tag} master: SYNC -> RPDO written p99",
            run.master_p99 * us,
            "us",
            bare.master_p99 * us,
        ),
        common.Figure(f"{tag} missed cycles", run.missed, "", bare.missed),
        common.Figure(
            f"{tag} CAN frames per cycle",
            run.frames_per_cycle,
            "",
            model_frames,
            note="baseline: the PDO mapping's model",
        ),
        common.Figure(
            f"{tag} bus load at 1 Mbit/s",
            run.bus_load * 100,
            "%",
            pdo.cycle_load(PERIOD) * 100,
            common.goal("value <= 50"),
            note="no bit stuffing; baseline: the PDO mapping's model",
        ),
    ]
    if run.name.startswith("external"):
        figs.append(common.Figure(f"{tag} command timeouts", run.timeouts, ""))
    for proc in ("emulator", "drive", "controller"):
        if proc in run.cpu:
            base = {"emulator": "drive", "drive": "master"}.get(proc, proc)
            figs.append(
                common.Figure(f"{tag} {proc} CPU", run.cpu[proc], "% core", bare.cpu.get(base))
            )
    return figs


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; write bench/results/drive.json."""
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--domain", type=int, default=None, help="first ROS domain id to use")
    ap.add_argument("--seconds", type=float, default=None, help="measurement window per run")
    ap.add_argument(
        "--only", default="", help="comma-separated set-ups (internal, external; bare always)"
    )
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=50,
        help="SCHED_FIFO priority of the second pass of every set-up (0: no second pass)",
    )
    args = ap.parse_args(argv)
    base = common.domain_base(BENCH, args.quick, args.domain)
    window = args.seconds or (3.0 if args.quick else 30.0)
    settle = 2.0
    setups = {
        "internal": ["-p", "control:=internal"],
        # A command gap over command_timeout quick-stops the drives; counted, and the
        # drives re-enabled on the next command (the arm may fall meanwhile: wide limits).
        "external": [
            *("-p", "control:=external", "-p", "command_timeout:=0.25", "-p", "reenable:=true"),
            *("-p", "profile.joint.position_min:=[-20.0, -20.0]"),
            *("-p", "profile.joint.position_max:=[20.0, 20.0]"),
        ],
    }
    chosen = [s for s in setups if not args.only or s in args.only.split(",")]
    passes = [0] if args.quick or args.rt_priority <= 0 else [0, args.rt_priority]
    runs: dict[str, CycleRun] = {}
    figures: list[common.Figure] = []
    with common.temp_dir("bench_drive_") as tmp:
        for rt in passes:
            sched = "" if rt == 0 else f", SCHED_FIFO {rt}"
            bare = run_bare(base, settle, window, tmp, rt)
            bare.name = f"bare{sched}"
            runs[bare.name] = bare
            for k, name in enumerate(chosen):
                run = run_chain(name, base + k, settle, window, tmp, setups[name], rt)
                run.name = f"{name}{sched}"
                runs[run.name] = run
                figures += figures_for(run, bare)
    extra = {
        "window_s": window,
        "passes_rt_priority": passes,
        "sync_rate_hz": 1.0 / PERIOD,
        "runs": {k: vars(v) for k, v in runs.items()},
    }
    common.write_results(BENCH, figures, args.out, quick=args.quick, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
