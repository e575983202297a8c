"""Publishing a controller step: ``command``, ``reference`` and ``state`` of a node.

Used by the drive node in ``control: internal`` (its ``~/command``, ``~/reference``,
``~/state``, the same messages controller_node publishes on its own). One preallocated
message per topic, its arrays overwritten in place before each publish (rclpy serialises
synchronously in ``publish()``, so reuse cannot alter a sent message).
"""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core.controller import ControlStep
from arm2dof_control.ros.messages import labelled_array
from arm2dof_control.ros.qos import PUB_QOS


class StepPublisher:
    """Publishes a :class:`ControlStep` on ``command`` (effort = tau), ``reference``
    (q_d, q_d') and ``state`` (``~/state`` layout: the step's columns, then the
    trajectory's) topics of ``node``."""

    def __init__(
        self,
        node: Node,
        joints: Sequence[str],
        command: ifc.Topic,
        reference: ifc.Topic,
        state: ifc.Topic,
    ) -> None:
        pub = node.create_publisher
        self.pub_command = pub(JointState, command.private, PUB_QOS)
        self.pub_reference = pub(JointState, reference.private, PUB_QOS)
        self.pub_state = pub(Float64MultiArray, state.private, PUB_QOS)
        names = list(joints)
        self._cmd = JointState(name=names, effort=[0.0, 0.0])
        self._ref = JointState(name=list(names), position=[0.0, 0.0], velocity=[0.0, 0.0])
        self._state = labelled_array(ifc.STATE_LABELS)

    def publish(self, stamp_ns: int, step: ControlStep, trajectory: Sequence[float]) -> None:
        """Publish ``step`` stamped ``stamp_ns`` (the sample it answers); ``trajectory``: the
        trajectory columns of its ``~/state`` row (``TrajectoryInput.update``)."""
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        cmd, ref = self._cmd, self._ref
        a = cmd.effort
        a[0], a[1] = step.tau
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = sec, nsec
        self.pub_command.publish(cmd)
        a = ref.position
        a[0], a[1] = step.ref.q
        a = ref.velocity
        a[0], a[1] = step.ref.qd
        ref.header.stamp.sec, ref.header.stamp.nanosec = sec, nsec
        self.pub_reference.publish(ref)
        self._state.data = [*step.state_vector(), *trajectory]
        self.pub_state.publish(self._state)

    def publish_zero_command(self, stamp_ns: int) -> None:
        """Publish a zero torque on ``command`` stamped ``stamp_ns`` (what the drives got
        after a fault: the last command message is then the bus's)."""
        cmd = self._cmd
        a = cmd.effort
        a[0], a[1] = 0.0, 0.0
        cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.pub_command.publish(cmd)
