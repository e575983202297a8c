"""``arm2dof analyze BAG [BAG ...] --out DIR``: bags -> metrics, the paper's figures, a report.

Also runs as ``python -m arm2dof_control.analysis.cli``. Exit codes: 0 done, 1 analysis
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
from arm2dof_control.analysis.metrics import DEFAULT_TRANSIENT_S, HF_CUTOFF_HZ, MetricError
from arm2dof_control.analysis.report import AnalysisError, analyze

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


def _mrad(x: Any) -> str:
    return "-" if x is None else f"{x * 1e3:.3f}"


def _fmt(x: Any) -> str:
    return "-" if x is None else f"{x:.4g}"


def _err(block: dict[str, Any] | None, joint: str, key: str) -> tuple[Any, str]:
    """``(value, which error)`` of an error metric: the true error where the bag has it."""
    if block is None:
        return None, ""
    v = block["joints"][joint]
    te = v.get("true_error")
    if te is not None:
        return te[key], "true"
    return v[key], "meas"


def summary(report: dict[str, Any]) -> str:
    """The metrics table printed after a run: every column names its unit; errors are of
    the true position where the bag has it (column ``error``), whole run and after the
    transient window."""
    cut = f">={report['transient_s']:g}s"
    lines = [
        f"{'run':<20} {'law':<7} {'seg':>3} {'joint':<8} {'error':<5} "
        f"{'RMSE (mrad)':>11} {'RMSE ' + cut:>11} {'max|e| (mrad)':>13} {'max ' + cut:>10} "
        f"{'rms tau (N m)':>13} {'tv tau (N m/s)':>14}",
        f"{'':<20} {'':<7} {'':>3} {'':<8} {'':<5} {'':>11} {'(mrad)':>11} {'':>13} "
        f"{'(mrad)':>10}",
    ]
    for r in report["runs"]:
        for s in r["segments"]:
            for joint in JOINTS:
                rm, which = _err(s, joint, "rmse")
                mx, _ = _err(s, joint, "max_abs_error")
                rma, _ = _err(s.get("after"), joint, "rmse")
                mxa, _ = _err(s.get("after"), joint, "max_abs_error")
                v = s["joints"][joint]
                lines.append(
                    f"{r['name'][:20]:<20} {s['law']:<7} {s['index']:>3} {joint:<8} {which:<5} "
                    f"{_mrad(rm):>11} {_mrad(rma):>11} {_mrad(mx):>13} {_mrad(mxa):>10} "
                    f"{_fmt(v['rms_torque']):>13} {_fmt(v['tv_torque']):>14}"
                )
    lines[1] = lines[1].rstrip()
    lines.append(report["ordering"]["sentence"])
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
