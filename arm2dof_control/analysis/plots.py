"""The paper's three figures from runs: position (Fig. 5), error (Fig. 6), input (Fig. 7).

All runs overlaid, one panel per joint, coloured by law; the title names the laws (with
their NISMC gain reading where the run's label gives it, e.g. ``nismc (b)``) and the
scenario, the legend each law and reading. Fig. 5 has a zoomed inset on a reference peak
after the transient; Fig. 7 draws the commanded torque light, each law's 50 ms mean bold
on a white halo and the torque limit as dashed lines. Every figure is written as PNG and,
on request, SVG and PDF. The one module besides study_plots that imports matplotlib (Agg
backend, no display needed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import re

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from arm2dof_control.analysis.extract import JOINTS, Run, Segment

FloatArray = npt.NDArray[np.float64]

LAW_COLORS: dict[str, str] = {"smc": "#d62728", "nismc": "#1f77b4", "hnismc": "#2ca02c"}
_OTHER_COLORS = ("#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f", "#17becf")
_STYLES = ("-", "--", ":", "-.")
#: Points per drawn line above which a series is reduced to its min/max envelope.
MAX_POINTS = 6000
#: Moving-average width (s) of the bold torque lines: 1 / the 20 Hz chattering cut-off.
SMOOTH_S = 0.05
FIGURE_FILES: dict[str, str] = {
    "position": "position.png",
    "error": "error.png",
    "input": "input.png",
}


def law_color(law: str, k: int = 0) -> str:
    """Colour of a law (fixed for the three paper laws)."""
    return LAW_COLORS.get(law, _OTHER_COLORS[k % len(_OTHER_COLORS)])


#: Line width scale per law, decreasing in drawing order (SMC first, underneath), so that
#: overlapping laws stay visible (the paper's gains make NISMC and HNISMC differ by < 1 %).
_LAW_WIDTH: dict[str, float] = {"smc": 1.7, "nismc": 1.1, "hnismc": 0.6}


def paper_order(runs: Sequence[Run]) -> list[Run]:
    """Runs sorted SMC, NISMC, HNISMC, others (stable): SMC is drawn first, underneath."""
    rank = {law: i for i, law in enumerate(LAW_COLORS)}
    return sorted(runs, key=lambda r: rank.get(r.law, len(rank)))


def law_title(law: str) -> str:
    """Display name: SMC, NISMC, HNISMC."""
    return law.upper() if law in LAW_COLORS else law


_READING = re.compile(r"(?:\(|_|\breading\s*)([ab])\)?\s*$")


def reading_of(name: str) -> str | None:
    """The NISMC gain reading a run label names (``nismc (b)``, ``hnismc_b``), or None."""
    m = _READING.search(name.strip())
    return m.group(1) if m else None


def law_label(law: str, run_name: str = "") -> str:
    """Legend text of a law: ``NISMC (b)`` when the run's label gives the reading."""
    reading = reading_of(run_name) if law in ("nismc", "hnismc") else None
    return f"{law_title(law)} ({reading})" if reading else law_title(law)


def figure_title(what: str, runs: Sequence[Run], scenario: str, fig: str) -> str:
    """``what: SMC, NISMC (b), HNISMC (b) -- scenario (cf. paper Fig. N)``."""
    laws = list(dict.fromkeys(law_label(seg, r.name) for r in runs for seg in r.laws))
    text = f"{what}: {', '.join(laws) if laws else 'no runs'}"
    if scenario:
        text += f"\n{scenario}"
    return f"{text} (cf. paper Fig. {fig})"


def envelope(
    t: FloatArray, y: FloatArray, max_points: int = MAX_POINTS
) -> tuple[FloatArray, FloatArray]:
    """Reduce a long series to the min and max of each bucket (keeps chattering bands)."""
    n = t.size
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)
    tt = np.empty(2 * buckets)
    yy = np.empty(2 * buckets)
    for b in range(buckets):
        lo, hi = int(edges[b]), int(edges[b + 1])
        seg = y[lo:hi]
        i_min, i_max = int(np.argmin(seg)), int(np.argmax(seg))
        first, second = sorted((i_min, i_max))
        tt[2 * b], tt[2 * b + 1] = t[lo + first], t[lo + second]
        yy[2 * b], yy[2 * b + 1] = seg[first], seg[second]
    return tt, yy


def _labels(runs: Sequence[Run]) -> list[dict[str, str]]:
    """Legend label per (run, segment law): the law, plus the run name when ambiguous."""
    per_law: dict[str, int] = {}
    for r in runs:
        for law in dict.fromkeys(r.laws):
            per_law[law] = per_law.get(law, 0) + 1
    out = []
    for r in runs:
        labels = {}
        for law in dict.fromkeys(r.laws):
            text = law_label(law, r.name)
            if per_law[law] > 1 or len(r.segments) > 1:
                text = f"{text} ({r.name})"
            labels[law] = text
        out.append(labels)
    return out


def _styles(runs: Sequence[Run]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for r in runs:
        k = seen.get(r.law, 0)
        seen[r.law] = k + 1
        out.append(_STYLES[k % len(_STYLES)])
    return out


def _segment_slices(
    t: FloatArray, segments: Sequence[Segment]
) -> list[tuple[Segment, npt.NDArray[np.bool_]]]:
    return [(s, s.mask(t, last=(i == len(segments) - 1))) for i, s in enumerate(segments)]


def _plot_series(
    ax: Axes,
    t: FloatArray,
    y: FloatArray,
    run: Run,
    labels: dict[str, str],
    style: str,
    used: set[str],
    lw: float,
    alpha: float = 1.0,
    labelled: bool = True,
    halo: bool = False,
) -> None:
    for k, (seg, mask) in enumerate(_segment_slices(t, run.segments)):
        if not np.any(mask):
            continue
        tt, yy = envelope(t[mask], y[mask])
        label = labels[seg.law]
        width = lw * _LAW_WIDTH.get(seg.law, 1.0)
        (line,) = ax.plot(
            tt,
            yy,
            style,
            color=law_color(seg.law, k),
            lw=width,
            alpha=alpha,
            label=None if (label in used or not labelled) else label,
        )
        if halo:
            line.set_path_effects(
                [
                    patheffects.Stroke(linewidth=width + 1.6, foreground="white"),
                    patheffects.Normal(),
                ]
            )
        if labelled:
            used.add(label)


def moving_average(t: FloatArray, y: FloatArray, width: float) -> FloatArray:
    """Centred moving average over ``width`` seconds on uneven stamps (trapezoid integral)."""
    if t.size < 2:
        return y.copy()
    area = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    lo = np.maximum(t - 0.5 * width, t[0])
    hi = np.minimum(t + 0.5 * width, t[-1])
    span = hi - lo
    out = y.copy()
    ok = span > 0.0
    out[ok] = (np.interp(hi[ok], t, area) - np.interp(lo[ok], t, area)) / span[ok]
    return out


def _decorate(ax: Axes, runs: Sequence[Run], transient: float) -> None:
    for r in runs:
        for seg in r.segments[1:]:
            ax.axvline(seg.t_start, color="0.35", lw=0.8, ls=":")
    if transient > 0.0:
        ax.axvspan(
            0.0, transient, color="0.85", alpha=0.5, lw=0, label="transient (before 'after')"
        )
    ax.grid(True, lw=0.4, alpha=0.6)


def _same_reference(runs: Sequence[Run]) -> bool:
    ref = [r for r in runs if r.t.size]
    if len(ref) < 2:
        return True
    a = ref[0]
    for r in ref[1:]:
        lo, hi = max(a.t[0], r.t[0]), min(a.t[-1], r.t[-1])
        if hi <= lo:
            return False
        grid = np.linspace(lo, hi, 200)
        for j in range(2):
            d = np.interp(grid, a.t, a.q_d[:, j]) - np.interp(grid, r.t, r.q_d[:, j])
            if float(np.max(np.abs(d))) > 1e-6:
                return False
    return True


def _figure(title: str) -> tuple[Figure, list[Axes]]:
    fig, axes = plt.subplots(2, 1, figsize=(10.0, 7.0), sharex=True, constrained_layout=True)
    fig.suptitle(title, fontsize=13)
    return fig, list(axes)


#: Vector formats a figure can be written in besides PNG (``save_figure``'s ``formats``).
VECTOR_FORMATS: tuple[str, ...] = ("svg", "pdf")


def save_figure(
    fig: Figure, path: Path, formats: Sequence[str] = ("png",), dpi: int = 110
) -> Path:
    """Save ``fig`` as ``path`` (PNG) and as ``path`` with each other suffix of ``formats``
    (``svg``, ``pdf``); close it; return ``path``."""
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    for fmt in formats:
        if fmt != "png":
            if fmt not in VECTOR_FORMATS:
                raise ValueError(f"unknown figure format {fmt!r}")
            fig.savefig(path.with_suffix(f".{fmt}"))
    plt.close(fig)
    return path


def legend_columns(labels: Sequence[str], width_in: float = 10.0, fontsize: float = 10.0) -> int:
    """Columns so that a legend of ``labels`` fits ``width_in`` inches at ``fontsize``
    (a character about 0.6 em wide, plus the line sample and the gap of each entry)."""
    if not labels:
        return 1
    em = fontsize / 72.0
    entry = (max(len(lab) for lab in labels) * 0.6 + 5.0) * em
    return max(1, min(len(labels), int(0.95 * width_in // entry)))


def _finish(
    fig: Figure,
    axes: list[Axes],
    ylabel: str,
    path: Path,
    empty: str | None,
    formats: Sequence[str] = ("png",),
) -> Path:
    handles: dict[str, Any] = {}
    for j, ax in enumerate(axes):
        ax.set_title(f"{JOINTS[j].capitalize()} (joint {j + 1})", fontsize=11)
        ax.set_ylabel(ylabel)
        if empty is not None:
            ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes)
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles and empty is None:
        labels = list(handles.keys())
        fontsize = 10.0 if len(labels) <= 6 else 8.5
        ncols = legend_columns(labels, fig.get_figwidth(), fontsize)
        rows = -(-len(labels) // ncols)
        if rows > 2:  # room for the legend: grow the figure, not shrink the panels
            fig.set_figheight(fig.get_figheight() + 0.22 * (rows - 2))
        fig.legend(
            list(handles.values()),
            labels,
            loc="outside lower center",
            ncols=ncols,
            fontsize=fontsize,
            frameon=False,
        )
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path, formats)


def _inset_window(runs: Sequence[Run], transient: float) -> tuple[float, float] | None:
    """A 0.12 s window around the first trough of the shoulder's reference after the
    transient (or None): the curves are low there, so an inset above them hides nothing."""
    r = next((r for r in runs if r.t.size > 2), None)
    if r is None:
        return None
    late = r.t >= transient + 0.1
    if int(np.sum(late)) < 3:
        return None
    t, qd = r.t[late], r.q_d[late, 0]
    head = max(3, qd.size // 2)
    trough = float(t[int(np.argmin(qd[:head]))])
    lo = max(float(t[0]), trough - 0.06)
    return lo, min(float(t[-1]), lo + 0.12)


def _zoom(ax: Axes, runs: Sequence[Run], j: int, window: tuple[float, float]) -> None:
    """An inset of ``ax`` on ``window`` (above it): measured q of every run and q_d."""
    lo, hi = window
    x0, x1 = ax.get_xlim()
    xf = ((lo + hi) / 2 - x0) / (x1 - x0) if x1 > x0 else 0.5
    left = min(max(xf - 0.13, 0.01), 0.73)
    inset = ax.inset_axes((left, 0.56, 0.26, 0.4))
    ys = []
    for k, r in enumerate(runs):
        for seg, mask in _segment_slices(r.t_all, r.segments):
            m = mask & (r.t_all >= lo) & (r.t_all <= hi)
            if np.any(m):
                inset.plot(r.t_all[m], r.q_all[m, j], color=law_color(seg.law, k), lw=0.9)
                ys.append(r.q_all[m, j])
        m = (r.t >= lo) & (r.t <= hi)
        if np.any(m) and k == 0:
            inset.plot(r.t[m], r.q_d[m, j], "--", color="black", lw=0.9)
            ys.append(r.q_d[m, j])
    if ys:
        y = np.concatenate(ys)
        pad = 0.1 * max(float(np.ptp(y)), 1e-4)
        inset.set_ylim(float(np.min(y)) - pad, float(np.max(y)) + pad)
    inset.set_xlim(lo, hi)
    inset.tick_params(labelsize=7)
    inset.grid(True, lw=0.3, alpha=0.6)
    inset.set_title(f"zoom {lo:.2f}-{hi:.2f} s", fontsize=7, pad=2)
    ax.indicate_inset_zoom(inset, edgecolor="0.3")


def plot_position(
    runs: Sequence[Run],
    path: Path,
    transient: float = 0.0,
    *,
    scenario: str = "",
    formats: Sequence[str] = ("png",),
) -> Path:
    """Fig. 5: measured q of every run and the desired q_d, per joint, zoomed inset."""
    runs = paper_order(runs)
    fig, axes = _figure(figure_title("Position tracking", runs, scenario, "5"))
    labels, styles = _labels(runs), _styles(runs)
    shared = _same_reference(runs)
    window = _inset_window(runs, transient)
    for j, ax in enumerate(axes):
        used: set[str] = set()
        for i, r in enumerate(runs):
            _plot_series(ax, r.t_all, r.q_all[:, j], r, labels[i], styles[i], used, 1.1)
        for i, r in enumerate(runs):
            if not r.t.size or (shared and i > 0 and runs[0].t.size):
                continue
            tt, yy = envelope(r.t, r.q_d[:, j])
            label = "desired $q_d$" if shared else f"desired $q_d$ ({r.name})"
            ax.plot(tt, yy, "--", color="black", lw=1.0, label=label)
        _decorate(ax, runs, transient)
        if window is not None:
            _zoom(ax, runs, j, window)
    return _finish(fig, axes, "angle (rad)", path, None if runs else "no runs", formats)


def plot_error(
    runs: Sequence[Run],
    path: Path,
    transient: float = 0.0,
    *,
    scenario: str = "",
    formats: Sequence[str] = ("png",),
) -> Path:
    """Fig. 6: tracking error e = q_d - q of every run, per joint."""
    runs = paper_order(runs)
    fig, axes = _figure(figure_title("Tracking error", runs, scenario, "6"))
    labels, styles = _labels(runs), _styles(runs)
    have = any(r.t.size for r in runs)
    for j, ax in enumerate(axes):
        used: set[str] = set()
        ax.axhline(0.0, color="black", lw=0.6)
        for i, r in enumerate(runs):
            if r.t.size:
                _plot_series(ax, r.t, r.e[:, j], r, labels[i], styles[i], used, 1.0)
        _decorate(ax, runs, transient)
    empty = None if have else "no reference in these bags"
    return _finish(fig, axes, "error $e = q_d - q$ (rad)", path, empty, formats)


def torque_limits(runs: Sequence[Run]) -> tuple[float | None, float | None]:
    """Per joint, the torque at which the runs' commands were clipped (from the ~/state
    clip flags: the largest |tau| of a clipped sample), or None where none was."""
    out: list[float | None] = [None, None]
    for r in runs:
        if r.sat is None or r.tau is None or r.t_sat is None or r.t_cmd is None:
            continue
        for j in range(2):
            flagged = r.t_sat[r.sat[:, j]]
            if flagged.size == 0:
                continue
            idx = np.searchsorted(r.t_cmd, flagged).clip(0, r.t_cmd.size - 1)
            lim = float(np.max(np.abs(r.tau[idx, j])))
            prev = out[j]
            out[j] = lim if prev is None else max(prev, lim)
    return out[0], out[1]


def plot_input(
    runs: Sequence[Run],
    path: Path,
    transient: float = 0.0,
    smooth: float = SMOOTH_S,
    *,
    scenario: str = "",
    formats: Sequence[str] = ("png",),
    torque_limit: float | None = None,
) -> Path:
    """Fig. 7: commanded joint torque of every run, per joint.

    The torque as commanded is drawn light (sliding-mode chattering fills a band), each
    law's centred ``smooth``-second moving average bold on a white halo on top, so every law
    stays visible, and the torque limit (``torque_limit``, else where the ~/state flags show
    the commands were clipped) as dashed lines.
    """
    runs = paper_order(runs)
    fig, axes = _figure(figure_title("Control input", runs, scenario, "7"))
    labels, styles = _labels(runs), _styles(runs)
    have = any(r.tau is not None for r in runs)
    limits = (torque_limit, torque_limit) if torque_limit is not None else torque_limits(runs)
    for j, ax in enumerate(axes):
        used: set[str] = set()
        for i, r in enumerate(runs):
            if r.tau is not None and r.t_cmd is not None:
                _plot_series(
                    ax, r.t_cmd, r.tau[:, j], r, labels[i], styles[i], used, 0.4, alpha=0.18,
                    labelled=False,
                )  # fmt: skip
        for i, r in enumerate(runs):
            if r.tau is not None and r.t_cmd is not None:
                avg = moving_average(r.t_cmd, r.tau[:, j], smooth)
                _plot_series(ax, r.t_cmd, avg, r, labels[i], styles[i], used, 1.5, halo=True)
        lim = limits[j]
        if lim is not None:
            for sign in (1.0, -1.0):
                ax.axhline(
                    sign * lim,
                    color="0.25",
                    ls=(0, (5, 3)),
                    lw=0.9,
                    label=f"torque limit +-{lim:.3g} N m" if sign > 0 else None,
                )
        _decorate(ax, runs, transient)
    empty = None if have else "no torque commands in these bags"
    ylabel = f"torque $\\tau$ (N m)\nlight: commanded, bold: {smooth * 1e3:g} ms mean"
    return _finish(fig, axes, ylabel, path, empty, formats)


def write_figures(
    runs: Sequence[Run],
    out_dir: Path,
    transient: float = 0.0,
    *,
    scenario: str = "",
    formats: Sequence[str] = ("png",),
    torque_limit: float | None = None,
) -> list[Path]:
    """Write position.png, error.png and input.png (and the other ``formats``) into
    ``out_dir``; returns the PNG paths."""
    kw: dict[str, Any] = {"scenario": scenario, "formats": formats}
    return [
        plot_position(runs, out_dir / FIGURE_FILES["position"], transient, **kw),
        plot_error(runs, out_dir / FIGURE_FILES["error"], transient, **kw),
        plot_input(
            runs, out_dir / FIGURE_FILES["input"], transient, torque_limit=torque_limit, **kw
        ),
    ]
