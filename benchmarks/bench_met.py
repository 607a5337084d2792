"""MetRAMRmax's cost per step against RAM-Rmax's, measured in one process (issue 13).

Usage (from the repo root)::

    .venv/bin/python benchmarks/bench_met.py [--repeats 5] [--runs 100] [--json out.json]
                                             [--robot [--robot-steps 300]]

Two worlds, each learner a fresh agent with a fixed seed per repeat (every repeat replays
the same trajectory; a first untimed run warms numba's caches):

1. **Ice maze** (``ramrl/MarbleMazeIce-v0``, issue 13's cost target): F = 5 (surface + the
   four named distractors), D = 1, M = 5, gamma = 1, r_max = 1, ``--runs`` runs. Timed:
   ``act`` + ``env.step`` + ``observe`` (no per-run policy evaluation), for MetRAMRmax and
   RAM-Rmax (kappa given) through the same Gymnasium loop, and RAM-Rmax's compiled loop
   (``ramrl.experiments.runner._compiled_episode``, the loop Figure 4 runs).
2. **Robot** (``--robot``; ``RobotNavigationEnv`` at 40 x 40 x 10, Figure 5's settings:
   M = 4, gamma = 1): the study's ``RobotMetRAMRmax`` (F = 8, D = 1, the test on
   ``robot_outcome_groups``) and RAM-Rmax (kappa given, ``outcome_source="info"``) through
   the Gymnasium loop, for ``--robot-steps`` steps. Both replan on (nearly) every step once
   their pairs are known, a sparse solve over 16,001 states, so this part takes minutes.

Per-step time = repeat wall time / steps; the table gives the median over repeats and the
ratios against RAM-Rmax measured in the same run. Results: docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np


def _ice_loop(agent_kind: str, runs: int, seed: int, compiled: bool) -> tuple[float, int]:
    import gymnasium as gym

    import ramrl.envs  # noqa: F401
    from ramrl.agents import MetRAMRmax, RAMRmax
    from ramrl.envs.wrappers import get_features
    from ramrl.experiments.runner import _compiled_episode

    env = gym.make("ramrl/MarbleMazeIce-v0")
    ram = env.unwrapped.ram
    params = {"r_max": 1.0, "M": 5, "gamma": 1.0, "seed": seed}
    if agent_kind == "met":
        feats, names = get_features(env)
        agent = MetRAMRmax.from_ram(ram, feats[:, :5], names[:5], D=1, **params)
    else:
        agent = RAMRmax.from_ram(ram.with_t(None), **params)
    base = env.unwrapped
    seconds, steps = 0.0, 0
    for episode in range(runs):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        agent.begin_episode(obs)
        t0 = time.perf_counter()
        if compiled:
            _ret, k, _last = _compiled_episode(base, agent, int(obs), 10**9)
            agent._episode_open = False
            steps += k
        else:
            done = False
            while not done:
                a = agent.act(obs)
                obs2, r, term, trunc, info = env.step(a)
                agent.observe(obs, a, r, obs2, term, trunc, info)
                obs, done, steps = obs2, term or trunc, steps + 1
        seconds += time.perf_counter() - t0
    return seconds, steps


def _robot_loop(agent_kind: str, max_steps: int, seed: int) -> tuple[float, int]:
    from ramrl.agents import RAMRmax
    from ramrl.envs.robot import RobotNavigationEnv
    from ramrl.studies.learned_types import ROBOT_M, _robot_met_class

    env = RobotNavigationEnv(resolution=(40, 40, 10))
    if agent_kind == "met":
        cls = _robot_met_class()
        agent = cls.from_ram(env.ram_structure, env.features, env.feature_names,
                             r_max=env.r_max, M=ROBOT_M, D=1, gamma=1.0, seed=seed,
                             outcome_groups=_groups(env))
    else:
        agent = RAMRmax.from_ram(env.ram_structure, r_max=env.r_max, M=ROBOT_M, gamma=1.0,
                                 seed=seed, outcome_source="info")
    seconds, steps, episode = 0.0, 0, 0
    while steps < max_steps:
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        agent.begin_episode(obs)
        done = False
        t0 = time.perf_counter()
        while not done and steps < max_steps:
            a = agent.act(obs)
            obs2, r, term, trunc, info = env.step(a)
            agent.observe(obs, a, r, obs2, term, trunc, info)
            obs, done, steps = obs2, term or trunc, steps + 1
        seconds += time.perf_counter() - t0
        episode += 1
    return seconds, steps


def _groups(env):
    from ramrl.studies.learned_types import robot_outcome_groups

    return robot_outcome_groups(env)


def _median_per_step(fn, repeats: int, *args) -> float:
    fn(*args)                                     # warm-up (numba compilation, caches)
    out = []
    for _ in range(repeats):
        sec, steps = fn(*args)
        out.append(sec / max(steps, 1))
    return statistics.median(out)


def main(argv: list[str] | None = None) -> dict:
    """Run the benchmark and print its table (returned as a dict)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--robot", action="store_true")
    p.add_argument("--robot-steps", type=int, default=300)
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    res: dict = {"machine": f"{platform.processor() or platform.machine()}, "
                            f"{os.cpu_count()} cores, Python {platform.python_version()}, "
                            f"numpy {np.__version__}",
                 "load_before": os.getloadavg()[0], "repeats": a.repeats}
    met = _median_per_step(_ice_loop, a.repeats, "met", a.runs, 2009, False)
    ram_py = _median_per_step(_ice_loop, a.repeats, "ram", a.runs, 2009, False)
    ram_c = _median_per_step(_ice_loop, a.repeats, "ram", a.runs, 2009, True)
    res["ice"] = {"met_ram_rmax_python": met, "ram_rmax_python": ram_py,
                  "ram_rmax_compiled": ram_c, "ratio_same_loop": met / ram_py,
                  "ratio_vs_compiled": met / ram_c, "runs": a.runs}
    print(f"ice maze, {a.runs} runs, median of {a.repeats}: MetRAMRmax {met * 1e3:.4f} ms/step, "
          f"RAM-Rmax (same loop) {ram_py * 1e3:.4f}, RAM-Rmax compiled {ram_c * 1e3:.4f}; "
          f"ratios {met / ram_py:.2f}x (same loop), {met / ram_c:.2f}x (vs compiled)")
    if a.robot:
        rmet = _median_per_step(_robot_loop, a.repeats, "met", a.robot_steps, 2007)
        rram = _median_per_step(_robot_loop, a.repeats, "ram", a.robot_steps, 2007)
        res["robot"] = {"met_ram_rmax": rmet, "ram_rmax": rram, "ratio": rmet / rram,
                        "steps": a.robot_steps}
        print(f"robot 40x40x10, {a.robot_steps} steps, median of {a.repeats}: MetRAMRmax "
              f"{rmet * 1e3:.3f} ms/step, RAM-Rmax {rram * 1e3:.3f}; ratio {rmet / rram:.2f}x")
    res["load_after"] = os.getloadavg()[0]
    print(f"machine: {res['machine']}; load {res['load_before']:.1f} -> {res['load_after']:.1f}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    return res


if __name__ == "__main__":
    main()
