"""Whether ROS 2 imports here; the ROS console scripts check it before loading a node.

``pip install .`` installs no ROS (a ROS 2 install provides it, a plain venv gets it from
``pip install '.[ros]'``), so every command that needs ROS calls :func:`require_ros` first:
without ROS it prints one line naming both fixes and exits 2, instead of a traceback from
the node module's ``import rclpy`` (or from a child process of ``arm2dof demo``).
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable

#: Every ROS module the nodes, the recorder and ``arm2dof param`` import.
ROS_MODULES = (
    "rclpy",
    "rcl_interfaces.msg",
    "rosgraph_msgs.msg",
    "sensor_msgs.msg",
    "std_msgs.msg",
    "diagnostic_msgs.msg",
    "std_srvs.srv",
)
#: Exit code of a command that needs ROS where ROS does not import.
EXIT_NO_ROS = 2


def ros_import_error() -> str | None:
    """None if every module of :data:`ROS_MODULES` imports, else the first failure (one line)."""
    for name in ROS_MODULES:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            return f"import {name}: {first}"
    return None


def no_ros_message(prog: str, why: str, hint: str = "") -> str:
    """The one line :func:`require_ros` prints; ``hint`` names an alternative without ROS."""
    alt = f"; {hint}" if hint else ""
    return (
        f"{prog}: needs ROS 2 Jazzy, which does not import here ({why}); fix: in a venv, "
        f"pip install -c constraints.txt '.[ros]' from the arm2dof source; on a ROS 2 "
        f"install, source /opt/ros/jazzy/setup.bash{alt}"
    )


def require_ros(prog: str, hint: str = "") -> None:
    """Return if ROS 2 imports; else print one line to stderr and exit with code 2."""
    why = ros_import_error()
    if why is None:
        return
    print(no_ros_message(prog, why, hint), file=sys.stderr)
    raise SystemExit(EXIT_NO_ROS)


def _run_node(prog: str, module: str) -> int:
    require_ros(prog)
    main: Callable[[], int] = importlib.import_module(module).main
    return int(main() or 0)


def controller_node() -> int:
    """Console script ``controller_node``: :func:`arm2dof_control.controller_node.main`."""
    return _run_node("controller_node", "arm2dof_control.controller_node")


def sim_node() -> int:
    """Console script ``sim_node``: :func:`arm2dof_sim.sim_node.main`."""
    return _run_node("sim_node", "arm2dof_sim.sim_node")


def recorder_node() -> int:
    """Console script ``recorder_node``: :func:`arm2dof_control.recorder_node.main`."""
    return _run_node("recorder_node", "arm2dof_control.recorder_node")
