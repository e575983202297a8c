"""Sweeps: scaling from 1 to 2 local workers, and the per-run overhead of a Dask cluster.

1. A sweep of N default-scenario 10 s runs (SMC, seeds 1..N; N = 1000, ``--quick``: 40 runs of
   2 s) through :func:`arm2dof_control.apps.sweep.run_all` with a pool of 1 and of 2 local
   worker processes (Parquet rows written as usual): runs per second with 2 workers against 1,
   goal >= 1.8x. The machine has 2 cores shared with other work: the figure is noisy.
2. The same runs (a tenth of them) on a ``dask.distributed.LocalCluster`` (one worker
   process, one thread, bound to 127.0.0.1) against the same runs in-process: the extra
   wall time per run over the time of a run, goal <= 10%. The cluster is started and the
   worker's engine compiled before the clock starts.
3. The machine's own ceiling: the same runs split over 2 independent processes (no pool, no
   parent work; each warmed, started together) against 1: what any 2-worker code can reach
   here (2 vCPUs of a shared host may be SMT siblings). The sweep's ratio is read against it.
4. ``arm2dof tune`` (:func:`arm2dof_control.apps.tune.run_tune`) of one law with 1 and with 2
   local worker processes: trials per second with 2 workers against 1, goal >= 1.8x (the
   runs of a trial go to the workers; trials follow one another, so the sampler's own time
   does not scale). ``--tune-trials`` trials of SMC, 4 seeds per trial.
"""

from __future__ import annotations

import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import common

from arm2dof_control.apps import sweep

BENCH = "sweep"


def _runs(n: int, duration: float) -> list[sweep.RunSpec]:
    spec = {"laws": ["smc"], "seeds": list(range(1, n + 1)), "set": {"duration": duration}}
    return sweep.plan(spec)


def _timed(runs: list[sweep.RunSpec], out: Path, workers: int) -> float:
    t0 = time.perf_counter()
    n, _ = sweep.run_all(runs, out, workers=workers, progress=False, pool=True)
    assert n == len(runs)
    return time.perf_counter() - t0


def dask_overhead(runs: list[sweep.RunSpec]) -> tuple[float, float]:
    """(wall s in-process, wall s on a one-worker LocalCluster, the sweep's own chunked
    submission) for ``runs``."""
    from dask.distributed import Client, LocalCluster

    sweep.warm()
    t0 = time.perf_counter()
    for r in runs:
        sweep.execute(r)
    local = time.perf_counter() - t0
    with (
        LocalCluster(
            n_workers=1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as client,
    ):
        client.run(sweep.warm)
        list(sweep.dask_rows(runs[:1], client))  # the worker's first task: imports
        t0 = time.perf_counter()
        rows = list(sweep.dask_rows(runs, client))
        remote = time.perf_counter() - t0
    assert len(rows) == len(runs)
    return local, remote


def _ceiling_worker(runs: list[sweep.RunSpec], ready: Any, start: Any, out: Any) -> None:
    sweep.warm()
    sweep.execute(runs[0])
    ready.put(True)
    start.wait(timeout=600)
    t0 = time.perf_counter()
    for r in runs:
        sweep.execute(r)
    out.put(time.perf_counter() - t0)


def machine_ceiling(runs: list[sweep.RunSpec]) -> tuple[float, float]:
    """(wall s of ``runs`` in 1 process, wall s of the same runs split over 2 processes)."""
    ctx = mp.get_context("spawn")
    walls = []
    for parts in ([runs], [runs[0::2], runs[1::2]]):
        ready, start, out = ctx.Queue(), ctx.Event(), ctx.Queue()
        procs = [ctx.Process(target=_ceiling_worker, args=(p, ready, start, out)) for p in parts]
        for p in procs:
            p.start()
        for _ in procs:  # each worker has imported and run once before the common start
            ready.get(timeout=600)
        start.set()
        walls.append(max(out.get(timeout=3600) for _ in procs))
        for p in procs:
            p.join(timeout=60)
    return walls[0], walls[1]


def tune_scaling(trials: int, duration: float) -> tuple[float, float]:
    """(wall s with 1 worker, wall s with 2) of a tune of SMC, ``trials`` trials of 4 runs."""
    from arm2dof_control.apps import tune

    cfg = tune.TuneConfig(
        laws=("smc",), trials=trials, seeds=4, duration=duration, transient=min(1.0, duration / 2)
    )
    walls = []
    for workers in (1, 2):
        with tempfile.TemporaryDirectory(prefix="arm2dof-bench-tune-") as tmp:
            t0 = time.perf_counter()
            tune.run_tune(cfg, Path(tmp), workers=workers, progress=False)
            walls.append(time.perf_counter() - t0)
    return walls[0], walls[1]


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; write bench/results/sweep.json."""
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=None, help="runs of the scaling sweep")
    ap.add_argument("--tune-trials", type=int, default=None, help="trials of the tune figure")
    args = ap.parse_args(argv)
    n = args.runs or (40 if args.quick else 1000)
    duration = 2.0 if args.quick else 10.0
    runs = _runs(n, duration)
    sweep.warm()
    with tempfile.TemporaryDirectory(prefix="arm2dof-bench-sweep-") as tmp:
        t1 = _timed(runs, Path(tmp) / "one", 1)
        t2 = _timed(runs, Path(tmp) / "two", 2)
    nc = max(8, n // 5)
    c1, c2 = machine_ceiling(runs[:nc])
    dn = max(4, n // 10)
    local, remote = dask_overhead(runs[:dn])
    per_run = local / dn
    overhead = (remote - local) / dn
    nt = args.tune_trials or (4 if args.quick else 20)
    tune1, tune2 = tune_scaling(nt, duration)
    figures = [
        common.Figure(
            f"sweep throughput, 2 local workers ({n} runs of {duration:g} s)",
            n / t2,
            "runs/s",
            n / t1,
            common.goal("ratio >= 1.8"),
            note="baseline: the same sweep with 1 worker; 2 shared cores, other work running",
        ),
        common.Figure(
            f"machine ceiling: the same runs in 2 independent processes ({nc} runs)",
            nc / c2,
            "runs/s",
            nc / c1,
            note="no pool, no parent: what 2 worker processes can reach on this machine",
        ),
        common.Figure(
            f"Dask LocalCluster overhead per run ({dn} runs)",
            overhead,
            "s",
            per_run,
            common.goal("ratio <= 0.1"),
            note="baseline: one run in-process; ratio = overhead / run time",
        ),
        common.Figure(
            f"tune throughput, 2 local workers ({nt} trials of 4 runs of {duration:g} s)",
            nt / tune2,
            "trials/s",
            nt / tune1,
            common.goal("ratio >= 1.8"),
            note="baseline: the same tune with 1 worker; 2 shared cores, other work running",
        ),
        common.Figure("sweep wall time, 1 worker", t1, "s", None),
        common.Figure("sweep wall time, 2 workers", t2, "s", None),
    ]
    extra = {
        "runs": n,
        "duration_s": duration,
        "wall_1_worker_s": t1,
        "wall_2_workers_s": t2,
        "ceiling_1_process_s": c1,
        "ceiling_2_processes_s": c2,
        "dask_runs": dn,
        "dask_local_s": local,
        "dask_cluster_s": remote,
        "tune_trials": nt,
        "tune_wall_1_worker_s": tune1,
        "tune_wall_2_workers_s": tune2,
    }
    common.write_results(BENCH, figures, args.out, quick=args.quick, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
