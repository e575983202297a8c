"""CI smoke test of the benchmarks: each runs with ``--quick`` and writes valid results.

This checks that every benchmark script works end to end and that its JSON follows the
schema (``{"name", "value", "unit", "baseline", "ratio", "goal", "met"}`` per figure); it
never checks the numbers themselves (speed belongs to ``bench/``, not to tests).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "bench"
sys.path.insert(0, str(BENCH))

import common  # noqa: E402

SCRIPTS = {
    "law_step": ("bench_law_step.py", False),
    "engine": ("bench_engine.py", False),
    "sweep": ("bench_sweep.py", False),
    "analysis": ("bench_analysis.py", False),
    "lockstep": ("bench_lockstep.py", True),
    "realtime": ("bench_realtime.py", True),
    "recorder": ("bench_recorder.py", True),
    "flood": ("bench_flood.py", True),
    "soak": ("bench_soak.py", True),
    "drive": ("bench_drive.py", True),
}
#: Shorter lengths than ``--quick``'s for the benches that take one: this test checks that a
#: script works end to end and writes valid results, never its numbers.
SMOKE_ARGS: dict[str, tuple[str, ...]] = {
    "soak": ("--seconds", "8"),
    "analysis": ("--seconds", "10"),
    "drive": ("--seconds", "1"),
    "realtime": ("--seconds", "1"),
}
MACHINE_KEYS = {"cpu", "cores", "python", "numpy", "date", "commit", "platform"}


def _number_or_none(x: Any) -> bool:
    return x is None or (
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
    )


def check_figure(f: dict[str, Any]) -> None:
    """One figure record follows the schema and is self-consistent."""
    assert set(f) - {"note"} == set(common.SCHEMA_KEYS), f
    assert isinstance(f["name"], str) and f["name"].strip()
    assert isinstance(f["unit"], str)
    for key in ("value", "baseline", "ratio"):
        assert _number_or_none(f[key]), (key, f)
    assert f["goal"] is None or isinstance(f["goal"], str)
    assert f["met"] is None or isinstance(f["met"], bool)
    if f["goal"] is None:
        assert f["met"] is None, f
    if f["ratio"] is not None:
        assert f["value"] is not None and f["baseline"]
        assert f["ratio"] == pytest.approx(f["value"] / f["baseline"], rel=1e-12)


def check_doc(doc: dict[str, Any], bench: str) -> None:
    """A results file of ``bench`` from a quick run."""
    assert doc["bench"] == bench
    assert doc["quick"] is True
    assert set(doc["machine"]) >= MACHINE_KEYS
    assert isinstance(doc["figures"], list) and doc["figures"]
    for f in doc["figures"]:
        check_figure(f)
    assert any(f["goal"] for f in doc["figures"]), "every bench reports against a goal"


@pytest.mark.slow
@pytest.mark.parametrize(
    "bench",
    [
        pytest.param(name, marks=[pytest.mark.ros] if ros else [], id=name)
        for name, (_, ros) in SCRIPTS.items()
    ],
)
def test_quick_run_writes_schema_valid_json(bench: str, tmp_path: Path) -> None:
    script, _ = SCRIPTS[bench]
    proc = subprocess.run(
        [
            sys.executable,
            str(BENCH / script),
            "--quick",
            *SMOKE_ARGS.get(bench, ()),
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    doc = json.loads((tmp_path / f"{bench}.json").read_text())
    check_doc(doc, bench)
    # The printed table names every figure.
    for f in doc["figures"]:
        assert f["name"] in proc.stdout


@pytest.mark.slow
def test_run_all_writes_summary_of_the_selected_bench(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            sys.executable,
            str(BENCH / "run_all.py"),
            "--quick",
            "--only",
            "law_step",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    summary = (tmp_path / "summary.md").read_text()
    doc = json.loads((tmp_path / "law_step.json").read_text())
    for f in doc["figures"]:
        assert f"| {f['name']} |" in summary
    assert not (tmp_path / "engine.json").exists()


def test_run_all_rejects_unknown_bench(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(BENCH / "run_all.py"), "--only", "nope", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
        cwd=ROOT,
    )
    assert proc.returncode == 2 and "unknown bench" in proc.stderr


def test_figure_ratio_and_goals() -> None:
    f = common.Figure("x", 3.0, "us", 12.0, common.goal("value <= 10", "ratio <= 0.25"))
    assert f.ratio == 0.25 and f.met is True
    assert common.Figure("x", 11.0, "us", 44.0, f.goals).met is False  # value goal fails
    assert common.Figure("x", 3.0, "us", 11.0, f.goals).met is False  # ratio goal fails
    assert common.Figure("x", 3.0, "us", None, f.goals).met is None  # ratio unknown
    assert common.Figure("x", float("nan"), "us", 1.0).record()["value"] is None
    assert common.Figure("x", 1.0, "us", 0.0).ratio is None
    with pytest.raises(ValueError):
        common.goal("speed > 3")


def test_ros_env_is_loopback_only_and_in_the_bench_domain_range(tmp_path: Path) -> None:
    env = common.ros_env(105, tmp_path)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "105"
    assert env["ROS_LOG_DIR"].startswith(str(tmp_path))
    with pytest.raises(ValueError):
        common.ros_env(42, tmp_path)
