"""``arm2dof sweep SPEC.yaml``: offline runs over scenario and law parameters, to Parquet.

A spec (YAML; docs/scenario.md, "Sweeps") names a base scenario file, law presets, seeds and
the parameters to vary, by the nodes' flat parameter names::

    scenario: main/rig            # config/scenarios/<set>/<name>.yaml, or a path (optional)
    laws: [smc, nismc_b, hnismc_b]
    seeds: 8                      # seeds 1..8 of disturbance.seed, or a list
    transient: 1.0                # s, start of the 'after' window of every metric
    set: {duration: 10.0}         # fixed for every run (optional)
    grid:                         # every combination (optional) ...
      sensors.filter_omega0: [100.0, 300.0, 1000.0]
      smc.lambda: [20.0, 50.0]    # a number sets both joints of a per-joint parameter
    random:                       # ... or random points (optional, not with grid)
      samples: 20
      seed: 0
      params:
        sensors.filter_omega0: {low: 30.0, high: 1000.0, log: true}
        hnismc.sign: {choices: [paper, flipped]}

Runs = points x laws x seeds, each an offline engine run (:mod:`arm2dof_sim.offline.engine`, the
compiled tick). Every run is one Parquet row: its id (a hash of its configuration), law,
seed, the swept values (``param.<name>``), the full parameter sets of both nodes
(``config``, JSON) and every metric (:func:`arm2dof_sim.offline.engine.run_metrics`). The output
is a Parquet dataset (a directory of ``part-*.parquet`` files, each written atomically); a
second start skips the rows already there (resumable). Rows are the same bit for bit on
all local cores (default) and on a Dask cluster (``--scheduler tcp://HOST:PORT``).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arm2dof_control.errors import Arm2dofError
from arm2dof_control.progress import Progress

PROG = "arm2dof sweep"
#: Columns before the metrics, in order.
BASE_COLUMNS: tuple[str, ...] = (
    "run_id",
    "index",
    "point",
    "scenario",
    "law",
    "seed",
    "status",
    "config",
)


class SweepError(Arm2dofError, ValueError):
    """A spec or an option is invalid (the message names what)."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: everything a worker needs (picklable, plain data)."""

    index: int
    point: int
    scenario: str
    sections: dict[str, dict[str, Any]]
    law: str
    seed: int
    overrides: dict[str, Any]
    swept: dict[str, Any]
    transient: float

    @property
    def run_id(self) -> str:
        """SHA-256 (16 hex digits) of what determines the run's row."""
        key = {
            "scenario": self.scenario,
            "sections": self.sections,
            "law": self.law,
            "seed": self.seed,
            "overrides": self.overrides,
            "transient": self.transient,
        }
        text = json.dumps(key, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- scenario files ------------------------------------------------------------------------------


def scenarios_dir() -> Path:
    """``config/scenarios`` of the installed (or source) package: the first share directory
    (``arm2dof_control.paths`` order) that has one."""
    from arm2dof_control.paths import share_candidates, share_dir

    for cand in share_candidates():
        if (cand / "config" / "scenarios").is_dir():
            return cand / "config" / "scenarios"
    return share_dir() / "config" / "scenarios"


def scenario_path(name: str) -> Path:
    """A scenario file: a path, or ``<set>/<name>`` under :func:`scenarios_dir`."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p
    cand = scenarios_dir() / f"{name}.yaml"
    if cand.is_file():
        return cand
    raise SweepError(f"no scenario file {name!r} (a path, or <set>/<name> in {scenarios_dir()})")


def scenario_sets() -> dict[str, dict[str, Path]]:
    """Every scenario set (directory) and its files, sorted."""
    out: dict[str, dict[str, Path]] = {}
    root = scenarios_dir()
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        out[d.name] = {f.stem: f for f in sorted(d.glob("*.yaml"))}
    return out


def describe(path: Path) -> str:
    """The first comment line of a scenario file (its one-line description)."""
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""


def load_scenario_file(path: Path) -> dict[str, dict[str, Any]]:
    """A scenario file's sections ``{node: {name: value}}`` (a ROS parameter file)."""
    import yaml

    from arm2dof_sim.offline.scenarios import check_scenario_sections

    doc = yaml.safe_load(path.read_text()) or {}
    if not isinstance(doc, dict):
        raise SweepError(f"{path}: expected node sections, got {type(doc).__name__}")
    out: dict[str, dict[str, Any]] = {}
    for node, body in doc.items():
        params = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise SweepError(f"{path}: section {node!r} has no ros__parameters mapping")
        out[str(node)] = dict(params)
    check_scenario_sections(out, str(path))
    return out


# --- specs -> runs -------------------------------------------------------------------------------


def _seeds(x: Any) -> list[int]:
    if isinstance(x, int) and not isinstance(x, bool):
        if x < 1:
            raise SweepError(f"seeds: need at least 1, got {x}")
        return list(range(1, x + 1))
    if isinstance(x, list) and x and all(isinstance(s, int) and s >= 0 for s in x):
        return list(x)
    raise SweepError(f"seeds: a count or a list of seeds >= 0, got {x!r}")


def seed_range(text: str, least: int = 1) -> tuple[int, int]:
    """A ``--seeds`` option: ``N`` (seeds 1..N) or ``A-B`` (seeds A..B) as (first seed,
    count), at least ``least`` seeds, none negative."""
    first, sep, last = text.strip().partition("-")
    try:
        a, b = (int(first), int(last)) if sep else (1, int(first))
    except ValueError:
        raise SweepError(f"--seeds must be N or A-B (integers), got {text!r}") from None
    if a < 0 or b - a + 1 < least:
        raise SweepError(f"--seeds must give >= {least} seeds, none < 0, got {text!r}")
    return a, b - a + 1


def _random_points(rnd: Mapping[str, Any]) -> list[dict[str, Any]]:
    import numpy as np

    n = rnd.get("samples")
    params = rnd.get("params")
    if not isinstance(n, int) or n < 1 or not isinstance(params, dict) or not params:
        raise SweepError("random: needs 'samples' (>= 1) and 'params' {name: {low, high}}")
    rng = np.random.default_rng(int(rnd.get("seed", 0)))
    points: list[dict[str, Any]] = [{} for _ in range(n)]
    for name, dist in params.items():
        if not isinstance(dist, dict):
            raise SweepError(f"random.params.{name}: expected {{low, high}} or {{choices}}")
        if "choices" in dist:
            ch = list(dist["choices"])
            picks = rng.integers(0, len(ch), n)
            for p, k in zip(points, picks.tolist(), strict=True):
                p[name] = ch[k]
            continue
        lo, hi = float(dist["low"]), float(dist["high"])
        if not hi >= lo:
            raise SweepError(f"random.params.{name}: high must be >= low")
        if dist.get("log"):
            if lo <= 0.0:
                raise SweepError(f"random.params.{name}: log sampling needs low > 0")
            vals = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
        else:
            vals = rng.uniform(lo, hi, n)
        for p, v in zip(points, vals.tolist(), strict=True):
            p[name] = v
    return points


def _grid_points(grid: Mapping[str, Any]) -> list[dict[str, Any]]:
    names = list(grid)
    for k in names:
        if not isinstance(grid[k], list) or not grid[k]:
            raise SweepError(f"grid.{k}: expected a non-empty list of values")
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid.values())]


def plan(spec: Mapping[str, Any]) -> list[RunSpec]:
    """Every run of a spec (module docstring), in a fixed order: points x laws x seeds."""
    from arm2dof_control.analysis.metrics import DEFAULT_TRANSIENT_S
    from arm2dof_sim.offline.scenarios import parse_preset, split

    known = {"scenario", "laws", "seeds", "transient", "set", "grid", "random", "name"}
    extra = sorted(set(spec) - known)
    if extra:
        raise SweepError(f"unknown spec key(s): {', '.join(extra)}")
    scen = spec.get("scenario")
    sections = load_scenario_file(scenario_path(scen)) if scen else {}
    laws = spec.get("laws", ["smc"])
    if not isinstance(laws, list) or not laws:
        raise SweepError("laws: a non-empty list of law presets")
    for law in laws:
        try:
            parse_preset(law)
        except ValueError as exc:
            raise SweepError(f"laws: {exc}") from None
    seeds = _seeds(spec.get("seeds", 8))
    transient = float(spec.get("transient", DEFAULT_TRANSIENT_S))
    fixed = dict(spec.get("set") or {})
    if "grid" in spec and "random" in spec:
        raise SweepError("give either grid or random, not both")
    if "random" in spec:
        points = _random_points(spec["random"])
    else:
        points = _grid_points(spec.get("grid") or {})
    runs: list[RunSpec] = []
    for pi, point in enumerate(points):
        for law in laws:
            for seed in seeds:
                overrides = {**fixed, **point, "disturbance.seed": seed}
                split(overrides)  # unknown names fail here, before anything runs
                runs.append(
                    RunSpec(
                        len(runs),
                        pi,
                        str(scen or ""),
                        sections,
                        law,
                        seed,
                        overrides,
                        dict(point),
                        transient,
                    )
                )
    return runs


def load_spec(path: Path) -> dict[str, Any]:
    """A spec file."""
    import yaml

    doc = yaml.safe_load(Path(path).read_text())
    if not isinstance(doc, dict):
        raise SweepError(f"{path}: a spec is a mapping (see arm2dof sweep --help)")
    return doc


# --- one run -------------------------------------------------------------------------------------


def execute(run: RunSpec) -> dict[str, Any]:
    """Run one spec'd run; its row (a deterministic function of ``run``)."""
    from arm2dof_control.core.controller import InputRejected
    from arm2dof_sim.offline import engine
    from arm2dof_sim.offline.scenarios import build, values_of

    row: dict[str, Any] = {
        "run_id": run.run_id,
        "index": run.index,
        "point": run.point,
        "scenario": run.scenario,
        "law": run.law,
        "seed": run.seed,
    }
    sc = build(run.law, run.sections, run.overrides)
    config = values_of(sc)
    metrics = dict.fromkeys(engine.metric_names(), math.nan)
    try:
        result = engine.run(sc)
    except InputRejected as exc:
        status = f"rejected: {exc}"
    else:
        status = "ok"
        metrics = engine.run_metrics(result, run.transient)
    row["status"] = status
    row["config"] = json.dumps(config, sort_keys=True)
    row.update({f"param.{k}": _plain(v) for k, v in run.swept.items()})
    row.update(metrics)
    return row


def _plain(x: Any) -> Any:
    """A swept value as stored: numbers as float, lists of numbers as lists of float."""
    if isinstance(x, (bool, str)):
        return x
    if isinstance(x, int | float):
        return float(x)
    if isinstance(x, list | tuple):
        return [float(v) for v in x]
    return x


def warm() -> bool:
    """Compile (or load) the engine in this process; True when compiled runs are possible."""
    from arm2dof_sim.offline import engine

    return engine.compiled_tick() is not None


# --- output --------------------------------------------------------------------------------------


def finished_ids(out: Path) -> set[str]:
    """Run ids already in the dataset at ``out``."""
    import pyarrow.parquet as pq

    ids: set[str] = set()
    if out.is_dir():
        for part in sorted(out.glob("part-*.parquet")):
            ids.update(pq.read_table(part, columns=["run_id"]).column("run_id").to_pylist())
    return ids


def write_part(out: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """Write ``rows`` as the next ``part-NNNNN.parquet`` of ``out`` (atomically)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    out.mkdir(parents=True, exist_ok=True)
    n = len(list(out.glob("part-*.parquet")))
    while (out / f"part-{n:05d}.parquet").exists():
        n += 1
    path = out / f"part-{n:05d}.parquet"
    tmp = out / f".part-{n:05d}.{os.getpid()}.tmp"
    keys = list(dict.fromkeys(k for r in rows for k in r))  # every row's columns, in order
    columns = {k: [r.get(k) for r in rows] for k in keys}
    pq.write_table(pa.table(columns), tmp)
    os.replace(tmp, path)
    return path


def load(out: Path) -> Any:
    """The dataset at ``out`` as one pyarrow Table, sorted by run index then id."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = sorted(Path(out).glob("part-*.parquet"))
    if not parts:
        raise SweepError(f"{out}: no results")
    table = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")
    return table.sort_by([("index", "ascending"), ("run_id", "ascending")])


# --- executors -----------------------------------------------------------------------------------


def _local(runs: Sequence[RunSpec], workers: int, pool: bool) -> Iterator[dict[str, Any]]:
    if workers <= 1 and not pool:
        for r in runs:
            yield execute(r)
        return
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=warm) as ex:
        chunk = max(1, min(16, len(runs) // (8 * workers) or 1))
        yield from ex.map(execute, runs, chunksize=chunk)


def execute_many(runs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """:func:`execute` of each run, in order (one Dask task per chunk of runs)."""
    return [execute(r) for r in runs]


def dask_rows(
    runs: Sequence[RunSpec], client: Any, chunk: int | None = None
) -> Iterator[dict[str, Any]]:
    """Rows of ``runs`` computed on the Dask ``client``'s workers, as chunks finish.

    Runs go out in chunks (default: about 4 chunks per worker thread, at most 16 runs), so
    the scheduler's per-task cost is shared by the runs of a chunk.
    """
    from dask.distributed import as_completed

    if chunk is None:
        threads = max(1, sum(client.nthreads().values()))
        chunk = max(1, min(16, len(runs) // (4 * threads) or 1))
    parts = [list(runs[i : i + chunk]) for i in range(0, len(runs), chunk)]
    futures = [
        client.submit(execute_many, part, key=f"arm2dof-{part[0].run_id}-{len(part)}", pure=False)
        for part in parts
    ]
    for fut in as_completed(futures):
        yield from fut.result()
        fut.release()


def _dask(runs: Sequence[RunSpec], scheduler: str) -> Iterator[dict[str, Any]]:
    from dask.distributed import Client

    with Client(scheduler, timeout=30) as client:
        client.run(warm)
        yield from dask_rows(runs, client)


def run_all(
    runs: Sequence[RunSpec],
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    batch: int = 100,
    desc: str = "sweep",
    on_row: Callable[[dict[str, Any]], None] | None = None,
    pool: bool = False,
) -> tuple[int, int]:
    """Run the ``runs`` not yet in ``out``; write them in parts of ``batch`` rows.

    Local process pool of ``workers`` (default: every core; one worker runs in this process
    unless ``pool``) or the Dask scheduler at ``scheduler``. Return ``(run now, skipped as
    finished)``.
    """
    out = Path(out)
    done = finished_ids(out)
    todo = [r for r in runs if r.run_id not in done]
    skipped = len(runs) - len(todo)
    if not todo:
        return 0, skipped
    warm()
    bar = Progress(len(todo), desc, "runs", enabled=progress)
    pending: list[dict[str, Any]] = []
    source: Iterable[dict[str, Any]]
    if scheduler:
        source = _dask(todo, scheduler)
    else:
        source = _local(todo, workers if workers is not None else (os.cpu_count() or 1), pool)
    try:
        for row in source:
            pending.append(row)
            if on_row is not None:
                on_row(row)
            bar.update()
            if len(pending) >= batch:
                write_part(out, pending)
                pending = []
    finally:
        if pending:
            write_part(out, pending)
        bar.close()
    return len(todo), skipped


# --- command line --------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Offline runs over scenario and law parameters (grid or random) x laws "
        "x seeds, one Parquet row per run with its full configuration and every metric. "
        "Resumable: rows already in --out are skipped.",
        epilog=__doc__.split("::", 1)[1].split("Runs =", 1)[0] if __doc__ else None,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", metavar="SPEC.yaml", help="the sweep spec")
    p.add_argument("--out", metavar="DIR", help="Parquet dataset (default: SPEC stem.parquet)")
    p.add_argument(
        "--workers", type=int, default=None, metavar="N", help="local processes (default: cores)"
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on this Dask scheduler instead of local processes",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def missing_extra() -> str | None:
    """None if the study extra imports, else one line naming the fix."""
    for mod in ("yaml", "pyarrow"):
        try:
            __import__(mod)
        except ImportError:
            return (
                f"the 'study' extra is not installed (no module {mod!r}): "
                "pip install -c constraints.txt '.[study]'"
            )
    return None


def sweep_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``arm2dof sweep``: 0 done, 1 error (one line), 2 bad command line or
    the study extra missing."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    why = missing_extra()
    if why:
        print(f"{PROG}: {why}", file=sys.stderr)
        return 2
    spec_path = Path(args.spec)
    out = Path(args.out) if args.out else Path(spec_path.stem + ".parquet")
    if args.workers is not None and args.workers < 1:
        print(f"{PROG}: error: --workers must be >= 1", file=sys.stderr)
        return 2
    if args.scheduler and not args.scheduler.startswith("tcp://"):
        print(f"{PROG}: error: --scheduler must be tcp://HOST:PORT", file=sys.stderr)
        return 2
    try:
        runs = plan(load_spec(spec_path))
        t0 = time.monotonic()
        n, skipped = run_all(
            runs, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet
        )
    except (OSError, ValueError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(
        f"{n} runs in {time.monotonic() - t0:.1f} s, {skipped} already done; "
        f"{len(runs)} rows in {out}"
    )
    return 0


__all__ = [
    "RunSpec",
    "SweepError",
    "execute",
    "load",
    "plan",
    "run_all",
    "sweep_main",
]
