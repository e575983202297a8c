"""The study's figures: box plots per law and scenario, heatmaps over two swept parameters.

Input is the study's summary (:func:`arm2dof_control.apps.study.summarise`); matplotlib (Agg).
The (omega0, gain) heatmaps carry the sampled-loop stability boundary (spectral radius 1 of
:mod:`arm2dof_sim.offline.stability`) computed on a finer grid over the same ranges.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from arm2dof_control.analysis.plots import LAW_COLORS, save_figure

_READING_LAWS = {"a": ("smc", "nismc_a", "hnismc_a"), "b": ("smc", "nismc_b", "hnismc_b")}


def _law_color(preset: str) -> str:
    return LAW_COLORS.get(preset.split("_", maxsplit=1)[0], "#7f7f7f")


def _label(preset: str) -> str:
    law, _, reading = preset.partition("_")
    return f"{law.upper()} ({reading})" if reading else law.upper()


def box_plot(key: str, scenario: Mapping[str, Any], path: Path, formats: Sequence[str]) -> Path:
    """One scenario: per reading, a box per law of the RMSE after the transient over seeds,
    each seed a dot, the mean and its 95% interval a black bar."""
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.8), constrained_layout=True)
    for ax, (reading, laws) in zip(axes, _READING_LAWS.items(), strict=True):
        data = [np.asarray(scenario["values"][law], dtype=float) * 1e3 for law in laws]
        finite = [d[np.isfinite(d)] for d in data]
        bp = ax.boxplot(finite, widths=0.5, patch_artist=True, showfliers=False)
        for patch, law in zip(bp["boxes"], laws, strict=True):
            patch.set_facecolor(_law_color(law))
            patch.set_alpha(0.35)
        rng = np.random.default_rng(0)
        for i, (d, law) in enumerate(zip(finite, laws, strict=True), start=1):
            ax.plot(i + rng.uniform(-0.12, 0.12, d.size), d, "o", ms=3, color=_law_color(law))
            st = scenario["stats"][law]["rmse_true_both_after"]
            if math.isfinite(st["low"]):
                ax.errorbar(
                    i + 0.3,
                    st["mean"] * 1e3,
                    yerr=[[(st["mean"] - st["low"]) * 1e3], [(st["high"] - st["mean"]) * 1e3]],
                    fmt="D",
                    color="black",
                    ms=4,
                    capsize=3,
                    label="mean, 95% interval" if i == 1 else None,
                )
        ax.set_xticks(range(1, len(laws) + 1), [_label(law) for law in laws])
        ax.set_title(f"gain reading ({reading})", fontsize=10)
        ax.grid(True, axis="y", lw=0.4, alpha=0.6)
    for ax in axes:
        ax.set_ylabel("RMSE of the true error,\nboth joints, after transient (mrad)")
    axes[0].legend(loc="upper left", fontsize=8, frameon=False)
    fig.suptitle(f"{key}: RMSE per seed under SMC, NISMC, HNISMC", fontsize=11)
    return save_figure(fig, path, formats)


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.log(np.asarray(values, dtype=float))
    if v.size == 1:
        return np.exp(np.array([v[0] - 0.5, v[0] + 0.5]))
    mid = 0.5 * (v[1:] + v[:-1])
    return np.exp(np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]]))


def gain_heatmap(
    law: str,
    cell: Mapping[str, Any],
    omega0: Sequence[float],
    boundary: Mapping[str, Any] | None,
    path: Path,
    formats: Sequence[str],
) -> Path:
    """RMSE after the transient over (omega0 rows, gain columns), log colour scale; the
    stability boundary (rho = 1 per tick) as a contour when given."""
    z = np.asarray(cell["rmse"], dtype=float) * 1e3
    fig, ax = plt.subplots(figsize=(6.6, 4.8), constrained_layout=True)
    finite = z[np.isfinite(z) & (z > 0)]
    norm = matplotlib.colors.LogNorm(
        vmin=float(finite.min()) if finite.size else 1e-3,
        vmax=float(finite.max()) if finite.size else 1.0,
    )
    gx, gy = _edges(cell["values"]), _edges(omega0)
    mesh = ax.pcolormesh(gx, gy, np.ma.masked_invalid(z), norm=norm, cmap="viridis")
    for r, w0 in enumerate(omega0):
        for c, g in enumerate(cell["values"]):
            if math.isfinite(z[r, c]):
                ax.text(g, w0, f"{z[r, c]:.3g}", ha="center", va="center", fontsize=7, color="w")
    if boundary is not None:
        rho = np.asarray(boundary["rho"], dtype=float)
        cs = ax.contour(
            boundary["values"], boundary["omega0"], rho, levels=[1.0 + 1e-6], colors="red",
            linewidths=1.8,
        )  # fmt: skip
        ax.clabel(cs, fmt=lambda _: "rho = 1", fontsize=8)
        ax.contourf(
            boundary["values"], boundary["omega0"], rho, levels=[1.0 + 1e-6, np.inf],
            colors="none", hatches=["//"],
        )  # fmt: skip
        ax.plot([], [], color="red", label="sampled-loop stability boundary, rho = 1")
        ax.fill([], [], fill=False, hatch="//", label="predicted unstable (rho > 1)")
        ax.legend(loc="lower right", fontsize=8, framealpha=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"{cell['gain']} (both joints)")
    ax.set_ylabel("velocity filter omega0 (rad/s)")
    fig.colorbar(mesh, ax=ax, label="RMSE after transient, both joints (mrad)")
    ax.set_title(f"{_label(law)}: RMSE over filter omega0 x {cell['gain']}", fontsize=10)
    return save_figure(fig, path, formats)


def xi_heatmap(cell: Mapping[str, Any], path: Path, formats: Sequence[str]) -> Path:
    """HNISMC (reading b) minus NISMC (b), mean paired difference (mrad) over xi x sign."""
    z = np.array([[c["mean"] for c in row] for row in cell["diff"]], dtype=float) * 1e3
    fig, ax = plt.subplots(figsize=(5.2, 4.2), constrained_layout=True)
    lim = float(np.nanmax(np.abs(z))) if np.any(np.isfinite(z)) else 1.0
    mesh = ax.imshow(z, cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto", origin="lower")
    for r in range(z.shape[0]):
        for c in range(z.shape[1]):
            d = cell["diff"][r][c]
            if math.isfinite(d["mean"]):
                txt = f"{d['mean'] * 1e3:+.3g}\n[{d['low'] * 1e3:+.2g}, {d['high'] * 1e3:+.2g}]"
                ax.text(c, r, f"{txt}\n{d['verdict']}", ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(cell["signs"])), [f"sign: {s}" for s in cell["signs"]])
    ax.set_yticks(range(len(cell["xi"])), [f"{x:g}" for x in cell["xi"]])
    ax.set_ylabel("xi1 = xi2 (rad/s^2)")
    fig.colorbar(mesh, ax=ax, label="HNISMC (b) - NISMC (b), RMSE after (mrad)")
    ax.set_title("HNISMC's added term: gain x sign (blue: HNISMC better)", fontsize=10)
    return save_figure(fig, path, formats)


def write_study_figures(
    summary: Mapping[str, Any], out: Path, formats: Sequence[str] = ("png",)
) -> dict[str, str]:
    """Every figure of the study into ``out``; figure key -> PNG file name."""
    figs: dict[str, str] = {}
    for key, sc in summary["scenarios"].items():
        name = "box_" + key.replace("/", "_") + ".png"
        box_plot(key, sc, out / name, formats)
        figs[f"box:{key}"] = name
    hm = summary["heatmaps"]
    if hm is None:
        return figs
    for law in ("smc", "nismc_a"):
        cell = hm[law]
        if not cell["values"]:
            continue
        name = f"heat_{law}.png"
        gain_heatmap(
            law, cell, hm["omega0"], hm.get("stability", {}).get(law), out / name, formats
        )
        figs[f"heat:{law}"] = name
    if hm["hnismc_xi"]["xi"]:
        xi_heatmap(hm["hnismc_xi"], out / "heat_xi.png", formats)
        figs["heat:xi"] = "heat_xi.png"
    return figs
