"""Scenarios from flat parameter values: the two nodes' parameter names, as in their files.

Pure (no yaml): scenario files (``config/scenarios/<set>/<name>.yaml``, read by
:mod:`arm2dof_control.apps.sweep`), sweep points and the study all describe a run as

- a law preset (``laws.presets()``: ``smc``, ``nismc_a``, ``nismc_b``, ``hnismc_a``,
  ``hnismc_b``), which gives the law and the paper's gains;
- per-node sections ``{node: {flat name: value}}`` laid over the default scenario (what a
  ROS parameter file holds for the sim node and the controller node);
- flat overrides ``{name: value}``: each is applied to every node that declares the name
  (``drive.current_limit`` changes the simulated drive and the controller's knowledge of
  it alike); a number given for a per-joint array sets both joints.

:func:`build` returns the :class:`~arm2dof_sim.offline.engine.Scenario`; validation is the nodes'
own (:func:`~arm2dof_control.core.controller_params.controller_config`,
:func:`~arm2dof_sim.sim_params.sim_config`),
so a value the nodes would reject is rejected here with the same message.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache

from arm2dof_control import ros_interface
from arm2dof_control.core.controller_params import (
    ControllerNodeConfig,
    ParamError,
    ParamType,
    Value,
    controller_config,
    controller_params,
)
from arm2dof_control.core.laws import DEFAULT_READING, READINGS, law_names, preset_name
from arm2dof_sim.offline.engine import Scenario, default_scenario
from arm2dof_sim.sim_params import SimNodeConfig, sim_config, sim_params

SIM_NODE = ros_interface.SIM_NODE
CONTROLLER_NODE = ros_interface.CONTROLLER_NODE
#: ``{node: {flat name: value}}``: what a parameter file holds.
Sections = Mapping[str, Mapping[str, object]]


def presets() -> dict[str, tuple[str, str]]:
    """Law preset name -> ``(law, reading)`` (``nismc_b`` -> ``("nismc", "b")``)."""
    out: dict[str, tuple[str, str]] = {}
    for law in law_names():
        for reading in READINGS:
            out.setdefault(preset_name(law, reading), (law, reading))
    return out


def parse_preset(preset: str) -> tuple[str, str]:
    """``(law, reading)`` of a preset name, or a plain law name (its default reading)."""
    table = presets()
    if preset in table:
        return table[preset]
    if preset in law_names():
        return preset, DEFAULT_READING
    raise ParamError(f"unknown law preset {preset!r}; choose one of {', '.join(table)}")


def node_specs() -> dict[str, dict[str, ParamType]]:
    """Each node's parameter names and types (cached per set of registered laws)."""
    return _node_specs(law_names())


@cache
def _node_specs(laws: tuple[str, ...]) -> dict[str, dict[str, ParamType]]:
    del laws  # the cache key: a newly registered law adds parameters
    return {
        SIM_NODE: {s.name: s.type for s in sim_params()},
        CONTROLLER_NODE: {s.name: s.type for s in controller_params()},
    }


#: Controller parameters that choose the law and its gains: set by the preset, not by a
#: scenario file (a scenario describes the rig and the task).
def law_keys() -> tuple[str, ...]:
    """Prefixes of the law's parameters (the preset's keys)."""
    from arm2dof_control.core.laws import gain_types

    return ("controller", *(f"{g}." for g in gain_types()), "switching.")


def _value(kind: ParamType, x: object) -> object:
    """``x`` for a parameter of type ``kind``: a number for a per-joint array sets both."""
    if kind is ParamType.DOUBLE_ARRAY and isinstance(x, int | float) and not isinstance(x, bool):
        return [float(x), float(x)]
    return x


def split(overrides: Mapping[str, object]) -> dict[str, dict[str, object]]:
    """Flat overrides -> per-node sections (each name to every node that declares it)."""
    specs = node_specs()
    out: dict[str, dict[str, object]] = {n: {} for n in specs}
    for name, x in overrides.items():
        hit = False
        for node, kinds in specs.items():
            if name in kinds:
                out[node][name] = _value(kinds[name], x)
                hit = True
        if not hit:
            raise ParamError(f"unknown parameter {name!r}: neither node declares it")
    return out


def check_scenario_sections(sections: Sections, where: str = "scenario") -> None:
    """A scenario file's sections: only the two nodes, no law parameters."""
    unknown = sorted(set(sections) - {SIM_NODE, CONTROLLER_NODE})
    if unknown:
        raise ParamError(f"{where}: unknown node section(s) {', '.join(unknown)}")
    keys = law_keys()
    bad = sorted(k for k in sections.get(CONTROLLER_NODE, {}) if k.startswith(keys))
    if bad:
        raise ParamError(
            f"{where}: law parameters {', '.join(bad)} belong to the law preset, not the scenario"
        )


def _base(preset: str) -> Scenario:
    """The default scenario of a preset (frozen; cached per set of registered laws)."""
    return _base_cached(preset, law_names())


@cache
def _base_cached(preset: str, laws: tuple[str, ...]) -> Scenario:
    del laws
    law, reading = parse_preset(preset)
    return default_scenario(law, reading)


def build(
    preset: str = "smc",
    sections: Sections | None = None,
    overrides: Mapping[str, object] | None = None,
    *,
    name: str = "",
) -> Scenario:
    """The default scenario for ``preset``, then ``sections``, then ``overrides`` (module
    docstring). Raises :class:`ParamError` naming the parameter."""
    base = _base(preset)
    sim_vals: dict[str, object] = {}
    ctrl_vals: dict[str, object] = {}
    for node, vals in (sections or {}).items():
        kinds = node_specs().get(node)
        if kinds is None:
            raise ParamError(f"unknown node section {node!r}")
        target = sim_vals if node == SIM_NODE else ctrl_vals
        for k, x in vals.items():
            target[k] = _value(kinds.get(k, ParamType.STRING), x)
    per_node = split(overrides or {})
    sim_vals.update(per_node[SIM_NODE])
    ctrl_vals.update(per_node[CONTROLLER_NODE])
    sim_base = SimNodeConfig(
        sim=base.sim, control_period_ns=base.control_period_ns, duration=base.duration
    )
    sim_cfg = sim_config(sim_vals, base=sim_base)
    ctrl_cfg = controller_config(ctrl_vals, base=ControllerNodeConfig(core=base.controller))
    if sim_cfg.duration <= 0.0:
        raise ParamError("duration: an offline run needs a duration > 0 s")
    return Scenario(
        duration=sim_cfg.duration,
        controller=ctrl_cfg.core,
        sim=sim_cfg.sim,
        control_period_ns=sim_cfg.control_period_ns,
        name=name or preset,
        trajectory=ctrl_cfg.trajectory,
    )


def values_of(sc: Scenario) -> dict[str, dict[str, Value]]:
    """The full flat parameter sets of both nodes for a scenario (what a sweep row records)."""
    from arm2dof_control.core.controller_params import controller_values
    from arm2dof_sim.sim_params import sim_values

    sim = sim_values(
        SimNodeConfig(sim=sc.sim, control_period_ns=sc.control_period_ns, duration=sc.duration)
    )
    ctrl = controller_values(ControllerNodeConfig(core=sc.controller, trajectory=sc.trajectory))
    return {SIM_NODE: sim, CONTROLLER_NODE: ctrl}
