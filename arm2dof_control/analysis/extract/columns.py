"""Block parsing of raw CDR messages into compact columns, one sink per topic: only the
stamps and the used values are read, with the result bit for bit that of decoding each
message with :func:`cdr.deserialize` (including the error for the first message that does
not decode)."""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from arm2dof_control.analysis.extract.run import (
    JOINT_STATE,
    MULTI_ARRAY,
    ExtractError,
    FloatArray,
    IntArray,
)
from arm2dof_control.bag import cdr
from arm2dof_control.ros_interface import (
    STATE_LABELS,
    STEP_STATE_LABELS,
    TRAJECTORY_STATE_LABELS,
)

#: Raw messages a topic buffers before they are parsed together (bounds the buffer).
_BLOCK = 4096
#: ``~/state`` columns the analysis uses (the others are not kept).
_STATE_FIELDS = frozenset(
    {"t", "law_id", "switch_count", "e1", "e2", "tau1", "tau2"}
    | {"tau_raw1", "tau_raw2", "bumpless1", "bumpless2"}
    | set(TRAJECTORY_STATE_LABELS)
)
_STAMP_PATHS = ("header.stamp.sec", "header.stamp.nanosec")
_Rows = npt.NDArray[np.uint8]


def _column(rows: _Rows, offset: int, dtype: str) -> npt.NDArray[Any]:
    """The little-endian ``dtype`` value at byte ``offset`` of every row."""
    size = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, offset : offset + size]).view(dtype)[:, 0]


def _f64(rows: _Rows, offset: int) -> FloatArray:
    return np.asarray(_column(rows, offset, "<f8"), dtype=np.float64)


def _stamps(rows: _Rows, at: dict[str, int]) -> IntArray:
    """``header.stamp`` of every JointState row in integer ns (sec * 1e9 + nanosec), its
    fields at the offsets ``at`` (by span path)."""
    sec = _column(rows, at[_STAMP_PATHS[0]], "<i4").astype(np.int64)
    nsec = _column(rows, at[_STAMP_PATHS[1]], "<u4").astype(np.int64)
    return np.asarray(sec * 1_000_000_000 + nsec, dtype=np.int64)


class Sink:
    """One topic's messages: decoded ones through ``add``, raw CDR through ``push``.

    Raw messages are buffered and parsed in blocks: a run of messages whose bytes equal a
    template's everywhere except the stamp, the float64 values and the alignment gaps
    decodes like the template (same names, sizes and layout; validity depends only on
    those bytes), so the template is decoded with :func:`cdr.deserialize` and the values
    of the whole run are read at the template's offsets with numpy. A message that does
    not match becomes the next template. A template that does not decode is recorded in
    ``error`` (with its record index) and the topic stops. This is for speed: 5x faster
    than decoding every message (docs/architecture.md, "Speed").
    """

    def __init__(self, type_name: str) -> None:
        self.type_name = type_name
        self.error: tuple[int, str] | None = None
        self._data: list[bytes] = []
        self._log = array("q")
        self._pub = array("q")
        self._seq = array("q")
        self._size = -1
        self._cols: IntArray = np.zeros(0, dtype=np.int64)
        self._want: _Rows = np.zeros(0, dtype=np.uint8)
        self._stamp_at: dict[str, int] = {}

    def push(self, seq: int, log_ns: int, pub_ns: int, data: bytes) -> None:
        """Buffer one raw message (record index ``seq``)."""
        buf = self._data
        buf.append(data)
        self._log.append(log_ns)
        self._pub.append(pub_ns)
        self._seq.append(seq)
        if len(buf) >= _BLOCK:
            self.flush()

    def add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        """Take one decoded message (after any buffered raw ones)."""
        if self._data:
            self.flush()
        if self.error is None:
            self._add(log_ns, pub_ns, msg)

    def flush(self) -> None:
        """Parse the buffered raw messages."""
        data, log, pub, seq = self._data, self._log, self._pub, self._seq
        self._data, self._log, self._pub, self._seq = [], array("q"), array("q"), array("q")
        logs = np.frombuffer(log, dtype=np.int64) if log else np.zeros(0, np.int64)
        pubs = np.frombuffer(pub, dtype=np.int64) if pub else np.zeros(0, np.int64)
        i, k = 0, len(data)
        window = k
        while i < k and self.error is None:
            if self._match(data[i : i + 1]).shape[0] == 0:
                try:
                    self._template(data[i])
                except cdr.CdrError as exc:
                    self.error = (seq[i], f"cannot decode a {self.type_name} message: {exc}")
                    break
                window = 64
            while i < k:
                hi = min(k, i + window)
                rows = self._match(data[i:hi])
                m = rows.shape[0]
                self._rows(rows, logs[i : i + m], pubs[i : i + m])
                i += m
                if i < hi:
                    break
                window = min(4 * window, _BLOCK)

    def _match(self, data: list[bytes]) -> _Rows:
        """Rows of the longest prefix of ``data`` that matches the template."""
        size = self._size
        lens = list(map(len, data))
        n = len(lens)
        if lens.count(size) != n:
            n = next(j for j, x in enumerate(lens) if x != size)
        rows = np.frombuffer(b"".join(data[:n]), dtype=np.uint8).reshape(n, max(size, 0))
        bad = np.flatnonzero(np.any(rows[:, self._cols] != self._want, axis=1))
        return rows[: bad[0]] if bad.size else rows

    def _template(self, data: bytes) -> None:
        msg = cdr.deserialize(self.type_name, data)
        spans, _end = cdr.spans(self.type_name, data)
        fixed = np.zeros(len(data), dtype=np.bool_)
        fixed[:2] = True  # the encapsulation's representation id
        floats: dict[str, int] = {}
        self._stamp_at = {}
        for path, kind, start, end in spans:
            if kind == "float64[]":
                floats[path] = start
            elif path in _STAMP_PATHS:
                self._stamp_at[path] = start
            else:
                fixed[start:end] = True
        self._size = len(data)
        self._cols = np.flatnonzero(fixed)
        self._want = np.frombuffer(data, dtype=np.uint8)[self._cols]
        self._use(msg, floats)

    def _add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        raise NotImplementedError

    def _use(self, msg: Any, floats: dict[str, int]) -> None:
        """Prepare for rows like ``msg`` (its float64[] fields start at ``floats``)."""
        raise NotImplementedError

    def _rows(self, rows: _Rows, log: IntArray, pub: IntArray) -> None:
        """Take raw messages that match the current template."""
        raise NotImplementedError


class JointStates(Sink):
    """Accumulates JointState messages reordered to the analysis joints (stamp, two values,
    and the log/publish times if ``log``/``pub``)."""

    def __init__(
        self, joints: tuple[str, str], field_name: str, log: bool = True, pub: bool = False
    ) -> None:
        super().__init__(JOINT_STATE)
        self.joints = joints
        self.field = field_name
        self.keep_log = log
        self.keep_pub = pub
        self.taken = 0
        self.stamp = array("q")
        self.log = array("q")
        self.pub = array("q")
        self.a = array("d")
        self.b = array("d")
        self.rejected = 0
        self.other_names: tuple[str, ...] | None = None
        self._order: dict[tuple[str, ...], tuple[int, int] | None] = {}
        self._last_names: Any = None
        self._last_idx: tuple[int, int] | None = None
        self._at: tuple[int, int] | None = None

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

    def _lookup(self, msg: Any) -> tuple[Sequence[float], tuple[int, int] | None]:
        seq = getattr(msg, self.field)
        names = msg.name
        if names != self._last_names:  # the same names message after message: one lookup
            self._last_idx = self._index(tuple(names), len(seq))
            self._last_names = names
        idx = self._last_idx
        if idx is None or len(seq) <= max(idx):
            return seq, None
        return seq, idx

    def _add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        """Append one message's two joint values (rejects wrong names, sizes, NaN/Inf)."""
        seq, idx = self._lookup(msg)
        if idx is None:
            self.rejected += 1
            return
        a, b = float(seq[idx[0]]), float(seq[idx[1]])
        if not (math.isfinite(a) and math.isfinite(b)):
            self.rejected += 1
            return
        st = msg.header.stamp
        self.stamp.append(st.sec * 1_000_000_000 + st.nanosec)
        if self.keep_log:
            self.log.append(log_ns)
        if self.keep_pub:
            self.pub.append(pub_ns)
        self.a.append(a)
        self.b.append(b)

    def _use(self, msg: Any, floats: dict[str, int]) -> None:
        _seq, idx = self._lookup(msg)
        off = floats[self.field]
        self._at = None if idx is None else (off + 8 * idx[0], off + 8 * idx[1])

    def _rows(self, rows: _Rows, log: IntArray, pub: IntArray) -> None:
        if self._at is None:
            self.rejected += rows.shape[0]
            return
        a, b = _f64(rows, self._at[0]), _f64(rows, self._at[1])
        ok = np.isfinite(a) & np.isfinite(b)
        stamp = _stamps(rows, self._stamp_at)
        if not np.all(ok):
            self.rejected += int(ok.size - np.count_nonzero(ok))
            a, b, stamp, log, pub = a[ok], b[ok], stamp[ok], log[ok], pub[ok]
        self.stamp.frombytes(stamp.tobytes())
        if self.keep_log:
            self.log.frombytes(log.tobytes())
        if self.keep_pub:
            self.pub.frombytes(pub.tobytes())
        self.a.frombytes(a.tobytes())
        self.b.frombytes(b.tobytes())

    def __len__(self) -> int:
        """Messages accepted."""
        return len(self.stamp) + self.taken

    def arrays(self) -> tuple[IntArray, IntArray, IntArray, dict[str, FloatArray]]:
        """Sorted by stamp, duplicate stamps dropped (first kept); log/publish times empty
        unless kept. Call once, after the last message: the buffers are released."""
        st = ints(self.stamp)
        order = np.argsort(st, kind="stable")
        st = st[order]
        keep = np.ones(st.size, dtype=np.bool_)
        keep[1:] = np.diff(st) > 0
        sel = order[keep]
        vals = {self.field: np.column_stack([floats(self.a), floats(self.b)])[sel]}
        log = ints(self.log)[sel] if self.keep_log else np.zeros(0, dtype=np.int64)
        pub = ints(self.pub)[sel] if self.keep_pub else np.zeros(0, dtype=np.int64)
        self.taken += len(self.stamp)
        self.stamp, self.log, self.pub = array("q"), array("q"), array("q")
        self.a, self.b = array("d"), array("d")
        return st[keep], log, pub, vals


def ints(values: array[int]) -> IntArray:
    return np.frombuffer(values, dtype=np.int64) if values else np.zeros(0, dtype=np.int64)


def floats(values: array[float]) -> FloatArray:
    return np.frombuffer(values, dtype=np.float64) if values else np.zeros(0, np.float64)


class Effort(Sink):
    """Accumulates ``/effort_controller/commands`` (receive time, two joint values)."""

    def __init__(self, joints: tuple[str, str]) -> None:
        super().__init__(MULTI_ARRAY)
        self.joints = joints
        self.order: tuple[int, int] | None = None
        self.log = array("q")
        self.a = array("d")
        self.b = array("d")
        self._at: tuple[int, int] | None = None

    def _set_order(self, msg: Any) -> tuple[int, int]:
        if self.order is None:  # the first message's labels decide
            names = _dim_labels(msg)
            self.order = (0, 1)
            if self.joints[0] in names and self.joints[1] in names:
                self.order = (names.index(self.joints[0]), names.index(self.joints[1]))
        return self.order

    def _add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        i0, i1 = self._set_order(msg)
        data: Sequence[float] = msg.data
        if len(data) > max(i0, i1) and math.isfinite(data[i0]) and math.isfinite(data[i1]):
            self.log.append(log_ns)
            self.a.append(float(data[i0]))
            self.b.append(float(data[i1]))

    def _use(self, msg: Any, floats: dict[str, int]) -> None:
        i0, i1 = self._set_order(msg)
        off = floats["data"]
        self._at = (off + 8 * i0, off + 8 * i1) if len(msg.data) > max(i0, i1) else None

    def _rows(self, rows: _Rows, log: IntArray, pub: IntArray) -> None:
        if self._at is None:
            return
        a, b = _f64(rows, self._at[0]), _f64(rows, self._at[1])
        ok = np.isfinite(a) & np.isfinite(b)
        self.log.frombytes(log[ok].tobytes())
        self.a.frombytes(a[ok].tobytes())
        self.b.frombytes(b[ok].tobytes())

    def __len__(self) -> int:
        return len(self.log)


class State(Sink):
    """Accumulates the used columns of ``~/state`` rows of the expected length."""

    def __init__(self) -> None:
        super().__init__(MULTI_ARRAY)
        self.labels: tuple[str, ...] | None = None
        self.index: dict[str, int] = {}
        self.log = array("q")
        self.cols: dict[str, array[float]] = {}
        self._off: int | None = None

    def _set_labels(self, msg: Any) -> tuple[str, ...]:
        if self.labels is None:  # the first message's labels decide
            self.labels = _state_labels(msg)
            # the last column of a repeated label wins, as in a dict of all columns
            self.index = {lab: i for i, lab in enumerate(self.labels) if lab in _STATE_FIELDS}
            self.cols = {lab: array("d") for lab in self.index}
        return self.labels

    def _add(self, log_ns: int, pub_ns: int, msg: Any) -> None:
        labels = self._set_labels(msg)
        row = msg.data
        if len(row) == len(labels):
            self.log.append(log_ns)
            for lab, i in self.index.items():
                self.cols[lab].append(row[i])

    def _use(self, msg: Any, floats: dict[str, int]) -> None:
        labels = self._set_labels(msg)
        self._off = floats["data"] if len(msg.data) == len(labels) else None

    def _rows(self, rows: _Rows, log: IntArray, pub: IntArray) -> None:
        if self._off is None:
            return
        self.log.frombytes(log.tobytes())
        for lab, i in self.index.items():
            self.cols[lab].frombytes(_f64(rows, self._off + 8 * i).tobytes())

    def __len__(self) -> int:
        return len(self.log)


def _dim_labels(msg: Any) -> tuple[str, ...]:
    """Comma-separated labels of ``layout.dim[0]`` (empty if none)."""
    dims = msg.layout.dim
    if not dims:
        return ()
    return tuple(s.strip() for s in str(dims[0].label).split(",") if s.strip())


def _state_labels(msg: Any) -> tuple[str, ...]:
    """The message's labels; unlabelled: ``STATE_LABELS``, or the step's alone for a row of
    their length (recorded before the trajectory columns)."""
    dims = msg.layout.dim
    if dims:
        label = str(dims[0].label)
        labels = tuple(s.strip() for s in label.split(","))
        if len(labels) > 1:
            return labels
    return STEP_STATE_LABELS if len(msg.data) == len(STEP_STATE_LABELS) else STATE_LABELS


def raise_first_error(name: str, sinks: Iterable[Sink | None]) -> None:
    """Parse what the sinks buffered; raise the error of the earliest undecodable message."""
    errors = []
    for sink in sinks:
        if sink is not None:
            sink.flush()
            if sink.error is not None:
                errors.append(sink.error)
    if errors:
        raise ExtractError(f"{name}: {min(errors)[1]}")
