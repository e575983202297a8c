"""``arm2dof demo``: SMC vs NISMC vs HNISMC in simulation -> one bag per law -> a report.

Modes: ``lockstep`` (default; real ROS 2 processes: sim_node in lockstep + controller_node +
recorder_node, deterministic and faster than real time), ``realtime`` (the same processes on
the wall clock) and ``offline`` (the offline engine, no ROS). Each run gets a fresh
directory ``OUT/<timestamp>/`` with ``bags/<law>.mcap``, ``report/`` and ``logs/``;
``OUT/latest`` points at it. Nothing is overwritten.

Safety: children run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set
it, and on a private random ``ROS_DOMAIN_ID`` (unless ``--domain-id``) so the demo's
torque commands can never reach a real arm on the user's domain. Every child is ended by
PID (SIGINT, then SIGKILL after a bounded wait) on success, error, Ctrl-C or SIGTERM, and
gets SIGTERM from the kernel if this process dies.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from datetime import datetime
from pathlib import Path
from types import FrameType
from typing import TextIO

LAWS = ("smc", "nismc", "hnismc")
MODES = ("lockstep", "realtime", "offline")


class DemoError(RuntimeError):
    """A demo run failed; the message says which step and why."""


def _preset(law: str, variant: str) -> str:
    return law if law == "smc" else f"{law}_{variant}"


def build_parser() -> argparse.ArgumentParser:
    """The demo's command-line options."""
    p = argparse.ArgumentParser(
        prog="arm2dof demo",
        description="Run SMC, NISMC and HNISMC in simulation, one bag per law, then a report.",
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default="lockstep",
        help="lockstep (ROS, default), realtime (ROS, wall clock) or offline",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("demo_out"),
        help="parent directory of the run directories (default: ./demo_out)",
    )
    p.add_argument("--duration", type=float, default=10.0, help="seconds per law (default 10)")
    p.add_argument(
        "--laws",
        default=",".join(LAWS),
        help="comma-separated subset of smc,nismc,hnismc (default: all three)",
    )
    p.add_argument(
        "--variant",
        choices=("a", "b"),
        default="a",
        help="NISMC/HNISMC gain reading (docs/errata.md E5; default a)",
    )
    p.add_argument(
        "--domain-id",
        type=int,
        default=None,
        help="ROS_DOMAIN_ID for the demo's processes (default: a private random one)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=300.0,
        help="wall-clock limit per law in seconds (default 300)",
    )
    return p


def _laws(text: str) -> list[str]:
    laws = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in laws if s not in LAWS]
    if bad or not laws:
        raise DemoError(f"--laws: unknown {bad or text!r}; choose from {','.join(LAWS)}")
    return laws


class Progress:
    """One status line, rewritten in place on a terminal, printed sparsely otherwise."""

    def __init__(self, stream: TextIO = sys.stdout) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self._last = 0.0

    def show(self, text: str, final: bool = False) -> None:
        """Show ``text``; on a non-terminal at most every 2 s (and always when final)."""
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r\033[K" + text + ("\n" if final else ""))
            self.stream.flush()
        elif final or now - self._last >= 2.0:
            self.stream.write(text + "\n")
            self.stream.flush()
            self._last = now


# --- child processes ------------------------------------------------------------------------


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """Ask the kernel to SIGTERM this child when the demo process dies (Linux)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def child_env(run_dir: Path, domain_id: int) -> dict[str, str]:
    """Environment for the demo's ROS processes (loopback discovery, private domain)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("ROS_LOG_DIR", str(run_dir / "logs"))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


class Children:
    """The processes this demo started; ends each one by PID."""

    def __init__(self) -> None:
        self.procs: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(
        self, name: str, args: list[str], env: dict[str, str], log: Path
    ) -> subprocess.Popen[bytes]:
        """Start ``args`` with output to ``log``."""
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "ab") as out:
            proc = subprocess.Popen(
                args,
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                preexec_fn=_die_with_parent,  # noqa: PLW1509 (no threads started yet)
            )
        self.procs.append((name, proc))
        return proc

    def stop(self, proc: subprocess.Popen[bytes], grace: float = 10.0) -> int:
        """SIGINT ``proc``, wait up to ``grace`` s, then SIGKILL; return its exit code."""
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                proc.wait(timeout=grace)
        return int(proc.returncode)

    def stop_all(self) -> None:
        """End every child still running (newest first)."""
        for _, proc in reversed(self.procs):
            self.stop(proc, grace=5.0)
        self.procs.clear()


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    def handler(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _ros_run(
    law: str,
    args: argparse.Namespace,
    run_dir: Path,
    bag: Path,
    env: dict[str, str],
    children: Children,
    progress: Progress,
) -> None:
    """One law as ROS processes: recorder + controller + sim; returns when the bag is closed."""
    from arm2dof_control.paths import config_path

    py = sys.executable
    logs = run_dir / "logs"
    lockstep = args.mode == "lockstep"
    preset = config_path(_preset(law, args.variant))
    sim_cfg = config_path("sim_default")
    rec = children.start(
        "recorder",
        [
            py,
            "-m",
            "arm2dof_control.recorder_node",
            "--ros-args",
            "-p",
            f"output:={bag}",
        ],
        env,
        logs / f"{law}-recorder.log",
    )
    ctrl = children.start(
        "controller",
        [
            py,
            "-m",
            "arm2dof_control.controller_node",
            "--ros-args",
            "--params-file",
            str(sim_cfg),  # the scenario's controller section (nominal model, reference)
            "--params-file",
            str(preset),
            "-p",
            f"rate_hz:={0.0 if lockstep else 800.0}",
            "-p",
            f"use_sim_time:={str(lockstep).lower()}",
        ],
        env,
        logs / f"{law}-controller.log",
    )
    sim = children.start(
        "sim",
        [
            py,
            "-m",
            "arm2dof_sim.sim_node",
            "--ros-args",
            "--params-file",
            str(sim_cfg),
            "-p",
            f"mode:={args.mode}",
            "-p",
            f"duration:={args.duration}",
            "-p",
            "start_subscribers:=2",
        ],
        env,
        logs / f"{law}-sim.log",
    )
    t0 = time.monotonic()
    try:
        while sim.poll() is None:
            elapsed = time.monotonic() - t0
            if elapsed > args.timeout:
                raise DemoError(f"{law}: the sim did not finish within {args.timeout:g} s")
            for name, proc in (("controller", ctrl), ("recorder", rec)):
                if proc.poll() is not None:
                    raise DemoError(
                        f"{law}: {name} exited early with code {proc.returncode}"
                        f" (see {logs / f'{law}-{name}.log'})"
                    )
            size = bag.stat().st_size / 1e6 if bag.exists() else 0.0
            progress.show(f"  {law:<7} {args.mode}: {elapsed:5.1f} s wall, bag {size:5.1f} MB")
            time.sleep(0.2)
        if sim.returncode != 0:
            raise DemoError(
                f"{law}: sim_node exited with code {sim.returncode} "
                f"(see {logs / f'{law}-sim.log'})"
            )
    finally:
        rc_ctrl = children.stop(ctrl)
        rc_rec = children.stop(rec)
    if rc_rec != 0 or not bag.exists():
        raise DemoError(
            f"{law}: the recorder failed (code {rc_rec}; see {logs / f'{law}-recorder.log'})"
        )
    if rc_ctrl not in (0, -signal.SIGINT):
        progress.show(f"  {law}: controller exited with code {rc_ctrl}", final=True)
    progress.show(
        f"  {law:<7} {args.mode}: done in {time.monotonic() - t0:.1f} s -> {bag}", final=True
    )


def _offline_run(law: str, args: argparse.Namespace, bag: Path, progress: Progress) -> None:
    from arm2dof_sim import engine, recording

    t0 = time.monotonic()
    progress.show(f"  {law:<7} offline: running {args.duration:g} s ...", final=False)
    scenario = engine.default_scenario(law, args.variant, duration=args.duration)
    recording.write_run(engine.run(scenario), bag)
    progress.show(
        f"  {law:<7} offline: done in {time.monotonic() - t0:.1f} s -> {bag}", final=True
    )


def _new_run_dir(out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    for i in range(100):
        run_dir = out / (stamp if i == 0 else f"{stamp}-{i}")
        try:
            run_dir.mkdir()
        except FileExistsError:
            continue
        return run_dir
    raise DemoError(f"cannot create a fresh run directory in {out}")


def _point_latest(out: Path, run_dir: Path) -> None:
    link = out / "latest"
    with contextlib.suppress(OSError):
        if link.is_symlink():
            link.unlink()
        if not link.exists():
            link.symlink_to(run_dir.name)


def run_demo(args: argparse.Namespace) -> Path:
    """Run the demo; return the run directory."""
    laws = _laws(args.laws)
    if not (args.duration > 0.0):
        raise DemoError(f"--duration must be > 0, got {args.duration}")
    run_dir = _new_run_dir(args.out)
    bags_dir = run_dir / "bags"
    bags_dir.mkdir()
    progress = Progress()
    domain = args.domain_id if args.domain_id is not None else random.randint(150, 230)
    print(
        f"arm2dof demo: {', '.join(laws)} ({args.mode}, {args.duration:g} s each) -> "
        f"{run_dir}" + ("" if args.mode == "offline" else f" [ROS_DOMAIN_ID={domain}]")
    )
    children = Children()
    env = child_env(run_dir, domain)
    bags: list[Path] = []
    t0 = time.monotonic()
    with _sigterm_as_interrupt():
        try:
            for law in laws:
                bag = bags_dir / f"{law}.mcap"
                if args.mode == "offline":
                    _offline_run(law, args, bag, progress)
                else:
                    _ros_run(law, args, run_dir, bag, env, children, progress)
                bags.append(bag)
        finally:
            children.stop_all()
    from arm2dof_control.analysis.cli import summary
    from arm2dof_control.analysis.report import analyze

    report = analyze(bags, run_dir / "report")
    print()
    print(summary(report))
    print(f"\nbags:   {bags_dir}\nreport: {run_dir / 'report' / 'index.html'}")
    print(f"total:  {time.monotonic() - t0:.1f} s")
    _point_latest(args.out, run_dir)
    return run_dir


def demo_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof demo``; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.mode != "offline":
        from arm2dof_control.rosenv import require_ros

        require_ros("arm2dof demo", hint="or run --mode offline, which needs no ROS")
    try:
        run_demo(args)
    except KeyboardInterrupt:
        print("\narm2dof demo: interrupted; all child processes were stopped", file=sys.stderr)
        return 130
    except (DemoError, FileNotFoundError, ValueError) as exc:
        print(f"arm2dof demo: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(demo_main())
