"""The robot studies' shared machinery: units, seeds, storage and the claims report.

The two studies are :mod:`ramrl.studies.figure5` and :mod:`ramrl.studies.robot_resolution`.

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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

import click
import numpy as np
import pandas as pd

from ramrl import _validate as v
from ramrl.errors import ResultsError, ValidationError

__all__ = ["AGENTS", "DEFAULT_RESOLUTIONS", "RobotUnit", "config_dict", "run_unit"]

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
    resolution: tuple[int, ...]  # three ints; RobotNavigationEnv checks the length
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


def _run_job(job: tuple[RobotUnit, str]) -> str:
    return _run_and_store(*job)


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


def _check_units(units: list[RobotUnit]) -> None:
    """Build each distinct environment of ``units`` once (a cheap model), so that a unit that
    cannot run (e.g. a resolution too coarse) fails before any file is written."""
    from ramrl.envs.robot import RobotNavigationEnv

    for resolution, max_steps in sorted({(u.resolution, u.max_steps) for u in units}):
        RobotNavigationEnv(resolution=resolution, max_steps=max_steps, model_samples=64)


def _run_units(out_dir: str | os.PathLike, units: list[RobotUnit], config: dict[str, Any],
               workers: int, progress: bool) -> tuple[pd.DataFrame, pd.DataFrame]:
    from ramrl.experiments.backends import check_workers, run_in_pool
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    # Everything is checked before the folder or its config.json is written, so a refused
    # command leaves no trace that would refuse the next, valid one.
    workers = check_workers(workers)
    _check_units(units)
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
    # The engine's pool, with min(workers, units to run) processes (inline for one).
    jobs = [(u, str(units_dir)) for u in todo]
    for i, (_, name) in enumerate(run_in_pool(_run_job, jobs, workers)):
        if progress:
            print(f"[{i + 1}/{len(todo)}] {name} ({time.perf_counter() - start:.0f} s)",
                  flush=True)
    loaded = [_load_unit(units_dir, u) for u in units]
    if any(p is None for p in loaded):
        raise ResultsError(f"some units in {units_dir} could not be read back")
    # cast: the check above raised if any unit is None.
    parts = cast("list[tuple[pd.DataFrame, pd.DataFrame]]", loaded)
    episodes = pd.concat([p[0] for p in parts], ignore_index=True)
    traj = pd.concat([p[1] for p in parts], ignore_index=True)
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


def config_dict(unit: RobotUnit) -> dict[str, Any]:
    """A unit's parameters as a plain dict."""
    return asdict(unit)


def parse_resolution(text: str) -> tuple[int, int, int]:
    try:
        parts = tuple(int(p) for p in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected NXxNYxNH, e.g. 40x40x10, got {text!r}") from None
    if len(parts) != 3:
        raise click.BadParameter(f"expected NXxNYxNH, e.g. 40x40x10, got {text!r}")
    return parts


def report_claims(result: dict, strict: bool) -> None:
    failed = 0
    for name, claim in result["claims"].items():
        mark = "ok  " if claim["holds"] else "FAIL"
        failed += not claim["holds"]
        click.echo(f"[{mark}] {name}\n       paper:    {claim['paper']}\n"
                   f"       measured: {claim['measured']}")
    for path in result["figures"]:
        click.echo(f"wrote {path}")
    click.echo(f"done in {result['seconds']:.0f} s")
    if strict and failed:
        raise click.ClickException(f"{failed} claim(s) do not hold")


_LABEL = {"ram-rmax": "RAM-Rmax", "rmax": "Rmax"}


_COLOUR = {"ram-rmax": "tab:blue", "rmax": "tab:red"}


_STYLE = {4: "-", 1: "--"}


def _curves(episodes: pd.DataFrame, column: str, cumulative: bool):
    for (agent, M), g in episodes.groupby(["agent", "M"]):
        table = g.pivot(index="episode", columns="experiment", values=column).sort_index()
        if cumulative:
            table = table.cumsum()
        yield agent, int(M), table
