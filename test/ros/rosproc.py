"""ROS test helpers: ``Probe`` (an in-process rclpy node) and ``Nodes`` (node processes).

``Nodes`` is an ``arm2dof_control.processes.ProcessGroup``: every node it starts logs to a
file and is ended by PID (SIGINT, then SIGKILL after a bounded wait).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

from arm2dof_control.processes import Process, ProcessGroup, module_argv


class Probe:
    """An rclpy node in its own context: subscribe, publish, call services, spin bounded."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(
            context=self.context,
            domain_id=domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node(f"probe_{os.getpid()}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.subscriptions: dict[str, Any] = {}

    def collect(self, msg_type: Any, topic: str, depth: int = 1000) -> list[Any]:
        """Subscribe (reliable) and return the list that fills with received messages."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        box: list[Any] = []
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.subscriptions[topic] = self.node.create_subscription(msg_type, topic, box.append, qos)
        return box

    def wait_matched(self, topics: list[str], timeout: float = 15.0) -> bool:
        """Spin until each collected topic's subscription has matched a publisher."""
        subs = [self.subscriptions[t] for t in topics]
        return self.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in subs), timeout)

    def publisher(self, msg_type: Any, topic: str, depth: int = 100) -> Any:
        """A reliable publisher."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        return self.node.create_publisher(msg_type, topic, qos)

    def spin_until(self, pred: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``pred()`` or ``timeout`` s; returns ``pred()``."""
        deadline = time.monotonic() + timeout
        while not pred():
            left = deadline - time.monotonic()
            if left <= 0.0:
                return pred()
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return True

    def spin_for(self, seconds: float) -> None:
        """Spin for ``seconds``."""
        self.spin_until(lambda: False, seconds)

    def _call(self, srv_type: Any, name: str, request: Any, timeout: float) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                raise TimeoutError(f"service {name} not available within {timeout} s")
            future = client.call_async(request)
            if not self.spin_until(future.done, timeout):
                raise TimeoutError(f"service {name} did not answer within {timeout} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(
        self, node: str, values: dict[str, Any], timeout: float = 5.0, atomic: bool = False
    ) -> Any:
        """Call ``node``'s set_parameters (what ``ros2 param set`` does) -> list of results;
        with ``atomic``, set_parameters_atomically -> one result."""
        from rcl_interfaces.srv import SetParameters, SetParametersAtomically
        from rclpy.parameter import Parameter

        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        if atomic:
            req = SetParametersAtomically.Request(parameters=msgs)
            srv = f"{node}/set_parameters_atomically"
            return self._call(SetParametersAtomically, srv, req, timeout).result
        req = SetParameters.Request(parameters=msgs)
        return self._call(SetParameters, f"{node}/set_parameters", req, timeout).results

    def get_parameters(self, node: str, names: list[str], timeout: float = 5.0) -> list[Any]:
        """Values of ``names`` on ``node`` (plain Python values)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        req = GetParameters.Request(names=names)
        res = self._call(GetParameters, f"{node}/get_parameters", req, timeout)
        return [parameter_value_to_python(v) for v in res.values]

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


class Nodes(ProcessGroup):
    """A process group that starts nodes as ``python -m module --ros-args ...``."""

    def node(self, module: str, *ros_args: str, name: str | None = None) -> Process:
        """Start ``module`` with ``--ros-args ros_args`` (if any), named ``name`` or its tail."""
        args = ["--ros-args", *ros_args] if ros_args else []
        return self.start(name or module.rsplit(".", 1)[-1], module_argv(module, *args))

    def controller(self, *ros_args: str) -> Process:
        """Start the controller node."""
        return self.node("arm2dof_control.controller_node", *ros_args, name="controller")

    def sim(self, *ros_args: str) -> Process:
        """Start the sim node."""
        return self.node("arm2dof_sim.sim_node", *ros_args, name="sim")
