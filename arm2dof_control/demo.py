"""``arm2dof demo``: SMC vs NISMC vs HNISMC in simulation -> one bag per law -> a report.

Modes: ``lockstep`` (default; real ROS 2 processes: sim_node in lockstep + controller_node +
recorder_node, deterministic and faster than real time), ``realtime`` (the same processes on
the wall clock), ``emulated`` (the real arm's path: loopback CAN hub + drive_emulator +
drive_node with the law in-process at each SYNC + recorder_node, docs/hardware.md) and
``offline`` (the offline engine, no ROS). Each run gets a fresh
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
import os
import random
import signal
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

from arm2dof_control.laws import READINGS, preset_name
from arm2dof_control.processes import ProcessGroup, module_argv, sigterm_as_interrupt
from arm2dof_sim.engine import ScenarioError, add_law_options, parse_laws

MODES = ("lockstep", "realtime", "emulated", "offline")


class DemoError(RuntimeError):
    """A demo run failed; the message says which step and why."""


class _DeprecatedAlias(argparse.Action):
    """A hidden old option name: stores into the new one's ``dest``, warns in one line."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str, **kw: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(
            f"{parser.prog}: warning: {option_string} is deprecated; use {self.new}",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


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
        help="lockstep (ROS, default), realtime (ROS, wall clock), emulated (ROS, drive node "
        "and emulated drives over CAN, SYNC-driven time) or offline",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("demo_out"),
        help="parent directory of the run directories (default: ./demo_out)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=10.0,
        help="seconds of simulated time per law (default 10; emulated: SYNC count x period)",
    )
    add_law_options(p)
    p.add_argument(  # the old name of --reading
        "--variant",
        dest="reading",
        choices=tuple(READINGS),
        action=_DeprecatedAlias,
        new="--reading",
        help=argparse.SUPPRESS,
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
    try:
        return parse_laws(text)
    except ScenarioError as exc:
        raise DemoError(str(exc)) from None


class Progress:
    """One status line, rewritten in place on a terminal, printed sparsely otherwise."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = sys.stdout if stream is None else stream  # the stream of the moment
        self.tty = self.stream.isatty()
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


def child_env(run_dir: Path, domain_id: int) -> dict[str, str]:
    """Environment for the demo's ROS processes (loopback discovery, private domain)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("ROS_LOG_DIR", str(run_dir / "logs"))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _ros_run(
    law: str,
    args: argparse.Namespace,
    bag: Path,
    children: ProcessGroup,
    progress: Progress,
) -> None:
    """One law as ROS processes: recorder + controller + sim; returns when the bag is closed."""
    from arm2dof_control.paths import config_path

    lockstep = args.mode == "lockstep"
    preset = config_path(preset_name(law, args.reading))
    sim_cfg = config_path("sim_default")
    rec = children.start(
        f"{law}-recorder",
        module_argv("arm2dof_control.recorder_node", "--ros-args", "-p", f"output:={bag}"),
    )
    ctrl = children.start(
        f"{law}-controller",
        module_argv(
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
        ),
    )
    sim = children.start(
        f"{law}-sim",
        module_argv(
            "arm2dof_sim.sim_node",
            "--ros-args",
            "--params-file",
            str(sim_cfg),
            "-p",
            f"mode:={args.mode}",
            "-p",
            f"duration:={args.duration}",
            "-p",
            "start_subscribers:=2",  # the controller and the recorder
            "-p",
            "start_recorder:=true",  # the start barrier: every recorded topic matched
        ),
    )
    t0 = time.monotonic()
    try:
        while sim.running():
            elapsed = time.monotonic() - t0
            if elapsed > args.timeout:
                raise DemoError(f"{law}: the sim did not finish within {args.timeout:g} s")
            for name, proc in (("controller", ctrl), ("recorder", rec)):
                code = proc.poll()
                if code is not None:
                    raise DemoError(
                        f"{law}: {name} exited early with code {code} (see {proc.log_path})"
                    )
            size = bag.stat().st_size / 1e6 if bag.exists() else 0.0
            progress.show(f"  {law:<7} {args.mode}: {elapsed:5.1f} s wall, bag {size:5.1f} MB")
            time.sleep(0.2)
        if sim.poll() != 0:
            raise DemoError(f"{law}: sim_node exited with code {sim.poll()} (see {sim.log_path})")
    finally:
        # Lockstep: the controller publishes only in answer to samples, so it outlives the
        # recorder's quiet drain (its last messages may still be in flight to it). Real
        # time: it sends safe torque on its own once the samples stop, so it goes first.
        if lockstep:
            rc_rec = rec.stop(timeout=10.0)
            rc_ctrl = ctrl.stop(timeout=10.0)
        else:
            rc_ctrl = ctrl.stop(timeout=10.0)
            rc_rec = rec.stop(timeout=10.0)
    if rc_rec != 0 or not bag.exists():
        last = rec.tail(1).strip()
        raise DemoError(f"{law}: the recorder failed (code {rc_rec}: {last}; see {rec.log_path})")
    if rc_ctrl not in (0, -signal.SIGINT):
        progress.show(f"  {law}: controller exited with code {rc_ctrl}", final=True)
    progress.show(
        f"  {law:<7} {args.mode}: done in {time.monotonic() - t0:.1f} s -> {bag}", final=True
    )


def _emulated_topics() -> list[str]:
    """What the recorder records in ``emulated`` mode: the drive node's outputs (no
    sim_node, so no true joint states: the emulated arm's simulator is behind the CAN bus).
    Not /diagnostics: its only publisher here (the drive node) sends it from its start,
    before any run, and a recorder that subscribes later would report those as lost."""
    from arm2dof_control import interface as ifc

    return [
        t.path
        for t in (
            ifc.JOINT_STATES,
            ifc.DRIVE_COMMAND,
            ifc.DRIVE_REFERENCE,
            ifc.DRIVE_CONTROL_STATE,
        )
    ]


def _drive_params(law: str, args: argparse.Namespace, path: Path) -> Path:
    """The drive node's parameter file for ``law``: the default scenario's controller
    section (nominal model, reference) and the law's preset, as controller_node gets them."""
    from arm2dof_control import interface as ifc
    from arm2dof_control import schema
    from arm2dof_control.params import preset_values
    from arm2dof_sim.engine import default_scenario
    from arm2dof_sim.params import scenario_values

    values = {
        **scenario_values(default_scenario())[ifc.CONTROLLER_NODE],
        **preset_values(preset_name(law, args.reading)),
    }
    path.write_text(schema.yaml_text({ifc.DRIVE_NODE: values}))
    return path


def _lifecycle(children: ProcessGroup, law: str, transition: str, timeout: float) -> None:
    """``arm2dof lifecycle set /arm2dof_drive TRANSITION`` as a child; DemoError if refused."""
    from arm2dof_control import interface as ifc

    proc = children.start(
        f"{law}-{transition}",
        module_argv(
            "arm2dof_control.cli",
            "lifecycle",
            "--timeout",
            f"{timeout:g}",
            "set",
            "/" + ifc.DRIVE_NODE,
            transition,
        ),
    )
    code = proc.wait(timeout + 60.0)  # + the CLI's own start on a loaded machine
    if code != 0:
        raise DemoError(f"{law}: {transition} of the drive node failed: {proc.tail(2).strip()}")


def _emulated_run(
    law: str,
    args: argparse.Namespace,
    bag: Path,
    children: ProcessGroup,
    progress: Progress,
) -> None:
    """One law through the CAN chain: hub, emulator, drive node (internal control, lockstep
    with the emulator) and recorder; configure + activate; the run ends itself after
    ``duration`` of SYNC time (drive node ``duration``); deactivate; the bag is closed."""
    import re

    from arm2dof_control.paths import config_path

    t0 = time.monotonic()
    ready = min(60.0, args.timeout)
    hub = children.start(
        f"{law}-canbus", module_argv("arm2dof_control.cli", "canbus", "--port", "0")
    )
    hub.wait_ready(log_line="serving", timeout=ready, what="the CAN hub")
    found = re.search(r"serving (ws://\S+)", hub.output())
    if found is None:
        raise DemoError(f"{law}: the CAN hub did not say where it serves: {hub.tail(2)}")
    url = found.group(1)
    emu = children.start(
        f"{law}-emulator", module_argv("arm2dof_control.drive.emulator", "--channel", url)
    )
    emu.wait_ready(log_line="drive_emulator: ready", timeout=ready, what="the emulator")
    topics = _emulated_topics()
    rec = children.start(
        f"{law}-recorder",
        module_argv(
            "arm2dof_control.recorder_node",
            "--ros-args",
            "-p",
            f"output:={bag}",
            "-p",
            "topics:=[" + ", ".join(f"'{t}'" for t in topics) + "]",
        ),
    )
    # The recorder first, then the drive node: its topics appear in the recorder's graph.
    rec.wait_ready(log_line="ready: 0 topics", timeout=ready, what="the recorder")
    params = _drive_params(law, args, children.log_dir / f"{law}-drive.yaml")
    drive = children.start(
        f"{law}-drive",
        module_argv(
            "arm2dof_control.drive_node",
            "--ros-args",
            "--params-file",
            str(config_path("epos4_ec45")),  # the drive profile
            "--params-file",
            str(params),
            "-p",
            "can.interface:=remote",
            "-p",
            f"can.channel:={url}",
            # Lockstep with the emulator: the next SYNC once a cycle is done, and a TPDO is
            # waited for (never skipped), so the run is deterministic on a loaded machine.
            "-p",
            "pace:=false",
            "-p",
            "tpdo_timeout:=2.0",
            "-p",
            f"duration:={args.duration!r}",
        ),
    )
    drive.wait_ready(log_line="; unconfigured", timeout=ready, what="the drive node")
    # Every topic subscribed and matched before the first cycle: nothing lost at the start.
    rec.wait_ready(log_line=f"ready: {len(topics)} topics", timeout=ready, what="the recorder")
    _lifecycle(children, law, "configure", 20.0)
    _lifecycle(children, law, "activate", 20.0)
    try:
        while "run done:" not in drive.output():
            elapsed = time.monotonic() - t0
            if elapsed > args.timeout:
                raise DemoError(f"{law}: the run did not finish within {args.timeout:g} s")
            if "error path" in drive.output():
                raise DemoError(f"{law}: drive fault: {drive.tail(3).strip()}")
            for name, proc in (("drive node", drive), ("emulator", emu), ("recorder", rec)):
                code = proc.poll()
                if code is not None:
                    raise DemoError(
                        f"{law}: {name} exited early with code {code} (see {proc.log_path})"
                    )
            size = bag.stat().st_size / 1e6 if bag.exists() else 0.0
            progress.show(f"  {law:<7} emulated: {elapsed:5.1f} s wall, bag {size:5.1f} MB")
            time.sleep(0.2)
        _lifecycle(children, law, "deactivate", 20.0)
    finally:
        rc_rec = rec.stop(timeout=10.0)  # the drive node publishes nothing after its run
        for proc in (drive, emu, hub):
            proc.stop(timeout=10.0)
    if rc_rec != 0 or not bag.exists():
        last = rec.tail(1).strip()
        raise DemoError(f"{law}: the recorder failed (code {rc_rec}: {last}; see {rec.log_path})")
    progress.show(
        f"  {law:<7} emulated: done in {time.monotonic() - t0:.1f} s -> {bag}", final=True
    )


def _offline_run(law: str, args: argparse.Namespace, bag: Path, progress: Progress) -> None:
    from arm2dof_sim import engine, recording

    t0 = time.monotonic()
    progress.show(f"  {law:<7} offline: running {args.duration:g} s ...", final=False)
    scenario = engine.default_scenario(law, args.reading, duration=args.duration)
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
    bags: list[Path] = []
    t0 = time.monotonic()
    children = ProcessGroup(run_dir / "logs", env=child_env(run_dir, domain))
    with sigterm_as_interrupt(), children:
        for law in laws:
            bag = bags_dir / f"{law}.mcap"
            if args.mode == "offline":
                _offline_run(law, args, bag, progress)
            elif args.mode == "emulated":
                _emulated_run(law, args, bag, children, progress)
            else:
                _ros_run(law, args, bag, children, progress)
            bags.append(bag)
    from arm2dof_control.analysis.cli import summary, warnings
    from arm2dof_control.analysis.report import analyze
    from arm2dof_control.laws import reading_matters

    labels = [f"{law} ({args.reading})" if reading_matters(law) else law for law in laws]
    scenario = f"default scenario (docs/scenario.md), {args.duration:g} s, {args.mode}"
    report = analyze(bags, run_dir / "report", labels=labels, scenario=scenario)
    for line in warnings(report):
        print(f"arm2dof demo: warning: {line}", file=sys.stderr)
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
