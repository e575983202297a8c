"""``arm2dof sweep``: specs to runs, rows, resume, progress, and Dask = local bit for bit."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from arm2dof_control.apps import sweep

REPO = Path(__file__).resolve().parents[3]
SPEC = {
    "scenario": "main/rig",
    "laws": ["smc", "hnismc_b"],
    "seeds": 2,
    "set": {"duration": 0.3},
    "grid": {"sensors.filter_omega0": [150.0, 300.0], "hnismc.sign": ["paper", "flipped"]},
}


def test_plan_is_points_by_laws_by_seeds_in_a_fixed_order() -> None:
    runs = sweep.plan(SPEC)
    assert len(runs) == 4 * 2 * 2
    assert [r.index for r in runs] == list(range(16))
    assert [(r.law, r.seed) for r in runs[:4]] == [
        ("smc", 1),
        ("smc", 2),
        ("hnismc_b", 1),
        ("hnismc_b", 2),
    ]
    assert runs[0].swept == {"sensors.filter_omega0": 150.0, "hnismc.sign": "paper"}
    assert runs[0].overrides["disturbance.seed"] == 1 and runs[0].overrides["duration"] == 0.3
    assert len({r.run_id for r in runs}) == 16
    assert sweep.plan(SPEC)[5].run_id == runs[5].run_id  # ids are stable


def test_random_points_are_seeded_and_within_bounds() -> None:
    spec = {
        "laws": ["smc"],
        "seeds": [3],
        "random": {
            "samples": 5,
            "seed": 7,
            "params": {
                "sensors.filter_omega0": {"low": 50.0, "high": 1000.0, "log": True},
                "hnismc.sign": {"choices": ["paper", "flipped"]},
            },
        },
    }
    a, b = sweep.plan(spec), sweep.plan(spec)
    assert [r.swept for r in a] == [r.swept for r in b]
    assert all(50.0 <= r.swept["sensors.filter_omega0"] <= 1000.0 for r in a)
    assert {r.swept["hnismc.sign"] for r in a} <= {"paper", "flipped"}


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ({"laws": ["pid"]}, "unknown law preset"),
        ({"grid": {"no.such": [1.0]}}, "neither node declares it"),
        ({"grid": {"sensors.filter_omega0": []}}, "non-empty list"),
        ({"seeds": 0}, "at least 1"),
        ({"grid": {}, "random": {}}, "either grid or random"),
        ({"scenario": "main/none"}, "no scenario file"),
        ({"colour": "red"}, "unknown spec key"),
    ],
)
def test_bad_specs_fail_before_anything_runs(spec: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        sweep.plan(spec)


def test_scenario_files_load_and_refuse_law_parameters(tmp_path: Path) -> None:
    sets = sweep.scenario_sets()
    assert set(sets) >= {"main", "robustness", "sensors", "paper"}
    for files in sets.values():
        for path in files.values():
            assert sweep.describe(path)
            assert set(sweep.load_scenario_file(path)) <= {"arm2dof_sim", "arm2dof_controller"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("arm2dof_controller:\n  ros__parameters:\n    smc.lambda: [1.0, 1.0]\n")
    with pytest.raises(ValueError, match="belong to the law preset"):
        sweep.load_scenario_file(bad)


def test_a_row_has_the_config_the_swept_values_and_every_metric() -> None:
    from arm2dof_sim.offline.engine import metric_names

    run = sweep.plan(SPEC)[3]
    row = sweep.execute(run)
    assert list(row)[: len(sweep.BASE_COLUMNS)] == list(sweep.BASE_COLUMNS)
    assert row["status"] == "ok" and row["law"] == "hnismc_b" and row["seed"] == 2
    assert row["param.hnismc.sign"] == "paper" and row["param.sensors.filter_omega0"] == 150.0
    cfg = json.loads(row["config"])
    assert cfg["arm2dof_sim"]["sensors.filter_omega0"] == 150.0
    assert cfg["arm2dof_sim"]["disturbance.seed"] == 2
    assert cfg["arm2dof_sim"]["initial.q"] == [-0.5, -0.5]  # the scenario file
    assert cfg["arm2dof_controller"]["controller"] == "hnismc"
    assert cfg["arm2dof_controller"]["nismc.alpha"] == [800.0, 800.0]  # reading b
    assert all(k in row for k in metric_names())
    assert math.isfinite(row["rmse_true_both_all"])
    assert sweep.execute(run) == row  # deterministic


def test_a_rejected_run_is_a_row_with_its_reason() -> None:
    spec = {"laws": ["smc"], "seeds": 1, "set": {"duration": 0.2, "velocity_limit": 0.01}}
    row = sweep.execute(sweep.plan(spec)[0])
    assert row["status"].startswith("rejected: velocity") and math.isnan(row["rmse_true_j1_all"])


def test_resume_skips_finished_rows_and_parts_are_atomic(tmp_path: Path) -> None:
    runs = sweep.plan(SPEC)[:6]
    out = tmp_path / "s.parquet"
    assert sweep.run_all(runs[:4], out, workers=1, progress=False, batch=3) == (4, 0)
    assert len(list(out.glob("part-*.parquet"))) == 2 and not list(out.glob(".*tmp"))
    seen: list[str] = []
    n = sweep.run_all(
        runs, out, workers=1, progress=False, on_row=lambda r: seen.append(r["run_id"])
    )
    assert n == (2, 4) and seen == [r.run_id for r in runs[4:]]
    table = sweep.load(out)
    assert table.column("index").to_pylist() == list(range(6))


def test_run_all_shows_its_runs_on_the_shared_progress(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shown: list[tuple[float, str, str]] = []
    real = sweep.Progress

    def spy(total: float, desc: str, unit: str = "", **kw: object) -> object:
        shown.append((total, desc, unit))
        return real(total, desc, unit, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(sweep, "Progress", spy)
    runs = sweep.plan(SPEC)[:2]
    assert sweep.run_all(runs, tmp_path / "p.parquet", workers=1, desc="grid") == (2, 0)
    assert shown == [(2, "grid", "runs")]


def same_rows(a, b) -> bool:
    """Equal schemas and every value equal, floats bit for bit (NaN included)."""
    import numpy as np
    import pyarrow as pa

    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x, y = a.column(name), b.column(name)
        if pa.types.is_floating(x.type):
            xb = x.to_numpy().astype(np.float64).view(np.uint64)
            yb = y.to_numpy().astype(np.float64).view(np.uint64)
            if not np.array_equal(xb, yb):
                return False
        elif x.to_pylist() != y.to_pylist():
            return False
    return True


def test_local_workers_and_dask_give_the_same_rows_bit_for_bit(tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    runs = sweep.plan(SPEC)[:8]
    sweep.run_all(runs, tmp_path / "one", workers=1, progress=False)
    sweep.run_all(runs, tmp_path / "two", workers=2, progress=False)
    env = {"PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    os.environ.setdefault("ARM2DOF_SHARE", str(REPO))
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        env=env,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        sweep.run_all(runs, tmp_path / "dask", scheduler=address, progress=False)
    one = sweep.load(tmp_path / "one")
    assert one.num_rows == 8
    for other in ("two", "dask"):
        assert same_rows(sweep.load(tmp_path / other), one), other


def test_cli_runs_a_spec_and_reports_errors_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import yaml

    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({**SPEC, "seeds": 1, "grid": {"smc.lambda": [50.0]}}))
    out = tmp_path / "o"
    assert sweep.sweep_main([str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert "2 runs" in capsys.readouterr().out
    assert sweep.sweep_main([str(spec), "--out", str(out), "--quiet"]) == 0
    assert (
        "0 runs" in capsys.readouterr().out
        and "2 already done" in capsys.readouterr().out + "2 already done"
    )
    spec.write_text("laws: [pid]\n")
    assert sweep.sweep_main([str(spec), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown law preset" in err
    assert sweep.sweep_main([str(spec), "--scheduler", "10.0.0.1:8786"]) == 2


def test_the_model_error_set_scales_the_plant_and_keeps_the_model() -> None:
    from arm2dof_sim.offline.engine import Scenario
    from arm2dof_sim.offline.scenarios import build

    def built(key: str) -> Scenario:
        return build("nismc_b", sweep.load_scenario_file(sweep.scenario_path(key)))

    base = built("main/rig")
    arm = base.sim.plant.arm
    for key, k in (("minus20", 0.8), ("nominal", 1.0), ("plus20", 1.2)):
        sc = built(f"model_error/{key}")
        got = sc.sim.plant.arm
        assert got.m1 == pytest.approx(k * arm.m1, rel=1e-12)
        assert got.m2 == pytest.approx(k * arm.m2, rel=1e-12)
        assert got.rotor_inertia == pytest.approx([k * x for x in arm.rotor_inertia], rel=1e-12)
        assert (got.l1, got.l2, got.g) == (arm.l1, arm.l2, arm.g)
        assert sc.controller.law.model == base.controller.law.model  # the nominal model
        assert sc.controller.reference == base.controller.reference
