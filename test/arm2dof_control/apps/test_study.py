"""``arm2dof study`` in its CI-sized form: plan, verdicts, report files, resume."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from arm2dof_control.analysis import study_verdicts as verdicts
from arm2dof_control.analysis.stats import WITHIN_NOISE
from arm2dof_control.analysis.study_report import markdown
from arm2dof_control.apps import study
from arm2dof_control.apps.sweep import describe, scenario_path


@pytest.mark.parametrize(
    ("text", "want"), [("8", (1, 8)), ("101-108", (101, 8)), (" 0-1 ", (0, 2))]
)
def test_seeds_are_a_count_or_a_range(text: str, want: tuple[int, int]) -> None:
    assert study.parse_seeds(text) == want


@pytest.mark.parametrize("text", ["1", "5-5", "8-3", "x", "1-b", "-3"])
def test_seeds_that_give_no_interval_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match="--seeds"):
        study.parse_seeds(text)


def test_held_out_seeds_and_no_heatmaps_change_the_plan() -> None:
    cfg = replace(study.StudyConfig.small(), first_seed=101, heatmaps=False, sets=("main",))
    runs = study.plan(cfg)
    assert {r.seed for r in runs} == {101, 102, 103} and not any(r.swept for r in runs)
    assert {r.overrides["disturbance.seed"] for r in runs} == {101, 102, 103}
    tuning = (("smc", (("seeds", "1,2,3"),)), ("nismc", (("seeds", "3,101"),)))
    assert replace(cfg, tuning=tuning).in_sample() == {"smc": [], "nismc": [101]}


def test_plan_covers_every_set_scenario_law_and_seed() -> None:
    cfg = study.StudyConfig.small()
    runs = study.plan(cfg)
    verdict = [r for r in runs if not r.swept]
    scenarios = {r.scenario for r in verdict}
    assert {s.split("/")[0] for s in scenarios} == set(cfg.sets)
    assert len(verdict) == len(scenarios) * len(verdicts.LAWS) * cfg.seeds
    assert all(r.overrides["duration"] == cfg.duration for r in runs)
    assert len({r.run_id for r in runs}) == len(runs)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, study.Outcome]:
    out = tmp_path_factory.mktemp("study") / "report"
    cfg = replace(study.StudyConfig.small(), duration=1.5)
    return out, study.run_study(cfg, out, workers=2, progress=False, formats=("png", "svg"))


def test_the_small_study_writes_the_report_with_a_verdict_per_claim(small) -> None:
    out, _ = small
    for name in ("index.html", "summary.json", "cells.csv", "heat_smc.png", "heat_xi.png"):
        assert (out / name).is_file(), name
    assert (out / "box_main_rig.svg").is_file()
    doc = json.loads((out / "summary.json").read_text())
    assert set(doc["scenarios"]) >= {"main/rig", "robustness/disturbance", "sensors/ideal"}
    for sc in doc["scenarios"].values():
        for reading in ("a", "b"):
            v = sc["verdicts"][reading]
            for claim in verdicts.CLAIMS:
                assert v[claim]["verdict"] in (
                    verdicts.HOLDS,
                    verdicts.CONTRADICTED,
                    WITHIN_NOISE,
                    "better, not much",
                    "undecided",
                )
            assert v["rmse"]["smc"]["n"] == 3 and v["rmse"]["smc"]["low"] is not None
    page = (out / "index.html").read_text()
    assert page.count("<tr>") > 2 * len(doc["scenarios"])
    for claim in verdicts.CLAIMS.values():
        assert claim in page
    assert describe(scenario_path("main/rig")) in page  # each scenario's own description
    stab = doc["heatmaps"]["stability"]["nismc_a"]
    assert len(stab["rho"]) == 3 and math.isfinite(stab["rho"][0][0])


def test_a_second_start_runs_nothing_again(small) -> None:
    out, res = small
    again = study.run_study(
        replace(study.StudyConfig.small(), duration=1.5), out, workers=1, progress=False
    )
    assert again.runs == 0 and again.skipped == res.runs
    assert again.summary["scenarios"].keys() == res.summary["scenarios"].keys()


def test_the_committed_report_and_its_table_in_docs_agree() -> None:
    root = Path(__file__).resolve().parents[3]
    summary = json.loads((root / "docs" / "study" / "summary.json").read_text())
    table = markdown(summary)
    assert (root / "docs" / "study" / "summary.md").read_text() == table
    assert table in (root / "docs" / "study.md").read_text()
    assert summary["config"]["seeds"] == 8 and summary["config"]["duration_s"] == 10.0
    assert set(summary["config"]["sets"]) == {"main", "robustness", "sensors", "paper"}
    assert (root / "docs" / "study" / "index.html").is_file()


def test_the_committed_tuned_studies_are_held_out_and_their_tables_are_in_docs() -> None:
    from arm2dof_control.apps.tune import gains_table

    root = Path(__file__).resolve().parents[3]
    doc = (root / "docs" / "study.md").read_text()
    tuned_on = {"model_error": "main", "transfer": "main"}  # else the study's own set
    studies = sorted((root / "docs" / "study" / "tuned").glob("*/summary.json"))
    names = {p.parent.name for p in studies}
    assert names >= {"main", "robustness", "sensors", "paper", "model_error"}
    for path in studies:
        name = path.parent.name
        summary = json.loads(path.read_text())
        table = markdown(summary)
        assert (path.parent / "summary.md").read_text() == table
        assert table in doc, name
        cfg = summary["config"]
        assert set(cfg["tuned"]) == {"smc", "nismc", "hnismc"}
        assert cfg["in_sample"] == {law: [] for law in cfg["tuned"]}  # held-out seeds only
        source = tuned_on.get(name, name)
        assert {rec["set"] for rec in cfg["tuning"].values()} == {source}
        if name not in tuned_on:
            assert cfg["sets"] == [name]
        presets = dict(study.load_presets(root / "config" / "tuned" / source))
        for law, gains in cfg["tuned"].items():  # the committed presets are what ran
            assert gains == {k: list(v) if isinstance(v, tuple) else v for k, v in presets[law]}
    for path in sorted((root / "config" / "tuned").glob("*/summary.json")):
        assert gains_table(json.loads(path.read_text())) in doc, path
