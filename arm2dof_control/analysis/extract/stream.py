"""A record stream -> one :class:`~arm2dof_control.analysis.extract.run.Run`: samples,
reference, error, torque, law segments, loop timing.

Input is any iterable of records ``(topic, type_name, log_time_ns, publish_time_ns,
message)`` in log-time order, messages with ROS field names as attributes or their raw CDR
bytes (what :meth:`arm2dof_control.bag.BagReader.messages` yields, decoded or ``raw``;
raw ones are parsed in blocks by :mod:`~arm2dof_control.analysis.extract.columns`).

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

from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis.extract.align import (
    placed_effort,
    reference_on_samples,
    state_segments,
    state_stamps,
    strictly_increasing,
    true_error,
)
from arm2dof_control.analysis.extract.columns import (
    Effort,
    JointStates,
    Sink,
    State,
    floats,
    ints,
    raise_first_error,
)
from arm2dof_control.analysis.extract.run import (
    DRIVE_TWINS,
    EXPECTED_TYPES,
    JOINT_STATE,
    JOINTS,
    TOPIC_COMMAND,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT,
    TOPIC_JOINT_STATES,
    TOPIC_REFERENCE,
    TOPIC_STATE,
    TOPIC_TRAJECTORY,
    TOPIC_TRUE,
    BoolArray,
    ExtractError,
    FloatArray,
    IntArray,
    Record,
    Run,
    Segment,
    law_from_name,
)
from arm2dof_control.analysis.extract.trajectories import (
    Collect,
    accepted_windows,
    controller_status,
    trajectory_message,
)
from arm2dof_control.analysis.metrics import (
    LoopTiming,
    MetricError,
    loop_timing,
    saturation_flags,
)
from arm2dof_control.bag import cdr


@dataclass
class _Topics:
    """What one pass over a record stream gathered: every topic's type and count, the
    JointState topics that may hold the samples, and the sinks of the topics used."""

    topics: dict[str, str]
    counts: Counter[str]
    candidates: dict[str, JointStates]
    ref: JointStates
    cmd: JointStates
    true: JointStates
    effort: Effort
    state: State
    trajectories: Collect
    statuses: Collect


def _read(
    records: Iterable[Record],
    name: str,
    joints: tuple[str, str],
    trajectory_decoder: Callable[[bytes], Any] | None,
) -> _Topics:
    """One pass over ``records`` into the sinks; checks the types of the topics used."""
    topics: dict[str, str] = {}
    counts: Counter[str] = Counter()
    candidates: dict[str, JointStates] = {}
    ref = JointStates(joints, "position", log=False)
    cmd = JointStates(joints, "effort", pub=True)
    true = JointStates(joints, "position", log=False)
    effort = Effort(joints)
    state = State()
    trajectories = Collect(trajectory_decoder, trajectory_message)
    statuses = Collect(
        lambda data: cdr.deserialize(ifc.DIAGNOSTIC_ARRAY_TYPE, data), controller_status
    )
    sinks: dict[str, Any] = {
        TOPIC_REFERENCE: ref,
        TOPIC_COMMAND: cmd,
        TOPIC_TRUE: true,
        TOPIC_EFFORT: effort,
        TOPIC_STATE: state,
        TOPIC_TRAJECTORY: trajectories,
        TOPIC_DIAGNOSTICS: statuses,
    }
    for twin, topic in DRIVE_TWINS.items():  # (a bag has one set: the controller's or these)
        sinks[twin] = sinks[topic]

    try:
        for seq, (topic, type_name, log_ns, pub_ns, msg) in enumerate(records):
            if topic not in topics:
                topics[topic] = type_name
                want = EXPECTED_TYPES.get(topic)
                if want is not None and type_name != want:
                    raise ExtractError(
                        f"{name}: topic {topic} has unknown schema {type_name!r} (expected {want})"
                    )
                if topic not in sinks:
                    js = None
                    if type_name == JOINT_STATE:
                        js = candidates[topic] = JointStates(joints, "position")
                    sinks[topic] = js
            counts[topic] += 1
            if msg is None:
                continue
            sink = sinks[topic]
            if sink is None:
                continue
            if type(msg) is bytes:
                sink.push(seq, log_ns, pub_ns, msg)
            elif isinstance(msg, (bytearray, memoryview)):
                sink.push(seq, log_ns, pub_ns, bytes(msg))
            else:
                sink.add(log_ns, pub_ns, msg)
    except Exception:
        # A message that does not decode came before whatever stopped the loop.
        raise_first_error(name, _columns(sinks))
        raise
    raise_first_error(name, _columns(sinks))
    trajectories.flush()
    statuses.flush()
    return _Topics(
        topics, counts, candidates, ref, cmd, true, effort, state, trajectories, statuses
    )


def _columns(sinks: Mapping[str, Any]) -> list[Sink | None]:
    """The sinks whose decode errors stop the extraction (not the sparse trajectory topics:
    the run is analysed without them, with a note)."""
    return [x for x in sinks.values() if not isinstance(x, Collect)]


def _trajectories(
    got: _Topics,
    st: dict[str, FloatArray],
    st_stamp: IntArray | None,
    t0: int,
    s_log: IntArray,
    t_all: FloatArray,
    notes: list[str],
) -> list[Any]:
    """The accepted trajectories on the run's time base (:func:`accepted_windows`)."""
    for sink, what in ((got.trajectories, TOPIC_TRAJECTORY), (got.statuses, TOPIC_DIAGNOSTICS)):
        if sink.error is not None:
            notes.append(f"{what}: {sink.error[1]} (record {sink.error[0]}); read up to it")
    if not got.trajectories.items:
        return []
    law_to_run: Callable[[float], float] | None = None
    if st_stamp is not None and st_stamp.size and "t" in st:
        offset = (int(st_stamp[0]) - round(float(st["t"][0]) * 1e9) - t0) * 1e-9

        def law_to_run(x: float) -> float:
            return offset + x

    order = np.argsort(s_log, kind="stable")
    return accepted_windows(
        got.trajectories.items, got.statuses.items, law_to_run, s_log[order], t_all[order], notes
    )


def _samples(got: _Topics, name: str, notes: list[str]) -> tuple[str, JointStates]:
    """The topic that holds the samples (``/joint_states``, else the one JointState topic)."""
    candidates = got.candidates
    if not got.counts:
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
    return sample_topic, samples


def _segments(
    st: dict[str, FloatArray],
    st_stamp: IntArray | None,
    t0: int,
    t_all: FloatArray,
    names: tuple[str, str | None, str],
) -> tuple[list[Segment], str]:
    """Law segments and where the law came from: ``~/state``, else the label or the file
    name (``names``: run name, label, path)."""
    name, label, path = names
    t_end = float(t_all[-1])
    if st_stamp is not None and "law_id" in st and "switch_count" in st:
        return state_segments(st, st_stamp, t0, float(t_all[0]), t_end), "state"
    guess = law_from_name(label) if label else None
    law_source = "label"
    if guess is None:
        guess = law_from_name(Path(path).name if path else name)
        law_source = "file name"
    if guess is None:
        guess, law_source = (label or "unknown"), "none"
    return [Segment(0, guess, 0, float(t_all[0]), t_end)], law_source


def _torque(
    got: _Topics, s_log: IntArray, s_stamp: IntArray, t0: int, notes: list[str]
) -> tuple[FloatArray | None, FloatArray | None, str | None, LoopTiming | None]:
    """Torque commands on the run's time base: the stamped ``~/command`` (with the loop
    timing of a run over a transport), else the effort commands placed by receive time."""
    t_cmd: FloatArray | None = None
    tau: FloatArray | None = None
    tau_source: str | None = None
    timing: LoopTiming | None = None
    cmd, effort, counts = got.cmd, got.effort, got.counts
    if len(cmd) >= 2:
        c_stamp, c_log, c_pub, c_vals = cmd.arrays()
        t_cmd = (c_stamp - t0).astype(np.float64) * 1e-9
        tau = c_vals["effort"]
        twin = ifc.DRIVE_COMMAND.path
        tau_source = twin if counts[twin] and not counts[TOPIC_COMMAND] else TOPIC_COMMAND
        # Only a run that went over a transport (receive time != send time) has timing; an
        # offline-engine bag writes log time = publish time = the tick's sim time.
        if np.any(c_log != c_pub) and c_stamp.size >= 3:
            try:
                timing = loop_timing(c_pub, c_stamp, s_stamp)
            except MetricError as exc:
                notes.append(f"no loop timing: {exc}")
        del c_stamp, c_log, c_pub, c_vals
    elif len(effort) >= 2:
        t_cmd, tau = placed_effort(effort, s_log, s_stamp, t0)
        tau_source = TOPIC_EFFORT
        notes.append(f"torque from {TOPIC_EFFORT} placed by receive time")
    else:
        notes.append("no torque commands")
    return t_cmd, tau, tau_source, timing


def _saturation(
    st: dict[str, FloatArray], st_stamp: IntArray | None, t0: int
) -> tuple[FloatArray | None, BoolArray | None]:
    """Saturation flags from ``~/state``: tau differs from the unclipped tau_raw + bumpless."""
    need = ("tau1", "tau2", "tau_raw1", "tau_raw2", "bumpless1", "bumpless2")
    if st_stamp is None or not all(k in st for k in need):
        return None, None
    flags = np.empty((st_stamp.size, 2), dtype=np.bool_)
    for j in range(2):
        k = j + 1
        flags[:, j] = saturation_flags(st[f"tau{k}"], st[f"tau_raw{k}"], st[f"bumpless{k}"])
    t_sat, sat = strictly_increasing((st_stamp - t0).astype(np.float64) * 1e-9, flags)
    return t_sat, sat


def _monitor(
    st: dict[str, FloatArray], st_stamp: IntArray | None, t0: int
) -> tuple[FloatArray | None, FloatArray | None]:
    """The trajectory columns of ``~/state`` (``TRAJECTORY_STATE_LABELS``) on their times;
    None for a bag recorded before them."""
    if st_stamp is None or not all(k in st for k in ifc.TRAJECTORY_STATE_LABELS):
        return None, None
    cols = np.column_stack([st[k] for k in ifc.TRAJECTORY_STATE_LABELS])
    t, vals = strictly_increasing((st_stamp - t0).astype(np.float64) * 1e-9, cols)
    return t, vals


def extract_run(
    records: Iterable[Record],
    name: str,
    path: str = "",
    label: str | None = None,
    joints: tuple[str, str] = JOINTS,
    lost: str | None = None,
    trajectory_decoder: Callable[[bytes], Any] | None = None,
) -> Run:
    """Build a :class:`Run` from a record stream (see the module docstring).

    ``trajectory_decoder``: decodes raw ``~/joint_trajectory`` messages (from the bag's
    schema; without one, raw ones are left out with a note).

    Raises :class:`ExtractError` (one line) when the stream has no usable JointState topic,
    a topic the analysis reads has an unexpected type, or too few samples.
    """
    notes: list[str] = []
    got = _read(records, name, joints, trajectory_decoder)
    sample_topic, samples = _samples(got, name, notes)

    s_stamp, s_log, _, s_vals = samples.arrays()
    if s_stamp.size < 2:
        raise ExtractError(f"{name}: {sample_topic} has fewer than 2 distinct stamps")
    if s_stamp.size < len(samples):
        notes.append(f"{len(samples) - s_stamp.size} joint-state messages with repeated stamps")
    t0 = int(s_stamp[0])
    t_all = (s_stamp - t0).astype(np.float64) * 1e-9
    q_all = s_vals["position"]

    # ~/state: map each message to its sample stamp.
    st: dict[str, FloatArray] = {}
    st_stamp: IntArray | None = None
    state = got.state
    if len(state):
        st = {lab: floats(col) for lab, col in state.cols.items()}
        st_stamp = state_stamps(st, ints(state.log), s_log, s_stamp, notes)
        if st_stamp is None:
            notes.append("~/state has no usable time field; ignored")
            st = {}

    segments, law_source = _segments(st, st_stamp, t0, t_all, (name, label, path))

    # Reference on the sample stamps.
    q_d_all = reference_on_samples(got.ref, st, st_stamp, s_stamp, q_all, notes)
    have = np.all(np.isfinite(q_d_all), axis=1)
    t = t_all[have]
    q = q_all[have]
    q_d = q_d_all[have]
    del q_d_all
    e = q_d - q

    # True error.
    e_true: FloatArray | None = None
    if len(got.true) >= 2 and t.size:
        e_true = true_error(got.true, s_stamp[have], q_d, notes)
    del have

    t_cmd, tau, tau_source, timing = _torque(got, s_log, s_stamp, t0, notes)
    windows = _trajectories(got, st, st_stamp, t0, s_log, t_all, notes)
    del s_log
    t_sat, sat = _saturation(st, st_stamp, t0)
    t_monitor, monitor = _monitor(st, st_stamp, t0)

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
        topics=got.topics,
        counts=dict(got.counts),
        lost=lost,
        notes=notes,
        trajectories=windows,
        t_monitor=t_monitor,
        monitor=monitor,
    )
