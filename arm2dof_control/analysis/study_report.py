"""The study's report: index.html, summary.json, cells.csv, summary.md and the figures.

Input is the study's summary (:func:`arm2dof_control.apps.study.summarise`): per scenario
the verdicts of :mod:`arm2dof_control.analysis.study_verdicts` and per-law statistics, and
the heatmaps' cells.
"""

from __future__ import annotations

import csv
import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from arm2dof_control.analysis.report import json_safe
from arm2dof_control.analysis.study_verdicts import (
    CLAIMS,
    CONTRADICTED,
    HOLDS,
    LAWS,
    METRIC,
    READING_LAWS,
)

#: The label of the one reading shown when NISMC and HNISMC run tuned gains.
TUNED = "tuned"


def _mrad(ci: Mapping[str, Any]) -> str:
    if not math.isfinite(ci["mean"]):
        return "n/a"
    if not math.isfinite(ci["low"]):
        return f"{ci['mean'] * 1e3:.3g}"
    return f"{ci['mean'] * 1e3:.3g} [{ci['low'] * 1e3:.3g}, {ci['high'] * 1e3:.3g}]"


def _diff(d: Mapping[str, Any]) -> str:
    return _mrad(d["diff"]) + " mrad"


def verdict_text(v: Mapping[str, Any]) -> dict[str, str]:
    """One line per claim: the verdict and the numbers behind it."""
    r = v["rmse"]
    c1, c2, c3 = v["C1"], v["C2"], v["C3"]
    ratio = c2["ratio"]
    rtxt = (
        f"{ratio['mean']:.2f} [{ratio['low']:.2f}, {ratio['high']:.2f}]"
        if math.isfinite(ratio["low"])
        else "n/a"
    )
    return {
        "C1": f"{c1['verdict']}: SMC − NISMC {_diff(c1['smc_minus_nismc'])}, SMC − HNISMC "
        f"{_diff(c1['smc_minus_hnismc'])}",
        "C2": f"{c2['verdict']}: NISMC/SMC {rtxt}, NISMC − SMC {_diff(c2['nismc_minus_smc'])}",
        "C3": f"{c3['verdict']}: HNISMC − NISMC {_diff(c3['hnismc_minus_nismc'])}",
        "rmse": f"SMC {_mrad(r['smc'])}, NISMC {_mrad(r['nismc'])}, "
        f"HNISMC {_mrad(r['hnismc'])} mrad",
    }


def shown_readings(summary: Mapping[str, Any]) -> dict[str, str]:
    """Gain reading -> its label in the tables: both readings, or, when NISMC and HNISMC
    run tuned presets (both readings then hold the same gains), reading b as "tuned"."""
    tuned = summary["config"].get("tuned") or {}
    if {"nismc", "hnismc"} <= set(tuned):
        return {"b": TUNED}
    return {r: r for r in READING_LAWS}


def shown_laws(summary: Mapping[str, Any]) -> dict[str, str]:
    """Law preset -> its label in the per-law table (the presets of the shown readings)."""
    readings = shown_readings(summary)
    presets = [p for p in LAWS if any(p in READING_LAWS[r] for r in readings)]
    if TUNED in readings.values():
        return {p: p.split("_", 1)[0].upper() for p in presets}
    out: dict[str, str] = {}
    for p in presets:
        law, _, reading = p.partition("_")
        out[p] = f"{law.upper()} ({reading})" if reading else law.upper()
    return out


def cells_csv(summary: Mapping[str, Any]) -> str:
    """cells.csv: one row per scenario and law, mean and interval of each statistic."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["scenario", "law", "metric", "mean", "low", "high", "n", "missing"])
    for key, sc in summary["scenarios"].items():
        for law, st in sc["stats"].items():
            for metric, ci in st.items():
                if isinstance(ci, dict):
                    w.writerow(
                        [key, law, metric, repr(ci["mean"]), repr(ci["low"]), repr(ci["high"]),
                         ci["n"], ci["missing"]]
                    )  # fmt: skip
    return buf.getvalue()


def _badge(verdict: str) -> str:
    colour = {HOLDS: "#2e7d32", CONTRADICTED: "#c62828"}.get(verdict, "#616161")
    return f'<b style="color:{colour}">{html.escape(verdict)}</b>'


def html_text(
    summary: Mapping[str, Any],
    figures: Mapping[str, str],
    descriptions: Mapping[str, str] | None = None,
) -> str:
    """index.html of the study; ``descriptions``: a scenario's one-line description by key."""
    esc = html.escape
    cfg = summary["config"]
    descriptions = descriptions or {}

    rows = []
    readings = shown_readings(summary)
    for key, sc in summary["scenarios"].items():
        for reading, label in readings.items():
            v = sc["verdicts"][reading]
            t = verdict_text(v)
            cells = "".join(
                f"<td>{_badge(v[c]['verdict'])}<br>"
                f"<small>{esc(t[c].split(': ', 1)[1])}</small></td>"
                for c in CLAIMS
            )
            rows.append(
                f"<tr><td>{esc(key)}</td><td>{label}</td><td><small>{esc(t['rmse'])}</small>"
                f"</td>{cells}</tr>"
            )
    claim_head = "".join(f"<th>{c}: {esc(text)}</th>" for c, text in CLAIMS.items())
    details = []
    for key, sc in summary["scenarios"].items():
        why = descriptions.get(key, "")
        stat_rows = []
        for law, st in sc["stats"].items():
            stat_rows.append(
                f"<tr><td>{esc(law)}</td><td>{_mrad(st[METRIC])}</td>"
                f"<td>{_mrad(st['rmse_true_both_all'])}</td>"
                f"<td>{_mrad(st['rmse_true_j1_after'])}</td><td>{_mrad(st['rmse_true_j2_after'])}</td>"
                f"<td>{_mrad(st['max_abs_error_true_j1_after'])}</td>"
                f"<td>{st['saturation_fraction_j1_all']['mean']:.1%} / "
                f"{st['saturation_fraction_j2_all']['mean']:.1%}</td><td>{st['rejected']}</td></tr>"
            )
        fig = figures.get(f"box:{key}")
        img = f'<img src="{esc(fig)}" alt="box plot {esc(key)}">' if fig else ""
        details.append(
            f"<h3>{esc(key)}</h3><p>{esc(why)}</p><table><tr><th>law</th>"
            f"<th>RMSE both, t ≥ {cfg['transient_s']:g} s (mrad)</th><th>RMSE both, whole run</th>"
            "<th>RMSE shoulder, after</th><th>RMSE elbow, after</th>"
            "<th>max |e| shoulder, after</th>"
            "<th>current at limit (shoulder / elbow)</th><th>rejected runs</th></tr>"
            f"{''.join(stat_rows)}</table>{img}"
        )
    heat_imgs = "".join(
        f'<figure><img src="{esc(figures[k])}" alt="{esc(k)}"></figure>'
        for k in ("heat:smc", "heat:nismc_a", "heat:xi")
        if k in figures
    )
    hm = summary["heatmaps"]
    heat_section = (
        ""
        if hm is None
        else f"""<h2>Heatmaps over two swept parameters ({esc(hm["scenario"])}, {hm["seeds"]} seeds
per cell)</h2>
<p>Mean RMSE after the transient over the velocity filter's omega0 and the law's velocity gain
(SMC lambda; NISMC beta with alpha 50), with the sampled-loop stability boundary
(<code>arm2dof stability</code>, spectral radius 1) drawn on them; and HNISMC's xi = xi1 = xi2
against its sign option (errata E11), as the mean paired difference HNISMC − NISMC (reading b).</p>
{heat_imgs}"""
    )
    seeds = cfg.get("seed_list") or list(range(1, cfg["seeds"] + 1))
    if cfg.get("tuned"):
        gains = (
            "Gains: the tuned presets (<code>arm2dof tune</code>) of "
            f"{esc(', '.join(cfg['tuned']))}; the others the paper's."
        )
    else:
        gains = (
            "Reading a: NISMC alpha 50, beta 800; reading b: alpha 800, beta 50 (errata E5); "
            "HNISMC adds xi1 = xi2 = 0.05 with the paper's sign."
        )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>arm2dof reproduction study</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1400px; }}
table {{ border-collapse: collapse; font-size: 0.85em; margin-bottom: 1em; }}
th, td {{ border: 1px solid #bbb; padding: 3px 6px; vertical-align: top; }}
th {{ background: #eee; }}
img {{ max-width: 100%; }}
</style></head><body>
<h1>arm2dof: does the paper's ordering of SMC, NISMC and HNISMC come out?</h1>
<p>{cfg["seeds"]} disturbance seeds per law and scenario ({seeds[0]}-{seeds[-1]}, the same seeds
for every law),
{cfg["duration_s"]:g} s runs, verdicts on the RMSE of the true tracking error over both joints
after t ≥ {cfg["transient_s"]:g} s (<code>{esc(cfg["metric"])}</code>), mean and 95% interval
in mrad. A difference is called only when the 95% interval of the mean paired difference (seed by
seed) excludes 0, otherwise it is <i>within noise</i>. "Much better": the interval of the mean
paired ratio NISMC/SMC lies below {cfg["much"]:g}. {gains}</p>
<h2>Verdicts per scenario and gain reading</h2>
<table><tr><th>scenario</th><th>reading</th><th>RMSE after the transient, mean [95% CI]</th>
{claim_head}</tr>{"".join(rows)}</table>
<h2>Per scenario: every law, box plots over seeds</h2>
{"".join(details)}
{heat_section}
<p>Numbers: <a href="summary.json">summary.json</a>, <a href="cells.csv">cells.csv</a>; every run:
<code>runs.parquet/</code> (when kept).</p>
</body></html>
"""


def law_table(summary: Mapping[str, Any]) -> str:
    """Markdown: per law (rows) and scenario (columns) the RMSE after the transient."""
    keys = list(summary["scenarios"])
    lines = [
        "| law | " + " | ".join(keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for law, label in shown_laws(summary).items():
        cells = [
            _mrad(summary["scenarios"][k]["stats"][law][METRIC])
            if law in summary["scenarios"][k]["stats"]
            else "n/a"
            for k in keys
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def markdown(summary: Mapping[str, Any]) -> str:
    """The verdict table and the per-law table as Markdown (docs/study.md)."""
    cfg = summary["config"]
    lines = [
        "| scenario | reading | RMSE after the transient (mrad) | "
        + " | ".join(f"{c}: {t}" for c, t in CLAIMS.items())
        + " |",
        "|---|---|---|" + "---|" * len(CLAIMS),
    ]
    readings = shown_readings(summary)
    for key, sc in summary["scenarios"].items():
        for reading, label in readings.items():
            t = verdict_text(sc["verdicts"][reading])
            cells = " | ".join(
                f"**{t[c].split(': ', 1)[0]}**: {t[c].split(': ', 1)[1]}" for c in CLAIMS
            )
            lines.append(f"| {key} | {label} | {t['rmse']} | {cells} |")
    seeds = cfg.get("seed_list") or list(range(1, cfg["seeds"] + 1))
    head = (
        f"{cfg['seeds']} seeds per law and scenario ({seeds[0]}-{seeds[-1]}), "
        f"{cfg['duration_s']:g} s runs, RMSE of the true error over both joints after "
        f"t >= {cfg['transient_s']:g} s, mean [95% interval]."
    )
    tail = "RMSE after the transient per law (mrad), mean [95% interval]:"
    return head + "\n\n" + "\n".join(lines) + "\n\n" + tail + "\n\n" + law_table(summary)


def write_report(
    summary: Mapping[str, Any],
    out: Path,
    formats: Sequence[str] = ("png",),
    descriptions: Mapping[str, str] | None = None,
) -> list[Path]:
    """index.html, summary.json, cells.csv, summary.md and the figures into ``out``."""
    from arm2dof_control.analysis.study_plots import write_study_figures

    out.mkdir(parents=True, exist_ok=True)
    figures = write_study_figures(summary, out, formats)
    (out / "summary.json").write_text(json.dumps(json_safe(summary), indent=1) + "\n")
    (out / "cells.csv").write_text(cells_csv(summary))
    (out / "summary.md").write_text(markdown(summary))
    (out / "index.html").write_text(html_text(summary, figures, descriptions))
    return [out / "index.html", out / "summary.json", out / "cells.csv", out / "summary.md"]
