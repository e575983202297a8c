"""Bag -> per-run arrays: samples, reference, error, torque, law segments, loop timing.

Input is any iterable of records ``(topic, type_name, log_time_ns, publish_time_ns,
message)`` in log-time order, messages with ROS field names as attributes (what
:meth:`arm2dof_control.bag.BagReader.messages` yields). :func:`extract_run` turns one such
stream into a :class:`Run`; :func:`load_run` opens a bag file or a ``ros2 bag record``
folder with :class:`~arm2dof_control.bag.BagReader` first and decodes only the topics used.

Time base: ``t = (stamp_ns - t0_ns) * 1e-9`` where ``t0_ns`` is the first joint-state
stamp of the bag. Matching:

- reference (``~/reference``, stamp = the sample it answers) by exact stamp; if fewer than
  half of the references hit a sample stamp (a foreign recorder), by linear interpolation
  over the reference's stamps. Without a reference topic, ``q_d = q + e`` from ``~/state``.
- torque from the stamped ``~/command`` (stamp = the sample it answers, exact); without it
  from ``/effort_controller/commands`` by receive time: each command is placed at the
  stamp of the latest sample received before it plus the receive-time difference.
- ``~/state`` messages carry ``t`` = law time since the controller's first sample; their
  sample stamp is ``origin + t``, with ``origin`` the most common value of ``stamp - t``
  over (state, latest sample received before it) pairs (exact in integer ns).
- law and switches from ``law_id``/``switch_count`` of ``~/state``; a new segment starts at
  each change. Without ``~/state`` the law comes from the label or the file name.
- the sim's true state (``/arm2dof_sim/true_joint_states``) is interpolated onto the
  sample stamps, giving the true error.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from arm2dof_control.analysis.metrics import LoopTiming, MetricError, loop_timing
from arm2dof_control.controller import STATE_LABELS
from arm2dof_control.laws import LAW_IDS, LAW_NAMES

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
Record = tuple[str, str, int, int, Any]

JOINTS: tuple[str, str] = ("shoulder", "elbow")
TOPIC_JOINT_STATES = "/joint_states"
TOPIC_EFFORT = "/effort_controller/commands"
TOPIC_COMMAND = "/arm2dof_controller/command"
TOPIC_CURRENT = "/arm2dof_controller/current_commands"
TOPIC_REFERENCE = "/arm2dof_controller/reference"
TOPIC_STATE = "/arm2dof_controller/state"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_TRUE = "/arm2dof_sim/true_joint_states"
JOINT_STATE = "sensor_msgs/msg/JointState"
MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"

#: Topics the analysis reads and the type each must have.
EXPECTED_TYPES: dict[str, str] = {
    TOPIC_JOINT_STATES: JOINT_STATE,
    TOPIC_EFFORT: MULTI_ARRAY,
    TOPIC_COMMAND: JOINT_STATE,
    TOPIC_REFERENCE: JOINT_STATE,
    TOPIC_STATE: MULTI_ARRAY,
    TOPIC_TRUE: JOINT_STATE,
}
_LAW_BY_ID: dict[int, str] = {v: k for k, v in LAW_IDS.items()}


class ExtractError(ValueError):
    """A bag the analysis cannot use; the message is one line for the user."""


@dataclass(frozen=True)
class Segment:
    """A stretch of one run under one law and gain set, ``t_start <= t < t_end`` (s)."""

    index: int
    law: str
    switch_count: int
    t_start: float
    t_end: float

    def mask(self, t: FloatArray, last: bool) -> BoolArray:
        """Samples of ``t`` inside the segment (the last one includes ``t_end``)."""
        hi = t <= self.t_end if last else t < self.t_end
        return np.asarray((t >= self.t_start) & hi, dtype=np.bool_)


@dataclass
class Run:
    """Everything the report needs from one bag, on the run's time base (s since t0_ns).

    Tracking arrays are on the samples where the reference is known (``t``); torque on
    the command times (``t_cmd``); saturation flags on the ``~/state`` times (``t_sat``).
    Arrays of two columns are (shoulder, elbow). Optional parts are None when absent.
    """

    name: str
    path: str
    law: str
    law_source: str
    t0_ns: int
    t_all: FloatArray
    q_all: FloatArray
    t: FloatArray
    q: FloatArray
    q_d: FloatArray
    e: FloatArray
    t_cmd: FloatArray | None
    tau: FloatArray | None
    tau_source: str | None
    t_sat: FloatArray | None
    sat: BoolArray | None
    e_true: FloatArray | None
    segments: list[Segment]
    timing: LoopTiming | None
    topics: dict[str, str]
    counts: dict[str, int]
    lost: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def laws(self) -> list[str]:
        """Law of each segment, in order."""
        return [s.law for s in self.segments]

    @property
    def duration(self) -> float:
        """Span of the joint-state samples (s)."""
        return float(self.t_all[-1] - self.t_all[0])


def law_from_name(text: str) -> str | None:
    """Law named by a label or file name (a whole token ``smc``/``nismc``/``hnismc``)."""
    tokens = re.split(r"[^a-z0-9]+", text.lower())
    found = [tok for tok in tokens if tok in LAW_NAMES]
    return found[-1] if found else None


class _JointStates:
    """Accumulates JointState messages reordered to the analysis joints."""

    def __init__(self, joints: tuple[str, str], field_name: str) -> None:
        self.joints = joints
        self.field = field_name
        self.stamp: list[int] = []
        self.log: list[int] = []
        self.pub: list[int] = []
        self.a: list[float] = []
        self.b: list[float] = []
        self.rejected = 0
        self.other_names: tuple[str, ...] | None = None
        self._order: dict[tuple[str, ...], tuple[int, int] | None] = {}
        self._last_names: Any = None
        self._last_idx: tuple[int, int] | None = None

    def _index(self, names: tuple[str, ...], size: int) -> tuple[int, int] | None:
        if names not in self._order:
            if self.joints[0] in names and self.joints[1] in names:
                idx: tuple[int, int] | None = (
                    names.index(self.joints[0]),
                    names.index(self.joints[1]),
                )
            elif len(names) in (0, 2) and size == 2:
                idx = (0, 1)  # unnamed or other names: take the message order
                if names:
                    self.other_names = names
            else:
                idx = None
            self._order[names] = idx
        return self._order[names]

    def add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        """Append one message's two joint values (rejects wrong names, sizes, NaN/Inf)."""
        seq = getattr(msg, self.field)
        names = msg.name
        if names != self._last_names:  # the same names message after message: one lookup
            self._last_idx = self._index(tuple(names), len(seq))
            self._last_names = names
        idx = self._last_idx
        if idx is None or len(seq) <= max(idx):
            self.rejected += 1
            return
        a, b = float(seq[idx[0]]), float(seq[idx[1]])
        if not (math.isfinite(a) and math.isfinite(b)):
            self.rejected += 1
            return
        st = msg.header.stamp
        self.stamp.append(st.sec * 1_000_000_000 + st.nanosec)
        self.log.append(log_ns)
        self.pub.append(pub_ns)
        self.a.append(a)
        self.b.append(b)

    def __len__(self) -> int:
        return len(self.stamp)

    def arrays(self) -> tuple[IntArray, IntArray, IntArray, dict[str, FloatArray]]:
        """Sorted by stamp, duplicate stamps dropped (first kept)."""
        st = np.asarray(self.stamp, dtype=np.int64)
        order = np.argsort(st, kind="stable")
        st = st[order]
        keep = np.ones(st.size, dtype=np.bool_)
        keep[1:] = np.diff(st) > 0
        sel = order[keep]
        vals = {self.field: np.column_stack([self.a, self.b]).astype(np.float64)[sel]}
        return (
            st[keep],
            np.asarray(self.log, dtype=np.int64)[sel],
            np.asarray(self.pub, dtype=np.int64)[sel],
            vals,
        )


def _dim_labels(msg: Any) -> tuple[str, ...]:
    """Comma-separated labels of ``layout.dim[0]`` (empty if none)."""
    dims = msg.layout.dim
    if not dims:
        return ()
    return tuple(s.strip() for s in str(dims[0].label).split(",") if s.strip())


def _state_labels(msg: Any) -> tuple[str, ...]:
    dims = msg.layout.dim
    if dims:
        label = str(dims[0].label)
        labels = tuple(s.strip() for s in label.split(","))
        if len(labels) > 1:
            return labels
    return STATE_LABELS


def _mode(values: IntArray) -> tuple[int, float]:
    """Most common value and its share."""
    uniq, counts = np.unique(values, return_counts=True)
    k = int(np.argmax(counts))
    return int(uniq[k]), float(counts[k]) / float(values.size)


def _latest_before(sample_log: IntArray, sample_stamp: IntArray, log_ns: IntArray) -> IntArray:
    """Index (into the sample arrays) of the latest sample received at or before each time.

    -1 where none was received yet.
    """
    order = np.argsort(sample_log, kind="stable")
    pos = np.searchsorted(sample_log[order], log_ns, side="right") - 1
    out = np.full(log_ns.shape, -1, dtype=np.int64)
    ok = pos >= 0
    out[ok] = order[pos[ok]]
    return out


def _strictly_increasing(t: FloatArray, *arrays: Any) -> tuple[Any, ...]:
    order = np.argsort(t, kind="stable")
    ts = t[order]
    keep = np.ones(ts.size, dtype=np.bool_)
    keep[1:] = np.diff(ts) > 0
    return (ts[keep], *(a[order][keep] for a in arrays))


def extract_run(
    records: Iterable[Record],
    name: str,
    path: str = "",
    label: str | None = None,
    joints: tuple[str, str] = JOINTS,
    lost: str | None = None,
) -> Run:
    """Build a :class:`Run` from a record stream (see the module docstring).

    Raises :class:`ExtractError` (one line) when the stream has no usable JointState topic,
    a topic the analysis reads has an unexpected type, or too few samples.
    """
    topics: dict[str, str] = {}
    counts: Counter[str] = Counter()
    candidates: dict[str, _JointStates] = {}
    ref = _JointStates(joints, "position")
    cmd = _JointStates(joints, "effort")
    true = _JointStates(joints, "position")
    effort_log: list[int] = []
    effort_val: list[tuple[float, float]] = []
    state_log: list[int] = []
    state_rows: list[Sequence[float]] = []
    labels: tuple[str, ...] | None = None
    effort_order: tuple[int, int] | None = None
    notes: list[str] = []

    for topic, type_name, log_ns, pub_ns, msg in records:
        if topic not in topics:
            topics[topic] = type_name
            want = EXPECTED_TYPES.get(topic)
            if want is not None and type_name != want:
                raise ExtractError(
                    f"{name}: topic {topic} has unknown schema {type_name!r} (expected {want})"
                )
        counts[topic] += 1
        if msg is None:
            continue
        if topic == TOPIC_REFERENCE:
            ref.add(log_ns, pub_ns, msg)
        elif topic == TOPIC_COMMAND:
            cmd.add(log_ns, pub_ns, msg)
        elif topic == TOPIC_TRUE:
            true.add(log_ns, pub_ns, msg)
        elif topic == TOPIC_EFFORT:
            data: Sequence[float] = msg.data
            if effort_order is None:
                names = _dim_labels(msg)
                effort_order = (0, 1)
                if joints[0] in names and joints[1] in names:
                    effort_order = (names.index(joints[0]), names.index(joints[1]))
            i0, i1 = effort_order
            if len(data) > max(i0, i1) and math.isfinite(data[i0]) and math.isfinite(data[i1]):
                effort_log.append(log_ns)
                effort_val.append((float(data[i0]), float(data[i1])))
        elif topic == TOPIC_STATE:
            if labels is None:
                labels = _state_labels(msg)
            row = msg.data  # converted to float64 in one go after the loop
            if len(row) == len(labels):
                state_log.append(log_ns)
                state_rows.append(row)
        elif type_name == JOINT_STATE:
            js = candidates.get(topic)
            if js is None:
                js = candidates[topic] = _JointStates(joints, "position")
            js.add(log_ns, pub_ns, msg)

    if not counts:
        raise ExtractError(f"{name}: the bag holds no messages")
    if TOPIC_JOINT_STATES in candidates:
        sample_topic = TOPIC_JOINT_STATES
    elif len(candidates) == 1:
        sample_topic = next(iter(candidates))
        notes.append(f"samples taken from {sample_topic}")
    elif candidates:
        raise ExtractError(
            f"{name}: no {TOPIC_JOINT_STATES} and several JointState topics "
            f"({', '.join(sorted(candidates))}); cannot tell which holds the samples"
        )
    else:
        raise ExtractError(f"{name}: no JointState topic (need {TOPIC_JOINT_STATES})")
    samples = candidates[sample_topic]
    if samples.rejected:
        notes.append(f"{samples.rejected} joint-state messages unusable (names/sizes/NaN)")
    if samples.other_names:
        notes.append(f"joint names {list(samples.other_names)} taken in message order")
    if len(samples) < 2:
        raise ExtractError(f"{name}: {sample_topic} has {len(samples)} usable samples, need 2")

    s_stamp, s_log, _, s_vals = samples.arrays()
    if s_stamp.size < 2:
        raise ExtractError(f"{name}: {sample_topic} has fewer than 2 distinct stamps")
    if s_stamp.size < len(samples):
        notes.append(f"{len(samples) - s_stamp.size} joint-state messages with repeated stamps")
    t0 = int(s_stamp[0])
    t_all = (s_stamp - t0).astype(np.float64) * 1e-9
    q_all = s_vals["position"]

    # ~/state: map each message to its sample stamp.
    st_stamp: IntArray | None = None
    st: dict[str, FloatArray] = {}
    if state_rows:
        assert labels is not None
        arr = np.asarray(state_rows, dtype=np.float64)
        st = {lab: arr[:, i] for i, lab in enumerate(labels)}
        if "t" in st:
            t_ns = np.rint(st["t"] * 1e9).astype(np.int64)
            idx = _latest_before(s_log, s_stamp, np.asarray(state_log, dtype=np.int64))
            ok = idx >= 0
            if np.any(ok):
                origin, share = _mode(s_stamp[idx[ok]] - t_ns[ok])
                if share < 0.5:
                    notes.append(f"~/state time origin uncertain ({share:.0%} agreement)")
                st_stamp = origin + t_ns
        if st_stamp is None:
            notes.append("~/state has no usable time field; ignored")
            st = {}

    # Law segments.
    segments: list[Segment]
    law_source: str
    t_end = float(t_all[-1])
    if st_stamp is not None and "law_id" in st and "switch_count" in st:
        assert st_stamp is not None
        order = np.argsort(st_stamp, kind="stable")
        ids = np.rint(st["law_id"][order]).astype(np.int64)
        sws = np.rint(st["switch_count"][order]).astype(np.int64)
        times = (st_stamp[order] - t0).astype(np.float64) * 1e-9
        change = np.flatnonzero((np.diff(ids) != 0) | (np.diff(sws) != 0)) + 1
        starts = [0, *change.tolist()]
        segments = []
        for k, i0 in enumerate(starts):
            lo = float(t_all[0]) if k == 0 else float(times[i0])
            hi = float(times[starts[k + 1]]) if k + 1 < len(starts) else t_end
            law = _LAW_BY_ID.get(int(ids[i0]), f"law{int(ids[i0])}")
            segments.append(Segment(k, law, int(sws[i0]), lo, hi))
        law_source = "state"
    else:
        guess = law_from_name(label) if label else None
        law_source = "label"
        if guess is None:
            guess = law_from_name(Path(path).name if path else name)
            law_source = "file name"
        if guess is None:
            guess, law_source = (label or "unknown"), "none"
        segments = [Segment(0, guess, 0, float(t_all[0]), t_end)]

    # Reference on the sample stamps.
    q_d_all = np.full_like(q_all, np.nan)
    if len(ref) >= 1:
        r_stamp, _, _, r_vals = ref.arrays()
        pos = np.searchsorted(s_stamp, r_stamp)
        pos_c = np.clip(pos, 0, s_stamp.size - 1)
        hit = s_stamp[pos_c] == r_stamp
        if float(np.mean(hit)) >= 0.5:
            q_d_all[pos_c[hit]] = r_vals["position"][hit]
            if not np.all(hit):
                notes.append(f"{int(np.sum(~hit))} references match no sample stamp")
        elif r_stamp.size >= 2:
            inside = (s_stamp >= r_stamp[0]) & (s_stamp <= r_stamp[-1])
            for j in range(2):
                q_d_all[inside, j] = np.interp(s_stamp[inside], r_stamp, r_vals["position"][:, j])
            notes.append("reference stamps are not sample stamps: interpolated")
    elif st_stamp is not None and "e1" in st and "e2" in st:
        pos = np.searchsorted(s_stamp, st_stamp)
        pos_c = np.clip(pos, 0, s_stamp.size - 1)
        hit = s_stamp[pos_c] == st_stamp
        for j, lab in enumerate(("e1", "e2")):
            q_d_all[pos_c[hit], j] = q_all[pos_c[hit], j] + st[lab][hit]
        notes.append(f"no {TOPIC_REFERENCE}: q_d = q + e from ~/state")
    else:
        notes.append(f"no {TOPIC_REFERENCE} and no ~/state: no tracking error")
    have = np.all(np.isfinite(q_d_all), axis=1)
    t = t_all[have]
    q = q_all[have]
    q_d = q_d_all[have]
    e = q_d - q

    # True error.
    e_true: FloatArray | None = None
    if len(true) >= 2 and t.size:
        tr_stamp, _, _, tr_vals = true.arrays()
        st_h = s_stamp[have]
        inside = (st_h >= tr_stamp[0]) & (st_h <= tr_stamp[-1])
        e_true = np.full_like(e, np.nan)
        for j in range(2):
            e_true[inside, j] = q_d[inside, j] - np.interp(
                st_h[inside], tr_stamp, tr_vals["position"][:, j]
            )
        if not np.all(inside):
            notes.append(f"true state covers {float(np.mean(inside)):.0%} of the samples")

    # Torque.
    t_cmd: FloatArray | None = None
    tau: FloatArray | None = None
    tau_source: str | None = None
    timing: LoopTiming | None = None
    if len(cmd) >= 2:
        c_stamp, c_log, c_pub, c_vals = cmd.arrays()
        t_cmd = (c_stamp - t0).astype(np.float64) * 1e-9
        tau = c_vals["effort"]
        tau_source = TOPIC_COMMAND
        # Only a run that went over a transport (receive time != send time) has timing; an
        # offline-engine bag writes log time = publish time = the tick's sim time.
        if np.any(c_log != c_pub) and c_stamp.size >= 3:
            try:
                timing = loop_timing(c_pub, c_stamp, s_stamp)
            except MetricError as exc:
                notes.append(f"no loop timing: {exc}")
    elif len(effort_val) >= 2:
        e_log = np.asarray(effort_log, dtype=np.int64)
        idx = _latest_before(s_log, s_stamp, e_log)
        ok = idx >= 0
        placed = s_stamp[idx[ok]] + (e_log[ok] - s_log[idx[ok]])
        vals = np.asarray(effort_val, dtype=np.float64)[ok]
        t_cmd, tau = _strictly_increasing((placed - t0).astype(np.float64) * 1e-9, vals)
        tau_source = TOPIC_EFFORT
        notes.append(f"torque from {TOPIC_EFFORT} placed by receive time")
    else:
        notes.append("no torque commands")

    # Saturation flags from ~/state: tau differs from the unclipped tau_raw + bumpless.
    t_sat: FloatArray | None = None
    sat: BoolArray | None = None
    need = ("tau1", "tau2", "tau_raw1", "tau_raw2", "bumpless1", "bumpless2")
    if st_stamp is not None and all(k in st for k in need):
        flags = np.empty((st_stamp.size, 2), dtype=np.bool_)
        for j in range(2):
            tau_j = st[f"tau{j + 1}"]
            raw = st[f"tau_raw{j + 1}"] + st[f"bumpless{j + 1}"]
            flags[:, j] = np.abs(tau_j - raw) > 1e-9 * (1.0 + np.abs(tau_j))
        t_sat, sat = _strictly_increasing((st_stamp - t0).astype(np.float64) * 1e-9, flags)

    run_law = segments[0].law
    return Run(
        name=name,
        path=path,
        law=run_law,
        law_source=law_source,
        t0_ns=t0,
        t_all=t_all,
        q_all=q_all,
        t=t,
        q=q,
        q_d=q_d,
        e=e,
        t_cmd=t_cmd,
        tau=tau,
        tau_source=tau_source,
        t_sat=t_sat,
        sat=sat,
        e_true=e_true,
        segments=segments,
        timing=timing,
        topics=topics,
        counts=dict(counts),
        lost=lost,
        notes=notes,
    )


def _lost_text(trunc: Any) -> str:
    """One line on what a crash-truncated bag lost (from ``BagReader.truncated``)."""
    if isinstance(trunc, str):
        return trunc
    lost = getattr(trunc, "lost_bytes", None)
    size = getattr(trunc, "file_size", None)
    torn = getattr(trunc, "torn_chunk_messages", None)
    reason = getattr(trunc, "reason", "")
    text = f"{lost} of {size} bytes lost"
    if torn:
        text += f", at least {torn} messages in the torn chunk"
    return f"{text} ({reason})" if reason else text


def _open(path: Path) -> Any:
    """A :class:`arm2dof_control.bag.BagReader`, errors as :class:`ExtractError`."""
    from arm2dof_control import bag

    try:
        return bag.BagReader(path, allow_empty=True)
    except bag.BagError as exc:
        raise ExtractError(f"{path}: {exc}") from exc
    except (OSError, ValueError) as exc:
        raise ExtractError(f"{path}: not a readable MCAP bag ({exc})") from exc


def _wanted_topics(reader: Any, name: str) -> list[str]:
    """Topics to decode; checks types (and decodability) before reading any message."""
    wanted: list[str] = []
    for topic, info in reader.topics.items():
        want = EXPECTED_TYPES.get(topic)
        if want is not None and info.type_name != want:
            raise ExtractError(
                f"{name}: topic {topic} has unknown schema {info.type_name!r} (expected {want})"
            )
        sample_like = want is None and info.type_name == JOINT_STATE
        if (want is not None or sample_like) and info.message_count > 0:
            if not info.decodable:
                raise ExtractError(
                    f"{name}: topic {topic} has unknown schema {info.type_name!r} "
                    f"(encoding {info.message_encoding!r}, cannot decode)"
                )
            wanted.append(topic)
    if TOPIC_COMMAND in wanted and TOPIC_EFFORT in wanted:
        wanted.remove(TOPIC_EFFORT)  # the stamped copy carries the same torque, exactly placed
    return wanted


def run_name(path: str | Path) -> str:
    """Default run name: the bag file's stem or the bag folder's name."""
    p = Path(path)
    return p.name if p.is_dir() else p.stem


def load_run(path: str | Path, label: str | None = None, joints: tuple[str, str] = JOINTS) -> Run:
    """Read one bag (an ``.mcap`` file or a ``ros2 bag record`` folder) into a :class:`Run`.

    Raises :class:`ExtractError` (one line) for a missing file, a file that is not an MCAP
    bag, an empty bag, no JointState topic or an unexpected schema on a topic it reads.
    A crash-truncated bag is read up to its last intact chunk; ``Run.lost`` says what was
    lost.
    """
    from arm2dof_control import bag

    p = Path(path)
    if not p.exists():
        raise ExtractError(f"{p}: no such file or directory")
    name = label or run_name(p)
    reader = _open(p)
    try:
        if reader.message_count == 0:
            raise ExtractError(f"{name}: the bag holds no messages")
        wanted = _wanted_topics(reader, name)
        if not any(reader.topics[t].type_name == JOINT_STATE for t in wanted):
            raise ExtractError(f"{name}: no JointState topic (need {TOPIC_JOINT_STATES})")
        try:
            run = extract_run(
                reader.messages(wanted), name=name, path=str(p), label=label, joints=joints
            )
        except bag.BagError as exc:
            raise ExtractError(f"{name}: {exc}") from exc
        run.topics = {t: i.type_name for t, i in reader.topics.items()}
        run.counts = {t: i.message_count for t, i in reader.topics.items()}
        if reader.truncated is not None:
            run.lost = _lost_text(reader.truncated)
            run.notes.append(f"truncated bag: {run.lost}")
    finally:
        reader.close()
    return run


def load_runs(
    paths: Sequence[str | Path],
    labels: Sequence[str] | None = None,
    joints: tuple[str, str] = JOINTS,
) -> list[Run]:
    """:func:`load_run` for each path; run names made unique with a ``#k`` suffix."""
    labels = list(labels or [])
    if len(labels) > len(paths):
        raise ExtractError(f"{len(labels)} labels for {len(paths)} bags")
    runs: list[Run] = []
    seen: Counter[str] = Counter()
    for i, p in enumerate(paths):
        run = load_run(p, labels[i] if i < len(labels) else None, joints)
        seen[run.name] += 1
        if seen[run.name] > 1:
            run.name = f"{run.name}#{seen[run.name]}"
        runs.append(run)
    return runs
