"""The figures: law, reading and scenario in titles and legends, Fig. 7's limit lines and
light raw commands, the position inset, SVG/PDF copies, and a legend that fits."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from arm2dof_control.analysis import extract, plots, report


def test_reading_and_law_labels() -> None:
    assert plots.reading_of("nismc (b)") == "b" and plots.reading_of("hnismc_a") == "a"
    assert plots.reading_of("smc") is None and plots.reading_of("my run") is None
    assert plots.law_label("nismc", "nismc (b)") == "NISMC (b)"
    assert plots.law_label("smc", "smc_b") == "SMC"  # the reading only matters for NISMC laws


def _capture(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    figs: list[Any] = []
    real = plots.save_figure

    def keep(fig: Any, path: Path, formats: Any = ("png",), dpi: int = 110) -> Path:
        fig.canvas.draw()
        figs.append(
            {
                "title": fig._suptitle.get_text(),
                "legend": [t.get_text() for t in fig.legends[0].get_texts()]
                if fig.legends
                else [],
                "fits": all(
                    fig.bbox.contains(*p) for p in fig.legends[0].get_window_extent().corners()
                )
                if fig.legends
                else True,
                "lines": [ln for ax in fig.axes for ln in ax.get_lines()],
                "insets": sum(
                    1
                    for ax in fig.axes
                    for child in ax.child_axes
                    if child.get_title().startswith("zoom")
                ),
            }
        )
        return real(fig, path, formats, dpi)

    monkeypatch.setattr(plots, "save_figure", keep)
    return figs


def test_titles_legends_limit_lines_inset_and_formats(
    three_bags: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    figs = _capture(monkeypatch)
    runs = extract.load_runs(three_bags, ["smc", "nismc (b)", "hnismc (b)"])
    out = tmp_path / "f"
    out.mkdir()
    plots.write_figures(runs, out, 1.0, scenario="synthetic rig", formats=("png", "svg", "pdf"))
    for name in ("position", "error", "input"):
        for ext in ("png", "svg", "pdf"):
            assert (out / f"{name}.{ext}").stat().st_size > 1000, (name, ext)
    pos, _, inp = figs
    for f in figs:
        assert "SMC, NISMC (b), HNISMC (b)" in f["title"] and "synthetic rig" in f["title"]
        assert {"SMC", "NISMC (b)", "HNISMC (b)"} <= set(f["legend"]) and f["fits"]
    assert pos["insets"] == 2  # one zoom per joint
    # Fig. 7: the limit (the synthetic shoulder torque is clipped at 1.4 N m) as dashed lines,
    # raw commands light, each law's mean bold on top.
    assert any(lab.startswith("torque limit") for lab in inp["legend"])
    dashed = [ln for ln in inp["lines"] if abs(abs(ln.get_ydata()[0]) - 1.4) < 1e-9]
    assert len(dashed) == 2
    alphas = sorted({ln.get_alpha() for ln in inp["lines"] if ln.get_alpha() is not None})
    assert alphas and alphas[0] <= 0.2
    bold = [ln for ln in inp["lines"] if ln.get_path_effects()]
    assert len(bold) == 3 * 2  # three laws' means per joint


def test_a_live_multi_segment_legend_fits(
    synth: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    figs = _capture(monkeypatch)
    bags = [
        synth.write_run(
            tmp_path / f"live-run-with-a-long-name-{k}.mcap", synth.Spec(switch_at=1.0)
        )
        for k in range(4)
    ]
    runs = extract.load_runs(bags)
    plots.plot_error(runs, tmp_path / "e.png", 0.5, scenario="live rig")
    (fig,) = figs
    assert len(fig["legend"]) >= 8 and fig["fits"]


def test_analyze_writes_the_requested_formats(three_bags: list[Path], tmp_path: Path) -> None:
    doc = report.analyze(three_bags, tmp_path / "r", formats=["png", "svg"], scenario="x")
    names = {Path(f).name for f in doc["files"]}
    assert {"position.svg", "error.svg", "input.svg"} <= names and "input.pdf" not in names
    with pytest.raises(report.AnalysisError, match="formats"):
        report.analyze(three_bags, tmp_path / "s", formats=["gif"])
