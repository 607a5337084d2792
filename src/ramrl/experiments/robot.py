"""The robot experiments: Figure 5 (RAM-Rmax vs Rmax) and the resolution study.

Leffler, Littman & Edmunds (AAAI 2007), section "Robotic Experiments", "Results": both
learners with M = 4 and gamma = 1 for 50 runs (each run starts with the robot "placed in
roughly the same place" and ends in a terminal state); also M = 1; and the remark that a
finer discretization helps the policy but hurts Rmax, while RAM-Rmax is unaffected apart
from planning cost. The paper had one real experiment; the simulation runs several seeds.

Each *unit* is one (agent, M, resolution, experiment) run of ``runs`` episodes on a fresh
:class:`ramrl.envs.robot.RobotNavigationEnv` with a fresh learner. Seeds: the root
``SeedSequence(root_seed)`` spawns one child per experiment; the child spawns the
environment's and the agent's seeds, so both learners of one experiment see the same
start-pose and noise streams' seed, and a unit's result does not depend on which other
units run or in which order. Units run in parallel with ``workers`` processes.

Files written in ``out_dir`` (each atomically):

* ``units/<unit>.parquet`` -- one per finished unit; an existing readable file is reused, so
  rerunning the same command resumes an interrupted run;
* ``config.json`` -- the parameters; a rerun with different parameters is refused;
* ``episodes.parquet`` and ``episodes.csv`` -- one row per episode with columns ``agent``
  (``ram-rmax`` / ``rmax``), ``experiment``, ``seed`` (the environment's reset seed),
  ``episode``, ``return``, ``steps``, ``outcome`` (``goal`` / ``boundary`` / ``truncated``),
  ``known_pairs``, ``pairs``, ``policy_value`` (exact value, on the true RAM, of the greedy
  policy after the episode -- lowest action among ties -- from the nominal start's state;
  NaN if that policy may not terminate), ``wall_time`` (seconds), ``resolution``
  (``"40x40x10"``), ``M``, plus ``explore_steps`` (steps whose (type, action) pair was still
  unknown when taken) and ``plan_seconds`` (time spent planning in the episode);
* ``trajectories.parquet`` -- the continuous poses of every step of every episode
  (``agent, M, resolution, experiment, episode, step, x, y, heading``), for Figure 1.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ramrl import _validate as v
from ramrl.errors import ResultsError, ValidationError

__all__ = [
    "DEFAULT_RESOLUTIONS",
    "RobotUnit",
    "check_figure5_claims",
    "check_resolution_claims",
    "reproduce_figure5",
    "reproduce_robot_resolution",
    "run_unit",
]

AGENTS = ("ram-rmax", "rmax")
#: The resolution study's grid, coarse to fine. The coarsest still moves a forward step on
#: cloth out of its cell (RobotNavigationEnv rejects coarser ones).
DEFAULT_RESOLUTIONS: tuple[tuple[int, int, int], ...] = (
    (15, 15, 8), (20, 20, 10), (30, 30, 10), (40, 40, 10), (60, 60, 16))


def _res_name(res: Sequence[int]) -> str:
    return "x".join(str(int(r)) for r in res)


@dataclass(frozen=True)
class RobotUnit:
    """One learner run of ``runs`` episodes.

    Attributes:
        agent: "ram-rmax" or "rmax".
        M: the knownness threshold.
        resolution: (nx, ny, n_heading).
        experiment: the experiment index (seed child).
        runs: episodes.
        root_seed: the root of the seed tree.
        gamma: discount (the paper: 1).
        max_steps: truncation limit per run.
        policy_value: compute the ``policy_value`` column (an exact evaluation per episode).
    """

    agent: str
    M: int
    resolution: tuple[int, int, int]
    experiment: int
    runs: int = 50
    root_seed: int = 2007
    gamma: float = 1.0
    max_steps: int = 1000
    policy_value: bool = True

    @property
    def name(self) -> str:
        """File stem of the unit."""
        return f"{self.agent}-M{self.M}-{_res_name(self.resolution)}-e{self.experiment:03d}"

    def seeds(self) -> tuple[int, int]:
        """(environment reset seed, agent seed) of this unit's experiment."""
        exp = np.random.SeedSequence(self.root_seed).spawn(self.experiment + 1)[-1]
        env_ss, agent_ss = exp.spawn(2)
        return int(env_ss.generate_state(1)[0]), int(agent_ss.generate_state(1)[0])


def _make_agent(unit: RobotUnit, env, seed: int):
    from ramrl.agents import RAMRmax, Rmax

    common = dict(r_max=env.r_max, M=unit.M, gamma=unit.gamma, seed=seed)
    if unit.agent == "ram-rmax":
        # The robot's outcome is what the motion capture measured (footnote 2), not a
        # match of eta: count info["outcome"].
        return RAMRmax.from_ram(env.ram_structure, outcome_source="info", **common)
    if unit.agent == "rmax":
        return Rmax.from_ram(env.ram_structure, **common)
    raise ValidationError(f"agent must be one of {AGENTS}, got {unit.agent!r}")


def _policy_value(env, Q: np.ndarray, start: int, gamma: float) -> float:
    from ramrl.planning import evaluate_policy, greedy

    ev = evaluate_policy(env.ram, greedy(Q), gamma=gamma, on_improper="flag")
    return float(ev.value[start]) if ev.proper[start] else float("nan")


def run_unit(unit: RobotUnit) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Run one unit; return (episode rows, trajectory rows). Pure: no files."""
    from ramrl.envs.robot import RobotNavigationEnv

    env = RobotNavigationEnv(resolution=unit.resolution, max_steps=unit.max_steps)
    env_seed, agent_seed = unit.seeds()
    agent = _make_agent(unit, env, agent_seed)
    kappa = agent.structure_.kappa
    start = int(env.discretize(np.array(env.room.start)))
    rows, traj = [], []
    for episode in range(unit.runs):
        t0 = time.perf_counter()
        plan0 = agent.plan_seconds_
        obs, info = env.reset(seed=env_seed if episode == 0 else None)
        agent.begin_episode(obs)
        ret, steps, explore, done = 0.0, 0, 0, False
        poses = [info["pose"]]
        while not done:
            action = agent.act(obs)
            explore += int(not agent.known_[kappa[obs], action])
            nxt, reward, terminated, truncated, info = env.step(action)
            agent.observe(obs, action, reward, nxt, terminated, truncated, info)
            ret += reward
            steps += 1
            poses.append(info["pose"])
            obs, done = nxt, terminated or truncated
        value = (_policy_value(env, agent.Q_, start, unit.gamma) if unit.policy_value
                 else float("nan"))
        rows.append({"agent": unit.agent, "experiment": unit.experiment, "seed": env_seed,
                     "episode": episode, "return": ret, "steps": steps,
                     "outcome": info["episode_outcome"], "known_pairs": agent.known_pairs_,
                     "pairs": agent.pairs_, "policy_value": value,
                     "wall_time": time.perf_counter() - t0,
                     "resolution": _res_name(unit.resolution), "M": unit.M,
                     "explore_steps": explore,
                     "plan_seconds": agent.plan_seconds_ - plan0})
        p = np.array(poses)
        traj.append(pd.DataFrame({
            "agent": unit.agent, "M": unit.M, "resolution": _res_name(unit.resolution),
            "experiment": unit.experiment, "episode": episode, "step": np.arange(len(p)),
            "x": p[:, 0], "y": p[:, 1], "heading": p[:, 2]}))
    return pd.DataFrame(rows), pd.concat(traj, ignore_index=True)


def _run_and_store(unit: RobotUnit, units_dir: str) -> str:
    from ramrl.experiments.storage import atomic_write_bytes

    episodes, traj = run_unit(unit)
    base = Path(units_dir) / unit.name
    atomic_write_bytes(base.with_suffix(".traj.parquet"), traj.to_parquet(index=False))
    # The episode file is written last: its presence marks the unit finished.
    atomic_write_bytes(base.with_suffix(".parquet"), episodes.to_parquet(index=False))
    return unit.name


def _load_unit(units_dir: Path, unit: RobotUnit) -> tuple[pd.DataFrame, pd.DataFrame] | None:
    ep, tr = units_dir / f"{unit.name}.parquet", units_dir / f"{unit.name}.traj.parquet"
    if not (ep.exists() and tr.exists()):
        return None
    try:
        episodes, traj = pd.read_parquet(ep), pd.read_parquet(tr)
    except Exception:  # a damaged file: redo the unit, keep the damaged one aside
        for f in (ep, tr):
            if f.exists():
                os.replace(f, f.with_name(f.name + ".damaged"))
        return None
    if len(episodes) != unit.runs or list(episodes["episode"]) != list(range(unit.runs)):
        os.replace(ep, ep.with_name(ep.name + ".damaged"))
        return None
    return episodes, traj


def _run_units(out_dir: str | os.PathLike, units: list[RobotUnit], config: dict[str, Any],
               workers: int, progress: bool) -> tuple[pd.DataFrame, pd.DataFrame]:
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    out = Path(out_dir)
    units_dir = out / "units"
    try:
        units_dir.mkdir(parents=True, exist_ok=True)
        probe = units_dir / ".write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ResultsError(f"output folder {out} is not writable: {exc}") from None
    cfg_path = out / "config.json"
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        if old != json.loads(json.dumps(config)):
            raise ResultsError(f"{out} holds results of another configuration ({cfg_path}); "
                               f"use a new --out folder or delete it")
    else:
        atomic_write_json(cfg_path, config)
    todo = [u for u in units if _load_unit(units_dir, u) is None]
    start = time.perf_counter()
    if todo:
        if workers > 1:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                futures = [pool.submit(_run_and_store, u, str(units_dir)) for u in todo]
                for i, f in enumerate(futures):
                    name = f.result()
                    if progress:
                        print(f"[{i + 1}/{len(todo)}] {name} "
                              f"({time.perf_counter() - start:.0f} s)", flush=True)
        else:
            for i, u in enumerate(todo):
                _run_and_store(u, str(units_dir))
                if progress:
                    print(f"[{i + 1}/{len(todo)}] {u.name} "
                          f"({time.perf_counter() - start:.0f} s)", flush=True)
    parts = [_load_unit(units_dir, u) for u in units]
    if any(p is None for p in parts):
        raise ResultsError(f"some units in {units_dir} could not be read back")
    episodes = pd.concat([p[0] for p in parts], ignore_index=True)  # type: ignore[index]
    traj = pd.concat([p[1] for p in parts], ignore_index=True)      # type: ignore[index]
    atomic_write_bytes(out / "episodes.parquet", episodes.to_parquet(index=False))
    atomic_write_bytes(out / "episodes.csv", episodes.to_csv(index=False).encode())
    atomic_write_bytes(out / "trajectories.parquet", traj.to_parquet(index=False))
    return episodes, traj


def _units(agents: Iterable[str], Ms: Iterable[int], resolutions: Iterable[Sequence[int]],
           experiments: int, **kw: Any) -> list[RobotUnit]:
    out = []
    for res in resolutions:
        for M in Ms:
            for agent in agents:
                if agent not in AGENTS:
                    raise ValidationError(f"agents must be among {AGENTS}, got {agent!r}")
                for e in range(experiments):
                    out.append(RobotUnit(agent, v.positive_int("M", M),
                                         tuple(int(r) for r in res), e, **kw))
    return out


def reproduce_figure5(out_dir: str | os.PathLike, *, experiments: int = 10, runs: int = 50,
                      Ms: Sequence[int] = (4, 1), resolution: Sequence[int] = (40, 40, 10),
                      root_seed: int = 2007, max_steps: int = 1000, workers: int = 1,
                      policy_value: bool = True, plots: bool = True,
                      progress: bool = False) -> dict[str, Any]:
    """Figure 5: RAM-Rmax vs Rmax, gamma = 1, M = 4 (and M = 1), ``runs`` runs per seed.

    Args:
        out_dir: results folder (see the module docstring for the files).
        experiments: independent seeds (the paper: 1 real experiment; default 10).
        runs: runs (episodes) per experiment (the paper: 50).
        Ms: knownness thresholds (the paper: 4, and 1 "did not visibly speed learning").
        resolution: (nx, ny, n_heading); default 40 x 40 x 10.
        root_seed: root of the seed tree.
        max_steps: truncation limit per run.
        workers: parallel processes.
        policy_value: compute the exact value of the greedy policy after every episode.
        plots: write the figures (Figure 5, known pairs, the path over the overhead image).
        progress: print a line per finished unit.

    Returns:
        dict with ``episodes`` (DataFrame), ``claims`` (see :func:`check_figure5_claims`),
        ``figures`` (paths) and ``seconds`` (wall time).
    """
    t0 = time.perf_counter()
    experiments = v.positive_int("experiments", experiments)
    runs = v.positive_int("runs", runs)
    kw = dict(runs=runs, root_seed=root_seed, gamma=1.0, max_steps=max_steps,
              policy_value=policy_value)
    units = _units(AGENTS, Ms, [resolution], experiments, **kw)
    config = {"study": "figure5", "experiments": experiments, "Ms": list(Ms),
              "resolution": list(resolution), **kw}
    episodes, traj = _run_units(out_dir, units, config, workers, progress)
    claims = check_figure5_claims(episodes, traj)
    from ramrl.experiments.storage import atomic_write_json

    atomic_write_json(Path(out_dir) / "claims.json", claims)
    figures: list[str] = []
    if plots:
        from ramrl.analysis.robot_plots import plot_figure5

        figures = plot_figure5(episodes, traj, out_dir, resolution=tuple(resolution))
    return {"episodes": episodes, "claims": claims, "figures": figures,
            "seconds": time.perf_counter() - t0}


def reproduce_robot_resolution(out_dir: str | os.PathLike, *,
                               resolutions: Sequence[Sequence[int]] = DEFAULT_RESOLUTIONS,
                               experiments: int = 3, runs: int = 50, M: int = 4,
                               root_seed: int = 2007, max_steps: int = 1000,
                               workers: int = 1, policy_value: bool = False,
                               plots: bool = True, progress: bool = False) -> dict[str, Any]:
    """The resolution study: both learners at several resolutions, coarse to fine.

    ``policy_value`` is off by default here: at 60 x 60 x 16 (57,601 states) the exact
    evaluation after every episode costs more than the learning; the column is then NaN.

    Returns:
        dict with ``episodes``, ``summary`` (per learner and resolution: states, exploring
        steps over the runs, return of the last 10 runs, planning seconds), ``claims``,
        ``figures``, ``seconds``.
    """
    t0 = time.perf_counter()
    kw = dict(runs=v.positive_int("runs", runs), root_seed=root_seed, gamma=1.0,
              max_steps=max_steps, policy_value=policy_value)
    units = _units(AGENTS, [M], resolutions, v.positive_int("experiments", experiments), **kw)
    config = {"study": "robot-resolution", "experiments": experiments, "M": M,
              "resolutions": [list(r) for r in resolutions], **kw}
    episodes, _ = _run_units(out_dir, units, config, workers, progress)
    summary = resolution_summary(episodes)
    claims = check_resolution_claims(summary)
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    atomic_write_bytes(Path(out_dir) / "summary.csv", summary.to_csv(index=False).encode())
    atomic_write_json(Path(out_dir) / "claims.json", claims)
    figures: list[str] = []
    if plots:
        from ramrl.analysis.robot_plots import plot_resolution

        figures = plot_resolution(summary, out_dir)
    return {"episodes": episodes, "summary": summary, "claims": claims, "figures": figures,
            "seconds": time.perf_counter() - t0}


# ---------------------------------------------------------------------------------------
# The paper's claims, checked on stored data
# ---------------------------------------------------------------------------------------


def _path_deviation(traj: pd.DataFrame, agent: str, M: int, first: int) -> list[float]:
    """Per (experiment, run >= first): mean distance (m) of the run's poses to the last
    run's path of the same experiment."""
    out = []
    sel = traj[(traj.agent == agent) & (traj.M == M)]
    for _, g in sel.groupby("experiment"):
        last = g[g.episode == g.episode.max()][["x", "y"]].to_numpy()
        for ep, run in g[g.episode >= first].groupby("episode"):
            if ep == g.episode.max():
                continue
            pts = run[["x", "y"]].to_numpy()
            d = np.sqrt(((pts[:, None, :] - last[None, :, :]) ** 2).sum(-1)).min(axis=1)
            out.append(float(d.mean()))
    return out


def check_figure5_claims(episodes: pd.DataFrame, traj: pd.DataFrame | None = None,
                         M: int = 4) -> dict[str, Any]:
    """The paper's Figure 5 claims, measured on the stored episodes.

    Each entry has ``paper`` (the claim), ``measured`` and ``holds`` (bool).
    """
    ep = episodes[episodes.M == M]
    ram, rmax = ep[ep.agent == "ram-rmax"], ep[ep.agent == "rmax"]
    last = int(ep.episode.max())
    out: dict[str, Any] = {}
    first = ram[ram.episode == 0]
    frac_first = float((first.known_pairs == first.pairs).mean())
    out["ram_rmax_explored_in_first_run"] = {
        "paper": "after the first run, all actions had been explored M times in both types",
        "measured": f"all pairs known after run 1 in {frac_first:.0%} of experiments",
        "holds": frac_first >= 0.9}
    second = ram[ram.episode == min(1, last)]
    frac_second = float((second.known_pairs == second.pairs).mean())
    out["ram_rmax_explored_by_second_run"] = {
        "paper": "(ours) exploration over within the first two runs",
        "measured": f"all pairs known after run 2 in {frac_second:.0%} of experiments",
        "holds": frac_second >= 0.9}
    end = rmax[rmax.episode == last]
    frac_known = float((end.known_pairs / end.pairs).mean())
    out["rmax_still_exploring"] = {
        "paper": "Rmax held r_max for the majority of state-action pairs after 50 runs",
        "measured": f"Rmax knows {frac_known:.2%} of its pairs after {last + 1} runs",
        "holds": frac_known < 0.5}
    cum = ep.groupby(["agent", "experiment"])["return"].sum().unstack(0)
    wins = float((cum["ram-rmax"] > cum["rmax"]).mean())
    out["ram_rmax_more_reward"] = {
        "paper": "RAM-Rmax's cumulative reward rises rapidly; Rmax's does not",
        "measured": (f"cumulative reward after {last + 1} runs: RAM-Rmax "
                     f"{cum['ram-rmax'].mean():.1f}, Rmax {cum['rmax'].mean():.1f} (mean); "
                     f"RAM-Rmax ahead in {wins:.0%} of experiments"),
        "holds": wins == 1.0}
    if traj is not None and last >= 5:
        dev = np.array(_path_deviation(traj, "ram-rmax", M, 4))
        step = 0.09   # one forward step on wood
        varied = float((dev > step).mean()) if dev.size else float("nan")
        out["ram_rmax_path_stable_from_run_5"] = {
            "paper": "from run 5 on, the path taken seldom varied",
            "measured": (f"runs 5..{last} whose poses lie on average more than one forward "
                         f"step (9 cm) from the last run's path: {varied:.0%}; median mean "
                         f"distance {np.median(dev) * 100:.1f} cm"),
            "holds": bool(varied < 0.2)}
    if 1 in set(episodes.M) and M != 1:
        for agent in AGENTS:
            sub = episodes[episodes.agent == agent]
            c = sub.groupby(["M", "experiment"])["return"].sum().groupby("M").mean()
            if 1 in c.index and M in c.index:
                out[f"{agent}_M1_not_faster"] = {
                    "paper": "setting M = 1 did not visibly speed the learning process",
                    "measured": (f"{agent}: mean cumulative reward M = 1: {c[1]:.1f}, "
                                 f"M = {M}: {c[M]:.1f}"),
                    "holds": bool(c[1] <= c[M] + 0.05 * (last + 1))}
    return out


def resolution_summary(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per learner and resolution: exploring steps and reward over the runs (mean of seeds)."""
    last = int(episodes.episode.max())
    g = episodes.groupby(["agent", "resolution", "experiment"])
    per = pd.DataFrame({
        "explore_steps": g["explore_steps"].sum(),
        "steps": g["steps"].sum(),
        "cumulative_return": g["return"].sum(),
        "final_return": g.apply(lambda d: d[d.episode > last - 10]["return"].mean(),
                                include_groups=False),
        "known_fraction": g.apply(lambda d: (d.known_pairs / d.pairs).iloc[-1],
                                  include_groups=False),
        "plan_seconds": g["plan_seconds"].sum(),
        "pairs": g["pairs"].last(),
    }).reset_index()
    out = per.groupby(["agent", "resolution"]).agg(
        explore_steps=("explore_steps", "mean"), explore_steps_sd=("explore_steps", "std"),
        steps=("steps", "mean"), cumulative_return=("cumulative_return", "mean"),
        final_return=("final_return", "mean"), known_fraction=("known_fraction", "mean"),
        plan_seconds=("plan_seconds", "mean"), pairs=("pairs", "first"),
        experiments=("experiment", "count")).reset_index()
    out["states"] = out.resolution.map(lambda r: int(np.prod([int(x) for x in r.split("x")])))
    return out.sort_values(["agent", "states"]).reset_index(drop=True)


def check_resolution_claims(summary: pd.DataFrame) -> dict[str, Any]:
    """The paper's resolution remark, measured on a :func:`resolution_summary`."""
    out: dict[str, Any] = {}
    ram = summary[summary.agent == "ram-rmax"].sort_values("states")
    rmax = summary[summary.agent == "rmax"].sort_values("states")
    out["ram_rmax_exploration_flat"] = {
        "paper": "RAM-Rmax's exploration time depends on the number of types: unaffected",
        "measured": "exploring steps by resolution: " + ", ".join(
            f"{r} {e:.0f}" for r, e in zip(ram.resolution, ram.explore_steps, strict=True)),
        "holds": bool(ram.explore_steps.max() <= 2 * max(ram.explore_steps.min(), 1))}
    out["rmax_exploration_grows"] = {
        "paper": "increasing the resolution had a very negative impact on Rmax",
        "measured": "Rmax known fraction after the runs: " + ", ".join(
            f"{r} {k:.1%}" for r, k in zip(rmax.resolution, rmax.known_fraction, strict=True)),
        "holds": bool(np.all(np.diff(rmax.known_fraction.to_numpy()) <= 0.01))}
    out["ram_rmax_planning_cost_grows"] = {
        "paper": "RAM-Rmax is affected only through the cost of solving the model",
        "measured": "RAM-Rmax planning seconds per experiment: " + ", ".join(
            f"{r} {s:.1f}" for r, s in zip(ram.resolution, ram.plan_seconds, strict=True)),
        "holds": bool(ram.plan_seconds.iloc[-1] > ram.plan_seconds.iloc[0])}
    return out


def config_dict(unit: RobotUnit) -> dict[str, Any]:
    """A unit's parameters as a plain dict."""
    return asdict(unit)
