"""launch/hardware.launch.py (and sim.launch.py, which shares its arguments and recorder
through arm2dof_control.apps.launch_common) import and build their node sets (launch faked: not
in the venv)."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import pytest

from arm2dof_control import ros_interface
from arm2dof_control.apps import launch_common
from arm2dof_control.core import controller_params as params
from arm2dof_control.core.controller_params import preset_values
from arm2dof_control.drive.canopen.node_config import drive_params

REPO = Path(__file__).resolve().parents[2]


class Recorder:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class Config(Recorder):
    values: ClassVar[dict[str, str]] = {}

    def perform(self, context: Any) -> str:
        return self.values[self.args[0]]


def load(monkeypatch: pytest.MonkeyPatch, name: str = "hardware") -> Any:
    names = (
        "launch",
        "launch.actions",
        "launch.event_handlers",
        "launch.events",
        "launch.substitutions",
        "launch_ros",
        "launch_ros.actions",
    )
    mods = {n: types.ModuleType(n) for n in names}
    for mod, attrs in {
        "launch": ("LaunchContext", "LaunchDescription"),
        "launch.actions": (
            "DeclareLaunchArgument",
            "EmitEvent",
            "ExecuteProcess",
            "OpaqueFunction",
            "RegisterEventHandler",
        ),
        "launch.event_handlers": ("OnProcessExit",),
        "launch.events": ("Shutdown",),
        "launch_ros.actions": ("Node",),
    }.items():
        for n in attrs:
            setattr(mods[mod], n, type(n, (Recorder,), {}))
    mods["launch.substitutions"].LaunchConfiguration = Config  # type: ignore[attr-defined]
    for mod_name, m in mods.items():
        monkeypatch.setitem(sys.modules, mod_name, m)
    path = REPO / "launch" / f"{name}.launch.py"
    spec = importlib.util.spec_from_file_location(f"{name}_launch", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def nodes(module: Any, **values: str) -> list[Any]:
    desc = module.generate_launch_description()
    defaults = {a.args[0]: a.kwargs["default_value"] for a in desc.args[0][:-1]}
    Config.values = {**defaults, **values}
    return module._nodes(None)


def test_internal_runs_only_the_drive_node_with_profile_and_law(monkeypatch) -> None:
    module = load(monkeypatch)
    out = nodes(module, law="hnismc", reading="b")
    assert [n.kwargs["executable"] for n in out] == ["drive_node"]
    params = out[0].kwargs["parameters"]
    assert params[0].endswith("config/epos4_ec45.yaml") and Path(params[0]).is_file()
    assert params[1] == {"control": "internal"} and params[2] == preset_values("hnismc_b")
    assert out[0].kwargs["name"] == ros_interface.DRIVE_NODE


def test_external_emulated_recorded(monkeypatch) -> None:
    module = load(monkeypatch)
    out = nodes(module, control="external", emulated="true", record="true", port="47001")
    kinds = [n.kwargs.get("executable") or n.kwargs["cmd"][2] for n in out]
    assert kinds == [
        "arm2dof_sim.drive_emulator",
        "drive_node",
        "controller_node",
        "recorder_node",
    ]
    assert out[0].kwargs["cmd"][3:] == ["--channel", "239.74.163.2:47001"]
    drive = out[1].kwargs["parameters"]
    assert {"can.interface": "udp_multicast", "can.channel": "239.74.163.2:47001"} in drive
    ctrl = out[2].kwargs["parameters"]
    assert (
        ctrl[0].endswith("config/smc.yaml")
        and out[2].kwargs["name"] == ros_interface.CONTROLLER_NODE
    )
    # Nothing commanded until the controller is activated (its default is autostart true).
    assert ctrl[1] == {"rate_hz": 0.0, "autostart": False}
    assert params.ControllerNodeConfig().autostart
    # Emulated on a shared machine: the safety timeouts relaxed, each a declared parameter.
    assert launch_common.EMULATED_DRIVE_TIMEOUTS in drive
    assert ctrl[2] == launch_common.EMULATED_CONTROLLER_TIMEOUTS
    drive_names = {spec.name for spec in drive_params()}
    assert set(launch_common.EMULATED_DRIVE_TIMEOUTS) <= drive_names
    assert set(launch_common.EMULATED_CONTROLLER_TIMEOUTS) <= {
        spec.name for spec in params.controller_params()
    }
    # ... and a real arm keeps the profile's and the node's own.
    real = nodes(module, control="external", emulated="false")
    assert launch_common.EMULATED_DRIVE_TIMEOUTS not in real[0].kwargs["parameters"]
    assert real[1].kwargs["parameters"][2] == {}
    assert out[3].kwargs["parameters"] == [{"output": "runs/", "use_sim_time": False}]


def test_sim_launch_shares_the_arguments_and_the_recorder(monkeypatch) -> None:
    hw = load(monkeypatch)
    sim = load(monkeypatch, "sim")

    def declared(module: Any) -> dict[str, dict[str, Any]]:
        return {a.args[0]: a.kwargs for a in module.generate_launch_description().args[0][:-1]}

    shared = ("law", "reading", "preset", "record", "output")
    assert all(declared(sim)[n] == declared(hw)[n] for n in shared)
    out = nodes(sim, law="nismc", reading="b", mode="lockstep", record="true", output="x/")
    kinds = [n.kwargs.get("executable") for n in out]
    assert kinds == ["controller_node", "sim_node", None, "recorder_node"]
    ctrl = out[0].kwargs["parameters"]
    assert ctrl[1].endswith("config/nismc_b.yaml")
    assert ctrl[2] == {"rate_hz": 0.0, "use_sim_time": True}  # autostart: its default, true
    # Lockstep: the recorder's log times on /clock, as the stamps (docs/ros_interface.md).
    assert out[3].kwargs["parameters"] == [{"output": "x/", "use_sim_time": True}]
    hw_recorder = nodes(hw, record="true", output="x/")[-1].kwargs
    assert hw_recorder["parameters"] == [{"output": "x/", "use_sim_time": False}]
    assert {**out[3].kwargs, "parameters": None} == {**hw_recorder, "parameters": None}
    realtime = nodes(sim, mode="realtime", record="true", output="x/")[-1]
    assert realtime.kwargs["parameters"] == [{"output": "x/", "use_sim_time": False}]
