"""Start ROS node processes for tests and end them by PID (SIGINT, then SIGKILL).

Generic: any console script or ``python -m`` module, with an environment and arguments.
Every wait is bounded; stdout/stderr go to files so a failing test can show them.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any


class RosProcess:
    """One child process (a node), with its output captured to ``log_dir/<name>.log``."""

    def __init__(
        self,
        argv: Sequence[str],
        env: Mapping[str, str],
        log_dir: Path,
        name: str,
        cwd: Path | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self.log_path = Path(log_dir) / f"{name}.log"
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = self.log_path.open("wb")
        self.proc = subprocess.Popen(
            self.argv,
            env=dict(env),
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
        )
        self.pid = self.proc.pid

    def poll(self) -> int | None:
        """Exit code, or None while running."""
        return self.proc.poll()

    def wait(self, timeout: float) -> int:
        """Wait (bounded) for the exit; raises ``subprocess.TimeoutExpired``."""
        return self.proc.wait(timeout=timeout)

    def output(self) -> str:
        """Everything the process wrote so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def send(self, sig: int) -> None:
        """Send ``sig`` to this process (by its PID) if it still runs."""
        if self.proc.poll() is None:
            os.kill(self.pid, sig)

    def kill(self) -> None:
        """SIGKILL now (by PID) and reap."""
        self.send(signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=5.0)

    def stop(self, timeout: float = 5.0, sig: int = signal.SIGINT) -> int | None:
        """``sig`` (default SIGINT), wait up to ``timeout`` s, then SIGKILL. Returns exit code."""
        if self.proc.poll() is None:
            self.send(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        self._log.close()
        return self.proc.returncode


def module_argv(module: str, *args: str) -> list[str]:
    """``python -m module args...`` with this interpreter."""
    return [sys.executable, "-m", module, *args]


def script_argv(script: str, *args: str) -> list[str]:
    """A console script from this interpreter's bin/ (where pip puts them)."""
    return [str(Path(sys.executable).parent / script), *args]


def wait_until(pred: Callable[[], bool], timeout: float, step: float = 0.02) -> bool:
    """Poll ``pred`` until true or ``timeout`` s passed; returns the last value."""
    deadline = time.monotonic() + timeout
    while True:
        if pred():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(step)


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


class Nodes:
    """Starts node processes (``python -m module --ros-args ...``); stops all at teardown."""

    def __init__(self, env: dict[str, str], log_dir: Path, cwd: Path) -> None:
        self.env = env
        self.cwd = cwd
        self.log_dir = log_dir
        self.procs: list[RosProcess] = []

    def start(self, module: str, *ros_args: str, name: str | None = None) -> RosProcess:
        """Start ``module`` with ``--ros-args ros_args`` (if any)."""
        args = ["--ros-args", *ros_args] if ros_args else []
        label = name or f"{module.rsplit('.', 1)[-1]}_{len(self.procs)}"
        proc = RosProcess(module_argv(module, *args), self.env, self.log_dir, label, cwd=self.cwd)
        self.procs.append(proc)
        return proc

    def controller(self, *ros_args: str) -> RosProcess:
        """Start the controller node."""
        return self.start("arm2dof_control.controller_node", *ros_args, name="controller")

    def sim(self, *ros_args: str) -> RosProcess:
        """Start the sim node."""
        return self.start("arm2dof_sim.sim_node", *ros_args, name="sim")

    def stop_all(self) -> None:
        """SIGINT every child, SIGKILL after 5 s."""
        for p in self.procs:
            p.stop(timeout=5.0)

    def logs(self) -> str:
        """All children's output, for failure reports."""
        return "\n".join(f"----- {p.name} (pid {p.pid}) -----\n{p.output()}" for p in self.procs)
