"""``arm2dof study``: the scenario sets x laws x seeds, and a verdict on each claim of the paper.

The paper's claims C1-C3 (SMC the worst; NISMC much better than SMC; HNISMC better still)
are judged by :mod:`arm2dof_control.analysis.study_verdicts`: the study runs every scenario
of every set (``config/scenarios/<set>/*.yaml``) with SMC and with NISMC and HNISMC under
both gain readings (errata E5), N seeds each (default 8, the same seeds for every law).

Two heatmaps over two swept parameters each, on the main rig: the RMSE over (velocity
filter omega0, velocity gain) for SMC (lambda) and NISMC (beta, alpha 50), with the
sampled-loop stability boundary of :mod:`arm2dof_sim.offline.stability` drawn on them; and
HNISMC's gain xi (= xi1 = xi2) against its sign option, as the paired difference to NISMC.

Everything runs through :mod:`arm2dof_control.apps.sweep` (local cores or ``--scheduler``, the
Parquet rows under ``OUT/runs.parquet``, resumable), then
:mod:`arm2dof_control.analysis.study_report` writes ``OUT/index.html`` (verdicts, numbers and
intervals, box plots per law, the heatmaps), ``OUT/summary.json`` and ``OUT/cells.csv``.
``--small`` is the CI-sized form (3 seeds, 2 s runs, 2 x 2 heatmaps). ``--presets DIR`` runs
every law with the gains of ``DIR/<law>.yaml`` (``arm2dof tune``'s presets) instead of the
paper's: both readings of a tuned law then hold the same gains, so they give one verdict.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arm2dof_control.analysis.study_verdicts import (
    CLAIMS,
    LAWS,
    METRIC,
    MUCH,
    READING_LAWS,
    cell_stats,
    judge,
    law_values,
)
from arm2dof_control.apps.sweep import RunSpec, SweepError

PROG = "arm2dof study"


@dataclass(frozen=True)
class StudyConfig:
    """What to run; defaults are the full study, :meth:`small` the CI-sized form."""

    sets: tuple[str, ...] = ("main", "robustness", "sensors", "paper")
    seeds: int = 8
    duration: float = 10.0
    transient: float = 1.0
    omega0: tuple[float, ...] = (30.0, 60.0, 100.0, 200.0, 300.0, 600.0, 1000.0)
    lam: tuple[float, ...] = (12.5, 25.0, 50.0, 100.0, 200.0, 400.0)
    beta: tuple[float, ...] = (25.0, 50.0, 100.0, 200.0, 400.0, 800.0)
    heat_seeds: int = 3
    xi: tuple[float, ...] = (0.05, 0.5, 1.0, 2.0, 5.0)
    heat_scenario: str = "main/rig"
    stability_points: int = 12
    #: Per law (``smc``, ``nismc``, ...), the gain parameters laid over its runs (tuned).
    tuned: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    #: The first disturbance seed: the runs use ``first_seed .. first_seed + seeds - 1``.
    first_seed: int = 1
    #: Run the heatmaps (False: the verdicts only).
    heatmaps: bool = True
    #: Per tuned law, its preset's tuning record (:func:`arm2dof_control.apps.tune.tuning_record`).
    tuning: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = ()

    def seed_list(self) -> list[int]:
        """The disturbance seeds of every law and scenario."""
        return list(range(self.first_seed, self.first_seed + self.seeds))

    def in_sample(self) -> dict[str, list[int]]:
        """Per tuned law whose preset names its tuning seeds, the seeds of this study it was
        tuned on (empty: held out)."""
        mine = set(self.seed_list())
        out: dict[str, list[int]] = {}
        for law, rec in self.tuning:
            seeds = dict(rec).get("seeds")
            if seeds is not None:
                out[law] = sorted(mine & {int(x) for x in seeds.split(",") if x.strip()})
        return out

    def tuned_gains(self, preset: str) -> dict[str, Any]:
        """The tuned gain parameters for a law preset's runs (empty: the paper's gains)."""
        from arm2dof_sim.offline.scenarios import parse_preset

        law, _ = parse_preset(preset)
        gains = dict(self.tuned).get(law, ())
        return {k: list(v) if isinstance(v, tuple) else v for k, v in gains}

    @classmethod
    def small(cls) -> StudyConfig:
        """The CI-sized study: every set, 3 seeds, 2 s runs, 2 x 2 heatmaps."""
        return cls(
            seeds=3,
            duration=2.0,
            omega0=(100.0, 300.0),
            lam=(25.0, 50.0),
            beta=(50.0, 800.0),
            heat_seeds=2,
            xi=(0.05, 2.0),
            stability_points=3,
        )


# --- plan ----------------------------------------------------------------------------------------


def _runs(
    scenario: str,
    sections: dict[str, dict[str, Any]],
    law: str,
    seeds: Sequence[int],
    overrides: Mapping[str, Any],
    swept: Mapping[str, Any],
    cfg: StudyConfig,
    start: int,
    point: int,
) -> list[RunSpec]:
    return [
        RunSpec(
            start + k,
            point,
            scenario,
            sections,
            law,
            seed,
            {
                "duration": cfg.duration,
                **cfg.tuned_gains(law),
                **overrides,
                "disturbance.seed": seed,
            },
            dict(swept),
            cfg.transient,
        )
        for k, seed in enumerate(seeds)
    ]


def plan(cfg: StudyConfig) -> list[RunSpec]:
    """Every run of the study: the sets' scenarios x laws x seeds, then the heatmaps."""
    from arm2dof_control.apps.sweep import load_scenario_file, scenario_path, scenario_sets

    sets = scenario_sets()
    missing = [s for s in cfg.sets if s not in sets]
    if missing:
        raise SweepError(f"no scenario set {', '.join(missing)} (have {', '.join(sets)})")
    runs: list[RunSpec] = []
    seeds = cfg.seed_list()
    point = 0
    for set_name in cfg.sets:
        for name, path in sets[set_name].items():
            sections = load_scenario_file(path)
            for law in LAWS:
                runs += _runs(
                    f"{set_name}/{name}", sections, law, seeds, {}, {}, cfg, len(runs), point
                )
            point += 1
    if not cfg.heatmaps:
        return runs
    heat = cfg.heat_scenario
    sections = load_scenario_file(scenario_path(heat))
    hseeds = list(range(cfg.first_seed, cfg.first_seed + cfg.heat_seeds))
    for w0 in cfg.omega0:
        for lam in cfg.lam:
            sw = {"sensors.filter_omega0": w0, "smc.lambda": lam}  # type: dict[str, Any]
            runs += _runs(heat, sections, "smc", hseeds, sw, sw, cfg, len(runs), point)
            point += 1
        for beta in cfg.beta:
            sw = {"sensors.filter_omega0": w0, "nismc.beta": beta}
            runs += _runs(heat, sections, "nismc_a", hseeds, sw, sw, cfg, len(runs), point)
            point += 1
    for xi in cfg.xi:
        for sign in ("paper", "flipped"):
            sw = {"hnismc.xi1": xi, "hnismc.xi2": xi, "hnismc.sign": sign}
            runs += _runs(heat, sections, "hnismc_b", seeds, sw, sw, cfg, len(runs), point)
            point += 1
    return runs


# --- summary -------------------------------------------------------------------------------------


def summarise(rows: Sequence[Mapping[str, Any]], cfg: StudyConfig) -> dict[str, Any]:
    """Every number of the report: per scenario the verdicts and per-law statistics, and
    the heatmaps' cells."""
    verdict_rows = [r for r in rows if not _swept(r)]
    scenarios: dict[str, Any] = {}
    for key in dict.fromkeys(r["scenario"] for r in verdict_rows):
        rs = [r for r in verdict_rows if r["scenario"] == key]
        scenarios[key] = {
            "set": key.split("/")[0],
            "stats": cell_stats(rs),
            "verdicts": {reading: judge(rs, reading) for reading in READING_LAWS},
            "values": {law: law_values(rs, law) for law in LAWS},
        }
    from arm2dof_control.apps.tune import commit

    heat = [r for r in rows if _swept(r)]
    return {
        "config": {
            "commit": commit(),
            "sets": list(cfg.sets),
            "seeds": cfg.seeds,
            "seed_list": cfg.seed_list(),
            "duration_s": cfg.duration,
            "transient_s": cfg.transient,
            "metric": METRIC,
            "much": MUCH,
            "tuned": {law: dict(gains) for law, gains in cfg.tuned},
            "tuning": {law: dict(rec) for law, rec in cfg.tuning},
            "in_sample": cfg.in_sample(),
        },
        "claims": CLAIMS,
        "scenarios": scenarios,
        "heatmaps": _heatmaps(heat, verdict_rows, cfg) if cfg.heatmaps else None,
    }


def _swept(r: Mapping[str, Any]) -> bool:
    return any(k.startswith("param.") and r[k] is not None for k in r)


def _stability(cfg: StudyConfig) -> dict[str, Any]:
    """The spectral radius per tick on a finer (omega0, gain) grid for each heatmap law."""
    import numpy as np

    from arm2dof_control.apps.sweep import load_scenario_file, scenario_path
    from arm2dof_sim.offline import stability
    from arm2dof_sim.offline.scenarios import build

    sections = load_scenario_file(scenario_path(cfg.heat_scenario))
    w0 = np.geomspace(min(cfg.omega0), max(cfg.omega0), cfg.stability_points).tolist()
    out: dict[str, Any] = {}
    for law, gain, values in (("smc", "smc.lambda", cfg.lam), ("nismc_a", "nismc.beta", cfg.beta)):
        gains = np.geomspace(min(values), max(values), cfg.stability_points).tolist()
        m = stability.stability_map(build(law, sections), gain, gains, w0)
        out[law] = {"omega0": w0, "values": gains, "rho": m.rho.tolist()}
    return out


def _heatmaps(
    heat: Sequence[Mapping[str, Any]], base: Sequence[Mapping[str, Any]], cfg: StudyConfig
) -> dict[str, Any]:
    from arm2dof_control.analysis.stats import compare, mean_ci

    def cells(law: str, gain: str, gains: Sequence[float]) -> list[list[float]]:
        grid = []
        for w0 in cfg.omega0:
            line = []
            for g in gains:
                vals = [
                    float(r[METRIC])
                    for r in heat
                    if r["law"] == law
                    and r.get("param.sensors.filter_omega0") == w0
                    and r.get(f"param.{gain}") == g
                ]
                line.append(mean_ci(vals).mean if vals else math.nan)
            grid.append(line)
        return grid

    nismc_b = law_values([r for r in base if r["scenario"] == cfg.heat_scenario], "nismc_b")
    xi_cells: list[list[dict[str, Any]]] = []
    for xi in cfg.xi:
        line = []
        for sign in ("paper", "flipped"):
            vals = [
                float(r[METRIC])
                for r in sorted(heat, key=lambda r: r["seed"])
                if r["law"] == "hnismc_b"
                and r.get("param.hnismc.xi1") == xi
                and r.get("param.hnismc.sign") == sign
            ]
            if vals and len(vals) == len(nismc_b):
                c = compare(vals, nismc_b)
                d = c.difference
                line.append({"mean": d.mean, "low": d.low, "high": d.high, "verdict": c.verdict})
            else:
                line.append({"mean": math.nan, "low": math.nan, "high": math.nan, "verdict": ""})
        xi_cells.append(line)
    return {
        "scenario": cfg.heat_scenario,
        "seeds": cfg.heat_seeds,
        "stability": _stability(cfg),
        "omega0": list(cfg.omega0),
        "smc": {
            "gain": "smc.lambda",
            "values": list(cfg.lam),
            "rmse": cells("smc", "smc.lambda", cfg.lam),
        },
        "nismc_a": {
            "gain": "nismc.beta",
            "values": list(cfg.beta),
            "rmse": cells("nismc_a", "nismc.beta", cfg.beta),
        },
        "hnismc_xi": {"xi": list(cfg.xi), "signs": ["paper", "flipped"], "diff": xi_cells},
    }


# --- report inputs -------------------------------------------------------------------------------


def descriptions(summary: Mapping[str, Any]) -> dict[str, str]:
    """Each scenario's one-line description (its file's first comment), by key."""
    from arm2dof_control.apps.sweep import describe, scenario_path

    out: dict[str, str] = {}
    for key in summary["scenarios"]:
        try:
            out[key] = describe(scenario_path(key))
        except SweepError:
            out[key] = ""
    return out


# --- tuned presets ---------------------------------------------------------------------------


def load_tuning(folder: Path) -> tuple[tuple[str, tuple[tuple[str, str], ...]], ...]:
    """Per ``<law>.yaml`` preset in ``folder`` with a tuning header line, its record
    (seed, trials, set, seeds, ..., :func:`arm2dof_control.apps.tune.tuning_record`)."""
    from arm2dof_control.apps.tune import tuning_record
    from arm2dof_control.core.laws import law_names

    out: list[tuple[str, tuple[tuple[str, str], ...]]] = []
    for law in law_names():
        path = folder / f"{law}.yaml"
        rec = tuning_record(path.read_text()) if path.is_file() else None
        if rec is not None:
            out.append((law, tuple(rec.items())))
    return tuple(out)


def parse_seeds(text: str) -> tuple[int, int]:
    """``--seeds``: ``N`` (seeds 1..N) or ``A-B`` (seeds A..B) as (first seed, count), at
    least two (an interval needs two)."""
    from arm2dof_control.apps.sweep import seed_range

    return seed_range(text, least=2)


def load_presets(folder: Path) -> tuple[tuple[str, tuple[tuple[str, Any], ...]], ...]:
    """The gain parameters of every ``<law>.yaml`` preset in ``folder`` (each checked by the
    controller's parameter validation), for :attr:`StudyConfig.tuned`."""
    import yaml

    from arm2dof_control import ros_interface
    from arm2dof_control.core.controller_params import controller_config
    from arm2dof_control.core.laws import law_names
    from arm2dof_sim.offline.scenarios import law_keys

    if not folder.is_dir():
        raise SweepError(f"--presets {folder}: no such folder")
    out: list[tuple[str, tuple[tuple[str, Any], ...]]] = []
    for law in law_names():
        path = folder / f"{law}.yaml"
        if not path.is_file():
            continue
        doc = yaml.safe_load(path.read_text()) or {}
        body = doc.get(ros_interface.CONTROLLER_NODE) if isinstance(doc, dict) else None
        vals = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(vals, dict):
            raise SweepError(f"{path}: no {ros_interface.CONTROLLER_NODE}.ros__parameters")
        if vals.get("controller") != law:
            raise SweepError(f"{path}: controller is {vals.get('controller')!r}, not {law!r}")
        controller_config(vals)  # a value the node would reject fails here, named
        gains = tuple(
            (k, tuple(v) if isinstance(v, list) else v)
            for k, v in vals.items()
            if k != "controller" and k.startswith(law_keys())
        )
        out.append((law, gains))
    if not out:
        raise SweepError(f"--presets {folder}: no preset <law>.yaml of {', '.join(law_names())}")
    return tuple(out)


# --- command line --------------------------------------------------------------------------------


@dataclass
class Outcome:
    """What :func:`run_study` did."""

    summary: dict[str, Any]
    runs: int
    skipped: int
    seconds: float
    files: list[Path] = field(default_factory=list)


def run_study(
    cfg: StudyConfig,
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    formats: Sequence[str] = ("png",),
) -> Outcome:
    """Plan, run (resumable, into ``out/runs.parquet``), summarise and write the report."""
    from arm2dof_control.analysis.study_report import write_report
    from arm2dof_control.apps import sweep

    t0 = time.monotonic()
    runs = plan(cfg)
    data = out / "runs.parquet"
    n, skipped = sweep.run_all(
        runs, data, workers=workers, scheduler=scheduler, progress=progress, desc="study"
    )
    wanted = {r.run_id for r in runs}
    rows = [r for r in sweep.load(data).to_pylist() if r["run_id"] in wanted]
    summary = summarise(rows, cfg)
    files = write_report(summary, out, formats, descriptions(summary))
    return Outcome(summary, n, skipped, time.monotonic() - t0, files)


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Run the scenario sets (config/scenarios) x SMC, NISMC, HNISMC (both gain "
        "readings) x seeds and write an HTML report with a verdict per claim of the paper.",
    )
    p.add_argument("--out", default="study", metavar="DIR", help="report folder (default study/)")
    p.add_argument("--sets", default=",".join(StudyConfig().sets), help="comma-separated sets")
    p.add_argument(
        "--seeds",
        default=None,
        metavar="N|A-B",
        help="disturbance seeds per cell: N (1..N, default 8) or A-B (held-out seeds for "
        "tuned presets)",
    )
    p.add_argument("--duration", type=float, default=None, help="s per run (default 10)")
    p.add_argument("--transient", type=float, default=None, help="s (default 1)")
    p.add_argument("--small", action="store_true", help="the CI-sized form")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="a Dask scheduler")
    p.add_argument(
        "--presets",
        metavar="DIR",
        help="tuned presets (DIR/<law>.yaml, from arm2dof tune) instead of the paper's gains",
    )
    p.add_argument(
        "--no-heatmaps", action="store_true", help="the verdicts only (no swept heatmaps)"
    )
    p.add_argument("--svg", action="store_true", help="figures as SVG too")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def study_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof study``: 0 done, 1 error (one line), 2 bad command line."""
    from dataclasses import replace

    from arm2dof_control.analysis.study_report import shown_readings, verdict_text
    from arm2dof_control.apps.sweep import missing_extra

    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    why = missing_extra()
    if why:
        print(f"{PROG}: {why}", file=sys.stderr)
        return 2
    cfg = StudyConfig.small() if args.small else StudyConfig()
    cfg = replace(cfg, sets=tuple(s.strip() for s in args.sets.split(",") if s.strip()))
    for name in ("duration", "transient"):
        if getattr(args, name) is not None:
            cfg = replace(cfg, **{name: getattr(args, name)})
    if args.no_heatmaps:
        cfg = replace(cfg, heatmaps=False)
    try:
        if args.seeds is not None:
            first, count = parse_seeds(args.seeds)
            cfg = replace(cfg, first_seed=first, seeds=count)
        if args.presets:
            folder = Path(args.presets)
            cfg = replace(cfg, tuned=load_presets(folder), tuning=load_tuning(folder))
    except (OSError, ValueError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    for law, seeds in cfg.in_sample().items():
        if seeds:
            print(
                f"{PROG}: warning: {law} was tuned on seed(s) {', '.join(map(str, seeds))} of "
                "this study: its numbers are in-sample (give held-out seeds, --seeds A-B)",
                file=sys.stderr,
            )
    try:
        res = run_study(
            cfg,
            Path(args.out),
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
            formats=("png", "svg") if args.svg else ("png",),
        )
    except (OSError, ValueError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    readings = shown_readings(res.summary)
    for key, sc in res.summary["scenarios"].items():
        for reading, label in readings.items():
            t = verdict_text(sc["verdicts"][reading])
            print(f"{key} ({label}): {t['rmse']}")
            for c in CLAIMS:
                print(f"  {c} {t[c]}")
    print(
        f"{res.runs} runs in {res.seconds:.0f} s ({res.skipped} already done); report: "
        f"{Path(args.out) / 'index.html'}"
    )
    return 0
