"""trajectory_input.py: taking a trajectory while another thread steps the core.

The host here steps its real controller core from inside the check (its ``core_config``
is read at the check's start), as the drive node's cycle thread steps on while a
trajectory is checked; the node is a stand-in for its subscription and logger only. The
nodes themselves run over DDS in test/ros/test_trajectory.py and test_drive_trajectory.py.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, nullcontext
from typing import Any

import pytest

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from arm2dof_control import ros_interface as ifc
from arm2dof_control.core.controller import Controller, ControllerConfig
from arm2dof_control.core.reference import Hold
from arm2dof_control.core.trajectory import Trajectory, TrajectoryConfig
from arm2dof_control.ros.trajectory_input import ATTEMPTS, TrajectoryInput

DT = 0.001


class Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, text: str) -> None:
        self.lines.append(text)

    def error(self, text: str) -> None:
        self.lines.append(text)


class Node:
    """What TrajectoryInput uses of an rclpy node: a subscription and a logger."""

    def __init__(self) -> None:
        self.log = Log()

    def create_subscription(self, *args: Any) -> None:
        return None

    def get_logger(self) -> Log:
        return self.log


class Host:
    """A controller core stepped at rest at q; each check runs ``cycles[i]`` steps first."""

    def __init__(self, cycles: list[int]) -> None:
        self.core = Controller(ControllerConfig(reference=Hold((0.0, 0.0))))
        self.cycles = cycles
        self.checks = 0
        self.refusal: str | None = None
        self.q = (0.01, -0.02)
        self.t = 0.0
        self.step(10)

    def step(self, n: int) -> None:
        for _ in range(n):
            self.core.step(self.t, self.q, (0.0, 0.0))
            self.t = round(self.t + DT, 9)

    def trajectory_refusal(self) -> str | None:
        return self.refusal

    def controller_core(self) -> Controller:
        return self.core

    def measured_position(self) -> tuple[float, float]:
        return self.q

    def stamp_origin_ns(self) -> int | None:
        return 0

    def core_config(self) -> ControllerConfig:
        self.step(self.cycles[min(self.checks, len(self.cycles) - 1)])
        self.checks += 1
        return self.core.config

    def stepping(self) -> AbstractContextManager[object]:
        return nullcontext()


def make(cycles: list[int]) -> tuple[Host, TrajectoryInput, Log]:
    host, node = Host(cycles), Node()
    inp = TrajectoryInput(
        node,  # type: ignore[arg-type]
        host,
        ifc.DRIVE_JOINT_TRAJECTORY,
        ifc.DEFAULT_JOINTS,
        TrajectoryConfig(),
        DT,
    )
    return host, inp, node.log


def message(t: float, q: tuple[float, float]) -> JointTrajectory:
    ns = round(t * 1e9)
    point = JointTrajectoryPoint(
        positions=list(q), time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9)
    )
    return JointTrajectory(joint_names=list(ifc.DEFAULT_JOINTS), points=[point])


def test_a_host_that_does_not_step_meanwhile_takes_it_now() -> None:
    host, inp, log = make([0])
    t_last = host.core.t_last
    inp.on_message(message(1.0, (0.2, 0.1)))
    tr = host.core.reference
    assert isinstance(tr, Trajectory) and tr.t0 == t_last and host.checks == 1
    assert inp.monitor.state == "running" and log.lines[-1].startswith("trajectory accepted")


def test_a_cycle_that_overtakes_the_start_is_answered_by_a_later_start_without_a_jump() -> None:
    host, inp, log = make([30])  # 30 cycles (30 ms of law time) per check
    old = host.core.reference
    inp.on_message(message(1.0, (0.2, 0.1)))
    tr = host.core.reference
    assert isinstance(tr, Trajectory) and host.checks == 2, log.lines
    assert log.lines[-1].endswith("(try 2: the cycle ran on during the check)"), log.lines
    # The second try started after the first's t_last + 30 ms, ahead by 2 x 30 ms + DT: the
    # second check's 30 cycles did not reach it.
    t_last = host.core.t_last
    assert t_last is not None and t_last <= tr.t0
    assert tr.t0 == pytest.approx(t_last + 0.061 - 0.030, abs=1e-9)
    # Until its start the old reference; from it the spline from that reference's state.
    assert tr.sample(t_last) == old.sample(t_last) and tr.start == old.sample(tr.t0)
    host.step(100)
    assert host.core.last is not None and host.core.last.ref == tr.sample(host.core.last.t)


def test_a_cycle_that_always_overtakes_it_gets_it_refused_and_nothing_changes() -> None:
    host, inp, log = make([30, 200, 1000, 3000])
    old = host.core.reference
    inp.on_message(message(1.0, (0.2, 0.1)))
    assert host.checks == ATTEMPTS and host.core.reference is old
    assert log.lines[-1] == (
        f"trajectory refused: the control cycle passed its start while it was checked "
        f"({ATTEMPTS} tries)"
    )
    assert inp.monitor.refused == 1 and inp.monitor.state == "idle"


def test_a_host_refusal_and_an_abort() -> None:
    host, inp, log = make([0])
    host.refusal = "control: external: not here"
    inp.on_message(message(1.0, (0.2, 0.1)))
    assert log.lines[-1] == "trajectory refused: control: external: not here"
    assert host.checks == 0 and isinstance(host.core.reference, Hold)
    host.refusal = None
    inp.on_message(message(1.0, (0.2, 0.1)))
    assert inp.monitor.state == "running"
    inp.on_message(JointTrajectory(joint_names=list(ifc.DEFAULT_JOINTS)))
    assert host.core.reference == Hold(host.q) and inp.monitor.state == "aborted"
    assert log.lines[-1] == (
        f"trajectory aborted (no points): holding the measured position {list(host.q)} at rest"
    )
