"""Planning without factorizations (ramrl.planning.iterative, issue 11) against the LU paths.

Usage (from the repo root; ``--old`` is the src folder of the code to compare with, e.g. a
worktree of the commit before ramrl.planning.iterative)::

    .venv/bin/python benchmarks/bench_iterative.py --old /path/to/old/src \
        [--sizes 100 316 1000] [--repeats 3] [--robot-runs 10] [--json out.json]

Parts, each configuration in a fresh subprocess (``PYTHONPATH`` = the code measured) after
an untimed warm-up (numba's cache):

* ``solve``: ``ramrl.solve`` of a generated N x N world (``ramrl/GeneratedGrid-v0``, the
  grid-scaling study's settings, seed 0) from scratch; the new code with the iterative path
  forced at every size (``ITERATIVE_MIN = 0``) against the old code's sparse policy
  iteration (skipped at N = 1000, where its LU needs more memory and time than the machine
  has to spare). Reports the median seconds, the peak RSS and the largest |V_new - V_old|.
* ``robot``: one experiment of the robot resolution study at 60x60x16 (57,600 states,
  RAM-Rmax, M = 4, ``--robot-runs`` runs, no policy-value column): planning seconds, wall
  seconds and the returns (which must be identical).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def one_solve(N: int, force: bool) -> dict:
    import resource
    import time

    import gymnasium as gym
    import numpy as np

    import ramrl
    import ramrl.envs  # noqa: F401
    from ramrl.studies.grid_scaling import WORLD

    if force:                   # the code before planning.solvers used it above DENSE_MAX
        from ramrl.planning import solvers

        if hasattr(solvers, "ITERATIVE_MIN"):
            solvers.ITERATIVE_MIN = 0
    ramrl.solve(gym.make("ramrl/GeneratedGrid-v0", size=40, seed=0, **WORLD).unwrapped.ram)
    ram = gym.make("ramrl/GeneratedGrid-v0", size=N, seed=0, **WORLD).unwrapped.ram
    t0 = time.perf_counter()
    plan = ramrl.solve(ram)
    seconds = time.perf_counter() - t0
    return {"seconds": seconds, "method": plan.method, "iterations": plan.iterations,
            "V": np.where(np.isfinite(plan.V), plan.V, 0.0).tolist() if N <= 316 else None,
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def one_robot(runs: int) -> dict:
    import time

    from ramrl.studies._robot import RobotUnit, run_unit

    run_unit(RobotUnit("ram-rmax", 4, (15, 15, 8), 0, runs=2, policy_value=False))
    t0 = time.perf_counter()
    ep, _ = run_unit(RobotUnit("ram-rmax", 4, (60, 60, 16), 0, runs=runs, policy_value=False))
    return {"wall": time.perf_counter() - t0, "plan": float(ep.plan_seconds.sum()),
            "steps": int(ep.steps.sum()), "returns": [float(r) for r in ep["return"]]}


def spawn(src: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, __file__, "--one", *args], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--one", nargs="+", help=argparse.SUPPRESS)
    p.add_argument("--old", required=False, help="src folder of the old code")
    p.add_argument("--new", default=os.path.join(os.path.dirname(HERE), "src"))
    p.add_argument("--sizes", type=int, nargs="+", default=[100, 316, 1000])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--robot-runs", type=int, default=10)
    p.add_argument("--json")
    a = p.parse_args(argv)
    if a.one:
        kind = a.one[0]
        res = (one_solve(int(a.one[1]), a.one[2] == "1") if kind == "solve"
               else one_robot(int(a.one[1])))
        print(json.dumps(res))
        return 0
    import numpy as np

    report: dict = {"solve": [], "robot": {}}
    print("| N | n | code | method | evaluations | seconds (median) | old / new | peak RSS MB |"
          " max abs V diff |")
    print("|---:|---:|---|---|---:|---:|---:|---:|---:|")
    for N in a.sizes:
        new = [spawn(a.new, "solve", str(N), "1") for _ in range(a.repeats)]
        old = ([spawn(a.old, "solve", str(N), "0") for _ in range(a.repeats)]
               if a.old and N <= 316 else [])
        t_new = statistics.median(r["seconds"] for r in new)
        diff = ""
        if old:
            t_old = statistics.median(r["seconds"] for r in old)
            diff = f"{np.abs(np.array(new[0]['V']) - np.array(old[0]['V'])).max():.1e}"
            print(f"| {N} | {N * N:,} | old | {old[0]['method']} | {old[0]['iterations']} | "
                  f"{t_old:.2f} |  | {max(r['rss_mb'] for r in old):.0f} | |")
        ratio = f"{t_old / t_new:.1f}x" if old else "-"
        print(f"| {N} | {N * N:,} | new | {new[0]['method']} | {new[0]['iterations']} | "
              f"{t_new:.2f} | {ratio} | {max(r['rss_mb'] for r in new):.0f} | {diff} |",
              flush=True)
        report["solve"].append({"N": N, "new": [r["seconds"] for r in new],
                                "old": [r["seconds"] for r in old]})
    if a.robot_runs:
        for name, src in (("old", a.old), ("new", a.new)):
            if src:
                r = spawn(src, "robot", str(a.robot_runs))
                report["robot"][name] = r
                print(f"robot 60x60x16 {name}: plan {r['plan']:.1f} s, wall {r['wall']:.1f} s, "
                      f"{r['steps']} steps", flush=True)
        if len(report["robot"]) == 2:
            same = report["robot"]["old"]["returns"] == report["robot"]["new"]["returns"]
            print(f"robot: planning old / new = "
                  f"{report['robot']['old']['plan'] / report['robot']['new']['plan']:.1f}x, "
                  f"returns identical: {same}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
