"""Shared benchmark machinery: figures, tables, JSON results, timing, ROS env, processes.

Every benchmark compares against a baseline measured in the same run, because this
machine is shared and noisy. A figure is ``{"name", "value", "unit", "baseline", "ratio",
"goal", "met"}`` with ``ratio = value / baseline`` (always this way round; the goal says
which direction is good). Results go to ``<out>/<bench>.json`` (default ``bench/results``)
with the machine they came from.

Importing this module puts the repository root first on ``sys.path`` so the benchmarks
measure the source tree, not a possibly stale installed copy. Child processes are
``arm2dof_control.apps.processes`` ones; :class:`Proc` adds CPU sampling.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import operator
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BENCH_DIR = REPO / "bench"
RESULTS_DIR = BENCH_DIR / "results"
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from arm2dof_control.apps.processes import (  # noqa: E402 (after the path)
    Process,
    ProcessGroup,
    module_argv,
)

SCHEMA_KEYS: tuple[str, ...] = ("name", "value", "unit", "baseline", "ratio", "goal", "met")
_OPS: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    ">=": operator.ge,
    "==": operator.eq,
}


@dataclass(frozen=True)
class Goal:
    """One condition ``<field> <op> <threshold>`` on a figure's ``value`` or ``ratio``."""

    field: str
    op: str
    threshold: float

    def check(self, value: float | None, ratio: float | None) -> bool | None:
        """True/False, or None when the quantity it tests is unknown (not finite)."""
        x = value if self.field == "value" else ratio
        if x is None or not math.isfinite(x):
            return None
        return _OPS[self.op](x, self.threshold)

    def __str__(self) -> str:
        return f"{self.field} {self.op} {self.threshold:g}"


def goal(*conditions: str) -> tuple[Goal, ...]:
    """Parse conditions like ``"value <= 10"``, ``"ratio >= 0.8"`` into goals."""
    out: list[Goal] = []
    for cond in conditions:
        fld, op, thr = cond.split()
        if fld not in ("value", "ratio") or op not in _OPS:
            raise ValueError(f"bad goal {cond!r}")
        out.append(Goal(fld, op, float(thr)))
    return tuple(out)


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class Figure:
    """One measured number, its same-run baseline and the goal it is judged against."""

    name: str
    value: float | None
    unit: str
    baseline: float | None = None
    goals: tuple[Goal, ...] = ()
    note: str = ""

    @property
    def ratio(self) -> float | None:
        """``value / baseline`` (None without a usable baseline)."""
        v, b = _num(self.value), _num(self.baseline)
        if v is None or b is None or b == 0.0:
            return None
        return v / b

    @property
    def met(self) -> bool | None:
        """All goals hold (None: no goal, or a tested quantity is unknown)."""
        if not self.goals:
            return None
        results = [g.check(_num(self.value), self.ratio) for g in self.goals]
        if any(r is None for r in results):
            return None
        return all(results)

    def record(self) -> dict[str, Any]:
        """The JSON record (schema :data:`SCHEMA_KEYS`, plus ``note`` when set)."""
        rec: dict[str, Any] = {
            "name": self.name,
            "value": _num(self.value),
            "unit": self.unit,
            "baseline": _num(self.baseline),
            "ratio": self.ratio,
            "goal": " and ".join(str(g) for g in self.goals) or None,
            "met": self.met,
        }
        if self.note:
            rec["note"] = self.note
        return rec


def machine_info() -> dict[str, Any]:
    """CPU model, core count, load, Python/numpy versions, git commit and date."""
    cpu = platform.processor() or "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    import numpy

    commit = "unknown"
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        commit = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        dirty = subprocess.run(
            [
                "git",
                "-C",
                str(REPO),
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                "arm2dof_control",
                "arm2dof_sim",
                "bench",
            ],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        if dirty:
            commit += " + uncommitted changes"  # the measured tree is not exactly the commit
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_avg_1m": round(load[0], 2),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "commit": commit,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def parser(description: str) -> argparse.ArgumentParser:
    """Argument parser with the flags every benchmark takes (``--quick``, ``--out``)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--quick", action="store_true", help="short smoke run (CI)")
    ap.add_argument(
        "--out", type=Path, default=RESULTS_DIR, help="directory for <bench>.json results"
    )
    return ap


def _fmt(x: float | None) -> str:
    if x is None:
        return "-"
    ax = abs(x)
    if ax != 0.0 and (ax >= 1e6 or ax < 1e-3):
        return f"{x:.3g}"
    if ax >= 100:
        return f"{x:.0f}"
    return f"{x:.3g}"


def table(figures: Sequence[Figure], title: str = "") -> str:
    """Plain-text table of figures (name, value, unit, baseline, ratio, goal, met)."""
    rows = [("figure", "value", "unit", "baseline", "ratio", "goal", "met")]
    for f in figures:
        r = f.record()
        met = {True: "yes", False: "NO", None: "-"}[r["met"]]
        rows.append(
            (
                f.name,
                _fmt(r["value"]),
                f.unit,
                _fmt(r["baseline"]),
                _fmt(r["ratio"]),
                r["goal"] or "-",
                met,
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [title] if title else []
    for k, row in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by None (strict JSON), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


def write_results(
    bench: str,
    figures: Sequence[Figure],
    out: Path,
    *,
    quick: bool,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write ``out/<bench>.json`` and print the table; return the path written."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{bench}.json"
    doc = {
        "bench": bench,
        "quick": quick,
        "machine": machine_info(),
        "figures": [f.record() for f in figures],
        "extra": json_safe(extra or {}),
    }
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    tmp.replace(path)
    print(table(figures, title=f"== {bench}{' (quick)' if quick else ''} =="))
    print(f"-> {path}")
    return path


# ---------------------------------------------------------------- timing


@dataclass(frozen=True)
class Timing:
    """Per-call times (s) of repeated batches: ``best`` (min), ``median`` and all batches."""

    best: float
    median: float
    batches: tuple[float, ...]
    calls_per_batch: int


def time_per_call(
    fn: Callable[[], object],
    *,
    calls: int,
    repeats: int,
    max_seconds: float,
    warmup: int = 100,
) -> Timing:
    """Time ``fn()`` in ``repeats`` batches of ``calls``; stop early after ``max_seconds``.

    The loop is bounded in count (``repeats * calls``) and in time (``max_seconds``,
    checked between batches; at least one batch always runs).
    """
    for _ in range(warmup):
        fn()
    batches: list[float] = []
    deadline = time.perf_counter() + max_seconds
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(calls):
            fn()
        batches.append((time.perf_counter_ns() - t0) * 1e-9 / calls)
        if time.perf_counter() > deadline:
            break
    return Timing(min(batches), statistics.median(batches), tuple(batches), calls)


def percentile(xs: Sequence[float], p: float) -> float:
    """Linear-interpolated percentile ``p`` (0-100) of ``xs`` (NaN when empty)."""
    if not xs:
        return math.nan
    s = sorted(xs)
    k = (len(s) - 1) * p / 100.0
    lo = math.floor(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


# ---------------------------------------------------------------- processes and ROS


#: ROS domain ids reserved for the benchmarks (100-119), one range per bench.
#: ``--quick`` runs (the CI smoke test) use their own ids, so they can run beside a full run.
#: Full runs: lockstep 100-104, realtime 105-110, recorder 111-112; quick: 113-119. The
#: range is full, so flood (full 113-116, quick 118-119) and soak (117, full and quick)
#: share ids with the other quick runs: they run one at a time (run_all, the smoke test),
#: and never beside a quick run of another bench. drive (internal, external; its baseline
#: uses no ROS) shares too: full 117-118, quick 100-101 (lockstep's full-run ids).
DOMAINS: dict[str, int] = {
    "lockstep": 100,
    "realtime": 105,
    "recorder": 111,
    "flood": 113,
    "soak": 117,
    "drive": 117,
    "watchdog": 117,
}
QUICK_DOMAINS: dict[str, int] = {
    "lockstep": 113,
    "realtime": 116,
    "recorder": 118,
    "flood": 118,
    "soak": 117,
    "drive": 100,
    "watchdog": 100,
}


def domain_base(bench: str, quick: bool, override: int | None) -> int:
    """First ROS domain id of ``bench`` (``--domain`` overrides)."""
    if override is not None:
        return override
    return (QUICK_DOMAINS if quick else DOMAINS)[bench]


CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def ros_env(domain_id: int, tmp: Path, extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for a ROS process: loopback-only DDS, own domain, logs under ``tmp``."""
    own = os.environ.get("ARM2DOF_TEST_DOMAINS", "")  # a session's own range, e.g. 160-169
    lo, _, hi = own.partition("-")
    mine = own != "" and int(lo) <= domain_id <= int(hi or lo)
    if not (100 <= domain_id <= 119 or mine):
        raise ValueError(
            f"benchmark ROS_DOMAIN_ID must be in 100-119 or ARM2DOF_TEST_DOMAINS, got {domain_id}"
        )
    env = dict(os.environ)
    venv = Path(sys.executable).resolve().parent.parent
    env.update(
        {
            "AMENT_PREFIX_PATH": env.get("AMENT_PREFIX_PATH") or str(REPO / ".venv"),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "ROS_DOMAIN_ID": str(domain_id),
            "ROS_LOG_DIR": str(tmp / "ros_log"),
            "ROS_HOME": str(tmp / "ros_home"),
            "RCUTILS_LOGGING_BUFFERED_STREAM": "1",
            "PYTHONPATH": os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH", "")) if p),
            "PYTHONUNBUFFERED": "1",
        }
    )
    if not (Path(env["AMENT_PREFIX_PATH"]) / "share").exists():
        env["AMENT_PREFIX_PATH"] = str(venv)
    env.pop("ROS_LOCALHOST_ONLY", None)
    if extra:
        env.update(extra)
    return env


@contextlib.contextmanager
def temp_dir(prefix: str) -> Iterator[Path]:
    """A temporary directory removed afterwards."""
    with tempfile.TemporaryDirectory(prefix=prefix) as d:
        yield Path(d)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time (s) of process ``pid`` from ``/proc/<pid>/stat`` (NaN if gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return math.nan
    fields = stat.rsplit(")", 1)[1].split()
    # fields[0] is field 3 (state); utime, stime are fields 14, 15.
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


class Proc(Process):
    """A benchmark child: started now in its own session, ended by PID, CPU time sampled."""

    def __init__(
        self, name: str, argv: Sequence[str], env: dict[str, str], log: Path, cwd: Path = REPO
    ) -> None:
        super().__init__(name, argv, log=log, env=env, cwd=cwd, new_session=True)
        self.cpu_seen = math.nan
        self.cpu_trace: list[tuple[int, float]] = []

    def cpu(self) -> float:
        """CPU seconds used so far (NaN once reaped)."""
        return cpu_seconds(self.pid) if self.running() else math.nan

    def wait_tracking_cpu(self, timeout: float, others: Sequence[Proc] = ()) -> int | None:
        """Wait at most ``timeout`` s, sampling CPU of self and ``others`` every 0.1 s.

        The last samples are left in :attr:`cpu_seen` (by name), so a child that exits on
        its own still has its CPU time (up to the last 0.1 s).
        """
        deadline = time.monotonic() + timeout
        while True:
            for p in (self, *others):
                p.sample_cpu()
            code = self.wait(0.1)
            if code is not None or time.monotonic() > deadline:
                return code

    def sample_cpu(self) -> float:
        """Append ``(time.time_ns(), cpu seconds)`` to :attr:`cpu_trace`; return the CPU."""
        c = self.cpu()
        if math.isfinite(c):
            self.cpu_seen = c
            self.cpu_trace.append((time.time_ns(), c))
        return c

    def cpu_between(self, t0_ns: int, t1_ns: int) -> float:
        """CPU seconds used between two wall times, interpolated in :attr:`cpu_trace`."""
        if len(self.cpu_trace) < 2:
            return math.nan
        ts = [float(t) for t, _ in self.cpu_trace]
        cs = [c for _, c in self.cpu_trace]
        if t0_ns < ts[0] or t1_ns > ts[-1]:
            return math.nan
        import numpy

        return float(numpy.interp(t1_ns, ts, cs) - numpy.interp(t0_ns, ts, cs))


def python_argv(script_or_module: str, *args: str) -> list[str]:
    """``[python, script, *args]`` for a path ending in .py, else ``[python, -m, module]``."""
    if script_or_module.endswith(".py"):
        return [sys.executable, script_or_module, *args]
    return module_argv(script_or_module, *args)


def params_file(path: Path, node: str) -> Path:
    """The default scenario's controller section and SMC's preset, for ``node``."""
    from arm2dof_control import ros_interface as ifc
    from arm2dof_control import schema
    from arm2dof_control.core.controller_params import preset_values
    from arm2dof_sim.offline.engine import default_scenario
    from arm2dof_sim.sim_params import scenario_values

    values = {**scenario_values(default_scenario())[ifc.CONTROLLER_NODE], **preset_values("smc")}
    path.write_text(schema.yaml_text({node: values}))
    return path


@dataclass
class DriveChain:
    """The processes :func:`drive_chain` started: the emulator, those started between, the
    drive node."""

    emulator: Proc
    between: list[Proc]
    drive: Proc

    @property
    def procs(self) -> list[Proc]:
        """Every process of the chain, in start order."""
        return [self.emulator, *self.between, self.drive]


@contextlib.contextmanager
def drive_chain(
    d: Path,
    env: dict[str, str],
    channel: str,
    rt: int,
    emulator_args: Sequence[str] = (),
    drive_args: Sequence[str] = (),
    between: Sequence[tuple[str, Sequence[str]]] = (),
) -> Iterator[DriveChain]:
    """``drive_emulator --clock wall`` (the arm on its own clock, as a real one) and
    ``drive_node`` (the default scenario's SMC, a stall of the shared machine counted as
    missed cycles, not a fault) on the loopback multicast bus ``channel``, each at
    SCHED_FIFO ``rt`` (0: the default scheduler), logs and parameter file in ``d``; the
    ``(name, argv)`` processes of ``between`` are started after the emulator is ready and
    before the drive node. Yields once the drive node is ready (unconfigured); every
    process is ended (by PID, newest first) on leaving."""
    from arm2dof_control import ros_interface as ifc
    from arm2dof_control.drive.canopen.bus import UDP_MULTICAST

    with ProcessGroup(d) as group:
        emu = group.add(
            Proc(
                "emulator",
                python_argv(
                    "arm2dof_sim.drive_emulator",
                    *("--channel", channel, "--clock", "wall", "--rt-priority", str(rt)),
                    *emulator_args,
                ),
                env,
                d / "emulator.log",
            )
        )
        emu.wait_ready(log_line="drive_emulator: ready", timeout=60.0)
        others = [group.add(Proc(name, argv, env, d / f"{name}.log")) for name, argv in between]
        drive = group.add(
            Proc(
                "drive",
                python_argv(
                    "arm2dof_control.nodes.drive_node",
                    "--ros-args",
                    *("--params-file", str(params_file(d / "drive.yaml", ifc.DRIVE_NODE))),
                    *("-p", f"can.interface:={UDP_MULTICAST}", "-p", f"can.channel:={channel}"),
                    *("-p", "max_missed_cycles:=1000"),
                    *drive_args,
                ),
                env,
                d / "drive.log",
            )
        )
        drive.wait_ready(log_line="; unconfigured", timeout=60.0)
        yield DriveChain(emu, others, drive)
