"""Two emulated CiA 402 drives on a CAN bus, with the simulated arm behind them.

Console script ``drive_emulator``. Each drive is an
:class:`~arm2dof_sim.emulated_drive.EmulatedDrive`, a :class:`canopen.LocalNode` whose object
dictionary is loaded from a vendor description (``--od-file``, EDS or DCF; default the EDS
made from maxon's EPOS4 dictionaries, :mod:`arm2dof_control.drive.eds`), preset as EPOS
Studio would leave it for the profile's motor (motor data 0x3001, Hall sensors 0x3000, rated
torque 0x6076, identity); what a drive does (SDO, PDO mapping, RPDOs, quick stop, heartbeat
consumer, faults) is :mod:`arm2dof_sim.emulated_drive`'s. Behind the drives is
:class:`arm2dof_sim.simulator.Simulator`, the same physics as sim_node: on each SYNC (but the
first after going operational) the simulator advances by the communication cycle period
(0x60C2, written by the master): time is SYNC-driven, so a run is deterministic whatever the
wall clock does; then the drives apply the RPDO values latched since the last SYNC and report
TPDO1 (statusword, the Hall position of the true motor angle, torque actual) and, every TPDO2
period, TPDO2 (velocity, current actual). With ``--clock wall`` the arm runs on its own clock
instead, holding the last target.

The arm starts at rest in ``--q0`` (default: the rig's rest pose,
:data:`~arm2dof_control.drive.profile.REST_POSE`, hanging; a run that reproduces an offline
scenario passes the scenario's start).

Timing (``--timing FILE.npz``, written at exit; bench/bench_drive.py): the monotonic time
(``time.perf_counter``, CLOCK_MONOTONIC, the same clock in every process) at which each
SYNC and each target torque (RPDO1) reached the emulator, with the SYNC count it followed,
and every frame the drives received and sent, with its bits on the wire
(:func:`pdo.frame_bits`).

Fault injection (``--inject KIND[:JOINT]@SECONDS`` of simulated time, joint 1 or 2, both if
omitted): ``overcurrent`` (EMCY 0x2310), ``hall`` (EMCY 0x7388), ``following_error``
(EMCY 0x8611), ``thermal`` (EMCY 0x4380): the drive sends the EMCY, logs it in 0x1003 and
goes to *Fault*; ``heartbeat_loss`` stops the
heartbeat only; ``silence`` stops every answer (PDO, SDO, heartbeat); ``refuse_enable``
keeps the drive out of *Operation enabled*.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import canopen

from arm2dof_control.drive import cia402, pdo
from arm2dof_control.drive.canopen.bus import (
    DEFAULT_GROUP,
    DEFAULT_PORT,
    UDP_MULTICAST,
    BusError,
    connect,
    multicast_channel,
    open_bus,
    set_fifo,
)
from arm2dof_control.drive.cia402 import State
from arm2dof_control.drive.eds import eds_path
from arm2dof_control.drive.profile import REST_POSE, DriveProfile, JointDrive, JointUnits
from arm2dof_sim.emulated_drive import EMCY_FAULTS, EmulatedDrive
from arm2dof_sim.offline.engine import default_scenario
from arm2dof_sim.simulator import SimConfig, Simulator

log = logging.getLogger(__name__)

#: How the emulated arm's time runs: ``sync`` (advanced by the SYNC period on each SYNC:
#: deterministic lockstep) or ``wall`` (on its own clock, as a real arm: paced runs).
CLOCKS: tuple[str, ...] = ("sync", "wall")
#: What ``--inject`` can do: the EMCY faults, and the drive falling silent or refusing.
KINDS: tuple[str, ...] = (*EMCY_FAULTS, "heartbeat_loss", "silence", "refuse_enable")
#: The EPOS4 product code the emulator reports unless told otherwise (Module 50/8).
PRODUCT_CODE = 0x65510000


@dataclass(frozen=True)
class Injection:
    """A fault to inject: ``kind`` (:data:`KINDS`), joint index (None: both), sim time (s)."""

    kind: str
    joint: int | None
    at: float

    @classmethod
    def parse(cls, text: str) -> Injection:
        """``KIND[:JOINT]@SECONDS`` (JOINT 1 or 2)."""
        what, _, when = text.partition("@")
        kind, _, joint = what.partition(":")
        if kind not in KINDS:
            raise ValueError(f"unknown fault {kind!r}; choose one of {', '.join(KINDS)}")
        if joint not in ("", "1", "2"):
            raise ValueError(f"joint must be 1 or 2, got {joint!r}")
        at = float(when) if when else 0.0
        return cls(kind, int(joint) - 1 if joint else None, at)


class _Periodic:
    """A frame sent every ``period`` s by a thread of this process (``stop``, ``update``: what
    canopen's heartbeat producer calls on the task it gets)."""

    def __init__(self, network: canopen.Network, can_id: int, data: bytes, period: float):
        self._net, self._id, self._data, self._period = network, can_id, bytes(data), period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"periodic-{can_id:X}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self._period):
            try:
                self._net.send_message(self._id, self._data)
            except Exception:  # the bus went away: the emulator is ending
                return

    def update(self, data: bytes) -> None:
        """Send ``data`` from now on."""
        self._data = bytes(data)

    def stop(self) -> None:
        """Stop sending."""
        self._stop.set()


class EmulatorNetwork(canopen.Network):
    """A :class:`canopen.Network` whose periodic frames (the heartbeat) come from a thread
    of this process, not from the bus's own periodic tasks: a killed emulator must fall
    silent at once, and the data can change at any time. Counts
    the frames (and their bits on the wire) it receives and sends."""

    frames_rx = 0
    frames_tx = 0
    bits = 0

    def notify(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """Count the frame, then dispatch it as :class:`canopen.Network` does."""
        self.frames_rx += 1
        self.bits += pdo.frame_bits(len(data))
        super().notify(can_id, data, timestamp)

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """Count the frame, then send it."""
        self.frames_tx += 1
        self.bits += pdo.frame_bits(len(data))
        super().send_message(can_id, data, remote)

    def send_periodic(  # type: ignore[override]
        self, can_id: int, data: bytes, period: float, remote: bool = False
    ) -> _Periodic:
        """Start sending ``data`` on ``can_id`` every ``period`` s."""
        return _Periodic(self, can_id, data, period)


@dataclass
class Timing:
    """Arrival times (s, CLOCK_MONOTONIC) of SYNCs and of target torques (RPDO1)."""

    sync: list[float]
    rpdo: list[tuple[int, int, float]]  # (SYNC count it followed, joint, time)
    #: The frame counters (received, sent, bits) at the first and at the latest SYNC.
    first: tuple[int, int, int] = (0, 0, 0)
    last: tuple[int, int, int] = (0, 0, 0)

    def save(self, path: str, period_ns: int) -> None:
        """Write ``path`` (.npz): ``sync``, ``rpdo`` (n x 3), ``counters`` (2 x 3: frames
        received, sent and their bits at the first and the latest SYNC), ``period_ns``."""
        import numpy as np

        np.savez(
            path,
            sync=np.array(self.sync, dtype=np.float64),
            rpdo=np.array(self.rpdo, dtype=np.float64).reshape(-1, 3),
            counters=np.array([self.first, self.last], dtype=np.int64),
            period_ns=period_ns,
        )


class DriveEmulator:
    """Two emulated drives with the simulated arm (see the module docstring)."""

    def __init__(
        self,
        network: canopen.Network,
        profile: DriveProfile,
        sim_config: SimConfig,
        injections: Sequence[Injection] = (),
        identity: tuple[int, int] | None = None,
        timing: bool = False,
        od_file: str | None = None,
        clock: str = "sync",
    ) -> None:
        if clock not in CLOCKS:
            raise ValueError(f"clock {clock!r}: choose one of {', '.join(CLOCKS)}")
        self.network = network
        #: One lock for the drives and the simulator: the bus thread and the clock thread.
        self.lock = threading.RLock()
        self.clock = clock
        if clock == "wall":  # a real drive has no command timeout: its watchdog is 0x1016
            sim_config = replace(sim_config, command_timeout=float("inf"))
        self._wall0_ns: int | None = None  # wall: perf_counter_ns at sim time 0
        self._watched: set[int] = set()
        self.timing = Timing([], []) if timing else None
        self.profile = profile
        self.sim = Simulator(sim_config)
        self.period_ns = 1_000_000
        self.syncs = 0
        self.started = False
        self.injections = sorted(injections, key=lambda i: i.at)
        vendor, product = identity if identity is not None else (profile.vendor_id, 0)
        product = product or profile.product_code or PRODUCT_CODE
        self.od_file = od_file or eds_path()
        self.drives: list[EmulatedDrive] = []
        for j, jd in enumerate(profile.joints):
            node_id = int(jd.node_id)
            od = canopen.import_od(self.od_file, node_id)
            node = canopen.LocalNode(node_id, od)
            network.add_node(node)
            const = sim_config.drives[j].constants
            d = EmulatedDrive(self, j, node, JointUnits(profile, jd, const))
            d.set("vendor_id", vendor)
            d.set("product_code", product)
            # As EPOS Studio's startup wizard leaves a drive for the profile's motor.
            d.set("serial", 0x40000000 + node_id)
            d.set("rated_torque", d.units.rated_torque_raw())
            d.set("nominal_current", d.units.nominal_current_raw())
            d.set("torque_constant", d.units.torque_constant_raw())
            d.set("pole_pairs", profile.pole_pairs)
            d.set("sensors_configuration", profile.sensors_configuration)
            d.set("main_sensor_resolution", profile.increments_per_motor_rev)
            d.set("heartbeat_time", 0)
            d.set("error_history_1", 0)
            self.drives.append(d)
        network.subscribe(0, self._on_nmt)
        network.subscribe(0x80, self._on_sync)
        self._inject_due(0)
        for d in self.drives:
            d.node.nmt.send_command(0x81)  # reset node: boot-up message
            d.node.nmt.send_command(0x80)  # -> pre-operational
        self._stop = threading.Event()
        self._ticker = threading.Thread(target=self._tick_loop, name="drive-clock", daemon=True)
        self._ticker.start()

    # -------------------------------------------------------------- own clock, heartbeat
    def watch_heartbeat(self, producer: int) -> None:
        """Receive node ``producer``'s heartbeat (0x700 + id) for the drives' consumers."""
        if producer in self._watched:
            return
        self._watched.add(producer)

        def on_heartbeat(can_id: int, data: bytearray, timestamp: float) -> None:
            with self.lock:  # the bus's receive time (the kernel's on a socket bus)
                for d in self.drives:
                    d.heartbeat_from(producer, timestamp)

        self.network.subscribe(0x700 + producer, on_heartbeat)

    def publish_od(self, d: EmulatedDrive) -> None:
        """Statusword and torque actual of drive ``d`` into its dictionary (an SDO read
        sees them between SYNCs too)."""
        pm = d.torque_actual()
        d.set("statusword", cia402.statusword(d.state))
        d.set("torque_actual", pm)

    def _tick_loop(self) -> None:
        """The drives' heartbeat consumers, at each one's deadline; with ``clock`` wall, every
        millisecond the arm moves on (the simulator to the wall time since the first SYNC,
        holding the last target) and a quick stop goes on as on a SYNC."""
        # Wall: the arm's 1 ms steps; sync: only the consumers' deadlines (and a stop check).
        period = 1e-3 if self.clock == "wall" else 0.1
        nxt = time.monotonic() + period
        while not self._stop.is_set():
            # Wake at the next tick or at the earliest consumer deadline, if sooner.
            due = min((d.deadline() for d in self.drives), default=math.inf)
            delay = min(nxt - time.monotonic(), due - time.time())
            if delay > 0:
                self._stop.wait(delay)
            mono = time.monotonic()
            if mono >= nxt:
                nxt = max(nxt + period, mono)
            now = time.time()  # the clock of the frames' receive times
            with self.lock:
                for d in self.drives:
                    d.check_consumer(now)
                if self.clock == "wall" and self._wall0_ns is not None:
                    self._advance_wall()

    def _advance_wall(self) -> None:
        h = self.sim.config.substep_ns
        t = time.perf_counter_ns() - (self._wall0_ns or 0)
        t -= t % h
        if t > self.sim.t_ns:
            self.sim.advance_to(t)
        for d in self.drives:
            d.advance()  # a quick stop runs on the drive's own clock
            self.publish_od(d)

    def close(self) -> None:
        """Stop the clock thread."""
        self._stop.set()
        self._ticker.join(2.0)

    def operational(self, d: EmulatedDrive) -> bool:
        """True if drive ``d`` is NMT operational."""
        return d.node.nmt.state == "OPERATIONAL"

    def apply_currents(self) -> None:
        """Give the simulator the drives' currents, effective at its current time."""
        self.sim.set_current_command([d.current() for d in self.drives], self.sim.t_ns)

    def target_received(self, j: int) -> None:
        """Record the arrival of a target torque for joint ``j`` (with ``timing``)."""
        if self.timing is not None:
            self.timing.rpdo.append((self.syncs, j, time.perf_counter()))

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self._on_nmt_locked()

    def _on_nmt_locked(self) -> None:
        for d in self.drives:
            if d.silent:
                continue
            if self.operational(d) and not d.mapped:
                d.read_mapping()
            elif not self.operational(d):
                d.mapped = False

    def _inject_due(self, t_ns: int) -> None:
        while self.injections and round(self.injections[0].at * 1e9) <= t_ns:
            inj = self.injections.pop(0)
            for d in self.drives if inj.joint is None else [self.drives[inj.joint]]:
                self._inject(d, inj.kind)

    def _inject(self, d: EmulatedDrive, kind: str) -> None:
        log.info("inject %s on node %d at t = %.6f s", kind, d.node.id, self.sim.t_ns * 1e-9)
        if kind in EMCY_FAULTS:
            d.fault(kind)
        elif kind == "heartbeat_loss":
            d.node.nmt.stop_heartbeat()
        elif kind == "silence":
            d.silent = True
            d.node.nmt.stop_heartbeat()
            self.network.unsubscribe(d.node.sdo.rx_cobid, d.node.sdo.on_request)
        elif kind == "refuse_enable":
            d.refuse = True

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self._on_sync_locked()

    def _on_sync_locked(self) -> None:
        active = [d for d in self.drives if not d.silent and self.operational(d) and d.mapped]
        if not active:
            return
        if self.timing is not None:
            self.timing.sync.append(time.perf_counter())
            net = self.network
            counters = (
                getattr(net, "frames_rx", 0),
                getattr(net, "frames_tx", 0),
                getattr(net, "bits", 0),
            )
            if len(self.timing.sync) == 1:
                self.timing.first = counters
            self.timing.last = counters
        if self.clock == "wall":
            if self._wall0_ns is None:
                self._wall0_ns = time.perf_counter_ns() - self.sim.t_ns
            else:
                self._advance_wall()
        elif self.started:
            self.sim.advance_to(self.sim.t_ns + self.period_ns)
        self.started = True
        self.syncs += 1
        self._inject_due(self.sim.t_ns)
        for d in active:
            if not d.silent:
                d.advance()
                d.apply_latched()
        for d in active:
            if not d.silent:
                d.on_sync(self.syncs)


def _quiet(cfg: SimConfig) -> SimConfig:
    """``cfg`` without the external disturbance (sine and noise)."""
    dist = replace(cfg.plant.disturbance, sine_amplitude=(0.0, 0.0), noise_std=(0.0, 0.0))
    return replace(cfg, plant=replace(cfg.plant, disturbance=dist))


def _sim_config(args: argparse.Namespace) -> SimConfig:
    cfg = replace(default_scenario().sim, q0=(args.q0[0], args.q0[1]), qd0=(0.0, 0.0))
    return _quiet(cfg) if args.no_disturbance else cfg


@dataclass(frozen=True)
class Sag:
    """How far the arm moves after a quick stop hits it in ``q0``: the largest
    excursion of each joint from ``q0`` (rad), when the larger one first reached 90% of
    its largest (s after the quick stop), the excursion at the end, and the drives' states
    then."""

    code: int
    q0: tuple[float, float]
    peak: tuple[float, float]
    t90: float
    end: tuple[float, float]
    states: tuple[State, State]


_sag_channels = iter(range(1 << 62))


def quick_stop_sag(
    code: int,
    q0: tuple[float, float],
    duration: float = 4.0,
    qd0: tuple[float, float] = (0.0, 0.0),
) -> Sag:
    """Quick stop (controlword 0x02) with option code ``code`` in the emulated drives, in this
    process on a python-can virtual bus of its own, the arm without disturbance: both drives
    in CST, *Operation enabled*, the target torque the gravity torque in ``q0``, quick-stop
    with the arm in ``q0`` at velocity ``qd0`` (rad/s; default standstill); then the arm and
    the drives advance in 1 ms lockstep steps for ``duration`` s."""
    import can

    from arm2dof_control.core.model import gravity

    cfg = _quiet(replace(default_scenario().sim, q0=q0, qd0=qd0))
    bus = can.Bus(channel=f"arm2dof-sag-{next(_sag_channels)}", interface="virtual")
    net = EmulatorNetwork(bus)
    net.connect()
    emu = DriveEmulator(net, DriveProfile(quick_stop_option=code), cfg)
    step = 1_000_000
    try:
        with emu.lock:
            tau = gravity(cfg.plant.arm, q0)
            for d in emu.drives:
                d.set("quick_stop_option", code)
                d.mode = cia402.MODE_CST
                d.target = d.units.per_mille_for_torque(float(tau[d.j]))
                d.set_state(State.OPERATION_ENABLED)

            def advance() -> tuple[float, float]:
                emu.sim.advance_to(emu.sim.t_ns + step)
                for d in emu.drives:
                    d.advance()
                q = emu.sim.true_state().q
                return float(q[0]), float(q[1])

            hit = emu.sim.true_state().q
            q_hit = (float(hit[0]), float(hit[1]))
            for d in emu.drives:
                d.apply_controlword(cia402.QUICK_STOP)
            dev = [advance() for _ in range(round(duration * 1e9 / step))]
            states = (emu.drives[0].state, emu.drives[1].state)
    finally:
        emu.close()
        net.disconnect()
    exc = [(abs(a - q_hit[0]), abs(b - q_hit[1])) for a, b in dev]
    peak = (max(e[0] for e in exc), max(e[1] for e in exc))
    big = 0 if peak[0] >= peak[1] else 1
    k90 = next(k for k, e in enumerate(exc) if e[big] >= 0.9 * peak[big])
    return Sag(code, q_hit, peak, (k90 + 1) * step * 1e-9, exc[-1], states)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``drive_emulator``."""
    ap = argparse.ArgumentParser(prog="drive_emulator", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--interface",
        default=UDP_MULTICAST,
        help="python-can interface (default udp_multicast: the loopback-only multicast bus)",
    )
    ap.add_argument(
        "--channel",
        default=multicast_channel(DEFAULT_PORT, DEFAULT_GROUP),
        help="bus channel (udp_multicast: GROUP[:PORT], default %(default)s)",
    )
    ap.add_argument(
        "--hop-limit", type=int, default=0, help="udp_multicast: multicast TTL (0 only)"
    )
    ap.add_argument("--bitrate", type=int, default=1_000_000)
    ap.add_argument("--node-ids", type=int, nargs=2, default=[1, 2])
    ap.add_argument("--sign", type=float, nargs=2, default=[1.0, 1.0])
    ap.add_argument("--zero-offset", type=float, nargs=2, default=[0.0, 0.0])
    ap.add_argument("--vendor-id", type=lambda s: int(s, 0), default=None)
    ap.add_argument(
        "--product-code",
        type=lambda s: int(s, 0),
        default=0,
        help=f"0x1018:2 to report (default 0x{PRODUCT_CODE:08X}, EPOS4 Module 50/8)",
    )
    ap.add_argument(
        "--od-file",
        default=None,
        help="EDS or DCF the drives' object dictionary is loaded from (default: the shipped "
        "EPOS4 EDS, config/epos4_emulated.eds)",
    )
    ap.add_argument(
        "--q0",
        type=float,
        nargs=2,
        default=list(REST_POSE),
        help="initial joint angles, at rest (rad; default: the rig's rest pose, hanging)",
    )
    ap.add_argument("--no-disturbance", action="store_true", help="no external disturbance")
    ap.add_argument("--timing", metavar="FILE.npz", help="write SYNC/RPDO timing at exit")
    ap.add_argument(
        "--clock",
        choices=CLOCKS,
        default="sync",
        help="sync: the arm advances one SYNC period per SYNC (lockstep, deterministic); "
        "wall: on its own clock from the first SYNC, holding the last target (paced runs)",
    )
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="SCHED_FIFO priority of the process (0: default scheduler), as a drive's own "
        "deterministic timing",
    )
    ap.add_argument(
        "--inject", action="append", default=[], metavar="KIND[:JOINT]@S", type=Injection.parse
    )
    return ap


def profile_of(args: argparse.Namespace) -> DriveProfile:
    """The drive profile the command line describes (node ids, signs, zero offsets)."""
    joints = tuple(
        JointDrive(node_id=float(n), sign=s, zero_offset=z)
        for n, s, z in zip(args.node_ids, args.sign, args.zero_offset, strict=True)
    )
    return DriveProfile(joints=(joints[0], joints[1]))


def _log_to_stdout() -> None:
    """This module's log lines (the injections) go to stdout, prefixed as the process's own."""
    if not log.handlers:
        handler = logging.StreamHandler(sys.stdout)
        handler.setFormatter(logging.Formatter("drive_emulator: %(message)s"))
        log.addHandler(handler)
    log.setLevel(logging.INFO)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``drive_emulator``: run until SIGINT/SIGTERM."""
    args = build_parser().parse_args(argv)
    _log_to_stdout()
    warning = set_fifo(args.rt_priority)
    if warning:
        print(f"drive_emulator: {warning}", flush=True)
    channel = args.channel
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    profile = profile_of(args)
    try:
        bus = open_bus(args.interface, channel, args.bitrate, args.hop_limit)
    except BusError as exc:
        print(f"drive_emulator: {exc}", file=sys.stderr, flush=True)
        return 2
    network = EmulatorNetwork(bus)
    watch = connect(network)
    vendor = profile.vendor_id if args.vendor_id is None else args.vendor_id
    emu = DriveEmulator(
        network,
        profile,
        _sim_config(args),
        args.inject,
        (vendor, args.product_code),
        timing=args.timing is not None,
        od_file=args.od_file,
        clock=args.clock,
    )
    print(f"drive_emulator: ready, nodes {list(profile.node_ids)} on {channel}", flush=True)
    code = 0
    try:
        while not stop.wait(0.2) and not watch.lost:
            pass
    finally:
        lost = f"bus lost ({watch.lost}), exiting after " if watch.lost else ""
        code = 1 if watch.lost else 0
        print(
            f"drive_emulator: {lost}{emu.syncs} SYNC cycles, sim t = {emu.sim.t_ns * 1e-9:.6f} s",
            flush=True,
        )
        emu.close()
        with contextlib.suppress(Exception):  # the bus may be gone already
            network.disconnect()
        if emu.timing is not None:
            emu.timing.save(args.timing, emu.period_ns)
    return code


if __name__ == "__main__":
    sys.exit(main())
