"""The accepted trajectories of a run: the recorded ``~/joint_trajectory`` messages matched
with the controller's /diagnostics status, onto the run's time base.

The controller publishes its status at once on every acceptance, refusal and abort and on a
change of the tolerances (and every second), with the counts ``trajectories_accepted`` and
``trajectories_refused``, the tolerances in force (``path_tolerance``, ``goal_tolerance``,
``goal_time``) and the law time of the latest accepted trajectory's start
(``trajectory_t0``). :func:`accepted_windows` walks messages and statuses in log-time order:
each status's increase of the two counts is credit for the oldest messages not yet judged
(a message with points is accepted while only acceptances are owed, refused while only
refusals are; owed both at once, the messages taken are "unknown" and left out, with a
note). A message without points is an abort. An accepted trajectory starts at
``trajectory_t0`` of a status whose accepted count is its number (exact); without one, at
the sample time of the latest joint state logged before it (header stamp 0 = now, as the
controller takes it; noted). It ends at its last point or where the next accepted
trajectory or an abort takes over. The tolerances are those of the status that judged it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np

from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis.extract.run import FloatArray, IntArray
from arm2dof_control.analysis.metrics import TrajectoryWindow

#: The controller's status on /diagnostics (``<node name>: <what>``).
STATUS_PREFIX = f"{ifc.CONTROLLER_NODE}: "


@dataclass(frozen=True)
class TrajectoryMessage:
    """One recorded ``~/joint_trajectory`` message: log time, header stamp (ns) and each
    point's ``time_from_start`` (s; empty: an abort)."""

    log_ns: int
    stamp_ns: int
    times: tuple[float, ...]


@dataclass(frozen=True)
class ControllerStatus:
    """The trajectory part of one controller status on /diagnostics."""

    log_ns: int
    accepted: int
    refused: int
    t0: float | None
    path_tolerance: tuple[float, float]
    goal_tolerance: tuple[float, float]
    goal_time: float


def trajectory_message(log_ns: int, msg: Any) -> TrajectoryMessage:
    """The :class:`TrajectoryMessage` of a decoded ``JointTrajectory``."""
    st = msg.header.stamp
    times = tuple(
        (int(p.time_from_start.sec) * 1_000_000_000 + int(p.time_from_start.nanosec)) / 1e9
        for p in msg.points
    )
    return TrajectoryMessage(log_ns, int(st.sec) * 1_000_000_000 + int(st.nanosec), times)


def _pair(text: str) -> tuple[float, float] | None:
    parts = text.split(",")
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        return None
    return (vals[0], vals[1]) if len(vals) == 2 else None


def controller_status(log_ns: int, msg: Any) -> ControllerStatus | None:
    """The controller's trajectory status in a decoded ``DiagnosticArray`` (None if it holds
    none, or one without the trajectory keys)."""
    for status in msg.status:
        if not str(status.name).startswith(STATUS_PREFIX):
            continue
        kv = {str(k.key): str(k.value) for k in status.values}
        try:
            accepted = int(kv["trajectories_accepted"])
            refused = int(kv["trajectories_refused"])
            goal_time = float(kv["goal_time"])
        except (KeyError, ValueError):
            continue
        path = _pair(kv.get("path_tolerance", ""))
        goal = _pair(kv.get("goal_tolerance", ""))
        if path is None or goal is None:
            continue
        t0_text = kv.get("trajectory_t0", "")
        try:
            t0 = float(t0_text) if t0_text else None
        except ValueError:
            t0 = None
        return ControllerStatus(log_ns, accepted, refused, t0, path, goal, goal_time)
    return None


class Collect:
    """A sink (the interface of :class:`~arm2dof_control.analysis.extract.columns.Sink`)
    that keeps each message of a sparse topic, decoded at :meth:`flush` by ``decode``
    (raw bytes) and turned into an item by ``make(log_ns, message)`` (None: skipped)."""

    def __init__(
        self, decode: Callable[[bytes], Any] | None, make: Callable[[int, Any], Any | None]
    ) -> None:
        self.decode = decode
        self.make = make
        self.error: tuple[int, str] | None = None
        self.items: list[Any] = []
        self._raw: list[tuple[int, int, bytes]] = []

    def push(self, seq: int, log_ns: int, pub_ns: int, data: bytes) -> None:
        """Keep one raw message (record index ``seq``)."""
        self._raw.append((seq, log_ns, data))

    def add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        """Take one decoded message."""
        self.flush()
        item = self.make(log_ns, msg)
        if item is not None:
            self.items.append(item)

    def flush(self) -> None:
        """Decode the raw messages kept; the first that does not decode is the error (and
        the rest of the topic is dropped)."""
        raw, self._raw = self._raw, []
        if self.error is not None or not raw:
            return
        if self.decode is None:
            self.error = (raw[0][0], "no definition to decode the recorded trajectories")
            return
        for seq, log_ns, data in raw:
            try:
                item = self.make(log_ns, self.decode(data))
            except Exception as exc:  # a decode error of any kind: the topic stops here
                self.error = (seq, f"undecodable message: {exc}")
                return
            if item is not None:
                self.items.append(item)


def _time_at(log_ns: int, s_log: IntArray, s_t: FloatArray) -> float:
    """Run time of the latest sample logged at or before ``log_ns`` (the first sample's if
    none)."""
    i = int(np.searchsorted(s_log, log_ns, side="right")) - 1
    return float(s_t[max(i, 0)])


def accepted_windows(
    messages: Sequence[TrajectoryMessage],
    statuses: Sequence[ControllerStatus],
    law_to_run: Callable[[float], float] | None,
    s_log: IntArray,
    s_t: FloatArray,
    notes: list[str],
) -> list[TrajectoryWindow]:
    """The accepted trajectories (module docstring). ``law_to_run`` maps the controller's
    law time to run time (None: no ``~/state`` to tell); ``s_log``/``s_t`` are the log
    times (sorted) and run times of the joint-state samples."""
    events: list[tuple[int, int, Any]] = [(m.log_ns, 0, m) for m in messages]
    events += [(s.log_ns, 1, s) for s in statuses]
    events.sort(key=lambda ev: (ev[0], ev[1]))  # ties: the message first
    t0_of: dict[int, float] = {}
    for s in statuses:
        if s.t0 is not None and s.accepted not in t0_of:
            t0_of[s.accepted] = s.t0
    pending: deque[TrajectoryMessage] = deque()
    owed_a = owed_r = 0
    base: ControllerStatus | None = None
    number = 0  # the controller's count of the latest acceptance credited
    accepted: list[tuple[int, TrajectoryMessage, ControllerStatus]] = []
    aborts: list[tuple[int, float]] = []  # (log time, run time)
    unknown = 0
    last_status: ControllerStatus | None = None

    def settle(status: ControllerStatus) -> None:
        nonlocal owed_a, owed_r, number, unknown
        while pending and owed_a + owed_r:
            if owed_a and owed_r:
                take = min(len(pending), owed_a + owed_r)
                for _ in range(take):
                    pending.popleft()
                unknown += take
                number += owed_a
                owed_a = owed_r = 0
            elif owed_a:
                number += 1
                owed_a -= 1
                accepted.append((number, pending.popleft(), status))
            else:
                owed_r -= 1
                pending.popleft()

    for _log, kind, ev in events:
        if kind == 0:
            if not ev.times:
                aborts.append((ev.log_ns, _time_at(ev.log_ns, s_log, s_t)))
                continue
            pending.append(ev)
        else:
            if base is None:
                base = ev
                number = ev.accepted
                if pending:  # judged before this first status: its counts are their credit
                    owed_a, owed_r = ev.accepted, ev.refused
                    number = 0
            else:
                assert last_status is not None
                owed_a += max(ev.accepted - last_status.accepted, 0)
                owed_r += max(ev.refused - last_status.refused, 0)
            last_status = ev
        if last_status is not None:
            settle(last_status)
    if pending:
        notes.append(
            f"{len(pending)} recorded trajectories not judged by a recorded controller status"
        )
    if unknown:
        notes.append(
            f"{unknown} recorded trajectories of unknown acceptance (accepted and refused "
            "between two statuses)"
        )
    starts: list[float] = []
    estimated = 0
    for num, msg, _status in accepted:
        t0_law = t0_of.get(num)
        if t0_law is not None and law_to_run is not None:
            starts.append(law_to_run(t0_law))
        else:
            estimated += 1
            starts.append(_time_at(msg.log_ns, s_log, s_t))
    if estimated:
        notes.append(f"{estimated} trajectory starts estimated from their log time")
    out: list[TrajectoryWindow] = []
    for k, ((_num, msg, status), t0) in enumerate(zip(accepted, starts, strict=True)):
        later = [x for x in starts[k + 1 :] if x >= t0]
        later += [x for log, x in aborts if log > msg.log_ns and x >= t0]
        end = min(later) if later else None
        knots = (t0, *(t0 + x for x in msg.times))
        if not all(math.isfinite(x) for x in knots) or any(b <= a for a, b in pairwise(knots)):
            notes.append(f"trajectory {k}: point times not increasing; left out")
            continue
        out.append(
            TrajectoryWindow(
                k,
                knots,
                end,
                status.path_tolerance,
                status.goal_tolerance,
                status.goal_time,
            )
        )
    return out
