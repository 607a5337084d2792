"""RAM-Rmax on one generated N x N world until the elbow: time, solves, memory (issue 11).

Usage (from the repo root)::

    .venv/bin/python benchmarks/bench_big_world.py --size 1000 --replan on-known \
        [--M 5] [--seed 0] [--budget-s 1500]

The world is the grid-scaling study's (``ramrl/GeneratedGrid-v0`` with
``ramrl.studies.grid_scaling.WORLD``, layout seed 0). After an untimed warm-up episode on a
230 x 230 world (numba's cache, the iterative path), V*(start) is solved (timed separately),
then whole runs until the greedy policy's value from the start (the runner's
``policy_value``: tie-averaged, true model; not timed) is >= 0.9 V*(start), or until the
runs have used ``--budget-s`` seconds. One line per run: steps, return, wall seconds,
full solves, known pairs, planning seconds so far, value / V*, peak RSS (MB, the whole
process: interpreter, world, V* solve and learner).
"""

from __future__ import annotations

import argparse
import resource
import sys
import time


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=1000)
    p.add_argument("--replan", default="on-known", choices=["every", "on-known", "doubling"])
    p.add_argument("--M", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--budget-s", type=float, default=1500.0)
    a = p.parse_args(argv)

    import gymnasium as gym

    import ramrl
    import ramrl.envs  # noqa: F401
    import ramrl.experiments.runner as runner
    from ramrl.studies.grid_scaling import WORLD

    params = {"r_max": 1.0, "M": a.M, "replan": a.replan}
    warm = gym.make("ramrl/GeneratedGrid-v0", size=230, seed=0, **WORLD)
    agent = runner.make_agent("ram-rmax", warm.unwrapped.ram, dict(params), 0)
    runner.run_episodes(warm, agent, 1, env_seed=0)
    del warm, agent
    t0 = time.perf_counter()
    env = gym.make("ramrl/GeneratedGrid-v0", size=a.size, seed=0, **WORLD)
    ram, start = env.unwrapped.ram, int(env.unwrapped.start_state)
    print(f"n = {ram.n_states:,}: world built in {time.perf_counter() - t0:.1f} s, "
          f"RSS {rss_mb():.0f} MB", flush=True)
    t0 = time.perf_counter()
    v_star = float(ramrl.solve(ram).V[start])
    print(f"V*(start) = {v_star:.4f} solved in {time.perf_counter() - t0:.1f} s, "
          f"RSS {rss_mb():.0f} MB", flush=True)
    value = runner.policy_value
    runner.policy_value = lambda *args, **kw: float("nan")      # not timed
    agent = runner.make_agent("ram-rmax", ram, dict(params), a.seed)
    spent, steps, run = 0.0, 0, 0
    while spent < a.budget_s:
        t0 = time.perf_counter()
        row = runner.run_episodes(env, agent, 1, env_seed=a.seed if run == 0 else None)[0]
        dt = time.perf_counter() - t0
        spent, steps, run = spent + dt, steps + row["steps"], run + 1
        v = value(ram, agent.Q_, start)
        print(f"run {run}: {row['steps']} steps, return {row['return']:.3f}, {dt:.1f} s, "
              f"{agent._exact.full} full solves, known {agent.known_pairs_}/{agent.pairs_}, "
              f"planning {agent.plan_seconds_:.1f} s, V/V* {v / v_star:.3f}, "
              f"RSS {rss_mb():.0f} MB", flush=True)
        if v >= 0.9 * v_star:
            print(f"elbow at run {run}")
            break
    print(f"total: {run} runs, {steps} steps, {spent:.1f} s of runs "
          f"({1e6 * spent / max(steps, 1):.0f} us / step), peak RSS {rss_mb():.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
