"""``arm2dof tune``: equal budget per law, seeded and resumable trials, constraints in the
output, Dask = local, presets the controller loads, ``arm2dof study --presets``."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("optuna")
pytest.importorskip("yaml")

from arm2dof_control.apps import study, tune
from arm2dof_control.apps.cli import COMMANDS, main
from arm2dof_control.core.tuning import CONSTRAINTS, search_space

REPO = Path(__file__).resolve().parents[3]
#: Short runs; bounds loose enough that trials can be feasible.
CFG = tune.TuneConfig(
    trials=4,
    seeds=1,
    duration=0.6,
    transient=0.2,
    tv_bound=1e9,
    max_saturation=1.0,
    seed=7,
)


def _trials(doc: dict[str, Any], law: str) -> list[tuple[Any, ...]]:
    return [
        (t["number"], t["state"], t["value"], json.dumps(t["gains"], sort_keys=True))
        for t in doc["laws"][law]["trials"]
    ]


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("tuned")
    os.environ.setdefault("ARM2DOF_SHARE", str(REPO))
    doc = tune.run_tune(CFG, out, workers=1, progress=False)
    return out, doc


def test_tune_is_a_command_with_its_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert "tune" in COMMANDS
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--trials", "--scheduler", "--tv-bound", "--max-saturation", "--seed", "--set"):
        assert opt in out


def test_every_law_gets_the_same_number_of_trials(tuned: tuple[Path, dict[str, Any]]) -> None:
    _, doc = tuned
    assert list(doc["laws"]) == list(CFG.laws)
    for law, res in doc["laws"].items():
        assert res["n_trials"] == CFG.trials == len(res["trials"]), law
        dims = {d.name for d in search_space(law)}
        assert {d["name"] for d in res["space"]} == dims
        for t in res["trials"]:
            assert t["state"] == "complete"
            assert math.isfinite(t["value"]) and t["value"] > 0.0


def test_summary_says_what_makes_it_reproducible(tuned: tuple[Path, dict[str, Any]]) -> None:
    out, doc = tuned
    assert json.loads((out / "summary.json").read_text()) == doc
    assert doc["seed"] == 7 and doc["trials_per_law"] == 4
    assert doc["scenario_set"] == "main" and doc["scenarios"] == ["rig"]
    assert doc["seeds"] == [1] and doc["duration_s"] == 0.6 and doc["transient_s"] == 0.2
    assert doc["commit"] and doc["commit"] != ""


def test_every_trial_lists_its_constraints(tuned: tuple[Path, dict[str, Any]]) -> None:
    _, doc = tuned
    assert set(CONSTRAINTS) <= set(doc["constraints"])
    for res in doc["laws"].values():
        for t in res["trials"]:
            assert list(t["constraints"]) == list(CONSTRAINTS)
            assert t["feasible"] == all(c <= 0.0 for c in t["constraints"].values())
            assert t["peak_demand_ratio"] > 0.0


def test_tuning_seeds_can_start_elsewhere_and_the_header_says_which() -> None:
    cfg = tune.TuneConfig(**{**CFG.__dict__, "seeds": 2, "first_seed": 11})
    runs = tune.plan_runs(cfg, "smc", {})
    assert [r.seed for r in runs] == [11, 12] == cfg.seed_list()
    assert [r.overrides["disturbance.seed"] for r in runs] == [11, 12]
    line = tune.tuning_line(cfg, "abc", {"number": 3, "value": 2e-4})
    assert tune.tuning_record("# " + line) == {
        "seed": "7",
        "trials": "4",
        "set": "main",
        "seeds": "11,12",
        "duration": "0.6",
        "transient": "0.2",
        "commit": "abc",
        "best_trial": "3",
        "best_mrad": "0.2",
    }


def test_the_same_seed_gives_the_same_trials_and_another_seed_others(
    tuned: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    _, doc = tuned
    cfg = tune.TuneConfig(**{**CFG.__dict__, "laws": ("smc",)})
    again = tune.run_tune(cfg, tmp_path / "again", workers=1, progress=False)
    assert _trials(again, "smc") == _trials(doc, "smc")
    other = tune.run_tune(
        tune.TuneConfig(**{**cfg.__dict__, "seed": 8}), tmp_path / "other", progress=False
    )
    assert [t[3] for t in _trials(other, "smc")] != [t[3] for t in _trials(doc, "smc")]


def test_a_second_start_continues_the_study_to_the_same_trials(
    tuned: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    _, doc = tuned
    cfg = tune.TuneConfig(**{**CFG.__dict__, "laws": ("nismc",), "trials": 2})
    first = tune.run_tune(cfg, tmp_path, workers=1, progress=False)
    assert first["laws"]["nismc"]["n_trials"] == 2
    same = tune.run_tune(cfg, tmp_path, workers=1, progress=False)
    assert _trials(same, "nismc") == _trials(first, "nismc")  # budget met: nothing run
    more = tune.run_tune(
        tune.TuneConfig(**{**cfg.__dict__, "trials": 4}), tmp_path, workers=1, progress=False
    )
    assert more["laws"]["nismc"]["n_trials"] == 4
    assert _trials(more, "nismc") == _trials(doc, "nismc")  # as if never interrupted


def test_presets_load_into_the_controller_parameters(tuned: tuple[Path, dict[str, Any]]) -> None:
    import yaml

    from arm2dof_control import ros_interface
    from arm2dof_control.core.controller_params import controller_config, controller_params

    out, doc = tuned
    names = {sp.name for sp in controller_params()}
    for law, res in doc["laws"].items():
        best = res["best"]
        assert best is not None and best["feasible"]
        assert best["value"] == min(t["value"] for t in res["trials"] if t["feasible"])
        text = (out / f"{law}.yaml").read_text()
        assert "arm2dof tune" in text and f"seed {CFG.seed}" in text
        rec = tune.tuning_record(text)
        assert rec is not None
        assert (rec["seed"], rec["trials"], rec["set"]) == (str(CFG.seed), "4", "main")
        assert rec["seeds"] == "1" and rec["commit"] == doc["commit"]
        assert rec["best_trial"] == str(best["number"])
        vals = yaml.safe_load(text)[ros_interface.CONTROLLER_NODE]["ros__parameters"]
        assert set(vals) <= names
        cfg = controller_config(vals)
        assert cfg.core.law.law == law
        for param, x in best["gains"].items():
            assert vals[param] == x
            group, field = param.split(".")
            got = getattr(cfg.core.law.gains[group], {"lambda": "lam"}.get(field, field))
            assert got == tuple(x)


def test_study_runs_on_tuned_presets(tuned: tuple[Path, dict[str, Any]]) -> None:
    out, doc = tuned
    cfg = study.StudyConfig.small()
    cfg = study.StudyConfig(**{**cfg.__dict__, "tuned": study.load_presets(out)})
    runs = study.plan(cfg)
    lam = doc["laws"]["smc"]["best"]["gains"]["smc.lambda"]
    beta = doc["laws"]["nismc"]["best"]["gains"]["nismc.beta"]
    plain = [r for r in runs if not r.swept]
    assert plain
    for r in plain:
        if r.law == "smc":
            assert r.overrides["smc.lambda"] == lam
        if r.law.startswith("nismc"):
            assert r.overrides["nismc.beta"] == beta  # both readings: the tuned gains
    with pytest.raises(ValueError, match="no preset"):
        study.load_presets(REPO / "docs")


def test_constraints_not_met_are_said_and_give_no_preset(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    os.environ.setdefault("ARM2DOF_SHARE", str(REPO))
    argv = ["tune", "--out", str(tmp_path), "--laws", "smc", "--trials", "2", "--seeds", "1"]
    argv += ["--duration", "0.6", "--transient", "0.2", "--tv-bound", "1e-6", "--workers", "1"]
    assert main([*argv, "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "constraints (<= 0 met): torque, current, chattering" in out
    assert "smc: 2 trials, none feasible: no preset written" in out
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert doc["laws"]["smc"]["best"] is None
    assert all(t["constraints"]["chattering"] > 0.0 for t in doc["laws"]["smc"]["trials"])
    assert not (tmp_path / "smc.yaml").exists()


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["--trials", "0"], "--trials must be >= 1"),
        (["--laws", "nope"], "unknown law 'nope'"),
        (["--tv-bound", "0"], "--tv-bound must be > 0"),
        (["--scheduler", "127.0.0.1:1"], "--scheduler must be tcp://"),
        (["--seeds", "5-4"], "--seeds must give >= 1 seeds"),
    ],
)
def test_bad_options_give_one_line_and_exit_2(
    args: list[str], text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tune", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0]
    assert not (tmp_path / "x").exists()


def test_dask_local_cluster_gives_the_same_trials(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    os.environ.setdefault("ARM2DOF_SHARE", str(REPO))
    cfg = tune.TuneConfig(**{**CFG.__dict__, "laws": ("hnismc",), "seeds": 2})
    local = tune.run_tune(cfg, tmp_path / "local", workers=1, progress=False)
    env = {"PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        env={**env, "ARM2DOF_SHARE": str(REPO)},
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        remote = tune.run_tune(cfg, tmp_path / "dask", scheduler=address, progress=False)
    assert _trials(remote, "hnismc") == _trials(local, "hnismc")


def test_the_first_trials_are_the_papers_gains(tuned: tuple[Path, dict[str, Any]]) -> None:
    from arm2dof_control.core.controller_params import preset_values

    _, doc = tuned
    for law, presets in (("smc", ["smc"]), ("nismc", ["nismc_a", "nismc_b"])):
        trials = doc["laws"][law]["trials"]
        for t, preset in zip(trials, presets, strict=False):
            paper = preset_values(preset)
            assert t["gains"] == {k: paper[k] for k in t["gains"]}, (law, preset)
        assert trials[len(presets)]["gains"] != trials[0]["gains"]  # then the sampler's


def test_a_trial_left_running_is_not_counted_and_changes_no_trial(
    tuned: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    import optuna

    _, doc = tuned
    cfg = tune.TuneConfig(**{**CFG.__dict__, "laws": ("smc",)})
    store = tune.storage(tmp_path / tune.JOURNAL)
    first = tune.run_tune(
        tune.TuneConfig(**{**cfg.__dict__, "trials": 2}), tmp_path, progress=False
    )
    assert first["laws"]["smc"]["n_trials"] == 2
    study = optuna.load_study(study_name="smc", storage=store)
    study.ask()  # a start killed in the middle of its third trial
    more = tune.run_tune(cfg, tmp_path, workers=1, progress=False)
    trials = more["laws"]["smc"]["trials"]
    assert len(trials) == 4 and [t["number"] for t in trials] == [0, 1, 3, 4]
    assert [t[2:] for t in _trials(more, "smc")] == [t[2:] for t in _trials(doc, "smc")]
    states = [t.state.name for t in optuna.load_study(study_name="smc", storage=store).trials]
    assert states == ["COMPLETE", "COMPLETE", "FAIL", "COMPLETE", "COMPLETE"]


def test_the_study_of_tuned_presets_knows_held_out_from_tuning_seeds(
    tuned: tuple[Path, dict[str, Any]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, doc = tuned
    argv = ["study", "--presets", str(out), "--sets", "main", "--duration", "0.6"]
    argv += ["--transient", "0.2", "--no-heatmaps", "--workers", "1", "--quiet"]
    assert main([*argv, "--seeds", "2-3", "--out", str(tmp_path / "held")]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err
    assert "main/rig (tuned):" in captured.out and "(a)" not in captured.out
    held = json.loads((tmp_path / "held" / "summary.json").read_text())
    cfg = held["config"]
    assert cfg["seed_list"] == [2, 3] and held["heatmaps"] is None
    assert cfg["commit"] == doc["commit"]  # the study's source tree, as the tuning's
    assert cfg["in_sample"] == {"smc": [], "nismc": [], "hnismc": []}
    assert cfg["tuning"]["smc"]["seeds"] == "1" and cfg["tuning"]["smc"]["commit"] == doc["commit"]
    assert not list((tmp_path / "held").glob("heat_*"))
    table = (tmp_path / "held" / "summary.md").read_text()
    assert "| main/rig | tuned |" in table and "| main/rig | a |" not in table
    assert "| HNISMC |" in table

    assert main([*argv, "--seeds", "1-2", "--out", str(tmp_path / "in")]) == 0
    err = capsys.readouterr().err
    for law in ("smc", "nismc", "hnismc"):
        assert f"warning: {law} was tuned on seed(s) 1 of this study" in err
    inside = json.loads((tmp_path / "in" / "summary.json").read_text())
    assert inside["config"]["in_sample"]["smc"] == [1]
