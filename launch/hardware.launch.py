"""The real arm: drive_node (+ controller_node, + recorder), or the emulated drives.

    ros2 launch arm2dof hardware.launch.py law:=hnismc reading:=b
    ros2 launch arm2dof hardware.launch.py control:=external emulated:=true record:=true

Arguments: ``law``/``reading``/``preset`` (as sim.launch.py), ``profile`` (config/ file of
the drive node, default ``epos4_ec45``), ``control`` (internal: the drive node runs the
law on every SYNC; external: controller_node over DDS, on every sample), ``emulated``
(true: also start the loopback CAN hub and ``drive_emulator``, and point the drive node
at them), ``port`` (the hub's port), ``record``, ``output``. Nothing is armed: the drive
node starts unconfigured; ``arm2dof lifecycle set /arm2dof_drive configure`` then
``activate`` (or ``ros2 lifecycle set``) enables the drives (docs/hardware.md).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from arm2dof_control import interface
from arm2dof_control.drive.bus import remote_url
from arm2dof_control.laws import DEFAULT_READING, READINGS, law_names
from arm2dof_control.laws import preset_name as law_preset_name
from arm2dof_control.params import preset_values
from launch import LaunchContext, LaunchDescription


def _config(name: str) -> str:
    try:
        from arm2dof_control.paths import config_path

        return str(config_path(name))
    except ImportError:  # pragma: no cover - package not importable: installed share dir
        from ament_index_python.packages import get_package_share_directory

        return str(Path(get_package_share_directory("arm2dof")) / "config" / f"{name}.yaml")


def _nodes(context: LaunchContext, *args: Any, **kwargs: Any) -> list[Any]:
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    preset = arg("preset") or law_preset_name(arg("law"), arg("reading"))
    control = arg("control")
    emulated = arg("emulated").lower() in ("true", "1", "yes")
    drive_params: list[Any] = [_config(arg("profile")), {"control": control}]
    if control == "internal":
        drive_params.append(preset_values(preset))  # the law's parameters, for this node
    out: list[Any] = []
    if emulated:
        port = arg("port")
        url = remote_url(int(port))
        out.append(
            ExecuteProcess(
                cmd=[sys.executable, "-m", "arm2dof_control.cli", "canbus", "--port", port],
                output="screen",
            )
        )
        out.append(
            ExecuteProcess(
                cmd=[sys.executable, "-m", "arm2dof_control.drive.emulator", "--channel", url],
                output="screen",
            )
        )
        drive_params.append({"can.interface": "remote", "can.channel": url})
    out.append(
        Node(
            package="arm2dof",
            executable="drive_node",
            name=interface.DRIVE_NODE,
            output="screen",
            parameters=drive_params,
        )
    )
    if control == "external":
        out.append(
            Node(
                package="arm2dof",
                executable="controller_node",
                name=interface.CONTROLLER_NODE,
                output="screen",
                parameters=[_config(preset), {"rate_hz": 0.0}],
            )
        )
    if arg("record").lower() in ("true", "1", "yes"):
        out.append(
            Node(
                package="arm2dof",
                executable="recorder_node",
                name=interface.RECORDER_NODE,
                output="screen",
                parameters=[{"output": arg("output")}],
            )
        )
    return out


def generate_launch_description() -> LaunchDescription:
    """The launch arguments and the node set."""
    return LaunchDescription(
        [
            DeclareLaunchArgument("law", default_value=law_names()[0], choices=list(law_names())),
            DeclareLaunchArgument(
                "reading", default_value=DEFAULT_READING, choices=list(READINGS)
            ),
            DeclareLaunchArgument("preset", default_value="", description="config/ stem"),
            DeclareLaunchArgument("profile", default_value="epos4_ec45"),
            DeclareLaunchArgument(
                "control", default_value="internal", choices=["internal", "external"]
            ),
            DeclareLaunchArgument("emulated", default_value="false"),
            DeclareLaunchArgument("port", default_value="54701"),
            DeclareLaunchArgument("record", default_value="false"),
            DeclareLaunchArgument("output", default_value="runs/"),
            OpaqueFunction(function=_nodes),
        ]
    )
