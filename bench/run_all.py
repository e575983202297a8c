"""Run every benchmark (each in its own process), then print and write the summary table.

``make bench`` runs this; ``BENCH_ARGS="--quick"`` gives the CI-sized runs and
``BENCH_ARGS="--only engine,law_step"`` a selection. Each benchmark writes
``<out>/<bench>.json``; this script then writes ``<out>/summary.md``: a Markdown table of
every result present in ``<out>``, with the machine and date it came from. Exit status: 1 if
a benchmark crashed or timed out (a missed goal is a result, not a failure).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import common

#: (bench name, script, timeout of a full run in s); quick runs get a tenth, at least 120 s.
BENCHES: tuple[tuple[str, str, float], ...] = (
    ("law_step", "bench_law_step.py", 300.0),
    ("engine", "bench_engine.py", 600.0),
    ("sweep", "bench_sweep.py", 1200.0),
    ("lockstep", "bench_lockstep.py", 900.0),
    ("realtime", "bench_realtime.py", 900.0),
    ("recorder", "bench_recorder.py", 900.0),
    ("flood", "bench_flood.py", 900.0),
    ("soak", "bench_soak.py", 1200.0),
    ("drive", "bench_drive.py", 900.0),
    ("analysis", "bench_analysis.py", 3600.0),
)


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "**NO**"
    if isinstance(x, float):
        return common._fmt(x)
    return str(x)


def markdown(docs: list[dict[str, Any]]) -> str:
    """The summary as Markdown: machine line, then one table of every figure."""
    if not docs:
        return "no results\n"
    m = docs[0]["machine"]
    lines = [
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['platform']}; Python {m['python']}, "
        f"numpy {m['numpy']}. Each bench's last row gives its date, commit and load.",
        "",
        "| bench | figure | value | unit | baseline | ratio | goal | met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for doc in docs:
        tag = doc["bench"] + (" (quick)" if doc.get("quick") else "")
        load = doc["machine"].get("load_avg_1m")
        for f in doc["figures"]:
            cells = [
                tag,
                f["name"].strip().replace("|", "\\|"),
                _fmt(f["value"]),
                f["unit"],
                _fmt(f["baseline"]),
                _fmt(f["ratio"]),
                (f["goal"] or "-").replace("<=", "&le;").replace(">=", "&ge;"),
                "-" if f["met"] is None else _fmt(bool(f["met"])),
            ]
            lines.append("| " + " | ".join(cells) + " |")
        date = doc["machine"].get("date", "?")
        commit = doc["machine"].get("commit", "?")
        lines.append(
            f"| {tag} | (measured {date} at {commit}; 1-min load average) | {load} | | | | | |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run the selected benchmarks in order; write summary.md; return 1 on any crash."""
    ap = common.parser(__doc__.splitlines()[0])
    ap.add_argument(
        "--only", default="", help="comma-separated bench names (default: all, in order)"
    )
    ap.add_argument(
        "--summary-only", action="store_true", help="only rebuild summary.md from <out>/*.json"
    )
    args = ap.parse_args(argv)
    wanted = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = set(wanted) - {b[0] for b in BENCHES}
    if unknown:
        ap.error(f"unknown bench(es): {', '.join(sorted(unknown))}")
    failed: list[str] = []
    docs: list[dict[str, Any]] = []
    out: Path = args.out
    for name, script, full_timeout in BENCHES:
        if args.summary_only or (wanted and name not in wanted):
            continue
        timeout = max(120.0, full_timeout / 10) if args.quick else full_timeout
        cmd = [sys.executable, str(common.BENCH_DIR / script), "--out", str(out)]
        if args.quick:
            cmd.append("--quick")
        print(f"--- {name}: {' '.join(cmd[1:])}", flush=True)
        t0 = time.monotonic()
        try:
            code = subprocess.run(cmd, timeout=timeout, check=False, cwd=common.REPO).returncode
        except subprocess.TimeoutExpired:
            code = -1
            print(f"--- {name}: timed out after {timeout:g} s", flush=True)
        print(f"--- {name}: exit {code} in {time.monotonic() - t0:.1f} s", flush=True)
        if code != 0 or not (out / f"{name}.json").exists():
            failed.append(name)
    # The summary covers every result present in ``out`` (a re-run of one bench keeps the
    # others'); each row says when it was measured.
    for name, _, _ in BENCHES:
        path = out / f"{name}.json"
        if path.exists():
            docs.append(json.loads(path.read_text()))
    text = markdown(docs)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text(text)
    print()
    print(text)
    if failed:
        print(f"FAILED: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
