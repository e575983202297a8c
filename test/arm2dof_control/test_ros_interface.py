"""arm2dof_control.ros_interface against the documented contract in docs/ros_interface.md."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from arm2dof_control import ros_interface as ifc

DOC = (Path(__file__).resolve().parents[2] / "docs" / "ros_interface.md").read_text()


def _doc_topics() -> list[tuple[str, str]]:
    """(topic, pkg/msg/Type) of every row of the Topics table, in order."""
    rows = re.findall(r"^\| `(/[^`]+)` \| (\w+)/(\w+) \|", DOC, re.M)
    return [(name, f"{pkg}/msg/{typ}") for name, pkg, typ in rows]


def test_topics_and_types_are_the_documented_ones_in_order() -> None:
    assert [(t.path, t.type_name) for t in ifc.ALL_TOPICS] == _doc_topics()


def test_node_names_and_joints_are_the_documented_ones() -> None:
    nodes = re.findall(r"\(node\s+`(\w+)`", DOC)
    assert nodes == [ifc.CONTROLLER_NODE, ifc.SIM_NODE, ifc.RECORDER_NODE, ifc.LIVE_NODE]
    assert nodes == ["arm2dof_controller", "arm2dof_sim", "arm2dof_recorder", "arm2dof_live"]
    assert f"lifecycle node `{ifc.DRIVE_NODE}`" in DOC
    joints = re.search(r"joints `(\w+)`, `(\w+)` \(matched by name", DOC)
    assert joints is not None and joints.groups() == ifc.DEFAULT_JOINTS


def test_layouts_are_the_documented_ones() -> None:
    state = re.search(
        r"`~/state` layout \(`arm2dof_control\.ros_interface\.STATE_LABELS`\): `([^`]+)`", DOC
    )
    assert state is not None
    assert tuple(state.group(1).replace("\n", "").split(",")) == ifc.STATE_LABELS
    # The step's columns first (every index as before the trajectory's), then the trajectory's.
    assert ifc.STATE_LABELS == ifc.STEP_STATE_LABELS + ifc.TRAJECTORY_STATE_LABELS
    assert ifc.STEP_STATE_LABELS[-1] == "t" and len(ifc.STEP_STATE_LABELS) == 25
    drive = re.search(r"^\| `/arm2dof_sim/drive_state` \|[^|]*\|[^|]*\| `([^`]+)`", DOC, re.M)
    assert drive is not None and tuple(drive.group(1).split(",")) == ifc.DRIVE_LABELS
    assert ifc.layout_label(ifc.DRIVE_LABELS) == drive.group(1)


def test_trajectory_state_codes_are_the_documented_table() -> None:
    from arm2dof_control.core.trajectory import STATE_CODES

    rows = re.findall(r"^\| (\d+) \| (\w+) \|$", DOC, re.M)
    assert {name: int(code) for code, name in rows} == STATE_CODES


def test_recorded_topics_are_the_documented_default() -> None:
    para = re.search(r"by default it records (.+?) \(parameter `topics`\)", DOC, re.S)
    assert para is not None
    assert re.findall(r"`(/[^`]+)`", para.group(1)) == [t.path for t in ifc.RECORDED_TOPICS]


@pytest.mark.parametrize("topic", ifc.ALL_TOPICS, ids=lambda t: t.path)
def test_private_names_resolve_to_the_owners_namespace(topic: ifc.Topic) -> None:
    # A node publishes "~/leaf"; rclpy resolves it to "<ns>/<node>/leaf", i.e. the path.
    if topic.owner:
        assert topic.private.startswith("~/")
        assert f"/{topic.owner}/{topic.private.removeprefix('~/')}" == topic.path
    else:
        assert topic.private == topic.name
    assert topic.path.startswith("/") and not topic.path.startswith("//")
