"""The robot part of ``ramrl reproduce transfer`` (issue 14): relocate the robot's model.

Leffler, Littman & Edmunds (AAAI 2007), section "Robotic Experiments": the robot's types
are the surfaces the overhead camera sees; t(c, a, .) is how a surface moves the robot,
wherever it lies. Issue 14's target: "The robot in a room with the cloth moved follows a
near-optimal path from run 1 (policy value >= 95% of the optimum after run 1); with a new
surface it re-learns only that surface's pairs."

Steps (each a row group of ``episodes.parquet``, column ``part``):

* ``robot-learn``: RAM-Rmax (M = 4, gamma = 1, ``outcome_source="info"``: Figure 5's
  learner, with replan ``doubling``) in the default room (:func:`ramrl.envs.robot.
  default_room`: wood with a cloth runner) for ``learn_runs`` runs. Its
  :class:`~ramrl.agents.type_model.TypeModel` (types ``wood``, ``cloth``) is written as
  ``robot_prior.npz``.
* ``robot-moved``: :func:`moved_room`, the same start, goal and surfaces with the cloth
  moved (a patch across the straight line from start to goal instead of the runner):
  RAM-Rmax with the prior (weight 1, the change test on, alpha = 0.01) vs without, one
  seed per (start-jitter and noise) stream, ``runs`` runs each.
* ``robot-new``: :func:`new_surface_room`, the default room plus a third surface,
  ``carpet`` (forward 0.55, turn 0.6 of wood; :data:`NEW_SURFACE`), laid beside the runner
  where the default room's best path runs: with the prior vs without. The prior covers
  wood and cloth; the carpet's three pairs are unknown at step 1 and learned as usual.

**Policy value.** After every run (and a forced solve), the exact value from the nominal
start's state of the learner's greedy policy (lowest action among ties) on the true RAM of
that room (:func:`ramrl.studies._robot._policy_value`, NaN if it may not terminate), over
the optimum V* = the solve of that same true RAM at gamma = 1, as Figure 5 and the
resolution study measure it. "Value after run 1 / V*" is that ratio after the first run.

**Re-learned pairs.** ``relearned_`` of the prior agent: the (type, action) pairs whose
change test alarmed. Target: none of wood's or cloth's pairs (their dynamics did not
change); the pairs unknown at step 1 and the pairs that became known during the runs are
reported by name.

**Units.** ``ramrl reproduce transfer`` runs these steps as units of its resumable design
(:data:`ramrl.studies.transfer.PARTS`): ``robot-learn`` is one unit
(:func:`learn_robot_prior`; its model file ``robot_prior.npz``), ``robot-moved`` and
``robot-new`` one unit per seed (:func:`robot_unit`). Their seeds are
``SeedSequence(root_seed)``'s child 4, then its child 0 (learn), 1 (moved) or 2 (new), then
the unit's seed: what :func:`run_robot_parts` (all steps in one call, not resumable) gives
with ``ss = SeedSequence(root_seed).spawn(5)[4]``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["NEW_SURFACE", "ROBOT_TARGETS", "learn_robot_prior", "moved_room",
           "new_surface_room", "robot_markdown", "robot_preset", "robot_unit",
           "run_robot_parts", "summarize_robot"]

#: The issue's robot targets, printed beside our numbers.
ROBOT_TARGETS: dict[str, str] = {
    "moved": "room with the cloth moved: near-optimal from run 1 (policy value >= 95% of the "
             "optimum after run 1)",
    "new": "room with a new surface: re-learns only that surface's pairs",
}
#: The third surface: (name, forward factor, turn factor) relative to wood.
NEW_SURFACE: tuple[str, float, float] = ("carpet", 0.55, 0.6)
#: Figure 5's knownness threshold.
M = 4
#: The policy-value target (fraction of V*) after run 1.
VALUE_TARGET = 0.95
PARTS = ("robot-moved", "robot-new")


def moved_room() -> Any:
    """The default room with its cloth moved: start, goal and surfaces unchanged; the cloth
    runner (12 x 78 cm at x 0.22-1.00 m, y 0.55-0.67 m in the default room) is now
    14 x 70 cm at x 0.30-1.00 m, y 0.58-0.72 m: still across the straight line from start
    to goal, so the best path again drives beside it. (Of the
    placements tried, a patch the robot cannot cheaply drive around, or a runner off the
    straight line, makes the cloth irrelevant: the policy that plans cloth as wood is
    then optimal; docs/transfer.md.)"""
    from dataclasses import replace

    from ramrl.envs.robot import default_room

    return replace(default_room(), cloth=((0.30, 0.58, 1.00, 0.72),))


def new_surface_room() -> Any:
    """The default room plus a :data:`NEW_SURFACE` region (x 0.22-1.00 m, y 0.40-0.55 m):
    carpet along the south side of the cloth runner, where the default room's optimal path
    drives on wood."""
    from dataclasses import replace

    from ramrl.envs.robot import default_room

    return replace(default_room(), regions=((NEW_SURFACE[0], (0.22, 0.40, 1.00, 0.55)),))


def robot_preset(quick: bool, seeds: int | None = None, runs: int | None = None,
                 learn_runs: int | None = None) -> dict[str, Any]:
    """The robot part's sizes: ``quick`` (CI) 1 seed x 2 runs after 3 learning runs at
    20 x 20 x 10 with 2,000 model samples; else 10 seeds x 10 runs after 50 learning runs
    (Figure 5's length) at Figure 5's 40 x 40 x 10. ``seeds``, ``runs``, ``learn_runs``
    override (the command's ``--seeds`` etc. apply to the grid parts only)."""
    p: dict[str, Any] = ({"seeds": 1, "runs": 2, "learn_runs": 3, "resolution": (20, 20, 10),
                          "model_samples": 2000} if quick else
                         {"seeds": 10, "runs": 10, "learn_runs": 50,
                          "resolution": (40, 40, 10), "model_samples": 20000})
    for key, val in (("seeds", seeds), ("runs", runs), ("learn_runs", learn_runs)):
        if val is not None:
            p[key] = int(val)
    return p


def _env(room: Any, preset: dict[str, Any]) -> Any:
    from ramrl.envs.robot import RobotNavigationEnv, RobotParams

    params = RobotParams(surfaces=(NEW_SURFACE,))
    return RobotNavigationEnv(resolution=preset["resolution"], room=room, params=params,
                              model_samples=preset["model_samples"])


def _agent(env: Any, seed: np.random.SeedSequence, prior: Any = None,
           prior_weight: float = 1.0) -> Any:
    from ramrl.agents import RAMRmax

    kw: dict[str, Any] = {} if prior is None else {"prior": prior,
                                                   "prior_weight": prior_weight}
    return RAMRmax.from_ram(env.ram_structure, r_max=env.r_max, M=M, gamma=1.0,
                            seed=np.random.default_rng(seed), outcome_source="info",
                            replan="doubling", **kw)


def _runs(part: str, variant: str, seed: int, env: Any, agent: Any, runs: int,
          reset_seed: int) -> list[dict[str, Any]]:
    from ramrl.studies._robot import _policy_value

    start = int(env.discretize(np.array(env.room.start)))
    rows = []
    for e in range(runs):
        obs, _ = env.reset(seed=reset_seed if e == 0 else None)
        agent.begin_episode(obs)
        ret, steps, done = 0.0, 0, False
        while not done:
            a = agent.act(obs)
            nxt, r, term, trunc, info = env.step(a)
            agent.observe(obs, a, r, nxt, term, trunc, info)
            ret += r
            steps += 1
            obs, done = nxt, term or trunc
        agent.replan_now()
        rows.append({"part": part, "variant": variant, "seed": seed, "episode": e + 1,
                     "return": ret, "steps": steps,
                     "unknown_pairs": agent.pairs_ - agent.known_pairs_,
                     "policy_value": _policy_value(env, agent.Q_, start, 1.0),
                     "relearned": int(getattr(agent, "relearned_", np.zeros((0, 3)))
                                      .shape[0])})
    return rows


def _planned_as_wood(env: Any, start: int, v_star: float) -> dict[str, float]:
    """For each surface but wood: the value / V* of the optimal policy of the true model
    with that surface's t replaced by wood's (how much knowing the surface is worth)."""
    from ramrl.planning import solve
    from ramrl.studies._robot import _policy_value

    ram, out = env.ram, {}
    present = np.unique(ram.kappa[~ram.terminal_states])
    for c in present[present != 0]:
        t = np.array(ram.t)
        t[c] = t[0]
        Q = solve(ram.with_t(t), gamma=1.0).Q
        out[env.type_names[c]] = _policy_value(env, Q, start, 1.0) / v_star
    return out


def _live_pairs(env: Any) -> np.ndarray:
    """(k, m) bool: the pairs of the types that occur at a non-terminal state."""
    ram = env.ram
    out = np.zeros((ram.n_types, ram.n_actions), dtype=bool)
    out[np.unique(ram.kappa[~ram.terminal_states])] = True
    return out


def _pair_names(env: Any, mask: np.ndarray) -> list[str]:
    return [f"{env.type_names[c]}/{env.ram.action_names[a]}"
            for c, a in zip(*np.nonzero(mask), strict=True)]


def learn_robot_prior(preset: dict[str, Any], ss: np.random.SeedSequence
                      ) -> tuple[Any, list[dict], dict[str, Any]]:
    """The ``robot-learn`` step: RAM-Rmax without a prior in the default room for
    ``preset["learn_runs"]`` runs (its sizes: :func:`robot_preset`), streams from ``ss``.

    Returns:
        ``(prior, rows, info)``: its :class:`~ramrl.agents.type_model.TypeModel` (types
        ``wood``, ``cloth``), its episode rows, and its numbers (V*, the prior's samples per
        pair, the preset) for :func:`summarize_robot`.
    """
    from ramrl.agents import TypeModel
    from ramrl.envs.robot import default_room
    from ramrl.planning import solve

    env = _env(default_room(), preset)
    a_ss, e_ss = ss.spawn(2)
    agent = _agent(env, a_ss)
    start = int(env.discretize(np.array(env.room.start)))
    v_star = float(solve(env.ram, gamma=1.0).V[start])
    rows = _runs("robot-learn", "no-prior", 0, env, agent, preset["learn_runs"],
                 int(e_ss.generate_state(1)[0]))
    prior = TypeModel.from_agent(agent, env.ram, source=(
        f"robot, default room, {preset['learn_runs']} runs, M = {M}, "
        f"{'x'.join(map(str, preset['resolution']))}"))
    info = {"part": "robot-learn", "seed": 0, "v_star": v_star, "prior": repr(prior),
            "prior_z": {f"{c}/{a}": float(prior.z[i, j])
                        for i, c in enumerate(prior.type_names)
                        for j, a in enumerate(prior.action_names)},
            "preset": {k: list(x) if isinstance(x, tuple) else x for k, x in preset.items()},
            "new_surface": list(NEW_SURFACE)}
    return prior, rows, info


def robot_unit(part: str, seed: int, preset: dict[str, Any], prior: Any,
               ss: np.random.SeedSequence, prior_weight: float = 1.0
               ) -> tuple[list[dict], dict[str, Any]]:
    """One seed of ``part`` (``"robot-moved"`` or ``"robot-new"``): RAM-Rmax with
    ``prior`` (weight ``prior_weight``, the change test on) and without, ``preset["runs"]``
    runs each from the same start-jitter and noise stream, all streams from ``ss``.

    Returns:
        ``(rows, info)``: its episode rows, and its numbers (V*, the pairs unknown at step
        1, learned, re-learned and still unknown, by name) for :func:`summarize_robot`.
    """
    from ramrl.planning import solve

    env = _env(moved_room() if part == "robot-moved" else new_surface_room(), preset)
    start = int(env.discretize(np.array(env.room.start)))
    v_star = float(solve(env.ram, gamma=1.0).V[start])
    a_ss, e_ss = ss.spawn(2)
    reset_seed = int(e_ss.generate_state(1)[0])
    info: dict[str, Any] = {"part": part, "seed": seed, "v_star": v_star,
                            "types": list(env.type_names)}
    if seed == 0:          # the room and its true model are the same for every seed
        info["planned_as_wood"] = _planned_as_wood(env, start, v_star)
    rows: list[dict] = []
    for variant, vs in zip(("prior", "no-prior"), a_ss.spawn(2), strict=True):
        agent = _agent(env, vs, prior if variant == "prior" else None, prior_weight)
        live = _live_pairs(env)
        known0 = agent.known_.copy()
        rows += _runs(part, variant, seed, env, agent, preset["runs"], reset_seed)
        if variant == "prior":
            rel = agent.relearned_
            info["unknown_at_step_1"] = _pair_names(env, live & ~known0)
            info["learned"] = _pair_names(env, live & ~known0 & agent.known_)
            info["relearned"] = [f"{env.type_names[c]}/{env.ram.action_names[a]}"
                                 for _, c, a in rel]
            info["relearned_steps"] = [int(s) for s, _, _ in rel]
            info["unknown_at_end"] = _pair_names(env, live & ~agent.known_)
    return rows, info


def run_robot_parts(out_dir: str | Path, preset: dict[str, Any],
                    ss: np.random.SeedSequence) -> tuple[list[dict], list[dict], list[str]]:
    """Learn the prior in the default room, write ``robot_prior.npz``, run both rooms.

    Returns:
        ``(rows, infos, files)``: episode rows (the columns of the transfer table), one
        info dict per (part, seed) (the learning run's first, with the prior and the
        preset), and the files written.
    """
    t0 = time.perf_counter()
    learn_ss, moved_ss, new_ss = ss.spawn(3)
    prior, rows, learn_info = learn_robot_prior(preset, learn_ss)
    path = Path(out_dir) / "robot_prior.npz"
    prior.save(path)
    learn_info["seconds"] = time.perf_counter() - t0
    infos: list[dict] = [learn_info]
    for part, part_ss in zip(PARTS, (moved_ss, new_ss), strict=True):
        for i, unit_ss in enumerate(part_ss.spawn(preset["seeds"])):
            t0 = time.perf_counter()
            r, info = robot_unit(part, i, preset, prior, unit_ss)
            rows += r
            infos.append({**info, "seconds": time.perf_counter() - t0})
    return rows, infos, [str(path)]


def summarize_robot(table: pd.DataFrame, infos: list[dict]) -> dict[str, Any]:
    """The robot parts' numbers and targets (``summary["robot"]``); {} without them.
    ``seconds`` is the robot units' compute time summed (each unit's ``seconds``, measured
    when it ran: a resumed run's units may come from several calls)."""
    cfg = next((i for i in infos if i.get("part") == "robot-learn"), None)
    if cfg is None:
        return {}
    seconds = sum(float(i.get("seconds", 0.0)) for i in infos
                  if str(i.get("part", "")).startswith("robot-"))
    out: dict[str, Any] = {"targets": ROBOT_TARGETS, "prior": cfg["prior"],
                           "prior_samples": cfg["prior_z"], "preset": cfg["preset"],
                           "new_surface": cfg["new_surface"], "seconds": seconds}
    for part in PARTS:
        sub = table[table.part == part]
        units = [i for i in infos if i.get("part") == part]
        v_star = {i["seed"]: i["v_star"] for i in units}
        p: dict[str, Any] = {"seeds": len(units),
                             "v_star": float(np.mean([i["v_star"] for i in units])),
                             "planned_as_wood": next((i["planned_as_wood"] for i in units
                                                      if "planned_as_wood" in i), {})}
        for variant, df in sub.groupby("variant"):
            first = df[df.episode == 1]
            ratio = (first.policy_value / first.seed.map(v_star)).to_numpy(dtype=float)
            finite = ratio[np.isfinite(ratio)]
            p[str(variant)] = {
                "value_after_run_1_over_v_star_min": (float(finite.min()) if finite.size
                                                      else None),
                "value_after_run_1_over_v_star_median": (float(np.median(finite))
                                                         if finite.size else None),
                "improper_after_run_1": int((~np.isfinite(ratio)).sum()),
                "at_least_95_after_run_1": int((finite >= VALUE_TARGET).sum()),
                "steps_run_1_mean": float(first.steps.mean()),
                "cumulative_reward_mean": float(df.groupby("seed")["return"].sum().mean()),
                "unknown_pairs_after_run_1_max": int(first.unknown_pairs.max())}
        p["unknown_at_step_1"] = sorted({x for i in units for x in i["unknown_at_step_1"]})
        p["learned"] = sorted({x for i in units for x in i["learned"]})
        p["relearned"] = sorted({x for i in units for x in i["relearned"]})
        p["relearned_seeds"] = sum(bool(i["relearned"]) for i in units)
        p["unknown_at_end"] = sorted({x for i in units for x in i["unknown_at_end"]})
        out[part] = p
    mv = out["robot-moved"].get("prior", {})
    vmin = mv.get("value_after_run_1_over_v_star_min")
    out["moved_met"] = bool(vmin is not None and vmin >= VALUE_TARGET
                            and mv.get("improper_after_run_1", 1) == 0)
    nw = out["robot-new"]
    new = NEW_SURFACE[0]
    only_new = all(x.startswith(new + "/") for x in nw["unknown_at_step_1"] + nw["relearned"])
    out["new_met"] = bool(only_new and nw["unknown_at_step_1"]
                          and not nw["unknown_at_end"])
    return out


def _f(x: Any) -> str:
    if x is None:
        return "never"
    return f"{x:.3f}" if isinstance(x, float) else str(x)


def robot_markdown(r: dict[str, Any]) -> str:
    """The robot rows of ``summary.md``: numbers per part and learner, then the targets.
    Names are listed sorted (the numbers come back from JSON, whose objects keep no
    order), so a resumed run prints what an uninterrupted one does."""
    if not r:
        return "The robot part was not run.\n"
    pre = r["preset"]
    lines = ["## The robot (k surfaces)", "",
             f"Prior: {r['prior']}; samples per pair: "
             + ", ".join(f"{k} {v:g}" for k, v in sorted(r["prior_samples"].items())) + ".",
             f"Third surface: {r['new_surface'][0]} (forward {r['new_surface'][1]}, turn "
             f"{r['new_surface'][2]} of wood). Resolution "
             f"{'x'.join(map(str, pre['resolution']))}, {pre['seeds']} seeds x {pre['runs']} "
             f"runs, M = {M}.", "",
             "| part | learner | seeds | V* (mean) | value after run 1 / V* (min, median) "
             "| seeds >= 95% | steps of run 1 (mean) | cumulative reward (mean) |",
             "|---|---|---|---|---|---|---|---|"]
    for part in PARTS:
        p = r.get(part, {})
        for variant in ("prior", "no-prior"):
            a = p.get(variant)
            if not a:
                continue
            bad = a["improper_after_run_1"]
            lines.append(
                f"| {part} | {variant} | {p['seeds']} | {p['v_star']:.3f} | "
                f"{_f(a['value_after_run_1_over_v_star_min'])}, "
                f"{_f(a['value_after_run_1_over_v_star_median'])}"
                f"{f' ({bad} improper)' if bad else ''}"
                f" | {a['at_least_95_after_run_1']} | {a['steps_run_1_mean']:.1f} | "
                f"{a['cumulative_reward_mean']:.2f} |")
    mv, nw = r["robot-moved"], r["robot-new"]
    pr = mv.get("prior", {})
    lines += ["", "How much the surfaces matter: the optimal policy of the true model with a "
              "surface planned as wood earns, of V*: " + "; ".join(
                  f"{part}: " + ", ".join(
                      f"{k} {'improper' if x is None or not np.isfinite(x) else f'{x:.3f}'}"
                      for k, x in sorted(r[part]["planned_as_wood"].items()))
                  for part in PARTS if r.get(part, {}).get("planned_as_wood")) + "."]
    lines += ["", "| paper/issue target | ours | met |", "|---|---|---|",
              f"| {ROBOT_TARGETS['moved']} | with the prior: value after run 1 / V* min "
              f"{_f(pr.get('value_after_run_1_over_v_star_min'))} over {mv['seeds']} seeds; "
              f"unknown pairs at step 1: {', '.join(mv['unknown_at_step_1']) or 'none'}; "
              f"re-learned: {', '.join(mv['relearned']) or 'none'} | "
              f"{'met' if r['moved_met'] else 'not met'} |",
              f"| {ROBOT_TARGETS['new']} | unknown at step 1: "
              f"{', '.join(nw['unknown_at_step_1']) or 'none'}; learned: "
              f"{', '.join(nw['learned']) or 'none'}; re-learned (change test): "
              f"{', '.join(nw['relearned']) or 'none'}; still unknown after the runs: "
              f"{', '.join(nw['unknown_at_end']) or 'none'} | "
              f"{'met' if r['new_met'] else 'not met'} |", ""]
    return "\n".join(lines) + "\n"
