"""The combination-lock reproduction: steps to the goal vs n for each knowledge setting.

Leffler, Littman & Edmunds (AAAI 2007), section "Learning Problems and Analysis": a learner
that knows only eta, or only kappa, needs Omega(m n^2) steps to first reach the goal of a
RAM combination lock; one that knows both reaches it in O(n m k). :func:`run_lower_bounds`
runs every learner of :data:`LEARNERS` on locks of n states over a geometric range, a few m,
and many seeds (a fresh adversarial (i*, j*) per seed, uniform, so that by Yao's principle
the mean steps lower-bound the worst case), records the steps until the goal is first
reached, writes ``scaling.parquet`` / ``scaling.csv`` and fits log-log slopes.

The learners (each the principled one for its knowledge; :mod:`ramrl.agents.explorer`):

=============  ===========  ===========================================================
agent          variant      learner
=============  ===========  ===========================================================
ram-rmax       both-known   RAM-Rmax (Algorithm 1), M = 1, outcomes from info["outcome"]
explorer       both-known   the paper's explorer (BFS to the nearest unseen (kappa(s), a))
eta-only       eta-known    RAM-Rmax with kappa = identity, M = 1
kappa-only     kappa-known  KappaOnlyRmax, M = 1 (optimism over (c, a) and (s, o))
rmax           eta-known,   flat Rmax, M = 1 (knows neither kappa nor eta)
               kappa-known
q-learning     eta-known,   Q-learning, epsilon = 0, Q0 = 0, alpha = 1, gamma = 1 with the
               kappa-known  step reward -1: Koenig & Simmons' action-penalty form, which
                            is guaranteed to reach the goal; alpha = 1 is exact for
                            deterministic dynamics
=============  ===========  ===========================================================

M = 1 suits the deterministic locks: one sample of a pair is its whole distribution. All
model-based learners plan with gamma = 1 by value iteration warm-started from the previous
Q, which is exact here (the values are integers and the iteration is finite) and much
faster than policy iteration's dense solves at n = 256.

**Seeds** come from stable keys, never positional spawning (see
:mod:`ramrl.experiments.seeding`): the lock of (construction, n, m, seed) is drawn from
``SeedSequence(root_seed, spawn_key=(key("lock"), key(construction), n, m, seed))`` and the
learner's stream from ``SeedSequence(root_seed, spawn_key=(key("agent"), key(agent),
key(variant), n, m, seed))``, with ``key`` = :func:`ramrl.experiments.seeding.agent_key`. The
``both-known`` lock uses the ``kappa-known`` construction's key, so the both-known learners
and the kappa-only learner face the same lock for one seed (a paired comparison). Results do
not depend on the number of workers or the order runs finish.

**Step cap.** A run stops at ``step_cap`` steps (default 10 m n^2 + 100, more than 15 times
the worst case of any learner here) and is marked ``censored``; fits use uncensored runs.
"""

from __future__ import annotations

import io
import math
import multiprocessing
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ramrl.agents import QLearning, RAMRmax, Rmax
from ramrl.agents.explorer import Explorer, KappaOnlyRmax, eta_only_rmax
from ramrl.bounds import lock_bounds
from ramrl.envs.combination_lock import VARIANTS, CombinationLockEnv, LockKnowledge, knowledge
from ramrl.errors import ResultsError, ValidationError
from ramrl.experiments.seeding import agent_key

__all__ = [
    "COLUMNS",
    "EXPECTED_SLOPES",
    "LEARNERS",
    "RAM_RMAX_CONSTANT",
    "fit_slopes",
    "make_lock_agent",
    "run_lower_bounds",
    "run_one",
    "steps_to_goal",
]

#: (agent, variant) pairs of the sweep.
LEARNERS: tuple[tuple[str, str], ...] = (
    ("ram-rmax", "both-known"),
    ("explorer", "both-known"),
    ("eta-only", "eta-known"),
    ("kappa-only", "kappa-known"),
    ("rmax", "eta-known"),
    ("rmax", "kappa-known"),
    ("q-learning", "eta-known"),
    ("q-learning", "kappa-known"),
)
#: The columns of ``scaling.parquet`` / ``scaling.csv``, in order.
COLUMNS: tuple[str, ...] = ("agent", "variant", "n", "m", "k", "seed", "steps_to_goal",
                            "censored", "step_cap", "i_star", "j_star", "knows", "params",
                            "lower_m_n2", "upper_n_m_k")
#: The stated range of the fitted exponent of n (log-log slope of steps vs n), per agent.
EXPECTED_SLOPES: dict[str, tuple[float, float]] = {
    "ram-rmax": (0.5, 1.3),
    "explorer": (0.5, 1.3),
    "eta-only": (1.6, 2.4),
    "kappa-only": (1.6, 2.4),
    "rmax": (1.6, 2.4),
    "q-learning": (1.6, 2.4),
}
#: The constant C checked for RAM-Rmax (M = 1): steps_to_goal <= C * n * m * k on every run.
RAM_RMAX_CONSTANT = 1.0

_PARAMS = {
    "ram-rmax": "M=1, gamma=1, outcome_source=info",
    "explorer": "outcome_source=auto (info['outcome'])",
    "eta-only": "RAMRmax(kappa=arange(n)), M=1, gamma=1",
    "kappa-only": "M=1, gamma=1",
    "rmax": "M=1, gamma=1",
    "q-learning": "alpha=1, epsilon=0, q0=0, gamma=1",
}
_KNOWS = {"ram-rmax": "kappa+eta", "explorer": "kappa+eta", "eta-only": "eta",
          "kappa-only": "kappa", "rmax": "none", "q-learning": "none"}


def _seed_int(ss: np.random.SeedSequence) -> int:
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def lock_seed(root_seed: int, variant: str, n: int, m: int, seed: int) -> int:
    """The construction seed of the lock for (variant, n, m, seed) (module docstring)."""
    construction = "kappa-known" if variant == "both-known" else variant
    ss = np.random.SeedSequence(root_seed, spawn_key=(agent_key("lock"),
                                                      agent_key(construction), n, m, seed))
    return _seed_int(ss)


def agent_seed(root_seed: int, agent: str, variant: str, n: int, m: int, seed: int) -> int:
    """The learner's seed for one run (module docstring)."""
    ss = np.random.SeedSequence(root_seed, spawn_key=(agent_key("agent"), agent_key(agent),
                                                      agent_key(variant), n, m, seed))
    return _seed_int(ss)


def make_lock_agent(agent: str, kn: LockKnowledge, seed: int | None):
    """Build one of the sweep's learners from what its knowledge setting gives it.

    Args:
        agent: a name of :data:`LEARNERS`.
        kn: :func:`ramrl.envs.combination_lock.knowledge` of the env for the agent's variant.
        seed: the learner's seed.

    Raises:
        ValidationError: an unknown agent, or knowledge that lacks what the agent needs.
    """
    needs = {"ram-rmax": ("kappa", "eta"), "explorer": ("kappa", "eta"), "eta-only": ("eta",),
             "kappa-only": ("kappa",), "rmax": (), "q-learning": ()}
    if agent not in needs:
        raise ValidationError(f"agent must be one of {sorted(needs)}, got {agent!r}")
    missing = [f for f in needs[agent] if getattr(kn, f) is None]
    if missing:
        raise ValidationError(f"agent {agent!r} needs {' and '.join(needs[agent])}, but the "
                              f"{kn.variant!r} setting does not give {' or '.join(missing)}")
    vi = "value-iteration"
    if agent == "ram-rmax":
        return RAMRmax(kn.kappa, kn.eta, kn.type_reward, kn.type_terminal, r_max=kn.r_max,
                       M=1, gamma=1.0, seed=seed, outcome_source="info", planner=vi)
    if agent == "explorer":
        return Explorer(kn.kappa, kn.eta, kn.type_terminal, n_actions=kn.n_actions, seed=seed)
    if agent == "eta-only":
        return eta_only_rmax(kn.eta, kn.reward, kn.terminal, r_max=kn.r_max, M=1, gamma=1.0,
                             seed=seed, planner=vi)
    if agent == "kappa-only":
        return KappaOnlyRmax(kn.kappa, kn.type_reward, kn.type_terminal,
                             n_outcomes=kn.n_outcomes, r_max=kn.r_max, M=1, gamma=1.0,
                             seed=seed, planner=vi)
    if agent == "rmax":
        return Rmax(kn.n_states, kn.n_actions, kn.reward, kn.terminal, r_max=kn.r_max, M=1,
                    gamma=1.0, seed=seed, planner=vi)
    return QLearning(kn.n_states, kn.n_actions, alpha=1.0, epsilon=0.0, gamma=1.0, q0=0.0,
                     seed=seed)


def steps_to_goal(env: CombinationLockEnv, agent, step_cap: int) -> tuple[int, bool]:
    """Run one episode until the goal or ``step_cap`` steps.

    Returns:
        (steps taken, censored): censored is true when the cap stopped the run.
    """
    obs, _ = env.reset(seed=0)
    agent.begin_episode(obs)
    for t in range(1, step_cap + 1):
        action = agent.act(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        agent.observe(obs, action, reward, next_obs, terminated, truncated, info)
        obs = next_obs
        if terminated:
            return t, False
    return step_cap, True


@dataclass(frozen=True)
class _Run:
    agent: str
    variant: str
    n: int
    m: int
    seed: int
    step_cap: int
    root_seed: int


def default_step_cap(n: int, m: int) -> int:
    """10 m n^2 + 100: far above every learner's worst case (module docstring)."""
    return 10 * m * n * n + 100


def run_one(run: _Run) -> dict[str, Any]:
    """One (agent, variant, n, m, seed) run, as a row of :data:`COLUMNS`."""
    env = CombinationLockEnv(n=run.n, m=run.m, variant=run.variant,
                             seed=lock_seed(run.root_seed, run.variant, run.n, run.m,
                                            run.seed))
    kn = knowledge(env, run.variant)
    agent = make_lock_agent(run.agent, kn, agent_seed(run.root_seed, run.agent, run.variant,
                                                      run.n, run.m, run.seed))
    steps, censored = steps_to_goal(env, agent, run.step_cap)
    k = env.ram.n_types
    bounds = lock_bounds(run.n, run.m, k)
    return {"agent": run.agent, "variant": run.variant, "n": run.n, "m": run.m, "k": k,
            "seed": run.seed, "steps_to_goal": steps, "censored": censored,
            "step_cap": run.step_cap, "i_star": env.i_star, "j_star": env.j_star,
            "knows": _KNOWS[run.agent], "params": _PARAMS[run.agent],
            "lower_m_n2": bounds["lower_one_known"], "upper_n_m_k": bounds["upper_both_known"]}


def _ints(name: str, values: Sequence[int], low: int) -> tuple[int, ...]:
    out = []
    for x in values:
        if isinstance(x, bool) or not isinstance(x, int | np.integer) or int(x) < low:
            raise ValidationError(f"{name} must hold integers >= {low}, got {x!r}")
        out.append(int(x))
    if not out:
        raise ValidationError(f"{name} must not be empty")
    return tuple(sorted(set(out)))


def _lstsq_exponents(logn: np.ndarray, logm: np.ndarray, logy: np.ndarray
                     ) -> tuple[float, float, float]:
    """(a, b, c) of log y = a log n + b log m + c; b is NaN with a single m."""
    if np.unique(logn).size < 2:
        return math.nan, math.nan, math.nan
    if np.unique(logm).size < 2:
        a, c = np.polyfit(logn, logy - logm, 1)
        return float(a), math.nan, float(c)
    A = np.stack([logn, logm, np.ones_like(logn)], axis=1)
    a, b, c = np.linalg.lstsq(A, logy, rcond=None)[0]
    return float(a), float(b), float(c)


def fit_slopes(df: pd.DataFrame) -> pd.DataFrame:
    """Fit log-log exponents of steps_to_goal per (agent, variant), on uncensored runs.

    The main fit is of the *mean* over seeds of each (n, m) cell, the quantity the paper's
    bounds are about (by Yao's principle, the expectation over a random (i*, j*)): the
    least-squares fit log mean = a log n + b log m + c gives ``n_exponent`` = a and
    ``m_exponent`` = b (with a single m, ``numpy.polyfit`` of log(mean / m) on log n and
    b = NaN). ``n_exponent_points`` is ``numpy.polyfit(log n, log(steps / m), 1)`` over the
    individual uncensored runs (noisier: log i*^2 has a long lower tail), and
    ``n_exponent_m<m>`` the polyfit slope for each m alone. ``expected_low`` /
    ``expected_high`` are :data:`EXPECTED_SLOPES`; ``within`` says whether ``n_exponent``
    lies in that range.

    Returns:
        One row per (agent, variant), in order of first appearance.
    """
    rows = []
    for (agent, variant), g in df.groupby(["agent", "variant"], sort=False):
        ok = g[~g["censored"].astype(bool)]
        row: dict[str, Any] = {"agent": agent, "variant": variant, "runs": len(g),
                               "censored": int(g["censored"].astype(bool).sum()),
                               "n_min": int(g["n"].min()), "n_max": int(g["n"].max())}
        cells = ok.groupby(["n", "m"])["steps_to_goal"].mean().reset_index()
        a, b, c = _lstsq_exponents(np.log(cells["n"].to_numpy(float)),
                                   np.log(cells["m"].to_numpy(float)),
                                   np.log(cells["steps_to_goal"].to_numpy(float)))
        x = np.log(ok["n"].to_numpy(float))
        y = np.log(ok["steps_to_goal"].to_numpy(float) / ok["m"].to_numpy(float))
        points = float(np.polyfit(x, y, 1)[0]) if np.unique(x).size >= 2 else math.nan
        low, high = EXPECTED_SLOPES.get(str(agent), (math.nan, math.nan))
        row.update(n_exponent=a, m_exponent=b, intercept=c, n_exponent_points=points)
        for m, gm in cells.groupby("m"):
            row[f"n_exponent_m{int(m)}"] = (
                float(np.polyfit(np.log(gm["n"].to_numpy(float)),
                                 np.log(gm["steps_to_goal"].to_numpy(float)), 1)[0])
                if len(gm) >= 2 else math.nan)
        row.update(expected_low=low, expected_high=high,
                   within=bool(low <= a <= high) if np.isfinite(a) else False)
        rows.append(row)
    return pd.DataFrame(rows)


def _write_atomic(path: Path, data: bytes) -> None:
    from ramrl.experiments.storage import atomic_write_bytes

    atomic_write_bytes(path, data)


def write_tables(df: pd.DataFrame, out_dir: Path) -> tuple[Path, Path]:
    """Write ``scaling.parquet`` and ``scaling.csv`` atomically (temp file + os.replace)."""
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    parquet, csv = out_dir / "scaling.parquet", out_dir / "scaling.csv"
    _write_atomic(parquet, buf.getvalue())
    _write_atomic(csv, df.to_csv(index=False).encode("utf-8"))
    return parquet, csv


def _check_out_dir(out_dir: str | os.PathLike) -> Path:
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ResultsError(f"output folder {out} is not writable: {exc.strerror or exc}"
                           ) from exc
    return out


def run_lower_bounds(out_dir: str | os.PathLike,
                     ns: Sequence[int] = (8, 16, 32, 64, 128, 256),
                     ms: Sequence[int] = (2, 4), seeds: int | Sequence[int] = 10, *,
                     step_cap: int | None = None, workers: int = 1,
                     learners: Sequence[tuple[str, str]] = LEARNERS, root_seed: int = 2007,
                     plot: bool = True) -> dict[str, Any]:
    """Run the combination-lock sweep and write its tables, slopes and plot.

    Args:
        out_dir: results folder (created; must be writable, checked before any work).
        ns: numbers of states (>= 3).
        ms: numbers of actions (>= 2).
        seeds: a count (seeds 0 .. seeds-1) or the seed numbers themselves.
        step_cap: the per-run step cap; default :func:`default_step_cap` per (n, m).
        workers: processes (1 runs inline). Results do not depend on it.
        learners: (agent, variant) pairs, default :data:`LEARNERS`.
        root_seed: the root of every seed (module docstring).
        plot: also write ``scaling.png`` (and ``constructions.png``).

    Returns:
        ``{"frame": DataFrame of COLUMNS, "slopes": fit_slopes(frame), "paths": {...},
        "seconds": wall time}``.

    Raises:
        ValidationError: bad parameters. ResultsError: an unwritable folder or failed write.
    """
    out = _check_out_dir(out_dir)
    ns = _ints("ns", ns, 3)
    ms = _ints("ms", ms, 2)
    seed_list = (tuple(range(seeds)) if isinstance(seeds, int | np.integer)
                 and not isinstance(seeds, bool) else _ints("seeds", seeds, 0))
    if not seed_list:
        raise ValidationError("seeds must be >= 1")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValidationError(f"workers must be an integer >= 1, got {workers!r}")
    if step_cap is not None and (isinstance(step_cap, bool) or not isinstance(step_cap, int)
                                 or step_cap < 1):
        raise ValidationError(f"step_cap must be an integer >= 1 or None, got {step_cap!r}")
    for agent, variant in learners:
        if agent not in _KNOWS:
            raise ValidationError(f"unknown agent {agent!r}; expected one of {sorted(_KNOWS)}")
        if variant not in VARIANTS:
            raise ValidationError(f"unknown variant {variant!r}; expected one of "
                                  f"{list(VARIANTS)}")
    runs = [_Run(agent, variant, n, m, seed,
                 default_step_cap(n, m) if step_cap is None else step_cap, root_seed)
            for agent, variant in learners for n in ns for m in ms for seed in seed_list]
    start = time.perf_counter()
    # Largest first, so that a pool is not left waiting on one long run at the end.
    order = sorted(range(len(runs)), key=lambda i: -runs[i].m * runs[i].n ** 2)
    if workers == 1:
        rows = [run_one(runs[i]) for i in order]
    else:
        # spawn, not fork: the parent may hold numba / BLAS threads.
        with ProcessPoolExecutor(max_workers=workers,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = list(pool.map(run_one, [runs[i] for i in order], chunksize=1))
    seconds = time.perf_counter() - start
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    df = df.sort_values(["agent", "variant", "m", "n", "seed"], kind="stable")
    df = df.reset_index(drop=True)
    parquet, csv = write_tables(df, out)
    slopes = fit_slopes(df)
    slopes_csv = out / "slopes.csv"
    _write_atomic(slopes_csv, slopes.to_csv(index=False).encode("utf-8"))
    paths = {"parquet": parquet, "csv": csv, "slopes": slopes_csv}
    if plot:
        from ramrl.analysis.lock_plots import plot_constructions, plot_scaling

        paths["plot"] = plot_scaling(df, out / "scaling.png", slopes=slopes)
        paths["constructions"] = plot_constructions(out / "constructions.png")
    return {"frame": df, "slopes": slopes, "paths": paths, "seconds": seconds}
