"""``arm2dof goto`` and ``arm2dof trajectory``: publish one JointTrajectory to a node.

For users without other tools (rqt_joint_trajectory_controller, a planner's executor):
one ``trajectory_msgs/JointTrajectory`` (header stamp 0 = start now) on the
``~/joint_trajectory`` of the node ``--node`` names (``arm2dof_controller``, the default, or
``arm2dof_drive``, the drive node's internal control; :data:`ros_interface.TRAJECTORY_INPUTS`)
or on ``--topic``. The topic has no answer: the node logs ``trajectory accepted`` or one
``trajectory refused`` line and counts both on /diagnostics.

    arm2dof goto 0.3 -0.2 --time 2
    arm2dof goto 0.3 -0.2 --node arm2dof_drive
    arm2dof trajectory moves.yaml

A trajectory file (YAML)::

    joint_names: [shoulder, elbow]     # optional; default the rig's joints, any order
    points:
      - {time_from_start: 1.0, positions: [0.3, -0.2]}
      - {time_from_start: 2.5, positions: [0.0, 0.0], velocities: [0.0, 0.0]}

``velocities`` and ``accelerations`` are optional (for every point or none).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm2dof_control import ros_interface as ifc
from arm2dof_control.errors import Arm2dofError

#: Longest wait (s) for the node's subscription by default.
DEFAULT_TIMEOUT_S = 10.0
FIELDS = ("positions", "velocities", "accelerations")


class TrajectoryFileError(Arm2dofError, ValueError):
    """A trajectory file or command line is invalid (one line, naming the point)."""


@dataclass(frozen=True)
class Point:
    """One point: seconds from the start and per-joint arrays (empty: not given)."""

    time_from_start: float
    positions: tuple[float, ...]
    velocities: tuple[float, ...] = ()
    accelerations: tuple[float, ...] = ()


@dataclass(frozen=True)
class Request:
    """What a command line asks to publish: joint names, points, the topic and the wait for
    its subscriber (s)."""

    names: tuple[str, ...]
    points: tuple[Point, ...]
    topic: str
    timeout: float


def _numbers(where: str, x: object, n: int) -> tuple[float, ...]:
    if not isinstance(x, list | tuple) or len(x) != n:
        raise TrajectoryFileError(f"{where}: expected {n} numbers, got {x!r}")
    out = []
    for v in x:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise TrajectoryFileError(f"{where}: expected {n} finite numbers, got {x!r}")
        out.append(float(v))
    return tuple(out)


def parse(data: object) -> tuple[tuple[str, ...], tuple[Point, ...]]:
    """Joint names and points of a trajectory file's content (module docstring)."""
    if not isinstance(data, Mapping):
        raise TrajectoryFileError("a trajectory file is a mapping with 'points'")
    unknown = sorted(set(data) - {"joint_names", "points"})
    if unknown:
        raise TrajectoryFileError(f"unknown key(s) {', '.join(map(str, unknown))}")
    names = data.get("joint_names", list(ifc.DEFAULT_JOINTS))
    if not (isinstance(names, list) and all(isinstance(s, str) for s in names)):
        raise TrajectoryFileError(f"joint_names: expected a list of names, got {names!r}")
    raw = data.get("points")
    if not isinstance(raw, list) or not raw:
        raise TrajectoryFileError("points: expected a non-empty list")
    points = []
    for k, p in enumerate(raw):
        if not isinstance(p, Mapping):
            raise TrajectoryFileError(f"point {k}: expected a mapping, got {p!r}")
        bad = sorted(set(p) - {"time_from_start", *FIELDS})
        if bad:
            raise TrajectoryFileError(f"point {k}: unknown key(s) {', '.join(map(str, bad))}")
        t = p.get("time_from_start")
        if isinstance(t, bool) or not isinstance(t, int | float) or not (0 < t < math.inf):
            raise TrajectoryFileError(f"point {k}: time_from_start must be > 0 s, got {t!r}")
        if "positions" not in p:
            raise TrajectoryFileError(f"point {k}: positions missing")
        arrays = {
            f: _numbers(f"point {k}: {f}", p[f], len(names)) if f in p else () for f in FIELDS
        }
        points.append(Point(float(t), **arrays))
    return tuple(names), tuple(points)


def goto_points(q: Sequence[float], duration: float) -> tuple[Point, ...]:
    """The one point of ``arm2dof goto``: ``q`` at rest after ``duration`` s."""
    if not (0.0 < duration < math.inf):
        raise TrajectoryFileError(f"--time must be > 0 s, got {duration!r}")
    qq = _numbers("positions", list(q), 2)
    return (Point(duration, qq, (0.0, 0.0), (0.0, 0.0)),)


def message(names: Sequence[str], points: Sequence[Point]) -> Any:
    """The JointTrajectory (header stamp 0: start now)."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    for p in points:
        ns = round(p.time_from_start * 1e9)
        msg.points.append(
            JointTrajectoryPoint(
                positions=list(p.positions),
                velocities=list(p.velocities),
                accelerations=list(p.accelerations),
                time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
            )
        )
    return msg


def publish(msg: Any, topic: str, timeout: float) -> int:
    """Publish ``msg`` once on ``topic`` when a subscriber is matched (at most ``timeout``
    s), and wait until it has it; 0, or 1 if no subscriber came."""
    import rclpy
    from rclpy.duration import Duration as RclDuration
    from trajectory_msgs.msg import JointTrajectory

    from arm2dof_control.ros import ensure_ament_prefix

    ensure_ament_prefix()
    rclpy.init()
    node = rclpy.create_node("arm2dof_trajectory_cli", start_parameter_services=False)
    try:
        pub = node.create_publisher(JointTrajectory, topic, 10)
        deadline = time.monotonic() + timeout
        while pub.get_subscription_count() == 0:
            if time.monotonic() >= deadline:
                print(f"arm2dof: no subscriber on {topic} within {timeout:g} s", file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        pub.publish(msg)
        pub.wait_for_all_acked(RclDuration(seconds=max(deadline - time.monotonic(), 1.0)))
        print(
            f"published {len(msg.points)} point(s) on {topic}; the node logs whether it "
            "accepted them"
        )
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _common(p: argparse.ArgumentParser) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--node",
        choices=tuple(ifc.TRAJECTORY_INPUTS),
        default=ifc.CONTROLLER_NODE,
        help="publish on this node's ~/joint_trajectory (default %(default)s; "
        f"{ifc.DRIVE_NODE}: the drive node's internal control)",
    )
    where.add_argument("--topic", help="publish on this topic instead")
    p.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, help="s (default 10)")


def _topic(args: argparse.Namespace) -> str:
    """``--topic``, else the ``~/joint_trajectory`` of ``--node``."""
    return str(args.topic or ifc.TRAJECTORY_INPUTS[args.node].path)


def goto_request(argv: Sequence[str] | None = None) -> Request:
    """What ``arm2dof goto Q1 Q2 [--time T] [--node N | --topic T]`` publishes (a bad
    command line exits 2 with argparse's message)."""
    p = argparse.ArgumentParser(
        prog="arm2dof goto",
        description="Move to (Q1, Q2) rad in T s, arriving at rest (one JointTrajectory point).",
    )
    p.add_argument("q1", type=float, metavar="Q1", help="shoulder angle, rad")
    p.add_argument("q2", type=float, metavar="Q2", help="elbow angle, rad")
    p.add_argument("--time", type=float, default=2.0, help="s (default 2)")
    _common(p)
    args = p.parse_args(argv)
    try:
        points = goto_points((args.q1, args.q2), args.time)
    except TrajectoryFileError as exc:
        p.error(str(exc))
    return Request(tuple(ifc.DEFAULT_JOINTS), points, _topic(args), args.timeout)


def goto_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof goto Q1 Q2 [--time T]``."""
    req = goto_request(argv)
    return publish(message(req.names, req.points), req.topic, req.timeout)


def trajectory_request(argv: Sequence[str] | None = None) -> Request:
    """What ``arm2dof trajectory FILE.yaml [--node N | --topic T]`` publishes;
    TrajectoryFileError naming the file and the fault (a bad command line exits 2 with
    argparse's message)."""
    import yaml

    p = argparse.ArgumentParser(
        prog="arm2dof trajectory",
        description="Publish the trajectory of a YAML file (see the module docstring).",
        epilog=__doc__.split("\n\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", type=Path)
    _common(p)
    args = p.parse_args(argv)
    try:
        names, points = parse(yaml.safe_load(args.file.read_text()))
    except (OSError, yaml.YAMLError, TrajectoryFileError) as exc:
        raise TrajectoryFileError(f"{args.file}: {str(exc).splitlines()[0]}") from exc
    return Request(names, points, _topic(args), args.timeout)


def trajectory_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof trajectory FILE.yaml``."""
    try:
        req = trajectory_request(argv)
    except TrajectoryFileError as exc:
        print(f"arm2dof trajectory: {exc}", file=sys.stderr)
        return 2
    return publish(message(req.names, req.points), req.topic, req.timeout)
