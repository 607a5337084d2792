"""Relocating the model (issue 14): carry a learned t to new layouts and notice changes.

"Relocatable" is the point of the paper's representation (Leffler, Littman & Edmunds,
AAAI 2007, section "An MDP Decomposition"): t(c, a, .) describes a *type* wherever it
occurs. Anchor: DOORmax (Diuk, Cohen & Littman, ICML 2008), whose object-level effects
carry across Taxi sizes, needs 1.55x the steps from 5x5 to 10x10 Taxi (Factored-Rmax
11.85x); with a relocatable model carried over, the goal is no exploration at all where
the types are already known.

Parts (each a row group of ``episodes.parquet``, column ``part``):

* ``learn``: RAM-Rmax (M = 5, no prior) on the marble maze for ``learn_runs`` runs; its
  :class:`~ramrl.agents.type_model.TypeModel` (``prior.npz``) is the prior. A pattern is
  *seen* when all four of its pairs have z >= M.
* ``seen``: generated 9x9 mazes (:mod:`ramrl.envs.generate`, kind ``"maze"``) restricted
  to the seen patterns, one layout per seed: RAM-Rmax with the prior (weight 1, the change
  test on, alpha = 0.01) vs without, ``runs`` runs each.
* ``unseen``: unrestricted generated mazes (patterns the prior lacks are learned).
* ``changed``: the ``seen`` family with the slip of every type raised from 0.1 to 0.3
  (every type name changed): detection delay in samples of the changed pairs.

False alarms are the re-learned pairs of the prior agents in ``seen`` and ``unseen``
(unchanged dynamics), with Clopper-Pearson intervals over seeds (scipy.stats).
* ``robot-learn``, ``robot-moved``, ``robot-new``: the robot (k surfaces), in
  :mod:`ramrl.studies._transfer_robot` (its own sizes; ``robot_prior.npz``).
"""

from __future__ import annotations

import io
import json
import os
import time
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from ramrl._click import MAX_EXPERIMENTS, MAX_RUNS, MAX_SEED, BoundedInt, RamrlCommand
from ramrl._json import jsonable

__all__ = ["TARGETS", "clopper_pearson", "command", "reproduce_transfer", "summary_markdown"]

#: The issue's targets, printed beside our numbers.
TARGETS: dict[str, str] = {
    "seen": "zero unknown pairs from step 1 and policy value >= 95% of V*(start) after run 1",
    "detect": "a changed type detected within 50 samples of the changed pairs in >= 95% of "
              "50 seeds",
    "false_alarms": "false alarms on unchanged pairs <= 1% per 500 runs",
    "anchor": "DOORmax: 1.55x the steps from 5x5 to 10x10 Taxi (Factored-Rmax 11.85x)",
}
M = 5
MAX_EPISODE_STEPS = 20_000


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The two-sided Clopper-Pearson interval of a binomial rate k / n."""
    from scipy.stats import beta

    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def _episode(agent: Any, env: Any, seed: int, counts: np.ndarray | None,
             log: list[tuple[int, int, int]] | None = None) -> tuple[float, int]:
    """One run; with ``counts`` (k, m) the samples per pair are counted and every
    detection is logged as (type, action, samples of the pair so far)."""
    obs, _ = env.reset(seed=seed)
    agent.begin_episode(obs)
    total, steps, done = 0.0, 0, False
    kappa = env.unwrapped.ram.kappa
    while not done:
        a = agent.act(obs)
        nxt, r, term, trunc, info = env.step(a)
        if counts is not None:
            counts[kappa[obs], a] += 1
            before = agent.relearned_.shape[0]
        agent.observe(obs, a, r, nxt, term, trunc, info)
        if counts is not None and log is not None and agent.relearned_.shape[0] > before:
            log.append((int(kappa[obs]), int(a), int(counts[kappa[obs], a])))
        total += r
        steps += 1
        obs, done = nxt, term or trunc or steps >= MAX_EPISODE_STEPS
    return total, steps


def _learn(runs: int, seeds: np.random.SeedSequence) -> tuple[Any, pd.DataFrame]:
    from ramrl.agents import RAMRmax, TypeModel
    from ramrl.envs.gridworld import GridWorldEnv
    from ramrl.envs.layout import load_layout
    from ramrl.experiments.runner import policy_value

    layout = load_layout("marble_maze")
    ram = layout.ram
    env = GridWorldEnv(layout)
    a_seed, e_seed = seeds.spawn(2)
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=M, seed=np.random.default_rng(a_seed),
                             replan="doubling")
    ep_seeds = e_seed.generate_state(runs)
    rows = []
    for e in range(runs):
        ret, steps = _episode(agent, env, int(ep_seeds[e]), None)
        agent.replan_now()
        rows.append({"part": "learn", "variant": "no-prior", "seed": 0, "episode": e + 1,
                     "return": ret, "steps": steps, "unknown_pairs": agent.pairs_
                     - agent.known_pairs_,
                     "policy_value": policy_value(ram, agent.Q_, layout.start_state),
                     "relearned": 0})
    return TypeModel.from_agent(agent, ram, source=f"marble maze, {runs} runs, M = {M}"), \
        pd.DataFrame(rows)


def _seen_patterns(prior: Any) -> list[str]:
    from ramrl.envs.generate import PATTERN_NAMES

    z = prior.z
    return [p for p in PATTERN_NAMES if p in prior.type_names
            and (z[prior.type_names.index(p)] >= M).all()]


def _transfer_unit(part: str, seed: int, runs: int, prior: Any, allowed: list[str] | None,
                   slip: float, ss: np.random.SeedSequence) -> tuple[list[dict], dict]:
    from ramrl.agents import RAMRmax
    from ramrl.envs.generate import generated_layout
    from ramrl.envs.gridworld import GridWorldEnv
    from ramrl.experiments.runner import policy_value
    from ramrl.planning import solve

    layout = generated_layout("maze", 9, seed=seed, allowed_patterns=allowed, slip=slip)
    ram = layout.ram
    v_star = float(solve(ram, gamma=1.0).V[layout.start_state])
    rows, info = [], {"part": part, "seed": seed, "v_star": v_star}
    variants = ("prior",) if part == "changed" else ("prior", "no-prior")
    a_ss, e_ss = ss.spawn(2)
    ep_seeds = e_ss.generate_state(runs)
    for variant, vs in zip(variants, a_ss.spawn(len(variants)), strict=False):
        kw: dict[str, Any] = {"prior": prior} if variant == "prior" else {}
        agent = RAMRmax.from_ram(ram, r_max=1.0, M=M, seed=np.random.default_rng(vs),
                                 replan="doubling", **kw)
        detect_log: list[tuple[int, int, int]] = []
        env = GridWorldEnv(layout)
        unknown0 = agent.pairs_ - agent.known_pairs_
        counts = np.zeros(agent.z_.shape, dtype=np.int64) if variant == "prior" else None
        for e in range(runs):
            ret, steps = _episode(agent, env, int(ep_seeds[e]), counts, detect_log)
            agent.replan_now()
            rows.append({"part": part, "variant": variant, "seed": seed, "episode": e + 1,
                         "return": ret, "steps": steps,
                         "unknown_pairs": agent.pairs_ - agent.known_pairs_,
                         "policy_value": policy_value(ram, agent.Q_, layout.start_state),
                         "relearned": int(getattr(agent, "relearned_", np.zeros((0, 3)))
                                          .shape[0])})
        info[f"{variant}_unknown_at_step_1"] = int(unknown0)
        if variant == "prior":
            names = ram.type_names or ()
            info["detections"] = [(names[c], a, n) for c, a, n in detect_log]
            info["live_types"] = sorted({names[c] for c in np.unique(ram.kappa)
                                         if not ram.terminal[c]})
    return rows, info


def _elbow(values: np.ndarray, v_star: float, frac: float = 0.9) -> int | None:
    from ramrl.studies.figure4 import elbow

    return elbow(values, v_star, frac)


def summarize(table: pd.DataFrame, infos: list[dict], prior: Any,
              seen: list[str]) -> dict[str, Any]:
    """The numbers of ``summary.json``."""
    s: dict[str, Any] = {"targets": TARGETS, "prior": repr(prior), "seen_patterns": seen,
                         "parts": {}}
    vstar = {(i["part"], i["seed"]): i["v_star"] for i in infos}
    for part in ("seen", "unseen"):
        sub = table[table.part == part]
        if sub.empty:
            continue
        out: dict[str, Any] = {}
        for variant, df in sub.groupby("variant"):
            elbows, first, cum, steps1 = [], [], [], []
            for seed, d in df.groupby("seed"):
                v = vstar[(part, seed)]
                pv = d.sort_values("episode").policy_value.to_numpy()
                elbows.append(_elbow(pv, v))
                first.append(float(pv[0] / v))
                cum.append(float(d["return"].sum()))
                steps1.append(int(d.sort_values("episode").steps.iloc[0]))
            out[str(variant)] = {
                "seeds": len(elbows),
                "elbow_median": (float(np.median([np.inf if e is None else float(e)
                                                   for e in elbows])) if elbows else None),
                "elbow_max": max((e for e in elbows if e is not None), default=None),
                "never": sum(e is None for e in elbows),
                "value_after_run_1_over_v_star_min": min(first),
                "value_after_run_1_over_v_star_median": float(np.median(first)),
                "cumulative_reward_mean": float(np.mean(cum)),
                "steps_run_1_mean": float(np.mean(steps1))}
        unk = [i["prior_unknown_at_step_1"] for i in infos if i["part"] == part]
        out["prior_unknown_pairs_at_step_1"] = {"max": max(unk), "mean": float(np.mean(unk))}
        fa = [len(i["detections"]) > 0 for i in infos if i["part"] == part]
        k, n = int(sum(fa)), len(fa)
        out["false_alarm_seeds"] = {"k": k, "n": n, "rate": k / n,
                                    "clopper_pearson_95": clopper_pearson(k, n)}
        s["parts"][part] = out
    ch = [i for i in infos if i["part"] == "changed"]
    if ch:
        firsts = [_first([d[2] for d in i["detections"]]) for i in ch]
        open_first = [_first([d[2] for d in i["detections"] if d[0] == "open"]) for i in ch]
        within = sum(f is not None and f <= 50 for f in firsts)
        s["parts"]["changed"] = {
            "seeds": len(ch),
            "first_detection_samples": firsts,
            "detected_within_50_samples": {"k": within, "n": len(ch),
                                           "clopper_pearson_95": clopper_pearson(within,
                                                                                 len(ch))},
            "open_first_detection_samples": open_first,
            "detections_per_seed_mean": float(np.mean([len(i["detections"]) for i in ch])),
        }
    return s


def _first(samples: list[int]) -> int | None:
    return min(samples) if samples else None


def _fmt(x: Any) -> str:
    if x is None:
        return "never"
    if isinstance(x, float):
        return f"{x:.3f}" if abs(x) < 10 else f"{x:.1f}"
    return str(x)


def summary_markdown(s: dict[str, Any]) -> str:
    """``summary.md``: our numbers beside the targets, each marked met or not."""
    lines = ["# Transfer (issue 14): summary", "", f"Prior: {s.get('prior')}; seen patterns: "
             f"{', '.join(s.get('seen_patterns', []))}.", "",
             f"Anchor: {TARGETS['anchor']}.", "",
             "| part | learner | seeds | unknown pairs at step 1 (max) | value after run 1 / "
             "V* (min, median) | elbow median (max) | steps of run 1 (mean) | cumulative reward "
             "(mean) |",
             "|---|---|---|---|---|---|---|---|"]
    for part in ("seen", "unseen"):
        p = s.get("parts", {}).get(part)
        if not p:
            continue
        for variant in ("prior", "no-prior"):
            a = p.get(variant)
            if not a:
                continue
            unk = p["prior_unknown_pairs_at_step_1"]["max"] if variant == "prior" else "all"
            lines.append(f"| {part} | {variant} | {a['seeds']} | {unk} | "
                         f"{_fmt(a['value_after_run_1_over_v_star_min'])}, "
                         f"{_fmt(a['value_after_run_1_over_v_star_median'])} | "
                         f"{_fmt(a['elbow_median'])} ({_fmt(a['elbow_max'])}) | "
                         f"{_fmt(a['steps_run_1_mean'])} | "
                         f"{_fmt(a['cumulative_reward_mean'])} |")
    lines += ["", "| target | ours | met |", "|---|---|---|"]
    seen = s.get("parts", {}).get("seen")
    if seen and "prior" in seen:
        ok = (seen["prior_unknown_pairs_at_step_1"]["max"] == 0
              and seen["prior"]["value_after_run_1_over_v_star_min"] >= 0.95)
        lines.append(f"| {TARGETS['seen']} | unknown max "
                     f"{seen['prior_unknown_pairs_at_step_1']['max']}, value min "
                     f"{_fmt(seen['prior']['value_after_run_1_over_v_star_min'])} | "
                     f"{'met' if ok else 'not met'} |")
    ch = s.get("parts", {}).get("changed")
    if ch:
        d = ch["detected_within_50_samples"]
        lo, hi = d["clopper_pearson_95"]
        ok = d["k"] >= 0.95 * d["n"] and d["n"] >= 50
        lines.append(f"| {TARGETS['detect']} | {d['k']} of {d['n']} seeds (95% CI "
                     f"[{lo:.3f}, {hi:.3f}]) | {'met' if ok else 'not met'}"
                     f"{'' if d['n'] >= 50 else ' (fewer than 50 seeds)'} |")
    for part in ("seen", "unseen"):
        p = s.get("parts", {}).get(part)
        if p:
            fa = p["false_alarm_seeds"]
            lo, hi = fa["clopper_pearson_95"]
            lines.append(f"| {TARGETS['false_alarms']} ({part}) | {fa['k']} of {fa['n']} "
                         f"seeds with a false alarm (95% CI [{lo:.3f}, {hi:.3f}]) | "
                         f"{'met' if hi <= 0.01 else 'not shown (CI upper end > 1%)'} |")
    from ramrl.studies._transfer_robot import robot_markdown
    lines += ["", robot_markdown(s.get("robot", {}))]
    if "seconds_this_call" in s:
        lines.append(f"Wall time of this call: {s['seconds_this_call']:.0f} s.")
    ch = s.get("parts", {}).get("changed")
    if ch:
        f = [x for x in ch["first_detection_samples"] if x is not None]
        if f:
            lines.append(f"Changed slip: first detection after a median of "
                         f"{float(np.median(f)):g} samples of the alarming pair (max "
                         f"{max(f)}); {ch['detections_per_seed_mean']:.1f} pairs re-learned "
                         f"per seed on average.")
    return "\n".join(lines) + "\n"


def reproduce_transfer(out_dir: str | os.PathLike, *, quick: bool = False,
                       seeds: int | None = None, runs: int | None = None,
                       learn_runs: int | None = None, root_seed: int = 2014) -> dict[str, Any]:
    """Run the study and write episodes.parquet/csv, prior.npz, plots, summary.md/json.

    ``quick`` (CI): 2 seeds x 3 runs per part after 30 learning runs: seconds. The
    default: 50 seeds x 30 runs per part after 500 learning runs (see docs/transfer.md
    for its wall time). Not resumable: a call recomputes everything. The robot parts have
    their own sizes (:func:`ramrl.studies._transfer_robot.robot_preset`).

    Returns:
        ``{"summary": dict, "files": [...], "seconds": float}``.
    """
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    t0 = time.perf_counter()
    preset = {"seeds": 2, "runs": 3, "learn_runs": 30} if quick else \
        {"seeds": 50, "runs": 30, "learn_runs": 500}
    for key, val in (("seeds", seeds), ("runs", runs), ("learn_runs", learn_runs)):
        if val is not None:
            preset[key] = int(val)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    root = np.random.SeedSequence(root_seed)
    learn_ss, seen_ss, unseen_ss, ch_ss, robot_ss = root.spawn(5)
    prior, learn_table = _learn(preset["learn_runs"], learn_ss)
    prior.save(out / "prior.npz")
    seen = _seen_patterns(prior)
    rows: list[dict] = learn_table.to_dict("records")
    infos: list[dict] = []
    for part, ss, allowed, slip in (("seen", seen_ss, seen, 0.1),
                                    ("unseen", unseen_ss, None, 0.1),
                                    ("changed", ch_ss, seen, 0.3)):
        for i, unit_ss in enumerate(ss.spawn(preset["seeds"])):
            r, info = _transfer_unit(part, i, preset["runs"], prior, allowed, slip, unit_ss)
            rows += r
            infos.append(info)
    from ramrl.studies import _transfer_robot as robot
    r_rows, r_infos, r_files = robot.run_robot_parts(out, robot.robot_preset(quick), robot_ss)
    rows, infos = rows + r_rows, infos + r_infos
    table = pd.DataFrame(rows)
    summary = summarize(table, infos, prior, seen)
    summary["robot"] = robot.summarize_robot(table, infos)
    summary["config"] = {"study": "transfer", "root_seed": root_seed, **preset}
    summary["units"] = infos
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    atomic_write_bytes(out / "episodes.parquet", buf.getvalue())
    atomic_write_bytes(out / "episodes.csv", table.to_csv(index=False).encode())
    files = [str(out / "episodes.parquet"), str(out / "prior.npz"), *r_files]
    seen_rows = table[table.part == "seen"].copy()
    if not seen_rows.empty:
        vs = {(i["part"], i["seed"]): i["v_star"] for i in infos}
        seen_rows["policy_value"] = [pv / vs[("seen", sd)] for pv, sd in
                                     zip(seen_rows.policy_value, seen_rows.seed, strict=True)]
        seen_rows = seen_rows.rename(columns={"variant": "agent", "seed": "experiment"})
        seen_rows["episode"] = seen_rows["episode"] - 1
        files += [str(p) for p in plot_learning_curves(seen_rows, out, v_star=1.0,
                                                       max_runs=None, stem="transfer-seen")]
    summary["seconds_this_call"] = time.perf_counter() - t0
    atomic_write_json(out / "summary.json", jsonable(summary))
    atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
    return {"summary": json.loads(json.dumps(jsonable(summary))), "files": files,
            "seconds": time.perf_counter() - t0}


@click.command("transfer", cls=RamrlCommand)
@click.option("--out", "out", default="results/transfer", show_default=True,
              type=click.Path(file_okay=False), help="Results folder.")
@click.option("--quick", is_flag=True, help="A seconds-long run (CI): 2 seeds x 3 runs.")
@click.option("--seeds", default=None, type=BoundedInt(1, MAX_EXPERIMENTS),
              help="Layouts (seeds) per part [default 50; quick 2].")
@click.option("--runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs per layout and learner [default 30; quick 3].")
@click.option("--learn-runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs on the marble maze that learn the prior [default 500; quick 30].")
@click.option("--seed", "root_seed", default=2014, show_default=True,
              type=BoundedInt(0, MAX_SEED), help="Root seed.")
def command(out: str, quick: bool, seeds: int | None, runs: int | None,
            learn_runs: int | None, root_seed: int) -> None:
    """Transfer (issue 14): a marble-maze prior on generated mazes, and changed dynamics.

    Writes episodes.parquet/csv, prior.npz (the type model file), transfer-seen*.png/svg,
    summary.md/json. The default run takes 2 to 5 minutes on one core plus the robot
    parts' 10 to 25 (docs/transfer.md states the measured wall times); --quick takes seconds.
    """
    result = reproduce_transfer(out, quick=quick, seeds=seeds, runs=runs,
                                learn_runs=learn_runs, root_seed=root_seed)
    click.echo(summary_markdown(result["summary"]))
    click.echo(f"Files: {', '.join(result['files'])} ({result['seconds']:.0f} s)")
