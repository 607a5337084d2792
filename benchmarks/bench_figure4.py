"""Wall time of the whole default ``ramrl reproduce figure4`` (issue 5, docs/performance.md).

Usage (from the repo root)::

    .venv/bin/python benchmarks/bench_figure4.py [--repeats 3] [--workers 2] [--json out.json]

Each repeat runs, in a subprocess and into a fresh temporary folder,

    ramrl reproduce figure4 --fresh --out <tmpdir> --no-progress --workers 2

(the paper's protocol: 10 experiments x {RAM-Rmax 500, Rmax 500, Q-learning 3000 runs}, the
figure and the summary included) and times it end to end, interpreter start-up and imports
included. It prints the median and every repeat, and the per-agent share of the compute:
the sum of the ``wall_time`` column of ``episodes.parquet`` per agent (seconds spent inside
the episodes, summed over the worker processes, so the shares add up to more than the
wall time when both workers are busy). The target of issue 5 is < 60 s on a 2-core machine.
A warm-up run first fills numba's on-disk cache so that every timed repeat sees the same
state; ``--no-warmup`` skips it (and then the first repeat includes compilation).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

TARGET_SECONDS = 60.0


def ramrl_command() -> list[str]:
    """The ``ramrl`` entry point of this interpreter's environment (or ``-m ramrl.cli``)."""
    exe = Path(sys.executable).with_name("ramrl")
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-c", "import sys; from ramrl.cli import main; sys.exit(main())"]


def run_once(workers: int, extra: list[str]) -> dict:
    """One timed ``ramrl reproduce figure4`` into a fresh temporary folder."""
    tmp = Path(tempfile.mkdtemp(prefix="bench-figure4-"))
    out = tmp / "figure4"
    cmd = [*ramrl_command(), "reproduce", "figure4", "--fresh", "--out", str(out),
           "--no-progress", "--workers", str(workers), *extra]
    try:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"command failed ({proc.returncode}): {' '.join(cmd)}\n"
                             f"{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
        episodes = pd.read_parquet(out / "episodes.parquet")
        per_agent = episodes.groupby("agent", sort=False)["wall_time"].sum()
        steps = episodes.groupby("agent", sort=False)["steps"].sum()
        counts = episodes.groupby("agent", sort=False).size()
        return {"wall": wall, "agent_seconds": {str(k): float(v) for k, v in per_agent.items()},
                "agent_steps": {str(k): int(v) for k, v in steps.items()},
                "agent_episodes": {str(k): int(v) for k, v in counts.items()},
                "rows": len(episodes), "command": "ramrl " + " ".join(cmd[len(ramrl_command()):])}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-warmup", action="store_true")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("extra", nargs="*", help="extra arguments for ramrl reproduce figure4")
    args = parser.parse_args(argv)

    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)
    if not args.no_warmup:
        t = run_once(args.workers, args.extra)["wall"]
        print(f"warm-up: {t:.1f} s", flush=True)
    runs = []
    for i in range(args.repeats):
        r = run_once(args.workers, args.extra)
        runs.append(r)
        print(f"repeat {i + 1}: {r['wall']:.1f} s wall ({r['rows']} episode rows, load "
              f"{os.getloadavg()[0]:.2f})", flush=True)
    walls = [r["wall"] for r in runs]
    med = statistics.median(walls)
    agents = list(runs[0]["agent_seconds"])
    print()
    print(f"`{runs[0]['command']}`: median {med:.1f} s over {len(runs)} repeats "
          f"({', '.join(f'{w:.1f}' for w in walls)}); target < {TARGET_SECONDS:.0f} s: "
          f"{'met' if med < TARGET_SECONDS else 'NOT met'}")
    print()
    print("| agent | episodes | steps | episode seconds (median of repeats) | share | "
          "us / step |")
    print("|---|---:|---:|---:|---:|---:|")
    sec = {a: statistics.median(r["agent_seconds"][a] for r in runs) for a in agents}
    total = sum(sec.values())
    for a in agents:
        steps = runs[0]["agent_steps"][a]
        print(f"| {a} | {runs[0]['agent_episodes'][a]:,} | {steps:,} | {sec[a]:.2f} | "
              f"{100 * sec[a] / total:.1f}% | {1e6 * sec[a] / steps:.2f} |")
    all_steps = sum(runs[0]["agent_steps"].values())
    print(f"| all | {runs[0]['rows']:,} | {all_steps:,} | {total:.2f} | 100% | |")
    if args.json:
        args.json.write_text(json.dumps({"median_wall": med, "runs": runs}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
