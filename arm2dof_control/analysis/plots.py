"""The paper's three figures from runs: position (Fig. 5), error (Fig. 6), input (Fig. 7).

All runs overlaid, one panel per joint, coloured by law. The one module that imports
matplotlib (Agg backend, no display needed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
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
            text = law_title(law)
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
) -> None:
    for k, (seg, mask) in enumerate(_segment_slices(t, run.segments)):
        if not np.any(mask):
            continue
        tt, yy = envelope(t[mask], y[mask])
        label = labels[seg.law]
        ax.plot(
            tt,
            yy,
            style,
            color=law_color(seg.law, k),
            lw=lw * _LAW_WIDTH.get(seg.law, 1.0),
            alpha=alpha,
            label=None if (label in used or not labelled) else label,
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
        ax.axvspan(0.0, transient, color="0.85", alpha=0.5, lw=0, label="excluded transient")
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


def _finish(fig: Figure, axes: list[Axes], ylabel: str, path: Path, empty: str | None) -> Path:
    handles: dict[str, Any] = {}
    for j, ax in enumerate(axes):
        ax.set_title(f"{JOINTS[j].capitalize()} (joint {j + 1})", fontsize=11)
        ax.set_ylabel(ylabel)
        if empty is not None:
            ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes)
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles and empty is None:
        fig.legend(
            list(handles.values()),
            list(handles.keys()),
            loc="outside lower center",
            ncols=min(len(handles), 5),
            fontsize=10,
            frameon=False,
        )
    axes[-1].set_xlabel("time (s)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_position(runs: Sequence[Run], path: Path, transient: float = 0.0) -> Path:
    """Fig. 5: measured q of every run and the desired q_d, per joint."""
    fig, axes = _figure("Position tracking under SMC, NISMC and HNISMC (cf. paper Fig. 5)")
    runs = paper_order(runs)
    labels, styles = _labels(runs), _styles(runs)
    shared = _same_reference(runs)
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
    return _finish(fig, axes, "angle (rad)", path, None if runs else "no runs")


def plot_error(runs: Sequence[Run], path: Path, transient: float = 0.0) -> Path:
    """Fig. 6: tracking error e = q_d - q of every run, per joint."""
    fig, axes = _figure("Tracking error under SMC, NISMC and HNISMC (cf. paper Fig. 6)")
    runs = paper_order(runs)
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
    return _finish(fig, axes, "error $e = q_d - q$ (rad)", path, empty)


def plot_input(
    runs: Sequence[Run], path: Path, transient: float = 0.0, smooth: float = SMOOTH_S
) -> Path:
    """Fig. 7: commanded joint torque of every run, per joint.

    The torque as commanded is drawn faint (sliding-mode chattering fills a band) and its
    centred ``smooth``-second moving average bold on top, so the laws stay comparable.
    """
    fig, axes = _figure("Control input under SMC, NISMC and HNISMC (cf. paper Fig. 7)")
    runs = paper_order(runs)
    labels, styles = _labels(runs), _styles(runs)
    have = any(r.tau is not None for r in runs)
    for j, ax in enumerate(axes):
        used: set[str] = set()
        for i, r in enumerate(runs):
            if r.tau is not None and r.t_cmd is not None:
                _plot_series(
                    ax,
                    r.t_cmd,
                    r.tau[:, j],
                    r,
                    labels[i],
                    styles[i],
                    used,
                    0.5,
                    alpha=0.3,
                    labelled=False,
                )
        for i, r in enumerate(runs):
            if r.tau is not None and r.t_cmd is not None:
                avg = moving_average(r.t_cmd, r.tau[:, j], smooth)
                _plot_series(ax, r.t_cmd, avg, r, labels[i], styles[i], used, 1.4)
        _decorate(ax, runs, transient)
    empty = None if have else "no torque commands in these bags"
    ylabel = f"torque $\\tau$ (N m)\nfaint: commanded, bold: {smooth * 1e3:g} ms mean"
    return _finish(fig, axes, ylabel, path, empty)


def write_figures(runs: Sequence[Run], out_dir: Path, transient: float = 0.0) -> list[Path]:
    """Write position.png, error.png and input.png into ``out_dir``; returns the paths."""
    return [
        plot_position(runs, out_dir / FIGURE_FILES["position"], transient),
        plot_error(runs, out_dir / FIGURE_FILES["error"], transient),
        plot_input(runs, out_dir / FIGURE_FILES["input"], transient),
    ]
