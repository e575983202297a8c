"""The true plant: energy, RK4 order, friction, disturbance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm2dof_control.core.model import ArmParams, CoriolisForm
from arm2dof_sim.actuator import DriveParams
from arm2dof_sim.plant import (
    ANCHOR_NS,
    DisturbanceParams,
    FrictionParams,
    NoiseSequence,
    Plant,
    PlantError,
    PlantParams,
    default_arm,
)


def _free(arm: ArmParams) -> PlantParams:
    """No friction, no disturbance."""
    return PlantParams(arm=arm, friction=FrictionParams.none(), disturbance=DisturbanceParams())


def _coast(plant: Plant, seconds: float, h_ns: int) -> list[float]:
    """Integrate with zero motor torque; return the energy after every step."""
    energies = []
    for k in range(round(seconds * 1e9) // h_ns):
        plant.step(0.0, 0.0, k * h_ns, h_ns)
        energies.append(plant.energy())
    return energies


def test_unforced_frictionless_plant_conserves_energy() -> None:
    # docs/errata.md E1: from rest at q = (2.5, 0.7), RK4 h = 1e-4, 5 s. RK4's local energy error
    # is O(h^5) ~ 1e-20 J per step here; 1e-9 J leaves room for rounding over 5e4 steps.
    plant = Plant(_free(ArmParams()), (2.5, 0.7), (0.0, 0.0))
    e0 = plant.energy()
    energies = _coast(plant, 5.0, 100_000)
    assert max(abs(e - e0) for e in energies) < 1e-9
    assert abs(plant.q1 - 2.5) > 0.3  # it really swung (through the bottom at q1 = pi)


def test_paper_coriolis_row_does_not_conserve_energy() -> None:
    # Appendix A's literal second row of N: E(5 s) - E(0) ~ 1e-3 J (docs/errata.md E1), and on the
    # way the energy swings by ~0.2 J; the corrected model stays within 1e-9 J (above).
    arm = ArmParams(coriolis=CoriolisForm.PAPER)
    plant = Plant(_free(arm), (2.5, 0.7), (0.0, 0.0))
    e0 = plant.energy()
    energies = _coast(plant, 5.0, 100_000)
    assert 3e-4 < abs(energies[-1] - e0) < 3e-3
    assert max(abs(e - e0) for e in energies) > 0.05


def _final_state(h_ns: int, friction: FrictionParams) -> np.ndarray:
    plant = Plant(PlantParams(arm=default_arm(), friction=friction), (2.5, 0.7), (0.0, 0.5))
    for k in range(1_000_000_000 // h_ns):
        plant.step(0.4, -0.2, k * h_ns, h_ns)
    return np.array([plant.q1, plant.q2, plant.v1, plant.v2])


@pytest.mark.parametrize(
    "friction",
    [FrictionParams.none(), FrictionParams(coulomb=(0.0, 0.0), viscous=(0.3, 0.2))],
    ids=["gravity", "viscous"],
)
def test_rk4_converges_with_order_four(friction: FrictionParams) -> None:
    # Successive differences of a 1 s swing shrink by 2^4 per halving of the step.
    x = [_final_state(h, friction) for h in (8_000_000, 4_000_000, 2_000_000)]
    d1 = np.abs(x[0] - x[1]).max()
    d2 = np.abs(x[1] - x[2]).max()
    order = math.log2(d1 / d2)
    assert 3.6 < order < 4.4, order


def test_friction_dissipates_energy() -> None:
    fr = FrictionParams(coulomb=(0.3, 0.2), viscous=(0.2, 0.1), stribeck=(0.1, 0.1))
    plant = Plant(PlantParams(arm=ArmParams(), friction=fr), (2.5, 0.7), (0.0, 0.0))
    e0 = plant.energy()
    energies = [e0, *_coast(plant, 3.0, 100_000)]
    # Never gains energy (beyond the 1e-9 J integration noise shown above) ...
    assert max(np.diff(energies)) < 1e-9
    # ... and loses a real part of it: the swing starts with 2.4 J above the bottom.
    assert energies[-1] < e0 - 0.5


def test_friction_opposes_motion_and_matches_reference_formula() -> None:
    fr = FrictionParams(coulomb=(0.3, 0.2), viscous=(0.2, 0.1), stribeck=(0.15, 0.05))
    plant = Plant(PlantParams(friction=fr), (0.0, 0.0), (0.0, 0.0))
    for v in (-2.0, -0.3, -0.01, 0.0, 0.004, 0.2, 3.0):
        f1, f2 = plant.friction(v, -v)
        assert f1 == pytest.approx(fr.torque(0, v), abs=1e-15)
        assert f2 == pytest.approx(fr.torque(1, -v), abs=1e-15)
        assert f1 * v >= 0.0 and f2 * -v >= 0.0
    # Far from 0 the tanh is 1 and the Stribeck bump has decayed: Coulomb + viscous.
    assert fr.torque(0, 2.0) == pytest.approx(0.3 + 0.2 * 2.0, rel=1e-9)
    # Near the smoothing velocity the Stribeck term adds breakaway torque.
    assert fr.torque(0, 0.02) > FrictionParams(coulomb=(0.3, 0.2)).torque(0, 0.02) + 0.1


def test_noise_is_a_function_of_seed_and_grid_cell_only() -> None:
    d = DisturbanceParams(noise_std=(0.5, 0.1), seed=7)
    plant = Plant(PlantParams(disturbance=d), (0.0, 0.0), (0.0, 0.0))
    # Any sub-step start inside the same 1 ms cell sees the same value.
    for cell in (0, 1, 4095, 4096, 9999):
        values = {plant.held_disturbance(cell * 1_000_000 + off) for off in (0, 25_000, 975_000)}
        assert len(values) == 1
    # The cell value does not depend on the order or history of queries (chunk cache).
    fresh = Plant(PlantParams(disturbance=d), (0.0, 0.0), (0.0, 0.0))
    assert fresh.held_disturbance(9999 * 1_000_000) == plant.held_disturbance(9999 * 1_000_000)
    # Same seed same sequence, other seed another one.
    a = [NoiseSequence(7).value(k) for k in range(50)]
    assert a == [NoiseSequence(7).value(k) for k in range(50)]
    assert a != [NoiseSequence(8).value(k) for k in range(50)]


def test_noise_has_requested_standard_deviation() -> None:
    d = DisturbanceParams(noise_std=(0.5, 0.1), seed=3)
    plant = Plant(PlantParams(disturbance=d), (0.0, 0.0), (0.0, 0.0))
    x = np.array([plant.held_disturbance(k * 1_000_000) for k in range(20_000)])
    # Sample std of n = 2e4 normals: relative standard error 1/sqrt(2n) = 0.5%; allow 4x.
    assert x.std(axis=0) == pytest.approx([0.5, 0.1], rel=0.02)
    assert np.all(np.abs(x.mean(axis=0)) < 4.0 * np.array([0.5, 0.1]) / math.sqrt(len(x)))


def test_sine_and_step_disturbance_values() -> None:
    d = DisturbanceParams(
        sine_amplitude=(0.3, 0.2),
        sine_frequency=(0.5, 2.0),
        sine_phase=(0.0, 1.0),
        step_amplitude=(1.0, -1.0),
        step_time=0.5,
    )
    plant = Plant(PlantParams(disturbance=d), (0.0, 0.0), (0.0, 0.0))
    assert plant.disturbance(0) == pytest.approx((0.0, 0.2 * math.sin(1.0)))
    t = 0.7
    assert plant.disturbance(700_000_000) == pytest.approx(
        (1.0 + 0.3 * math.sin(math.pi * t), -1.0 + 0.2 * math.sin(4 * math.pi * t + 1.0))
    )


def test_disturbance_torque_enters_like_motor_torque() -> None:
    # A constant step disturbance d gives exactly the same motion as a motor torque d.
    d = DisturbanceParams(step_amplitude=(0.7, -0.4))
    a = Plant(PlantParams(friction=FrictionParams(), disturbance=d), (0.3, 0.2), (0.0, 0.0))
    b = Plant(PlantParams(friction=FrictionParams()), (0.3, 0.2), (0.0, 0.0))
    for k in range(2000):
        a.step(0.1, 0.1, k * 50_000, 50_000)
        b.step(0.8, -0.3, k * 50_000, 50_000)
    assert (*a.q, *a.qd) == pytest.approx((*b.q, *b.qd), abs=1e-12)


def test_default_plant_includes_reflected_rotor_inertia() -> None:
    j = DriveParams().reflected_inertia
    assert j == pytest.approx(100.0**2 * 1.81e-5)
    assert PlantParams().arm.rotor_inertia == (j, j)


def test_invalid_parameters_are_rejected() -> None:
    with pytest.raises(PlantError):
        FrictionParams(coulomb=(-0.1, 0.0))
    with pytest.raises(PlantError):
        FrictionParams(smoothing_velocity=0.0)
    with pytest.raises(PlantError):
        DisturbanceParams(noise_std=(0.1, -0.1))
    with pytest.raises(PlantError):
        DisturbanceParams(sine_frequency=(0.0, 1.0))
    with pytest.raises(PlantError):
        Plant(PlantParams(), (0.0, math.nan), (0.0, 0.0))


SINE = DisturbanceParams(sine_amplitude=(0.3, 0.2), sine_frequency=(0.7, 1.1))
H_NS = 50_000


def test_the_carried_trig_stays_within_a_few_ulp_of_libm_between_anchors() -> None:
    p = Plant(PlantParams(disturbance=SINE), (0.4, -0.3), (2.0, -3.0))
    worst = 0.0
    for k in range(2 * ANCHOR_NS // H_NS):  # two anchor intervals
        p.step(1.0, -0.5, k * H_NS, H_NS)
        qa, sa, ca, qb, sb, cb = p.trig[:6]
        assert (qa, qb) == p.q  # each pair belongs to the angle it carries
        for s, c, q in ((sa, ca, qa), (sb, cb, qb)):
            worst = max(worst, abs(s - math.sin(q)), abs(c - math.cos(q)))
        t_end, sx1, cx1 = p.trig[6:9]
        x1 = p.disturbance_args[2] * t_end * 1e-9 + p.disturbance_args[4]
        worst = max(worst, abs(sx1 - math.sin(x1)), abs(cx1 - math.cos(x1)))
    assert 0.0 < worst < 2e-15  # turned, not libm; and no drift over 20 sub-steps


def test_a_carried_pair_is_used_only_for_its_angle() -> None:
    # A state set from outside (as the kernel's unpack or a test does) takes libm, so the
    # run equals a fresh plant's from that state at the same (non-anchor) sub-step.
    moved = Plant(PlantParams(disturbance=SINE), (0.4, -0.3), (2.0, -3.0))
    for k in range(3):
        moved.step(1.0, -0.5, k * H_NS, H_NS)
    moved.q1, moved.v1 = 0.9, 0.5
    fresh = Plant(PlantParams(disturbance=SINE), (0.9, moved.q2), (0.5, moved.v2))
    fresh.trig = (*fresh.trig[:6], *moved.trig[6:])  # the same disturbance pairs
    for k in range(3, 6):
        moved.step(1.0, -0.5, k * H_NS, H_NS)
        fresh.step(1.0, -0.5, k * H_NS, H_NS)
    assert moved.q == fresh.q and moved.qd == fresh.qd
