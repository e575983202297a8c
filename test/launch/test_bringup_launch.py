"""The bringup cases (arm2dof_control.apps.launch_common) and launch/bringup.launch.py, with
the two launch files that include it (sim.launch.py, hardware.launch.py): which processes
and parameters each case starts, that a combination that means nothing is refused with
one line, and that the launch files build exactly those (launch faked: not in the venv)."""

from __future__ import annotations

import importlib.util
import math
import re
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import pytest
import yaml

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps import launch_common as lc
from arm2dof_control.apps.paramfiles import node_params
from arm2dof_control.core import controller_params as params
from arm2dof_control.core.controller_params import preset_values
from arm2dof_control.core.laws import law_names
from arm2dof_control.drive.canopen.bus import DEFAULT_PORT

REPO = Path(__file__).resolve().parents[2]
#: ROS parameters every node has (rclcpp/rclpy's own), not declared by arm2dof.
BUILTIN = {"use_sim_time"}


def case(**values: str) -> tuple[lc.ProcessSpec, ...]:
    return lc.bringup_processes(lc.bringup_from(values))


def by_exe(specs: tuple[lc.ProcessSpec, ...]) -> dict[str, lc.ProcessSpec]:
    return {s.executable or s.module: s for s in specs}


def merged(spec: lc.ProcessSpec) -> dict[str, Any]:
    """The parameter values the node gets, files then dicts in order (later wins)."""
    out: dict[str, Any] = {}
    for p in spec.parameters:
        if isinstance(p, str):
            out.update(yaml.safe_load(Path(p).read_text())[spec.name]["ros__parameters"])
        else:
            out.update(p)
    return out


# ------------------------------------------------------------------------------ the cases
def test_sim_runs_controller_and_sim_and_ends_with_the_sim() -> None:
    out = case()
    assert [s.executable for s in out] == ["controller_node", "sim_node"]
    ctrl, sim = out
    assert ctrl.parameters[:2] == (lc.config("sim_default"), lc.config("smc"))
    assert ctrl.parameters[2] == {"rate_hz": lc.SIM_CONTROLLER_RATE_HZ, "use_sim_time": False}
    assert sim.ends_launch and not ctrl.ends_launch
    assert sim.parameters[1] == {
        "mode": "realtime",
        "duration": 0.0,
        "start_subscribers": 1,
        "start_recorder": False,
    }


def test_sim_lockstep_recorded_runs_everything_on_sim_time() -> None:
    out = by_exe(case(law="nismc", reading="b", mode="lockstep", record="true", output="x/"))
    assert list(out) == ["controller_node", "sim_node", "recorder_node"]
    assert out["controller_node"].parameters[1] == lc.config("nismc_b")
    # Lockstep: the controller steps on every sample; autostart is its default (true).
    assert out["controller_node"].parameters[2] == {"rate_hz": 0.0, "use_sim_time": True}
    assert params.ControllerNodeConfig().autostart
    # The recorder counts on /joint_states and the start barrier waits for it.
    assert merged(out["sim_node"])["start_subscribers"] == 2
    assert merged(out["sim_node"])["start_recorder"] is True
    # Lockstep: the recorder's log times on /clock, as the stamps (docs/ros_interface.md).
    assert out["recorder_node"].parameters == ({"output": "x/", "use_sim_time": True},)


def test_drives_default_to_internal_control_with_the_profile_and_the_law() -> None:
    (drive,) = case(hardware="real", law="hnismc", reading="b")
    assert drive.executable == "drive_node" and drive.name == ifc.DRIVE_NODE
    assert drive.parameters[0] == lc.config("epos4_ec45") and Path(drive.parameters[0]).is_file()
    assert drive.parameters[1] == {"control": "internal", "duration": 0.0}
    assert drive.parameters[2] == preset_values("hnismc_b")
    assert lc.EMULATED_DRIVE_TIMEOUTS not in drive.parameters


def test_emulated_external_recorded() -> None:
    out = case(hardware="emulated", control="external", record="true", port="47001")
    assert [s.executable or s.module for s in out] == [
        "arm2dof_sim.drive_emulator",
        "drive_node",
        "controller_node",
        "recorder_node",
    ]
    emulator, drive, ctrl, rec = out
    assert emulator.args == ("--channel", "239.74.163.2:47001")
    assert {"can.interface": "udp_multicast", "can.channel": "239.74.163.2:47001"} in (
        drive.parameters
    )
    assert ctrl.parameters[0] == lc.config("smc") and ctrl.name == ifc.CONTROLLER_NODE
    # Nothing commanded until the controller is activated (its default is autostart true).
    assert ctrl.parameters[1] == {"rate_hz": 0.0, "autostart": False}
    # Emulated on a shared machine: the safety timeouts relaxed ...
    assert lc.EMULATED_DRIVE_TIMEOUTS in drive.parameters
    assert ctrl.parameters[2] == lc.EMULATED_CONTROLLER_TIMEOUTS
    # ... and a real arm keeps the profile's and the node's own.
    real = by_exe(case(hardware="real", control="external"))
    assert lc.EMULATED_DRIVE_TIMEOUTS not in real["drive_node"].parameters
    assert real["controller_node"].parameters[2] == {}
    # External control: the controller's topics are recorded (the recorder's default).
    assert rec.parameters == ({"output": "runs/", "use_sim_time": False},)
    # port 0: the bus's default.
    assert (
        by_exe(case(hardware="emulated"))["arm2dof_sim.drive_emulator"]
        .args[1]
        .endswith(f":{DEFAULT_PORT}")
    )


def test_internal_control_records_and_shows_the_drive_nodes_outputs() -> None:
    out = by_exe(case(hardware="emulated", record="true", live="true"))
    topics = merged(out["recorder_node"])["topics"]
    assert topics == [t.path for t in lc.INTERNAL_RECORDED_TOPICS]
    assert ifc.DRIVE_CONTROL_STATE.path in topics and ifc.STATE.path not in topics
    live = out["live_node"]
    assert merged(live) == {"controller": ifc.DRIVE_NODE}
    assert dict(live.remappings) == {
        ifc.REFERENCE.path: ifc.DRIVE_REFERENCE.path,
        ifc.STATE.path: ifc.DRIVE_CONTROL_STATE.path,
    }
    sim_live = by_exe(case(live="true", mode="lockstep"))["live_node"]
    assert sim_live.parameters == ({"use_sim_time": True},) and not sim_live.remappings


VALID = [
    (h, c)
    for h in lc.HARDWARE
    for c in (*lc.CONTROLS, lc.AUTO)
    if (h, c) != ("sim", "internal")  # refused: test_combinations_that_mean_nothing_are_refused
]


@pytest.mark.parametrize(("hardware", "control"), VALID)
def test_every_case_gives_each_node_only_parameters_it_declares(
    hardware: str, control: str
) -> None:
    declared = {node: {sp.name for sp in specs} for node, specs in node_params().items()}
    specs = case(hardware=hardware, control=control, record="true", live="true")
    for spec in specs:
        if spec.module:
            continue
        for p in spec.parameters:
            if isinstance(p, str):  # a parameter file has a section for this very node
                assert spec.name in yaml.safe_load(Path(p).read_text()), (spec.name, p)
        unknown = set(merged(spec)) - declared[spec.name] - BUILTIN
        assert not unknown, (spec.name, unknown)
    assert len({s.name for s in specs if s.name}) == sum(1 for s in specs if s.name)


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"control": "internal"}, "control:=internal needs drives"),
        ({"hardware": "real", "mode": "lockstep"}, "mode:=lockstep is the sim's"),
        ({"hardware": "robot"}, "hardware must be one of sim | emulated | real"),
        ({"control": "both"}, "control must be one of"),
        ({"duration": "abc"}, "duration must be a float, got 'abc'"),
        ({"duration": "-1"}, "duration must be >= 0 s"),
        ({"duration": "nan"}, "duration must be >= 0 s"),
        ({"port": "70000"}, "port must be in [0, 65535]"),
        ({"law": "pid"}, "law must be one of"),
        ({"reading": "c"}, "reading must be one of"),
        ({"hardwar": "sim"}, "unknown bringup argument(s): hardwar"),
    ],
)
def test_combinations_that_mean_nothing_are_refused(values: dict[str, str], fragment: str) -> None:
    with pytest.raises(lc.BringupError) as exc:
        case(**values)
    text = str(exc.value)
    assert fragment in text and "\n" not in text


def test_the_sim_needs_no_hardware_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    # A sim-only install (no python-can) launches the sim; the drives name the extra.
    monkeypatch.setitem(sys.modules, "can", None)
    monkeypatch.delitem(sys.modules, "arm2dof_control.drive.canopen.bus", raising=False)
    assert [s.executable for s in case(record="true")] == [
        "controller_node",
        "sim_node",
        "recorder_node",
    ]
    with pytest.raises(lc.BringupError, match=r"hardware:=emulated needs the hardware extra"):
        case(hardware="emulated")


def test_the_defaults_name_the_sim_with_the_first_law() -> None:
    b = lc.bringup_from({})
    assert (b.hardware, b.control_mode, b.law, b.mode, b.record, b.live) == (
        "sim",
        "external",
        law_names()[0],
        "realtime",
        False,
        False,
    )
    assert lc.bringup_from({"hardware": "emulated"}).control_mode == "internal"
    assert math.isfinite(b.duration) and b.port == 0


# ------------------------------------------------------------------------------ launch files
class Recorder:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class Config(Recorder):
    values: ClassVar[dict[str, str]] = {}

    def perform(self, context: Any) -> str:
        return self.values[self.args[0]]


def fake_launch(monkeypatch: pytest.MonkeyPatch) -> None:
    """launch and launch_ros as recorders of their constructor arguments."""
    attrs = {
        "launch": ("LaunchContext", "LaunchDescription"),
        "launch.actions": (
            "DeclareLaunchArgument",
            "EmitEvent",
            "ExecuteProcess",
            "IncludeLaunchDescription",
            "OpaqueFunction",
            "RegisterEventHandler",
        ),
        "launch.conditions": ("IfCondition", "UnlessCondition"),
        "launch.event_handlers": ("OnProcessExit",),
        "launch.events": ("Shutdown",),
        "launch.launch_description_sources": ("PythonLaunchDescriptionSource",),
        "launch.substitutions": (),
        "launch_ros": (),
        "launch_ros.actions": ("Node",),
    }
    for name, classes in attrs.items():
        mod = types.ModuleType(name)
        for n in classes:
            setattr(mod, n, type(n, (Recorder,), {}))
        monkeypatch.setitem(sys.modules, name, mod)
    sys.modules["launch.substitutions"].LaunchConfiguration = Config  # type: ignore[attr-defined]


def load(monkeypatch: pytest.MonkeyPatch, name: str) -> Any:
    fake_launch(monkeypatch)
    path = REPO / "launch" / f"{name}.launch.py"
    spec = importlib.util.spec_from_file_location(f"{name}_launch", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def declared(desc: Any) -> dict[str, dict[str, Any]]:
    return {
        a.args[0]: a.kwargs for a in desc.args[0] if type(a).__name__ == "DeclareLaunchArgument"
    }


def launched(monkeypatch: pytest.MonkeyPatch, **values: str) -> list[Any]:
    """The actions bringup.launch.py's OpaqueFunction returns for ``values``."""
    desc = load(monkeypatch, "bringup").generate_launch_description()
    defaults = {k: v["default_value"] for k, v in declared(desc).items()}
    Config.values = {**defaults, **values}
    (fn,) = [a for a in desc.args[0] if type(a).__name__ == "OpaqueFunction"]
    return list(fn.kwargs["function"](None))


def test_bringup_declares_every_argument_with_the_cases_defaults(monkeypatch) -> None:
    args = declared(load(monkeypatch, "bringup").generate_launch_description())
    assert {k: v["default_value"] for k, v in args.items()} == lc.bringup_defaults()
    assert args["hardware"]["choices"] == ["sim", "emulated", "real"]
    assert args["law"]["choices"] == list(law_names())
    assert all(v["description"] for v in args.values())
    for name, a in args.items():  # every default is a valid choice (launch refuses others)
        assert a["choices"] is None or a["default_value"] in a["choices"], name


def test_bringup_launches_each_process_of_the_case(monkeypatch) -> None:
    values = {"hardware": "emulated", "control": "external", "record": "true", "live": "true"}
    actions = launched(monkeypatch, **values)
    specs = case(**values)
    assert [type(a).__name__ for a in actions] == ["ExecuteProcess"] + ["Node"] * 4
    assert actions[0].kwargs["cmd"][1:] == ["-m", specs[0].module, *specs[0].args]
    for action, spec in zip(actions[1:], specs[1:], strict=True):
        kw = action.kwargs
        assert (kw["package"], kw["executable"], kw["name"]) == (
            "arm2dof",
            spec.executable,
            spec.name,
        )
        assert kw["parameters"] == list(spec.parameters)
        assert kw["remappings"] == list(spec.remappings)


def test_the_launch_ends_when_the_sim_exits(monkeypatch) -> None:
    actions = launched(monkeypatch, mode="lockstep", record="true")
    kinds = [type(a).__name__ for a in actions]
    assert kinds == ["Node", "Node", "RegisterEventHandler", "Node"]
    (handler,) = actions[2].args
    assert handler.kwargs["target_action"] is actions[1]
    assert actions[1].kwargs["executable"] == "sim_node"
    (emit,) = handler.kwargs["on_exit"]
    assert type(emit.kwargs["event"]).__name__ == "Shutdown"


def test_bringup_refuses_a_case_that_means_nothing(monkeypatch) -> None:
    with pytest.raises(lc.BringupError, match="control:=internal needs drives"):
        launched(monkeypatch, control="internal")


def test_sim_and_hardware_launch_include_bringup_with_hardware_fixed(monkeypatch) -> None:
    bringup = REPO / "launch" / "bringup.launch.py"
    (inc,) = load(monkeypatch, "sim").generate_launch_description().args[0]
    assert type(inc).__name__ == "IncludeLaunchDescription"
    (source,) = inc.args
    assert Path(source.args[0]) == bringup and bringup.is_file()
    assert dict(inc.kwargs["launch_arguments"]) == {"hardware": "sim"}

    desc = load(monkeypatch, "hardware").generate_launch_description()
    assert declared(desc)["emulated"]["choices"] == ["true", "false"]
    includes = [a for a in desc.args[0] if type(a).__name__ == "IncludeLaunchDescription"]
    cases = {
        type(i.kwargs["condition"]).__name__: dict(i.kwargs["launch_arguments"]) for i in includes
    }
    assert cases == {
        "IfCondition": {"hardware": "emulated"},
        "UnlessCondition": {"hardware": "real"},
    }
    assert all(Path(i.args[0].args[0]) == bringup for i in includes)
    for i in includes:  # the condition reads the `emulated` argument
        (config,) = i.kwargs["condition"].args
        assert config.args == ("emulated",)


def test_every_case_starts_console_scripts_and_modules_that_exist() -> None:
    # The launch files name no executable themselves: the cases do (launch_common).
    scripts = set(re.findall(r'"(\w+) = [\w.]+:\w+"', (REPO / "setup.py").read_text()))
    assert {"controller_node", "sim_node", "drive_node", "recorder_node", "live_node"} <= scripts
    for hardware, control in VALID:
        for spec in case(hardware=hardware, control=control, record="true", live="true"):
            if spec.module:
                assert importlib.util.find_spec(spec.module) is not None, spec.module
            else:
                assert spec.executable in scripts, spec.executable
