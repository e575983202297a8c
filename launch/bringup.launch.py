"""The one bringup: the simulated arm, the emulated drives or the real arm, with the law in
the drive node or in controller_node, and a recorder and the live view if asked for.

    ros2 launch arm2dof bringup.launch.py hardware:=sim law:=hnismc reading:=b mode:=lockstep
    ros2 launch arm2dof bringup.launch.py hardware:=emulated control:=external record:=true
    ros2 launch arm2dof bringup.launch.py hardware:=real law:=nismc live:=true
    ros2 launch arm2dof bringup.launch.py --show-args

Which processes and parameters each case starts, and which combinations are refused (one
line, e.g. ``control:=internal`` with ``hardware:=sim``), is declared once in
``arm2dof_control/apps/launch_common.py`` (``bringup_processes``); docs/ros_interface.md
("Bringup") lists the cases. With drives nothing is armed: the drive node starts
unconfigured and so does an external controller_node (``autostart: false``);
``arm2dof lifecycle set /arm2dof_drive configure`` then ``activate`` enables the drives
(docs/hardware.md).
"""

from __future__ import annotations

from launch.actions import OpaqueFunction

from arm2dof_control.apps.launch_common import bringup_actions, bringup_arguments
from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    """The launch arguments and the process set of the case they name."""
    return LaunchDescription([*bringup_arguments(), OpaqueFunction(function=bringup_actions)])
