"""``arm2dof analyze BAG [BAG ...] --out DIR``: bags -> metrics, the paper's figures, a report.

Also runs as ``python -m arm2dof_control.apps.analyze``. Exit codes: 0 done, 1 analysis
error (one line on stderr, nothing written), 2 bad command line (including an output
folder that cannot be created or written). What a bag says is missing from it (a crash
truncation, a write error, messages missing against the publishers' sequence numbers) is
one ``warning:`` line per item on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from arm2dof_control.analysis.extract import JOINTS, ExtractError
from arm2dof_control.analysis.metrics import (
    DEFAULT_TRANSIENT_S,
    ERROR_BASES,
    HF_CUTOFF_HZ,
    MetricError,
    describe,
)
from arm2dof_control.analysis.report import AnalysisError, analyze, trajectory_markdown

PROG = "arm2dof analyze"


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Analyse arm2dof bags (ours, or `ros2 bag record -s mcap` folders / .mcap files): "
            "per-joint tracking and torque metrics per law segment, the paper's Figs. 5-7, "
            "metrics.json, metrics.csv and index.html in DIR."
        ),
    )
    p.add_argument("bags", nargs="+", metavar="BAG", help=".mcap file or rosbag2 folder")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--transient",
        type=float,
        default=None,
        metavar="S",
        help="every metric is reported over the whole run and again after the first S "
        f"seconds of each run (default {DEFAULT_TRANSIENT_S:g}; runs shorter than the "
        "default just have no 'after' metrics)",
    )
    p.add_argument(
        "--label",
        action="extend",
        nargs="+",
        default=[],
        metavar="NAME",
        help="run names, one per bag in order; a law name (smc/nismc/hnismc) in it is used "
        "when the bag does not record the law",
    )
    p.add_argument(
        "--cutoff",
        type=float,
        default=HF_CUTOFF_HZ,
        metavar="HZ",
        help=f"cut-off of the high-frequency torque power share (default {HF_CUTOFF_HZ:g})",
    )
    p.add_argument(
        "--scenario",
        default="",
        metavar="TEXT",
        help="name of the runs' scenario, shown in the figures' titles",
    )
    p.add_argument(
        "--formats",
        default="png",
        metavar="LIST",
        help="figure formats: png plus any of svg, pdf (comma-separated; default png)",
    )
    p.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        metavar="NM",
        help="torque limit for the saturation fraction of bags without ~/state",
    )
    return p


def _err(block: dict[str, Any] | None, joint: str, key: str) -> tuple[Any, str]:
    """``(value, which error)`` of an error metric: the true error where the bag has it."""
    if block is None:
        return None, ""
    v = block["joints"][joint]
    te = v.get("true_error")
    if te is not None:
        return te[key], "true"
    return v[key], "meas"


#: The console table's metric columns: (name, unit, metric, window, scale to the unit).
COLUMNS: tuple[tuple[str, str, str, str, float], ...] = (
    ("RMSE", "mrad", "rmse", "all", 1e3),
    ("RMSE {cut}", "mrad", "rmse", "after", 1e3),
    ("max|e|", "mrad", "max_abs_error", "all", 1e3),
    ("max|e| {cut}", "mrad", "max_abs_error", "after", 1e3),
    ("rms tau", "N m", "rms_torque", "all", 1.0),
    ("tv tau", "N m/s", "tv_torque", "all", 1.0),
)


def _cell(x: Any, scale: float) -> str:
    if x is None:
        return "-"
    return f"{x * scale:.3f}" if scale != 1.0 else f"{x:.4g}"


def legend(transient_s: float) -> list[str]:
    """What every column of :func:`summary` means: the metrics' own one-line definitions
    (:func:`metrics.describe`), the error bases and the window."""
    cut = f"t>={transient_s:g}s"
    seen: dict[str, str] = {}
    for name, _unit, metric, _window, _scale in COLUMNS:
        label = name.split(" {")[0]
        seen.setdefault(label, describe(metric))
    lines = ["legend (docs/metrics.md):"]
    lines += [f"  {k}: {v}" for k, v in seen.items()]
    lines.append(
        f"  {cut}: over the samples from {transient_s:g} s after the start on (the start "
        "transient left out); other columns: the whole run"
    )
    lines += [f"  error {k}: the error metrics are of e = {v}" for k, v in ERROR_BASES.items()]
    lines.append("  seg: law segment of the run (a law switch mid-run starts a new one)")
    return lines


def summary(report: dict[str, Any]) -> str:
    """The metrics table printed after a run, then its legend: every column header names
    its unit; errors are of the true position where the bag has it (column ``error`` says
    which, per row), over the whole run and after the transient window."""
    cut = f"t>={report['transient_s']:g}s"
    heads = [f"{n.format(cut=cut)} [{u}]" for n, u, *_ in COLUMNS]
    lines = [
        f"{'run':<20} {'law':<7} {'seg':>3} {'joint':<8} {'error':<5} "
        + " ".join(f"{h:>{max(len(h), 9)}}" for h in heads)
    ]
    for r in report["runs"]:
        for s in r["segments"]:
            for joint in JOINTS:
                _, which = _err(s, joint, "rmse")
                cells = []
                for h, (_n, _u, metric, window, scale) in zip(heads, COLUMNS, strict=True):
                    block = s if window == "all" else s.get("after")
                    if metric in ("rms_torque", "tv_torque"):
                        x = None if block is None else block["joints"][joint][metric]
                    else:
                        x, _ = _err(block, joint, metric)
                    cells.append(f"{_cell(x, scale):>{max(len(h), 9)}}")
                lines.append(
                    f"{r['name'][:20]:<20} {s['law']:<7} {s['index']:>3} {joint:<8} {which:<5} "
                    + " ".join(cells)
                )
    lines += ["", *legend(report["transient_s"]), "", report["ordering"]["sentence"]]
    per_segment = trajectory_markdown(report)
    if per_segment:
        lines += ["", "Tracking error per trajectory segment (e = q_d - q, measured):"]
        lines.append(per_segment)
    return "\n".join(lines)


def warnings(report: dict[str, Any]) -> list[str]:
    """One line per thing a run's bag says is missing (``<run>: <what>``)."""
    return [f"{r['name']}: {w}" for r in report["runs"] for w in r.get("warnings", [])]


def prepare_out(out: str) -> list[Path]:
    """Create the output folder ``out`` (and missing parents) and check that a file can be
    written in it; return the folders created (to remove again if the analysis fails).
    Raises ValueError with the reason."""
    if not out.strip():
        raise ValueError("--out: empty path")
    path = Path(out)
    missing = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        _remove(missing)
        raise ValueError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    return missing


def _remove(created: list[Path]) -> None:
    for p in created:  # deepest first
        with contextlib.suppress(OSError):
            os.rmdir(p)


def analyze_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof analyze``; returns the exit code."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        created = prepare_out(args.out)
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    try:
        report = analyze(
            args.bags,
            args.out,
            transient=args.transient,
            labels=args.label,
            cutoff_hz=args.cutoff,
            torque_limit=args.torque_limit,
            scenario=args.scenario,
            formats=[f.strip() for f in args.formats.split(",") if f.strip()],
            progress=True,
        )
    except (ExtractError, AnalysisError, MetricError, OSError) as exc:
        _remove(created)
        text = f"{exc.filename}: {exc.strerror}" if isinstance(exc, OSError) else str(exc)
        print(f"{PROG}: error: {' '.join(text.split())}", file=sys.stderr)
        return 1
    for line in warnings(report):
        print(f"{PROG}: warning: {line}", file=sys.stderr)
    print(summary(report))
    print(f"report: {Path(args.out) / 'index.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(analyze_main())
