"""Per-step cost of RAM-Rmax's exact replanning as n grows, old code vs new (issue 11).

Usage (from the repo root)::

    .venv/bin/python benchmarks/bench_scaling.py --old /path/to/old/src [--seeds 3]
        [--sizes 9 19 38 100] [--budget-s 60] [--replans every on-known doubling]
        [--json out.json]

Worlds: ``benchmarks/_worlds.py`` (an N x N room, random thin walls, rows of pits with
gaps, start top-right, goal bottom-left, step reward -1/(4L)); n = N^2, seed 0 layout.
Learner: RAM-Rmax, M = 5, r_max = 1, gamma = 1, with each schedule (the old code has only
"every"). One run = a fresh learner (agent and environment seeded with the run's seed) for
whole episodes until the *elbow*: the first episode after which the greedy policy's exact
value from the start (tie-averaged, true model, sparse LU; not timed) is within 10% of
V*(start) (>= V* - 0.1 |V*|; evaluated after each of the first 50 episodes, then after
every ceil(e / 50)-th, so the elbow found may be a little late), or until the run has used
``--budget-s`` seconds of timed episodes (or 3x that in wall time; then the row says
"budget"). Time = the wall time of the episodes (planning included; the
policy-value evaluation excluded, also the one ``run_episodes`` itself does, which is
patched out); us / step = time / steps. Each configuration runs in its own subprocess
(``PYTHONPATH`` = the code measured), after one untimed warm-up episode on a 9x9 world
(numba's on-disk cache), and reports its peak RSS. Table cells are medians over seeds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def one_run(N: int, seed: int, replan: str, budget_s: float) -> dict:
    sys.path.insert(0, HERE)
    from _worlds import greedy_value, room_env

    import ramrl
    import ramrl.experiments.runner as runner

    runner.policy_value = lambda *a, **k: float("nan")     # not timed
    # warm-up (numba cache)
    env = room_env(9, 0)
    ag = runner.make_agent("ram-rmax", env.unwrapped.ram, {"r_max": 1.0, "M": 5}, 0)
    runner.run_episodes(env, ag, 1, env_seed=0)
    env = room_env(N, 0)
    ram = env.unwrapped.ram
    start = int(env.unwrapped.start_state)
    v_star = float(ramrl.solve(ram).V[start])
    params = {"r_max": 1.0, "M": 5} | ({} if replan == "every" else {"replan": replan})
    agent = runner.make_agent("ram-rmax", ram, params, seed)
    steps, spent, episodes, value, status = 0, 0.0, 0, float("nan"), "budget"
    wall0 = time.perf_counter()
    while spent < budget_s and time.perf_counter() - wall0 < 3 * budget_s:
        t0 = time.perf_counter()
        row = runner.run_episodes(env, agent, 1, env_seed=seed if episodes == 0 else None)[0]
        spent += time.perf_counter() - t0
        steps += row["steps"]
        episodes += 1
        if episodes > 50 and episodes % -(-episodes // 50):
            continue            # evaluations thin out: every ceil(e / 50)-th episode
        value = greedy_value(ram, agent.Q_, start)
        if value >= v_star - 0.1 * abs(v_star):
            status = "elbow"
            break
    return {"N": N, "n": N * N, "seed": seed, "replan": replan, "steps": steps,
            "episodes": episodes, "seconds": spent, "us_per_step": 1e6 * spent / max(steps, 1),
            "status": status, "value": value, "v_star": v_star,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def spawn(src: str, N: int, seed: int, replan: str, budget_s: float) -> dict:
    env = dict(os.environ, PYTHONPATH=src)
    out = subprocess.run([sys.executable, __file__, "--one", str(N), str(seed), replan,
                          str(budget_s)], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--one", nargs=4, help=argparse.SUPPRESS)
    p.add_argument("--old", required=False, help="src folder of the old code")
    p.add_argument("--new", default=os.path.join(os.path.dirname(HERE), "src"))
    p.add_argument("--sizes", type=int, nargs="+", default=[9, 19, 38, 100])
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--budget-s", type=float, default=60.0)
    p.add_argument("--old-budget-s", type=float, default=None)
    p.add_argument("--replans", nargs="+", default=["every", "on-known", "doubling"],
                   help="schedules of the new code to run (the old code runs 'every')")
    p.add_argument("--json")
    args = p.parse_args(argv)
    if args.one:
        N, seed, replan, budget = args.one
        print(json.dumps(one_run(int(N), int(seed), replan, float(budget))))
        return 0
    results = []
    for N in args.sizes:
        confs = [("new", r) for r in args.replans]
        if args.old:
            confs.insert(0, ("old", "every"))
        for code, replan in confs:
            src = args.old if code == "old" else args.new
            budget = args.old_budget_s if code == "old" and args.old_budget_s else args.budget_s
            runs = [spawn(src, N, s, replan, budget) for s in range(args.seeds)]
            row = {"code": code, "replan": replan, "N": N, "n": N * N,
                   "us_per_step": statistics.median(r["us_per_step"] for r in runs),
                   "steps": statistics.median(r["steps"] for r in runs),
                   "episodes": statistics.median(r["episodes"] for r in runs),
                   "elbow": sum(r["status"] == "elbow" for r in runs),
                   "peak_rss_mb": max(r["peak_rss_mb"] for r in runs), "runs": runs}
            results.append(row)
            print(f"n={row['n']:>6} {code:>3} {replan:>8}: {row['us_per_step']:10.1f} us/step"
                  f"  steps {row['steps']:>8.0f}  episodes {row['episodes']:>4.0f}  elbow "
                  f"{row['elbow']}/{args.seeds}  rss {row['peak_rss_mb']:.0f} MB", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
