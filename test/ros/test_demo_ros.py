"""`arm2dof demo` with real ROS processes: bags + report, and no process left behind."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from arm2dof_control.processes import wait_until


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
        "arm2dof_control.cli",
        "demo",
        "--mode",
        "lockstep",
        "--out",
        str(out),
        "--domain-id",
        domain,
        *extra,
    ]


def test_lockstep_demo_records_and_reports(tmp_path: Path, ros_env: dict[str, str]) -> None:
    res = subprocess.run(
        demo_argv(tmp_path, ros_env["ROS_DOMAIN_ID"], "--duration", "0.5", "--laws", "smc,hnismc"),
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    run_dir = (tmp_path / "latest").resolve()
    assert sorted(p.name for p in (run_dir / "bags").glob("*.mcap")) == ["hnismc.mcap", "smc.mcap"]
    metrics = json.loads((run_dir / "report" / "metrics.json").read_text())
    assert sorted(r["law"] for r in metrics["runs"]) == ["hnismc", "smc"]
    assert (run_dir / "report" / "index.html").is_file()
    assert processes_mentioning(str(tmp_path)) == []


def test_interrupted_demo_leaves_no_process(tmp_path: Path, ros_env: dict[str, str]) -> None:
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
