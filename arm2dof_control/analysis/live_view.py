"""What the live Foxglove view shows, without ROS and without the Foxglove SDK, and the
viewers' layouts.

``live_node`` (``arm2dof live``) subscribes to a run over ROS and serves it over the
Foxglove WebSocket protocol; everything it computes is here, pure: its parameters
(:class:`LiveConfig`), the Foxglove channel names and schemas, the arm's frame transforms
from the model's kinematics (:func:`arm_transforms`), the torque bound the controller
applies (:func:`torque_limits`), the JSON payloads and their JSON schemas, the Foxglove
layout ``config/foxglove/arm2dof.json`` (:func:`layout`; Lichtblick reads it too) and the
PlotJuggler layout ``config/plotjuggler/arm2dof.xml`` (:func:`plotjuggler_layout`, on the
ROS topics themselves), both written by ``paramfiles --write``.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from arm2dof_control import ros_interface as ifc
from arm2dof_control import schema
from arm2dof_control.core import urdf
from arm2dof_control.core.controller import ControllerConfig
from arm2dof_control.core.laws import law_names
from arm2dof_control.core.model import ArmParams
from arm2dof_control.paths import config_dir

Pair = tuple[float, float]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# Foxglove channels: the ROS topics keep their names; the derived ones live under /arm2dof.
JOINT_STATES = ifc.JOINT_STATES.path
REFERENCE = ifc.REFERENCE.path
COMMANDS = ifc.EFFORT_COMMANDS.path
STATE = ifc.STATE.path
DIAGNOSTICS = ifc.DIAGNOSTICS.path
TF = "/tf"
SCENE = "/arm2dof/scene"
LAW = "/arm2dof/law"
TORQUE = "/arm2dof/torque"

#: The channels of Foxglove's own protobuf schemas: topic -> schema name (live_node builds
#: each channel of its schema; the rest are the JSON channels of :func:`json_schemas`).
PROTOBUF_SCHEMAS: dict[str, str] = {
    JOINT_STATES: "foxglove.JointStates",
    REFERENCE: "foxglove.JointStates",
    COMMANDS: "foxglove.JointStates",
    TF: "foxglove.FrameTransforms",
    SCENE: "foxglove.SceneUpdate",
}

#: The layout, relative to config/ (installed to share/arm2dof/config/foxglove/).
LAYOUT_FILE = "foxglove/arm2dof.json"
#: The PlotJuggler layout, relative to config/ (installed to share/arm2dof/config/plotjuggler/).
PLOTJUGGLER_FILE = "plotjuggler/arm2dof.xml"


def layout_path() -> Path:
    """The installed (or source) Foxglove layout, ``config/foxglove/arm2dof.json``."""
    return config_dir() / LAYOUT_FILE


#: Child frames of the arm below the base (shoulder link, elbow link, tip): the URDF's links.
LINK_FRAMES: tuple[str, str, str] = urdf.LINKS[1:]
#: Prefix of the desired arm's frames (``ref_link1``, ...).
REFERENCE_PREFIX = "ref_"


@dataclass(frozen=True)
class LiveConfig:
    """The live view's server address, rate and frames (all fixed at startup)."""

    host: str = schema.value(
        "127.0.0.1",
        "address the Foxglove WebSocket server binds to (127.0.0.1 = this machine only)",
    )
    port: int = schema.value(
        8765, "TCP port of the server (0 = any free port, logged at start)", low=0.0, high=65535.0
    )
    joints: tuple[str, str] = schema.value(
        ifc.DEFAULT_JOINTS, "joint names, in the order of the controller's arrays", unique=True
    )
    controller: str = schema.value(
        ifc.CONTROLLER_NODE,
        "node whose parameters give the link lengths, torque limits and requested law",
    )
    max_rate_hz: float = schema.nonnegative(
        50.0,
        "forward at most this many messages per second of each joint-rate topic (0 = all)",
        "Hz",
        high=1e4,
    )
    base_frame: str = schema.value(ifc.BASE_FRAME, "frame id of the arm's base in /tf")
    reference_arm: bool = schema.value(
        True, "also show the desired arm (q_d) in /tf, as frames ref_link1, ref_link2, ref_tip"
    )

    def __post_init__(self) -> None:
        schema.check(self)


def live_params() -> tuple[schema.ParamSpec, ...]:
    """The live node's parameter specs (all read-only)."""
    return schema.specs(LiveConfig(), read_only=True)


def live_config(values: dict[str, object]) -> LiveConfig:
    """Validate a whole live-node parameter set and build it."""
    cfg: LiveConfig = schema.build(LiveConfig(), values)
    return cfg


# ------------------------------------------------------------------------------ kinematics
class Transform(NamedTuple):
    """One frame transform: the child's origin and orientation in the parent frame."""

    parent: str
    child: str
    translation: Vec3
    rotation: Quat  # x, y, z, w


def _about_y(angle: float) -> Quat:
    return (0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle))


def arm_transforms(
    p: ArmParams, q: Sequence[float], base: str, prefix: str = ""
) -> tuple[Transform, Transform, Transform]:
    """``base -> link1 -> link2 -> tip`` (child names with ``prefix``) at joint angles ``q``.

    Each link frame's z axis runs along its link and both joints turn about y, as in
    :func:`arm2dof_control.core.model.joint_positions`: link1 is turned by ``q1`` at the base's
    origin, link2 sits ``L1`` along link1's z turned by ``q2``, the tip ``L2`` along link2's z;
    the frames of ``urdf/arm2dof.urdf`` (test_live checks them against Pinocchio's reading).
    """
    link1, link2, tip = (prefix + f for f in LINK_FRAMES)
    return (
        Transform(base, link1, (0.0, 0.0, 0.0), _about_y(float(q[0]))),
        Transform(link1, link2, (0.0, 0.0, p.l1), _about_y(float(q[1]))),
        Transform(link2, tip, (0.0, 0.0, p.l2), (0.0, 0.0, 0.0, 1.0)),
    )


def torque_limits(core: ControllerConfig) -> Pair:
    """The bound the controller clips each joint torque to, N m: ``torque_limit`` or the
    drive's torque at its current limit, whichever is lower."""
    lim = core.law.torque_limit
    return (min(lim[0], core.drives[0].max_torque), min(lim[1], core.drives[1].max_torque))


def law_name(law_id: float) -> str:
    """The registered law with id ``law_id`` (``~/state``'s ``law_id``: 1 = the first)."""
    names = law_names()
    i = round(law_id) - 1 if math.isfinite(law_id) else -1
    return names[i] if 0 <= i < len(names) else f"unknown law id {law_id:g}"


# ------------------------------------------------------------------------------ payloads
def finite(x: float) -> float | None:
    """``x`` as a float, or None (JSON null) if it is not finite (JSON has no inf/NaN)."""
    v = float(x)
    return v if math.isfinite(v) else None


def by_joint(
    names: Sequence[str], values: Sequence[float], joints: Sequence[str]
) -> list[float | None]:
    """``values`` (aligned with ``names``) in ``joints`` order; None where a joint or its
    value is missing (e.g. a JointState without effort)."""
    out: list[float | None] = []
    for j in joints:
        i = list(names).index(j) if j in names else -1
        out.append(finite(values[i]) if 0 <= i < len(values) else None)
    return out


def state_payload(values: Sequence[float], labels: Sequence[str] = ifc.STATE_LABELS) -> dict:
    """One ``~/state`` row as ``{label: value}`` (non-finite values as null)."""
    if len(values) != len(labels):
        raise ValueError(f"~/state has {len(values)} values, expected {len(labels)} labels")
    return {k: finite(v) for k, v in zip(labels, values, strict=True)}


def law_payload(
    law_id: float, switch_count: float, t: float, requested: str | None
) -> dict[str, Any]:
    """The active law (from ``~/state``) and the one the ``controller`` parameter asks for."""
    return {
        "law": law_name(law_id),
        "law_id": round(law_id) if math.isfinite(law_id) else 0,
        "requested": requested or "",
        "switch_count": round(switch_count) if math.isfinite(switch_count) else 0,
        "t": finite(t),
    }


def torque_payload(tau: Sequence[float], limits: Pair | None) -> dict[str, list[float | None]]:
    """The commanded torque with the bounds it is clipped to (null while unknown)."""
    upper: list[float | None] = [None] * len(tau)
    if limits is not None:
        upper = [finite(x) for x in limits]
    return {
        "tau": [finite(x) for x in tau],
        "upper": upper,
        "lower": [None if u is None else -u for u in upper],
    }


class Status(NamedTuple):
    """One ``diagnostic_msgs/DiagnosticStatus``, as plain values."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def diagnostics_payload(stamp_ns: int, statuses: Sequence[Status]) -> dict[str, Any]:
    """A ``DiagnosticArray`` with the ROS message's field names (level 0 OK, 1 WARN, 2 ERROR,
    3 STALE)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return {
        "header": {"stamp": {"sec": sec, "nsec": nsec}},
        "status": [
            {
                "level": int(s.level),
                "name": s.name,
                "message": s.message,
                "hardware_id": s.hardware_id,
                "values": [{"key": k, "value": v} for k, v in s.values],
            }
            for s in statuses
        ],
    }


# ------------------------------------------------------------------------------ JSON schemas
_NUMBER = {"type": ["number", "null"]}


def _array(description: str) -> dict[str, Any]:
    return {"type": "array", "items": _NUMBER, "description": description}


def json_schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    """Every JSON channel: topic -> (schema name, JSON schema of its payload)."""
    state = {
        "type": "object",
        "description": "one ~/state row (docs/ros_interface.md explains each label)",
        "properties": {label: _NUMBER for label in ifc.STATE_LABELS},
    }
    law = {
        "type": "object",
        "properties": {
            "law": {"type": "string", "description": "active law (~/state law_id)"},
            "law_id": {"type": "integer"},
            "requested": {"type": "string", "description": "the controller parameter"},
            "switch_count": {"type": "integer"},
            "t": {**_NUMBER, "description": "law time, s"},
        },
    }
    torque = {
        "type": "object",
        "properties": {
            "tau": _array("commanded joint torque, N m, in joints order"),
            "upper": _array("upper torque bound, N m (null until the controller is read)"),
            "lower": _array("lower torque bound, N m"),
        },
    }
    key_value = {
        "type": "object",
        "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
    }
    status = {
        "type": "object",
        "properties": {
            "level": {"type": "integer", "description": "0 OK, 1 WARN, 2 ERROR, 3 STALE"},
            "name": {"type": "string"},
            "message": {"type": "string"},
            "hardware_id": {"type": "string"},
            "values": {"type": "array", "items": key_value},
        },
    }
    time = {
        "type": "object",
        "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
    }
    diagnostics = {
        "type": "object",
        "properties": {
            "header": {"type": "object", "properties": {"stamp": time}},
            "status": {"type": "array", "items": status},
        },
    }
    return {
        STATE: ("arm2dof.ControllerState", state),
        LAW: ("arm2dof.Law", law),
        TORQUE: ("arm2dof.Torque", torque),
        DIAGNOSTICS: ("arm2dof.DiagnosticArray", diagnostics),
    }


# ------------------------------------------------------------------------------ rate
class Throttle:
    """Lets a message through at most once per ``1 / rate_hz`` s on the caller's clock (ns);
    ``rate_hz = 0`` lets every message through."""

    def __init__(self, rate_hz: float) -> None:
        self.period_ns = round(1e9 / rate_hz) if rate_hz > 0.0 else 0
        self._last: int | None = None

    def due(self, now_ns: int) -> bool:
        """True (and remember ``now_ns``) if a message may go through now."""
        if self._last is not None and now_ns - self._last < self.period_ns:
            return False
        self._last = now_ns
        return True


# ------------------------------------------------------------------------------ layout
#: Colours of the laws in the layout's indicator, in registration order (then grey).
LAW_COLORS = ("#4e98e2", "#e2a84e", "#4ee29b", "#c44ee2")
_SERIES = ("#4e98e2", "#f5774d", "#9e9e9e")
#: A panel's title in each app's layout: Foxglove's key, and Lichtblick's since its
#: v1.15.0 (``PANEL_TITLE_CONFIG_KEY`` in lichtblick packages/suite-base/src/util/layout.ts);
#: each app ignores the other's.
TITLE_KEYS = ("foxglovePanelTitle", "lichtblickPanelTitle")


def _titled(title: str) -> dict[str, str]:
    return dict.fromkeys(TITLE_KEYS, title)


def _series(value: str, label: str, color: str) -> dict[str, Any]:
    return {
        "value": value,
        "enabled": True,
        "timestampMethod": "receiveTime",
        "label": label,
        "color": color,
    }


def _plot(title: str, series: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        **_titled(title),
        "paths": series,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "followingViewWidth": 10,
        "sidebarDimension": 240,
    }


def _split(direction: str, first: Any, second: Any, percent: float) -> dict[str, Any]:
    return {"direction": direction, "first": first, "second": second, "splitPercentage": percent}


def layout(joints: Sequence[str] = ifc.DEFAULT_JOINTS) -> dict[str, Any]:
    """The Foxglove layout (the app's layout JSON, as "Import from file" reads it): q vs q_d
    and e per joint, torque with its bounds per joint, the active law, the 3D arm."""
    config: dict[str, Any] = {}
    for i, j in enumerate(joints):
        n = i + 1
        config[f"Plot!q{n}"] = _plot(
            f"{j}: q and q_d (rad)",
            [
                _series(f"{JOINT_STATES}.joints[{i}].position", f"q{n}", _SERIES[0]),
                _series(f"{REFERENCE}.joints[{i}].position", f"q_d{n}", _SERIES[1]),
            ],
        )
        config[f"Plot!e{n}"] = _plot(
            f"{j}: tracking error e = q - q_d (rad)",
            [_series(f"{STATE}.e{n}", f"e{n}", _SERIES[0])],
        )
        config[f"Plot!tau{n}"] = _plot(
            f"{j}: torque and its bounds (N m)",
            [
                _series(f"{TORQUE}.tau[{i}]", f"tau{n}", _SERIES[0]),
                _series(f"{TORQUE}.upper[{i}]", "upper bound", _SERIES[2]),
                _series(f"{TORQUE}.lower[{i}]", "lower bound", _SERIES[2]),
            ],
        )
    colors = [LAW_COLORS[k % len(LAW_COLORS)] for k in range(len(law_names()))]
    rules = [
        {"operator": "=", "rawValue": name, "color": c, "label": name.upper()}
        for name, c in zip(law_names(), colors, strict=True)
    ]
    config["Indicator!law"] = {
        **_titled("active law"),
        "path": f"{LAW}.law",
        "style": "background",
        "fontSize": 28,
        "rules": rules,
        "fallbackColor": "#7f7f7f",
        "fallbackLabel": "no ~/state yet",
    }
    config["3D!arm"] = {
        **_titled("arm (measured; desired as ref_*)"),
        "cameraState": {
            "distance": 1.8,
            "perspective": True,
            "phi": 80,
            "thetaOffset": 0,
            "target": [0, 0, 0],
            "targetOffset": [0, 0, 0.3],
            "targetOrientation": [0, 0, 0, 1],
            "fovy": 45,
            "near": 0.01,
            "far": 100,
        },
        "followMode": "follow-none",
        "followTf": LiveConfig().base_frame,
        # axisScale: a factor of the 0.2 m frame axes (scene.transforms of both apps' 3D
        # panel), so 8 cm axes on the 0.3 m links.
        "scene": {"transforms": {"showLabel": True, "axisScale": 0.4}, "meshUpAxis": "z_up"},
        "transforms": {},
        "topics": {TF: {"visible": True}, SCENE: {"visible": True}},
        "layers": {
            "grid": {
                "visible": True,
                "frameLocked": True,
                "label": "Grid",
                "instanceId": "arm2dof-grid",
                "layerId": "foxglove.Grid",
                "size": 2,
                "divisions": 20,
                "lineWidth": 1,
                "color": "#248eff",
                "position": [0, 0, 0],
                "rotation": [0, 0, 0],
            }
        },
        "publish": {"type": "point"},
        "imageMode": {},
    }
    errors = _split("column", "Plot!e1", "Plot!e2", 50)
    tracking = _split("column", "Plot!q1", _split("column", "Plot!q2", errors, 33.3), 25)
    torque = _split("column", "Plot!tau1", "Plot!tau2", 50)
    view = _split("column", "Indicator!law", "3D!arm", 15)
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": _split("row", tracking, _split("row", torque, view, 45), 38),
    }


def layout_text() -> str:
    """``config/foxglove/arm2dof.json`` as written: :func:`layout`, indented JSON."""
    return json.dumps(layout(), indent=2) + "\n"


# ------------------------------------------------------------------------------ PlotJuggler
# The layout file as PlotJuggler 3 saves and loads it (facontidavide/PlotJuggler,
# plotjuggler_app/mainwindow.cpp xmlSaveState/loadLayoutFromFile, tabbedplotwidget.cpp,
# plot_docker.cpp saveChildNodesState/restoreSplitter, plotwidget.cpp xmlSaveState), with
# the ROS 2 streamer's state (PlotJuggler/plotjuggler-ros-plugins,
# src/parser_configuration.cpp RosParserConfig::xmlSaveState). Series names are
# PlotJuggler's ROS parser's (plotjuggler_plugins/ParserROS/ros_parser.cpp): a JointState
# as ``<topic>/<joint name>/position`` (and velocity, effort), any other field as
# ``<topic>/<field>[<index>]`` (rosx_introspection stringtree_leaf.cpp).
#: PlotJuggler's ROS 2 streamer ("Start: ROS2 Topic Subscriber"), whose state the layout holds.
PLOTJUGGLER_STREAMER = "ROS2 Topic Subscriber"


def pj_joint_series(topic: ifc.Topic, joint: str, field: str = "position") -> str:
    """PlotJuggler's name of ``field`` of joint ``joint`` in JointState topic ``topic``."""
    return f"{topic.path}/{joint}/{field}"


def pj_array_series(topic: ifc.Topic, index: int) -> str:
    """PlotJuggler's name of ``data[index]`` of Float64MultiArray topic ``topic``."""
    return f"{topic.path}/data[{index}]"


def pj_state_series(label: str) -> str:
    """PlotJuggler's name of one ``~/state`` label (its index in ``STATE_LABELS``)."""
    return pj_array_series(ifc.STATE, ifc.STATE_LABELS.index(label))


def plotjuggler_panels(
    joints: Sequence[str] = ifc.DEFAULT_JOINTS,
) -> list[list[tuple[str, list[tuple[str, str]]]]]:
    """The PlotJuggler layout's rows of panels, each ``(title, [(series, colour)])``: the
    Foxglove layout's plots (q vs q_d, e, torque per joint) and the law, on ROS topics.

    Not there (PlotJuggler reads ROS topics, not the live view's channels): the torque
    bounds (parameters, not a topic: the law's torque before clipping stands beside the
    command), the 3D arm, and the law's name (its ``law_id`` and switch count instead).
    """
    q, e, tau = [], [], []
    for i, j in enumerate(joints):
        n = i + 1
        q.append(
            (
                f"{j}: q and q_d (rad)",
                [
                    (pj_joint_series(ifc.JOINT_STATES, j), _SERIES[0]),
                    (pj_joint_series(ifc.REFERENCE, j), _SERIES[1]),
                ],
            )
        )
        e.append(
            (f"{j}: tracking error e = q - q_d (rad)", [(pj_state_series(f"e{n}"), _SERIES[0])])
        )
        tau.append(
            (
                f"{j}: torque commanded, and the law's before clipping (N m)",
                [
                    (pj_array_series(ifc.EFFORT_COMMANDS, i), _SERIES[0]),
                    (pj_state_series(f"tau_raw{n}"), _SERIES[2]),
                ],
            )
        )
    ids = ", ".join(f"{k + 1} = {m}" for k, m in enumerate(law_names()))
    law_series = [
        (pj_state_series("law_id"), _SERIES[0]),
        (pj_state_series("switch_count"), _SERIES[1]),
    ]
    law = [(f"active law: law_id ({ids}) and switch count", law_series)]
    return [q, e, tau, law]


def pj_topic(series: str) -> ifc.Topic | None:
    """The topic of ``ros_interface`` whose messages a PlotJuggler series name is of (the
    longest topic path it starts with, then ``/``), or None."""
    found = [t for t in ifc.ALL_TOPICS if series.startswith(t.path + "/")]
    return max(found, key=lambda t: len(t.path), default=None)


def plotjuggler_topics(joints: Sequence[str] = ifc.DEFAULT_JOINTS) -> list[str]:
    """The ROS topics the PlotJuggler layout's series are on, in order of first use."""
    out: list[str] = []
    for row in plotjuggler_panels(joints):
        for _, series in row:
            for name, _ in series:
                topic = pj_topic(name)
                if topic is None:
                    raise ValueError(f"PlotJuggler series {name!r} is on no arm2dof topic")
                if topic.path not in out:
                    out.append(topic.path)
    return out


def _sizes(count: int) -> str:
    return ";".join(f"{1 / count:.6f}" for _ in range(count))


def _dock_area(parent: ET.Element, title: str, series: list[tuple[str, str]]) -> None:
    area = ET.SubElement(parent, "DockArea", name=title)
    plot = ET.SubElement(
        area, "plot", mode="TimeSeries", flip_x="false", flip_y="false", style="Lines"
    )
    ET.SubElement(
        plot, "range", left="0.000000", right="1.000000", bottom="0.000000", top="1.000000"
    )
    ET.SubElement(plot, "limitY")
    for name, color in series:
        ET.SubElement(plot, "curve", name=name, color=color)


def plotjuggler_layout(joints: Sequence[str] = ifc.DEFAULT_JOINTS) -> ET.Element:
    """The PlotJuggler layout (File -> Load layout): :func:`plotjuggler_panels` as rows of
    a tab, and the ROS 2 streamer set to its topics with ``use_header_stamp`` (a message
    with a header is plotted at its header stamp, one without at its receive time)."""
    root = ET.Element("root")
    tabbed = ET.SubElement(root, "tabbed_widget", {"name": "Main Window", "parent": "main_window"})
    tab = ET.SubElement(tabbed, "Tab", tab_name="arm2dof", containers="1")
    container = ET.SubElement(tab, "Container")
    rows = plotjuggler_panels(joints)
    column = ET.SubElement(
        container, "DockSplitter", orientation="-", count=str(len(rows)), sizes=_sizes(len(rows))
    )
    for row in rows:
        if len(row) == 1:
            _dock_area(column, *row[0])
            continue
        split = ET.SubElement(
            column, "DockSplitter", orientation="|", count=str(len(row)), sizes=_sizes(len(row))
        )
        for title, series in row:
            _dock_area(split, title, series)
    ET.SubElement(tabbed, "currentTabIndex", index="0")
    ET.SubElement(root, "use_relative_time_offset", enabled="1")
    plugins = ET.SubElement(root, "Plugins")
    streamer = ET.SubElement(plugins, "plugin", ID=PLOTJUGGLER_STREAMER)
    for tag, value in (
        ("use_header_stamp", "true"),
        ("discard_large_arrays", "true"),
        ("max_array_size", "100"),
        ("boolean_strings_to_number", "true"),
        ("remove_suffix_from_strings", "true"),
        ("selected_topics", ";".join(plotjuggler_topics(joints))),
    ):
        ET.SubElement(streamer, tag, value=value)
    return root


def plotjuggler_layout_text() -> str:
    """``config/plotjuggler/arm2dof.xml`` as written: :func:`plotjuggler_layout`, indented."""
    root = plotjuggler_layout()
    ET.indent(root, space=" ")
    return (
        "<?xml version='1.0' encoding='UTF-8'?>\n" + ET.tostring(root, encoding="unicode") + "\n"
    )
