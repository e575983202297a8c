"""Runs -> metrics.json, metrics.csv, the three figures and index.html, written atomically.

:func:`analyze` reads every bag first and computes everything in memory; files are written
into a temporary folder and moved into ``out_dir`` only when all succeeded, so an error
leaves ``out_dir`` untouched (not even created).

metrics.json (``schema`` = :data:`SCHEMA`)::

    {"schema", "transient_s", "hf_cutoff_hz", "joints", "units",
     "runs": [{"name", "path", "law", "laws", "law_source", "duration_s", "t0_ns",
               "n_samples", "tau_source", "topics": {topic: {"type", "count"}},
               "lost", "notes", "warnings", "timing": {...} | null, "sim_clock",
               "segments": [{"index", "law", "switch_count", "t_start", "t_end",
                             "t_from", "t_to", "n_samples", "n_commands",
                             "joints": {joint: {<METRIC_NAMES>: float | null,
                                                "true_error": {<ERROR_METRICS>} | null}},
                             "after": {"t_from", "t_to", "n_samples", "n_commands",
                                       "joints": {...}} | null}],
               "trajectories": [{"index", "t0", "t_end", "end", "path_tolerance",
                                 "goal_tolerance", "goal_time", "goal", "goal_t",
                                 "segments": [{"segment", "t_start", "t_end", "t_to",
                                               "cut", "n_samples", "path_violated",
                                               "rmse": {joint: float | null},
                                               "max_abs_error": {joint: ...}}]}]}],
     "ordering": {"holds": bool | null, "sentence", "window", "error",
                  "rmse_by_law": {joint: {law: rmse}}},
     "files": [...]}

Every metric is computed twice (docs/metrics.md): over the whole segment (``joints``) and
over the part of it after the transient window (``after``; null when fewer than 2 samples
remain). The transient window is measured from the start of each run (t = 0, its first
sample). The ordering verdict uses the true error (the sim's true state) where the bags
have it, after the transient where every segment has that window.

``sim_clock`` is true for a run whose bag holds ``/clock`` messages: the sim node publishes
them only in lockstep (and the offline engine's bags have them too, but no timing). A
lockstep loop waits for every command, so its wall-clock periods and latencies time the
machine, not a control loop: index.html leaves those runs out of the loop-timing table and
says so in one line (metrics.json keeps their ``timing``).
"""

from __future__ import annotations

import csv
import html
import io
import json
import math
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm2dof_control import ros_interface as ifc
from arm2dof_control.analysis.extract import JOINTS, ExtractError, Run, Segment, load_runs
from arm2dof_control.analysis.metrics import (
    DEFAULT_TRANSIENT_S,
    ERROR_METRICS,
    HF_CUTOFF_HZ,
    METRIC_NAMES,
    TrajectoryWindow,
    error_metrics,
    goal_outcome,
    saturation_fraction,
    segment_errors,
    torque_metrics,
)
from arm2dof_control.errors import Arm2dofError

SCHEMA = "arm2dof.analysis/2"
PAPER_LAWS: tuple[str, ...] = ("smc", "nismc", "hnismc")
UNITS: dict[str, str] = {
    "rmse": "rad",
    "mae": "rad",
    "max_abs_error": "rad",
    "iae": "rad s",
    "ise": "rad^2 s",
    "itae": "rad s^2",
    "rms_torque": "N m",
    "peak_torque": "N m",
    "effort": "N^2 m^2 s",
    "tv_torque": "N m / s",
    "hf_power_share": "1",
    "saturation_fraction": "1",
    "timing": "s (fractions: 1)",
}
OUTPUT_FILES: tuple[str, ...] = (
    "metrics.json",
    "metrics.csv",
    "position.png",
    "error.png",
    "input.png",
    "index.html",
)


class AnalysisError(Arm2dofError, ValueError):
    """The analysis cannot run as asked (bad option, unusable output folder)."""


def _window(t: np.ndarray, seg: Segment, last: bool, transient: float) -> np.ndarray:
    return np.asarray(seg.mask(t, last) & (t >= transient - 1e-12), dtype=np.bool_)


def _block(
    run: Run,
    seg: Segment,
    transient: float,
    cutoff_hz: float,
    torque_limit: float | None,
) -> dict[str, Any]:
    """Per-joint metrics of the samples of ``seg`` with ``t >= transient``."""
    last = seg.index == len(run.segments) - 1
    mask = _window(run.t, seg, last, transient)
    t = run.t[mask]
    cmask = (
        _window(run.t_cmd, seg, last, transient)
        if run.t_cmd is not None
        else np.zeros(0, dtype=np.bool_)
    )
    t_cmd = run.t_cmd[cmask] if run.t_cmd is not None else np.zeros(0)
    smask = (
        _window(run.t_sat, seg, last, transient)
        if run.t_sat is not None
        else np.zeros(0, dtype=np.bool_)
    )
    joints: dict[str, Any] = {}
    for j, joint in enumerate(JOINTS):
        vals: dict[str, Any] = dict.fromkeys(METRIC_NAMES)
        if t.size >= 2:
            vals.update(error_metrics(t, run.e[mask, j]))
        if run.tau is not None and t_cmd.size >= 2:
            flags = run.sat[smask, j] if run.sat is not None and np.any(smask) else None
            vals.update(
                torque_metrics(
                    t_cmd,
                    run.tau[cmask, j],
                    cutoff_hz,
                    limit=None if flags is not None else torque_limit,
                    flags=flags,
                )
            )
        elif run.sat is not None and np.any(smask):
            vals["saturation_fraction"] = saturation_fraction(flags=run.sat[smask, j])
        true_err = None
        if run.e_true is not None and t.size >= 2:
            et = run.e_true[mask, j]
            ok = np.isfinite(et)
            if int(np.sum(ok)) >= 2:
                true_err = error_metrics(t[ok], et[ok])
        vals["true_error"] = true_err
        joints[joint] = vals
    return {
        "t_from": float(t[0]) if t.size else None,
        "t_to": float(t[-1]) if t.size else None,
        "n_samples": int(t.size),
        "n_commands": int(t_cmd.size),
        "joints": joints,
    }


def segment_metrics(
    run: Run,
    seg: Segment,
    transient: float = DEFAULT_TRANSIENT_S,
    cutoff_hz: float = HF_CUTOFF_HZ,
    torque_limit: float | None = None,
) -> dict[str, Any]:
    """Per-joint metrics of one segment: whole (``joints``) and after the transient
    (``after``, None with fewer than 2 samples there); see the module docstring."""
    whole = _block(run, seg, 0.0, cutoff_hz, torque_limit)
    late = _block(run, seg, transient, cutoff_hz, torque_limit)
    return {
        "index": seg.index,
        "law": seg.law,
        "switch_count": seg.switch_count,
        "t_start": seg.t_start,
        "t_end": seg.t_end,
        **whole,
        "after": late if late["n_samples"] >= 2 else None,
    }


def run_entry(
    run: Run, transient: float, cutoff_hz: float, torque_limit: float | None
) -> dict[str, Any]:
    """The metrics.json entry of one run."""
    return {
        "name": run.name,
        "path": run.path,
        "law": run.law,
        "laws": run.laws,
        "law_source": run.law_source,
        "duration_s": run.duration,
        "t0_ns": run.t0_ns,
        "n_samples": int(run.t_all.size),
        "tau_source": run.tau_source,
        "topics": {k: {"type": v, "count": run.counts.get(k, 0)} for k, v in run.topics.items()},
        "lost": run.lost,
        "notes": list(run.notes),
        "warnings": list(run.warnings),
        "timing": run.timing.as_dict() if run.timing is not None else None,
        "sim_clock": run.counts.get(ifc.CLOCK.path, 0) > 0,
        "segments": [
            segment_metrics(run, s, transient, cutoff_hz, torque_limit) for s in run.segments
        ],
        "trajectories": [trajectory_entry(run, tr) for tr in run.trajectories],
    }


def trajectory_entry(run: Run, traj: TrajectoryWindow) -> dict[str, Any]:
    """The metrics.json entry of one accepted trajectory: its tolerances, the goal outcome
    (:func:`~arm2dof_control.analysis.metrics.goal_outcome`) and the measured error per
    segment (:func:`~arm2dof_control.analysis.metrics.segment_errors`), on the run's time."""
    goal, goal_t = goal_outcome(run.t, run.e, traj)

    def per_joint(v: tuple[float, float] | None) -> dict[str, float | None]:
        return {j: (None if v is None else v[k]) for k, j in enumerate(JOINTS)}

    return {
        "index": traj.index,
        "t0": traj.knots[0],
        "t_end": traj.t_end,
        "end": traj.end,
        "path_tolerance": list(traj.path_tolerance),
        "goal_tolerance": list(traj.goal_tolerance),
        "goal_time": traj.goal_time,
        "goal": goal,
        "goal_t": goal_t,
        "segments": [
            {
                "segment": g.segment,
                "t_start": g.t_start,
                "t_end": g.t_end,
                "t_to": g.t_to,
                "cut": g.cut,
                "n_samples": g.n_samples,
                "path_violated": g.path_violated,
                "rmse": per_joint(g.rmse),
                "max_abs_error": per_joint(g.max_abs),
            }
            for g in segment_errors(run.t, run.e, traj)
        ],
    }


def _tolerance_text(values: Sequence[float], unit: str) -> str:
    return ", ".join("not checked" if x <= 0 else f"{x:g} {unit}" for x in values)


def _path_text(violated: bool | None) -> str:
    return "not checked" if violated is None else ("violated" if violated else "kept")


def _goal_text(tr: dict[str, Any]) -> str:
    if tr["goal"] == "reached":
        return f"reached at {tr['goal_t']:.4g} s"
    return str(tr["goal"])


def _num(x: float | None) -> str:
    return "–" if x is None else f"{x:.4g}"


def trajectory_rows(report: dict[str, Any]) -> list[list[str]]:
    """One row of plain-text cells per run, trajectory and segment (columns:
    :data:`TRAJECTORY_COLUMNS`), for the HTML and Markdown tables."""
    rows = []
    for r in report["runs"]:
        for tr in r.get("trajectories", []):
            for g in tr["segments"]:
                span = f"{g['t_start']:.4g}–{g['t_to']:.4g}" + (" (cut)" if g["cut"] else "")
                cells = [r["name"], str(tr["index"]), str(g["segment"]), span]
                cells += [_num(g["rmse"][j]) for j in JOINTS]
                cells += [_num(g["max_abs_error"][j]) for j in JOINTS]
                cells.append(_path_text(g["path_violated"]))
                last = g["segment"] == len(tr["segments"]) - 1 and not g["cut"]
                cells.append(_goal_text(tr) if last else "")
                rows.append(cells)
    return rows


#: Column heads of the per-segment table.
TRAJECTORY_COLUMNS: tuple[str, ...] = (
    "run",
    "trajectory",
    "segment",
    "t (s)",
    *(f"RMSE {j} (rad)" for j in JOINTS),
    *(f"max |e| {j} (rad)" for j in JOINTS),
    "path tolerance",
    "goal",
)


def trajectory_tolerances(report: dict[str, Any]) -> list[str]:
    """One line per accepted trajectory: its span and the tolerances it was judged by."""
    out = []
    for r in report["runs"]:
        for tr in r.get("trajectories", []):
            end = "" if tr["end"] is None else f", replaced at {tr['end']:.4g} s"
            out.append(
                f"{r['name']} trajectory {tr['index']}: {tr['t0']:.4g}–{tr['t_end']:.4g} s"
                f"{end}; path tolerance {_tolerance_text(tr['path_tolerance'], 'rad')}; goal "
                f"tolerance {_tolerance_text(tr['goal_tolerance'], 'rad')} within "
                f"{tr['goal_time']:g} s"
            )
    return out


def trajectory_markdown(report: dict[str, Any]) -> str:
    """The per-segment table as Markdown ("" when no run has an accepted trajectory)."""
    rows = trajectory_rows(report)
    if not rows:
        return ""
    lines = [
        "| " + " | ".join(h.replace("|", "\\|") for h in TRAJECTORY_COLUMNS) + " |",
        "|" + "---|" * len(TRAJECTORY_COLUMNS),
        *("| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows),
        "",
        *(f"- {line}" for line in trajectory_tolerances(report)),
    ]
    return "\n".join(lines)


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _ordering_basis(runs: Sequence[dict[str, Any]]) -> tuple[str, str]:
    """``(window, error)`` the verdict uses: ``after`` where every paper-law segment has
    that window, else ``all``; ``true`` where every one has the true error, else ``measured``."""
    segs = [s for r in runs for s in r["segments"] if s["law"] in PAPER_LAWS]
    window = "after" if segs and all(s.get("after") for s in segs) else "all"
    blocks = [s["after"] if window == "after" else s for s in segs]
    true = bool(blocks) and all(
        (b["joints"][j].get("true_error") or {}).get("rmse") is not None
        for b in blocks
        for j in JOINTS
    )
    return window, "true" if true else "measured"


def paper_ordering(
    runs: Sequence[dict[str, Any]], transient: float = DEFAULT_TRANSIENT_S
) -> dict[str, Any]:
    """Does SMC have the largest and HNISMC the smallest RMSE, per joint, on these runs?

    The RMSE of the true error where every segment has it (else the measured one), after
    the transient where every segment has that window (else the whole segment). Segments
    of the same law are pooled by duration: ``sqrt(sum rmse^2 T / sum T)``. One run per law
    measures no seed spread: the sentence says so (``arm2dof study`` gives intervals).
    """
    window, error = _ordering_basis(runs)
    acc: dict[str, dict[str, list[float]]] = {j: {} for j in JOINTS}
    for r in runs:
        for s in r["segments"]:
            b = s["after"] if window == "after" else s
            if s["law"] not in PAPER_LAWS or b is None or b["t_from"] is None:
                continue
            dur = float(b["t_to"] - b["t_from"])
            for j in JOINTS:
                v = b["joints"][j]
                v = (v.get("true_error") or {}).get("rmse") if error == "true" else v["rmse"]
                if v is not None and dur > 0.0:
                    a = acc[j].setdefault(s["law"], [0.0, 0.0])
                    a[0] += v * v * dur
                    a[1] += dur
    by_law = {
        j: {law: math.sqrt(a[0] / a[1]) for law, a in sorted(acc[j].items())} for j in JOINTS
    }
    claim = "The paper's ordering (SMC worst, HNISMC best)"
    basis = f"RMSE of the {error} error" + (
        f" after t >= {transient:g} s" if window == "after" else " over the whole run"
    )
    caveat = (
        " One run per law: seed noise is not measured here (arm2dof study gives 95% "
        "intervals over seeds)."
    )
    missing = [
        law.upper() for law in ("smc", "hnismc") if not all(law in by_law[j] for j in JOINTS)
    ]
    base = {"window": window, "error": error, "rmse_by_law": by_law}
    if missing:
        return {
            "holds": None,
            "sentence": f"{claim} cannot be judged on these runs: no {' or '.join(missing)} run "
            "with a tracking error.",
            **base,
        }
    verdict: dict[str, bool] = {}
    ranks: dict[str, str] = {}
    for j in JOINTS:
        order = sorted(by_law[j], key=lambda law: by_law[j][law])
        verdict[j] = order[0] == "hnismc" and order[-1] == "smc"
        ranks[j] = " < ".join(f"{law.upper()} {_fmt(by_law[j][law])}" for law in order)
    detail = "; ".join(f"{j}: {ranks[j]} rad" for j in JOINTS)
    if all(verdict.values()):
        text = f"{claim} holds on these runs for both joints by {basis} ({detail})."
        holds: bool | None = True
    elif not any(verdict.values()):
        text = f"{claim} does not hold on these runs for either joint by {basis} ({detail})."
        holds = False
    else:
        ok = [j for j in JOINTS if verdict[j]]
        bad = [j for j in JOINTS if not verdict[j]]
        text = (
            f"{claim} holds on these runs for the {' and '.join(ok)} but not for the "
            f"{' and '.join(bad)} by {basis} ({detail})."
        )
        holds = False
    if all("nismc" in by_law[j] for j in JOINTS):
        gaps = [
            abs(by_law[j]["hnismc"] - by_law[j]["nismc"]) / by_law[j]["nismc"]
            for j in JOINTS
            if by_law[j]["nismc"] > 0.0
        ]
        if gaps and max(gaps) < 0.01:
            text += f" HNISMC and NISMC differ by less than {max(gaps):.2%} in RMSE."
    return {"holds": holds, "sentence": text + caveat, **base}


def build_report(
    runs: Sequence[Run],
    transient: float = DEFAULT_TRANSIENT_S,
    cutoff_hz: float = HF_CUTOFF_HZ,
    torque_limit: float | None = None,
) -> dict[str, Any]:
    """The metrics.json content for ``runs`` (without the ``files`` list)."""
    entries = [run_entry(r, transient, cutoff_hz, torque_limit) for r in runs]
    return {
        "schema": SCHEMA,
        "transient_s": transient,
        "hf_cutoff_hz": cutoff_hz,
        "joints": list(JOINTS),
        "units": UNITS,
        "runs": entries,
        "ordering": paper_ordering(entries, transient),
    }


def _windows(seg: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """``[("all", segment), ("after", its after block)]`` (the second only when present)."""
    out = [("all", seg)]
    if seg.get("after"):
        out.append(("after", seg["after"]))
    return out


def csv_text(report: dict[str, Any]) -> str:
    """metrics.csv: one row per run, segment, window (all, after) and joint."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    true_cols = [f"true_{k}" for k in ERROR_METRICS]
    head = ["run", "law", "segment", "switch_count", "window", "joint", "t_from", "t_to"]
    w.writerow([*head, "n_samples", *METRIC_NAMES, *true_cols])
    for r in report["runs"]:
        for s in r["segments"]:
            for win, b in _windows(s):
                for joint in JOINTS:
                    v = b["joints"][joint]
                    te = v["true_error"] or {}
                    row = [r["name"], s["law"], s["index"], s["switch_count"], win, joint]
                    row += [b["t_from"], b["t_to"], b["n_samples"]]
                    row += [v[k] for k in METRIC_NAMES] + [te.get(k) for k in ERROR_METRICS]
                    w.writerow(
                        ["" if x is None else repr(x) if isinstance(x, float) else x for x in row]
                    )
    return buf.getvalue()


_HTML_COLS: tuple[tuple[str, str], ...] = (
    ("rmse", "RMSE (rad)"),
    ("mae", "MAE (rad)"),
    ("max_abs_error", "max |e| (rad)"),
    ("iae", "IAE (rad s)"),
    ("ise", "ISE (rad² s)"),
    ("itae", "ITAE (rad s²)"),
    ("rms_torque", "RMS τ (N m)"),
    ("peak_torque", "peak |τ| (N m)"),
    ("effort", "∫τ² dt (N² m² s)"),
    ("tv_torque", "TV(τ)/s (N m/s)"),
    ("hf_power_share", "τ power > cut-off"),
    ("saturation_fraction", "saturated"),
)


def _cell(x: Any) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.4g}"
    return html.escape(str(x))


def timing_hidden_line(names: Sequence[str]) -> str:
    """Why the loop timing of the lockstep runs ``names`` is not shown (one line)."""
    return (
        f"No loop timing for {', '.join(names)}: lockstep runs (their bags hold the sim's "
        "/clock), whose loop waits for every command, so wall-clock periods and latencies "
        "would time this machine, not a control loop."
    )


def html_text(report: dict[str, Any]) -> str:
    """index.html: the ordering sentence, the figures, the metrics and timing tables."""
    esc = html.escape
    rows = []
    for r in report["runs"]:
        for s in r["segments"]:
            for _, b in _windows(s):
                for joint in JOINTS:
                    v = b["joints"][joint]
                    te = v["true_error"] or {}
                    cells = "".join(
                        f"<td>{_cell(te.get(k))}</td>" for k in ("rmse", "max_abs_error")
                    )
                    cells += "".join(f"<td>{_cell(v[k])}</td>" for k, _ in _HTML_COLS)
                    span = f"{_cell(b['t_from'])}–{_cell(b['t_to'])}"
                    rows.append(
                        f"<tr><td>{esc(r['name'])}</td><td>{esc(s['law'].upper())}</td>"
                        f"<td>{s['index']}</td><td>{span}</td><td>{esc(joint)}</td>{cells}</tr>"
                    )
    head = "<th>true RMSE (rad)</th><th>true max |e| (rad)</th>" + "".join(
        f"<th>{esc(h)}</th>" for _, h in _HTML_COLS
    )
    timing_rows = []
    keys = ("period_p50", "period_p99", "latency_p50", "latency_p99", "late_fraction")
    hidden = []
    for r in report["runs"]:
        tm = r["timing"]
        if tm is None:
            continue
        if r.get("sim_clock"):
            hidden.append(r["name"])
            continue
        cells = "".join(f"<td>{_cell(tm[k])}</td>" for k in keys)
        timing_rows.append(f"<tr><td>{esc(r['name'])}</td>{cells}</tr>")
    timing = ""
    if timing_rows:
        th = "".join(f"<th>{k}</th>" for k in keys)
        timing = (
            "<h2>Loop timing (s)</h2><table><tr><th>run</th>"
            f"{th}</tr>{''.join(timing_rows)}</table>"
        )
    if hidden:
        timing += f'<p class="timing-hidden">{esc(timing_hidden_line(hidden))}</p>'

    notes = []
    for r in report["runs"]:
        src = f"law from {r['law_source']}; torque from {r['tau_source'] or 'nowhere'}"
        items = [src, *r["notes"]]
        notes.append(
            f"<li><b>{esc(r['name'])}</b> ({esc(r['path'])}): " + esc("; ".join(items)) + "</li>"
        )
    traj_rows = trajectory_rows(report)
    trajectories = ""
    if traj_rows:
        th = "".join(f"<th>{esc(h)}</th>" for h in TRAJECTORY_COLUMNS)
        body = "".join(
            "<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in traj_rows
        )
        tols = "".join(f"<li>{esc(x)}</li>" for x in trajectory_tolerances(report))
        trajectories = (
            "<h2>Tracking error per trajectory segment</h2><p>Accepted trajectories on "
            f"{esc(ifc.JOINT_TRAJECTORY.path)}; error e = q<sub>d</sub> − q (measured); "
            "segment k runs from point k−1 (the start for k = 0) to point k.</p>"
            f'<table class="trajectories"><tr>{th}</tr>{body}</table><ul>{tols}</ul>'
        )
    transient = report["transient_s"]
    window = (
        f"each segment whole, and again after t ≥ {transient:g} s (rows starting later)"
        if transient
        else "whole runs"
    )
    figs = "".join(
        f'<figure><img src="{name}" alt="{name}"></figure>'
        for name in ("position.png", "error.png", "input.png")
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>arm2dof analysis</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1300px; }}
table {{ border-collapse: collapse; font-size: 0.85em; margin-bottom: 1.5em; }}
th, td {{ border: 1px solid #bbb; padding: 3px 6px; text-align: right; }}
th {{ background: #eee; }}
td:nth-child(-n+5) {{ text-align: left; }}
img {{ max-width: 100%; }}
.verdict {{ font-size: 1.1em; padding: 0.6em; background: #f4f4f4; border-left: 4px solid #888; }}
</style></head><body>
<h1>arm2dof: SMC, NISMC and HNISMC compared</h1>
<p class="verdict">{esc(report["ordering"]["sentence"])}</p>
<p>Metrics over {esc(window)}; error e = q<sub>d</sub> − q (true: the sim's true state;
the other error columns: the measured position); torque power share above
{report["hf_cutoff_hz"]:g} Hz; <a href="metrics.json">metrics.json</a>,
<a href="metrics.csv">metrics.csv</a>.</p>
<h2>Metrics per run, segment, window and joint</h2>
<table><tr><th>run</th><th>law</th><th>seg</th><th>t (s)</th><th>joint</th>{head}</tr>
{"".join(rows)}
</table>
{trajectories}
{timing}
<h2>Figures</h2>
{figs}
<h2>Runs</h2><ul>{"".join(notes)}</ul>
</body></html>
"""


def json_safe(obj: Any) -> Any:
    """``obj`` with every non-finite float as None (JSON has no NaN), lists for tuples."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj


#: Figure formats besides PNG that ``formats`` may ask for.
FIGURE_FORMATS: tuple[str, ...] = ("png", "svg", "pdf")


def output_files(formats: Sequence[str] = ("png",)) -> list[str]:
    """The files a report writes: :data:`OUTPUT_FILES` and each figure in the other formats."""
    extra = [
        f"{Path(n).stem}.{fmt}"
        for fmt in formats
        if fmt != "png"
        for n in OUTPUT_FILES
        if n.endswith(".png")
    ]
    return [*OUTPUT_FILES, *extra]


def write_report(
    runs: Sequence[Run],
    report: dict[str, Any],
    out_dir: Path,
    transient: float = DEFAULT_TRANSIENT_S,
    *,
    scenario: str = "",
    formats: Sequence[str] = ("png",),
    torque_limit: float | None = None,
) -> list[Path]:
    """Write every output file into a temporary folder, then move them into ``out_dir``."""
    from arm2dof_control.analysis.plots import write_figures

    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise AnalysisError(f"{out_dir}: exists and is not a directory")
    tmp = Path(tempfile.mkdtemp(prefix="arm2dof-analyze-"))
    try:
        names = output_files(formats)
        report = dict(report, files=names)
        write_figures(
            runs, tmp, transient, scenario=scenario, formats=formats, torque_limit=torque_limit
        )
        (tmp / "metrics.json").write_text(
            json.dumps(json_safe(report), indent=2, allow_nan=False) + "\n"
        )
        (tmp / "metrics.csv").write_text(csv_text(report))
        (tmp / "index.html").write_text(html_text(report))
        out_dir.mkdir(parents=True, exist_ok=True)
        out = []
        for name in names:
            dst = out_dir / name
            shutil.move(str(tmp / name), str(dst))
            out.append(dst)
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def analyze(
    paths: Sequence[str | Path],
    out_dir: str | Path,
    transient: float | None = None,
    labels: Sequence[str] | None = None,
    cutoff_hz: float = HF_CUTOFF_HZ,
    torque_limit: float | None = None,
    *,
    scenario: str = "",
    formats: Sequence[str] = ("png",),
    progress: bool = False,
) -> dict[str, Any]:
    """Analyse bags into ``out_dir`` (see the module docstring); returns the report.

    ``scenario`` names the runs' scenario in the figures' titles; ``formats`` adds SVG
    and/or PDF copies of the figures; ``progress`` shows the reading of big bags
    (:func:`~arm2dof_control.analysis.extract.load_run`).

    ``transient`` (s) starts the ``after`` window; None = :data:`DEFAULT_TRANSIENT_S`, and
    then a run shorter than it just has no ``after`` metrics, whereas a value given that
    leaves no samples of some run is an error. Raises
    :class:`~arm2dof_control.analysis.extract.ExtractError` for an unusable bag and
    :class:`AnalysisError` for bad options; in both cases nothing is written.
    """
    if not paths:
        raise AnalysisError("no bag given")
    explicit = transient is not None
    transient = DEFAULT_TRANSIENT_S if transient is None else transient
    if not (math.isfinite(transient) and transient >= 0.0):
        raise AnalysisError(f"--transient must be >= 0 s, got {transient!r}")
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
        raise AnalysisError(f"--cutoff must be > 0 Hz, got {cutoff_hz!r}")
    if torque_limit is not None and not (math.isfinite(torque_limit) and torque_limit > 0.0):
        raise AnalysisError(f"--torque-limit must be > 0 N m, got {torque_limit!r}")
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or "png" not in formats:
        raise AnalysisError(f"--formats: png plus any of svg, pdf; got {','.join(formats)}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise AnalysisError(f"{out}: exists and is not a directory")
    runs = load_runs(paths, labels, progress=progress)
    for r in runs:
        if explicit and transient > 0.0 and r.t.size and not np.any(r.t >= transient):
            raise AnalysisError(
                f"{r.name}: --transient {transient:g} s leaves no samples "
                f"(run lasts {r.duration:.3g} s)"
            )
    report = build_report(runs, transient, cutoff_hz, torque_limit)
    files = write_report(
        runs,
        report,
        out,
        transient,
        scenario=scenario,
        formats=formats,
        torque_limit=torque_limit,
    )
    return dict(report, files=[str(f) for f in files])


__all__ = [
    "FIGURE_FORMATS",
    "OUTPUT_FILES",
    "SCHEMA",
    "AnalysisError",
    "ExtractError",
    "analyze",
    "build_report",
    "paper_ordering",
    "write_report",
]
