"""`arm2dof goto` / `arm2dof trajectory`: what a file or a command line becomes."""

from __future__ import annotations

import math

import pytest

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.trajectory import Point, TrajectoryFileError, goto_points, parse


def test_a_file_gives_names_and_points_with_optional_arrays() -> None:
    names, points = parse(
        {
            "joint_names": ["elbow", "shoulder"],
            "points": [
                {"time_from_start": 1, "positions": [0.3, -0.2]},
                {"time_from_start": 2.5, "positions": [0, 0], "velocities": [0.0, 0.0]},
            ],
        }
    )
    assert names == ("elbow", "shoulder")
    assert points == (Point(1.0, (0.3, -0.2)), Point(2.5, (0.0, 0.0), (0.0, 0.0)))
    assert parse({"points": [{"time_from_start": 1, "positions": [1, 2]}]})[0] == tuple(
        ifc.DEFAULT_JOINTS
    )


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ([], "mapping with 'points'"),
        ({"points": []}, "non-empty list"),
        ({"points": [{"positions": [0, 0]}]}, "point 0: time_from_start"),
        ({"points": [{"time_from_start": -1, "positions": [0, 0]}]}, "> 0 s"),
        ({"points": [{"time_from_start": 1}]}, "point 0: positions missing"),
        ({"points": [{"time_from_start": 1, "positions": [0]}]}, "expected 2 numbers"),
        ({"points": [{"time_from_start": 1, "positions": [0, math.nan]}]}, "finite"),
        ({"points": [{"time_from_start": 1, "positions": [0, 0], "jerk": 1}]}, "jerk"),
        ({"points": [], "speed": 2}, "unknown key"),
    ],
)
def test_a_bad_file_is_refused_naming_the_point(data: object, words: str) -> None:
    with pytest.raises(TrajectoryFileError, match=words):
        parse(data)


def test_goto_arrives_at_rest_and_needs_a_positive_time() -> None:
    assert goto_points((0.3, -0.2), 2.0) == (Point(2.0, (0.3, -0.2), (0.0, 0.0), (0.0, 0.0)),)
    with pytest.raises(TrajectoryFileError, match="--time"):
        goto_points((0.3, -0.2), 0.0)


def test_node_or_topic_choose_where_goto_and_trajectory_publish(tmp_path: object) -> None:
    from pathlib import Path

    from arm2dof_control.apps.trajectory import goto_request, trajectory_request

    req = goto_request(["0.3", "-0.2", "--time", "1.5"])
    assert req.topic == "/arm2dof_controller/joint_trajectory" == ifc.JOINT_TRAJECTORY.path
    assert req.points == goto_points((0.3, -0.2), 1.5) and req.names == ifc.DEFAULT_JOINTS
    req = goto_request(["0.3", "-0.2", "--node", ifc.DRIVE_NODE])
    assert req.topic == "/arm2dof_drive/joint_trajectory" == ifc.DRIVE_JOINT_TRAJECTORY.path
    assert goto_request(["0", "0", "--topic", "/ns/x"]).topic == "/ns/x"
    path = Path(str(tmp_path)) / "t.yaml"
    path.write_text("points: [{time_from_start: 1, positions: [0.1, 0.2]}]\n")
    req = trajectory_request([str(path), "--node", ifc.DRIVE_NODE, "--timeout", "3"])
    assert (req.topic, req.timeout) == (ifc.DRIVE_JOINT_TRAJECTORY.path, 3.0)
    assert req.points == (Point(1.0, (0.1, 0.2)),)
    path.write_text("points: []\n")
    with pytest.raises(TrajectoryFileError, match=r"t\.yaml: points: expected a non-empty"):
        trajectory_request([str(path)])


@pytest.mark.parametrize(
    "argv",
    [
        ["0", "0", "--node", ifc.DRIVE_NODE, "--topic", "/x"],  # one or the other
        ["0", "0", "--node", "arm2dof_sim"],  # takes no trajectories
    ],
)
def test_a_bad_target_exits_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    from arm2dof_control.apps.trajectory import goto_request

    with pytest.raises(SystemExit) as exc:
        goto_request(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "not allowed with" in err or "invalid choice" in err, err
