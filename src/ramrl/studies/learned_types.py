"""Learned types: MetRAMRmax vs RAM-Rmax with kappa given vs Rmax on the ice maze (issue 13).

The paper's future work (learning the types) done as in Diuk, Li & Leffler (ICML 2009),
measured on ``marble_maze_ice`` (the marble maze with an ice region, docs/layouts.md): a
cell's type is (wall pattern, surface); eta reveals the walls, the surface must be learned
from candidate features (:meth:`ramrl.envs.Layout.features`: ``surface`` and the four named
distractors ``row_parity``, ``col_parity``, ``next_to_pit``, ``goal_distance``, then seeded
noise bits). Parts, each a set of *units* (one learner, one seed, its runs), stored one file
per unit under ``units/`` so that an interrupted run resumes:

* **main**: F = 5 (surface + four distractors), D = 1; MetRAMRmax, RAM-Rmax (kappa given:
  walls and surface) and Rmax, M = 5, gamma = 1, ``experiments`` seeds x ``runs`` runs
  (default 10 x 500), the same environment seed for the three learners of one experiment.
  Written as ``episodes.parquet`` / ``.csv`` in Figure 4's columns (plus the type
  learner's diagnostics) and plotted like Figure 4.
* **identification**: MetRAMRmax alone on ``id_seeds`` seeds (default 50; the first
  ``experiments`` are the main part's): is the best surviving hypothesis {surface} at the
  last run?
* **F sweep**: F = 2, 4, 8, 16 (the first F features), D = 1; **D sweep**: D = 1, 2, 3 at
  F = 5. ``sweep_seeds`` seeds (default 5) x ``runs``. Runs to the elbow and seconds per
  step, against the number of hypotheses H, with a fitted curve.

Two elbows are reported. Figure 4's (:func:`ramrl.studies.figure4.elbow`, unchanged): the
first run after which the greedy policy's exact value stays >= 0.9 V*(start); it is
undefined for a learner that ends below 0.9 V*, as RAM-Rmax with kappa given does in most
ice-maze experiments. The target "median elbow <= 2x RAM-Rmax's" is therefore checked on
:func:`elbow_own`, the first run after which the value never falls more than 0.1 V* below
the learner's own final value (always defined), read beside the cumulative-reward target.
The targets of the issue are checked in ``summary.json`` / ``summary.md``, each marked met
or not.

* **robot**: MetRAMRmax (D = 1, the robot's 8 candidate features
  :attr:`ramrl.envs.robot.RobotNavigationEnv.features`, the test on
  :func:`robot_outcome_groups`) vs RAM-Rmax with kappa given (the robot's own types) and
  Rmax (both Figure 5's unit, :func:`ramrl.studies._robot.run_unit`) on
  ``RobotNavigationEnv`` at Figure 5's settings: M = 4, gamma = 1, ``robot_runs`` runs
  (default 50), ``robot_experiments`` seeds (default 10), 40 x 40 x 10, Figure 5's root
  seed 2007 (both learners of an experiment face the same seeds). MetRAMRmax counts the
  measured outcome (``info["outcome"]``) like Figure 5's RAM-Rmax. Per run: the best
  hypothesis, the survivors and whether the best determines the surface
  (:func:`determining_sets`). Written as ``robot_episodes.parquet`` / ``.csv``; the summary
  gives the chosen set per experiment, the run at which it settled (first run after which
  the best hypothesis always determines the surface) and the cumulative reward beside
  RAM-Rmax's.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from ramrl._click import (
    MAX_EXPERIMENTS,
    MAX_RUNS,
    MAX_SEED,
    MAX_WORKERS,
    BoundedInt,
    RamrlCommand,
)
from ramrl._click import ROBOT_RESOLUTION as ROBOT_RESOLUTION_TYPE
from ramrl._json import jsonable

# The robot part's helpers (ROBOT_TARGETS, determining_sets, summarize_robot) are module
# names but not in __all__: the API page (docs/api) lists the members it renders.
__all__ = ["TARGETS", "LTUnit", "command", "elbow_own", "learned_types_units",
           "reproduce_learned_types", "robot_outcome_groups", "run_unit", "settle",
           "summarize"]

ENV_ID = "ramrl/MarbleMazeIce-v0"
#: The issue's targets (issue 13, "Targets").
TARGETS = {
    "elbow_ratio_max": 2.0,            # median elbow of MetRAMRmax <= 2 x RAM-Rmax's
    "cumulative_ratio_min": 0.8,       # cumulative reward after 500 runs >= 80% of RAM-Rmax's
    "identified_min_fraction": 48 / 50,
    "cost_ratio_max": 10.0,            # seconds per step <= 10 x RAM-Rmax's
}
_NAMED = 5          # surface + the four named distractors
_ROBOT_F = 8        # the robot's candidate features (RobotNavigationEnv.features)


@dataclass(frozen=True)
class LTUnit:
    """One learner on one seed: ``part`` main / id / F / D."""

    part: str
    agent: str
    experiment: int
    F: int
    D: int
    runs: int
    root_seed: int
    compiled: bool | None = None
    resolution: tuple[int, ...] | None = None   # the robot part's (nx, ny, n_heading)

    @property
    def name(self) -> str:
        """The unit's file stem."""
        loop = "" if self.compiled is None else ("-compiled" if self.compiled else "-python")
        res = "" if self.resolution is None else "-" + "x".join(map(str, self.resolution))
        return (f"{self.part}-{self.agent}{loop}-F{self.F}-D{self.D}{res}-r{self.runs}"
                f"-e{self.experiment:03d}")

    def seeds(self) -> tuple[int, np.random.SeedSequence]:
        """(environment seed, agent seed sequence): the environment's stream depends only
        on the experiment, so the learners of one experiment face the same seed."""
        exp = np.random.SeedSequence([self.root_seed, self.experiment])
        env_ss, agent_ss = exp.spawn(2)
        agents = ("met-ram-rmax", "ram-rmax", "rmax")
        child = agent_ss.spawn(len(agents))[agents.index(self.agent)]
        return int(env_ss.generate_state(1)[0]), child


def _env(F: int):
    import gymnasium as gym

    import ramrl.envs  # noqa: F401

    return gym.make(ENV_ID, noise_features=max(0, F - _NAMED), feature_seed=0)


def run_unit(unit: LTUnit) -> pd.DataFrame:
    """Run one unit: one row per run, Figure 4's columns plus ``survivors``,
    ``best_hypothesis`` and ``fallback`` (the type learner's; empty for the others)."""
    from ramrl.experiments.runner import run_episodes

    if unit.part == "robot":
        return _robot_unit(unit)
    env = _env(unit.F)
    if unit.part == "cost":
        return _cost_unit(unit, env)
    env_seed, agent_ss = unit.seeds()
    agent = _make(unit, env, np.random.default_rng(agent_ss))
    diag: list[dict[str, Any]] = []

    def on_episode(_e: int) -> None:
        if unit.agent == "met-ram-rmax":
            best = agent.best_hypothesis_
            diag.append({"survivors": int(agent.survivors_.sum()),
                         "best_hypothesis": "+".join(agent.hypothesis_names(best))
                         if best >= 0 else "(fallback)",
                         "fallback": bool(agent.fallback_)})
        else:
            diag.append({"survivors": None, "best_hypothesis": None, "fallback": None})

    rows = run_episodes(env, agent, unit.runs, env_seed=env_seed, compiled=unit.compiled,
                        on_episode=on_episode)
    frame = pd.DataFrame(rows)
    frame = pd.concat([frame, pd.DataFrame(diag)], axis=1)
    frame.insert(0, "agent", unit.agent)
    frame.insert(1, "experiment", unit.experiment)
    frame.insert(2, "seed", np.full(len(frame), env_seed, dtype=np.uint64))
    for key in ("known_pairs", "pairs"):
        frame[key] = frame[key].astype("Int64")
    frame["survivors"] = frame["survivors"].astype("Int64")
    frame["fallback"] = frame["fallback"].astype("boolean")
    frame["best_hypothesis"] = frame["best_hypothesis"].astype("string")
    for key, val in (("part", unit.part), ("F", unit.F), ("D", unit.D)):
        frame[key] = val
    return frame


def _make(unit: LTUnit, env: Any, rng: np.random.Generator) -> Any:
    from ramrl.envs.wrappers import get_features
    from ramrl.experiments.runner import make_agent

    ram = env.unwrapped.ram
    params: dict[str, Any] = {"r_max": 1.0, "M": 5, "gamma": 1.0}
    if unit.agent == "met-ram-rmax":
        from ramrl.agents import MetRAMRmax

        feats, names = get_features(env)
        return MetRAMRmax.from_ram(ram, feats[:, :unit.F], names[:unit.F], D=unit.D,
                                   seed=rng, **params)
    return make_agent(unit.agent, ram, params, rng)


def _cost_unit(unit: LTUnit, env: Any) -> pd.DataFrame:
    """Seconds per step of act + env.step + observe only (no policy evaluation): the
    Python loop for both learners, or RAM-Rmax's compiled loop (``compiled=True``)."""
    from ramrl.experiments.runner import _compiled_episode

    env_seed, agent_ss = unit.seeds()
    agent = _make(unit, env, np.random.default_rng(agent_ss))
    base = env.unwrapped
    rows = []
    for episode in range(unit.runs):
        obs, _ = env.reset(seed=env_seed if episode == 0 else None)
        agent.begin_episode(obs)
        t0 = time.perf_counter()
        if unit.compiled:
            ret, steps, _last = _compiled_episode(base, agent, int(obs), 10**9)
        else:
            ret, steps, done = 0.0, 0, False
            while not done:
                a = agent.act(obs)
                obs2, r, term, trunc, info = env.step(a)
                agent.observe(obs, a, r, obs2, term, trunc, info)
                obs, done, ret, steps = obs2, term or trunc, ret + r, steps + 1
        rows.append({"agent": unit.agent, "experiment": unit.experiment, "episode": episode,
                     "return": float(ret), "steps": int(steps),
                     "wall_time": time.perf_counter() - t0, "part": unit.part,
                     "F": unit.F, "D": unit.D, "policy_value": float("nan")})
    return pd.DataFrame(rows)


# -- the robot part ----------------------------------------------------------------------
#: Figure 5's settings (ramrl.studies.figure5): M = 4, gamma = 1, 50 runs, 40 x 40 x 10,
#: root seed 2007, so that the RAM-Rmax units are Figure 5's own.
ROBOT_M = 4
ROBOT_ROOT_SEED = 2007
ROBOT_RESOLUTION = (40, 40, 10)
#: ``--quick``'s robot grid: the coarsest the robot accepts (ramrl.studies._robot).
QUICK_ROBOT_RESOLUTION = (15, 15, 8)
#: Robot targets (issue 13): the surface (or a set that determines it) settled within
#: 5 runs in >= 9 of 10 experiments; cumulative reward within 20% of RAM-Rmax's.
ROBOT_TARGETS = {"settle_runs_max": 5, "settled_min_fraction": 9 / 10,
                 "cumulative_rel_diff_max": 0.2}


def _robot_met_class() -> Any:
    """MetRAMRmax counting the outcome the robot measured (``info["outcome"]``), as
    Figure 5's RAM-Rmax does (``outcome_source="info"``): the robot's eta maps motions from
    the cell *centre* and the true pose is elsewhere in its cell, so the eta match of
    :meth:`MetRAMRmax._matching_outcomes` can find no outcome (the agent then raises) or
    wrong ones. Only that lookup is changed."""
    from ramrl import _validate as v
    from ramrl.agents import MetRAMRmax
    from ramrl.errors import ValidationError

    class RobotMetRAMRmax(MetRAMRmax):
        def _matching_outcomes(self, s: int, a: int, s2: int,
                               info: dict | None) -> np.ndarray:
            if not info or "outcome" not in info:
                raise ValidationError("this learner counts info['outcome'] (the robot's)")
            o = v.index("info['outcome']", info["outcome"], self._eta.shape[1],
                        error=ValidationError)
            match = np.zeros(self._eta.shape[1], dtype=bool)
            match[o] = True
            return match

    return RobotMetRAMRmax



#: Test groups of the robot's outcomes (:func:`robot_outcome_groups`).
ROBOT_OUTCOME_GROUPS = 3


def robot_outcome_groups(env: Any, groups: int = ROBOT_OUTCOME_GROUPS) -> np.ndarray:
    """(l,) int: the robot's outcomes cut into ``groups`` test groups of (nearly) equal
    size by their *progress*, |along| / forward_step + |turn| / turn_step: how much of a
    nominal (wood) step the outcome's motion completes. Built from the outcome set and
    the robot's nominal step sizes only (no t, no samples). The surfaces differ in speed
    (cloth slows forward and turning motions), so this one number carries what tells
    them apart: in the true model the wood-cloth L1 distance of the grouped outcome
    distributions is 1.57, 1.58, 1.60 (turn-left, turn-right, forward) with 3 groups
    against 1.57, 1.58, 1.79 over the 58 outcomes (docs/learned-types.md)."""
    from ramrl.errors import ValidationError

    if isinstance(groups, bool) or not isinstance(groups, int) or groups < 1:
        raise ValidationError(f"groups must be an integer >= 1, got {groups!r}")
    motion = np.asarray(env.outcomes.motion, dtype=float)
    p = env.params
    progress = np.abs(motion[:, 0]) / p.forward_step + np.abs(motion[:, 2]) / p.turn_step
    order = np.argsort(progress, kind="stable")
    out = np.empty(motion.shape[0], dtype=np.int64)
    out[order] = np.arange(motion.shape[0]) * min(groups, motion.shape[0]) // motion.shape[0]
    return out


def determining_sets(features: np.ndarray, names: Sequence[str], kappa: np.ndarray,
                     live: np.ndarray, D: int = 1) -> dict[str, bool]:
    """For each feature subset S with |S| <= D (named ``a+b``, ``""`` for the empty set):
    does S determine the true type on the non-terminal states (``live``), i.e. is kappa a
    function of the features in S there? On the robot, kappa of a live state is its
    surface, so these are "the surface label or a set that determines it"."""
    import itertools

    out = {}
    f, k = np.asarray(features)[live], np.asarray(kappa)[live]
    for d in range(D + 1):
        for S in itertools.combinations(range(f.shape[1]), d):
            key = "+".join(names[i] for i in S)
            if not S:
                out[key] = bool(np.unique(k).size <= 1)
                continue
            rows = np.column_stack([f[:, list(S)], k])
            groups = np.unique(f[:, list(S)], axis=0).shape[0]
            out[key] = bool(np.unique(rows, axis=0).shape[0] == groups)
    return out


def _robot_unit(unit: LTUnit) -> pd.DataFrame:
    """One robot unit: RAM-Rmax with kappa given is Figure 5's own unit
    (:func:`ramrl.studies._robot.run_unit`); MetRAMRmax (D = unit.D, the robot's candidate
    features) runs the same loop on the same seeds and records, after every run, the best
    hypothesis, the survivors and whether the best one determines the surface."""
    from ramrl.envs.robot import RobotNavigationEnv
    from ramrl.studies import _robot

    assert unit.resolution is not None
    ru = _robot.RobotUnit("ram-rmax", ROBOT_M, tuple(unit.resolution), unit.experiment,
                          runs=unit.runs, root_seed=unit.root_seed, gamma=1.0)
    if unit.agent in ("ram-rmax", "rmax"):
        ru = _robot.RobotUnit(unit.agent, ROBOT_M, tuple(unit.resolution), unit.experiment,
                              runs=unit.runs, root_seed=unit.root_seed, gamma=1.0)
        frame = _robot.run_unit(ru)[0]
        for key in ("survivors", "best_hypothesis", "surviving", "best_determines_surface",
                    "fallback"):
            frame[key] = None
    else:
        env = RobotNavigationEnv(resolution=ru.resolution, max_steps=ru.max_steps)
        env_seed, agent_seed = ru.seeds()
        feats, names = env.features, env.feature_names
        ram = env.ram
        live = ~ram.terminal[ram.kappa]
        det = determining_sets(feats, names, ram.kappa, live, unit.D)
        cls = _robot_met_class()
        agent = cls.from_ram(env.ram_structure, feats, names, r_max=env.r_max, M=ROBOT_M,
                             D=unit.D, gamma=1.0, seed=agent_seed,
                             outcome_groups=robot_outcome_groups(env))
        start = int(env.discretize(np.array(env.room.start)))
        rows = []
        for episode in range(unit.runs):
            t0 = time.perf_counter()
            plan0 = agent.plan_seconds_
            obs, info = env.reset(seed=env_seed if episode == 0 else None)
            agent.begin_episode(obs)
            ret, steps, explore, done = 0.0, 0, 0, False
            while not done:
                action = agent.act(obs)
                explore += int(not agent.known_join_[agent.kappa_join_[obs], action])
                nxt, reward, terminated, truncated, info = env.step(action)
                agent.observe(obs, action, reward, nxt, terminated, truncated, info)
                ret += reward
                steps += 1
                obs, done = nxt, terminated or truncated
            best = agent.best_hypothesis_
            best_name = "+".join(agent.hypothesis_names(best)) if best >= 0 else "(fallback)"
            alive = np.flatnonzero(agent.survivors_)
            rows.append({
                "agent": unit.agent, "experiment": unit.experiment, "seed": env_seed,
                "episode": episode, "return": ret, "steps": steps,
                "outcome": info["episode_outcome"], "known_pairs": agent.known_pairs_,
                "pairs": agent.pairs_,
                "policy_value": _robot._policy_value(env, agent.Q_, start, 1.0),
                "wall_time": time.perf_counter() - t0,
                "resolution": _robot._res_name(ru.resolution), "M": ROBOT_M,
                "explore_steps": explore, "plan_seconds": agent.plan_seconds_ - plan0,
                "survivors": int(alive.size), "best_hypothesis": best_name,
                "surviving": "|".join("+".join(agent.hypothesis_names(h)) or "{}"
                                      for h in alive),
                "best_determines_surface": bool(det.get(best_name, False)),
                "fallback": bool(agent.fallback_)})
        frame = pd.DataFrame(rows)
    frame["survivors"] = frame["survivors"].astype("Int64")
    frame["best_determines_surface"] = frame["best_determines_surface"].astype("boolean")
    frame["fallback"] = frame["fallback"].astype("boolean")
    for key in ("best_hypothesis", "surviving"):
        frame[key] = frame[key].astype("string")
    for key, val in (("part", unit.part), ("F", unit.F), ("D", unit.D)):
        frame[key] = val
    return frame


def _settled_run(flags: Sequence[bool]) -> int | None:
    """The first 1-based run after which every run's flag is True (None if the last is
    False)."""
    ok = np.asarray(flags, dtype=bool)
    if not ok.size or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return int(bad[-1] + 2) if bad.size else 1


def summarize_robot(table: pd.DataFrame) -> dict[str, Any]:
    """The robot part's numbers and its two targets, each marked met or not with why."""
    out: dict[str, Any] = {}
    met = table[table.agent == "met-ram-rmax"]
    ram = table[table.agent == "ram-rmax"]
    rmax = table[table.agent == "rmax"]
    if not len(met):
        return out
    per: list[dict[str, Any]] = []
    for e, g in met.groupby("experiment", sort=True):
        g = g.sort_values("episode")
        last = g.iloc[-1]
        per.append({"experiment": int(e), "chosen": str(last.best_hypothesis),
                    "chosen_determines_surface": bool(last.best_determines_surface),
                    "survivors_at_end": ", ".join(str(last.surviving).split("|")),
                    "settled_run": _settled_run(g.best_determines_surface.tolist()),
                    "best_per_run": [str(b) for b in g.best_hypothesis]})
    n = len(per)
    k = int(ROBOT_TARGETS["settle_runs_max"])
    within = sum(1 for p in per if p["settled_run"] is not None and p["settled_run"] <= k)
    need = ROBOT_TARGETS["settled_min_fraction"] * n
    late = [p["settled_run"] for p in per
            if not (p["settled_run"] is not None and p["settled_run"] <= k)]
    runs = int(met.episode.max()) + 1
    res = str(met.resolution.iloc[0])
    out["experiments"] = per
    out["resolution"], out["runs"] = res, runs
    out["settled_within"] = {
        "experiments": n, "settled_within_5": within, "target": f">= {need:g} of {n}",
        "met": bool(within >= need),
        "why": (f"{within} of {n} experiments have a best hypothesis that determines the "
                f"surface from run {k} on or earlier"
                + ("" if within >= need else
                   f"; the others settle at runs "
                   f"{', '.join(map(_fmt, late)) if any(x is not None for x in late) else 'never'}"
                   f" (never: the last run's best does not determine it)"))}

    def cum(df: pd.DataFrame) -> pd.Series:
        return df.groupby("experiment")["return"].sum()

    mc = cum(met)
    out["cumulative_reward"] = {"met_ram_rmax": {"mean": float(mc.mean()),
                                                 "min": float(mc.min()),
                                                 "max": float(mc.max())}}
    if len(ram):
        rc = cum(ram)
        rm, mm = float(rc.mean()), float(mc.mean())
        rel = (mm - rm) / abs(rm) if rm != 0 else None
        lim = ROBOT_TARGETS["cumulative_rel_diff_max"]
        ok = rel is not None and rel >= -lim
        out["cumulative_reward"].update({
            "ram_rmax": {"mean": rm, "min": float(rc.min()), "max": float(rc.max())},
            "relative_difference": rel, "ratio": mm / rm if rm != 0 else None,
            "target": f"not worse than RAM-Rmax's by more than {lim:.0%} of |RAM-Rmax's|",
            "met": bool(ok),
            "why": ("RAM-Rmax's mean cumulative reward is 0" if rel is None else
                    f"MetRAMRmax {mm:.2f} vs RAM-Rmax {rm:.2f}: {rel:+.1%}"
                    + ("" if ok else f", beyond -{lim:.0%}"))})
        out["known_pairs_final"] = {
            "met_ram_rmax": float(met[met.episode == runs - 1].known_pairs.mean()),
            "ram_rmax": float(ram[ram.episode == int(ram.episode.max())].known_pairs.mean())}
    if len(rmax):
        xc = cum(rmax)
        out["cumulative_reward"]["rmax"] = {"mean": float(xc.mean()), "min": float(xc.min()),
                                            "max": float(xc.max())}
        out["sec_per_step"] = {"met_ram_rmax": _sec_per_step(met),
                               "ram_rmax": _sec_per_step(ram)}
    return out


def learned_types_units(*, experiments: int = 10, runs: int = 500, id_seeds: int = 50,
                        sweep_seeds: int = 5, Fs: Sequence[int] = (2, 4, 8, 16),
                        Ds: Sequence[int] = (1, 2, 3), sweep_runs: int | None = None,
                        root_seed: int = 2009, robot_experiments: int = 10,
                        robot_runs: int = 50,
                        robot_resolution: Sequence[int] = ROBOT_RESOLUTION) -> list[LTUnit]:
    """Every unit of the study (see the module docstring)."""
    sweep_runs = runs if sweep_runs is None else sweep_runs
    units = []
    # The robot part first (its units are the longest): per experiment, MetRAMRmax with
    # D = 1 on the robot's candidate features, then RAM-Rmax with kappa given (Figure 5's
    # unit, Figure 5's root seed).
    res = tuple(int(r) for r in robot_resolution)
    for e in range(robot_experiments):
        for agent in ("met-ram-rmax", "ram-rmax", "rmax"):
            units.append(LTUnit("robot", agent, e, _ROBOT_F, 1, robot_runs, ROBOT_ROOT_SEED,
                                None, res))
    for e in range(experiments):
        for agent in ("met-ram-rmax", "ram-rmax", "rmax"):
            units.append(LTUnit("main", agent, e, _NAMED, 1, runs, root_seed))
    for e in range(experiments, max(id_seeds, experiments)):
        units.append(LTUnit("id", "met-ram-rmax", e, _NAMED, 1, runs, root_seed))
    for e in range(sweep_seeds):
        for F in Fs:
            if not (F == _NAMED and sweep_runs == runs and e < experiments):
                units.append(LTUnit("F", "met-ram-rmax", e, F, 1, sweep_runs, root_seed))
        for D in Ds:
            if not (D == 1 and sweep_runs == runs and e < experiments):
                units.append(LTUnit("D", "met-ram-rmax", e, _NAMED, D, sweep_runs, root_seed))
    # Cost per step: both learners through the same Python loop, and RAM-Rmax compiled.
    n_cost = min(runs, 100)
    units.append(LTUnit("cost", "met-ram-rmax", 0, _NAMED, 1, n_cost, root_seed, False))
    units.append(LTUnit("cost", "ram-rmax", 0, _NAMED, 1, n_cost, root_seed, False))
    units.append(LTUnit("cost", "ram-rmax", 0, _NAMED, 1, n_cost, root_seed, True))
    return units


def _run_and_store(unit: LTUnit, units_dir: str) -> str:
    from ramrl.experiments.storage import atomic_write_bytes

    frame = run_unit(unit)
    path = Path(units_dir) / f"{unit.name}.parquet"
    import io

    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    atomic_write_bytes(path, buf.getvalue())
    return str(path)


def _run_units(out: Path, units: list[LTUnit], workers: int, progress: bool) -> pd.DataFrame:
    units_dir = out / "units"
    units_dir.mkdir(parents=True, exist_ok=True)
    todo = [u for u in units if not (units_dir / f"{u.name}.parquet").is_file()]
    if todo:
        if workers <= 1:
            for u in todo:
                _run_and_store(u, str(units_dir))
                if progress:
                    click.echo(f"done {u.name}", err=True)
        else:
            with ProcessPoolExecutor(workers) as pool:
                futures = [pool.submit(_run_and_store, u, str(units_dir)) for u in todo]
                for f in futures:
                    path = f.result()
                    if progress:
                        click.echo(f"done {Path(path).stem}", err=True)
    frames = []
    for u in units:
        frame = pd.read_parquet(units_dir / f"{u.name}.parquet")
        frame.insert(0, "unit", u.name)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _v_star() -> float:
    from ramrl.planning import solve

    env = _env(_NAMED)
    return float(solve(env.unwrapped.ram, gamma=1.0).V[env.unwrapped.start_state])


def _elbows(df: pd.DataFrame, v_star: float) -> list[int | None]:
    from ramrl.studies.figure4 import elbow

    return [elbow(g.sort_values("episode").policy_value.to_numpy(), v_star)
            for _, g in df.groupby("unit", sort=True)]


def settle(policy_value: np.ndarray, v_star: float, frac: float = 0.1) -> int | None:
    """The first 1-based run after which the greedy policy's value stays within
    ``frac * v_star`` of its final value: when a learner stops changing its mind, whether or
    not it ends near V* (the elbow needs 0.9 V*)."""
    pv = np.nan_to_num(np.asarray(policy_value, dtype=float), nan=-np.inf)
    if not pv.size or not np.isfinite(pv[-1]):
        return None
    bad = np.flatnonzero(np.abs(pv - pv[-1]) > frac * abs(v_star))
    return int(bad[-1] + 2) if bad.size else 1


def elbow_own(policy_value: np.ndarray, v_star: float, frac: float = 0.1) -> int:
    """Runs to the elbow of a learner's own curve: the first 1-based run after which the
    greedy policy's value never falls more than ``frac * |v_star|`` below its value after
    the last run. Always defined (the last run qualifies), unlike Figure 4's elbow
    (:func:`ramrl.studies.figure4.elbow`, >= 0.9 V*), which is undefined for a learner that
    ends below 0.9 V*, as RAM-Rmax with kappa given does in most ice-maze experiments
    (docs/learned-types.md, "The elbow"). A learner stuck at a poor policy can reach its
    own elbow early, so this target is read beside the cumulative-reward one."""
    pv = np.nan_to_num(np.asarray(policy_value, dtype=float), nan=-np.inf)
    if not pv.size:
        raise ValueError("elbow_own needs at least one run")
    bad = np.flatnonzero(pv < pv[-1] - frac * abs(v_star))
    return int(bad[-1] + 2) if bad.size else 1


def _elbows_own(df: pd.DataFrame, v_star: float) -> list[int | None]:
    return [elbow_own(g.sort_values("episode").policy_value.to_numpy(), v_star)
            for _, g in df.groupby("unit", sort=True)]


def _settles(df: pd.DataFrame, v_star: float) -> list[int | None]:
    return [settle(g.sort_values("episode").policy_value.to_numpy(), v_star)
            for _, g in df.groupby("unit", sort=True)]


def _median(values: list[int | None]) -> float | None:
    from ramrl.studies.figure4 import _median_with_never

    return _median_with_never(values)


def _sec_per_step(df: pd.DataFrame) -> float:
    return float(df.wall_time.sum() / max(int(df.steps.sum()), 1))


def summarize(table: pd.DataFrame, v_star: float) -> dict[str, Any]:
    """The numbers of ``summary.json``, with each target marked met or not."""
    out: dict[str, Any] = {"v_star": v_star, "targets": {}, "main": {}, "sweeps": {}}
    main = table[table.part == "main"]
    runs = int(main.episode.max()) + 1 if len(main) else 0
    for agent, df in main.groupby("agent", sort=False):
        el = _elbows(df, v_star)
        own = _elbows_own(df, v_star)
        cum = df.sort_values("episode").groupby("unit")["return"].sum()
        out["main"][agent] = {
            "experiments": int(df.unit.nunique()), "runs": runs,
            "elbow_per_experiment": el, "elbow_median": _median(el),
            "elbow_own_per_experiment": own, "elbow_own_median": _median(own),
            "settle_per_experiment": _settles(df, v_star),
            "settle_median": _median(_settles(df, v_star)),
            "cumulative_reward": {"mean": float(cum.mean()), "min": float(cum.min()),
                                  "max": float(cum.max())},
            "sec_per_step": _sec_per_step(df),
            "final_policy_value_over_v_star": float(
                df[df.episode == runs - 1].policy_value.mean() / v_star)}
    met = out["main"].get("met-ram-rmax")
    ram = out["main"].get("ram-rmax")
    rmax = out["main"].get("rmax")
    t = out["targets"]
    if met and ram:
        me, re = met["elbow_median"], ram["elbow_median"]
        t["elbow_figure4"] = {"met_ram_rmax": me, "ram_rmax": re,
                              "ratio": None if me is None or re is None else me / re,
                              "target": f"<= {TARGETS['elbow_ratio_max']}x",
                              "met": None if me is None or re is None
                              else bool(me <= TARGETS["elbow_ratio_max"] * re)}
        # The target itself on the always-defined elbow (elbow_own).
        me, re = met["elbow_own_median"], ram["elbow_own_median"]
        t["elbow"] = {"met_ram_rmax": me, "ram_rmax": re, "ratio": me / re,
                      "target": f"<= {TARGETS['elbow_ratio_max']}x",
                      "met": bool(me <= TARGETS["elbow_ratio_max"] * re)}
        mc, rc = met["cumulative_reward"]["mean"], ram["cumulative_reward"]["mean"]
        t["cumulative_reward"] = {"met_ram_rmax": mc, "ram_rmax": rc,
                                  "ratio": mc / rc if rc > 0 else None,
                                  "target": f">= {TARGETS['cumulative_ratio_min']:.0%}",
                                  "met": bool(rc > 0 and mc >= TARGETS["cumulative_ratio_min"]
                                              * rc)}
        if rmax:
            t["ahead_of_rmax"] = {"met_ram_rmax": mc,
                                  "rmax": rmax["cumulative_reward"]["mean"],
                                  "met": bool(mc > rmax["cumulative_reward"]["mean"])}
    ident = table[(table.agent == "met-ram-rmax") & table.part.isin(["main", "id"])]
    if len(ident):
        last = ident[ident.episode == ident.groupby("unit").episode.transform("max")]
        hits = int(((last.best_hypothesis == "surface")).sum())
        single = int(((last.best_hypothesis == "surface") & (last.survivors == 1)).sum())
        first = []
        for _, g in ident.groupby("unit"):
            g = g.sort_values("episode")
            ok = (g.best_hypothesis == "surface").to_numpy()
            bad = np.flatnonzero(~ok)
            first.append(None if not ok[-1] else (int(bad[-1] + 2) if bad.size else 1))
        seeds = int(last.unit.nunique())
        t["identification"] = {
            "seeds": seeds, "best_is_surface": hits, "single_survivor_surface": single,
            "runs": int(ident.episode.max()) + 1,
            "run_from_which_best_stays_surface_median": _median(first),
            "final_best": last.best_hypothesis.value_counts().to_dict(),
            "target": f">= {TARGETS['identified_min_fraction'] * 50:.0f} of 50",
            "met": bool(hits >= TARGETS["identified_min_fraction"] * seeds)}
    cost = table[table.part == "cost"]
    if len(cost):
        met_py = _sec_per_step(cost[cost.unit.str.contains("met-ram-rmax-python")])
        ram_py = _sec_per_step(cost[cost.unit.str.contains("ram-rmax-python")
                                    & ~cost.unit.str.contains("met-")])
        ram_c = _sec_per_step(cost[cost.unit.str.contains("ram-rmax-compiled")])
        ratio = met_py / ram_py
        t["cost_per_step"] = {"met_ram_rmax": met_py, "ram_rmax_python": ram_py,
                              "ram_rmax_compiled": ram_c, "ratio": ratio,
                              "ratio_vs_compiled": met_py / ram_c,
                              "runs_timed": int(cost.episode.max()) + 1,
                              "target": f"<= {TARGETS['cost_ratio_max']}x",
                              "met": bool(ratio <= TARGETS["cost_ratio_max"])}
    for part, key in (("F", "F"), ("D", "D")):
        rows = []
        own = table[(table.agent == "met-ram-rmax") & (table.part == part)]
        # The main part is the sweep's F = 5, D = 1 point unless the sweep ran its own.
        main_pt = table[(table.agent == "met-ram-rmax") & (table.part == "main")]
        main_value = _NAMED if part == "F" else 1
        if main_value in set(own[key].unique().tolist()):
            main_pt = main_pt.iloc[0:0]
        df = pd.concat([own, main_pt])
        values = sorted(df[key].unique().tolist())
        for val in values:
            g = df[df[key] == val] if part == "F" else df[df.D == val]
            g = g[g.episode <= int(table[table.part == part].episode.max())]
            if part == "F":
                g = g[g.D == 1]
            else:
                g = g[g.F == _NAMED]
            if not len(g):
                continue
            el = _elbows(g, v_star)
            own = _elbows_own(g, v_star)
            rows.append({key: int(val), "hypotheses": _n_hyp(int(g.F.iloc[0]),
                                                               int(g.D.iloc[0])),
                         "seeds": int(g.unit.nunique()), "elbow_median": _median(el),
                         "elbow_own_median": _median(own), "elbow_own_per_seed": own,
                         "settle_median": _median(_settles(g, v_star)),
                         "final_policy_value_over_v_star": float(
                             g[g.episode == g.episode.max()].policy_value.mean() / v_star),
                         "elbow_per_seed": el, "sec_per_step": _sec_per_step(g),
                         "identified": int((g[g.episode == g.episode.max()].best_hypothesis
                                            == "surface").sum())})
        fit = _fit(rows)
        out["sweeps"][part] = {"rows": rows, "fit": fit}
    return out


def _n_hyp(F: int, D: int) -> int:
    from math import comb

    return sum(comb(F, d) for d in range(D + 1))


def _fit(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Least squares: elbow (and settle run) = a + b ln H over the points that have one,
    and sec_per_step = c + d H."""
    pts = [(r["hypotheses"], r["elbow_median"], r["sec_per_step"]) for r in rows]
    out: dict[str, Any] = {}
    for key in ("elbow_median", "elbow_own_median", "settle_median"):
        good = [(r["hypotheses"], r[key]) for r in rows if r.get(key) is not None]
        if len(good) >= 2 and len({h for h, _ in good}) >= 2:
            H = np.log([h for h, _ in good])
            b, a = np.polyfit(H, [e for _, e in good], 1)
            name = key.removesuffix("_median")
            out[name] = {"form": f"{name} = a + b ln H", "a": float(a), "b": float(b),
                         "points": len(good)}
    if len(pts) >= 2:
        d, c = np.polyfit([h for h, _, _ in pts], [s for _, _, s in pts], 1)
        out["sec_per_step"] = {"form": "sec_per_step = c + d H", "c": float(c), "d": float(d)}
    return out or None


def _fmt(x: Any) -> str:
    if x is None:
        return "never"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "met" if x else "**not met**"
    if isinstance(x, float):
        return f"{x:.3g}" if abs(x) < 10 else f"{x:.1f}"
    return str(x)


def summary_markdown(s: dict[str, Any]) -> str:
    """``summary.md``: the targets, met or not, and the tables."""
    t = s["targets"]
    lines = ["# Learned types (issue 13): summary", "",
             f"Ice maze, V*(start) = {s['v_star']:.4f}. Elbow (Figure 4's): first run after "
             f"which the greedy policy's exact value stays >= 0.9 V*. Own elbow (elbow_own, "
             f"always defined): first run after which it never falls more than 0.1 V* below "
             f"its value after the last run.", "",
             "| target | ours | goal | met |", "|---|---|---|---|"]
    if "elbow" in t:
        e = t["elbow"]
        lines.append(f"| median runs to the own elbow (elbow_own), MetRAMRmax vs RAM-Rmax "
                     f"(kappa given) | {_fmt(e['met_ram_rmax'])} vs {_fmt(e['ram_rmax'])} "
                     f"(ratio {_fmt(e['ratio'])}) | {e['target']} | {_fmt(e['met'])} |")
    if "elbow_figure4" in t:
        e = t["elbow_figure4"]
        lines.append(f"| (for reference) median elbow of Figure 4's definition (>= 0.9 V*) | "
                     f"{_fmt(e['met_ram_rmax'])} vs {_fmt(e['ram_rmax'])} (ratio "
                     f"{_fmt(e['ratio'] if e['ratio'] is not None else 'n/a')}) | "
                     f"{e['target']} | "
                     f"{'undefined' if e['met'] is None else _fmt(e['met'])} |")
    if "cumulative_reward" in t:
        c = t["cumulative_reward"]
        ratio = "n/a" if c["ratio"] is None else _fmt(c["ratio"])
        lines.append(f"| cumulative reward, MetRAMRmax vs RAM-Rmax | {c['met_ram_rmax']:.1f} "
                     f"vs {c['ram_rmax']:.1f} (ratio {ratio}) | {c['target']} | "
                     f"{_fmt(c['met'])} |")
    if "ahead_of_rmax" in t:
        c = t["ahead_of_rmax"]
        lines.append(f"| far ahead of Rmax | {c['met_ram_rmax']:.1f} vs {c['rmax']:.1f} | "
                     f"ahead | {_fmt(c['met'])} |")
    if "identification" in t:
        c = t["identification"]
        lines.append(f"| best hypothesis = {{surface}} at run {c['runs']} | "
                     f"{c['best_is_surface']} of {c['seeds']} (single survivor: "
                     f"{c['single_survivor_surface']}) | {c['target']} | {_fmt(c['met'])} |")
    if "cost_per_step" in t:
        c = t["cost_per_step"]
        lines.append(f"| seconds per step, MetRAMRmax vs RAM-Rmax (same Python loop) | "
                     f"{c['met_ram_rmax'] * 1e3:.3f} ms vs {c['ram_rmax_python'] * 1e3:.3f} ms "
                     f"(ratio {c['ratio']:.1f}; vs RAM-Rmax's compiled loop "
                     f"{_fmt(c['ratio_vs_compiled'])}) | {c['target']} | {_fmt(c['met'])} |")
    rob = s.get("robot") or {}
    if "settled_within" in rob:
        c = rob["settled_within"]
        lines.append(f"| robot ({rob['resolution']}, {rob['runs']} runs): a set determining "
                     f"the surface chosen within 5 runs | {c['settled_within_5']} of "
                     f"{c['experiments']} ({c['why']}) | {c['target']} | {_fmt(c['met'])} |")
    else:
        lines.append("| robot: surface chosen within 5 runs | not run | >= 9 of 10 | "
                     "**not met** |")
    if "met" in rob.get("cumulative_reward", {}):
        c = rob["cumulative_reward"]
        lines.append(f"| robot: cumulative reward vs RAM-Rmax (Figure 5) | {c['why']} | "
                     f"within 20% | {_fmt(c['met'])} |")
    else:
        lines.append("| robot: cumulative reward within 20% of RAM-Rmax | not run | | "
                     "**not met** |")
    lines += ["", "## Main comparison", "",
              "| learner | experiments | runs | elbow median (per experiment) | own elbow "
              "median (per experiment) | settles by "
              "run (median) | cumulative reward mean [min, max] | final policy value / V* | "
              "ms per run-step (incl. evaluation) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for agent, a in s["main"].items():
        c = a["cumulative_reward"]
        lines.append(f"| {agent} | {a['experiments']} | {a['runs']} | "
                     f"{_fmt(a['elbow_median'])} ({', '.join(map(_fmt, a['elbow_per_experiment']))}"
                     f") | {_fmt(a['elbow_own_median'])} "
                     f"({', '.join(map(_fmt, a['elbow_own_per_experiment']))}) | "
                     f"{_fmt(a['settle_median'])} | "
                     f"{c['mean']:.1f} [{c['min']:.1f}, {c['max']:.1f}] | "
                     f"{a['final_policy_value_over_v_star']:.3f} | "
                     f"{a['sec_per_step'] * 1e3:.3f} |")
    if rob.get("experiments"):
        lines += ["", f"## Robot ({rob['resolution']}, M = {ROBOT_M}, gamma = 1, "
                  f"{rob['runs']} runs, D = 1)", "",
                  "| experiment | chosen (best at the last run) | determines the surface | "
                  "settled at run | survivors at the end |", "|---|---|---|---|---|"]
        for p in rob["experiments"]:
            lines.append(f"| {p['experiment']} | {p['chosen'] or '{}'} | "
                         f"{'yes' if p['chosen_determines_surface'] else 'no'} | "
                         f"{_fmt(p['settled_run'])} | {p['survivors_at_end']} |")
        c = rob["cumulative_reward"]
        m = c["met_ram_rmax"]
        lines.append(f"\nCumulative reward over {rob['runs']} runs, mean [min, max]: "
                     f"MetRAMRmax {m['mean']:.2f} [{m['min']:.2f}, {m['max']:.2f}]"
                     + (f", RAM-Rmax (kappa given) {c['ram_rmax']['mean']:.2f} "
                        f"[{c['ram_rmax']['min']:.2f}, {c['ram_rmax']['max']:.2f}]"
                        if "ram_rmax" in c else "")
                     + (f", Rmax {c['rmax']['mean']:.2f} [{c['rmax']['min']:.2f}, "
                        f"{c['rmax']['max']:.2f}]" if "rmax" in c else "") + ".")
        if "known_pairs_final" in rob:
            k = rob["known_pairs_final"]
            lines.append(f"Known pairs after the last run (mean): MetRAMRmax "
                         f"{k['met_ram_rmax']:.1f}, RAM-Rmax {k['ram_rmax']:.1f}.")
    for part, sweep in s["sweeps"].items():
        if not sweep["rows"]:
            continue
        lines += ["", f"## {part} sweep", "",
                  f"| {part} | hypotheses H | seeds | elbow median (per seed) | own elbow "
                  f"median (per seed) | settles by "
                  f"| final policy value / V* | identified | ms per step (incl. evaluation) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in sweep["rows"]:
            lines.append(f"| {r[part]} | {r['hypotheses']} | {r['seeds']} | "
                         f"{_fmt(r['elbow_median'])} ({', '.join(map(_fmt, r['elbow_per_seed']))}"
                         f") | {_fmt(r['elbow_own_median'])} "
                         f"({', '.join(map(_fmt, r['elbow_own_per_seed']))}) | "
                         f"{_fmt(r['settle_median'])} | "
                         f"{r['final_policy_value_over_v_star']:.3f} | {r['identified']} | "
                         f"{r['sec_per_step'] * 1e3:.3f} |")
        if sweep["fit"]:
            for k, f in sweep["fit"].items():
                coef = ", ".join(f"{n} = {val:.4g}" for n, val in f.items()
                                 if n not in ("form", "points"))
                lines.append(f"\nFit ({k}): {f['form']}, {coef}.")
    return "\n".join(lines) + "\n"


def _plot_sweeps(s: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (part, sweep) in zip(axes, s["sweeps"].items(), strict=False):
        rows = [r for r in sweep["rows"]]
        if not rows:
            continue
        H = [r["hypotheses"] for r in rows]
        el = [np.nan if r["elbow_median"] is None else r["elbow_median"] for r in rows]
        ax.plot(H, el, "o-", label="median elbow, Figure 4's (runs)")
        own = [r["elbow_own_median"] for r in rows]
        ax.plot(H, own, "^-", label="median own elbow (runs)")
        ax.legend(loc="upper left", fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel(f"hypotheses H ({part} sweep: " + ", ".join(
            f"{part}={r[part]}" for r in rows) + ")")
        ax.set_ylabel("runs to the elbow")
        ax2 = ax.twinx()
        ax2.plot(H, [r["sec_per_step"] * 1e3 for r in rows], "s--", color="tab:red")
        ax2.set_ylabel("ms per step", color="tab:red")
    fig.tight_layout()
    for ext in ("png", "svg"):
        p = out / f"learned-types-sweeps.{ext}"
        fig.savefig(p, dpi=120)
        paths.append(str(p))
    plt.close(fig)
    return paths


def reproduce_learned_types(out_dir: str | os.PathLike, *, quick: bool = False,
                            experiments: int | None = None, runs: int | None = None,
                            id_seeds: int | None = None, sweep_seeds: int | None = None,
                            sweep_runs: int | None = None, root_seed: int = 2009, workers: int = 1,
                            robot_experiments: int | None = None,
                            robot_runs: int | None = None,
                            robot_resolution: Sequence[int] | None = None,
                            progress: bool = False) -> dict[str, Any]:
    """Run (or resume) the study and write its tables, figures and summary.

    ``quick`` (CI): 2 experiments x 15 runs, no further identification seeds, F = 2 and
    D = 2 on 1 seed x 15 runs (F = 5, D = 1 is the main part), the robot part on 1 seed x 3
    runs at 15 x 15 x 8: seconds. Explicit arguments override either preset
    (``robot_experiments=0`` skips the robot part).

    Returns:
        ``{"summary": dict, "files": [...], "seconds": float}``.
    """
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    t0 = time.perf_counter()
    preset: dict[str, Any] = (
        {"experiments": 2, "runs": 15, "id_seeds": 2, "sweep_seeds": 1, "Fs": (2,),
         "Ds": (2,), "robot_experiments": 1, "robot_runs": 3,
         "robot_resolution": QUICK_ROBOT_RESOLUTION} if quick else
        {"experiments": 10, "runs": 500, "id_seeds": 50, "sweep_seeds": 5,
         "Fs": (2, 4, 8, 16), "Ds": (1, 2, 3), "robot_experiments": 10, "robot_runs": 50,
         "robot_resolution": ROBOT_RESOLUTION})
    for key, val in (("experiments", experiments), ("runs", runs), ("id_seeds", id_seeds),
                     ("sweep_seeds", sweep_seeds), ("sweep_runs", sweep_runs),
                     ("robot_experiments", robot_experiments), ("robot_runs", robot_runs)):
        if val is not None:
            preset[key] = int(val)
    if robot_resolution is not None:
        preset["robot_resolution"] = tuple(int(r) for r in robot_resolution)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = {"study": "learned-types", "root_seed": root_seed, **jsonable(preset)}
    cfg_path = out / "config.json"
    if cfg_path.is_file() and json.loads(cfg_path.read_text()) != config:
        raise click.ClickException(f"{out} holds a run with another config "
                                   f"({cfg_path}); use another --out")
    atomic_write_json(cfg_path, config)
    units = learned_types_units(root_seed=root_seed, **preset)
    robot_units = [u for u in units if u.part == "robot"]
    # The robot part first: its units are the longest, and an interrupted run resumes.
    robot = (_run_units(out, robot_units, workers, progress) if robot_units
             else pd.DataFrame())
    table = _run_units(out, [u for u in units if u.part != "robot"], workers, progress)
    v_star = _v_star()
    summary = summarize(table, v_star)
    summary["robot"] = summarize_robot(robot) if len(robot) else {}
    if len(robot):
        robot_eps = robot.drop(columns=["unit", "part"])
        buf = __import__("io").BytesIO()
        robot_eps.to_parquet(buf, index=False)
        atomic_write_bytes(out / "robot_episodes.parquet", buf.getvalue())
        atomic_write_bytes(out / "robot_episodes.csv", robot_eps.to_csv(index=False).encode())
    summary["config"] = config
    main = table[table.part == "main"].drop(columns=["unit", "part", "F", "D"])
    buf = __import__("io").BytesIO()
    main.to_parquet(buf, index=False)
    atomic_write_bytes(out / "episodes.parquet", buf.getvalue())
    atomic_write_bytes(out / "episodes.csv", main.to_csv(index=False).encode())
    buf = __import__("io").BytesIO()
    table.to_parquet(buf, index=False)
    atomic_write_bytes(out / "all_units.parquet", buf.getvalue())
    files = [str(p) for p in plot_learning_curves(main, out, v_star=v_star,
                                                  max_runs=None, stem="learned-types")]
    files += _plot_sweeps(summary, out)
    summary["seconds_this_call"] = time.perf_counter() - t0
    atomic_write_json(out / "summary.json", jsonable(summary))
    atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
    return {"summary": summary, "files": files, "seconds": time.perf_counter() - t0,
            "units": [asdict(u) for u in units]}


@click.command("learned-types", cls=RamrlCommand)
@click.option("--out", "out", default="results/learned-types", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--quick", is_flag=True, help="A seconds-long run (CI): 2 x 15 runs, small "
                                            "sweeps.")
@click.option("--experiments", default=None, type=BoundedInt(1, MAX_EXPERIMENTS),
              help="Seeds of the main comparison [default 10; quick 2].")
@click.option("--runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs per seed [default 500; quick 15].")
@click.option("--id-seeds", default=None, type=BoundedInt(1, MAX_EXPERIMENTS),
              help="Seeds of the identification part [default 50; quick 2].")
@click.option("--sweep-seeds", default=None, type=BoundedInt(1, MAX_EXPERIMENTS),
              help="Seeds per point of the F and D sweeps [default 5; quick 1].")
@click.option("--sweep-runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs per seed of the sweeps [default: --runs].")
@click.option("--robot-experiments", default=None, type=BoundedInt(0, MAX_EXPERIMENTS),
              help="Seeds of the robot part (0: skip it) [default 10; quick 1].")
@click.option("--robot-runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs per seed of the robot part [default 50; quick 3].")
@click.option("--robot-resolution", default=None, type=ROBOT_RESOLUTION_TYPE,
              help="The robot's NXxNYxNH [default 40x40x10; quick 15x15x8].")
@click.option("--workers", default=1, show_default=True, type=BoundedInt(1, MAX_WORKERS),
              help="Worker processes.")
@click.option("--seed", "root_seed", default=2009, show_default=True,
              type=BoundedInt(0, MAX_SEED),
              help="Root seed.")
@click.option("--progress", is_flag=True, help="Print a line per finished unit.")
def command(out: str, quick: bool, experiments: int | None, runs: int | None,
            id_seeds: int | None, sweep_seeds: int | None, sweep_runs: int | None,
            robot_experiments: int | None, robot_runs: int | None,
            robot_resolution: tuple[int, int, int] | None, workers: int, root_seed: int,
            progress: bool) -> None:
    """Learned types (issue 13): MetRAMRmax vs RAM-Rmax (kappa given) vs Rmax, ice maze
    and robot.

    The default run (10 x 500 main, 50 identification seeds, F and D sweeps of 5 seeds,
    the robot 10 x 50 at 40x40x10) took 20 minutes with --workers 2 on a shared 2-core
    machine (docs/learned-types.md; about twice that with one worker); --quick takes well
    under a minute.
    Writes episodes.parquet/csv (main comparison, Figure 4's columns), all_units.parquet,
    learned-types*.png/svg, summary.md/json.
    Re-running the same command resumes.
    """
    result = reproduce_learned_types(out, quick=quick, experiments=experiments, runs=runs,
                                     id_seeds=id_seeds, sweep_seeds=sweep_seeds,
                                     sweep_runs=sweep_runs, root_seed=root_seed,
                                     workers=workers, robot_experiments=robot_experiments,
                                     robot_runs=robot_runs, robot_resolution=robot_resolution,
                                     progress=progress)
    click.echo(summary_markdown(result["summary"]))
    click.echo(f"Files: {', '.join(result['files'])} ({result['seconds']:.0f} s)")
