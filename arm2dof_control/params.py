"""The controller node's parameters: its configuration dataclass, declared once.

Pure (no rclpy, no yaml). Every parameter is a field of :class:`ControllerNodeConfig` or
of the core dataclasses inside it (:class:`~arm2dof_control.controller.ControllerConfig`,
:class:`~arm2dof_control.laws.LawConfig`, gains, :class:`~arm2dof_control.model.ArmParams`,
...), with its description, unit and range in the field's metadata
(:mod:`arm2dof_control.schema`). The flat ROS parameter set, its validation, presets,
parameter files and doc tables are all derived from those fields; nothing here restates
a parameter. The sim node's table lives in :mod:`arm2dof_sim.params`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from arm2dof_control import interface, schema
from arm2dof_control.controller import CONTROL_PERIOD_NS, SAFE_MODES, ControllerConfig
from arm2dof_control.laws import LawConfig, presets
from arm2dof_control.schema import (
    ROS_BUILTIN_PARAMS,
    ParamError,
    ParamSpec,
    ParamType,
    Value,
    check_values,
    spec_map,
)

__all__ = [
    "EXECUTORS",
    "ROS_BUILTIN_PARAMS",
    "TIMEOUT_MODES",
    "ControllerNodeConfig",
    "ParamError",
    "ParamSpec",
    "ParamType",
    "Value",
    "changed",
    "check_values",
    "controller_config",
    "controller_params",
    "controller_values",
    "law_preset_values",
    "preset_values",
    "spec_map",
]

EXECUTORS: tuple[str, ...] = ("single", "events")
TIMEOUT_MODES: tuple[str, ...] = SAFE_MODES


def executor_param(default: str = "events") -> str:
    """The ``executor`` parameter field, shared by every node's configuration."""
    return schema.value(
        default,
        "rclpy executor: single (SingleThreadedExecutor) or events (EventsExecutor)",
        choices=EXECUTORS,
        read_only=True,
    )


@dataclass(frozen=True)
class ControllerNodeConfig:
    """The controller core's configuration plus the node's own settings.

    ``rate_hz``: control timer rate (0 = step on every new sample); ``input_timeout`` (s):
    no valid sample for this long -> safe torque per ``on_timeout`` (``zero`` | ``hold``).
    """

    joints: tuple[str, str] = schema.value(
        interface.DEFAULT_JOINTS,
        "joint names, in the order of every array (matched by name in input)",
        read_only=True,
        unique=True,
    )
    core: ControllerConfig = schema.group(ControllerConfig, name="")
    rate_hz: float = schema.nonnegative(
        1e9 / CONTROL_PERIOD_NS,
        "control rate; 0 = step on every new sample",
        "Hz",
        read_only=True,
    )
    input_timeout: float = schema.positive(
        0.1, "no valid sample for this long -> safe torque (on_timeout)", "s", high=10.0
    )
    on_timeout: str = schema.value(
        "zero",
        "safe torque on stale input: zero, or hold = nominal G(q_last)",
        choices=TIMEOUT_MODES,
    )
    executor: str = executor_param()

    def __post_init__(self) -> None:
        schema.check(self)


def controller_params(base: ControllerNodeConfig | None = None) -> tuple[ParamSpec, ...]:
    """The controller node's parameter specs (defaults from ``base``, else the defaults)."""
    return schema.specs(base if base is not None else ControllerNodeConfig())


def controller_config(
    values: Mapping[str, object], base: ControllerNodeConfig | None = None
) -> ControllerNodeConfig:
    """Validate a whole controller parameter set and build it (missing names: ``base``'s
    values, else the defaults). Raises :class:`ParamError` naming the parameter."""
    cfg: ControllerNodeConfig = schema.build(
        base if base is not None else ControllerNodeConfig(), values
    )
    return cfg


def controller_values(cfg: ControllerNodeConfig) -> dict[str, Value]:
    """Every controller parameter's value for ``cfg`` (inverse of :func:`controller_config`)."""
    return schema.values(cfg)


#: Parameter-name prefixes a law preset sets: the law, every gain group, switching.
def _preset_keys() -> tuple[str, ...]:
    from arm2dof_control.laws import gain_types

    return ("controller", *(f"{g}." for g in gain_types()), "switching.")


def law_preset_values(law: LawConfig) -> dict[str, Value]:
    """The parameters that select ``law`` and its gains (what a preset file holds)."""
    full = controller_values(ControllerNodeConfig(core=ControllerConfig(law=law)))
    return schema.sections_of(_preset_keys(), full)


def preset_values(preset: str) -> dict[str, Value]:
    """Controller parameters of ``laws.presets()[preset]`` (law, gains, switching)."""
    table = presets()
    if preset not in table:
        raise ParamError(f"unknown preset {preset!r}; choose one of {', '.join(table)}")
    return law_preset_values(table[preset])


def changed(old: ControllerNodeConfig, new: ControllerNodeConfig) -> list[str]:
    """Names of the controller parameters whose values differ between two configs."""
    a, b = controller_values(old), controller_values(new)
    return [k for k in a if a[k] != b.get(k)]


def with_core(cfg: ControllerNodeConfig, core: ControllerConfig) -> ControllerNodeConfig:
    """Copy of ``cfg`` with another core configuration."""
    return replace(cfg, core=core)


#: Which controller parameters a scenario file sets (name prefixes).
SCENARIO_CONTROLLER_KEYS: tuple[str, ...] = (
    "model.",
    "reference.",
    "drive.",
    "torque_limit",
    "bumpless_tau",
)
