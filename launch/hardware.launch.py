"""``bringup.launch.py hardware:=real``, or ``hardware:=emulated`` with ``emulated:=true``.

    ros2 launch arm2dof hardware.launch.py law:=hnismc reading:=b
    ros2 launch arm2dof hardware.launch.py control:=external emulated:=true record:=true

Every other argument is bringup.launch.py's (``--show-args`` lists them). Nothing is armed:
``arm2dof lifecycle set /arm2dof_drive configure`` then ``activate`` enables the drives
(docs/hardware.md).
"""

from __future__ import annotations

from pathlib import Path

from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition, UnlessCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

from launch import LaunchDescription

BRINGUP = str(Path(__file__).with_name("bringup.launch.py"))


def generate_launch_description() -> LaunchDescription:
    """bringup.launch.py with ``hardware`` fixed to ``emulated`` or ``real`` by ``emulated``."""
    emulated = LaunchConfiguration("emulated")

    def include(hardware: str, condition: object) -> IncludeLaunchDescription:
        return IncludeLaunchDescription(
            PythonLaunchDescriptionSource(BRINGUP),
            launch_arguments={"hardware": hardware}.items(),
            condition=condition,
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "emulated",
                default_value="false",
                choices=["true", "false"],
                description="true: the emulated drives (hardware:=emulated), else the real arm",
            ),
            include("emulated", IfCondition(emulated)),
            include("real", UnlessCondition(emulated)),
        ]
    )
