"""``arm2dof demo``: SMC vs NISMC vs HNISMC in simulation -> one bag per law -> a report.

Modes: ``lockstep`` (default; real ROS 2 processes: sim_node in lockstep + controller_node +
recorder_node, deterministic and faster than real time), ``realtime`` (the same processes on
the wall clock), ``emulated`` (the real arm's path: loopback multicast CAN bus + drive_emulator +
drive_node with the law in-process at each SYNC + recorder_node, docs/hardware.md) and
``offline`` (the offline engine, no ROS). Each run gets a fresh directory
``OUT/<timestamp>/`` with ``bags/<law>/`` (a rosbag2 bag folder: metadata.yaml +
``<law>_0.mcap``; log times and stamps in sim time in lockstep and offline, wall clock in
realtime and emulated), ``report/`` and ``logs/``;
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
from collections.abc import Callable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from arm2dof_control.apps.processes import Process, ProcessGroup, module_argv, sigterm_as_interrupt
from arm2dof_control.apps.simulate import add_law_options, parse_laws
from arm2dof_control.core.laws import READINGS, preset_name
from arm2dof_control.errors import Arm2dofError
from arm2dof_control.progress import Progress, sim_time_of
from arm2dof_sim.offline.engine import ScenarioError

MODES = ("lockstep", "realtime", "emulated", "offline")


class DemoError(Arm2dofError, RuntimeError):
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


def demo_laws(text: str) -> list[str]:
    """The law names of a ``--laws`` value; :class:`DemoError` names unknown ones."""
    try:
        return parse_laws(text)
    except ScenarioError as exc:
        raise DemoError(str(exc)) from None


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


def _start_recorder(children: ProcessGroup, law: str, bag: Path, param: str) -> Process:
    """The recorder child of ``law`` writing ``bag``, with one more ROS parameter ``param``."""
    argv = module_argv("arm2dof_control.nodes.recorder_node", "--ros-args", "-p", f"output:={bag}")
    return children.start(f"{law}-recorder", [*argv, "-p", param])


def _ros_run(
    law: str,
    args: argparse.Namespace,
    bag: Path,
    children: ProcessGroup,
) -> None:
    """One law as ROS processes: recorder + controller + sim; returns when the bag is closed.

    Progress: the sim time of the sim node's periodic log line (from its first one, when
    the run has started), of ``--duration``."""
    from arm2dof_control.paths import config_path

    lockstep = args.mode == "lockstep"
    preset = config_path(preset_name(law, args.reading))
    sim_cfg = config_path("sim_default")
    # use_sim_time: log time = header stamp time base
    rec = _start_recorder(children, law, bag, f"use_sim_time:={str(lockstep).lower()}")
    ctrl = children.start(
        f"{law}-controller",
        module_argv(
            "arm2dof_control.nodes.controller_node",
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
            "arm2dof_sim.nodes.sim_node",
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
        _follow_run(
            law,
            args,
            t0,
            sim,
            "the sim",
            done=lambda: not sim.running(),
            ok=lambda: sim.poll() == 0,
            watched=(("controller", ctrl), ("recorder", rec)),
            label=f"{law} {args.mode}",
        )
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
        print(f"  {law}: controller exited with code {rc_ctrl}", flush=True)
    print(f"  {law:<7} {args.mode}: done in {time.monotonic() - t0:.1f} s -> {bag}", flush=True)


class _LogFollower:
    """What a child process wrote to its log since the last :meth:`read`."""

    def __init__(self, proc: Process) -> None:
        self.path = proc.log_path
        self.offset = 0

    def read(self) -> str:
        """The log's new text ("" if none, or no log yet)."""
        try:
            with open(self.path, "rb") as f:
                f.seek(self.offset)
                data = f.read()
        except OSError:
            return ""
        self.offset += len(data)
        return data.decode("utf-8", "replace")


def _follow_run(
    law: str,
    args: argparse.Namespace,
    t0: float,
    logger: Process,
    what: str,
    *,
    done: Callable[[], bool],
    watched: Sequence[tuple[str, Process]],
    label: str,
    ok: Callable[[], bool] = lambda: True,
    fault: Callable[[], str | None] = lambda: None,
) -> None:
    """Wait until ``done()``, showing the sim time of ``logger``'s log lines as progress of
    ``--duration`` (from its first such line: the run has started); full at the end if
    ``ok()``. DemoError past ``--timeout`` (since ``t0``), when ``fault()`` names one, or
    when a ``watched`` child exits first."""
    bar: Progress | None = None
    log = _LogFollower(logger)
    try:
        while not done():
            if time.monotonic() - t0 > args.timeout:
                raise DemoError(f"{law}: {what} did not finish within {args.timeout:g} s")
            why = fault()
            if why is not None:
                raise DemoError(f"{law}: {why}")
            for name, proc in watched:
                code = proc.poll()
                if code is not None:
                    raise DemoError(
                        f"{law}: {name} exited early with code {code} (see {proc.log_path})"
                    )
            t_sim = sim_time_of(log.read())
            if t_sim is not None:
                bar = bar or Progress(args.duration, label, "s")
                bar.set(t_sim)
            time.sleep(0.2)
        if bar is not None and ok():
            bar.set(args.duration)
    finally:
        if bar is not None:
            bar.close()


def _emulated_topics() -> list[str]:
    """What the recorder records in ``emulated`` mode: the drive node's outputs, as the
    bringup records them with internal control (``INTERNAL_RECORDED_TOPICS``)."""
    from arm2dof_control.apps.launch_common import INTERNAL_RECORDED_TOPICS

    return [t.path for t in INTERNAL_RECORDED_TOPICS]


def _drive_params(law: str, args: argparse.Namespace, path: Path) -> Path:
    """The drive node's parameter file for ``law``: the default scenario's controller
    section (nominal model, reference) and the law's preset, as controller_node gets them."""
    from arm2dof_control import ros_interface as ifc
    from arm2dof_control import schema
    from arm2dof_control.core.controller_params import preset_values
    from arm2dof_sim.offline.engine import default_scenario
    from arm2dof_sim.sim_params import scenario_values

    values = {
        **scenario_values(default_scenario())[ifc.CONTROLLER_NODE],
        **preset_values(preset_name(law, args.reading)),
    }
    path.write_text(schema.yaml_text({ifc.DRIVE_NODE: values}))
    return path


def _lifecycle(children: ProcessGroup, law: str, transition: str, timeout: float) -> None:
    """``arm2dof lifecycle set /arm2dof_drive TRANSITION`` as a child; DemoError if refused."""
    from arm2dof_control import ros_interface as ifc

    proc = children.start(
        f"{law}-{transition}",
        module_argv(
            "arm2dof_control.apps.cli",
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


#: The laws run emulated in this process, with the port offset of each one's bus.
_LAWS_SEEN: dict[str, int] = {}


def _emulated_run(
    law: str,
    args: argparse.Namespace,
    bag: Path,
    children: ProcessGroup,
) -> None:
    """One law through the CAN chain: emulator, drive node (internal control, lockstep
    with the emulator) and recorder; configure + activate; the run ends itself after
    ``duration`` of SYNC time (drive node ``duration``); deactivate; the bag is closed."""
    from arm2dof_control.drive.canopen.bus import UDP_MULTICAST, private_channel
    from arm2dof_control.paths import config_path

    t0 = time.monotonic()
    ready = min(60.0, args.timeout)
    # A bus of this demo's own (loopback multicast, group from its pid), one port per law.
    url = private_channel(_LAWS_SEEN.setdefault(law, len(_LAWS_SEEN)))
    from arm2dof_sim.offline.engine import default_scenario

    # The scenario's start pose, held until the first SYNC (internal control closes the loop
    # from cycle 0), as the other modes start; not the rig's rest pose.
    q0 = [str(x) for x in default_scenario().sim.q0]
    emu = children.start(
        f"{law}-emulator",
        module_argv("arm2dof_sim.drive_emulator", "--channel", url, "--q0", *q0),
    )
    emu.wait_ready(log_line="drive_emulator: ready", timeout=ready, what="the emulator")
    topics = _emulated_topics()
    rec = _start_recorder(
        children, law, bag, "topics:=[" + ", ".join(f"'{t}'" for t in topics) + "]"
    )
    # The recorder first, then the drive node: its topics appear in the recorder's graph.
    rec.wait_ready(log_line="ready: 0 topics", timeout=ready, what="the recorder")
    params = _drive_params(law, args, children.log_dir / f"{law}-drive.yaml")
    drive = children.start(
        f"{law}-drive",
        module_argv(
            "arm2dof_control.nodes.drive_node",
            "--ros-args",
            "--params-file",
            str(config_path("epos4_ec45")),  # the drive profile
            "--params-file",
            str(params),
            "-p",
            f"can.interface:={UDP_MULTICAST}",
            "-p",
            f"can.channel:={url}",
            # Lockstep with the emulator: the next SYNC once a cycle is done, and a TPDO is
            # waited for (never skipped), so the run is deterministic on a loaded machine.
            "-p",
            "pace:=false",
            # Lockstep: the emulated arm waits for each SYNC, so a stall of a loaded machine
            # harms nothing; the drives' watchdog of the master is generous here.
            "-p",
            "watchdog.consumer_timeout_ms:=2000",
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

    def fault() -> str | None:
        out = drive.output()
        return f"drive fault: {drive.tail(3).strip()}" if "error path" in out else None

    try:
        _follow_run(
            law,
            args,
            t0,
            drive,
            "the run",
            done=lambda: "run done:" in drive.output(),
            watched=(("drive node", drive), ("emulator", emu), ("recorder", rec)),
            label=f"{law} emulated",
            fault=fault,
        )
        _lifecycle(children, law, "deactivate", 20.0)
    finally:
        rc_rec = rec.stop(timeout=10.0)  # the drive node publishes nothing after its run
        for proc in (drive, emu):
            proc.stop(timeout=10.0)
    if rc_rec != 0 or not bag.exists():
        last = rec.tail(1).strip()
        raise DemoError(f"{law}: the recorder failed (code {rc_rec}: {last}; see {rec.log_path})")
    print(f"  {law:<7} emulated: done in {time.monotonic() - t0:.1f} s -> {bag}", flush=True)


def _offline_run(law: str, args: argparse.Namespace, bag: Path) -> None:
    """One law on the offline engine, then its bag; progress of each in sim seconds."""
    from arm2dof_sim.offline import engine, recording

    t0 = time.monotonic()
    scenario = engine.default_scenario(law, args.reading, duration=args.duration)

    def shown(bar: Progress) -> engine.ProgressFn:  # ticks -> the sim seconds they cover
        return lambda done, _total: bar.set(done * scenario.control_period_ns * 1e-9)

    compiled = engine.compiled_available(scenario)  # loads the kernel first: not progress
    with Progress(args.duration, f"{law} offline: simulate", "s") as bar:
        result = engine.run(scenario, compiled, progress=shown(bar))
    with Progress(args.duration, f"{law} offline: write bag", "s") as bar:
        recording.write_run(result, bag, progress=shown(bar))
    print(f"  {law:<7} offline: done in {time.monotonic() - t0:.1f} s -> {bag}", flush=True)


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


def _point_latest(out: Path, run_dir: Path) -> bool:
    """Point ``out/latest`` at ``run_dir``; False if it could not (not a symlink there)."""
    link = out / "latest"
    with contextlib.suppress(OSError):
        if link.is_symlink():
            link.unlink()
        if not link.exists():
            link.symlink_to(run_dir.name)
    return link.is_symlink() and link.resolve() == run_dir.resolve()


def run_demo(args: argparse.Namespace) -> Path:
    """Run the demo; return the run directory."""
    laws = demo_laws(args.laws)
    if not (args.duration > 0.0):
        raise DemoError(f"--duration must be > 0, got {args.duration}")
    run_dir = _new_run_dir(args.out)
    bags_dir = run_dir / "bags"
    bags_dir.mkdir()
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
            bag = bags_dir / law
            if args.mode == "offline":
                _offline_run(law, args, bag)
            elif args.mode == "emulated":
                _emulated_run(law, args, bag, children)
            else:
                _ros_run(law, args, bag, children)
            bags.append(bag)
    from arm2dof_control.analysis.report import analyze
    from arm2dof_control.apps.analyze import summary, warnings
    from arm2dof_control.core.laws import reading_matters

    labels = [f"{law} ({args.reading})" if reading_matters(law) else law for law in laws]
    scenario = f"default scenario (docs/scenario.md), {args.duration:g} s, {args.mode}"
    report = analyze(bags, run_dir / "report", labels=labels, scenario=scenario, progress=True)
    for line in warnings(report):
        print(f"arm2dof demo: warning: {line}", file=sys.stderr)
    print()
    print(summary(report))
    print(f"\nbags:   {bags_dir}\nreport: {run_dir / 'report' / 'index.html'}")
    latest = args.out / "latest"
    if _point_latest(args.out, run_dir):
        print(f"latest: {latest} -> {run_dir.name} (this run)")
    else:
        print(f"latest: {latest} is not a symlink this demo may replace; left as it is")
    print(f"total:  {time.monotonic() - t0:.1f} s")
    return run_dir


def demo_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof demo``; returns the exit code."""
    args = build_parser().parse_args(argv)
    if args.mode != "offline":
        from arm2dof_control.apps.rosenv import require_ros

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
