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

* ``robot-learn``, ``robot-moved``, ``robot-new``: the robot (k surfaces), in
  :mod:`ramrl.studies._transfer_robot`: a prior learned in the default room
  (``robot_prior.npz``), carried to a room with the cloth moved and to one with a third
  surface. Their sizes are their own (:func:`~ramrl.studies._transfer_robot.robot_preset`,
  the ``robot`` entry of the preset); ``seeds``, ``runs``, ``learn_runs``, the given prior
  and its weight are the grid parts'.

False alarms are the re-learned pairs of the prior agents in ``seen`` and ``unseen``
(unchanged dynamics), with Clopper-Pearson intervals over seeds (scipy.stats).

**Units and resuming.** Each part is a set of :class:`TransferUnit` (one layout or robot
seed: its learners and runs); each prior is learned by one unit of :data:`LEARN_PARTS`
(``learn``, ``robot-learn``), which writes its type model file (``prior.npz``,
``robot_prior.npz``) before its rows. A unit is stored as ``units/<name>.json`` (the
unit's numbers, with the content sha256 of the prior it used or made) and then
``units/<name>.parquet`` (its rows; written last, its presence marks the unit finished).
Rerunning the same command resumes: finished units are read back, not recomputed, and the
tables equal those of an uninterrupted run (every unit's rows depend only on its own seeds
and its prior). ``config.json`` holds the parameters (the robot's sizes too, and the
prior's path and sha256 when given with ``--prior``): a rerun with other parameters or
another prior is refused; ``--fresh`` moves the old folder aside. A new part is one entry
of :data:`PARTS` (its seed index, its unit function and the learn part of its prior).
"""

from __future__ import annotations

import io
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from ramrl._click import (
    MAX_EXPERIMENTS,
    MAX_PRIOR_WEIGHT,
    MAX_RUNS,
    MAX_SEED,
    BoundedInt,
    FiniteFloat,
    RamrlCommand,
)
from ramrl._json import jsonable
from ramrl.errors import CheckpointError, ResultsError
from ramrl.studies import _transfer_robot as robot

__all__ = ["LEARN_PARTS", "PARTS", "TARGETS", "LearnPart", "Part", "TransferUnit",
           "clopper_pearson", "command", "reproduce_transfer", "summary_markdown",
           "transfer_units"]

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
                   slip: float, ss: np.random.SeedSequence,
                   prior_weight: float = 1.0) -> tuple[list[dict], dict]:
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
        kw: dict[str, Any] = ({"prior": prior, "prior_weight": prior_weight}
                              if variant == "prior" else {})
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


# ---------------------------------------------------------------------------------------
# Units: what is stored, resumed and never recomputed
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TransferUnit:
    """One unit: a prior's learning (``part`` one of :data:`LEARN_PARTS`), or one layout
    (robot: one seed) of a part of :data:`PARTS` with its learners and runs."""

    part: str
    seed: int
    runs: int
    root_seed: int
    prior_weight: float = 1.0

    @property
    def name(self) -> str:
        """The file stem under ``units/``."""
        return f"{self.part}-r{self.runs}-s{self.seed:03d}"

    def seed_sequence(self) -> np.random.SeedSequence:
        """``SeedSequence(root_seed)``'s child of the part (:attr:`Part.index`, a path of
        children for the robot's), then its child ``seed``; a learn unit's is
        :attr:`LearnPart.key` itself. A unit's streams depend on nothing else."""
        if self.part in LEARN_PARTS:
            return np.random.SeedSequence(self.root_seed,
                                          spawn_key=LEARN_PARTS[self.part].key)
        index = PARTS[self.part].index
        key = (index,) if isinstance(index, int) else tuple(index)
        return np.random.SeedSequence(self.root_seed, spawn_key=(*key, self.seed))


@dataclass(frozen=True)
class Context:
    """What the units of every part share: the priors (learn part -> type model), the
    patterns the maze prior has seen, and the run's preset (the robot's sizes)."""

    priors: dict[str, Any]
    seen: list[str] = field(default_factory=list)
    preset: dict[str, Any] = field(default_factory=dict)

    @property
    def prior(self) -> Any:
        """The maze prior (learned by ``learn`` or given with ``--prior``)."""
        return self.priors["learn"]


@dataclass(frozen=True)
class Part:
    """One kind of unit.

    Attributes:
        index: its child of the root seed, or a path of children (``(4, 1)``: child 1 of
            child 4); fixed once results exist: it sets the seeds.
        run: ``run(unit, context) -> (rows, info)``: the unit's rows (one per run and
            learner, the columns of ``episodes.parquet``) and its JSON-able numbers for the
            summary.
        count: the preset key giving its number of units (``"seeds"``).
        prior: the :data:`LEARN_PARTS` entry whose type model its prior agents start from.
        sizes: the preset entry holding its ``count`` and ``runs`` (``"robot"``:
            :func:`~ramrl.studies._transfer_robot.robot_preset`), or None for the preset
            itself (the grid parts).
    """

    index: int | tuple[int, ...]
    run: Callable[[TransferUnit, Context], tuple[list[dict], dict]]
    count: str = "seeds"
    prior: str = "learn"
    sizes: str | None = None


@dataclass(frozen=True)
class LearnPart:
    """A part of one unit that learns a prior, written as a type model file before the
    unit's rows.

    Attributes:
        key: its seeds: ``SeedSequence(root_seed, spawn_key=key)`` (fixed once results
            exist).
        file: the type model file it writes in the results folder.
        run: ``run(unit, preset) -> (model, rows, info)``: the learned
            :class:`~ramrl.agents.type_model.TypeModel`, the unit's rows and its JSON-able
            numbers.
        sizes: the preset entry holding its ``learn_runs`` (None: the preset itself).
    """

    key: tuple[int, ...]
    file: str
    run: Callable[[TransferUnit, dict[str, Any]], tuple[Any, list[dict], dict]]
    sizes: str | None = None


def _maze_part(unit: TransferUnit, ctx: Context, *, restrict: bool,
               slip: float) -> tuple[list[dict], dict]:
    return _transfer_unit(unit.part, unit.seed, unit.runs, ctx.prior,
                          ctx.seen if restrict else None, slip, unit.seed_sequence(),
                          unit.prior_weight)


def _robot_part(unit: TransferUnit, ctx: Context) -> tuple[list[dict], dict]:
    sizes = {**ctx.preset["robot"], "runs": unit.runs}
    return robot.robot_unit(unit.part, unit.seed, sizes, ctx.priors["robot-learn"],
                            unit.seed_sequence(), unit.prior_weight)


def _maze_learn(unit: TransferUnit, preset: dict[str, Any]) -> tuple[Any, list[dict], dict]:
    model, table = _learn(unit.runs, unit.seed_sequence())
    return model, table.to_dict("records"), {"part": "learn"}


def _robot_learn(unit: TransferUnit, preset: dict[str, Any]) -> tuple[Any, list[dict], dict]:
    return robot.learn_robot_prior({**preset["robot"], "learn_runs": unit.runs},
                                   unit.seed_sequence())


#: The units that learn a prior: name -> :class:`LearnPart`. Each comes just before the
#: first part of :data:`PARTS` that uses its prior. ``--prior FILE`` replaces ``learn``
#: only: a maze type model does not apply to the robot, whose prior is still learned.
LEARN_PARTS: dict[str, LearnPart] = {
    "learn": LearnPart((0,), "prior.npz", _maze_learn),
    "robot-learn": LearnPart((4, 0), "robot_prior.npz", _robot_learn, sizes="robot"),
}

#: The parts, in the order of the tables: name -> :class:`Part`. The robot's seeds are
#: the root's child 4 (the first four children are the grid's), then 1 or 2 (0: learn).
PARTS: dict[str, Part] = {
    "seen": Part(1, partial(_maze_part, restrict=True, slip=0.1)),
    "unseen": Part(2, partial(_maze_part, restrict=False, slip=0.1)),
    "changed": Part(3, partial(_maze_part, restrict=True, slip=0.3)),
    "robot-moved": Part((4, 1), _robot_part, prior="robot-learn", sizes="robot"),
    "robot-new": Part((4, 2), _robot_part, prior="robot-learn", sizes="robot"),
}


def transfer_units(preset: dict[str, Any], root_seed: int, *, learn: bool = True,
                   prior_weight: float = 1.0) -> list[TransferUnit]:
    """Every unit of a run with ``preset`` (``runs``, ``learn_runs``, ``seeds`` of the grid
    parts, and ``robot``: :func:`~ramrl.studies._transfer_robot.robot_preset`), in the
    order of the tables: each part of :data:`PARTS`, the unit learning its prior just
    before the first part that uses it. ``learn=False`` (the maze prior is given) leaves
    out ``learn``; ``prior_weight`` is the maze prior's (the robot's prior has weight 1)."""
    units: list[TransferUnit] = []
    learned: set[str] = set() if learn else {"learn"}
    for part, spec in PARTS.items():
        if spec.prior not in learned:
            lp = LEARN_PARTS[spec.prior]
            lsizes = preset if lp.sizes is None else preset[lp.sizes]
            units.append(TransferUnit(spec.prior, 0, int(lsizes["learn_runs"]), root_seed))
            learned.add(spec.prior)
        sizes = preset if spec.sizes is None else preset[spec.sizes]
        weight = prior_weight if spec.prior == "learn" else 1.0
        units += [TransferUnit(part, i, int(sizes["runs"]), root_seed, weight)
                  for i in range(int(sizes[spec.count]))]
    return units


def _write_unit(units_dir: Path, unit: TransferUnit, rows: list[dict], info: dict,
                sha: str) -> None:
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    frame = pd.DataFrame(rows)
    info = {**info, "unit": asdict(unit), "rows": len(frame), "prior_sha256": sha}
    atomic_write_json(units_dir / f"{unit.name}.json", jsonable(info))
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    # The rows last: their file marks the unit finished.
    atomic_write_bytes(units_dir / f"{unit.name}.parquet", buf.getvalue())


def _read_unit(units_dir: Path, unit: TransferUnit,
               sha: str | None) -> tuple[pd.DataFrame, dict] | None:
    """A finished unit's (rows, info), or None: not finished, damaged (set aside as
    ``*.damaged``), another unit's, or made with another prior than ``sha``."""
    rows_path = units_dir / f"{unit.name}.parquet"
    info_path = units_dir / f"{unit.name}.json"
    if not rows_path.is_file():
        return None
    try:
        frame = pd.read_parquet(rows_path)
        info = json.loads(info_path.read_text())
        ok = (info["unit"] == json.loads(json.dumps(asdict(unit))) and info["rows"] == len(frame)
              and (sha is None or info["prior_sha256"] == sha))
    except Exception:  # noqa: BLE001 -- unreadable or incomplete: redo the unit
        ok = False
    if not ok:
        for f in (rows_path, info_path):
            if f.exists():
                os.replace(f, f.with_name(f.name + ".damaged"))
        return None
    return frame, info


def _learned_prior(out: Path, unit: TransferUnit,
                   preset: dict[str, Any]) -> tuple[Any, pd.DataFrame, dict, bool]:
    """A learn unit's prior (its :attr:`LearnPart.file`), rows and info: read back if
    finished and intact (the file's content sha256 is the unit's), else learned (again).
    The last item says whether it was learned in this call."""
    from ramrl.agents import TypeModel

    spec = LEARN_PARTS[unit.part]
    units_dir = out / "units"
    done = _read_unit(units_dir, unit, None)
    if done is not None:
        try:
            model = TypeModel.load(out / spec.file)
        except CheckpointError:
            model = None
        if model is not None and model.fingerprint() == done[1]["prior_sha256"]:
            return model, done[0], done[1], False
        for f in (units_dir / f"{unit.name}.parquet", units_dir / f"{unit.name}.json"):
            os.replace(f, f.with_name(f.name + ".damaged"))
    t0 = time.perf_counter()
    model, rows, info = spec.run(unit, preset)
    model.save(out / spec.file)
    _write_unit(units_dir, unit, rows, {**info, "seconds": time.perf_counter() - t0},
                model.fingerprint())
    done = _read_unit(units_dir, unit, model.fingerprint())
    if done is None:
        raise ResultsError(f"{units_dir / unit.name}: written but not readable back")
    return model, done[0], done[1], True


def _check_prior(model: Any, path: str | None) -> None:
    """A given prior must fit the generated mazes (their actions, outcomes and wall-pattern
    type names) and have seen a pattern (the ``seen`` part's layouts use only those).

    Raises:
        ValidationError: naming the prior and the mismatch.
    """
    from ramrl.envs.layout import load_layout
    from ramrl.errors import ValidationError

    try:
        model.align(load_layout("marble_maze").ram)
    except ValidationError as exc:
        raise ValidationError(f"prior {path!r} does not fit this agent (the maze's types, "
                              f"actions and outcomes): {exc}") from None
    if not _seen_patterns(model):
        raise ValidationError(f"prior {path!r} has seen no wall pattern (all four actions "
                              f"with z >= M = {M}): the seen part has no layout to transfer "
                              f"to")


def _prepare(out: Path, config: dict[str, Any], fresh: bool) -> None:
    """Create or reopen ``out`` for ``config``: refuse one made with another config (or not
    a transfer folder), or move it aside first with ``fresh`` (nothing is deleted)."""
    from ramrl.experiments.storage import atomic_write_json, config_differences

    cfg_path = out / "config.json"

    def stored() -> dict[str, Any] | None:
        if not cfg_path.is_file():
            return None
        try:
            old = json.loads(cfg_path.read_text())
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{cfg_path}: unreadable ({exc}); use --fresh to move the "
                               f"folder aside") from None
        return old if isinstance(old, dict) else {}

    if fresh and out.is_dir() and any(out.iterdir()):
        old = stored()
        if old is None or old.get("study") != "transfer":
            raise ResultsError(f"refusing to move {out} aside (--fresh): it has no "
                               f"config.json of a transfer run; move or delete it yourself")
        aside = out.with_name(f"{out.name}.old-{time.strftime('%Y%m%d-%H%M%S')}")
        os.rename(out, aside)
    out.mkdir(parents=True, exist_ok=True)
    old = stored()
    if old is None and any(p for p in out.iterdir() if not p.name.startswith(".")):
        raise ResultsError(f"{out} is not empty and has no config.json: not a resumable "
                           f"transfer folder (or written before transfer resumed); use "
                           f"another --out")
    if old is not None:
        diffs = config_differences(old, config)
        if diffs:
            raise ResultsError(f"{out} holds a transfer run of another config ({cfg_path}); "
                               f"refusing to resume. Differences (stored -> requested): "
                               + "; ".join(diffs) + ". Use --fresh to move it aside, or "
                               "another --out.")
    atomic_write_json(cfg_path, config)


def _elbow(values: np.ndarray, v_star: float, frac: float = 0.9) -> int | None:
    from ramrl.studies.figure4 import elbow

    return elbow(values, v_star, frac)


def summarize(table: pd.DataFrame, infos: list[dict], prior: Any,
              seen: list[str]) -> dict[str, Any]:
    """The numbers of ``summary.json``."""
    s: dict[str, Any] = {"targets": TARGETS, "prior": repr(prior), "seen_patterns": seen,
                         "parts": {}}
    vstar = {(i["part"], i["seed"]): i["v_star"] for i in infos if "v_star" in i}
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
    lines += ["", robot.robot_markdown(s.get("robot", {}))]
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
                       learn_runs: int | None = None, root_seed: int = 2014,
                       prior: str | os.PathLike | None = None,
                       prior_weight: float | None = None, fresh: bool = False,
                       progress: bool = False) -> dict[str, Any]:
    """Run (or resume) the study and write episodes.parquet/csv, prior.npz, plots,
    summary.md/json.

    ``quick`` (CI): 2 seeds x 3 runs per grid part after 30 learning runs, the robot's
    quick sizes: seconds. The default: 50 seeds x 30 runs per grid part after 500 learning
    runs, and the robot's 10 seeds x 10 runs after 50 (see docs/transfer.md for the wall
    times). ``seeds``, ``runs``, ``learn_runs`` set the grid parts; the robot parts have
    their own sizes (:func:`ramrl.studies._transfer_robot.robot_preset`). Resumable
    (module docstring): a rerun computes only the units that are not finished.

    Args:
        prior: a type model file to use instead of the ``learn`` part (its path and content
            sha256 are part of the config; a copy is written as ``prior.npz``). The robot
            parts still learn their own prior (``robot-learn``): a maze type model does not
            apply to the robot.
        prior_weight: w, the maze prior's counts x w are the pseudo-counts (default 1); the
            robot's prior has weight 1.
        fresh: move an existing results folder aside first.
        progress: print a line per finished unit (stderr).

    Returns:
        ``{"summary": dict, "files": [...], "seconds": float}``.

    Raises:
        CheckpointError: ``prior`` is missing or not a type model file.
        ResultsError: ``out_dir`` holds a run of another config (or another prior).
    """
    from ramrl.agents import TypeModel
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    t0 = time.perf_counter()
    preset: dict[str, Any] = {"seeds": 2, "runs": 3, "learn_runs": 30} if quick else \
        {"seeds": 50, "runs": 30, "learn_runs": 500}
    for key, val in (("seeds", seeds), ("runs", runs), ("learn_runs", learn_runs)):
        if val is not None:
            preset[key] = int(val)
    weight = 1.0 if prior_weight is None else float(prior_weight)
    given = None if prior is None else TypeModel.load(prior)   # checked before any file
    prior_path = None if prior is None else os.path.abspath(os.fspath(prior))
    if given is not None:
        _check_prior(given, prior_path)
    preset["robot"] = robot.robot_preset(quick)
    out = Path(out_dir)
    config: dict[str, Any] = json.loads(json.dumps(jsonable(
        {"study": "transfer", "root_seed": root_seed, **preset, "prior_weight": weight,
         "prior": None})))
    if given is not None:
        config["learn_runs"] = None
        config["prior"] = {"path": prior_path, "sha256": given.fingerprint()}
    _prepare(out, config, fresh)
    units = transfer_units(preset, root_seed, learn=given is None, prior_weight=weight)
    units_dir = out / "units"
    units_dir.mkdir(exist_ok=True)
    priors: dict[str, Any] = {}
    if given is not None:
        priors["learn"] = given
        given.save(out / "prior.npz")
    seen: list[str] | None = None       # the patterns of the maze prior, once it is known
    rows: list[dict] = []
    infos: list[dict] = []
    for unit in units:
        if unit.part in LEARN_PARTS:
            model, frame, info, learned = _learned_prior(out, unit, preset)
            priors[unit.part] = model
            if progress and learned:
                click.echo(f"done {unit.name}", err=True)
        else:
            if seen is None:
                seen = _seen_patterns(priors["learn"])
            sha = priors[PARTS[unit.part].prior].fingerprint()
            done = _read_unit(units_dir, unit, sha)
            if done is None:
                t1 = time.perf_counter()
                r, info = PARTS[unit.part].run(unit, Context(priors, seen, preset))
                _write_unit(units_dir, unit, r, {**info, "seconds": time.perf_counter() - t1},
                            sha)
                done = _read_unit(units_dir, unit, sha)
                if done is None:
                    raise ResultsError(f"{units_dir / unit.name}: written but not readable "
                                       f"back")
                if progress:
                    click.echo(f"done {unit.name}", err=True)
            frame, info = done
        rows += frame.to_dict("records")
        infos.append(info)
    table = pd.DataFrame(rows)
    summary = summarize(table, infos, priors["learn"], seen or [])
    summary["robot"] = robot.summarize_robot(table, infos)
    summary["config"] = config
    summary["units"] = infos
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    atomic_write_bytes(out / "episodes.parquet", buf.getvalue())
    atomic_write_bytes(out / "episodes.csv", table.to_csv(index=False).encode())
    files = [str(out / "episodes.parquet")]
    files += [str(out / LEARN_PARTS[name].file) for name in LEARN_PARTS if name in priors]
    seen_rows = table[table.part == "seen"].copy()
    if not seen_rows.empty:
        vs = {(i["part"], i["seed"]): i["v_star"] for i in infos if "v_star" in i}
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
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--quick", is_flag=True, help="A seconds-long run (CI): 2 seeds x 3 runs "
              "(the robot 1 seed x 2 runs at 20x20x10).")
@click.option("--seeds", default=None, type=BoundedInt(1, MAX_EXPERIMENTS),
              help="Layouts (seeds) per grid part [default 50; quick 2].")
@click.option("--runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs per layout and learner of the grid parts [default 30; quick 3].")
@click.option("--learn-runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs on the marble maze that learn the prior [default 500; quick 30].")
@click.option("--prior", default=None, type=click.Path(exists=True, dir_okay=False),
              help="A type model file to transfer to the mazes instead of learning one on "
                   "the marble maze (the learn part is skipped; the robot still learns "
                   "its own).")
@click.option("--prior-weight", default=None,
              type=FiniteFloat(0, MAX_PRIOR_WEIGHT, low_open=True),
              help="Weight w of the maze prior's counts as pseudo-counts [default 1].")
@click.option("--seed", "root_seed", default=2014, show_default=True,
              type=BoundedInt(0, MAX_SEED), help="Root seed.")
@click.option("--fresh", is_flag=True, help="Move an existing results folder aside first.")
@click.option("--progress", is_flag=True, help="Print a line per finished unit.")
def command(out: str, quick: bool, seeds: int | None, runs: int | None,
            learn_runs: int | None, prior: str | None, prior_weight: float | None,
            root_seed: int, fresh: bool, progress: bool) -> None:
    """Transfer (issue 14): a marble-maze prior on generated mazes, changed dynamics, and
    the robot's prior in rearranged rooms.

    Writes episodes.parquet/csv, prior.npz and robot_prior.npz (the type model files),
    transfer-seen*.png/svg, summary.md/json, units/. The default run takes 2 to 5 minutes
    on one core plus the robot parts' 10 to 25 (docs/transfer.md states the measured wall
    times); --quick takes seconds. Re-running the same command resumes.
    """
    from ramrl.agents import TypeModel

    if prior is not None:
        try:
            TypeModel.load(prior)
        except CheckpointError as exc:
            raise click.BadParameter(str(exc), param_hint="'--prior'") from None
    result = reproduce_transfer(out, quick=quick, seeds=seeds, runs=runs,
                                learn_runs=learn_runs, root_seed=root_seed, prior=prior,
                                prior_weight=prior_weight, fresh=fresh, progress=progress)
    click.echo(summary_markdown(result["summary"]))
    click.echo(f"Files: {', '.join(result['files'])} ({result['seconds']:.0f} s)")
