"""The viewers' layouts name only what is served: config/foxglove/arm2dof.json (Foxglove,
and Lichtblick, its open-source fork) and config/plotjuggler/arm2dof.xml (PlotJuggler).

Every path of the Foxglove layout must resolve on a channel live_node serves: the channel
named after a topic of ``ros_interface`` (or one of the live view's own), its field path
through the channel's schema (Foxglove's protobuf descriptor, or the JSON schema). Every
curve of the PlotJuggler layout must resolve on a topic of ``ros_interface``: its message
type's fields (the embedded .msg texts, ``bag.msgdefs.TYPESTORE``) as PlotJuggler's ROS
parser names them. Both checkers are tested on planted mistakes first.

The formats: Lichtblick's import check is ``validateLayoutData`` and its panel title key
``PANEL_TITLE_CONFIG_KEY`` (lichtblick-suite/lichtblick,
packages/suite-base/src/util/layout.ts, at 66adecb9); PlotJuggler's layout is what
``MainWindow::xmlSaveState`` / ``PlotDocker::xmlSaveState`` write and ``restoreSplitter``
reads (facontidavide/PlotJuggler, plotjuggler_app/mainwindow.cpp, plot_docker.cpp, at
ddcbd05b), the streamer's state ``RosParserConfig::xmlSaveState``
(PlotJuggler/plotjuggler-ros-plugins, src/parser_configuration.cpp, at 66e91018), the
series names ``ParserROS::parseJointStateMsg`` and rosx_introspection's
``FieldLeaf::toStr`` (plotjuggler_plugins/ParserROS).
"""

from __future__ import annotations

import copy
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import pytest

from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis import live_view
from arm2dof_control.apps import paramfiles
from arm2dof_control.bag.msgdefs import TYPESTORE

REPO = Path(__file__).resolve().parents[3]
FOXGLOVE = REPO / "config" / live_view.LAYOUT_FILE
PLOTJUGGLER = REPO / "config" / live_view.PLOTJUGGLER_FILE
SEGMENT = re.compile(r"^(\w+)(?:\[(\d+)\])?$")
NUMERIC = {
    "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "bool", "byte", "char",
}  # fmt: skip
#: How many entries each array topic carries (its labels, or one per joint).
ARRAY_LENGTHS = {
    ifc.STATE.path: len(ifc.STATE_LABELS),
    ifc.DRIVE_CONTROL_STATE.path: len(ifc.STATE_LABELS),
    ifc.EFFORT_COMMANDS.path: len(ifc.DEFAULT_JOINTS),
    ifc.CURRENT_COMMANDS.path: len(ifc.DEFAULT_JOINTS),
    ifc.DRIVE_STATE.path: len(ifc.DRIVE_LABELS),
}
#: Panels Lichtblick has (packages/suite-base/src/panels/index.ts) of those the layout uses.
LICHTBLICK_PANELS = {"Plot", "Indicator", "3D"}
#: Lichtblick's (and Foxglove's) 3D panel: RendererConfig.scene.transforms
#: (packages/suite-base/src/panels/ThreeDeeRender/IRenderer.ts).
LICHTBLICK_TRANSFORMS = {
    "editable", "showLabel", "labelSize", "axisScale", "lineWidth", "lineColor",
    "enablePreloading", "maxPreloadMessages",
}  # fmt: skip


# ------------------------------------------------------------------------------ Foxglove
def _protobuf_fields(schema: str) -> Any:
    """The protobuf message descriptor of Foxglove schema ``schema`` (from the SDK)."""
    pytest.importorskip("foxglove")
    descriptor_pb2 = pytest.importorskip("google.protobuf.descriptor_pb2")
    pool_mod = pytest.importorskip("google.protobuf.descriptor_pool")
    import foxglove.messages

    data = getattr(foxglove.messages, schema.split(".")[1]).get_schema().data
    files = descriptor_pb2.FileDescriptorSet.FromString(bytes(data))
    pool = pool_mod.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return pool.FindMessageTypeByName(schema)


def _resolve_protobuf(descriptor: Any, path: str) -> str:
    parts = path.split(".")
    for k, part in enumerate(parts):
        m = SEGMENT.match(part)
        if m is None:
            return f"bad segment {part!r}"
        field = descriptor.fields_by_name.get(m.group(1))
        if field is None:
            return f"no field {m.group(1)!r} in {descriptor.full_name}"
        if (m.group(2) is not None) != bool(field.is_repeated):
            return f"{part!r}: index and repetition of {field.full_name} disagree"
        descriptor = field.message_type
        if descriptor is None and k < len(parts) - 1:
            return f"{part!r} is a scalar with fields after it"
    return "" if descriptor is None else f"{path!r} ends on a message"


def _resolve_json(schema: dict[str, Any], path: str) -> str:
    node: dict[str, Any] = schema
    for part in path.split("."):
        m = SEGMENT.match(part)
        props = node.get("properties", {})
        if m is None or m.group(1) not in props:
            return f"no property {part!r}"
        node = props[m.group(1)]
        if m.group(2) is not None:
            if node.get("type") != "array":
                return f"{part!r} indexes a non-array"
            node = node["items"]
    kinds = node.get("type")
    kinds = kinds if isinstance(kinds, list) else [kinds]
    return "" if {"number", "integer", "string"} & set(kinds) else f"{path!r} is not a value"


def foxglove_errors(layout: dict[str, Any]) -> list[str]:
    """One line per path of the layout that names no served channel or field."""
    ros_paths = {t.path for t in ifc.ALL_TOPICS}
    derived = {live_view.TF, live_view.SCENE, live_view.LAW, live_view.TORQUE}
    json_schemas = live_view.json_schemas()
    errors = []
    panels = layout["configById"]
    paths = [s["value"] for p in panels.values() for s in p.get("paths", [])]
    paths += [p["path"] for p in panels.values() if "path" in p]
    for path in paths:
        topic = max(
            (t for t in (ros_paths | derived) if path.startswith(t + ".")), key=len, default=None
        )
        if topic is None:
            errors.append(f"{path}: no arm2dof channel")
            continue
        rest = path[len(topic) + 1 :]
        if topic in live_view.PROTOBUF_SCHEMAS:
            why = _resolve_protobuf(_protobuf_fields(live_view.PROTOBUF_SCHEMAS[topic]), rest)
        elif topic in json_schemas:
            why = _resolve_json(json_schemas[topic][1], rest)
        else:
            why = "a channel live_node does not serve"
        if why:
            errors.append(f"{path}: {why}")
    for p in panels.values():
        for t in p.get("topics", {}):
            if t not in ros_paths | derived:
                errors.append(f"3D topic {t}: no arm2dof channel")
    return errors


def test_the_foxglove_checker_finds_planted_mistakes() -> None:
    layout = live_view.layout()
    assert foxglove_errors(layout) == []
    for wrong, fragment in (
        ("/joint_state.joints[0].position", "no arm2dof channel"),
        ("/joint_states.joint[0].position", "no field 'joint'"),
        ("/joint_states.joints.position", "index and repetition"),
        ("/joint_states.joints[0].angle", "no field 'angle'"),
        ("/arm2dof_controller/state.e3", "no property 'e3'"),
        ("/arm2dof/torque.tau", "is not a value"),
        ("/effort_controller/commands.data[0]", "no field 'data'"),
        ("/joint_states.timestamp.seconds.x", "a scalar with fields after it"),
        ("/joint_states.joints[0]", "ends on a message"),
    ):
        bad = copy.deepcopy(layout)
        bad["configById"]["Plot!q1"]["paths"][0]["value"] = wrong
        (line,) = foxglove_errors(bad)
        assert line.startswith(wrong) and fragment in line, line
    bad = copy.deepcopy(layout)
    bad["configById"]["3D!arm"]["topics"]["/tf_static"] = {"visible": True}
    assert foxglove_errors(bad) == ["3D topic /tf_static: no arm2dof channel"]


def test_the_foxglove_layout_names_only_served_channels_and_fields() -> None:
    layout = json.loads(FOXGLOVE.read_text())
    assert layout == live_view.layout()  # the committed file is the generated one
    assert foxglove_errors(layout) == []
    # The channels forwarded from ROS keep the topics' names.
    for topic in (ifc.JOINT_STATES, ifc.REFERENCE, ifc.EFFORT_COMMANDS, ifc.STATE):
        assert topic.path in live_view.PROTOBUF_SCHEMAS or topic.path in live_view.json_schemas()


# ------------------------------------------------------------------------------ Lichtblick
def lichtblick_errors(data: Any) -> list[str]:
    """What Lichtblick's ``validateLayoutData`` refuses on import, then what it would not
    show as the layout means it (a panel type it lacks, a title under Foxglove's key only,
    a 3D or plot setting it does not read)."""
    if not isinstance(data, dict):
        return ["expected an object"]
    errors = [
        f'missing or invalid "{k}"'
        for k in ("configById", "globalVariables")
        if not isinstance(data.get(k), dict)
    ]
    pb = data.get("playbackConfig")
    if not isinstance(pb, dict) or not isinstance(pb.get("speed"), (int, float)):
        errors.append('missing or invalid "playbackConfig"')
    if "userNodes" in data and not isinstance(data["userNodes"], dict):
        errors.append('invalid "userNodes"')
    if data.get("layout") is not None and not isinstance(data["layout"], (str, dict)):
        errors.append('invalid "layout"')
    if data.get("version") is not None and not isinstance(data["version"], (int, float)):
        errors.append('invalid "version"')
    for pid, cfg in (data.get("configById") or {}).items():
        if pid.split("!")[0] not in LICHTBLICK_PANELS:
            errors.append(f"{pid}: no such Lichtblick panel")
        if "lichtblickPanelTitle" not in cfg:
            errors.append(f"{pid}: no lichtblickPanelTitle")
        for s in cfg.get("paths", []):
            if s.get("timestampMethod") not in ("receiveTime", "headerStamp"):
                errors.append(f"{pid}: timestampMethod {s.get('timestampMethod')!r}")
        extra = set(cfg.get("scene", {}).get("transforms", {})) - LICHTBLICK_TRANSFORMS
        if extra:
            errors.append(f"{pid}: 3D transforms settings not read: {sorted(extra)}")
    return errors


def test_the_lichtblick_checker_finds_planted_mistakes() -> None:
    layout = live_view.layout()
    assert lichtblick_errors(layout) == []
    bad = copy.deepcopy(layout)
    del bad["playbackConfig"]
    assert lichtblick_errors(bad) == ['missing or invalid "playbackConfig"']
    bad = copy.deepcopy(layout)
    del bad["configById"]["Plot!e1"]["lichtblickPanelTitle"]
    bad["configById"]["3D!arm"]["scene"]["transforms"]["axisSize"] = 0.08
    assert lichtblick_errors(bad) == [
        "Plot!e1: no lichtblickPanelTitle",
        "3D!arm: 3D transforms settings not read: ['axisSize']",
    ]


def test_the_foxglove_layout_loads_in_lichtblick_with_the_same_titles() -> None:
    layout = json.loads(FOXGLOVE.read_text())
    assert lichtblick_errors(layout) == []
    for cfg in layout["configById"].values():
        assert len({cfg[k] for k in live_view.TITLE_KEYS}) == 1  # one title, both keys


# ------------------------------------------------------------------------------ PlotJuggler
def _resolve_ros(type_name: str, path: str, length: int | None) -> str:
    """Why ``path`` (PlotJuggler's ``field/sub[i]/...``) names no value of ``type_name``."""
    fields: dict[str, Any] = dict(TYPESTORE.fielddefs[type_name][1])
    parts = path.split("/")
    for k, part in enumerate(parts):
        m = SEGMENT.match(part)
        if m is None or m.group(1) not in fields:
            return f"no field {part!r} in {type_name}"
        kind: Any
        spec: Any
        kind, spec = fields[m.group(1)]
        if kind.name in ("SEQUENCE", "ARRAY"):
            if m.group(2) is None:
                return f"{part!r}: an array without an index"
            if length is not None and int(m.group(2)) >= length:
                return f"{part!r}: index past the {length} entries"
            kind, spec = spec[0]
        elif m.group(2) is not None:
            return f"{part!r} indexes a non-array"
        last = k == len(parts) - 1
        if kind.name == "NAME":
            if last:
                return f"{path!r} ends on a message"
            type_name = spec
            fields = dict(TYPESTORE.fielddefs[type_name][1])
        elif not last:
            return f"{part!r} is a value with fields after it"
        elif spec[0] not in NUMERIC:
            return f"{path!r} is a {spec[0]}, not a number"
    return ""


def plotjuggler_errors(root: ET.Element) -> list[str]:
    """One line per mistake in a PlotJuggler layout: its frame as PlotJuggler reads it, and
    every curve a series of a topic of ``ros_interface``."""
    errors = []
    if root.tag != "root":
        return ["no <root>"]
    tabbed = root.find("tabbed_widget")
    if tabbed is None or tabbed.get("parent") != "main_window":
        errors.append("no main_window tabbed_widget")
    for split in root.iter("DockSplitter"):
        count, sizes = int(split.get("count", "0")), split.get("sizes", "").split(";")
        children = [c for c in split if c.tag in ("DockSplitter", "DockArea")]
        if not count == len(children) == len(sizes) or split.get("orientation") not in ("|", "-"):
            errors.append(f"DockSplitter of {len(children)}: count {count}, sizes {sizes}")
    selected: set[str] = set()
    for plugin in root.iter("plugin"):
        if plugin.get("ID") == live_view.PLOTJUGGLER_STREAMER:
            topics = plugin.find("selected_topics")
            selected = set((topics.get("value") or "").split(";")) if topics is not None else set()
            stamp = plugin.find("use_header_stamp")
            if stamp is None or stamp.get("value") != "true":
                errors.append("the ROS 2 streamer does not use header stamps")
    for curve in root.iter("curve"):
        name = curve.get("name") or ""
        topic = live_view.pj_topic(name)
        if topic is None:
            errors.append(f"{name}: on no arm2dof topic")
            continue
        if topic.path not in selected:
            errors.append(f"{name}: {topic.path} is not a selected topic")
        rest = name[len(topic.path) + 1 :]
        joint, _, field = rest.partition("/")
        if topic.type_name == ifc.JOINT_STATE_TYPE and joint != "header":
            # ParserROS::parseJointStateMsg: <topic>/<name[i]>/<position|velocity|effort>
            ok = joint in ifc.DEFAULT_JOINTS and field in ("position", "velocity", "effort")
            why = "" if ok else f"not <joint>/<position|velocity|effort> of {ifc.DEFAULT_JOINTS}"
        else:
            why = _resolve_ros(topic.type_name, rest, ARRAY_LENGTHS.get(topic.path))
        if why:
            errors.append(f"{name}: {why}")
    return errors


def test_the_plotjuggler_checker_finds_planted_mistakes() -> None:
    assert plotjuggler_errors(live_view.plotjuggler_layout()) == []
    n_state = len(ifc.STATE_LABELS)
    for wrong, fragment in (
        ("/joint_state/shoulder/position", "on no arm2dof topic"),
        ("/joint_states/wrist/position", "not <joint>/"),
        ("/joint_states/shoulder/angle", "not <joint>/"),
        (f"{ifc.STATE.path}/data[{n_state}]", f"index past the {n_state} entries"),
        ("/arm2dof_controller/state/data", "an array without an index"),
        ("/arm2dof_controller/state/values[0]", "no field 'values[0]'"),
        ("/arm2dof_controller/state/layout/dim[0]/label", "is a string, not a number"),
        ("/arm2dof_controller/state/layout", "ends on a message"),
        ("/arm2dof_sim/drive_state/data[0]", "is not a selected topic"),
    ):
        root = live_view.plotjuggler_layout()
        next(root.iter("curve")).set("name", wrong)
        lines = plotjuggler_errors(root)
        assert lines and all(line.startswith(wrong) for line in lines), lines
        assert any(fragment in line for line in lines), lines
    root = live_view.plotjuggler_layout()
    next(root.iter("DockSplitter")).set("count", "3")
    assert plotjuggler_errors(root) == [
        "DockSplitter of 4: count 3, sizes " + str(["0.250000"] * 4)
    ]
    root = live_view.plotjuggler_layout()
    next(root.iter("use_header_stamp")).set("value", "false")
    assert plotjuggler_errors(root) == ["the ROS 2 streamer does not use header stamps"]


def test_the_plotjuggler_layout_is_generated_and_names_only_arm2dof_topics() -> None:
    assert PLOTJUGGLER.read_text() == live_view.plotjuggler_layout_text()
    assert PLOTJUGGLER in paramfiles.generated_files(REPO)
    root = ET.fromstring(PLOTJUGGLER.read_text())
    assert plotjuggler_errors(root) == []
    curves = {c.get("name") for c in root.iter("curve")}
    # The same plots as the Foxglove layout, per joint: q and q_d, e, the torque.
    for i, j in enumerate(ifc.DEFAULT_JOINTS):
        n = i + 1
        assert {
            live_view.pj_joint_series(ifc.JOINT_STATES, j),
            live_view.pj_joint_series(ifc.REFERENCE, j),
            f"{ifc.STATE.path}/data[{ifc.STATE_LABELS.index(f'e{n}')}]",
            f"{ifc.EFFORT_COMMANDS.path}/data[{i}]",
        } <= curves
    titles = {a.get("name", "") for a in root.iter("DockArea")}
    panels = live_view.layout()["configById"]
    same = {c[live_view.TITLE_KEYS[0]] for k, c in panels.items() if k[:6] in ("Plot!q", "Plot!e")}
    assert len(same) == 2 * len(ifc.DEFAULT_JOINTS) and same <= titles
    assert all(any(t.startswith(f"{j}: torque") for t in titles) for j in ifc.DEFAULT_JOINTS)
