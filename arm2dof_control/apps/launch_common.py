"""The bringup cases, declared once: which processes each launch case starts, with which
parameters (:func:`bringup_processes`, pure), and the launch arguments that choose the case.

``launch/bringup.launch.py`` is the one launch file (``hardware:=sim|emulated|real``,
``control:=internal|external``, ``law:=``, ``record:=``, ``live:=``, ...);
``launch/sim.launch.py`` and ``launch/hardware.launch.py`` include it with ``hardware``
fixed. :class:`Bringup` is one case, checked (a combination that means nothing is refused
with one line, :class:`BringupError`); :class:`ProcessSpec` is one process of it.

``launch`` and ``launch_ros`` are imported where they are used (:func:`bringup_arguments`,
:func:`bringup_actions`): a full ROS 2 install has them, the plain venv does not
(test/launch fakes them).
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core.controller_params import preset_values
from arm2dof_control.core.laws import DEFAULT_READING, READINGS, law_names
from arm2dof_control.core.laws import preset_name as law_preset_name
from arm2dof_control.errors import Arm2dofError
from arm2dof_control.paths import config_path

#: ``hardware:=``: the simulated arm (sim_node), the emulated CANopen drives
#: (drive_emulator + drive_node on the loopback-only bus) or the real arm (drive_node on
#: the profile's bus); the ``use_mock_hardware`` choice of ROS drivers, with a sim too.
HARDWARE: tuple[str, ...] = ("sim", "emulated", "real")
#: ``control:=``: internal (the drive node runs the law on every SYNC) or external
#: (controller_node over DDS); ``auto``: external with the sim, internal with drives.
CONTROLS: tuple[str, ...] = ("internal", "external")
AUTO = "auto"
#: ``mode:=`` of the sim (realtime: wall-clock timer; lockstep: a sample per command).
MODES: tuple[str, ...] = ("realtime", "lockstep")
#: The controller's period in realtime sim runs (lockstep: every sample, ``rate_hz: 0``).
SIM_CONTROLLER_RATE_HZ = 800.0

#: What ``hardware:=emulated`` relaxes in the drive node, for a shared or loaded computer
#: whose stalls of 0.3 s and more would otherwise end the emulated run (a command timeout,
#: missed cycles, the heartbeat of a drive or of the master); a real arm keeps the
#: profile's and the node's defaults (docs/hardware.md, "Emulated drives").
EMULATED_DRIVE_TIMEOUTS: dict[str, Any] = {
    "command_timeout": 0.5,
    "max_missed_cycles": 100,
    "profile.heartbeat_timeout": 1.0,
    "watchdog.consumer_timeout_ms": 2000,
}
#: The same for the external controller with the emulated drives.
EMULATED_CONTROLLER_TIMEOUTS: dict[str, Any] = {"input_timeout": 0.5}

#: What the recorder records with internal control: the drive node's outputs (its twins of
#: the controller's topics; no sim_node, so no true joint states) and its trajectory input.
#: Not /diagnostics: the drive node sends it from its start, before any run, and a recorder
#: that subscribes later would report those as lost (so the tolerances in force are in the
#: drive node's parameters, not in such a bag).
INTERNAL_RECORDED_TOPICS: tuple[ifc.Topic, ...] = (
    ifc.JOINT_STATES,
    ifc.DRIVE_COMMAND,
    ifc.DRIVE_REFERENCE,
    ifc.DRIVE_CONTROL_STATE,
    ifc.DRIVE_JOINT_TRAJECTORY,
)


class BringupError(Arm2dofError, ValueError):
    """A bringup case that means nothing, or a launch argument out of its range."""


def config(name: str) -> str:
    """The path of config/``name``.yaml (:func:`arm2dof_control.paths.config_path`)."""
    return str(config_path(name))


def truthy(text: str) -> bool:
    """A launch argument's text as a bool (``true``, ``1``, ``yes``; any case)."""
    return text.lower() in ("true", "1", "yes")


def preset_name(law: str, reading: str, preset: str = "") -> str:
    """The config/ preset file stem for ``law`` and NISMC gain ``reading`` (``preset``, if
    given, wins)."""
    if preset:
        return preset
    if law not in law_names():
        raise BringupError(f"law must be one of {', '.join(law_names())}, got {law!r}")
    if reading not in READINGS:
        raise BringupError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}")
    return law_preset_name(law, reading)


def _first_law() -> str:
    return law_names()[0]


@dataclass(frozen=True)
class Bringup:
    """One bringup case: the launch arguments, typed and checked (each field is one
    ``name:=value`` of ``launch/bringup.launch.py``; ``metadata["help"]`` describes it)."""

    hardware: str = field(
        default="sim",
        metadata={
            "help": "sim: sim_node; emulated: drive_emulator + drive_node on the loopback-only"
            " bus; real: drive_node on the profile's bus"
        },
    )
    control: str = field(
        default=AUTO,
        metadata={
            "help": "internal: the law in drive_node; external: controller_node; auto:"
            " external with hardware:=sim, else internal"
        },
    )
    law: str = field(default_factory=_first_law, metadata={"help": "the law"})
    reading: str = field(default=DEFAULT_READING, metadata={"help": "NISMC gain reading"})
    preset: str = field(default="", metadata={"help": "config/ stem overriding law/reading"})
    scenario: str = field(
        default="sim_default", metadata={"help": "config/ file of the sim and the controller"}
    )
    mode: str = field(
        default="realtime", metadata={"help": "the sim's: lockstep = one sample per command"}
    )
    duration: float = field(
        default=0.0,
        metadata={"help": "s (0 = forever); sim: sim time, then the launch ends; drives: SYNC"},
    )
    profile: str = field(default="epos4_ec45", metadata={"help": "config/ file of the drive"})
    port: int = field(
        default=0, metadata={"help": "emulated: UDP port of the bus (0 = the bus's default)"}
    )
    record: bool = field(default=False, metadata={"help": "true: also run recorder_node"})
    output: str = field(default="runs/", metadata={"help": "the recorder's bag path"})
    live: bool = field(default=False, metadata={"help": "true: also run live_node (Foxglove)"})

    def __post_init__(self) -> None:
        def one_of(name: str, value: str, allowed: tuple[str, ...]) -> None:
            if value not in allowed:
                raise BringupError(f"{name} must be one of {' | '.join(allowed)}, got {value!r}")

        one_of("hardware", self.hardware, HARDWARE)
        one_of("control", self.control, (*CONTROLS, AUTO))
        one_of("mode", self.mode, MODES)
        preset_name(self.law, self.reading, self.preset)
        if self.hardware == "sim" and self.control == "internal":
            raise BringupError(
                "control:=internal needs drives (hardware:=emulated or real): the sim has no"
                " controller of its own; use control:=external (the default with hardware:=sim)"
            )
        if self.hardware != "sim" and self.mode != "realtime":
            raise BringupError(
                f"mode:={self.mode} is the sim's (hardware:=sim); drives run on their SYNC"
            )
        if not self.duration >= 0.0:  # also NaN
            raise BringupError(f"duration must be >= 0 s, got {self.duration!r}")
        if not 0 <= self.port <= 65535:
            raise BringupError(f"port must be in [0, 65535], got {self.port}")

    @property
    def control_mode(self) -> str:
        """``control`` with ``auto`` resolved: external with the sim, internal with drives."""
        if self.control != AUTO:
            return self.control
        return "external" if self.hardware == "sim" else "internal"

    @property
    def lockstep(self) -> bool:
        """The sim in lockstep: every node on sim time."""
        return self.mode == "lockstep"


def bringup_defaults() -> dict[str, str]:
    """Every bringup launch argument with its default, as launch text."""
    default = Bringup()
    return {f.name: _text(getattr(default, f.name)) for f in fields(Bringup)}


def _text(value: object) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


def bringup_from(values: Mapping[str, str]) -> Bringup:
    """The case that launch arguments ``values`` (text; absent ones take their defaults)
    name; :class:`BringupError` with one line if one is not of its type or the case
    means nothing."""
    unknown = set(values) - {f.name for f in fields(Bringup)}
    if unknown:
        raise BringupError(f"unknown bringup argument(s): {', '.join(sorted(unknown))}")
    kwargs: dict[str, Any] = {}
    for f in fields(Bringup):
        if f.name not in values:
            continue
        text = values[f.name]
        kind = type(getattr(Bringup(), f.name))
        try:
            kwargs[f.name] = truthy(text) if kind is bool else kind(text)
        except ValueError:
            raise BringupError(f"{f.name} must be a {kind.__name__}, got {text!r}") from None
    return Bringup(**kwargs)


@dataclass(frozen=True)
class ProcessSpec:
    """One process of a bringup case: a node of package arm2dof (``executable``, its
    console script, named ``name``) or, with ``module``, ``python -m module *args``.

    ``parameters`` are parameter files (paths) and dicts in the order launch_ros applies
    them (later wins); ``ends_launch``: the launch ends when this process exits.
    """

    executable: str = ""
    name: str = ""
    parameters: tuple[Any, ...] = ()
    remappings: tuple[tuple[str, str], ...] = ()
    module: str = ""
    args: tuple[str, ...] = ()
    ends_launch: bool = False


def _recorder(b: Bringup) -> ProcessSpec:
    params: dict[str, Any] = {"output": b.output, "use_sim_time": b.lockstep}
    if b.control_mode == "internal":
        params["topics"] = [t.path for t in INTERNAL_RECORDED_TOPICS]
    return ProcessSpec("recorder_node", ifc.RECORDER_NODE, (params,))


def _live(b: Bringup) -> ProcessSpec:
    """live_node; with internal control it reads the drive node's twins of the
    controller's reference and state, and the drive node's parameters."""
    if b.control_mode == "external":
        return ProcessSpec("live_node", ifc.LIVE_NODE, ({"use_sim_time": b.lockstep},))
    remaps = (
        (ifc.REFERENCE.path, ifc.DRIVE_REFERENCE.path),
        (ifc.STATE.path, ifc.DRIVE_CONTROL_STATE.path),
    )
    return ProcessSpec("live_node", ifc.LIVE_NODE, ({"controller": ifc.DRIVE_NODE},), remaps)


def _sim_processes(b: Bringup, preset: str) -> list[ProcessSpec]:
    scenario = config(b.scenario)
    controller = ProcessSpec(
        "controller_node",
        ifc.CONTROLLER_NODE,
        (
            scenario,
            config(preset),
            {
                "rate_hz": 0.0 if b.lockstep else SIM_CONTROLLER_RATE_HZ,
                "use_sim_time": b.lockstep,
            },
        ),
    )
    sim = ProcessSpec(
        "sim_node",
        ifc.SIM_NODE,
        (
            scenario,
            {
                "mode": b.mode,
                "duration": b.duration,
                # With a recorder: it counts on /joint_states, and the start barrier waits
                # until it is ready on every recorded topic.
                "start_subscribers": 2 if b.record else 1,
                "start_recorder": b.record,
            },
        ),
        ends_launch=True,  # lockstep after `duration`, or any exit: the launch ends too
    )
    return [controller, sim]


def _drive_processes(b: Bringup, preset: str) -> list[ProcessSpec]:
    # The CANopen modules need the hardware extra (python-can): not imported for the sim.
    try:
        from arm2dof_control.drive.canopen.bus import (
            DEFAULT_PORT,
            UDP_MULTICAST,
            multicast_channel,
        )
    except ImportError as exc:
        raise BringupError(
            f"hardware:={b.hardware} needs the hardware extra, which does not import here"
            f" ({exc}); fix: pip install -c constraints.txt '.[ros,hardware]' from the arm2dof"
            " source"
        ) from None

    emulated = b.hardware == "emulated"
    control = b.control_mode
    drive_params: list[Any] = [config(b.profile), {"control": control, "duration": b.duration}]
    if control == "internal":
        drive_params.append(preset_values(preset))  # the law's parameters, for this node
    out: list[ProcessSpec] = []
    if emulated:
        channel = multicast_channel(b.port or DEFAULT_PORT)
        out.append(ProcessSpec(module="arm2dof_sim.drive_emulator", args=("--channel", channel)))
        drive_params.append({"can.interface": UDP_MULTICAST, "can.channel": channel})
        drive_params.append(EMULATED_DRIVE_TIMEOUTS)
    out.append(ProcessSpec("drive_node", ifc.DRIVE_NODE, tuple(drive_params)))
    if control == "external":
        # Unconfigured until activated: nothing is commanded before the drive is up.
        out.append(
            ProcessSpec(
                "controller_node",
                ifc.CONTROLLER_NODE,
                (
                    config(preset),
                    {"rate_hz": 0.0, "autostart": False},
                    EMULATED_CONTROLLER_TIMEOUTS if emulated else {},
                ),
            )
        )
    return out


def bringup_processes(b: Bringup) -> tuple[ProcessSpec, ...]:
    """Every process of case ``b``, in start order.

    sim: controller_node (external control; steps on every sample on sim time in lockstep,
    and configures and activates itself) and sim_node. emulated / real: drive_node
    (unconfigured until ``configure`` + ``activate``), after drive_emulator on the
    loopback-only bus if emulated, and controller_node (``autostart: false``) with external
    control. Then recorder_node if ``record``, live_node if ``live``.
    """
    preset = preset_name(b.law, b.reading, b.preset)
    out = _sim_processes(b, preset) if b.hardware == "sim" else _drive_processes(b, preset)
    if b.record:
        out.append(_recorder(b))
    if b.live:
        out.append(_live(b))
    return tuple(out)


# ------------------------------------------------------------------------------ launch
def bringup_arguments(fixed: Mapping[str, str] | None = None) -> list[Any]:
    """A ``DeclareLaunchArgument`` per bringup argument but those in ``fixed``."""
    from launch.actions import DeclareLaunchArgument

    meta = {f.name: f.metadata["help"] for f in fields(Bringup)}
    choices: dict[str, list[str]] = {
        "hardware": list(HARDWARE),
        "control": [*CONTROLS, AUTO],
        "law": list(law_names()),
        "reading": list(READINGS),
        "mode": list(MODES),
    }
    return [
        DeclareLaunchArgument(
            name, default_value=default, description=meta[name], choices=choices.get(name)
        )
        for name, default in bringup_defaults().items()
        if name not in (fixed or {})
    ]


def arg(context: Any, name: str) -> str:
    """The value of launch argument ``name`` in ``context``."""
    from launch.substitutions import LaunchConfiguration

    return str(LaunchConfiguration(name).perform(context))


def bringup_actions(context: Any, *args: Any, **kwargs: Any) -> list[Any]:
    """The launch actions of the case the launch arguments in ``context`` name (an
    ``OpaqueFunction``'s function): a ``Node`` or ``ExecuteProcess`` per
    :class:`ProcessSpec`, and a shutdown of the launch when one that ends it exits."""
    values = {name: arg(context, name) for name in bringup_defaults()}
    return launch_actions(bringup_processes(bringup_from(values)))


def launch_actions(specs: tuple[ProcessSpec, ...]) -> list[Any]:
    """``specs`` as launch actions (launch, launch_ros)."""
    from launch.actions import EmitEvent, ExecuteProcess, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch_ros.actions import Node

    out: list[Any] = []
    for spec in specs:
        action: Any
        if spec.module:
            cmd = [sys.executable, "-m", spec.module, *spec.args]
            action = ExecuteProcess(cmd=cmd, output="screen")
        else:
            action = Node(
                package="arm2dof",
                executable=spec.executable,
                name=spec.name,
                output="screen",
                parameters=list(spec.parameters),
                remappings=list(spec.remappings),
            )
        out.append(action)
        if spec.ends_launch:
            out.append(
                RegisterEventHandler(
                    OnProcessExit(target_action=action, on_exit=[EmitEvent(event=Shutdown())])
                )
            )
    return out
