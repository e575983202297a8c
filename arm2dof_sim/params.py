"""The sim node's parameters, the generated parameter files and the parameter docs.

Pure (no rclpy, no yaml). Every sim parameter is a field of :class:`SimNodeConfig` or of
the plant-side dataclasses inside it (:class:`~arm2dof_sim.simulator.SimConfig`, plant,
friction, disturbance, drives, current loop, sensors), declared once with its metadata
(:mod:`arm2dof_control.schema`). The plant does not change mid-run, so every sim
parameter is read-only. ``python -m arm2dof_sim.params --write`` regenerates config/*.yaml
and the parameter tables of docs/ros_interface.md; ``--check`` (the test) reports stale ones.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from arm2dof_control import interface, schema
from arm2dof_control.controller import CONTROL_PERIOD_NS
from arm2dof_control.laws import presets
from arm2dof_control.params import (
    SCENARIO_CONTROLLER_KEYS,
    ControllerNodeConfig,
    controller_params,
    controller_values,
    executor_param,
    preset_values,
)
from arm2dof_control.schema import ParamError, ParamSpec, Value
from arm2dof_sim.engine import Scenario, default_scenario
from arm2dof_sim.simulator import SimConfig

SIM_MODES: tuple[str, ...] = ("realtime", "lockstep")
COMMAND_INPUTS: tuple[str, ...] = ("effort", "command", "current")
CONTROLLER_NODE = interface.CONTROLLER_NODE
SIM_NODE = interface.SIM_NODE


@dataclass(frozen=True)
class SimNodeConfig:
    """The simulator's configuration plus the sim node's own settings.

    ``mode``: ``realtime`` (wall-clock timer at the sensor rate) or ``lockstep`` (one control
    tick per answered sample, see arm2dof_sim.sim_node); ``command_input``: which topic
    drives the motors; ``control_period_ns``: lockstep tick; ``duration`` (s, 0 = forever);
    ``start_subscribers``: lockstep starts once ``/joint_states`` has this many readers;
    ``start_timeout``/``lockstep_timeout`` (s, wall): bounded waits for them / each command.
    """

    joints: tuple[str, str] = schema.value(
        interface.DEFAULT_JOINTS,
        "joint names published on /joint_states (and the order of command arrays)",
    )
    mode: str = schema.value(
        "realtime",
        "realtime: wall-clock timer at sensor_rate_hz; lockstep: wait for each command",
        choices=SIM_MODES,
    )
    command_input: str = schema.value(
        "effort",
        "effort: /effort_controller/commands (N m); command: /arm2dof_controller/command"
        " (N m); current: /arm2dof_controller/current_commands (A)",
        choices=COMMAND_INPUTS,
    )
    sim: SimConfig = schema.group(SimConfig, name="")
    control_period_ns: int = schema.positive(
        CONTROL_PERIOD_NS,
        "lockstep: control ticks per second of sim time (paper: 800 Hz)",
        "Hz",
        name="control_rate_hz",
        codec=schema.RATE_HZ,
    )
    duration: float = schema.nonnegative(
        0.0, "stop after this much sim time (0 = run forever); lockstep exits by itself", "s"
    )
    start_subscribers: int = schema.nonnegative(
        1, "start the clock once /joint_states has this many subscribers (0 = at once)"
    )
    start_timeout: float = schema.positive(
        30.0, "lockstep: give up (exit 1) if they are not there after this long (wall)", "s"
    )
    lockstep_timeout: float = schema.positive(
        5.0, "lockstep: wait at most this long (wall) for each command", "s"
    )
    executor: str = executor_param()

    def __post_init__(self) -> None:
        schema.check(self)
        p, h = self.control_period_ns, self.sim.substep_ns
        if not (isinstance(p, int) and p > 0 and p % h == 0):
            raise ParamError(
                f"control_rate_hz: the control period ({p} ns) must be a multiple of the "
                f"plant sub-step ({h} ns)"
            )


def sim_params(base: SimNodeConfig | None = None) -> tuple[ParamSpec, ...]:
    """The sim node's parameter specs (all read-only; defaults from ``base``)."""
    return schema.specs(base if base is not None else SimNodeConfig(), read_only=True)


def sim_config(values: Mapping[str, object], base: SimNodeConfig | None = None) -> SimNodeConfig:
    """Validate a whole sim parameter set and build it (missing names: ``base``'s values,
    else the defaults). Raises :class:`ParamError` naming the parameter."""
    cfg: SimNodeConfig = schema.build(base if base is not None else SimNodeConfig(), values)
    return cfg


def sim_values(cfg: SimNodeConfig) -> dict[str, Value]:
    """Every sim parameter's value for ``cfg`` (inverse of :func:`sim_config`)."""
    return schema.values(cfg)


#: Which sim parameters a scenario file sets (name prefixes).
SCENARIO_SIM_KEYS: tuple[str, ...] = (
    "plant.",
    "friction.",
    "disturbance.",
    "initial.",
    "sensor_rate_hz",
    "control_rate_hz",
    "substep_ns",
    "command_timeout",
    "duration",
)


def scenario_values(scenario: Scenario) -> dict[str, dict[str, Value]]:
    """``{node: values}`` for a scenario: the keys of a scenario file, per node."""
    sim = sim_values(
        SimNodeConfig(
            sim=scenario.sim,
            control_period_ns=scenario.control_period_ns,
            duration=scenario.duration,
        )
    )
    ctrl = controller_values(ControllerNodeConfig(core=scenario.controller))
    return {
        SIM_NODE: schema.sections_of(SCENARIO_SIM_KEYS, sim),
        CONTROLLER_NODE: schema.sections_of(SCENARIO_CONTROLLER_KEYS, ctrl),
    }


_GENERATED = "Generated by `python -m arm2dof_sim.params --write`; do not edit by hand."


def config_files() -> dict[str, str]:
    """Every generated file of config/: name -> text (one preset per law and reading, and
    the default scenario)."""
    out: dict[str, str] = {}
    for stem in presets():
        header = (
            f"Controller preset {stem}: laws.presets()[{stem!r}] (the paper's gains; "
            f"docs/ros_interface.md).\n{_GENERATED}\nUse: controller_node --ros-args "
            f"--params-file {stem}.yaml"
        )
        out[f"{stem}.yaml"] = schema.yaml_text({CONTROLLER_NODE: preset_values(stem)}, header)
    header = (
        "The offline engine's default scenario (arm2dof_sim.engine.default_scenario,\n"
        "docs/scenario.md) for both nodes; combine with a controller preset.\n" + _GENERATED
    )
    out["sim_default.yaml"] = schema.yaml_text(scenario_values(default_scenario()), header)
    return out


def doc_sections() -> dict[str, str]:
    """Generated blocks of docs/ros_interface.md: tag -> Markdown."""
    return {
        "controller parameters": schema.markdown_table(controller_params()),
        "sim parameters": schema.markdown_table(sim_params()),
    }


def _markers(tag: str) -> tuple[str, str]:
    return f"<!-- BEGIN GENERATED: {tag} -->\n", f"<!-- END GENERATED: {tag} -->"


def render_doc(text: str, sections: Mapping[str, str] | None = None) -> str:
    """``text`` with every generated block replaced by its current content."""
    for tag, body in (sections if sections is not None else doc_sections()).items():
        begin, end = _markers(tag)
        i, j = text.find(begin), text.find(end)
        if i < 0 or j < i:
            raise ParamError(f"document has no block {begin.strip()} ... {end}")
        text = text[: i + len(begin)] + body + text[j:]
    return text


def generated_files(root: Path) -> dict[Path, str]:
    """Every generated file under ``root`` (config/*.yaml, docs/ros_interface.md) -> text."""
    wanted = {root / "config" / n: t for n, t in config_files().items()}
    doc = root / "docs" / "ros_interface.md"
    wanted[doc] = render_doc(doc.read_text())
    return wanted


def main(argv: Sequence[str] | None = None) -> int:
    """``--write``: regenerate config/*.yaml and docs/ros_interface.md; else compare."""
    ap = argparse.ArgumentParser(prog="python -m arm2dof_sim.params")
    ap.add_argument("--root", default=str(Path(__file__).resolve().parent.parent))
    ap.add_argument("--write", action="store_true", help="write the files (else only check)")
    args = ap.parse_args(argv)
    wanted = generated_files(Path(args.root))
    stale = [p for p, t in wanted.items() if not p.is_file() or p.read_text() != t]
    if args.write:
        for p in stale:
            p.write_text(wanted[p])
            print(f"wrote {p}")
        return 0
    for p in stale:
        print(f"out of date: {p}")
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
