"""Scenarios from law presets, node sections and flat overrides, through the nodes' checks."""

from __future__ import annotations

import pytest

from arm2dof_control.core.controller_params import ParamError, controller_config
from arm2dof_sim.offline import scenarios
from arm2dof_sim.offline.engine import default_scenario
from arm2dof_sim.sim_params import sim_config


def test_presets_and_plain_law_names() -> None:
    assert scenarios.parse_preset("nismc_b") == ("nismc", "b")
    assert scenarios.parse_preset("smc") == ("smc", "a")
    assert scenarios.parse_preset("hnismc") == ("hnismc", "a")
    with pytest.raises(ParamError, match="unknown law preset"):
        scenarios.parse_preset("pid")


def test_build_is_the_default_scenario_plus_sections_plus_overrides() -> None:
    base = default_scenario("hnismc", "b")
    sc = scenarios.build("hnismc_b")
    assert sc.controller == base.controller and sc.sim == base.sim and sc.name == "hnismc_b"
    sections = {"arm2dof_sim": {"initial.q": [-0.5, -0.5]}}
    sc = scenarios.build(
        "smc", sections, {"sensors.filter_omega0": 100.0, "smc.lambda": 20.0, "duration": 2.0}
    )
    assert sc.sim.q0 == (-0.5, -0.5) and sc.sim.sensors.filter_omega0 == 100.0
    assert sc.controller.law.gains["smc"].lam == (20.0, 20.0)  # a number sets both joints
    assert sc.duration == 2.0 and sc.n_ticks == 1601
    # A name both nodes declare goes to both: the drive and the controller's conversion.
    sc = scenarios.build("smc", None, {"drive.current_limit": 3.0})
    assert sc.sim.drives[0].current_limit == 3.0
    assert sc.controller.drives[1].current_limit == 3.0


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"no.such": 1.0}, "neither node declares it"),
        ({"sensors.filter_omega0": -1.0}, "filter_omega0"),
        ({"duration": 0.0}, "duration"),
    ],
)
def test_bad_values_fail_with_the_nodes_messages(overrides: dict, match: str) -> None:
    with pytest.raises(ParamError, match=match):
        scenarios.build("smc", None, overrides)


def test_scenario_sections_refuse_law_parameters_and_unknown_nodes() -> None:
    scenarios.check_scenario_sections({"arm2dof_sim": {"initial.q": [0.0, 0.0]}})
    with pytest.raises(ParamError, match="law preset"):
        scenarios.check_scenario_sections({"arm2dof_controller": {"nismc.beta": [1.0, 1.0]}})
    with pytest.raises(ParamError, match="unknown node"):
        scenarios.check_scenario_sections({"arm2dof_recorder": {}})


def test_every_scenario_file_is_valid_for_both_nodes() -> None:
    # What the ROS nodes do with --params-file: validate each section against their tables.
    from arm2dof_control.apps.sweep import load_scenario_file, scenario_sets

    for files in scenario_sets().values():
        for path in files.values():
            sections = load_scenario_file(path)
            sim_config(sections.get("arm2dof_sim", {}))
            controller_config(sections.get("arm2dof_controller", {}))
            sc = scenarios.build("smc", sections)
            assert sc.sim.q0 == (-0.5, -0.5)  # every set starts from the main rig


def test_values_of_records_both_nodes_full_parameter_sets() -> None:
    sc = scenarios.build("nismc_b", None, {"sensors.quantise": False})
    vals = scenarios.values_of(sc)
    assert vals["arm2dof_sim"]["sensors.quantise"] is False
    assert vals["arm2dof_controller"]["nismc.alpha"] == [800.0, 800.0]
    assert sim_config(vals["arm2dof_sim"]).sim == sc.sim
    assert controller_config(vals["arm2dof_controller"]).core == sc.controller


def test_the_controllers_trajectory_tolerances_reach_the_scenario_and_its_values() -> None:
    sc = scenarios.build(
        "smc", None, {"trajectory.path_tolerance": 0.01, "trajectory.goal_time": 2.0}
    )
    assert sc.trajectory.path_tolerance == (0.01, 0.01) and sc.trajectory.goal_time == 2.0
    assert default_scenario("smc").trajectory == controller_config({}).trajectory
    vals = scenarios.values_of(sc)
    assert controller_config(vals["arm2dof_controller"]).trajectory == sc.trajectory
