"""The ROS interface of arm2dof, declared once: node names, topics and their types, joints.

Every name the nodes, the offline recording, the analysis, the launch file, the benchmarks
and the tests use comes from here; docs/ros_interface.md documents the same values and
``test/arm2dof_control/test_ros_interface.py`` compares the two. Pure (no rclpy).

A :class:`Topic` holds its name relative to the namespace (so ``__ns`` moves it; ``/clock``
and ``/diagnostics`` are absolute), its type and, for a topic in a node's private namespace,
that node: the node publishes it as :attr:`Topic.private` (``~/state``), everyone else
uses :attr:`Topic.name` (``arm2dof_controller/state``), and :attr:`Topic.path` is the name
in the root namespace (``/arm2dof_controller/state``), as bags and ``ros2 topic`` show it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

CONTROLLER_NODE = "arm2dof_controller"
SIM_NODE = "arm2dof_sim"
RECORDER_NODE = "arm2dof_recorder"
LIVE_NODE = "arm2dof_live"
DRIVE_NODE = "arm2dof_drive"

#: Joint names of the rig, in the order of every array (parameter ``joints`` defaults).
DEFAULT_JOINTS: tuple[str, str] = ("shoulder", "elbow")
#: The arm's base frame: ``header.frame_id`` of ``/joint_states`` by default (parameter
#: ``frame_id``; joint_state_broadcaster's default too).
BASE_FRAME = "base_link"

# Message types, as rosbag2 and the graph name them.
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY_TYPE = "std_msgs/msg/Float64MultiArray"
DIAGNOSTIC_ARRAY_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
DIAGNOSTIC_STATUS_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
TRIGGER_TYPE = "std_srvs/srv/Trigger"
STRING_TYPE = "std_msgs/msg/String"
JOINT_TRAJECTORY_TYPE = "trajectory_msgs/msg/JointTrajectory"


@dataclass(frozen=True, slots=True)
class Topic:
    """One topic: ``name`` relative to the namespace, ``type_name`` (``pkg/msg/Type``) and
    ``owner``, the node whose private namespace holds it ("" for a public topic)."""

    name: str
    type_name: str
    owner: str = ""

    @property
    def path(self) -> str:
        """The name in the root namespace, e.g. ``/arm2dof_controller/state``."""
        return self.name if self.name.startswith("/") else f"/{self.name}"

    @property
    def private(self) -> str:
        """How the owner names it: ``~/<leaf>`` (``name`` itself for a public topic)."""
        if not self.owner:
            return self.name
        return "~/" + self.name.removeprefix(f"{self.owner}/")


def _private(owner: str, leaf: str, type_name: str) -> Topic:
    return Topic(f"{owner}/{leaf}", type_name, owner)


JOINT_STATES = Topic("joint_states", JOINT_STATE_TYPE)
EFFORT_COMMANDS = Topic("effort_controller/commands", FLOAT64_MULTI_ARRAY_TYPE)
COMMAND = _private(CONTROLLER_NODE, "command", JOINT_STATE_TYPE)
CURRENT_COMMANDS = _private(CONTROLLER_NODE, "current_commands", FLOAT64_MULTI_ARRAY_TYPE)
REFERENCE = _private(CONTROLLER_NODE, "reference", JOINT_STATE_TYPE)
STATE = _private(CONTROLLER_NODE, "state", FLOAT64_MULTI_ARRAY_TYPE)
DIAGNOSTICS = Topic("/diagnostics", DIAGNOSTIC_ARRAY_TYPE)
TRUE_JOINT_STATES = _private(SIM_NODE, "true_joint_states", JOINT_STATE_TYPE)
DRIVE_STATE = _private(SIM_NODE, "drive_state", FLOAT64_MULTI_ARRAY_TYPE)
CLOCK = Topic("/clock", CLOCK_TYPE)
#: The drive node's own outputs in ``control: internal`` (the controller_node topics' twins).
DRIVE_COMMAND = _private(DRIVE_NODE, "command", JOINT_STATE_TYPE)
DRIVE_REFERENCE = _private(DRIVE_NODE, "reference", JOINT_STATE_TYPE)
DRIVE_CONTROL_STATE = _private(DRIVE_NODE, "state", FLOAT64_MULTI_ARRAY_TYPE)
#: The recorder's latched readiness status (arm2dof_control.ros.start_barrier).
RECORDER_STATUS = _private(RECORDER_NODE, "status", DIAGNOSTIC_STATUS_TYPE)
#: With ``use_sim_time``: the sim time (log time) of the latest ``joint_states`` sample the
#: recorder has written; the lockstep sim does not run further ahead of it than a bound.
RECORDER_PROGRESS = _private(RECORDER_NODE, "progress", CLOCK_TYPE)
#: The URDF of the arm (arm2dof_control.core.urdf), latched, as robot_state_publisher's topic.
ROBOT_DESCRIPTION = Topic("robot_description", STRING_TYPE)
#: The controller's input of joint trajectories (subscribed; joint_trajectory_controller's name).
JOINT_TRAJECTORY = _private(CONTROLLER_NODE, "joint_trajectory", JOINT_TRAJECTORY_TYPE)
#: The drive node's twin of it (subscribed; taken with ``control: internal`` only).
DRIVE_JOINT_TRAJECTORY = _private(DRIVE_NODE, "joint_trajectory", JOINT_TRAJECTORY_TYPE)
#: Each node that takes joint trajectories, by name, and its input.
TRAJECTORY_INPUTS: dict[str, Topic] = {
    CONTROLLER_NODE: JOINT_TRAJECTORY,
    DRIVE_NODE: DRIVE_JOINT_TRAJECTORY,
}
#: An action, not a topic (same naming rules): control_msgs' FollowJointTrajectory on the
#: same reference, served only where control_msgs is importable (joint_trajectory_controller's
#: name).
FOLLOW_JOINT_TRAJECTORY = _private(
    CONTROLLER_NODE, "follow_joint_trajectory", "control_msgs/action/FollowJointTrajectory"
)
#: A service, not a topic (same naming rules): unlatch the controller's output fault.
CLEAR_FAULT = _private(CONTROLLER_NODE, "clear_fault", TRIGGER_TYPE)
#: Services of the drive node: acknowledge the drives' faults (CiA 402 fault reset) ...
RECOVER = _private(DRIVE_NODE, "recover", TRIGGER_TYPE)
#: ... and end an active run at once: target 0 and quick stop, the node stays active.
HALT = _private(DRIVE_NODE, "halt", TRIGGER_TYPE)

#: Every topic the nodes publish, in the order of docs/ros_interface.md's table.
ALL_TOPICS: tuple[Topic, ...] = (
    JOINT_STATES,
    EFFORT_COMMANDS,
    COMMAND,
    CURRENT_COMMANDS,
    REFERENCE,
    STATE,
    DIAGNOSTICS,
    TRUE_JOINT_STATES,
    DRIVE_STATE,
    CLOCK,
    DRIVE_COMMAND,
    DRIVE_REFERENCE,
    DRIVE_CONTROL_STATE,
    RECORDER_STATUS,
    RECORDER_PROGRESS,
    ROBOT_DESCRIPTION,
)

#: What the recorder records by default: every topic but ``~/drive_state``, and the
#: controller's trajectory input (the analysis reports the error per trajectory segment).
RECORDED_TOPICS: tuple[Topic, ...] = (
    JOINT_STATES,
    EFFORT_COMMANDS,
    COMMAND,
    CURRENT_COMMANDS,
    REFERENCE,
    STATE,
    DIAGNOSTICS,
    CLOCK,
    TRUE_JOINT_STATES,
    JOINT_TRAJECTORY,
)

#: Labels of ``~/drive_state`` (Float64MultiArray), in order.
DRIVE_LABELS: tuple[str, ...] = (
    "setpoint1",
    "setpoint2",
    "current1",
    "current2",
    "watchdog_tripped",
    "t",
    "last_command_t",
)
#: Labels of the controller step's columns of ``~/state``, in order: what
#: :meth:`arm2dof_control.core.controller.ControlStep.state_vector` fills (docs/ros_interface.md
#: explains each).
STEP_STATE_LABELS: tuple[str, ...] = (
    "e1",
    "e2",
    "ed1",
    "ed2",
    "sigma1",
    "sigma2",
    "u_eq1",
    "u_eq2",
    "u_r1",
    "u_r2",
    "u_h1",
    "u_h2",
    "U1",
    "U2",
    "tau_raw1",
    "tau_raw2",
    "tau1",
    "tau2",
    "bumpless1",
    "bumpless2",
    "qdd_d1",
    "qdd_d2",
    "law_id",
    "switch_count",
    "t",
)
#: Labels of the trajectory columns of ``~/state``, after the step's: what
#: :meth:`arm2dof_control.core.trajectory.TrajectoryMonitor.columns` fills (the monitor's
#: state as its code in :data:`arm2dof_control.core.trajectory.STATE_CODES`, its count of
#: steps outside the path tolerance).
TRAJECTORY_STATE_LABELS: tuple[str, ...] = ("trajectory", "path_violations")
#: Labels of ``~/state`` (Float64MultiArray), in order: the step's, then the trajectory's (a
#: bag recorded before the trajectory columns has only the step's).
STATE_LABELS: tuple[str, ...] = STEP_STATE_LABELS + TRAJECTORY_STATE_LABELS


def layout_label(labels: Sequence[str]) -> str:
    """The ``layout.dim[0].label`` of a labelled array: the labels joined by commas."""
    return ",".join(labels)
