"""`arm2dof demo` with real ROS processes: bags + report, and no process left behind."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.processes import wait_until


def processes_mentioning(text: str) -> list[int]:
    """PIDs whose command line contains ``text`` (the demo passes its run dir to children)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd:
            pids.append(int(proc.name))
    return pids


def children_of(pid: int) -> list[int]:
    """PIDs whose parent is ``pid``."""
    out = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                stat = (proc / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(proc.name))
    return out


def alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def demo_argv(out: Path, domain: str, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "arm2dof_control.apps.cli",
        "demo",
        "--mode",
        "lockstep",
        "--out",
        str(out),
        "--domain-id",
        domain,
        *extra,
    ]


def test_interrupted_demo_leaves_no_process(tmp_path: Path, ros_env: dict[str, str]) -> None:
    # SIGINT as a terminal delivers it: a runner that started pytest in the background (a
    # shell without job control) leaves SIGINT ignored, and an ignored signal stays ignored
    # across exec; a handled one is reset to the default, so the demo gets Python's.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        restore = True
    else:
        restore = False
    try:
        _interrupt_demo(tmp_path, ros_env)
    finally:
        if restore:
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def _interrupt_demo(tmp_path: Path, ros_env: dict[str, str]) -> None:
    log = (tmp_path / "demo.log").open("wb")
    demo = subprocess.Popen(
        demo_argv(tmp_path / "out", ros_env["ROS_DOMAIN_ID"], "--duration", "30", "--laws", "smc"),
        env=ros_env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        # recorder + controller + sim running under the demo
        started = wait_until(lambda: len(children_of(demo.pid)) >= 3, timeout=60)
        assert started, (tmp_path / "demo.log").read_text()
        kids = children_of(demo.pid)
        time.sleep(1.0)
        demo.send_signal(signal.SIGINT)
        assert demo.wait(timeout=60) == 130
        assert wait_until(lambda: not any(alive(k) for k in kids), timeout=10)
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait(timeout=10)
        log.close()


def _demo(out: Path, env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(
        demo_argv(out, env["ROS_DOMAIN_ID"], *args),
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    return res


def _runs(run_dir: Path) -> dict[str, dict]:
    report = json.loads((run_dir / "report" / "metrics.json").read_text())
    return {r["law"]: r for r in report["runs"]}


def _assert_close(got: object, want: object, where: str = "") -> None:
    """Equal structures; floats to rel 1e-9."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and got.keys() == want.keys(), where
        for k in want:
            _assert_close(got[k], want[k], f"{where}/{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_close(g, w, f"{where}[{i}]")
    elif isinstance(want, float) and isinstance(got, float):
        assert got == pytest.approx(want, rel=1e-9, abs=0.0), where
    else:
        assert got == want, where


def _sequence_counts(bag_path: Path) -> dict:
    from arm2dof_control import bag
    from arm2dof_control.bag import sequence

    with bag.read_bag(bag_path) as r:
        assert r.truncated is None
        return sequence.decode(r.metadata[sequence.METADATA])


#: The lockstep demos of the ten-run test: ten law runs (each law's recorder, controller and
#: sim are processes of their own), four of SMC and three each of NISMC and HNISMC, in demos
#: of one and of three laws.
LOCKSTEP_DEMOS: tuple[tuple[str, ...], ...] = (("smc", "nismc", "hnismc"),) * 3 + (("smc",),)


def _assert_one_time_base(bag_path: Path, law: str) -> None:
    """Log times are sim time as the header stamps (the recorder runs with use_sim_time): a
    sample is stamped at its sensor time, at most 1 ms before its tick's /clock; a message
    whose tick's /clock had not reached the recorder yet gets the previous tick's (1.25 ms
    earlier)."""
    from arm2dof_control import bag
    from arm2dof_control.bag import cdr

    with bag.read_bag(bag_path) as r:
        msgs = list(r.messages(["/joint_states", "/arm2dof_controller/command"]))
    offsets = [m.log_time_ns - cdr.time_to_ns(m.message.header.stamp) for m in msgs]
    assert len(offsets) > 700 and all(-1_250_000 <= d < 1_000_000 for d in offsets), (
        law, min(offsets), max(offsets),
    )  # fmt: skip
    ticks = [-(-cdr.time_to_ns(m.message.header.stamp) // 1_250_000) * 1_250_000 for m in msgs]
    exact = sum(m.log_time_ns == t for m, t in zip(msgs, ticks, strict=True))
    print(f"{law}: {exact} of {len(msgs)} log times are their tick's sim time exactly")


def test_ten_lockstep_runs_record_every_message_and_equal_the_offline_metrics(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    # Issue 13: the recorder matched /arm2dof_sim/true_joint_states up to 120 ms after the
    # others and the lockstep sim started stepping before, so 7-129 of its first samples
    # were missing in 4 of 6 bags. The start barrier must make every bag complete. Each
    # demo also records one bag per law and reports, on one time base, and leaves no process.
    _demo(tmp_path / "off", ros_env, "--mode", "offline", "--duration", "0.5")
    offline = _runs((tmp_path / "off" / "latest").resolve())
    rows = []
    i = 0
    for k, laws in enumerate(LOCKSTEP_DEMOS):
        out = tmp_path / f"ls{k}"
        res = _demo(out, ros_env, "--duration", "0.5", "--laws", ",".join(laws))
        assert "warning" not in res.stderr, res.stderr
        run_dir = (out / "latest").resolve()
        assert sorted(p.name for p in (run_dir / "bags").iterdir()) == sorted(laws)
        assert (run_dir / "report" / "index.html").is_file()
        runs = _runs(run_dir)
        assert sorted(runs) == sorted(laws)
        assert processes_mentioning(str(tmp_path)) == []
        for law in laws:
            assert (run_dir / "bags" / law / "metadata.yaml").is_file()
            got, want = runs[law], offline[law]
            counts = {t: v["count"] for t, v in got["topics"].items()}
            rows.append((i, law, counts))
            for topic, info in want["topics"].items():
                if topic != "/diagnostics":
                    assert counts.get(topic) == info["count"], (i, law, topic, counts)
            _assert_close(got["segments"], want["segments"], f"run {i} ({law})")
            seq = _sequence_counts(run_dir / "bags" / law)
            for topic, c in seq.items():
                if topic == ifc.JOINT_TRAJECTORY.path:  # an input: nothing publishes it here
                    assert c.received == 0 and c.publishers == 0, (i, topic, c)
                    continue
                assert c.complete or (topic == "/diagnostics" and not c.checked), (i, topic, c)
            _assert_one_time_base(run_dir / "bags" / law, law)
            i += 1
    assert i == 10
    topics = sorted({t for _i, _l, c in rows for t in c})
    print("\nper-topic message counts of ten consecutive lockstep runs (0.5 s):")
    print(" run law     " + " ".join(t.rsplit("/", 1)[-1][:12].rjust(12) for t in topics))
    for i, law, c in rows:
        print(f"{i:>4} {law:<7} " + " ".join(str(c.get(t, 0)).rjust(12) for t in topics))


def test_a_realtime_demo_loses_nothing_at_its_start(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "rt"
    res = _demo(out, ros_env, "--mode", "realtime", "--duration", "1.0", "--laws", "smc")
    assert "warning" not in res.stderr, res.stderr
    run_dir = (out / "latest").resolve()
    seq = _sequence_counts(run_dir / "bags" / "smc")
    for topic in (
        "/joint_states",
        "/arm2dof_sim/true_joint_states",
        "/arm2dof_controller/command",
        "/arm2dof_controller/state",
        "/effort_controller/commands",
    ):
        c = seq[topic]
        assert c.checked and c.first == 1 and c.missed_start == 0, (topic, c)
        assert c.received > 100, (topic, c)  # the run ran (a loaded machine steps less)
    from arm2dof_control import bag
    from arm2dof_control.bag import cdr

    with bag.read_bag(run_dir / "bags" / "smc") as r:
        first = next(iter(r.messages(["/joint_states"]))).message
        true_first = next(iter(r.messages(["/arm2dof_sim/true_joint_states"]))).message
        states = list(r.messages(["/joint_states"]))
    # The first sample of the run is the sim's t = 0 (the recorder had it from the start).
    assert first.header.stamp == true_first.header.stamp
    # Real time: wall clock for stamps and log times alike (receive after the stamp).
    offsets = [m.log_time_ns - cdr.time_to_ns(m.message.header.stamp) for m in states]
    assert all(-1_000_000 <= d < 500_000_000 for d in offsets), (min(offsets), max(offsets))


def test_an_emulated_demo_runs_the_three_laws_through_the_can_chain(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    """``--mode emulated``: per law hub + drive_emulator + drive_node (internal control,
    lockstep with the emulator) + recorder; the run's length is SYNC time (1 ms per SYNC),
    so 1.5 s is exactly 1501 samples and commands, whatever the wall clock did."""
    out = tmp_path / "emu"
    res = _demo(out, ros_env, "--mode", "emulated", "--duration", "1.5")
    assert "warning" not in res.stderr, res.stderr
    run_dir = (out / "latest").resolve()
    assert (run_dir / "report" / "index.html").is_file()
    runs = _runs(run_dir)
    assert sorted(runs) == ["hnismc", "nismc", "smc"]
    for law, r in runs.items():
        counts = {t: v["count"] for t, v in r["topics"].items()}
        for topic in (
            "/joint_states",
            "/arm2dof_drive/command",
            "/arm2dof_drive/reference",
            "/arm2dof_drive/state",
        ):
            assert counts.get(topic) == 1501, (law, topic, counts)
        assert r["tau_source"] == "/arm2dof_drive/command" and r["law_source"] == "state"
        assert r["duration_s"] == pytest.approx(1.5, abs=1e-9)
        seg = r["segments"][0]
        assert seg["law"] == law and len(r["segments"]) == 1
        after = seg["after"]
        assert after["t_from"] == pytest.approx(1.0) and after["n_samples"] == 501
        for joint in ("shoulder", "elbow"):
            whole, late = seg["joints"][joint], after["joints"][joint]
            # Converged: after 1 s the measured error's RMSE is below 10 mrad for every law
            # and joint. The offline engine's own worst on this scenario is 7.9 mrad (HNISMC,
            # elbow, true error, 800 Hz); the chain adds the drive's per mille torque steps
            # (at most 4.4 mN m, test_chain) and measures through 1.309 mrad Hall steps, so
            # 10 mrad is that worst with room, yet well under the 27 mrad start error.
            assert late["rmse"] < 0.010, (law, joint, late)
            assert seg["joints"][joint]["true_error"] is None  # no true state on this path
            if joint == "shoulder":  # the joint that starts 27 mrad off the reference
                assert whole["max_abs_error"] > 0.02, (law, whole)
                assert late["max_abs_error"] < 0.5 * whole["max_abs_error"], (law, late)
    seq = _sequence_counts(run_dir / "bags" / "smc")
    for topic in ("/joint_states", "/arm2dof_drive/command", "/arm2dof_drive/state"):
        c = seq[topic]
        assert c.complete and c.first == 1, (topic, c)
    assert processes_mentioning(str(tmp_path)) == []
