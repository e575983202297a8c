"""bag.py: rosbag2-compatible MCAP writer and reader, checked against rosbags and mcap."""

from __future__ import annotations

import math
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path
from typing import Any

import pytest

from arm2dof_control import bag, cdr

DATA = Path(__file__).resolve().parents[1] / "data"
REPO = Path(__file__).resolve().parents[2]
T0 = 1_734_000_000_000_000_000  # a realistic epoch time, ns


def _js(k: int, t_ns: int) -> cdr.JointState:
    return cdr.JointState(
        cdr.Header(cdr.Time.from_ns(t_ns), "base" if k % 3 else ""),
        ("shoulder", "elbow"),
        (math.sin(k * 1e-3), -0.5 * k),
        (0.1 * k, math.pi),
        () if k % 2 else (1e-9 * k, -2.0),
    )


def _sample_stream(n: int, seed: int = 1) -> list[tuple[str, Any, int, int]]:
    """(topic, message, log time, publish time): 1 kHz state, 800 Hz commands, 1 Hz
    diagnostics, clock; log times jitter so some arrive out of order."""
    rng = random.Random(seed)
    out: list[tuple[str, Any, int, int]] = []
    for k in range(n):
        t = T0 + k * 1_000_000
        jitter = rng.randint(-300_000, 300_000)
        out.append(("/joint_states", _js(k, t), t + 200_000 + jitter, t))
        if k % 5 != 4:
            cmd = cdr.Float64MultiArray(
                cdr.MultiArrayLayout((cdr.MultiArrayDimension("joints", 2, 2),), 0),
                (rng.uniform(-3, 3), rng.uniform(-3, 3)),
            )
            out.append(("/effort_controller/commands", cmd, t + 400_000, t + 350_000))
        if k % 250 == 0:
            st = cdr.DiagnosticStatus(
                cdr.DiagnosticStatus.WARN if k % 500 else cdr.DiagnosticStatus.OK,
                "arm2dof_controller: loop",
                "ok",
                "arm2dof",
                (cdr.KeyValue("law", "nismc"), cdr.KeyValue("overruns", str(k))),
            )
            out.append(
                (
                    "/diagnostics",
                    cdr.DiagnosticArray(cdr.Header(cdr.Time.from_ns(t)), (st,)),
                    t + 1,
                    t,
                )
            )
        out.append(("/clock", cdr.Clock(cdr.Time.from_ns(t)), t, t))
    return out


def from_object(type_name: str, obj: Any) -> Any:
    """A cdr.py dataclass from any object with the ROS field names (rosbags, mcap_ros2)."""
    type_name = cdr.normalize_type_name(type_name)
    layout = dict(cdr._LAYOUT[type_name])
    values = []
    for name, kind in layout.items():
        v = getattr(obj, name)
        if kind in cdr.MESSAGE_TYPES:
            v = from_object(kind, v)
        elif kind.endswith("[]") and kind[:-2] in cdr.MESSAGE_TYPES:
            v = tuple(from_object(kind[:-2], x) for x in v)
        elif kind == "float64[]":
            v = tuple(float(x) for x in v)
        elif kind == "string[]":
            v = tuple(v)
        elif kind != "string":
            v = int.from_bytes(v) if isinstance(v, bytes) else int(v)
        values.append(v)
    return cdr.MESSAGE_TYPES[type_name](*values)


def _write(path: Path, stream: list[tuple[str, Any, int, int]], **kw: Any) -> None:
    with bag.BagWriter(path, **kw) as w:
        for topic, msg, log, pub in stream:
            w.write_message(topic, msg, log, pub)


def _sorted_stream(stream: list[tuple[str, Any, int, int]]) -> list[tuple[str, Any, int, int]]:
    return sorted(stream, key=lambda r: r[2])  # stable: ties keep write order


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_round_trip_through_ours_rosbags_and_mcap(tmp_path: Path, compression: str) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    path = tmp_path / "run.mcap"
    stream = _sample_stream(3000)
    _write(path, stream, compression=compression, chunk_size=16 * 1024)
    expected = _sorted_stream(stream)

    with bag.read_bag(path) as r:
        assert r.truncated is None
        got = list(r.messages())
    assert [(m.topic, m.message, m.log_time_ns, m.publish_time_ns) for m in got] == expected

    with AnyReader([path]) as ar:
        rb = [
            (c.topic, t, from_object(c.msgtype, ar.deserialize(raw, c.msgtype)))
            for c, t, raw in ar.messages()
        ]
    assert sorted(rb, key=lambda x: (x[1], x[0])) == sorted(
        [(t, log, m) for t, m, log, _ in stream], key=lambda x: (x[1], x[0])
    )

    ch_types = {t: cdr.type_name_of(m) for t, m, _l, _p in stream}
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        mc = [
            (ch.topic, m.log_time, m.publish_time, from_object(ch_types[ch.topic], dec))
            for _sc, ch, m, dec in reader.iter_decoded_messages(log_time_order=True)
        ]
    assert sorted(mc, key=lambda x: (x[1], x[0])) == sorted(
        [(t, log, pub, m) for t, m, log, pub in stream], key=lambda x: (x[1], x[0])
    )


def test_chunks_are_bounded_by_size_and_log_time(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "b.mcap"
    stream = _sample_stream(4000)
    _write(path, stream, chunk_size=8 * 1024, chunk_duration_ns=250_000_000)
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunks = summary.chunk_indexes
    assert len(chunks) > 10
    biggest = max(len(cdr.serialize(m)) for _t, m, _l, _p in stream) + 31
    for c in chunks:
        assert c.message_end_time - c.message_start_time < 250_000_000
        assert c.uncompressed_size < 8 * 1024 + biggest
    # Only the time bound: 4 s of data -> at least 16 chunks of < 250 ms each.
    path2 = tmp_path / "t.mcap"
    _write(path2, stream, chunk_duration_ns=250_000_000)
    with path2.open("rb") as fh:
        s2 = make_reader(fh).get_summary()
    assert s2 is not None
    assert len(s2.chunk_indexes) >= 16
    assert all(c.message_end_time - c.message_start_time < 250_000_000 for c in s2.chunk_indexes)


def test_rosbag2_layout_metadata_and_info(tmp_path: Path) -> None:
    yaml = pytest.importorskip("yaml")
    from mcap.reader import make_reader

    path = tmp_path / "run.mcap"
    stream = _sample_stream(1200)
    _write(path, stream)
    with path.open("rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        metas = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert summary is not None
    assert header.profile == "ros2"
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    for ch in summary.channels.values():
        profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert profiles[0]["reliability"] == "reliable"
        assert profiles[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
    assert len(metas) == 2  # at open and at close, as rosbag2 writes them
    from mcap.stream_reader import StreamReader

    with path.open("rb") as fh:  # every record parses and every chunk CRC checks
        kinds = [type(r).__name__ for r in StreamReader(fh, validate_crcs=True).records]
    assert kinds[0] == "Header" and kinds[-1] == "Footer" and "DataEnd" in kinds
    raw = path.read_bytes()
    summary_start, _offsets, crc = struct.unpack_from("<QQI", raw, len(raw) - 37 + 9)
    assert crc == zlib.crc32(raw[summary_start : len(raw) - 12])
    final = yaml.safe_load(metas[-1].metadata["serialized_metadata"])
    counts: dict[str, int] = {}
    for topic, *_ in stream:
        counts[topic] = counts.get(topic, 0) + 1
    logs = [r[2] for r in stream]
    assert final["version"] == 9
    assert final["storage_identifier"] == "mcap"
    assert final["message_count"] == len(stream)
    assert final["duration"]["nanoseconds"] == max(logs) - min(logs)
    assert final["starting_time"]["nanoseconds_since_epoch"] == min(logs)
    assert final["relative_file_paths"] == ["run.mcap"]
    assert {
        t["topic_metadata"]["name"]: t["message_count"] for t in final["topics_with_message_count"]
    } == counts
    qos = final["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert qos[0]["history"] == "unknown"
    first = yaml.safe_load(metas[0].metadata["serialized_metadata"])
    assert first["message_count"] == 0

    with bag.read_bag(path) as r:
        assert {t: i.message_count for t, i in r.topics.items()} == counts
        assert r.message_count == len(stream)
        assert r.duration_ns == max(logs) - min(logs)
        assert r.start_ns == min(logs)
        assert r.profile == "ros2"
        assert "version: 9" in r.metadata_yaml
        text = r.info()
    assert f"Messages:          {len(stream)}" in text
    assert "Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 1200" in text


def test_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(bag.BagError, match="refusing to overwrite"):
        bag.BagWriter(path)
    assert path.read_bytes() == b"precious"
    _write(tmp_path / "y.mcap", _sample_stream(10))
    before = (tmp_path / "y.mcap").read_bytes()
    with pytest.raises(bag.BagError, match="refusing to overwrite"):
        bag.BagWriter(tmp_path / "y.mcap")
    assert (tmp_path / "y.mcap").read_bytes() == before


def _chunk_entries(data: bytes, chunk: Any, topics: dict[int, str]) -> list[tuple[str, int]]:
    """(topic, log time) of every message of a chunk, from its message index records."""
    out = []
    for cid, off in chunk.message_index_offsets.items():
        (n,) = struct.unpack_from("<I", data, off + 11)
        flat = struct.unpack_from(f"<{n // 8}Q", data, off + 15)
        out += [(topics[cid], t) for t in flat[0::2]]
    return out


def test_truncated_file_reads_up_to_the_last_complete_chunk(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    full = tmp_path / "full.mcap"
    stream = _sample_stream(2000)
    _write(full, stream, chunk_size=8 * 1024)
    data = full.read_bytes()
    with full.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    by_key = {(t, log, pub): m for t, m, log, pub in stream}
    rng = random.Random(5)
    ends = [c.chunk_start_offset + c.chunk_length for c in chunks]
    cuts = [e + d for e in ends[:5] for d in (-1, 0, 1)] + [ends[-1] + 40]
    cuts += [rng.randrange(chunks[0].chunk_start_offset, len(data)) for _ in range(10)]
    for cut in cuts:
        torn = tmp_path / f"cut{cut}.mcap"
        torn.write_bytes(data[:cut])
        complete = [c for c, e in zip(chunks, ends, strict=True) if e <= cut]
        with bag.read_bag(torn, allow_empty=True) as r:
            got = list(r.messages())
            cut_info = r.truncated
        assert cut_info is not None
        assert cut_info.file_size == cut
        assert cut_info.lost_bytes == cut - cut_info.intact_bytes
        if complete:
            assert (
                cut_info.intact_bytes
                >= complete[-1].chunk_start_offset + complete[-1].chunk_length
            )
        expected = sorted(e for c in complete for e in _chunk_entries(data, c, topics))
        assert sorted((m.topic, m.log_time_ns) for m in got) == expected, cut
        for m in got:
            assert by_key[(m.topic, m.log_time_ns, m.publish_time_ns)] == m.message
        assert all(got[i].log_time_ns <= got[i + 1].log_time_ns for i in range(len(got) - 1))
        if cut < ends[-1] and cut not in ends:
            # Torn inside a chunk: the decompressible prefix is counted, never more than
            # the chunk holds.
            nxt = next(c for c, e in zip(chunks, ends, strict=True) if e > cut)
            if cut_info.torn_chunk_messages is not None and cut > nxt.chunk_start_offset:
                assert cut_info.torn_chunk_messages <= len(_chunk_entries(data, nxt, topics))


def test_truncated_rosbag2_file_with_schemas_inside_chunks(tmp_path: Path) -> None:
    src = DATA / "rosbag2_topics_and_services.mcap"
    data = src.read_bytes()
    with bag.read_bag(src) as r:
        n_full = r.message_count
        raw_full = [(m.topic, m.log_time_ns, m.message) for m in r.messages(raw=True)]
    # Cutting the footer and summary off leaves the single complete chunk.
    with bag.read_bag(src) as r:
        pass
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(data[: len(data) - 100])
    with bag.read_bag(torn) as r:
        assert r.truncated is not None
        assert r.message_count == n_full
        assert [(m.topic, m.log_time_ns, m.message) for m in r.messages(raw=True)] == raw_full
        assert set(r.topics) >= {"/test_topic1", "/test_topic2"}


_KILL_CHILD = """
import sys, time
from arm2dof_control import bag, cdr
w = bag.BagWriter(sys.argv[1], chunk_duration_ns=100_000_000)
k = 0
while True:
    t = time.time_ns()
    w.write_message("/joint_states", cdr.JointState(cdr.Header(cdr.Time.from_ns(t)), ("a",),
                    (float(k),), (), ()), t)
    print(k, t, flush=True)
    k += 1
    time.sleep(0.0005)
"""


def test_sigkill_mid_write_loses_at_most_the_open_chunk(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILL_CHILD, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    reported: list[tuple[int, int]] = []
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            k, t = map(int, line.split())
            reported.append((k, t))
            if t - reported[0][1] > 700_000_000:  # about 7 chunks of 100 ms
                break
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert len(reported) > 100, "child did not run"
    with bag.read_bag(path) as r:
        got = [int(m.message.position[0]) for m in r.messages()]
        cut = r.truncated
    assert cut is not None
    assert got == list(range(len(got)))  # a gap-free prefix of what was written
    last_k, last_t = reported[-1]
    # Every message older than one chunk duration before the last reported write was in a
    # closed, flushed chunk.
    assert len(got) >= sum(1 for _k, t in reported if t < last_t - 100_000_000)
    lost = last_k + 1 - len(got)
    assert 0 <= lost <= sum(1 for _k, t in reported if t >= last_t - 100_000_000) + 1
    print(f"SIGKILL: {lost} of {last_k + 1}+ messages lost, {cut.lost_bytes} bytes torn")


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(bag.BagError, match="no such bag"):
        bag.read_bag(tmp_path / "missing.mcap")
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a bag\n")
    with pytest.raises(bag.BagError, match="not an MCAP"):
        bag.read_bag(text)
    (tmp_path / "zero.mcap").write_bytes(b"")
    with pytest.raises(bag.BagError, match="not an MCAP"):
        bag.read_bag(tmp_path / "zero.mcap")
    empty = tmp_path / "empty.mcap"
    with bag.BagWriter(empty) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    with pytest.raises(bag.BagError, match="no messages"):
        bag.read_bag(empty)
    with bag.read_bag(empty, allow_empty=True) as r:
        assert r.topics["/joint_states"].message_count == 0
        assert list(r.messages()) == []
    (tmp_path / "folder").mkdir()
    with pytest.raises(bag.BagError, match=r"no \.mcap file"):
        bag.read_bag(tmp_path / "folder")
    with bag.read_bag(DATA / "rosbag2_topics_and_services.mcap") as r:
        assert not r.topics["/test_topic1"].decodable
        with pytest.raises(bag.BagError, match="unknown schema"):
            list(r.messages(["/test_topic1"]))
        with pytest.raises(bag.BagError, match="no topic"):
            list(r.messages(["/nope"]))
        assert len(list(r.messages(["/test_topic1"], raw=True))) == 1
        assert list(r.messages()) == []  # nothing decodable, nothing decoded


def test_writer_api_errors_and_flush(tmp_path: Path) -> None:
    w = bag.BagWriter(tmp_path / "w.mcap", chunk_duration_ns=1_000_000)
    cid = w.add_topic("/clock", "rosgraph_msgs/Clock")
    assert w.add_topic("/clock", "rosgraph_msgs/msg/Clock") == cid
    with pytest.raises(bag.BagError, match="already has type"):
        w.add_topic("/clock", "sensor_msgs/msg/JointState")
    with pytest.raises(bag.BagError, match="unknown topic"):
        w.write("/nope", b"", 0)
    with pytest.raises(bag.BagError, match="no message definition"):
        w.add_topic("/s", "std_msgs/msg/NoSuchType")
    w.write(cid, cdr.serialize(cdr.Clock(cdr.Time(1, 0))), 1_000_000_000)
    assert not w.flush_due(1_000_500_000)
    assert w.flush_due(1_001_000_000)
    assert w.chunk_count == 1
    w.close()
    w.close()  # idempotent
    with pytest.raises(bag.BagError, match="closed"):
        w.write(cid, b"", 0)


def test_context_manager_finalises_on_exception(tmp_path: Path) -> None:
    path = tmp_path / "e.mcap"
    with pytest.raises(RuntimeError), bag.BagWriter(path) as w:
        w.write_message("/clock", cdr.Clock(cdr.Time(3, 4)), 5)
        raise RuntimeError("boom")
    with bag.read_bag(path) as r:
        assert r.truncated is None
        assert [m.message for m in r.messages()] == [cdr.Clock(cdr.Time(3, 4))]


def test_rosbag2_bare_file_and_folder_match_rosbags(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    # rosbags' plain Reader (AnyReader cannot parse the service-event schema of the first).
    for src in (DATA / "rosbag2_topics_and_services.mcap", DATA / "rosbag2_talker_zstd.mcap"):
        with Reader(src) as ar:
            theirs = [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in ar.messages()]
            counts = {c.topic: c.msgcount for c in ar.connections}
        with bag.read_bag(src) as r:
            ours = [(m.topic, m.type_name, m.log_time_ns, m.message) for m in r.messages(raw=True)]
            assert {t: i.message_count for t, i in r.topics.items()} == counts
            assert r.truncated is None
        assert ours == theirs
    folder = tmp_path / "bag_with_topics_and_service_events"
    folder.mkdir()
    shutil.copy(DATA / "rosbag2_topics_and_services.metadata.yaml", folder / "metadata.yaml")
    shutil.copy(
        DATA / "rosbag2_topics_and_services.mcap",
        folder / "bag_with_topics_and_service_events.mcap",
    )
    with bag.read_bag(folder) as r:
        assert [p.name for p in r.paths] == ["bag_with_topics_and_service_events.mcap"]
        assert r.message_count == 10  # metadata.yaml: message_count: 10
        assert r.topics["/test_service1/_service_event"].message_count == 4


def test_reads_a_bag_folder_written_by_rosbags(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    folder = tmp_path / "rb"
    stream = [r for r in _sample_stream(300) if r[0] in ("/joint_states", "/clock")]
    with Writer(folder, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {
            "/joint_states": w.add_connection(
                "/joint_states", "sensor_msgs/msg/JointState", typestore=store
            ),
            "/clock": w.add_connection("/clock", "rosgraph_msgs/msg/Clock", typestore=store),
        }
        for topic, msg, log, _pub in stream:
            w.write(conns[topic], log, cdr.serialize(msg))
    with bag.read_bag(folder) as r:
        got = [(m.topic, m.log_time_ns, m.message) for m in r.messages()]
    assert got == [(t, log, m) for t, m, log, _ in _sorted_stream(stream)]


def test_single_topic_fast_path_equals_filtered_full_read(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    _write(path, _sample_stream(3000), chunk_size=32 * 1024)
    with bag.read_bag(path) as r:
        every = list(r.messages())
        for topic in r.topics:
            assert list(r.topic_messages(topic)) == [m for m in every if m.topic == topic]
        window = list(r.messages(start_ns=T0 + 500_000_000, end_ns=T0 + 900_000_000))
    assert window == [m for m in every if T0 + 500_000_000 <= m.log_time_ns < T0 + 900_000_000]


def test_overlapping_chunks_merge_in_log_time_then_file_order(tmp_path: Path) -> None:
    path = tmp_path / "o.mcap"
    rows = []
    with bag.BagWriter(path, chunk_size=2048) as w:
        # Topic A first, then topic B over the same time span (every chunk of B overlaps
        # chunks of A), with equal log times at every 10th message.
        for topic, shift in (("/a", 0), ("/b", 500_000)):
            for k in range(400):
                t = T0 + k * 1_000_000 + (0 if k % 10 == 0 else shift)
                w.write_message(topic, cdr.Clock(cdr.Time.from_ns(t + k)), t)
                rows.append((topic, t, k))
        assert w.chunk_count > 4
    expected = sorted(rows, key=lambda r: r[1])  # stable: file order breaks ties
    with bag.read_bag(path) as r:
        got = [
            (m.topic, m.log_time_ns, m.message.clock.to_ns() - m.log_time_ns) for m in r.messages()
        ]
    assert got == expected
