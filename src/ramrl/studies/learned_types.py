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

The elbow is Figure 4's (:func:`ramrl.studies.figure4.elbow`): the first run after which the
greedy policy's exact value stays >= 0.9 V*(start). The targets of the issue are checked in
``summary.json`` / ``summary.md``, each marked met or not. The robot part of the issue is not
implemented (docs/learned-types.md says so).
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
from ramrl._json import jsonable

__all__ = ["TARGETS", "LTUnit", "command", "learned_types_units", "reproduce_learned_types",
           "run_unit", "settle", "summarize"]

ENV_ID = "ramrl/MarbleMazeIce-v0"
#: The issue's targets (issue 13, "Targets").
TARGETS = {
    "elbow_ratio_max": 2.0,            # median elbow of MetRAMRmax <= 2 x RAM-Rmax's
    "cumulative_ratio_min": 0.8,       # cumulative reward after 500 runs >= 80% of RAM-Rmax's
    "identified_min_fraction": 48 / 50,
    "cost_ratio_max": 10.0,            # seconds per step <= 10 x RAM-Rmax's
}
_NAMED = 5          # surface + the four named distractors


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

    @property
    def name(self) -> str:
        """The unit's file stem."""
        loop = "" if self.compiled is None else ("-compiled" if self.compiled else "-python")
        return (f"{self.part}-{self.agent}{loop}-F{self.F}-D{self.D}-r{self.runs}"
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


def learned_types_units(*, experiments: int = 10, runs: int = 500, id_seeds: int = 50,
                        sweep_seeds: int = 5, Fs: Sequence[int] = (2, 4, 8, 16),
                        Ds: Sequence[int] = (1, 2, 3), sweep_runs: int | None = None,
                        root_seed: int = 2009) -> list[LTUnit]:
    """Every unit of the study (see the module docstring)."""
    sweep_runs = runs if sweep_runs is None else sweep_runs
    units = []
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
        cum = df.sort_values("episode").groupby("unit")["return"].sum()
        out["main"][agent] = {
            "experiments": int(df.unit.nunique()), "runs": runs,
            "elbow_per_experiment": el, "elbow_median": _median(el),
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
        t["elbow"] = {"met_ram_rmax": me, "ram_rmax": re,
                      "ratio": None if me is None or re is None else me / re,
                      "target": f"<= {TARGETS['elbow_ratio_max']}x",
                      "met": None if me is None or re is None
                      else bool(me <= TARGETS["elbow_ratio_max"] * re)}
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
            rows.append({key: int(val), "hypotheses": _n_hyp(int(g.F.iloc[0]),
                                                               int(g.D.iloc[0])),
                         "seeds": int(g.unit.nunique()), "elbow_median": _median(el),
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
    for key in ("elbow_median", "settle_median"):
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
             f"Ice maze, V*(start) = {s['v_star']:.4f}. Elbow: first run after which the "
             f"greedy policy's exact value stays >= 0.9 V*.", "",
             "| target | ours | goal | met |", "|---|---|---|---|"]
    if "elbow" in t:
        e = t["elbow"]
        lines.append(f"| median elbow, MetRAMRmax vs RAM-Rmax (kappa given) | "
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
    lines.append("| robot: surface chosen within 5 runs, Figure 5 within 20% | not "
                 "implemented | | **not met** |")
    lines += ["", "## Main comparison", "",
              "| learner | experiments | runs | elbow median (per experiment) | settles by "
              "run (median) | cumulative reward mean [min, max] | final policy value / V* | "
              "ms per run-step (incl. evaluation) |",
              "|---|---|---|---|---|---|---|---|"]
    for agent, a in s["main"].items():
        c = a["cumulative_reward"]
        lines.append(f"| {agent} | {a['experiments']} | {a['runs']} | "
                     f"{_fmt(a['elbow_median'])} ({', '.join(map(_fmt, a['elbow_per_experiment']))}"
                     f") | {_fmt(a['settle_median'])} | "
                     f"{c['mean']:.1f} [{c['min']:.1f}, {c['max']:.1f}] | "
                     f"{a['final_policy_value_over_v_star']:.3f} | "
                     f"{a['sec_per_step'] * 1e3:.3f} |")
    for part, sweep in s["sweeps"].items():
        if not sweep["rows"]:
            continue
        lines += ["", f"## {part} sweep", "",
                  f"| {part} | hypotheses H | seeds | elbow median (per seed) | settles by "
                  f"| final policy value / V* | identified | ms per step (incl. evaluation) |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in sweep["rows"]:
            lines.append(f"| {r[part]} | {r['hypotheses']} | {r['seeds']} | "
                         f"{_fmt(r['elbow_median'])} ({', '.join(map(_fmt, r['elbow_per_seed']))}"
                         f") | {_fmt(r['settle_median'])} | "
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
        ax.plot(H, el, "o-", label="median elbow (runs)")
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
                            progress: bool = False) -> dict[str, Any]:
    """Run (or resume) the study and write its tables, figures and summary.

    ``quick`` (CI): 2 experiments x 15 runs, no further identification seeds, F = 2 and
    D = 2 on 1 seed x 15 runs (F = 5, D = 1 is the main part): seconds. Explicit arguments
    override either preset.

    Returns:
        ``{"summary": dict, "files": [...], "seconds": float}``.
    """
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    t0 = time.perf_counter()
    preset: dict[str, Any] = (
        {"experiments": 2, "runs": 15, "id_seeds": 2, "sweep_seeds": 1, "Fs": (2,),
         "Ds": (2,)} if quick else
        {"experiments": 10, "runs": 500, "id_seeds": 50, "sweep_seeds": 5,
         "Fs": (2, 4, 8, 16), "Ds": (1, 2, 3)})
    for key, val in (("experiments", experiments), ("runs", runs), ("id_seeds", id_seeds),
                     ("sweep_seeds", sweep_seeds), ("sweep_runs", sweep_runs)):
        if val is not None:
            preset[key] = int(val)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    config = {"study": "learned-types", "root_seed": root_seed, **jsonable(preset)}
    cfg_path = out / "config.json"
    if cfg_path.is_file() and json.loads(cfg_path.read_text()) != config:
        raise click.ClickException(f"{out} holds a run with another config "
                                   f"({cfg_path}); use another --out")
    atomic_write_json(cfg_path, config)
    units = learned_types_units(root_seed=root_seed, **preset)
    table = _run_units(out, units, workers, progress)
    v_star = _v_star()
    summary = summarize(table, v_star)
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
@click.option("--workers", default=1, show_default=True, type=BoundedInt(1, MAX_WORKERS),
              help="Worker processes.")
@click.option("--seed", "root_seed", default=2009, show_default=True,
              type=BoundedInt(0, MAX_SEED),
              help="Root seed.")
@click.option("--progress", is_flag=True, help="Print a line per finished unit.")
def command(out: str, quick: bool, experiments: int | None, runs: int | None,
            id_seeds: int | None, sweep_seeds: int | None, sweep_runs: int | None,
            workers: int, root_seed: int, progress: bool) -> None:
    """Learned types (issue 13): MetRAMRmax vs RAM-Rmax (kappa given) vs Rmax, ice maze.

    The default run (10 x 500 main, 50 identification seeds, F and D sweeps of 5 seeds) is
    hours of CPU on one core (docs/learned-types.md states the measured wall time);
    --quick takes well under a minute. Writes episodes.parquet/csv (main comparison,
    Figure 4's columns), all_units.parquet, learned-types*.png/svg, summary.md/json.
    Re-running the same command resumes.
    """
    result = reproduce_learned_types(out, quick=quick, experiments=experiments, runs=runs,
                                     id_seeds=id_seeds, sweep_seeds=sweep_seeds,
                                     sweep_runs=sweep_runs, root_seed=root_seed,
                                     workers=workers, progress=progress)
    click.echo(summary_markdown(result["summary"]))
    click.echo(f"Files: {', '.join(result['files'])} ({result['seconds']:.0f} s)")
