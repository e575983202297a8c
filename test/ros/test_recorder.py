"""recorder_node: real processes over DDS (loopback), read back with rosbags and our reader."""

from __future__ import annotations

import contextlib
import signal
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")

from msgvalues import plain
from rosproc import Nodes, Probe

from arm2dof_control import bag
from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.processes import Process, wait_until
from arm2dof_control.bag import cdr

pytestmark = pytest.mark.ros
RECORDER = "arm2dof_control.nodes.recorder_node"


def _joint_state(k: int) -> Any:
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = 1000 + k // 1000, (k % 1000) * 1_000_000
    m.header.frame_id = "" if k % 2 else "base"
    m.name = list(ifc.DEFAULT_JOINTS)
    m.position = [0.001 * k, -0.5 * k]
    m.velocity = [1.0 / (k + 1), 2.0]
    m.effort = [] if k % 3 else [0.25, -k * 1e-6]
    return m


def _command(k: int) -> Any:
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    m = Float64MultiArray()
    m.layout.dim = [MultiArrayDimension(label="joints", size=2, stride=2)]
    m.data = [float(k), -float(k) / 7.0]
    return m


def _diagnostics(k: int) -> Any:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    m = DiagnosticArray()
    m.status = [
        DiagnosticStatus(
            level=bytes([k % 3]),
            name=ifc.CONTROLLER_NODE,
            message=f"tick {k}",
            hardware_id="sim",
            values=[KeyValue(key="k", value=str(k))],
        )
    ]
    return m


def _start_recorder(nodes: Nodes, out: Path, *params: str) -> Process:
    args: list[str] = ["-p", f"output:={out}", "-p", "discovery_period:=0.1", *params]
    return nodes.node(RECORDER, *args, name="recorder")


def _wait_subscribed(probe: Probe, pubs: list[Any], rec: Process, timeout: float = 20) -> None:
    ok = probe.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout)
    assert ok, f"recorder did not subscribe:\n{rec.output()}"
    probe.spin_for(0.5)  # let the recorder's readers match our writers too (volatile QoS)


def test_records_exactly_what_was_published_and_finalises_on_sigint(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    out = tmp_path / "run"  # the default layout: a rosbag2 folder
    rec = _start_recorder(nodes, out)
    makers = {
        ifc.JOINT_STATES.path: (JointState, _joint_state, 300),
        ifc.EFFORT_COMMANDS.path: (Float64MultiArray, _command, 240),
        ifc.DIAGNOSTICS.path: (DiagnosticArray, _diagnostics, 5),
    }
    pubs = {t: probe.publisher(cls, t, depth=1000) for t, (cls, _m, _n) in makers.items()}
    ignored = probe.publisher(String, "/not_recorded")
    _wait_subscribed(probe, list(pubs.values()), rec)
    sent: dict[str, list[Any]] = {t: [] for t in makers}
    t_start = time.time_ns()
    for k in range(max(n for _c, _m, n in makers.values())):
        for topic, (_cls, make, n) in makers.items():
            if k < n:
                msg = make(k)
                pubs[topic].publish(msg)
                sent[topic].append(plain(_type_of(topic), msg))
        ignored.publish(String(data="x"))
        if k % 50 == 0:
            probe.spin_for(0.01)
    probe.spin_for(1.0)  # let the reliable streams drain
    assert rec.stop(timeout=10.0, sig=signal.SIGINT) == 0, rec.output()
    t_end = time.time_ns()
    assert sorted(p.name for p in out.iterdir()) == ["metadata.yaml", "run_0.mcap"]

    with AnyReader([out]) as ar:
        got: dict[str, list[Any]] = {t: [] for t in makers}
        for conn, ts, raw in ar.messages():
            got.setdefault(conn.topic, []).append(
                plain(conn.msgtype, ar.deserialize(raw, conn.msgtype))
            )
            assert t_start <= ts <= t_end
    assert got == sent  # every message, in order, equal; /not_recorded absent

    with bag.read_bag(out) as r:
        assert r.truncated is None
        assert set(r.topics) == set(makers)
        for info in r.topics.values():
            assert "reliability: reliable" in info.offered_qos_profiles
            assert info.type_hash.startswith("RIHS01_")
        msgs = list(r.messages())
    assert {
        t: [plain(m.type_name, m.message) for m in msgs if m.topic == t] for t in makers
    } == sent
    # publish time = send time (source timestamp) precedes the receive time on this host.
    assert all(m.publish_time_ns <= m.log_time_ns for m in msgs)
    assert all(msgs[i].log_time_ns <= msgs[i + 1].log_time_ns for i in range(len(msgs) - 1))


def _type_of(topic: str) -> str:
    return {t.path: t.type_name for t in ifc.ALL_TOPICS}[topic]


def test_cli_front_end_and_sigterm(nodes: Nodes, probe: Probe, tmp_path: Path) -> None:
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    out_dir = tmp_path / "runs"
    code = "import sys; from arm2dof_control.apps.record import record_main; "
    code += "sys.exit(record_main(sys.argv[1:]))"
    argv = [sys.executable, "-c", code, "-o", f"{out_dir}/", "-e", "^/cl[o]ck$"]
    argv += ["--use-sim-time", "--ros-args", "-p", "discovery_period:=0.1"]
    rec = nodes.start("record_cli", argv)
    clock = probe.publisher(Clock, ifc.CLOCK.path)
    js = probe.publisher(JointState, ifc.JOINT_STATES.path)  # not in the CLI's topic list
    _wait_subscribed(probe, [clock], rec)
    for k in range(50):
        clock.publish(Clock(clock=_joint_state(k).header.stamp))
        js.publish(_joint_state(k))
    probe.spin_for(0.5)
    assert rec.stop(timeout=10.0, sig=signal.SIGTERM) == 0, rec.output()
    bags = list(out_dir.glob("arm2dof_*"))
    assert len(bags) == 1 and (bags[0] / "metadata.yaml").is_file(), rec.output()
    assert "log time: sim time (/clock)" in rec.output()
    with bag.read_bag(bags[0]) as r:
        assert r.truncated is None
        assert list(r.topics) == [ifc.CLOCK.path]
        msgs = list(r.messages())
    stamps = [plain("builtin_interfaces/msg/Time", m.message.clock) for m in msgs]
    assert stamps == [
        plain("builtin_interfaces/msg/Time", _joint_state(k).header.stamp) for k in range(50)
    ]
    # --use-sim-time: a /clock message's log time is its own value.
    assert [m.log_time_ns for m in msgs] == [cdr.time_to_ns(m.message.clock) for m in msgs]


def test_use_sim_time_log_time_is_the_tick_of_each_message(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    """A lockstep-like stream (/clock t, then a JointState stamped t and a command, per
    tick): with use_sim_time every log time is the sim time of its tick."""
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    out = tmp_path / "sim"
    topics = [ifc.JOINT_STATES.path, ifc.EFFORT_COMMANDS.path]
    rec = _start_recorder(nodes, out, "-p", f"topics:={topics!r}", "-p", "use_sim_time:=true")
    clock = probe.publisher(_clock_type(), ifc.CLOCK.path, depth=1000)
    js = probe.publisher(JointState, ifc.JOINT_STATES.path, depth=1000)
    cmd = probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path, depth=1000)
    _wait_subscribed(probe, [clock, js, cmd], rec)
    period_ns = 1_250_000
    n = 400
    for k in range(n):
        t_ns = 5 * 10**9 + k * period_ns
        stamp = Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        clock.publish(_clock_type()(clock=stamp))
        m = _joint_state(k)
        m.header.stamp = stamp
        js.publish(m)
        cmd.publish(_command(k))
        if k % 20 == 0:
            probe.spin_for(0.005)
    probe.spin_for(1.0)
    assert rec.stop(timeout=10.0) == 0, rec.output()
    with bag.read_bag(out) as r:
        assert set(r.topics) == {ifc.CLOCK.path, *topics}  # /clock always, with sim time
        msgs = list(r.messages())
    states = [m for m in msgs if m.topic == ifc.JOINT_STATES.path]
    assert len(states) == n
    offsets = [cdr.time_to_ns(m.message.header.stamp) - m.log_time_ns for m in states]
    exact = sum(1 for d in offsets if d == 0)
    # The /clock of a tick is taken before any message published after it, unless it was
    # still in transit: then the previous tick's (one period early), never later.
    assert all(0 <= d <= period_ns for d in offsets), sorted(set(offsets))
    assert exact >= n // 2, f"{exact} of {n} exact"
    commands = [m for m in msgs if m.topic == ifc.EFFORT_COMMANDS.path]
    ticks = [int(m.message.data[0]) for m in commands]
    assert ticks == list(range(n))
    assert all(
        0 <= 5 * 10**9 + k * period_ns - m.log_time_ns <= period_ns
        for k, m in zip(ticks, commands, strict=True)
    )
    print(f"use_sim_time: {exact} of {n} JointState log times equal their stamps")


def test_sigkill_mid_run_leaves_a_file_readable_up_to_the_last_chunk(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from sensor_msgs.msg import JointState

    out = tmp_path / "killed.mcap"
    rec = _start_recorder(
        nodes, out, "-p", "chunk_duration:=0.2", "-p", f"topics:=['{ifc.JOINT_STATES.path}']"
    )
    pub = probe.publisher(JointState, ifc.JOINT_STATES.path, depth=1000)
    _wait_subscribed(probe, [pub], rec)
    sent_at: list[float] = []
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < 2.0:
        pub.publish(_joint_state(k))
        sent_at.append(time.monotonic())
        k += 1
        probe.spin_for(0.002)
    killed_at = time.monotonic()
    rec.kill()
    assert rec.poll() == -signal.SIGKILL
    with bag.read_bag(out) as r:
        cut = r.truncated
        got = [plain(m.type_name, m.message) for m in r.messages()]
    assert cut is not None  # no footer: the writer never closed the file
    expected = [plain("sensor_msgs/msg/JointState", _joint_state(i)) for i in range(len(got))]
    assert got == expected  # a gap-free prefix of what was published
    # Chunks close after <= 0.2 s of log time (or 0.25 s without traffic); allow 1 s for
    # delivery and scheduling on a loaded 2-core machine.
    assert len(got) >= sum(1 for t in sent_at if t < killed_at - 1.0)
    lost = k - len(got)
    print(f"SIGKILL recorder: {lost} of {k} messages lost, {cut.lost_bytes} bytes torn")


def test_refuses_to_overwrite(nodes: Nodes, tmp_path: Path) -> None:
    out = tmp_path / "exists.mcap"
    out.write_bytes(b"keep me")
    rec = _start_recorder(nodes, out)
    assert wait_until(lambda: rec.poll() is not None, 20.0), rec.output()
    assert rec.poll() == 2
    assert "refusing to overwrite" in rec.output()
    assert out.read_bytes() == b"keep me"


def test_output_names_and_qos_adaptation(tmp_path: Path) -> None:
    import datetime

    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from arm2dof_control.nodes import recorder_node as rn

    now = datetime.datetime(2026, 1, 2, 3, 4, 5)
    assert rn.resolve_output(str(tmp_path), now) == tmp_path / "arm2dof_20260102-030405"
    (tmp_path / "arm2dof_20260102-030405").mkdir()
    assert rn.resolve_output(str(tmp_path), now).name == "arm2dof_20260102-030405_1"
    file = rn.resolve_output(str(tmp_path), now, layout="file")
    assert file == tmp_path / "arm2dof_20260102-030405.mcap"
    (tmp_path / "arm2dof_20260102-030405.mcap").touch()
    assert rn.resolve_output(str(tmp_path), now, "file").name == "arm2dof_20260102-030405_1.mcap"
    assert rn.resolve_output(f"{tmp_path}/new/", now).parent == tmp_path / "new"
    assert rn.resolve_output(str(tmp_path / "x.mcap"), now) == tmp_path / "x.mcap"
    assert rn.resolve_output(str(tmp_path / "run"), now) == tmp_path / "run"
    reliable, best = bag.Qos(), bag.Qos(reliability="best_effort")
    latched = bag.Qos(durability="transient_local")
    q = rn.subscription_qos([])
    assert (q.reliability, q.durability, q.depth) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.VOLATILE,
        1000,
    )
    assert rn.subscription_qos([reliable, best]).reliability == ReliabilityPolicy.BEST_EFFORT
    assert rn.subscription_qos([latched]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert rn.subscription_qos([latched, reliable]).durability == DurabilityPolicy.VOLATILE


# -- readiness, sequence counts, write errors, recovery


def _status_box(probe: Probe) -> list[Any]:
    """Subscribe to the recorder's latched status (transient local, as it publishes it)."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from arm2dof_control.ros.start_barrier import STATUS_QOS

    box: list[Any] = []
    probe.subscriptions["status"] = probe.node.create_subscription(
        DiagnosticStatus, ifc.RECORDER_STATUS.path, box.append, STATUS_QOS
    )
    return box


def test_status_is_latched_and_says_when_every_topic_is_matched(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from arm2dof_control.ros.start_barrier import RecorderStatus

    topic = ifc.JOINT_STATES.path
    rec = _start_recorder(nodes, tmp_path / "s.mcap", "-p", f"topics:=['{topic}']")
    rec.wait_ready(log_line="ready: 0 topics", timeout=30.0)
    box = _status_box(probe)  # subscribed after the status went out: latched, still comes
    assert probe.spin_until(lambda: len(box) >= 1, 15.0), rec.output()
    first = RecorderStatus.from_msg(box[-1])
    assert first is not None and first.ready and first.output == str(tmp_path / "s.mcap")
    assert first.topics == (topic,) and first.matched == {}

    pub = probe.publisher(JointState, topic)
    assert probe.spin_until(
        lambda: (s := RecorderStatus.from_msg(box[-1])) is not None and topic in s.matched, 15.0
    ), rec.output()
    st = RecorderStatus.from_msg(box[-1])
    assert st is not None and st.ready and st.matched[topic] == (1, 1)
    # A best-effort writer cannot match the recorder's reliable reader: not ready, and the
    # status names the topic.
    best = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    other = probe.node.create_publisher(JointState, topic, best)
    assert probe.spin_until(
        lambda: (s := RecorderStatus.from_msg(box[-1])) is not None and not s.ready, 15.0
    ), rec.output()
    st = RecorderStatus.from_msg(box[-1])
    assert st is not None and st.matched[topic] == (1, 2)
    assert st.message == f"waiting for the publishers of {topic} to match"
    probe.node.destroy_publisher(other)
    assert probe.spin_until(
        lambda: (s := RecorderStatus.from_msg(box[-1])) is not None and s.ready, 15.0
    ), rec.output()
    del pub
    assert rec.stop(timeout=10.0) == 0
    assert rec.output().count("ready: ") >= 2  # logged each time it became ready


def test_the_bag_says_what_the_publishers_sent_before_and_during_the_recording(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from sensor_msgs.msg import JointState

    from arm2dof_control.analysis.extract import bag_warnings
    from arm2dof_control.bag import sequence

    out = tmp_path / "seq.mcap"
    early = probe.publisher(JointState, ifc.JOINT_STATES.path, depth=1000)
    clock_msgs = probe.publisher(_clock_type(), ifc.CLOCK.path, depth=1000)
    for k in range(30):  # nobody listens yet: sequence numbers 1..30 go nowhere
        early.publish(_joint_state(k))
    probe.spin_for(0.2)
    rec = _start_recorder(nodes, out)
    _wait_subscribed(probe, [early, clock_msgs], rec)
    for k in range(30, 130):
        early.publish(_joint_state(k))
        clock_msgs.publish(_clock(k))
    probe.spin_for(1.0)
    assert rec.stop(timeout=10.0) == 0
    assert f"{ifc.JOINT_STATES.path}: 100 (100 received, 30 published before" in rec.output()
    with bag.read_bag(out) as r:
        counts = sequence.decode(r.metadata[sequence.METADATA])
        warnings = bag_warnings(r.metadata)
        recorded = [plain(m.type_name, m.message) for m in r.messages([ifc.JOINT_STATES.path])]
    js = counts[ifc.JOINT_STATES.path]
    assert (js.received, js.first, js.missed_start, js.lost, js.checked) == (100, 31, 30, 0, True)
    assert counts[ifc.CLOCK.path] == sequence.TopicCount(100, 1, True, first=1)
    assert recorded == [plain(ifc.JOINT_STATE_TYPE, _joint_state(k)) for k in range(30, 130)]
    assert warnings == [
        f"{ifc.JOINT_STATES.path}: messages missing: 100 received, "
        "30 published before the first received"
    ]
    from mcap.reader import make_reader

    with out.open("rb") as fh:  # the publisher's numbers are the messages' sequence field
        msgs = make_reader(fh).iter_messages(topics=[ifc.CLOCK.path])
        numbers = [m.sequence for _s, _c, m in msgs]
    assert numbers == list(range(1, 101))


def _clock_type() -> Any:
    from rosgraph_msgs.msg import Clock

    return Clock


def _clock(k: int) -> Any:
    return _clock_type()(clock=_joint_state(k).header.stamp)


_LIMITED = """
import os, resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the kernel's EFBIG then, not a kill
n = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
MODULE = "arm2dof_control.nodes.recorder_node"
os.execv(sys.executable, [sys.executable, "-m", MODULE, *sys.argv[2:]])
"""


def _flood_until_exit(probe: Probe, rec: Process, pub: Any, make: Any, limit: float) -> int:
    """Publish until the recorder exits (it must, on its write error); messages sent."""
    k = 0
    deadline = time.monotonic() + limit
    while rec.poll() is None and time.monotonic() < deadline:
        for _ in range(20):
            pub.publish(make(k))
            k += 1
        probe.spin_for(0.005)
    assert rec.wait(20.0) is not None, f"recorder still running after {k} messages"
    return k


def _big_command(k: int) -> Any:
    from std_msgs.msg import Float64MultiArray

    return Float64MultiArray(data=[float(k)] + [0.5] * 511)  # 4 KiB each


def _assert_one_error_line(output: str, what: str) -> None:
    errors = [line for line in output.splitlines() if "cannot write bag" in line]
    assert len(errors) == 1 and what in errors[0], output
    assert "Traceback" not in output and "OSError" not in output, output


def _assert_complete_prefix(path: Path) -> int:
    """The salvaged bag (file or folder) opens in ours, rosbags and mcap; it holds messages
    0..n-1."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with bag.read_bag(path) as r:
        assert r.truncated is None
        got = [int(m.message.data[0]) for m in r.messages([ifc.EFFORT_COMMANDS.path])]
        assert bag.TRUNCATION_METADATA in r.metadata
    assert got == list(range(len(got))) and got
    with AnyReader([path]) as ar:
        assert sum(1 for c, _t, _r in ar.messages() if c.topic == ifc.EFFORT_COMMANDS.path) == len(
            got
        )
    with bag.data_file(path).open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages(topics=[ifc.EFFORT_COMMANDS.path])) == len(got)
    return len(got)


def test_file_too_large_mid_run_is_one_line_exit_1_and_a_complete_bag(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from std_msgs.msg import Float64MultiArray

    out = tmp_path / "limited.mcap"
    argv = [sys.executable, "-c", _LIMITED, str(3_000_000), "--ros-args", "-p", f"output:={out}"]
    argv += ["-p", "discovery_period:=0.1", "-p", "compression:=''"]
    argv += ["-p", f"topics:=['{ifc.EFFORT_COMMANDS.path}']", "-p", "chunk_size:=65536"]
    rec = nodes.start("recorder_limited", argv)
    pub = probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path, depth=1000)
    _wait_subscribed(probe, [pub], rec)
    sent = _flood_until_exit(probe, rec, pub, _big_command, 60.0)
    assert rec.poll() == 1, rec.output()
    _assert_one_error_line(rec.output(), "File too large")
    kept = _assert_complete_prefix(out)
    assert kept < sent and out.stat().st_size <= 3_000_000
    print(f"EFBIG at 3 MB: {kept} of {sent} messages kept")


def test_disk_full_mid_run_and_at_open(
    nodes: Nodes, probe: Probe, small_disk: Any, tmp_path: Path
) -> None:
    from std_msgs.msg import Float64MultiArray

    disk = small_disk("2m")
    out = disk / "full"  # a folder: its metadata.yaml goes into the space the reserve frees
    rec = _start_recorder(
        nodes, out, "-p", "compression:=''", "-p", f"topics:=['{ifc.EFFORT_COMMANDS.path}']"
    )
    pub = probe.publisher(Float64MultiArray, ifc.EFFORT_COMMANDS.path, depth=1000)
    _wait_subscribed(probe, [pub], rec)
    sent = _flood_until_exit(probe, rec, pub, _big_command, 60.0)
    assert rec.poll() == 1, rec.output()
    _assert_one_error_line(rec.output(), "No space left on device")
    kept = _assert_complete_prefix(out)
    assert 0 < kept < sent
    assert "message_count: " + str(kept) in (out / "metadata.yaml").read_text()
    print(f"ENOSPC on a 2 MB disk: {kept} of {sent} messages kept")
    # Fill what the salvage freed: a new recorder cannot even start its bag.
    with (disk / "filler").open("wb", buffering=0) as fh, contextlib.suppress(OSError):
        while True:
            fh.write(bytes(4096))
    again = _start_recorder(nodes, disk / "again")
    assert again.wait(30.0) == 2, again.output()
    _assert_one_error_line(again.output(), "No space left on device")
    assert not (disk / "again").exists()  # neither the file nor its folder


def test_sigkilled_bag_is_recovered_for_rosbags(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from sensor_msgs.msg import JointState

    from arm2dof_control.apps.cli import main

    out = tmp_path / "killed"  # a folder: the kill leaves it without metadata.yaml
    rec = _start_recorder(
        nodes, out, "-p", "chunk_duration:=0.2", "-p", f"topics:=['{ifc.JOINT_STATES.path}']"
    )
    pub = probe.publisher(JointState, ifc.JOINT_STATES.path, depth=1000)
    _wait_subscribed(probe, [pub], rec)
    for k in range(1500):
        pub.publish(_joint_state(k))
        if k % 10 == 0:
            probe.spin_for(0.002)
    probe.spin_for(0.5)
    rec.kill()
    assert [p.name for p in out.iterdir()] == ["killed_0.mcap"]
    with pytest.raises(FileNotFoundError, match="metadata"), AnyReader([out]):
        pass  # rosbags 0.11 needs metadata.yaml in a folder
    with pytest.raises(AnyReaderError, match="File end magic"), AnyReader([out / "killed_0.mcap"]):
        pass
    with bag.read_bag(out) as r:
        intact = [m.message for m in r.messages()]
    fixed = tmp_path / "fixed"
    assert main(["bag", "recover", str(out), str(fixed)]) == 0
    assert (fixed / "metadata.yaml").is_file() and (fixed / "fixed_0.mcap").is_file()
    with AnyReader([fixed]) as ar:
        got = [plain(c.msgtype, ar.deserialize(raw, c.msgtype)) for c, _t, raw in ar.messages()]
    expected = [plain("sensor_msgs/msg/JointState", _joint_state(i)) for i in range(len(got))]
    assert got == expected and len(got) >= len(intact) > 0  # a gap-free prefix, at least


def test_empty_output_is_one_line_exit_2(nodes: Nodes, tmp_path: Path) -> None:
    import subprocess

    from arm2dof_control.apps.record import record_main

    assert record_main(["-o", ""]) == 2
    rec = _start_recorder(nodes, tmp_path, "-p", "output:=''")
    assert rec.wait(30.0) == 2, rec.output()
    line = [ln for ln in rec.output().splitlines() if ln.strip()]
    assert line == ["arm2dof_recorder: bad parameters: output: empty path (give a file name or a "
                    "directory)"], rec.output()  # fmt: skip
    res = subprocess.run(
        [sys.executable, "-m", "arm2dof_control.apps.cli", "record", "-o", "  "],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert (res.returncode, res.stderr) == (2, "arm2dof record: error: -o/--output: empty path\n")


_NO_ZSTD = """
import sys
sys.modules["zstandard"] = None  # as if it were not installed
from arm2dof_control.nodes.recorder_node import main
sys.exit(main(sys.argv[1:]))
"""


def test_without_zstandard_the_recorder_writes_lz4_with_one_warning(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    from mcap.reader import make_reader
    from sensor_msgs.msg import JointState

    out = tmp_path / "nozstd"
    argv = [sys.executable, "-c", _NO_ZSTD, "--ros-args", "-p", f"output:={out}"]
    argv += ["-p", "discovery_period:=0.1", "-p", f"topics:=['{ifc.JOINT_STATES.path}']"]
    rec = nodes.start("recorder_nozstd", argv)
    pub = probe.publisher(JointState, ifc.JOINT_STATES.path, depth=1000)
    _wait_subscribed(probe, [pub], rec)
    for k in range(100):
        pub.publish(_joint_state(k))
    probe.spin_for(1.0)
    assert rec.stop(timeout=10.0) == 0, rec.output()
    warned = [ln for ln in rec.output().splitlines() if "needs zstandard" in ln]
    assert len(warned) == 1 and "writing lz4 chunks instead" in warned[0], rec.output()
    assert "Traceback" not in rec.output()
    with bag.read_bag(out) as r:
        got = [plain(m.type_name, m.message) for m in r.messages()]
    assert got == [plain(ifc.JOINT_STATE_TYPE, _joint_state(k)) for k in range(100)]
    with bag.data_file(out).open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    assert {c.compression for c in summary.chunk_indexes} == {"lz4"}


def test_the_trajectory_input_and_the_tolerances_in_force_are_in_the_bag(
    nodes: Nodes, probe: Probe, tmp_path: Path
) -> None:
    # Default topics: ~/joint_trajectory is recorded; the tolerances are parameters, and
    # they reach the bag on the controller's /diagnostics status, which goes out at once
    # when they change.
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from arm2dof_control.analysis.extract.trajectories import (
        controller_status,
        trajectory_message,
    )
    from arm2dof_control.ros.start_barrier import RecorderStatus

    out = tmp_path / "run"
    rec = _start_recorder(nodes, out)
    rec.wait_ready(log_line="recording to", timeout=30.0)
    nodes.controller("-p", "rate_hz:=0.0")
    pub = probe.publisher(JointTrajectory, ifc.JOINT_TRAJECTORY.path)
    assert probe.spin_until(lambda: pub.get_subscription_count() >= 2, 30.0), rec.output()
    box = _status_box(probe)

    def matched() -> bool:  # the recorder's readers matched our writer and the controller's
        st = RecorderStatus.from_msg(box[-1]) if box else None
        m = {} if st is None else st.matched
        return all(m.get(t.path, (0, 0))[0] >= 1 for t in (ifc.DIAGNOSTICS, ifc.JOINT_TRAJECTORY))

    assert probe.spin_until(matched, 30.0), rec.output()
    probe.spin_for(0.5)  # (the writers' side of the same matches: not visible from here)
    new = {"trajectory.path_tolerance": [0.05, 0.07], "trajectory.goal_time": 0.75}
    assert all(r.successful for r in probe.set_parameters(ifc.CONTROLLER_NODE, new))
    msg = JointTrajectory(joint_names=list(ifc.DEFAULT_JOINTS))
    point = JointTrajectoryPoint(positions=[0.1, 0.2])
    point.time_from_start.sec = 2
    msg.points.append(point)
    pub.publish(msg)
    probe.spin_for(1.0)
    assert rec.stop(timeout=20.0) == 0, rec.output()
    with bag.BagReader(out) as r:
        info = r.topics[ifc.JOINT_TRAJECTORY.path]
        decode = cdr.schema_decoder(info.type_name, info.definition)
        (got,) = [
            trajectory_message(m.log_time_ns, decode(m.message))
            for m in r.messages([ifc.JOINT_TRAJECTORY.path], raw=True)
        ]
        statuses = [
            s
            for m in r.messages([ifc.DIAGNOSTICS.path])
            if (s := controller_status(m.log_time_ns, m.message)) is not None
        ]
    assert got.times == (2.0,)
    assert statuses, rec.output()
    last = statuses[-1]
    assert last.path_tolerance == (0.05, 0.07) and last.goal_time == 0.75
    assert last.accepted + last.refused == 1  # the trajectory judged, and counted on it
