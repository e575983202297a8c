"""Sim + controller (+ recorder) for users with a full ROS 2 install (launch, launch_ros).

    ros2 launch arm2dof sim.launch.py law:=hnismc reading:=b mode:=lockstep record:=true

Arguments: ``law`` (smc | nismc | hnismc), ``reading`` (a | b: the two readings of the
NISMC gains, docs/errata.md E5), ``preset`` (a config/ file stem overriding
law/reading, e.g. ``nismc_b``), ``scenario`` (config/ file for both nodes, default
``sim_default``), ``mode`` (realtime | lockstep), ``duration`` (s, 0 = forever; lockstep
ends the sim after it), ``record`` (true: also run ``recorder_node``), ``output`` (the
recorder's bag directory). The launch ends when the sim exits. In lockstep the controller
steps on every sample on sim time (``rate_hz: 0``, ``use_sim_time: true``), as the sim's
lockstep requires.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from arm2dof_control import interface
from arm2dof_control.laws import DEFAULT_READING, READINGS, law_names
from arm2dof_control.laws import preset_name as law_preset_name
from launch import LaunchContext, LaunchDescription


def _config(name: str) -> str:
    try:
        from arm2dof_control.paths import config_path

        return str(config_path(name))
    except ImportError:  # pragma: no cover - package not importable: installed share dir
        from ament_index_python.packages import get_package_share_directory

        return str(Path(get_package_share_directory("arm2dof")) / "config" / f"{name}.yaml")


def preset_name(law: str, reading: str, preset: str = "") -> str:
    """The config/ preset file stem for ``law`` and NISMC gain ``reading``."""
    if preset:
        return preset
    if law not in law_names():
        raise ValueError(f"law must be one of {', '.join(law_names())}, got {law!r}")
    if reading not in READINGS:
        raise ValueError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}")
    return law_preset_name(law, reading)


def _nodes(context: LaunchContext, *args: Any, **kwargs: Any) -> list[Any]:
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    mode = arg("mode")
    lockstep = mode == "lockstep"
    record = arg("record").lower() in ("true", "1", "yes")
    scenario = _config(arg("scenario"))
    preset = _config(preset_name(arg("law"), arg("reading"), arg("preset")))
    duration = float(arg("duration"))
    sim = Node(
        package="arm2dof",
        executable="sim_node",
        name=interface.SIM_NODE,
        output="screen",
        parameters=[
            scenario,
            {
                "mode": mode,
                "duration": duration,
                # With a recorder: it counts on /joint_states, and the start barrier waits
                # until it is ready on every recorded topic.
                "start_subscribers": 2 if record else 1,
                "start_recorder": record,
            },
        ],
    )
    nodes: list[Any] = [
        Node(
            package="arm2dof",
            executable="controller_node",
            name=interface.CONTROLLER_NODE,
            output="screen",
            parameters=[
                scenario,
                preset,
                {"rate_hz": 0.0 if lockstep else 800.0, "use_sim_time": lockstep},
            ],
        ),
        sim,
        # When the sim ends (lockstep after `duration`, or any exit) the launch ends too.
        RegisterEventHandler(
            OnProcessExit(target_action=sim, on_exit=[EmitEvent(event=Shutdown())])
        ),
    ]
    if record:
        nodes.append(
            Node(
                package="arm2dof",
                executable="recorder_node",
                name=interface.RECORDER_NODE,
                output="screen",
                # Lockstep: log times on sim time, as the stamps (docs/ros_interface.md).
                parameters=[{"output": arg("output"), "use_sim_time": lockstep}],
            )
        )
    return nodes


def generate_launch_description() -> LaunchDescription:
    """The launch arguments and the node set."""
    return LaunchDescription(
        [
            DeclareLaunchArgument("law", default_value=law_names()[0], choices=list(law_names())),
            DeclareLaunchArgument(
                "reading", default_value=DEFAULT_READING, choices=list(READINGS)
            ),
            DeclareLaunchArgument("preset", default_value="", description="config/ stem"),
            DeclareLaunchArgument("scenario", default_value="sim_default"),
            DeclareLaunchArgument(
                "mode", default_value="realtime", choices=["realtime", "lockstep"]
            ),
            DeclareLaunchArgument("duration", default_value="0.0"),
            DeclareLaunchArgument("record", default_value="false"),
            DeclareLaunchArgument("output", default_value="runs/"),
            OpaqueFunction(function=_nodes),
        ]
    )
