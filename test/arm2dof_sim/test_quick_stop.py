"""Quick stop and gravity: the emulated drive's quick stop option codes (0x605A) against the
brakeless arm, from three poses at standstill (in process, 1 ms lockstep steps)."""

from __future__ import annotations

import math
import struct

import canopen
import pytest

from arm2dof_control.drive import cia402
from arm2dof_control.drive.cia402 import State
from arm2dof_control.drive.profile import QUICK_STOP_OFFERED, REST_POSE, DriveProfile, ProfileError
from arm2dof_sim.drive_emulator import quick_stop_sag
from arm2dof_sim.emulated_drive import QUICK_STOP_MODELLED

WORK = (0.3, 0.0)
HORIZONTAL = (math.pi / 2, 0.0)
NEAR_REST = (2.8, 0.0)


@pytest.mark.parametrize("pose", [WORK, HORIZONTAL, NEAR_REST])
def test_code_6_holds_the_arm_near_where_the_quick_stop_hit(pose: tuple[float, float]) -> None:
    s = quick_stop_sag(6, pose, duration=2.0)
    assert s.states == (State.QUICK_STOP_ACTIVE,) * 2  # powered, holding
    assert max(s.peak) < 0.1, s  # a few centiradians, not a fall
    assert max(s.end) <= max(s.peak)


@pytest.mark.parametrize("code", [0, 2])
def test_codes_that_disable_let_the_arm_fall_towards_rest(code: int) -> None:
    s = quick_stop_sag(code, WORK, duration=2.0)
    assert s.states == (State.SWITCH_ON_DISABLED,) * 2
    # From the work pose the shoulder falls through rest (pi): over 2.8 rad of travel.
    assert s.peak[0] > REST_POSE[0] - WORK[0] - 0.1, s
    held = quick_stop_sag(6, WORK, duration=2.0)
    assert s.peak[0] > 50 * held.peak[0]


def test_near_rest_every_offered_code_moves_less_than_from_the_work_pose() -> None:
    for code in QUICK_STOP_OFFERED:
        near = quick_stop_sag(code, NEAR_REST, duration=2.0)
        work = quick_stop_sag(code, WORK, duration=2.0)
        assert near.peak[0] < work.peak[0] or code == 6
        assert near.peak[0] < 1.0


def test_code_0_disables_at_once_and_code_2_after_the_ramp() -> None:
    assert quick_stop_sag(0, WORK, duration=0.001).states == (State.SWITCH_ON_DISABLED,) * 2
    # At standstill the quick-stop ramp is over at once: disabled one step later.
    assert quick_stop_sag(2, WORK, duration=0.002).states == (State.SWITCH_ON_DISABLED,) * 2
    # Moving at 1 rad/s (100 rad/s at the motor, 10000 rpm/s: a 0.095 s ramp): braking first.
    moving = (1.0, 0.0)
    assert quick_stop_sag(2, WORK, duration=0.05, qd0=moving).states[0] is State.QUICK_STOP_ACTIVE
    assert quick_stop_sag(2, WORK, duration=0.2, qd0=moving).states[0] is State.SWITCH_ON_DISABLED


def test_a_quick_stop_while_moving_brakes_on_the_ramp_and_code_0_does_not() -> None:
    moving = (1.0, 0.0)  # the shoulder at 1 rad/s towards rest
    ramp = quick_stop_sag(6, WORK, duration=1.0, qd0=moving)
    free = quick_stop_sag(0, WORK, duration=1.0, qd0=moving)
    # 10000 rpm/s at the motor is about 10.5 rad/s^2 at the joint: stopped within ~0.1 rad
    # (the ramp plus the hold), while the disabled arm goes on falling.
    assert ramp.peak[0] < 0.2 and ramp.states == (State.QUICK_STOP_ACTIVE,) * 2, ramp
    assert free.peak[0] > 5 * ramp.peak[0], (free, ramp)


def test_the_profile_offers_the_modelled_codes_and_the_vendor_default() -> None:
    assert set(QUICK_STOP_OFFERED) == set(QUICK_STOP_MODELLED)
    assert DriveProfile().quick_stop_option == 6  # the EPOS4's default (fact table)
    assert cia402.quick_stop_stays(6) and not cia402.quick_stop_stays(2)
    for code in QUICK_STOP_OFFERED:
        assert DriveProfile(quick_stop_option=code).quick_stop_option == code
    for code in (1, 3, 4, 5, 7, 8):
        with pytest.raises(ProfileError, match="quick_stop_option must be one of 0, 2, 6"):
            DriveProfile(quick_stop_option=code)


def test_the_emulated_drive_refuses_a_code_it_does_not_model() -> None:
    import can

    from arm2dof_sim.drive_emulator import DriveEmulator, EmulatorNetwork
    from arm2dof_sim.offline.engine import default_scenario

    net = EmulatorNetwork(can.Bus(channel="arm2dof-qs-refuse", interface="virtual"))
    net.connect()
    emu = DriveEmulator(net, DriveProfile(), default_scenario().sim)
    try:
        d = emu.drives[0]
        with pytest.raises(canopen.SdoAbortedError) as err:
            d.node.set_data(0x605A, 0, struct.pack("<h", 3))
        assert err.value.code == 0x06090030
        assert d.get(0x605A, 0) == 6  # unchanged: the vendor default
        d.node.set_data(0x605A, 0, struct.pack("<h", 2))
        assert d.get(0x605A, 0) == 2
    finally:
        emu.close()
        net.disconnect()
