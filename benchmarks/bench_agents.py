"""Learner speed: ramrl's RAM-Rmax, Rmax and Q-learning against simple_rl (issue 4).

Usage (from the repo root, with the ``bench`` extra for simple-rl 0.811)::

    .venv/bin/pip install -e '.[bench]'
    .venv/bin/python benchmarks/bench_agents.py [--repeats 3] [--sizes 9 19 38 50 100]
                                                [--budget 3] [--json out.json]

Three parts, all in one process so the ratios compare like with like:

1. **9x9, per step.** ramrl's learners with the Figure 4 parameters (M = 5, r_max = 1,
   gamma = 1; Q-learning alpha = 0.1, epsilon = 0, q0 = 0) on ``ramrl/MarbleMaze-v0`` and
   on ``pits9``, a 9x9 grid *without* thin walls but with the marble maze's 11 pits, start
   top-right and goal bottom-left. simple_rl's ``RMaxAgent`` (s_a_threshold = 5, gamma = 1,
   its default horizon 3) and ``QLearningAgent`` (same parameters as ours) run on simple_rl's
   ``GridWorldMDP`` with the same 9x9 cells, pits and rewards (step -0.001, goal +1, pit -1
   on top of the step, as ramrl) and ``slip_prob = 0.2`` (simple_rl slips to *either*
   perpendicular direction with that probability: 0.8 / 0.1 / 0.1 like the paper). simple_rl
   cannot draw thin walls, so its grid is ``pits9``; comparing ramrl on ``pits9`` is the
   like-for-like ratio, the marble maze is the paper's task. One *repeat* is a fresh learner
   for the given number of episodes with a fixed seed (every repeat replays the same
   trajectory); per-step time = repeat wall time / steps; the tables give the median over
   repeats. simple_rl is driven by its own ``agent.act(state, reward)`` once per step and
   ``mdp.execute_agent_action``; its runs stop at ``--simple-rl-cap`` seconds.
2. **Compiled vs Gymnasium loop.** ``run_episodes(..., compiled=False)`` (the pure-Python
   Gymnasium loop: ``env.step`` + ``agent.act`` / ``agent.observe``) against the default
   compiled loop on the same first episodes (both give the same trajectory).
3. **Scaling.** An open N x N room (no inner walls; pits on rows N/3 and 2N/3, start
   top-right, goal bottom-left) for each ``--sizes`` N, about ``--budget`` seconds per learner
   and size; episodes are cut at an adaptive step cap so that one episode takes about
   ``budget / 6`` s. ramrl uses its compiled loop where it can (RAM-Rmax / Rmax need
   n <= ``ramrl.planning.DENSE_MAX`` for it) and the Gymnasium loop otherwise.

``run_episodes`` also computes, after every episode, the exact value of the greedy policy
(a dense linear solve, n <= DENSE_MAX). That is part of the episode wall time the experiments
see but not of the learner's step, so the "loop" columns subtract it (its median cost is
measured on the learner's final Q and reported).

simple_rl 0.811 on Python 3.11: it imports ``gym`` (deprecated, warns) and prints a
TensorFlow notice; its ``run_experiments`` uses ``time.clock`` (removed in Python 3.8); its
``GridWorldMDP`` does not end an episode in lava; it uses the global ``random`` and
``numpy.random`` generators. The shims below (``_simple_rl``) silence the import noise,
restore ``time.clock``, add a ``GridWorldMDP`` subclass whose lava is terminal, and seed the
global generators per repeat. They live only here, never in ramrl.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import random
import statistics
import sys
import time
import warnings
from importlib import resources
from typing import Any

import gymnasium as gym
import numpy as np

import ramrl
import ramrl.envs  # noqa: F401  (registers ramrl/...)
import ramrl.errors
from ramrl.experiments.runner import make_agent, policy_value, run_episodes
from ramrl.planning.solvers import DENSE_MAX

RMAX_PARAMS = {"r_max": 1.0, "M": 5, "gamma": 1.0}
Q_PARAMS = {"alpha": 0.1, "epsilon": 0.0, "gamma": 1.0, "q0": 0.0}
RAMRL_AGENTS = {"ram-rmax": RMAX_PARAMS, "rmax": RMAX_PARAMS, "q-learning": Q_PARAMS}
EPISODES = {"ram-rmax": 500, "rmax": 500, "q-learning": 3000}    # Figure 4's protocol
PY_EPISODES = {"ram-rmax": 20, "rmax": 20, "q-learning": 300}    # Gymnasium-loop check
SR_EPISODES = {"rmax": 230, "q-learning": 3000}
SEED = 2007
STEP, GOAL, PIT = -0.001, 1.0, -1.0


# ---------------------------------------------------------------------------------------
# Grids
# ---------------------------------------------------------------------------------------


def marble_maze_pits() -> list[tuple[int, int]]:
    """(row, col) of the pits of the shipped marble maze, read from its layout file."""
    text = resources.files("ramrl.envs").joinpath("layouts/marble_maze.txt").read_text()
    grid = [line for line in text.splitlines() if line.startswith(("+", "|"))]
    return [(r, c) for r in range((len(grid) - 1) // 2) for c in range((len(grid[0]) - 1) // 2)
            if grid[2 * r + 1][2 * c + 1] == "O"]


def room_pits(n: int) -> list[tuple[int, int]]:
    """A few pits for an open n x n room: rows n/3 and 2n/3, every fourth column."""
    return ([(n // 3, c) for c in range(1, n - 1, 4)]
            + [(2 * n // 3, c) for c in range(3, n - 1, 4)])


def room_layout(n: int, pits: list[tuple[int, int]], name: str) -> str:
    """ramrl layout text (docs/layouts.md) of an open n x n room, start top-right, goal
    bottom-left, the given pits."""
    cells = [["."] * n for _ in range(n)]
    for r, c in pits:
        cells[r][c] = "O"
    cells[0][n - 1], cells[n - 1][0] = "S", "G"
    border, inner = "+" + "-+" * n, "+" + " +" * n
    lines = [f"name: {name}", f"step_reward: {STEP}", f"pit_reward: {PIT}",
             f"goal_reward: {GOAL}", "slip: 0.1", border]
    for r in range(n):
        lines.append("|" + " ".join(cells[r]) + "|")
        lines.append(inner if r < n - 1 else border)
    return "\n".join(lines) + "\n"


def make_env(grid: str, n: int | None = None) -> gym.Env:
    if grid == "maze":
        return gym.make("ramrl/MarbleMaze-v0")
    if grid == "pits9":
        return gym.make("ramrl/GridWorld-v0", layout=room_layout(9, marble_maze_pits(), grid))
    return gym.make("ramrl/GridWorld-v0", layout=room_layout(n, room_pits(n), f"room{n}"))


# ---------------------------------------------------------------------------------------
# simple_rl, with its shims
# ---------------------------------------------------------------------------------------


def _simple_rl():
    """Import simple_rl 0.811 on Python 3.11 (see the module docstring for the shims)."""
    if not hasattr(time, "clock"):
        time.clock = time.perf_counter          # used by simple_rl.run_experiments
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        from simple_rl.agents import QLearningAgent, RMaxAgent
        from simple_rl.tasks import GridWorldMDP

    class TerminalLavaGridWorld(GridWorldMDP):
        """simple_rl's grid world, where entering lava (a pit) ends the episode."""

        def _transition_func(self, state, action):
            nxt = super()._transition_func(state, action)
            if (nxt.x, nxt.y) in self.lava_locs:
                nxt.set_terminal(True)
            return nxt

    return RMaxAgent, QLearningAgent, TerminalLavaGridWorld


def simple_rl_mdp(n: int, pits: list[tuple[int, int]], terminal_pits: bool = True):
    """simple_rl's GridWorldMDP with our cells: x = col + 1, y = n - row (y = 1 at the
    bottom); rewards as ramrl's (goal pays 1 - 0.001, a pit -1.001). With
    ``terminal_pits=False`` it is simple_rl's stock class (a pit pays and play goes on)."""
    _, _, grid = _simple_rl()
    if not terminal_pits:
        grid = grid.__mro__[1]
    return grid(width=n, height=n, init_loc=(n, n), goal_locs=[(1, 1)],
                lava_locs=[(c + 1, n - r) for r, c in pits], walls=[], slip_prob=0.2,
                step_cost=-STEP, lava_cost=-PIT - STEP, gamma=1.0, is_goal_terminal=True)


def simple_rl_agent(kind: str, actions):
    rmax, qlearn, _ = _simple_rl()
    if kind == "rmax":
        return rmax(actions, gamma=1.0, s_a_threshold=5)
    return qlearn(actions, alpha=0.1, epsilon=0.0, gamma=1.0)


def run_simple_rl(kind: str, n: int, pits, episodes: int, cap_s: float,
                  step_cap: int | None = None, seed: int = SEED,
                  terminal_pits: bool = True) -> dict[str, Any]:
    """One simple_rl run: ``episodes`` episodes or ``cap_s`` seconds, whichever first."""
    random.seed(seed)
    np.random.seed(seed)  # noqa: NPY002  (simple_rl draws from the global generators)
    mdp = simple_rl_mdp(n, pits, terminal_pits)
    agent = simple_rl_agent(kind, mdp.get_actions())
    goal = (1, 1)
    walls, steps, outcomes = [], [], []
    t_start = time.perf_counter()
    capped = False
    for _ in range(episodes):
        t0 = time.perf_counter()
        mdp.reset()
        state, reward, k = mdp.get_init_state(), 0.0, 0
        while True:
            action = agent.act(state, reward)
            reward, state = mdp.execute_agent_action(action)
            k += 1
            if state.is_terminal():
                agent.act(state, reward)         # simple_rl learns s, a, r, s' on the next act
                outcomes.append("goal" if (state.x, state.y) == goal else "pit")
                break
            if (step_cap is not None and k >= step_cap) or time.perf_counter() - t_start > cap_s:
                outcomes.append("truncated")
                break
        agent.end_of_episode()
        walls.append(time.perf_counter() - t0)
        steps.append(k)
        if time.perf_counter() - t_start > cap_s:
            capped = True
            break
    return {"wall": float(sum(walls)), "steps": int(sum(steps)), "episodes": len(walls),
            "walls": walls, "outcomes": outcomes, "capped": capped}


# ---------------------------------------------------------------------------------------
# ramrl
# ---------------------------------------------------------------------------------------


def _eval_seconds(env: gym.Env, agent: Any) -> float:
    """Median cost of one run_episodes policy evaluation (0 where it is skipped)."""
    base = env.unwrapped
    if base.ram.n_states > DENSE_MAX:
        return 0.0
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        policy_value(base.ram, agent.Q_, int(base.start_state), 1.0)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def run_ramrl(kind: str, grid: str, episodes: int, compiled: bool | None = None,
              seed: int = SEED) -> dict[str, Any]:
    """One ramrl run: a fresh learner for ``episodes`` episodes (fixed seeds)."""
    env = make_env(grid)
    agent = make_agent(kind, env.unwrapped.ram, RAMRL_AGENTS[kind],
                       np.random.SeedSequence(seed))
    t0 = time.perf_counter()
    rows = run_episodes(env, agent, episodes, env_seed=seed, compiled=compiled)
    wall = time.perf_counter() - t0
    ev = _eval_seconds(env, agent)
    return {"wall": wall, "steps": int(sum(r["steps"] for r in rows)), "episodes": len(rows),
            "walls": [r["wall_time"] for r in rows], "outcomes": [r["outcome"] for r in rows],
            "eval": ev, "loop": max(wall - ev * len(rows), 0.0), "capped": False}


def warm_up() -> None:
    """Load (or compile) numba's cached kernels for every learner and loop."""
    for grid in ("maze", "pits9", None):
        for kind in RAMRL_AGENTS:
            env = make_env(grid, 9) if grid is None else make_env(grid)
            agent = make_agent(kind, env.unwrapped.ram, RAMRL_AGENTS[kind], 0)
            run_episodes(env, agent, 2, env_seed=0)
            run_episodes(env, agent, 1, env_seed=1, compiled=True, max_episode_steps=50)
            run_episodes(env, agent, 1, env_seed=1, compiled=False, max_episode_steps=50)


# ---------------------------------------------------------------------------------------
# Summaries
# ---------------------------------------------------------------------------------------


def summarize(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median over repeats of per-step and per-episode times; learning outcome of run 0."""
    per_step = [r["wall"] / max(r["steps"], 1) for r in runs]
    loop = [r.get("loop", r["wall"]) / max(r["steps"], 1) for r in runs]
    r0 = runs[0]
    tail = r0["outcomes"][-max(len(r0["outcomes"]) // 10, 1):]
    return {"us_step": 1e6 * statistics.median(per_step),
            "us_step_loop": 1e6 * statistics.median(loop),
            "us_step_all": [1e6 * x for x in per_step],
            "ms_episode": 1e3 * statistics.median(r["wall"] / r["episodes"] for r in runs),
            "ms_episode_median": 1e3 * statistics.median(
                statistics.median(r["walls"]) for r in runs),
            "episodes": r0["episodes"], "steps": r0["steps"],
            "steps_per_episode": r0["steps"] / r0["episodes"],
            "goal_last10": sum(o == "goal" for o in tail) / len(tail),
            "eval_ms": 1e3 * statistics.median(r.get("eval", 0.0) for r in runs),
            "capped": any(r["capped"] for r in runs), "repeats": len(runs)}


def fmt_us(x: float) -> str:
    return f"{x:,.3f}" if x < 10 else f"{x:,.1f}"


def scaling_ramrl(kind: str, n: int, budget: float) -> dict[str, Any]:
    env = make_env("room", n)
    agent = make_agent(kind, env.unwrapped.ram, RAMRL_AGENTS[kind], np.random.SeedSequence(SEED))
    try:
        run_episodes(env, agent, 0, env_seed=SEED, compiled=True)
        compiled = True
    except ramrl.errors.ValidationError:
        compiled = False
    cap, steps, wall, eps, seed = 8, 0, 0.0, 0, SEED
    goals = 0
    while wall < budget:
        t0 = time.perf_counter()
        rows = run_episodes(env, agent, 1, env_seed=seed, compiled=compiled,
                            max_episode_steps=cap)
        dt = time.perf_counter() - t0
        seed = None
        steps += rows[0]["steps"]
        wall += dt
        eps += 1
        goals += rows[0]["outcome"] == "goal"
        per = dt / max(rows[0]["steps"], 1)
        cap = int(min(max(budget / 6 / per, 8), 20 * n * n))
    ev = _eval_seconds(env, agent)
    return {"us_step": 1e6 * wall / steps, "us_step_loop": 1e6 * max(wall - eps * ev, 0) / steps,
            "steps": steps, "episodes": eps, "goals": goals, "wall": wall,
            "loop": "compiled" if compiled else "gymnasium", "eval_ms": 1e3 * ev}


def scaling_simple_rl(kind: str, n: int, budget: float) -> dict[str, Any]:
    r = run_simple_rl(kind, n, room_pits(n), 10**9, budget, step_cap=20 * n * n)
    return {"us_step": 1e6 * r["wall"] / max(r["steps"], 1), "us_step_loop": None,
            "steps": r["steps"], "episodes": r["episodes"],
            "goals": sum(o == "goal" for o in r["outcomes"]), "wall": r["wall"],
            "loop": "python", "eval_ms": 0.0}


# ---------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------


def machine() -> str:
    import numba

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
            f"Python {platform.python_version()}, numpy {np.__version__}, "
            f"numba {numba.__version__}, ramrl {getattr(ramrl, '__version__', '?')}, "
            f"load average {os.getloadavg()[0]:.2f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="*", default=[9, 19, 38, 50, 100])
    parser.add_argument("--budget", type=float, default=3.0,
                        help="seconds per learner and size in the scaling part")
    parser.add_argument("--simple-rl-cap", type=float, default=20.0,
                        help="seconds per simple_rl repeat on 9x9")
    parser.add_argument("--json", default=None)
    parser.add_argument("--scaling-only", action="store_true", help="only part 3")
    args = parser.parse_args(argv)
    out: dict[str, Any] = {"machine": machine()}
    print(out["machine"], flush=True)
    warm_up()

    # 1. 9x9 per step --------------------------------------------------------------------
    res: dict[str, dict[str, Any]] = {}
    for grid in () if args.scaling_only else ("maze", "pits9"):
        for kind in RAMRL_AGENTS:
            runs = [run_ramrl(kind, grid, EPISODES[kind]) for _ in range(args.repeats)]
            res[f"ramrl {kind} @ {grid}"] = summarize(runs)
            print(f"ramrl {kind} @ {grid}: {res[f'ramrl {kind} @ {grid}']['us_step']:.2f} us",
                  flush=True)
    for kind in () if args.scaling_only else ("rmax", "q-learning"):
        runs = [run_simple_rl(kind, 9, marble_maze_pits(), SR_EPISODES[kind], args.simple_rl_cap)
                for _ in range(args.repeats)]
        res[f"simple_rl {kind} @ pits9"] = summarize(runs)
        print(f"simple_rl {kind}: {res[f'simple_rl {kind} @ pits9']['us_step']:.1f} us",
              flush=True)
    out["per_step"] = res
    if not args.scaling_only:
        part_one_and_two(args, res, out)
    scaling(args, out)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, default=str)
    return 0


def part_one_and_two(args: argparse.Namespace, res: dict[str, Any], out: dict[str, Any]):
    runs = [run_simple_rl("rmax", 9, marble_maze_pits(), SR_EPISODES["rmax"],
                          args.simple_rl_cap, terminal_pits=False) for _ in range(args.repeats)]
    res["simple_rl rmax @ pits9-stock"] = summarize(runs)
    print(f"simple_rl rmax stock: {res['simple_rl rmax @ pits9-stock']['us_step']:.1f} us",
          flush=True)

    print("\n### 9x9: per step (median of repeats)\n")
    print("| learner | grid | episodes | steps | steps / episode | us / step | "
          "us / step, loop only | ms / episode (mean) | ms / episode (median) | "
          "goal rate, last 10% |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for key, s in res.items():
        who, grid = key.split(" @ ")
        cap = " (time cap)" if s["capped"] else ""
        print(f"| {who} | {grid} | {s['episodes']:,}{cap} | {s['steps']:,} | "
              f"{s['steps_per_episode']:,.0f} | {fmt_us(s['us_step'])} | "
              f"{fmt_us(s['us_step_loop'])} | {s['ms_episode']:.3f} | "
              f"{s['ms_episode_median']:.3f} | {s['goal_last10']:.2f} |")

    print("\n### Ratios (simple_rl us/step over ramrl us/step, same run)\n")
    print("| ramrl learner | grid | vs simple_rl | ratio (all) | ratio (loop only) | target "
          "| met (all / loop only) |")
    print("|---|---|---|---:|---:|---:|---|")
    ratios = {}
    for kind, peer, target in (("ram-rmax", "rmax", 300), ("rmax", "rmax", 300),
                               ("q-learning", "q-learning", 10)):
        peers = ("pits9", "pits9-stock") if peer == "rmax" else ("pits9",)
        for grid in ("pits9", "maze"):
            for pg in peers:
                ours = res[f"ramrl {kind} @ {grid}"]
                theirs = res[f"simple_rl {peer} @ {pg}"]["us_step"]
                ra, rl = theirs / ours["us_step"], theirs / ours["us_step_loop"]
                ratios[f"{kind} @ {grid} vs {peer} @ {pg}"] = (ra, rl)
                print(f"| {kind} | {grid} | {peer} @ {pg} | {ra:,.0f}x | {rl:,.0f}x | "
                      f"{target}x | {'yes' if ra >= target else 'NO'} / "
                      f"{'yes' if rl >= target else 'NO'} |")
    out["ratios"] = ratios

    # 2. compiled vs Gymnasium loop -------------------------------------------------------
    print("\n### Compiled loop vs the Gymnasium loop (marble maze, same episodes)\n")
    print("| learner | episodes | steps | us / step, Gymnasium loop | us / step, compiled | "
          "speed-up |")
    print("|---|---:|---:|---:|---:|---:|")
    loops = {}
    for kind in RAMRL_AGENTS:
        py = summarize([run_ramrl(kind, "maze", PY_EPISODES[kind], compiled=False)
                        for _ in range(args.repeats)])
        co = summarize([run_ramrl(kind, "maze", PY_EPISODES[kind], compiled=True)
                        for _ in range(args.repeats)])
        loops[kind] = {"python": py, "compiled": co}
        print(f"| {kind} | {py['episodes']} | {py['steps']:,} | {fmt_us(py['us_step'])} | "
              f"{fmt_us(co['us_step'])} | {py['us_step'] / co['us_step']:,.0f}x |", flush=True)
    out["loops"] = loops


def scaling(args: argparse.Namespace, out: dict[str, Any]) -> None:
    # 3. scaling --------------------------------------------------------------------------
    print(f"\n### Scaling: open N x N room, ~{args.budget:g} s per learner and size\n")
    print("| N | states | learner | loop | episodes | steps | goals | us / step | "
          "us / step, loop only | eval ms / episode |")
    print("|---:|---:|---|---|---:|---:|---:|---:|---:|---:|")
    scale = []
    for n in args.sizes:
        for who, kind in (("ramrl", "ram-rmax"), ("ramrl", "rmax"), ("ramrl", "q-learning"),
                          ("simple_rl", "rmax"), ("simple_rl", "q-learning")):
            fn = scaling_ramrl if who == "ramrl" else scaling_simple_rl
            try:
                s = fn(kind, n, args.budget)
            except Exception as exc:  # noqa: BLE001  (report it in the table, go on)
                print(f"| {n} | {n * n:,} | {who} {kind} | FAILED: {type(exc).__name__}: "
                      f"{exc} | | | | | | |", flush=True)
                scale.append({"n": n, "learner": f"{who} {kind}", "error": repr(exc)})
                continue
            s.update(n=n, learner=f"{who} {kind}")
            scale.append(s)
            loop = "" if s["us_step_loop"] is None else fmt_us(s["us_step_loop"])
            print(f"| {n} | {n * n:,} | {who} {kind} | {s['loop']} | {s['episodes']:,} | "
                  f"{s['steps']:,} | {s['goals']} | {fmt_us(s['us_step'])} | {loop} | "
                  f"{s['eval_ms']:.3f} |", flush=True)
    out["scaling"] = scale


if __name__ == "__main__":
    sys.exit(main())
