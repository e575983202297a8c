"""``bringup.launch.py hardware:=sim``: sim_node and controller_node (+ recorder, + live view).

    ros2 launch arm2dof sim.launch.py law:=hnismc reading:=b mode:=lockstep record:=true

Every other argument is bringup.launch.py's (``--show-args`` lists them); the launch ends
when the sim exits.
"""

from __future__ import annotations

from pathlib import Path

from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

from launch import LaunchDescription

BRINGUP = str(Path(__file__).with_name("bringup.launch.py"))


def generate_launch_description() -> LaunchDescription:
    """bringup.launch.py with ``hardware`` fixed to ``sim``."""
    source = PythonLaunchDescriptionSource(BRINGUP)
    return LaunchDescription(
        [IncludeLaunchDescription(source, launch_arguments={"hardware": "sim"}.items())]
    )
