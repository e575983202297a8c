"""Soak: sim_node (real time) + controller_node (800 Hz timer) for 10 minutes; loop rate,
late cycles, stale events, faults and memory growth.

Not a test (``make bench`` runs it; ``--quick``: 20 s; the smoke test runs 8 s). The
default scenario (``config/sim_default.yaml`` with the ``smc`` preset), both nodes with
their defaults (EventsExecutor); ``bench/output_check.py`` checks every number the
controller publishes and keeps both nodes' diagnostics. Warm-up: the first 10% of the run
(at least 5 s). Figures: the loop rate (diagnostics ``ticks``) over the last tenth of the
run against the first tenth after warm-up (drift), late cycles (controller ticks longer
than the period, ``overruns``; sim ticks that skipped a sensor period, ``late_ticks``) as a
share of all, stale-input events and loop-rate and output faults (goal: none), and the RSS
growth of each node from the end of the warm-up to the end (``/proc/<pid>/status`` VmRSS,
sampled every 5 s) against its RSS at the end of the warm-up.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import common

from arm2dof_control import ros_interface
from arm2dof_control.apps.processes import ProcessGroup

BENCH = "soak"
CONFIG = common.REPO / "config"
NOMINAL_HZ = 800.0


def rss_mb(pid: int) -> float:
    """Resident set size of ``pid`` in MB (NaN once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def rate_between(diag: list[dict[str, Any]], key: str, t0: int, t1: int) -> float:
    """Growth rate (1/s) of counter ``key`` between the first and last status in [t0, t1]."""
    got = [s for s in diag if t0 <= s["rx_ns"] <= t1]
    if len(got) < 2:
        return float("nan")
    a, b = got[0], got[-1]
    return (int(b["values"][key]) - int(a["values"][key])) / ((b["rx_ns"] - a["rx_ns"]) * 1e-9)


def main(argv: list[str] | None = None) -> int:
    """Run the soak; write bench/results/soak.json."""
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument("--domain", type=int, default=None, help="ROS domain id to use")
    ap.add_argument("--seconds", type=float, default=None, help="length of the soak")
    args = ap.parse_args(argv)
    domain = common.domain_base(BENCH, args.quick, args.domain)
    seconds = args.seconds or (20.0 if args.quick else 600.0)
    warm_s = max(5.0, 0.1 * seconds)
    scenario = str(CONFIG / "sim_default.yaml")
    with common.temp_dir("bench_soak_") as tmp:
        env = common.ros_env(domain, tmp)
        check_out = tmp / "check.json"
        with ProcessGroup(tmp) as group:
            check = group.add(
                common.Proc(
                    "check",
                    common.python_argv(
                        str(common.BENCH_DIR / "output_check.py"),
                        "--no-commands",
                        "--out",
                        str(check_out),
                        "--max-seconds",
                        str(seconds + 120.0),
                    ),
                    env,
                    tmp / "check.log",
                )
            )
            ctrl = group.add(
                common.Proc(
                    "controller",
                    common.python_argv(
                        "arm2dof_control.nodes.controller_node",
                        "--ros-args",
                        "--params-file",
                        scenario,
                        "--params-file",
                        str(CONFIG / "smc.yaml"),
                    ),
                    env,
                    tmp / "controller.log",
                )
            )
            sim = group.add(
                common.Proc(
                    "sim",
                    common.python_argv(
                        "arm2dof_sim.nodes.sim_node", "--ros-args", "--params-file", scenario
                    ),
                    env,
                    tmp / "sim.log",
                )
            )
            sim.wait_ready(log_line="realtime clock started", timeout=60.0)
            t_start = time.time_ns()
            rss: dict[str, list[tuple[int, float]]] = {"controller": [], "sim": []}
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                for name, p in (("controller", ctrl), ("sim", sim)):
                    if not p.running():
                        raise RuntimeError(f"{name} exited early:\n{p.tail()}")
                    rss[name].append((time.time_ns(), rss_mb(p.pid)))
                time.sleep(min(5.0, max(0.0, end - time.monotonic())))
            t_end = time.time_ns()
            time.sleep(1.5)  # one more diagnostics status of each node
            t_stop = time.time_ns()  # statuses after this see the sim stopping
            codes = {p.name: p.stop(timeout=20.0) for p in (sim, ctrl, check)}
        if codes["controller"] != 0 or codes["sim"] != 0:
            raise RuntimeError(f"unclean exit {codes}:\n{ctrl.tail()}\n{sim.tail()}")
        rec = json.loads(check_out.read_text())
    ns = 1_000_000_000
    w0 = t_start + round(warm_s * ns)
    tenth = round(0.1 * (t_end - w0))
    diag = [s for s in rec["diag"] if s["rx_ns"] <= t_stop]
    cdiag = [s for s in diag if s["node"] == ros_interface.CONTROLLER_NODE]
    sdiag = [s for s in diag if s["node"] == ros_interface.SIM_NODE]
    first = rate_between(cdiag, "ticks", w0, w0 + max(tenth, 2 * ns))
    last = rate_between(cdiag, "ticks", t_end - max(tenth, 2 * ns), t_end + 2 * ns)
    c_end, s_end = cdiag[-1]["values"], sdiag[-1]["values"]
    c_w = next(s for s in cdiag if s["rx_ns"] >= w0)["values"]
    s_w = next(s for s in sdiag if s["rx_ns"] >= w0)["values"]
    ticks = int(c_end["ticks"]) - int(c_w["ticks"])
    overruns = int(c_end["overruns"]) - int(c_w["overruns"])
    sim_ticks = (float(s_end["sim_time"]) - float(s_w["sim_time"])) * 1000.0  # 1 kHz grid
    sim_late = int(s_end["late_ticks"]) - int(s_w["late_ticks"])

    def growth(name: str) -> tuple[float, float]:
        after = [mb for t, mb in rss[name] if t >= w0]
        return after[-1] - after[0], after[0]

    figures = [
        common.Figure(
            "control loop rate, last tenth of the soak",
            last,
            "Hz",
            first,
            common.goal("ratio >= 0.95", f"value >= {0.9 * NOMINAL_HZ:g}"),
            note="baseline: the first tenth after the warm-up (no drift); nominal 800 Hz",
        ),
        common.Figure(
            "late controller ticks (overruns)",
            100.0 * overruns / max(ticks, 1),
            "% of ticks",
            None,
            common.goal("value <= 1"),
            note=f"{overruns} of {ticks} ticks took longer than the 1.25 ms period",
        ),
        common.Figure(
            "late sim ticks (a sensor period skipped)",
            100.0 * sim_late / max(sim_ticks, 1.0),
            "% of ticks",
            None,
            note=f"{sim_late} of {sim_ticks:.0f}",
        ),
        common.Figure(
            "stale-input events",
            int(c_end["stale_events"]),
            "events",
            None,
            common.goal("value == 0"),
        ),
        common.Figure(
            "loop-rate faults",
            int(c_end["loop_faults"]),
            "faults",
            None,
            common.goal("value == 0"),
        ),
        common.Figure(
            "output faults", int(c_end["output_faults"]), "faults", None, common.goal("value == 0")
        ),
        common.Figure(
            "invalid values on the outputs",
            sum(rec["invalid"].values()),
            "values",
            None,
            common.goal("value == 0"),
            note=f"of {sum(rec['count'].values())} messages checked",
        ),
    ]
    for name in ("controller", "sim"):
        grown, start = growth(name)
        figures.append(
            common.Figure(
                f"{name} RSS growth after warm-up",
                grown,
                "MB",
                start,
                common.goal("ratio <= 0.05"),
                note=f"baseline: RSS at the end of the warm-up ({warm_s:g} s)",
            )
        )
    extra = {
        "seconds": seconds,
        "warm_up_s": warm_s,
        "rss_mb": {k: [mb for _, mb in v] for k, v in rss.items()},
        "controller_end": c_end,
        "sim_end": s_end,
    }
    common.write_results(BENCH, figures, args.out, quick=args.quick, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
