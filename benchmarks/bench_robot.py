"""RAM-Rmax on the simulated robot, old code against new (issue 11's robot targets).

Usage (from the repo root; ``--old`` is the src folder of the code to compare with, e.g. a
worktree of the commit before issue 11, fa3b59f)::

    .venv/bin/python benchmarks/bench_robot.py --old /path/to/old/src \
        [--resolutions 40x40x10 60x60x16] [--runs 50] [--figure5] [--json out.json]

Parts, each configuration in a fresh subprocess (``PYTHONPATH`` = the code measured):

* ``experiment``: one experiment of the robot studies (RAM-Rmax, M = 4, experiment 0,
  ``--runs`` runs, no policy-value column) at each resolution, after an untimed warm-up
  run at 20x20x10 (numba's cache): planning seconds (the agent's ``plan_seconds``, summed
  over the runs), wall seconds, steps, and whether the returns equal the old code's run by
  run.
* ``figure5`` (with ``--figure5``): the whole ``ramrl reproduce figure5 --workers 1`` at
  its defaults into a fresh folder (wall seconds of the command, numba's cache warm), and
  the RAM-Rmax planning seconds summed over its episodes table.

Old and new run one after the other in the same invocation; the machine's load is printed
with each line (compare ratios, the machines are shared).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def one_experiment(resolution: str, runs: int) -> dict:
    try:
        from ramrl.studies._robot import RobotUnit, run_unit
    except ImportError:                         # the code before the layered package
        from ramrl.experiments.robot import RobotUnit, run_unit  # type: ignore[no-redef]

    res = tuple(int(x) for x in resolution.split("x"))
    run_unit(RobotUnit("ram-rmax", 4, (20, 20, 10), 0, runs=1, policy_value=False))
    t0 = time.perf_counter()
    rows, _ = run_unit(RobotUnit("ram-rmax", 4, res, 0, runs=runs, policy_value=False))
    wall = time.perf_counter() - t0
    return {"resolution": resolution, "runs": runs, "steps": int(rows["steps"].sum()),
            "plan_s": float(rows["plan_seconds"].sum()), "wall_s": wall,
            "returns": [float(r) for r in rows["return"]]}


def one_figure5() -> dict:
    import pandas as pd

    from ramrl.cli import main

    out = tempfile.mkdtemp(prefix="bench-figure5-")
    sys.argv = ["ramrl", "reproduce", "figure5", "--out", out, "--workers", "1"]
    t0 = time.perf_counter()
    try:
        main()
    except SystemExit as exc:
        if exc.code not in (0, None):
            raise
    wall = time.perf_counter() - t0
    ep = pd.read_parquet(os.path.join(out, "episodes.parquet"))
    ram = ep[ep["agent"] == "ram-rmax"]
    return {"wall_s": wall, "ram_rmax_plan_s": float(ram["plan_seconds"].sum()),
            "rows": len(ep), "out": out}


def run(src: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, __file__, "--one", *args], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--one", nargs="+", help=argparse.SUPPRESS)
    p.add_argument("--old", required=False, help="src folder of the old code")
    p.add_argument("--new", default=os.path.join(os.path.dirname(HERE), "src"))
    p.add_argument("--resolutions", nargs="+", default=["40x40x10", "60x60x16"])
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--figure5", action="store_true")
    p.add_argument("--json")
    a = p.parse_args()
    if a.one:
        if a.one[0] == "experiment":
            print(json.dumps(one_experiment(a.one[1], int(a.one[2]))))
        else:
            print(json.dumps(one_figure5()))
        return
    codes = [("old", a.old)] if a.old else []
    codes.append(("new", a.new))
    results = []
    for res in a.resolutions:
        got = {}
        for name, src in codes:
            r = run(src, "experiment", res, str(a.runs)) | {"code": name,
                                                             "load": os.getloadavg()[0]}
            got[name] = r
            results.append(r)
            same = "" if "old" not in got or name == "old" else (
                f", returns {'identical' if r['returns'] == got['old']['returns'] else 'DIFFER'}"
                f", planning {got['old']['plan_s'] / r['plan_s']:.1f}x lower")
            print(f"{res} {name}: {r['steps']} steps, planning {r['plan_s']:.1f} s, wall "
                  f"{r['wall_s']:.1f} s (load {r['load']:.1f}){same}", flush=True)
    if a.figure5:
        got = {}
        for name, src in codes:
            r = run(src, "figure5") | {"code": name, "part": "figure5",
                                       "load": os.getloadavg()[0]}
            got[name] = r
            results.append(r)
            ratio = "" if "old" not in got or name == "old" else (
                f" ({got['old']['wall_s'] / r['wall_s']:.1f}x faster; RAM-Rmax planning "
                f"{got['old']['ram_rmax_plan_s'] / r['ram_rmax_plan_s']:.1f}x lower)")
            print(f"figure5 {name}: {r['wall_s']:.1f} s, RAM-Rmax planning "
                  f"{r['ram_rmax_plan_s']:.1f} s, {r['rows']} rows (load {r['load']:.1f})"
                  f"{ratio}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
