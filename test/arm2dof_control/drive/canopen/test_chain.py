"""Master, cycle and emulated drives in one process on python-can's virtual bus.

The same code the drive node and drive_emulator run, without ROS or the loopback hub:
configuration checks, the PDO mapping the emulator reads back, the CiA 402 path to
operation enabled and back, every injected fault, and the emulated lockstep run against
the offline closed loop.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace

import can
import canopen
import numpy as np
import pytest

from arm2dof_control.core.controller import Controller
from arm2dof_control.core.estimator import SensorParams
from arm2dof_control.drive import cia402, pdo
from arm2dof_control.drive.canopen.loop import Cycle, DriveLoop, LoopConfig
from arm2dof_control.drive.canopen.master import Master, MasterError
from arm2dof_control.drive.cia402 import State
from arm2dof_control.drive.eds import eds_path
from arm2dof_control.drive.profile import DriveProfile, JointDrive
from arm2dof_control.drive.watchdog import WatchdogConfig
from arm2dof_sim.drive_emulator import DriveEmulator, EmulatorNetwork, Injection
from arm2dof_sim.offline.engine import Scenario, default_scenario, run
from arm2dof_sim.simulator import SimConfig, Simulator

_channels = itertools.count()
PERIOD = 1_000_000


@dataclass
class Chain:
    emu: DriveEmulator
    master: Master
    networks: tuple[canopen.Network, canopen.Network]


@pytest.fixture
def chain_factory() -> Iterator[object]:
    made: list[Chain] = []

    def make(
        injections: tuple[Injection, ...] = (),
        identity: tuple[int, int] | None = None,
        sim: SimConfig | None = None,
        emu_profile: DriveProfile | None = None,
        profile: DriveProfile | None = None,
        watchdog: WatchdogConfig | None = None,
        clock: str = "sync",
    ) -> Chain:
        ch = f"arm2dof-test-{next(_channels)}"
        n1 = EmulatorNetwork(can.Bus(channel=ch, interface="virtual"))
        n1.connect()
        scen = default_scenario()
        emu = DriveEmulator(
            n1, emu_profile or DriveProfile(), sim or scen.sim, injections, identity, clock=clock
        )
        n2 = canopen.Network(can.Bus(channel=ch, interface="virtual"))
        n2.connect()
        drives = scen.controller.drives
        m = Master(n2, profile or DriveProfile(), drives, eds_path(), PERIOD, watchdog=watchdog)
        c = Chain(emu, m, (n1, n2))
        made.append(c)
        return c

    yield make
    for c in made:
        c.master.close()
        c.emu.close()
        c.networks[0].disconnect()


def run_loop(
    c: Chain, cycles: int, controller: Controller | None = None, **cfg: object
) -> tuple[DriveLoop, list[Cycle]]:
    out: list[Cycle] = []
    lc = replace(LoopConfig(period_ns=PERIOD, pace=False, tpdo_timeout=0.5), **cfg)  # type: ignore[arg-type]
    loop = DriveLoop(c.master, lc, SensorParams(), controller, on_cycle=out.append)

    def stop_after() -> None:
        while loop.k < cycles and loop.fault is None and th.is_alive():
            time.sleep(0.001)
        loop.stop()

    th = threading.Thread(target=loop.run)
    th.start()
    stop_after()
    th.join(10.0)
    return loop, out


def started(c: Chain, enable: bool = True) -> Chain:
    c.master.configure()
    c.master.start()
    time.sleep(0.02)
    if enable:
        c.master.enable_sdo(1.0)
    return c


def test_configure_checks_identity_and_rated_torque(chain_factory) -> None:
    with pytest.raises(MasterError, match="0x1018:01 vendor_id = 0x00001234, expected 0x000000FB"):
        chain_factory(identity=(0x1234, 0)).master.configure()
    with pytest.raises(
        MasterError, match="0x1018:02 product_code = 0x65510000, expected 0x00005555"
    ):
        chain_factory(profile=DriveProfile(product_code=0x5555)).master.configure()
    wrong = DriveProfile(rated_current=2.0)  # the drive holds 3.21 A x kt
    with pytest.raises(MasterError, match="0x3001:01 nominal_current = 2000, expected 3210"):
        chain_factory(emu_profile=wrong).master.configure()
    c = chain_factory()
    c.emu.drives[0].set("rated_torque", 1234)
    with pytest.raises(
        MasterError, match=r"0x6076:00 rated_torque .* = 1234 .*, expected 118449 "
    ):
        c.master.configure()


def test_configuration_reaches_the_drives(chain_factory) -> None:
    c = started(chain_factory(), enable=False)
    for d in c.emu.drives:
        assert d.mode == cia402.MODE_CST == d.get(0x6061, 0)
        assert d.get(0x3001, 2) == c.master.units[d.j].current_limit_raw()  # mA
        assert (d.get(0x60C2, 1), d.get(0x60C2, 2)) == (1, -3)  # 1 x 10^-3 s
        assert d.get(0x1017, 0) == 100
        assert d.mapped
        # The emulator decodes the mapping the master wrote, object for object.
        nid = c.master.ids[d.j]
        (_, n1, cob1, t1), (_, n2, cob2, t2) = d._tx
        assert (n1, t1, cob1) == (pdo.TPDO1, 1, 0x180 + nid)
        assert (n2, t2, cob2) == (pdo.TPDO2, pdo.TPDO2_EVERY, 0x280 + nid)
        rx = {cob: (names, tt) for cob, (_, names, tt) in d._rpdo.items()}
        assert rx == {0x200 + nid: (pdo.RPDO1, 1), 0x300 + nid: (pdo.RPDO2, 1)}
        # Every other PDO is disabled (the vendor defaults enable RPDO3/4).
        for comm in (0x1402, 0x1403, 0x1802, 0x1803):
            assert d.get(comm, 1) & (1 << 31), hex(comm)


def test_state_machine_to_operation_enabled_and_back(chain_factory) -> None:
    c = started(chain_factory())
    assert [d.state for d in c.emu.drives] == [State.OPERATION_ENABLED] * 2
    assert [c.master.state_sdo(j) for j in range(2)] == [State.OPERATION_ENABLED] * 2
    assert c.master.disable_sdo(1.0) == [State.SWITCH_ON_DISABLED] * 2
    assert cia402.decode_state(c.emu.drives[0].get(0x6041, 0)) is State.SWITCH_ON_DISABLED


def test_pdo_values_are_the_emulated_arm_in_drive_units(chain_factory) -> None:
    sim = replace(default_scenario().sim, q0=(0.3, -0.2))
    prof = DriveProfile(joints=(JointDrive(node_id=1.0, sign=-1.0, zero_offset=1000.0),
                                JointDrive(node_id=2.0)))  # fmt: skip
    c = started(chain_factory(sim=sim, emu_profile=prof, profile=prof), enable=False)
    loop, cycles = run_loop(c, 20)
    assert loop.fault is None and len(cycles) >= 20
    first = cycles[0]
    # Cycle 0 reports the start: the Hall angle of q0 through sign and zero offset.
    step = c.master.units[0].hall_step
    assert first.q == (step * round(0.3 / step), step * round(-0.2 / step))
    # Raw increments run against the joint (sign -1) from the zero offset.
    raw = c.master.feedback.position[0]
    assert raw < 1000 and c.master.units[0].increments(cycles[-1].q[0]) == raw
    assert all(s is State.SWITCH_ON_DISABLED for s in first.states)


def test_emulated_lockstep_equals_the_offline_loop_with_the_drives_torque_unit(chain_factory):
    """Internal control through the CAN chain, lockstep: every sample and command equals
    an offline loop (Controller + Simulator, 1 ms control period) whose torque goes through
    the drive's per mille unit; the plain engine differs only by that quantisation.

    Where the models coincide they are the same objects: the Simulator (plant, current
    loops, Hall sensors), the Controller, the velocity estimator, the 1 ms period (the
    engine's is set to the SYNC period here; its default, 800 Hz, would be a second
    difference). The one difference: the drive takes target torque in per mille of the
    motor rated torque, so each command is rounded to a step of 8.9 mN m at the joint (at
    most half a step off); the tracking difference this leaves is bounded by a quarter of
    the engine's own tracking error (docs/hardware.md, "Emulated drives")."""
    n = 1500
    scen = default_scenario()
    c = started(chain_factory())
    loop, cycles = run_loop(c, n, Controller(scen.controller))
    assert loop.fault is None, loop.fault
    got_q = np.array([cy.q for cy in cycles[:n]])
    got_tau = np.array([cy.tau for cy in cycles[:n]])
    units = c.master.units
    sim, ctrl = Simulator(scen.sim), Controller(scen.controller)
    ref_q, ref_tau = [], []
    pending: list[int] | None = None
    for k in range(n):
        if k:
            sim.advance_to(k * PERIOD)
        if pending is not None:  # synchronous RPDO: the target of cycle k-1 acts at SYNC k
            sim.set_current_command([u.current(p) for u, p in zip(units, pending, strict=True)],
                                    k * PERIOD)  # fmt: skip
        s = sim.latest_sample()
        step = ctrl.step(k * PERIOD * 1e-9, s.q, s.qd)
        pending = [u.per_mille_for_torque(t) for u, t in zip(units, step.tau, strict=True)]
        ref_q.append(s.q)
        ref_tau.append(step.tau)
    assert np.array_equal(got_q, np.array(ref_q))
    assert np.array_equal(got_tau, np.array(ref_tau))
    # Against the plain engine at the same control period: torque differs by at most half a
    # per mille step per sample, the tracking by a fraction of the engine's own error.
    plain = run(Scenario(duration=(n - 1) * 1e-3, controller=scen.controller, sim=scen.sim,
                         control_period_ns=PERIOD))  # fmt: skip
    dq = np.abs(plain.q - got_q).max()
    e_plain = np.abs(plain.q_d - plain.q).max()
    assert dq < 0.25 * e_plain, (dq, e_plain)


@pytest.mark.parametrize(
    ("kind", "code"),
    [("overcurrent", 0x2310), ("hall", 0x7388), ("following_error", 0x8611), ("thermal", 0x4380)],
)
def test_injected_emcy_is_a_fault_with_its_code(chain_factory, kind: str, code: int) -> None:
    c = started(chain_factory(injections=(Injection(kind, 1, 0.05),)))
    scen = default_scenario()
    loop, cycles = run_loop(c, 500, Controller(scen.controller))
    f = loop.fault
    assert f is not None and (f.kind, f.joint, f.code) in {("emcy", 1, code), ("statusword", 1, 0)}
    assert 45 <= len(cycles) <= 60  # within a few cycles of t = 0.05 s
    # The fault reaction: targets 0 and quick stop to both drives.
    time.sleep(0.05)
    assert c.emu.drives[0].target == 0 and c.emu.drives[1].state is State.FAULT
    assert c.emu.drives[0].state in (State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED)
    seen = c.master.health()
    assert seen is not None and seen.code == code


def test_heartbeat_loss_is_a_fault(chain_factory) -> None:
    c = started(chain_factory(injections=(Injection("heartbeat_loss", 0, 0.1),)))
    loop, _ = run_loop(c, 100_000, Controller(default_scenario().controller), pace=True)
    assert loop.fault is not None and (loop.fault.kind, loop.fault.joint) == ("heartbeat", 0)
    assert loop.fault.code == 0x8130


def test_silence_is_a_fault_within_max_missed_cycles(chain_factory) -> None:
    c = started(chain_factory(injections=(Injection("silence", 1, 0.1),)))
    loop, cycles = run_loop(c, 10_000, Controller(default_scenario().controller),
                            tpdo_timeout=0.02, max_missed=5)  # fmt: skip
    assert loop.fault is not None and loop.fault.kind in ("pdo", "heartbeat"), loop.fault
    # Silent from SYNC 100 on (sim time 0.1 s); a loaded machine may miss a cycle before.
    assert loop.missed_in_row == 5 or loop.fault.kind == "heartbeat"
    assert 90 <= len(cycles) <= 100


def test_refused_enable_fails_activation(chain_factory) -> None:
    c = started(chain_factory(injections=(Injection("refuse_enable", 0, 0.0),)), enable=False)
    with pytest.raises(MasterError, match="did not reach operation enabled"):
        c.master.enable_sdo(0.2)


def test_fault_reset_clears_a_drive_fault(chain_factory, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="arm2dof_sim.drive_emulator")
    c = started(chain_factory(injections=(Injection("overcurrent", None, 0.0),)), enable=False)
    assert [d.state for d in c.emu.drives] == [State.FAULT] * 2
    # The emulator logs each injection (its library code logs; its main prints the log).
    injected = [r.getMessage() for r in caplog.records if r.name == "arm2dof_sim.drive_emulator"]
    assert [m.split(" at t = ")[0] for m in injected] == [
        f"inject overcurrent on node {d.node.id}" for d in c.emu.drives
    ]
    c.master.reset_faults_sdo(1.0)
    c.master.enable_sdo(1.0)
    assert [d.state for d in c.emu.drives] == [State.OPERATION_ENABLED] * 2


def test_external_commands_enable_only_when_fresh_and_time_out(chain_factory) -> None:
    c = started(chain_factory(), enable=False)
    lc = LoopConfig(period_ns=PERIOD, pace=True, tpdo_timeout=0.5, command_timeout=0.05)
    loop = DriveLoop(c.master, lc, SensorParams(), None)
    th = threading.Thread(target=loop.run)
    th.start()
    try:
        time.sleep(0.2)
        assert loop.phase == "armed" and c.emu.drives[0].state is State.READY
        deadline = time.monotonic() + 2.0
        while loop.phase != "running" and time.monotonic() < deadline:
            loop.command("torque", (1.0, -0.5))
            time.sleep(0.005)
        assert loop.phase == "running"
        for _ in range(20):
            loop.command("torque", (1.0, -0.5))
            time.sleep(0.005)
        assert [d.state for d in c.emu.drives] == [State.OPERATION_ENABLED] * 2
        assert c.emu.drives[0].target == c.master.units[0].per_mille_for_torque(1.0)
        t_last = time.monotonic()
        while loop.phase == "running" and time.monotonic() - t_last < 1.0:
            time.sleep(0.001)
        assert loop.phase == "timed_out"
        assert time.monotonic() - t_last < 0.05 + 0.1  # command_timeout + cycle slack
        time.sleep(0.05)
        assert c.emu.drives[0].target == 0
        # Quick stop option 6 (the default): stopped, then held powered (the arm would fall).
        assert [d.state for d in c.emu.drives] == [State.QUICK_STOP_ACTIVE] * 2
    finally:
        loop.stop()
        th.join(5.0)


def test_a_joint_beyond_its_limit_is_a_fault(chain_factory) -> None:
    prof = DriveProfile(
        joints=(JointDrive(node_id=1.0, position_max=0.1), JointDrive(node_id=2.0))
    )
    sim = replace(default_scenario().sim, q0=(0.2, 0.0))
    c = started(chain_factory(sim=sim, profile=prof))
    loop, _ = run_loop(c, 100, Controller(default_scenario().controller))
    assert loop.fault is not None and (loop.fault.kind, loop.fault.joint) == ("limit", 0)
    assert math.isclose(c.emu.drives[0].target, 0.0)


def test_a_joint_beyond_its_limit_while_disabled_is_reported_and_a_command_there_faults(
    chain_factory,
) -> None:
    """External, nothing commanded yet: a joint beyond its limit is no fault (the arm is
    disabled and may rest there), only ``outside``; the first fresh command (which would
    enable the drives) is a limit fault, and the drives are never enabled."""
    prof = DriveProfile(
        joints=(JointDrive(node_id=1.0, position_max=0.1), JointDrive(node_id=2.0))
    )
    sim = replace(default_scenario().sim, q0=(0.2, 0.0))
    c = started(chain_factory(sim=sim, profile=prof), enable=False)
    lc = LoopConfig(period_ns=PERIOD, pace=True, tpdo_timeout=0.5, command_timeout=0.05)
    loop = DriveLoop(c.master, lc, SensorParams(), None)
    th = threading.Thread(target=loop.run)
    th.start()
    try:
        deadline = time.monotonic() + 5.0
        while loop.k < 100 and time.monotonic() < deadline:
            time.sleep(0.005)
        assert loop.k >= 100 and loop.fault is None and loop.phase == "armed"
        assert loop.outside is not None and loop.outside[0] == 0
        assert "beyond [-3, 0.1]" in loop.outside[2]
        while loop.fault is None and time.monotonic() < deadline:
            loop.command("torque", (0.0, 0.0))
            time.sleep(0.005)
        assert loop.fault is not None and (loop.fault.kind, loop.fault.joint) == ("limit", 0)
        assert [d.state for d in c.emu.drives] != [State.OPERATION_ENABLED] * 2
    finally:
        loop.stop()
        th.join(5.0)


def test_a_run_of_duration_ends_with_target_zero_and_quick_stop(chain_factory) -> None:
    """duration_ns: samples t = 0 .. duration (the engine's count), then target 0 and quick
    stop in the same cycle; the loop ends in phase done, without a fault."""
    c = started(chain_factory())
    loop, cycles = run_loop(
        c, 10_000, Controller(default_scenario().controller), duration_ns=200 * PERIOD
    )
    assert loop.fault is None and loop.phase == "done"
    assert [cy.t_ns for cy in cycles] == [k * PERIOD for k in range(201)]
    assert any(cy.targets != (0, 0) for cy in cycles)
    deadline = time.monotonic() + 2.0
    while c.emu.drives[1].state is State.OPERATION_ENABLED and time.monotonic() < deadline:
        time.sleep(0.005)
    assert [d.target for d in c.emu.drives] == [0, 0]
    assert [d.state for d in c.emu.drives] == [State.QUICK_STOP_ACTIVE] * 2


WATCHDOG = WatchdogConfig(node_id=127, heartbeat_ms=10, consumer_timeout_ms=50)


def _until(pred: object, timeout: float) -> float | None:
    """Seconds until ``pred()`` (polled every ms), None after ``timeout``."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():  # type: ignore[operator]
            return time.monotonic() - t0
        time.sleep(0.001)
    return None


def test_configure_gives_each_drive_a_consumer_of_the_master_heartbeat(chain_factory) -> None:
    c = chain_factory(watchdog=WATCHDOG)
    c.master.configure()
    for d in c.emu.drives:
        assert d.consumer == (127, 0.05)
        assert d.get(0x1016, 1) == (127 << 16) | 50
        assert d.get(0x6007, 0) == 2  # disable voltage (the default abort_option)
    assert _until(lambda: all(d.heard is not None for d in c.emu.drives), 2.0) is not None


@pytest.mark.parametrize("clock", ["sync", "wall"])
def test_a_silent_master_quick_stops_each_drive_within_the_consumer_timeout(
    chain_factory, clock: str
) -> None:
    c = started(chain_factory(watchdog=WATCHDOG, clock=clock))
    c.master.write_targets([200, -200])
    c.master.sync(2.0)  # synchronous RPDOs: the targets take effect at this SYNC
    assert _until(lambda: all(d.current() != 0.0 for d in c.emu.drives), 2.0) is not None
    assert _until(lambda: all(d.heard is not None for d in c.emu.drives), 2.0) is not None
    c.master.stop_heartbeat()  # the master goes silent (as after kill -9)
    last = max(d.heard or 0.0 for d in c.emu.drives)
    took = _until(lambda: all(d.state is not State.OPERATION_ENABLED for d in c.emu.drives), 5.0)
    assert took is not None
    gone = time.time() - last
    assert gone >= 0.05  # not before the timeout ...
    for d in c.emu.drives:  # ... then no torque, and the EMCY says why
        assert d.tripped and d.current() == 0.0
    assert _until(lambda: c.master.health() is not None, 1.0) is not None
    seen = c.master.health()
    assert seen is not None and (seen.kind, seen.code) == ("emcy", 0x8130)


def test_without_the_watchdog_a_silent_master_leaves_the_torque_on(chain_factory) -> None:
    off = WatchdogConfig(heartbeat_ms=0, consumer_timeout_ms=0)
    c = started(chain_factory(watchdog=off, clock="wall"))
    c.master.write_targets([200, -200])
    c.master.sync(2.0)  # synchronous RPDOs: the targets take effect at this SYNC
    assert _until(lambda: all(d.current() != 0.0 for d in c.emu.drives), 2.0) is not None
    c.master.stop_heartbeat()
    time.sleep(0.3)
    for d in c.emu.drives:
        assert d.state is State.OPERATION_ENABLED and d.current() != 0.0 and not d.tripped


def test_an_orderly_close_turns_the_consumers_off_before_the_heartbeat(chain_factory) -> None:
    c = started(chain_factory(watchdog=WATCHDOG), enable=False)
    c.master.release_watchdog()
    assert all(d.consumer[1] == 0.0 for d in c.emu.drives)
    time.sleep(0.15)
    assert not any(d.tripped for d in c.emu.drives)


def test_cycle_timing_levels_are_ros2_controls_defaults() -> None:
    from arm2dof_control.drive.canopen.loop import TimingStats

    def stats(**kw: float) -> TimingStats:
        base = dict.fromkeys(TimingStats.__dataclass_fields__, 0.0)
        return TimingStats(**{**base, "cycles": 10, **kw})  # type: ignore[arg-type]

    assert stats().levels() == (0, [])
    assert stats(periodicity_mean_error_hz=5.5).levels()[0] == 1
    assert stats(periodicity_mean_error_hz=10.5).levels()[0] == 2
    assert stats(execution_time_mean_us=1500.0).levels()[0] == 1
    assert stats(execution_time_mean_us=2500.0).levels()[0] == 2
    assert stats(execution_time_stddev_us=150.0).levels()[0] == 1
    level, why = stats(execution_time_stddev_us=250.0).levels()
    assert level == 2 and why == ["execution_time_stddev_us 250.0 > error 200"]


def test_a_paced_cycle_reports_its_period_and_execution_time(chain_factory) -> None:
    c = started(chain_factory())
    loop, _ = run_loop(c, 300, Controller(default_scenario().controller), pace=True)
    t = loop.timing()
    assert t.cycles == loop.k + loop.missed and t.cycles >= 300
    # Paced at 1 kHz: the mean period is at least the SYNC period (never a burst).
    assert t.period_mean_us >= 999.0 and t.periodicity_mean_hz <= 1001.0
    assert 0.0 < t.execution_time_mean_us < t.period_mean_us


def test_hold_start_holds_the_position_of_the_first_cycle_at_rest(chain_factory) -> None:
    """hold_start (an activation after a trajectory): from cycle 0 the reference is the
    measured position of cycle 0 at rest, whatever the controller had before, and the law
    holds it with gravity on."""
    from arm2dof_control.core.reference import Hold

    scen = default_scenario()
    q0 = (0.3, -0.2)
    c = started(chain_factory(sim=replace(scen.sim, q0=q0)))
    ctrl = Controller(scen.controller)
    ctrl.set_reference(Hold((1.0, 1.0)))  # what an old trajectory left: not to be tracked
    out: list[Cycle] = []
    lc = LoopConfig(period_ns=PERIOD, pace=False, tpdo_timeout=0.5, duration_ns=1000 * PERIOD)
    loop = DriveLoop(c.master, lc, SensorParams(), ctrl, on_cycle=out.append, hold_start=True)
    loop.run()
    assert loop.fault is None and loop.phase == "done" and len(out) == 1001
    assert scen.sim.plant.arm.g > 9.0
    first = out[0].q
    assert np.abs(np.subtract(first, q0)).max() < 0.01  # the emulated arm's start, measured
    for cy in out:
        assert cy.step is not None
        assert cy.step.ref.q == first and cy.step.ref.qd == (0.0, 0.0)
    err = np.abs(np.array([cy.q for cy in out]) - np.array(first)).max(axis=0)
    assert (err < 0.02).all(), err  # the default goal (hold) tolerance
