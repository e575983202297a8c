"""extract_run on raw CDR records: the same Run, bit for bit, as on decoded messages."""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm2dof_control import bag
from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis import extract as ex
from arm2dof_control.bag import cdr
from arm2dof_control.core.laws import law_id
from arm2dof_control.ros_interface import STATE_LABELS

Record = tuple[str, str, int, int, Any]
T0 = 1_700_000_000_000_000_000
NAN = float("nan")


def assert_same_run(a: ex.Run, b: ex.Run) -> None:
    """Every field equal; arrays with the same dtype, shape and bytes (NaN included)."""
    for f in dataclasses.fields(ex.Run):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), f.name
            assert (x.dtype, x.shape) == (y.dtype, y.shape), f.name
            assert x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name


def decoded(records: list[Record]) -> list[Record]:
    """The records with each raw message decoded by cdr.deserialize."""
    return [(t, ty, lg, pb, cdr.deserialize(ty, m)) for t, ty, lg, pb, m in records]


_NONE = np.zeros(0)


def _js(stamp: int, names: tuple[str, ...], pos: tuple[float, ...], frame: str = "") -> Any:
    p = np.array(pos, dtype=np.float64)
    return cdr.JointState(cdr.Header(cdr.time_from_ns(stamp), frame), list(names), p, _NONE, p)


def _array(label: str, data: Any) -> Any:
    dims = [cdr.MultiArrayDimension(label, len(data), 1)]
    return cdr.Float64MultiArray(cdr.MultiArrayLayout(dims, 0), np.array(data, dtype=np.float64))


def with_gaps(data: bytes, type_name: str, fill: int) -> bytes:
    """``data`` with every alignment gap (a payload byte in no :func:`cdr.spans` span) set
    to ``fill``, as rclpy leaves them uninitialised."""
    buf = np.frombuffer(data, dtype=np.uint8).copy()
    gap = np.ones(buf.size, dtype=np.bool_)
    gap[:4] = False
    for _path, _kind, a, b in cdr.spans(type_name, data)[0]:
        gap[a:b] = False
    buf[gap] = fill
    return buf.tobytes()


def irregular(n: int, seed: int) -> list[Record]:
    """A stream that changes layout often: names and their order, sizes, NaN/Inf, frame ids,
    garbage in the alignment gaps, trailing padding, repeated and out-of-order stamps, and
    ``~/state`` rows of the wrong length; several thousand messages per topic (more than
    one parse block)."""
    rng = random.Random(seed)
    js, ma = ex.JOINT_STATE, ex.MULTI_ARRAY
    names = [("shoulder", "elbow"), ("elbow", "shoulder"), ("a", "b"), ("elbow", "x", "shoulder")]
    out: list[Record] = []

    def raw(msg: Any) -> bytes:
        data = with_gaps(cdr.serialize(msg), cdr.type_name_of(msg), rng.choice((0, 0, 0, 0x5A)))
        return data + bytes(rng.choice((0, 0, 0, 3, 8))) if rng.random() < 0.05 else data

    name_k = 0
    for k in range(n):
        if rng.random() < 0.002:
            name_k = rng.randrange(len(names))
        nm = names[name_k]
        stamp = T0 + k * 1_000_000 - (3_000_000 if rng.random() < 0.01 else 0)
        vals = tuple(math.sin(0.01 * k + j) for j in range(len(nm)))
        if rng.random() < 0.01:
            vals = tuple(rng.choice((NAN, math.inf, 1.0)) for _ in vals)
        if rng.random() < 0.005:
            vals = vals[:1]
        frame = "base" if rng.random() < 0.01 else ""
        log = stamp + 100_000 + rng.randrange(1000)
        out.append(
            (ex.TOPIC_JOINT_STATES, js, log, log - 50_000, raw(_js(stamp, nm, vals, frame)))
        )
        ref = tuple(v + 0.01 for v in vals)
        out.append((ex.TOPIC_REFERENCE, js, log + 1, log, raw(_js(stamp, nm, ref))))
        tau = (0.5 * vals[0] if math.isfinite(vals[0]) else 0.0, -0.2)
        if rng.random() < 0.01:
            tau = (NAN, 1.0)
        cmd = cdr.JointState(
            cdr.Header(cdr.time_from_ns(stamp), ""), [], _NONE, _NONE, np.array(tau)
        )
        out.append((ex.TOPIC_COMMAND, js, log + 2, log + 1, raw(cmd)))
        eff = _array("elbow,shoulder", tau[::-1])
        out.append((ex.TOPIC_EFFORT, ma, log + 2, log + 1, raw(eff)))
        row = dict.fromkeys(STATE_LABELS, 0.0)
        row.update(e1=0.01, e2=0.02, tau1=tau[0], tau_raw1=tau[0] * (1 + (k % 7 == 0)))
        row.update(law_id=float(law_id("smc" if k < n // 2 else "nismc")))
        row.update(switch_count=float(k >= n // 2), t=(stamp - T0 + 7_000_000) * 1e-9)
        row.update(trajectory=float(k % 6), path_violations=float(k // 10))
        data = [row[lab] for lab in STATE_LABELS]
        if rng.random() < 0.005:
            data = data[:-1]
        st = _array(",".join(STATE_LABELS), data)
        out.append((ex.TOPIC_STATE, ma, log + 3, log + 2, raw(st)))
        true = _js(stamp, nm, tuple(v - 0.001 for v in vals))
        out.append((ex.TOPIC_TRUE, js, log + 4, log, raw(true)))
    return out


def test_synthetic_bag_raw_equals_decoded(synth, tmp_path: Path) -> None:
    path = synth.write_run(tmp_path / "a.mcap", synth.Spec(switch_at=1.0, true_offset=0.001))
    with bag.BagReader(path) as reader:
        topics = list(reader.topics)
        run_raw = ex.extract_run(reader.messages(topics, raw=True), name="a")
        run_dec = ex.extract_run(reader.messages(topics), name="a")
    assert_same_run(run_raw, run_dec)
    assert run_raw.sat is not None and run_raw.e_true is not None and run_raw.timing is not None


@pytest.mark.parametrize("seed", [1, 2])
def test_irregular_stream_raw_equals_decoded(seed: int) -> None:
    recs = irregular(9000, seed)
    run_raw = ex.extract_run(recs, name="x")
    assert_same_run(run_raw, ex.extract_run(decoded(recs), name="x"))
    # The stream exercises rejections, reordering and two segments.
    assert run_raw.laws == ["smc", "nismc"]
    assert any("unusable" in n for n in run_raw.notes)
    assert any("repeated stamps" in n for n in run_raw.notes)


def test_mixed_raw_and_decoded_records_keep_their_order() -> None:
    recs = irregular(6000, 3)
    dec = decoded(recs)
    rng = random.Random(4)
    mixed = [r if rng.random() < 0.5 else d for r, d in zip(recs, dec, strict=True)]
    assert_same_run(ex.extract_run(mixed, name="x"), ex.extract_run(dec, name="x"))


def test_effort_topic_raw_equals_decoded() -> None:
    keep = (ex.TOPIC_JOINT_STATES, ex.TOPIC_EFFORT, ex.TOPIC_REFERENCE)
    recs = [r for r in irregular(5000, 5) if r[0] in keep]
    run = ex.extract_run(recs, name="x")
    assert_same_run(run, ex.extract_run(decoded(recs), name="x"))
    assert run.tau_source == ex.TOPIC_EFFORT


def _cut(data: bytes) -> bytes:
    return data[: len(data) - 9]  # inside the last float64 sequence


def test_the_earliest_undecodable_message_is_reported() -> None:
    recs = irregular(6000, 6)
    i_ref = next(i for i, r in enumerate(recs) if r[0] == ex.TOPIC_REFERENCE and i > 8000)
    i_js = next(i for i, r in enumerate(recs) if r[0] == ex.TOPIC_JOINT_STATES and i > 20000)
    for i in (i_ref, i_js):
        t, ty, lg, pb, m = recs[i]
        recs[i] = (t, ty, lg, pb, _cut(m))
    with pytest.raises(cdr.CdrError) as err:
        cdr.deserialize(ex.JOINT_STATE, recs[i_ref][4])
    text = f"x: cannot decode a {ex.JOINT_STATE} message: {err.value}"
    with pytest.raises(ex.ExtractError) as got:
        ex.extract_run(recs, name="x")
    assert str(got.value) == text


def test_a_later_failure_reports_an_earlier_undecodable_message() -> None:
    recs = irregular(200, 7)

    def stream() -> Iterator[Record]:
        yield from recs
        raise bag.BagError("chunk at offset 1234: CRC mismatch")  # as the reader would

    t, ty, lg, pb, m = recs[10]
    recs[10] = (t, ty, lg, pb, _cut(m))
    with pytest.raises(ex.ExtractError, match="cannot decode"):
        ex.extract_run(stream(), name="x")
    recs[10] = (t, ty, lg, pb, m)
    with pytest.raises(bag.BagError, match="CRC"):
        ex.extract_run(stream(), name="x")


def test_load_run_reports_an_undecodable_message_like_the_reader(tmp_path: Path) -> None:
    recs = irregular(300, 8)
    bad = next(i for i, r in enumerate(recs) if r[0] == ex.TOPIC_STATE and i > 500)
    path = tmp_path / "bad.mcap"
    with bag.BagWriter(path) as w:
        for i, (topic, ty, lg, pb, m) in enumerate(recs):
            w.add_topic(topic, ty)
            w.write(topic, _cut(m) if i == bad else m, lg, pb)
    with bag.BagReader(path) as reader, pytest.raises(bag.BagError) as err:
        for _ in reader.messages():
            pass
    with pytest.raises(ex.ExtractError) as got:
        ex.load_run(path)
    assert str(got.value) == f"bad: {err.value}"


@pytest.mark.parametrize("labelled", [True, False])
def test_a_bag_recorded_before_the_trajectory_columns_loads_the_same(
    synth, tmp_path: Path, labelled: bool
) -> None:
    # ~/state is read by label: a bag with only the step's 25 columns (labelled, or not
    # labelled at all) gives the same run, its trajectory columns absent (None).
    spec = synth.Spec(switch_at=1.0)
    evts = synth.events(spec)
    n_step = len(ifc.STEP_STATE_LABELS)
    new, old = [], []
    k = 0
    for log, pub, topic, msg in evts:
        row = msg
        if topic == ifc.STATE.path:
            data = list(msg["data"])
            assert len(data) == len(ifc.STATE_LABELS)
            data[n_step:] = [float(k % 6), float(k // 100)]
            k += 1
            row = {"layout": {"dim": [dict(msg["layout"]["dim"][0])], "data_offset": 0}}
            row["data"] = data
            label = ifc.layout_label(ifc.STEP_STATE_LABELS) if labelled else ""
            dim = {"label": label, "size": n_step, "stride": n_step}
            short = {"layout": {"dim": [dim], "data_offset": 0}, "data": data[:n_step]}
            old.append((log, pub, topic, short))
        else:
            old.append((log, pub, topic, msg))
        new.append((log, pub, topic, row))
    runs = {}
    for name, ev in (("new", new), ("old", old)):
        path = synth.write_bag(tmp_path / f"{name}.mcap", ev)
        with bag.BagReader(path) as reader:
            topics = list(reader.topics)
            raw = ex.extract_run(reader.messages(topics, raw=True), name="a")
            dec = ex.extract_run(reader.messages(topics), name="a")
        assert_same_run(raw, dec)
        runs[name] = raw
    got, before = runs["new"], runs["old"]
    assert before.t_monitor is None and before.monitor is None
    assert got.t_monitor is not None and got.monitor is not None
    np.testing.assert_array_equal(got.t_monitor, got.t_sat)
    assert set(got.monitor[:, 0]) == {float(x) for x in range(6)}
    assert got.monitor[-1, 1] > 0
    rest = dataclasses.replace(got, t_monitor=None, monitor=None)
    assert_same_run(rest, before)
    assert before.laws == ["smc", "hnismc"] and before.sat is not None
