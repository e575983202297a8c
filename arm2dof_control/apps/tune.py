"""``arm2dof tune``: each law's gains tuned by Optuna (seeded TPE) with the same trial budget.

For every law (default: all registered) a study of ``--trials`` trials over the law's search
space (:func:`arm2dof_control.core.tuning.search_space`: the ranges declared once on the
gain fields, log scale where they span decades). A trial runs every scenario of the
scenario set ``config/scenarios/<set>/`` with the seeds ``--seeds`` on the offline engine
(:mod:`arm2dof_sim.offline.engine`); its value is the mean RMSE of the true error over both
joints after the transient, its constraints (torque demand and motor current within their
limits, clipped share under ``--max-saturation``, torque total variation under
``--tv-bound``) go to the sampler (``Trial.set_constraint``) and into the output, met or
not. The first trials of a law are the paper's gains (one per gain reading), so the tuned
preset is never worse on the objective than the paper's, if those are feasible.

Trials run one after another; the runs of a trial run in parallel on the local cores or on
a Dask cluster (``--scheduler tcp://HOST:PORT``). The sampler of trial ``k`` of a law is
seeded from ``(--seed, law, k)``, so the trials are the same locally, on Dask, and after an
interrupted run is resumed. The studies live in an Optuna journal file (``OUT/study.journal``
by default): a second start continues each study up to ``--trials`` (a larger budget adds
trials). Output in ``OUT/``: ``<law>.yaml`` (a controller preset with the tuned gains, the
format of ``config/smc.yaml``) and ``summary.json`` (seed, budget, scenario set, commit,
every trial with its value, gains and constraints). ``arm2dof study --presets OUT`` runs the
study on the tuned presets.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import json
import math
import multiprocessing
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from arm2dof_control.apps.sweep import RunSpec, SweepError
from arm2dof_control.core.tuning import (
    CONSTRAINTS,
    OBJECTIVE,
    Dimension,
    TrialScore,
    TuneError,
    gains_of,
    limit_ratios,
    paper_points,
    score,
    search_space,
)
from arm2dof_control.progress import Progress

PROG = "arm2dof tune"
JOURNAL = "study.journal"
SUMMARY = "summary.json"
#: Trial attributes (Optuna user attributes) written by this command.
ATTR_CONSTRAINTS = "constraints"
ATTR_FAILED = "failed"
ATTR_INTERRUPTED = "interrupted"
#: The preset header line saying what a preset was tuned on (``key=value`` words after it,
#: read back by :func:`tuning_record`): ``arm2dof study --presets`` checks its seeds.
TUNING_TAG = "tuning:"


@dataclass(frozen=True)
class TuneConfig:
    """What to tune and how (every field is in ``summary.json``)."""

    laws: tuple[str, ...] = ("smc", "nismc", "hnismc")
    trials: int = 50
    scenario_set: str = "main"
    seeds: int = 3
    #: The first disturbance seed: the runs use ``first_seed .. first_seed + seeds - 1``.
    first_seed: int = 1
    duration: float = 10.0
    transient: float = 1.0
    tv_bound: float = 5000.0
    max_saturation: float = 0.1
    seed: int = 0

    def check(self) -> None:
        """Raise :class:`TuneError` naming the first bad field."""
        if self.trials < 1:
            raise TuneError(f"--trials must be >= 1, got {self.trials}")
        if self.seeds < 1 or self.first_seed < 0:
            raise TuneError(f"--seeds must give >= 1 seeds >= 0, got {self.seed_list()}")
        if not (self.duration > self.transient >= 0.0 and math.isfinite(self.duration)):
            raise TuneError(
                f"need duration > transient >= 0, got {self.duration} and {self.transient}"
            )
        if not (self.tv_bound > 0.0):
            raise TuneError(f"--tv-bound must be > 0 N m/s, got {self.tv_bound}")
        if not (0.0 <= self.max_saturation <= 1.0):
            raise TuneError(f"--max-saturation must be in [0, 1], got {self.max_saturation}")
        if not self.laws or len(set(self.laws)) != len(self.laws):
            raise TuneError(f"--laws must name distinct laws, got {list(self.laws)}")
        for law in self.laws:
            search_space(law)

    def seed_list(self) -> list[int]:
        """The disturbance seeds of every trial's runs."""
        return list(range(self.first_seed, self.first_seed + self.seeds))


# --- one run -----------------------------------------------------------------------------


def execute(run: RunSpec) -> dict[str, Any]:
    """One run of a trial: every run metric and the limit ratios after the transient."""
    import numpy as np

    from arm2dof_control.core.controller import InputRejected
    from arm2dof_sim.offline import engine
    from arm2dof_sim.offline.scenarios import build

    row: dict[str, Any] = {"index": run.index, "scenario": run.scenario, "seed": run.seed}
    sc = build(run.law, run.sections, run.overrides)
    try:
        result = engine.run(sc)
    except InputRejected as exc:
        row["status"] = f"rejected: {' '.join(str(exc).split())}"
        return row
    row["status"] = "ok"
    row.update(engine.run_metrics(result, run.transient))
    after = result.stamp >= run.transient
    col = {k: i for i, k in enumerate(result.labels)}
    tau_raw = result.state[:, [col["tau_raw1"], col["tau_raw2"]]][after]
    cfg = sc.controller
    drives = cfg.drives
    row.update(
        limit_ratios(
            tau_raw,
            np.asarray(result.motor_current)[after],
            cfg.torque_limits,
            (drives[0].current_limit, drives[1].current_limit),
        )
    )
    return row


def execute_many(runs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """:func:`execute` of each run, in order (one Dask task)."""
    return [execute(r) for r in runs]


Evaluate = Callable[[Sequence[RunSpec]], list[dict[str, Any]]]


@contextmanager
def evaluator(workers: int, scheduler: str | None) -> Iterator[Evaluate]:
    """A function running a trial's runs (rows in run order): in this process
    (``workers`` 1), on a local process pool, or on the Dask scheduler at ``scheduler``."""
    from arm2dof_control.apps.sweep import warm

    if scheduler:
        from dask.distributed import Client

        with Client(scheduler, timeout=30) as client:
            client.run(warm)
            threads = max(1, sum(client.nthreads().values()))

            def on_dask(runs: Sequence[RunSpec]) -> list[dict[str, Any]]:
                chunk = max(1, math.ceil(len(runs) / threads))
                parts = [list(runs[i : i + chunk]) for i in range(0, len(runs), chunk)]
                futures = client.map(execute_many, parts, pure=False)
                return [row for part in client.gather(futures) for row in part]

            yield on_dask
        return
    warm()
    if workers <= 1:
        yield lambda runs: [execute(r) for r in runs]
        return
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=warm) as ex:
        yield lambda runs: list(ex.map(execute, runs))


# --- the studies -------------------------------------------------------------------------


def plan_runs(cfg: TuneConfig, law: str, gains: Mapping[str, Any]) -> list[RunSpec]:
    """The runs of one trial: the set's scenarios x seeds, with ``gains`` laid over."""
    from arm2dof_control.apps.sweep import load_scenario_file, scenario_sets

    sets = scenario_sets()
    if cfg.scenario_set not in sets or not sets[cfg.scenario_set]:
        raise TuneError(f"no scenario set {cfg.scenario_set!r} (have {', '.join(sets)})")
    runs: list[RunSpec] = []
    for name, path in sets[cfg.scenario_set].items():
        sections = load_scenario_file(path)
        for seed in cfg.seed_list():
            overrides = {"duration": cfg.duration, **gains, "disturbance.seed": seed}
            runs.append(
                RunSpec(
                    len(runs),
                    0,
                    f"{cfg.scenario_set}/{name}",
                    sections,
                    law,
                    seed,
                    overrides,
                    dict(gains),
                    cfg.transient,
                )
            )
    return runs


def trial_seed(seed: int, law: str, k: int) -> int:
    """The sampler seed of trial ``k`` of ``law`` (a 32-bit hash of the three)."""
    text = f"{seed}:{law}:{k}".encode()
    return int.from_bytes(hashlib.sha256(text).digest()[:4], "little")


def storage(path: Path) -> Any:
    """The Optuna journal storage in file ``path`` (created if missing)."""
    import optuna
    from optuna.storages.journal import JournalFileBackend

    path.parent.mkdir(parents=True, exist_ok=True)
    return optuna.storages.JournalStorage(JournalFileBackend(str(path)))


def _distributions(space: Sequence[Dimension]) -> dict[str, Any]:
    from optuna.distributions import FloatDistribution

    return {d.name: FloatDistribution(d.low, d.high, log=d.log) for d in space}


def _constraints_of(trial: Any) -> list[float]:
    cons = trial.user_attrs.get(ATTR_CONSTRAINTS)
    return [float(cons[k]) for k in CONSTRAINTS] if cons else [math.inf] * len(CONSTRAINTS)


def counted(trials: Sequence[Any]) -> list[Any]:
    """The trials that count toward the budget: finished, not interrupted."""
    from optuna.trial import TrialState

    return [
        t
        for t in trials
        if t.state in (TrialState.COMPLETE, TrialState.FAIL)
        and not t.user_attrs.get(ATTR_INTERRUPTED)
    ]


def _mark_interrupted(study: Any) -> None:
    """Trials left running by an interrupted start: failed, and not counted."""
    from optuna.trial import TrialState

    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study._storage.set_trial_user_attr(t._trial_id, ATTR_INTERRUPTED, True)
        study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)


def best_of(trials: Sequence[Any]) -> Any | None:
    """The feasible trial with the lowest value (ties: the earlier), else None."""
    ok = [
        t
        for t in counted(trials)
        if t.values is not None and all(c <= 0.0 for c in _constraints_of(t))
    ]
    return min(ok, key=lambda t: (t.values[0], t.number)) if ok else None


def tune_law(
    cfg: TuneConfig,
    law: str,
    store: Any,
    evaluate: Evaluate,
    on_trial: Callable[[str, Any, Any], None] | None = None,
) -> Any:
    """Continue ``law``'s study in ``store`` until ``cfg.trials`` trials count; the study."""
    import optuna
    from optuna.trial import TrialState

    space = search_space(law)
    dists = _distributions(space)
    starts = paper_points(law)
    study = optuna.create_study(study_name=law, storage=store, load_if_exists=True)
    _mark_interrupted(study)
    while True:
        done = counted(study.get_trials(deepcopy=False))
        if len(done) >= cfg.trials:
            return study
        k = len(done)
        sampler = optuna.samplers.TPESampler(seed=trial_seed(cfg.seed, law, k))
        study = optuna.load_study(study_name=law, storage=store, sampler=sampler)
        if k < len(starts):
            study.enqueue_trial(starts[k])  # the paper's gains first
        trial = study.ask(dists)
        gains = gains_of(space, trial.params)
        rows = evaluate(plan_runs(cfg, law, gains))
        s: TrialScore = score(rows, cfg.tv_bound, cfg.max_saturation)
        for name, c in s.constraints.items():
            trial.set_constraint(name, c)
        trial.set_user_attr(ATTR_CONSTRAINTS, s.constraints)
        trial.set_user_attr("peak_demand_ratio", s.peak_demand_ratio)
        trial.set_user_attr("budget_index", k)
        if math.isnan(s.value):
            why = "; ".join(sorted({str(r["status"]) for r in rows if r["status"] != "ok"}))
            trial.set_user_attr(ATTR_FAILED, why or "non-finite objective")
            study.tell(trial, state=TrialState.FAIL)
        else:
            study.tell(trial, s.value)
        if on_trial is not None:
            on_trial(law, study.trials[trial.number], best_of(study.get_trials(deepcopy=False)))


# --- output ------------------------------------------------------------------------------


def commit() -> str:
    """``git describe --always --dirty`` of the source tree, else ``unknown``."""
    root = Path(__file__).resolve().parents[2]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty", "--tags"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def _trial_record(t: Any, space: Sequence[Dimension]) -> dict[str, Any]:
    cons = dict(zip(CONSTRAINTS, _constraints_of(t), strict=True))
    return {
        "number": t.number,
        "state": t.state.name.lower(),
        "value": t.values[0] if t.values else None,
        "gains": gains_of(space, t.params) if len(t.params) == len(space) else {},
        "constraints": cons,
        "feasible": all(c <= 0.0 for c in cons.values()),
        "peak_demand_ratio": t.user_attrs.get("peak_demand_ratio"),
        "failed": t.user_attrs.get(ATTR_FAILED),
    }


def _list(x: Any) -> list[float]:
    return [float(v) for v in x] if isinstance(x, list) else [float(x)]


def preset_values_for(law: str, gains: Mapping[str, Any]) -> dict[str, Any]:
    """The controller preset of ``law`` (its default reading) with ``gains`` laid over,
    checked by the controller's own parameter validation."""
    from arm2dof_control.core.controller_params import (
        controller_config,
        law_preset_values,
        preset_values,
    )
    from arm2dof_control.core.laws import preset_name

    values = {**preset_values(preset_name(law)), **gains}
    return law_preset_values(controller_config(values).core.law)


def tuning_line(cfg: TuneConfig, commit_id: str, best: Mapping[str, Any]) -> str:
    """The preset header line (:data:`TUNING_TAG`) naming seed, budget, scenario set,
    seeds, run length, commit and the best trial."""
    words = {
        "seed": cfg.seed,
        "trials": cfg.trials,
        "set": cfg.scenario_set,
        "seeds": ",".join(str(s) for s in cfg.seed_list()),
        "duration": f"{cfg.duration:g}",
        "transient": f"{cfg.transient:g}",
        "commit": commit_id,
        "best_trial": best["number"],
        "best_mrad": f"{best['value'] * 1e3:.4g}",
    }
    return " ".join([TUNING_TAG, *(f"{k}={v}" for k, v in words.items())])


def tuning_record(text: str) -> dict[str, str] | None:
    """The ``key=value`` words of a preset's :data:`TUNING_TAG` header line, else None."""
    for line in text.splitlines():
        body = line.lstrip("#").strip()
        if line.startswith("#") and body.startswith(TUNING_TAG):
            words = body[len(TUNING_TAG) :].split()
            return dict(w.split("=", 1) for w in words if "=" in w)
    return None


def preset_text(law: str, gains: Mapping[str, Any], note: str, tuning: str = "") -> str:
    """A preset file (the format of ``config/smc.yaml``) with the tuned gains; ``tuning``:
    the :func:`tuning_line` for its header."""
    from arm2dof_control import ros_interface, schema

    header = (
        f"Controller preset {law}, tuned by `arm2dof tune` ({note}).\n"
        + (f"{tuning}\n" if tuning else "")
        + f"Use: controller_node --ros-args --params-file {law}.yaml"
    )
    sections = {ros_interface.CONTROLLER_NODE: preset_values_for(law, gains)}
    return schema.yaml_text(sections, header)


def summary(cfg: TuneConfig, studies: Mapping[str, Any]) -> dict[str, Any]:
    """Every number of the output: the configuration, and per law each trial and the best."""
    from arm2dof_control.apps.sweep import scenario_sets

    laws: dict[str, Any] = {}
    for law, study in studies.items():
        space = search_space(law)
        trials = counted(study.get_trials(deepcopy=False))
        best = best_of(trials)
        laws[law] = {
            "space": [{"name": d.name, "low": d.low, "high": d.high, "log": d.log} for d in space],
            "n_trials": len(trials),
            "n_feasible": sum(1 for t in trials if _trial_record(t, space)["feasible"]),
            "best": None if best is None else _trial_record(best, space),
            "trials": [_trial_record(t, space) for t in trials],
        }
    return {
        "command": PROG,
        "commit": commit(),
        "seed": cfg.seed,
        "trials_per_law": cfg.trials,
        "scenario_set": cfg.scenario_set,
        "scenarios": sorted(scenario_sets().get(cfg.scenario_set, {})),
        "seeds": cfg.seed_list(),
        "duration_s": cfg.duration,
        "transient_s": cfg.transient,
        "objective": f"mean over runs of {OBJECTIVE} (rad)",
        "constraints": {
            **CONSTRAINTS,
            "tv_bound_n_m_per_s": cfg.tv_bound,
            "max_saturation": cfg.max_saturation,
        },
        "sampler": "optuna TPESampler, trial k seeded by sha256(seed:law:k); "
        "constraints by Trial.set_constraint",
        "laws": laws,
    }


def gains_table(doc: Mapping[str, Any]) -> str:
    """Markdown: per law of a tuning summary its trials, best trial, objective and the
    tuned gains (joint 1, joint 2), 4 significant digits (docs/study.md)."""
    lines = [
        "| law | trials (feasible) | best trial | objective (mrad) "
        "| tuned gains (joint 1, joint 2) |",
        "|---|---|---|---|---|",
    ]
    for law, res in doc["laws"].items():
        best = res["best"]
        if best is None:
            lines.append(f"| {law.upper()} | {res['n_trials']} (0) | none feasible | | |")
            continue
        gains = "; ".join(
            f"{name.split('.', 1)[1]} {', '.join(f'{v:.4g}' for v in _list(x))}"
            for name, x in best["gains"].items()
        )
        lines.append(
            f"| {law.upper()} | {res['n_trials']} ({res['n_feasible']}) | {best['number']} | "
            f"{best['value'] * 1e3:.4g} | {gains} |"
        )
    head = (
        f"Set {doc['scenario_set']}, seed {doc['seed']}, {doc['trials_per_law']} trials per law, "
        f"tuning seeds {', '.join(map(str, doc['seeds']))}, {doc['duration_s']:g} s runs, "
        f"commit {doc['commit']}:"
    )
    return head + "\n\n" + "\n".join(lines) + "\n"


def write_outputs(cfg: TuneConfig, studies: Mapping[str, Any], out: Path) -> dict[str, Any]:
    """Write ``summary.json`` and one preset per law with a best trial; the summary."""
    doc = summary(cfg, studies)
    out.mkdir(parents=True, exist_ok=True)
    for law, res in doc["laws"].items():
        path = out / f"{law}.yaml"
        best = res["best"]
        if best is None:
            path.unlink(missing_ok=True)  # no feasible trial: no preset (said in the summary)
            continue
        note = (
            f"seed {cfg.seed}, {cfg.trials} trials, scenario set {cfg.scenario_set}, "
            f"seeds {cfg.seed_list()[0]}-{cfg.seed_list()[-1]}, commit {doc['commit']}; "
            f"best trial {best['number']}: "
            f"{best['value'] * 1e3:.4g} mrad"
        )
        tuning = tuning_line(cfg, doc["commit"], best)
        path.write_text(preset_text(law, best["gains"], note, tuning))
    tmp = out / f".{SUMMARY}.tmp"
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, out / SUMMARY)
    return doc


def run_tune(
    cfg: TuneConfig,
    out: Path,
    *,
    journal: Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Tune every law of ``cfg`` (resuming the journal), write the outputs; the summary."""
    import optuna

    cfg.check()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    store = storage(journal if journal is not None else out / JOURNAL)
    todo = 0
    for law in cfg.laws:
        try:
            have = optuna.load_study(study_name=law, storage=store).get_trials(deepcopy=False)
        except KeyError:
            have = []
        todo += max(0, cfg.trials - len(counted(have)))
    bar = Progress(todo, "tune", "trials", enabled=progress)

    def on_trial(law: str, trial: Any, best: Any) -> None:
        bar.update()
        if not progress:
            return
        k = trial.user_attrs.get("budget_index", trial.number) + 1
        if best is None:
            line = "no feasible trial yet"
        else:
            gains = gains_of(search_space(law), best.params)
            text = ", ".join(
                f"{n} [{', '.join(f'{v:.4g}' for v in _list(x))}]" for n, x in gains.items()
            )
            line = f"trial {best.number}, {best.values[0] * 1e3:.4g} mrad ({text})"
        print(f"{PROG}: {law} {k}/{cfg.trials}: best so far: {line}", file=sys.stderr)

    studies: dict[str, Any] = {}
    n = workers if workers is not None else (os.cpu_count() or 1)
    try:
        with evaluator(n, scheduler) as evaluate:
            for law in cfg.laws:
                studies[law] = tune_law(cfg, law, store, evaluate, on_trial)
    finally:
        bar.close()
    return write_outputs(cfg, studies, out)


# --- command line --------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    d = TuneConfig()
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Tune each law's gains with Optuna (seeded TPE), the same number of "
        "trials per law, on a scenario set x seeds; write a preset per law and summary.json "
        "(every trial with its constraints). Resumable from its journal file.",
        epilog=__doc__.split("\n\n", 1)[1] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="tuned", metavar="DIR", help="output folder (tuned/)")
    p.add_argument("--laws", default=",".join(d.laws), help="comma-separated laws")
    p.add_argument("--trials", type=int, default=d.trials, help=f"per law ({d.trials})")
    p.add_argument("--set", default=d.scenario_set, help=f"scenario set ({d.scenario_set})")
    p.add_argument(
        "--seeds",
        default=str(d.seeds),
        metavar="N|A-B",
        help=f"disturbance seeds per scenario: N (1..N, default {d.seeds}) or A-B",
    )
    p.add_argument("--duration", type=float, default=d.duration, help="s per run (10)")
    p.add_argument("--transient", type=float, default=d.transient, help="s (1)")
    p.add_argument(
        "--tv-bound",
        type=float,
        default=d.tv_bound,
        metavar="NM_PER_S",
        help=f"chattering bound on tv_torque after the transient (N m/s, {d.tv_bound:g})",
    )
    p.add_argument(
        "--max-saturation",
        type=float,
        default=d.max_saturation,
        metavar="SHARE",
        help="bound on the share of samples clipped at the torque limit after the transient "
        f"({d.max_saturation:g})",
    )
    p.add_argument("--seed", type=int, default=d.seed, help=f"sampler seed ({d.seed})")
    p.add_argument("--journal", metavar="FILE", help="Optuna journal (OUT/study.journal)")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run on a Dask scheduler")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def missing_extra() -> str | None:
    """None if the study extra (with optuna) imports, else one line naming the fix."""
    from arm2dof_control.apps.sweep import missing_extra as sweep_missing

    why = sweep_missing()
    if why:
        return why
    try:
        __import__("optuna")
    except ImportError:
        return (
            "the 'study' extra is not installed (no module 'optuna'): "
            "pip install -c constraints.txt '.[study]'"
        )
    return None


def tune_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof tune``: 0 done, 1 error (one line), 2 bad command line."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    why = missing_extra()
    if why:
        print(f"{PROG}: {why}", file=sys.stderr)
        return 2
    from arm2dof_control.apps.sweep import seed_range

    try:
        seeds = seed_range(args.seeds)
    except SweepError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    cfg = replace(
        TuneConfig(),
        laws=tuple(s.strip() for s in args.laws.split(",") if s.strip()),
        trials=args.trials,
        scenario_set=args.set,
        seeds=seeds[1],
        first_seed=seeds[0],
        duration=args.duration,
        transient=args.transient,
        tv_bound=args.tv_bound,
        max_saturation=args.max_saturation,
        seed=args.seed,
    )
    try:
        cfg.check()
    except TuneError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print(f"{PROG}: error: --workers must be >= 1", file=sys.stderr)
        return 2
    if args.scheduler and not args.scheduler.startswith("tcp://"):
        print(f"{PROG}: error: --scheduler must be tcp://HOST:PORT", file=sys.stderr)
        return 2
    out = Path(args.out)
    t0 = time.monotonic()
    try:
        doc = run_tune(
            cfg,
            out,
            journal=Path(args.journal) if args.journal else None,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
        )
    except (OSError, ValueError, SweepError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    names = list(CONSTRAINTS)
    print(
        f"constraints (<= 0 met): {', '.join(names)}; tv bound {cfg.tv_bound:g} N m/s, "
        f"clipped share bound {cfg.max_saturation:g}"
    )
    for law, res in doc["laws"].items():
        best = res["best"]
        if best is None:
            print(f"{law}: {res['n_trials']} trials, none feasible: no preset written")
            continue
        cons = ", ".join(f"{k} {best['constraints'][k]:+.3g}" for k in names)
        print(
            f"{law}: {res['n_trials']} trials ({res['n_feasible']} feasible), best trial "
            f"{best['number']}: {best['value'] * 1e3:.4g} mrad; constraints {cons}; "
            f"{out / (law + '.yaml')}"
        )
    print(f"{time.monotonic() - t0:.1f} s; summary: {out / SUMMARY} (commit {doc['commit']})")
    return 0


__all__ = [
    "TuneConfig",
    "execute",
    "gains_table",
    "plan_runs",
    "preset_text",
    "run_tune",
    "summary",
    "tune_main",
    "tuning_line",
    "tuning_record",
]
