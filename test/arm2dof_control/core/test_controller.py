"""Controller core: limits, input rejection, bumpless switching, safe outputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from arm2dof_control.core import model
from arm2dof_control.core.controller import (
    Controller,
    ControllerConfig,
    InputRejected,
    is_law_switch,
)
from arm2dof_control.core.laws import LawConfig, law_id, presets
from arm2dof_control.core.reference import Hold, Sine
from arm2dof_control.core.transmission import DriveConstants
from arm2dof_control.ros_interface import STEP_STATE_LABELS

PRESETS = presets()
CFG = ControllerConfig(law=PRESETS["smc"], reference=Sine((0.3, 0.3), (0.5, 0.5)))


def run_steps(c: Controller, n: int, t0: float = 0.0) -> list:
    out = []
    for k in range(n):
        t = t0 + k * 1e-3
        q = (0.2 * math.sin(t), 0.1 * math.cos(t))
        out.append(c.step(t, q, (0.2 * math.cos(t), -0.1 * math.sin(t))))
    return out


def test_state_vector_matches_its_labels() -> None:
    s = Controller(CFG).step(0.0, (0.1, 0.2), (0.0, 0.0))
    vec = s.state_vector()
    assert len(vec) == len(STEP_STATE_LABELS)
    d = dict(zip(STEP_STATE_LABELS, vec, strict=True))
    assert d["law_id"] == law_id("smc") and d["tau1"] == s.tau[0] and d["e2"] == s.law.e[1]


def test_current_is_torque_over_torque_per_amp_and_both_limited() -> None:
    drive = DriveConstants(current_limit=1.0)
    c = Controller(dataclasses.replace(CFG, drives=(drive, drive)))
    s = c.step(0.0, (1.5, -1.0), (0.0, 0.0))  # far off: saturates
    assert s.saturated == (True, True)
    for j in range(2):
        assert abs(s.tau[j]) == pytest.approx(drive.max_torque)
        assert abs(s.current[j]) == pytest.approx(1.0)
        assert s.current[j] * drive.torque_per_amp == pytest.approx(s.tau[j])


@pytest.mark.parametrize(
    "q,qd,t",
    [
        ((math.nan, 0.0), (0.0, 0.0), 1.0),
        ((0.0, 0.0), (math.inf, 0.0), 1.0),
        ((0.0,), (0.0, 0.0), 1.0),
        ((0.0, 0.0), (0.0, 0.0), 0.5),  # not after the previous sample
        ((0.0, 0.0), (0.0, 0.0), math.nan),
    ],
)
def test_rejected_input_changes_nothing(q: tuple, qd: tuple, t: float) -> None:
    c = Controller(CFG)
    run_steps(c, 1001)
    before = c.last
    with pytest.raises(InputRejected):
        c.step(t, q, qd)
    assert c.last is before
    # The next good sample gives exactly what an untouched controller gives.
    twin = Controller(CFG)
    run_steps(twin, 1001)
    assert c.step(1.001, (0.1, 0.1), (0.0, 0.0)) == twin.step(1.001, (0.1, 0.1), (0.0, 0.0))


@pytest.mark.parametrize(
    "old,new",
    [
        ("smc", "nismc_a"),
        ("nismc_a", "hnismc_b"),
        ("hnismc_a", "smc"),
    ],
)
def test_switch_is_bumpless_up_to_the_switching_terms(old: str, new: str) -> None:
    c = Controller(dataclasses.replace(CFG, law=PRESETS[old]))
    twin = Controller(dataclasses.replace(CFG, law=PRESETS[old]))
    run_steps(c, 500)
    run_steps(twin, 500)
    c.reconfigure(dataclasses.replace(CFG, law=PRESETS[new]))
    t, q, qd = 0.5, (0.29, 0.305), (0.002, -0.001)  # near the reference: no saturation
    s_new = c.step(t, q, qd)
    s_old = twin.step(t, q, qd)  # what the old law would have sent at the same sample
    assert s_new.law_id == law_id(PRESETS[new].law) and s_new.switch_count == 1
    m = model.mass_matrix(CFG.law.model, q)
    sw_new = m @ (np.array(s_new.law.u_r) + s_new.law.u_h)
    sw_old = m @ (np.array(s_old.law.u_r) + s_old.law.u_h)
    # The documented guarantee: the jump equals the change of the switching terms exactly.
    assert s_new.saturated == (False, False) and s_old.saturated == (False, False)
    np.testing.assert_allclose(np.array(s_new.tau) - s_old.tau, sw_new - sw_old, atol=1e-9)
    # And the offset decays: after 10 time constants it is negligible.
    later = run_steps(c, 1, t0=0.5 + 10 * CFG.bumpless_tau)[0]
    assert np.abs(later.offset).max() < 1e-4 * np.abs(s_new.offset).max() + 1e-12


def test_without_bumpless_the_torque_jumps() -> None:
    cfg = dataclasses.replace(CFG, bumpless_tau=0.0)
    c = Controller(cfg)
    run_steps(c, 500)
    c.reconfigure(dataclasses.replace(cfg, law=PRESETS["nismc_a"]))
    s = c.step(0.5, (0.11, 0.05), (0.2, -0.1))
    assert s.offset == (0.0, 0.0)


def test_safe_torque_zero_and_gravity_hold() -> None:
    c = Controller(CFG)
    assert c.safe_torque("zero", (1.0, 0.5)) == (0.0, 0.0)
    assert c.safe_torque("hold", None) == (0.0, 0.0)
    g = model.gravity(CFG.law.model, (1.0, 0.5))
    np.testing.assert_allclose(c.safe_torque("hold", (1.0, 0.5)), g)
    with pytest.raises(ValueError):
        c.safe_torque("panic", (0.0, 0.0))


def test_reset_restarts_the_integral_and_time() -> None:
    c = Controller(ControllerConfig(law=LawConfig(law="nismc"), reference=Hold((0.1, 0.1))))
    first = c.step(0.0, (0.0, 0.0), (0.0, 0.0))
    c.step(0.1, (0.0, 0.0), (0.0, 0.0))
    c.reset()
    assert c.step(0.0, (0.0, 0.0), (0.0, 0.0)) == first


def test_a_change_of_limits_alone_is_not_a_law_switch() -> None:
    c = Controller(CFG)
    run_steps(c, 50)
    law = dataclasses.replace(CFG.law, torque_limit=(2.0, 1.0))
    drives = (DriveConstants(current_limit=1.0), DriveConstants(current_limit=1.0))
    limits = dataclasses.replace(CFG, law=law, drives=drives, velocity_limit=20.0)
    assert not is_law_switch(CFG, limits)
    c.reconfigure(limits)
    s = c.step(0.1, (0.3, 0.3), (0.0, 0.0))
    assert s.switch_count == 0 and c.config == limits
    assert abs(s.tau[0]) <= 2.0 and abs(s.tau[1]) <= 1.0  # the new limits hold at once
    gains = dataclasses.replace(
        limits, law=dataclasses.replace(law, model=model.ArmParams(m1=0.4))
    )
    assert is_law_switch(limits, gains)
    c.reconfigure(gains)
    assert c.step(0.101, (0.3, 0.3), (0.0, 0.0)).switch_count == 1
