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

The module also holds the study's plots (:func:`plot_scaling`, :func:`plot_constructions`,
like the paper's Figure 2) and its command, ``ramrl reproduce lower-bounds`` (:data:`command`).

**Step cap.** A run stops at ``step_cap`` steps (default 10 m n^2 + 100, more than 15 times
the worst case of any learner here) and is marked ``censored``; fits use uncensored runs.
"""

from __future__ import annotations

import io
import math
import multiprocessing
import os
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import click
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402

from ramrl._click import (  # noqa: E402
    MAX_EXPERIMENTS,
    MAX_LOCK_ACTIONS,
    MAX_LOCK_STATES,
    MAX_SEED,
    MAX_STEPS,
    MAX_WORKERS,
    BoundedInt,
    IntList,
    RamrlCommand,
    check_units,
)
from ramrl._format import fmt_number  # noqa: E402
from ramrl.agents import QLearning, RAMRmax, Rmax  # noqa: E402
from ramrl.agents.explorer import Explorer, KappaOnlyRmax, eta_only_rmax  # noqa: E402
from ramrl.bounds import lock_bounds  # noqa: E402
from ramrl.envs.combination_lock import (  # noqa: E402
    VARIANTS,
    CombinationLockEnv,
    LockKnowledge,
    Variant,
    knowledge,
)
from ramrl.errors import ResultsError, ValidationError  # noqa: E402
from ramrl.experiments.seeding import agent_key  # noqa: E402

__all__ = [
    "COLUMNS",
    "EXPECTED_SLOPES",
    "LEARNERS",
    "RAM_RMAX_CONSTANT",
    "command",
    "fit_slopes",
    "make_lock_agent",
    "plot_constructions",
    "plot_scaling",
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
    vi: Literal["value-iteration"] = "value-iteration"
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
    variant: Variant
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
    # The ignore: a bool ``seeds`` (an int to the type checker) reaches _ints, which cannot
    # iterate it (TypeError); behaviour kept as it is (reported with issue 10, item 6).
    seed_list = (tuple(range(seeds)) if isinstance(seeds, int | np.integer)
                 and not isinstance(seeds, bool)
                 else _ints("seeds", seeds, 0))  # type: ignore[arg-type]  # a bool, see above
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
    # cast: every variant was checked against VARIANTS above.
    runs = [_Run(agent, cast(Variant, variant), n, m, seed,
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
        paths["plot"] = plot_scaling(df, out / "scaling.png", slopes=slopes)
        paths["constructions"] = plot_constructions(out / "constructions.png")
    return {"frame": df, "slopes": slopes, "paths": paths, "seconds": seconds}


# ---------------------------------------------------------------------------------------
# Plots (matplotlib, Agg backend): steps vs n, and the constructions like Figure 2
# ---------------------------------------------------------------------------------------

_STYLE = {
    "ram-rmax": ("tab:blue", "o", "-"),
    "explorer": ("tab:cyan", "s", "-"),
    "eta-only": ("tab:red", "^", "-"),
    "kappa-only": ("tab:orange", "v", "-"),
    "rmax": ("tab:purple", "D", "--"),
    "q-learning": ("tab:green", "x", "--"),
}


def _save(fig, path: str | os.PathLike) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
        os.chmod(tmp, 0o644)       # mkstemp makes 0600; a figure is meant to be shared
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
    return path


def plot_scaling(df: pd.DataFrame, path: str | os.PathLike,
                 slopes: pd.DataFrame | None = None) -> Path:
    """Steps to the goal vs n, per learner, one panel per m.

    Args:
        df: the rows of ``scaling.parquet`` (columns agent, variant, n, m, k, seed,
            steps_to_goal, censored).
        path: the PNG to write.
        slopes: :func:`fit_slopes` of ``df`` (computed if
            omitted).

    Returns:
        The path written.
    """
    need = {"agent", "variant", "n", "m", "k", "seed", "steps_to_goal", "censored"}
    if not need <= set(df.columns):
        raise ValidationError(f"df lacks columns {sorted(need - set(df.columns))}")
    if slopes is None:
        slopes = fit_slopes(df)
    fit = {(r.agent, r.variant): r.n_exponent for r in slopes.itertuples()}
    ms = sorted(df["m"].unique())
    fig, axes = plt.subplots(1, len(ms), figsize=(6.2 * len(ms), 5), squeeze=False)
    for ax, m in zip(axes[0], ms, strict=True):
        sub = df[df["m"] == m]
        for (agent, variant), g in sub.groupby(["agent", "variant"], sort=False):
            stats = g.groupby("n")["steps_to_goal"].agg(["mean", "min", "max", "count"])
            color, marker, line = _STYLE.get(agent, ("k", ".", "-"))
            if variant == "kappa-known" and agent in ("rmax", "q-learning"):
                line = ":"
            slope = fit.get((agent, variant), np.nan)
            censored = int(g["censored"].sum())
            label = f"{agent} [{variant}]  slope {slope:.2f}"
            if censored:
                label += f" ({censored} censored)"
            ax.plot(stats.index, stats["mean"], marker=marker, linestyle=line, color=color,
                    label=label)
            ax.fill_between(stats.index, stats["min"], stats["max"], color=color, alpha=0.08)
        n = np.array(sorted(sub["n"].unique()), dtype=float)
        k = int(sub["k"].iloc[0]) if len(sub) else 3
        ax.plot(n, m * n**2, color="black", linewidth=2.5, alpha=0.35,
                label=r"$m\,n^2$ (paper: $\Omega(mn^2)$)")
        ax.plot(n, n * m * k, color="gray", linewidth=2.5, alpha=0.5, linestyle="-.",
                label=r"$n\,m\,k$ (paper: $O(nmk)$)")
        seeds = sub.groupby(["agent", "variant"])["seed"].nunique()
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("n (states)")
        ax.set_ylabel("steps until the goal is first reached")
        ax.set_title(f"m = {m} actions, k = {k} types "
                     f"({int(seeds.min()) if len(seeds) else 0} seeds per curve)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7.5, loc="upper left")
    fig.suptitle("RAM combination locks: mean steps to the goal (min-max shaded); "
                 "slope = fitted exponent of n")
    return _save(fig, path)


def _arc(ax, x0: float, x1: float, y: float, style: str, rad: float, color: str) -> None:
    ax.add_patch(FancyArrowPatch((x0, y), (x1, y), connectionstyle=f"arc3,rad={rad}",
                                 arrowstyle="-|>", mutation_scale=9, linestyle=style,
                                 color=color, linewidth=1.0, shrinkA=9, shrinkB=9))


def plot_constructions(path: str | os.PathLike, n: int = 8, m: int = 3, i_star: int = 4,
                       j_star: int = 2) -> Path:
    """A Figure-2-like drawing of the three constructions, read off their RAMs.

    Each panel shows states s_0 .. s_{n-1} (fill = type: W white, B black, G gray), and
    for each state the edge of each outcome: F (solid), E (dashed), R (dotted, drawn from
    every state back to s_0), with the actions' outcomes t(c, a) listed under the panel.

    Args:
        path: the PNG to write.
        n, m, i_star, j_star: the lock drawn (small, so that it stays legible).

    Returns:
        The path written.
    """
    from ramrl.envs.combination_lock import (
        OUTCOME_NAMES,
        TYPE_NAMES,
        VARIANTS,
        lock_ram,
    )

    fig, axes = plt.subplots(len(VARIANTS), 1, figsize=(1.2 * n + 1, 3.3 * len(VARIANTS)))
    knows = {"eta-known": "learner knows eta, not kappa",
             "kappa-known": "learner knows kappa, not eta",
             "both-known": "learner knows kappa and eta (same dynamics as kappa-known)"}
    fills = {0: "white", 1: "black", 2: "0.65"}

    def bend(distance: int, base: float, per: float) -> float:
        # arc3's peak is rad * distance / 2 away from the chord: keep it base + per * d.
        return 2 * (base + per * distance) / max(distance, 1)

    for ax, variant in zip(axes, VARIANTS, strict=True):
        ram = lock_ram(n, m, variant, i_star, j_star)
        t = cast(np.ndarray, ram.t)  # cast: lock_ram always builds t
        ax.set_xlim(-0.6, n - 0.4)
        ax.set_ylim(-1.75, 1.3)
        ax.set_aspect("equal")
        ax.axis("off")
        for s in range(n):
            c = int(ram.kappa[s])
            ax.add_patch(plt.Circle((s, 0), 0.22, facecolor=fills[c], edgecolor="black",
                                    zorder=3))
            ax.text(s, 0.3, f"$s_{{{s}}}$", ha="center", fontsize=9, zorder=4)
            ax.text(s, 0, TYPE_NAMES[c], ha="center", va="center", fontsize=8, zorder=4,
                    color="white" if c == 1 else "black")
            if ram.terminal_states[s]:
                continue
            f, e = int(ram.eta[s, 0]), int(ram.eta[s, 1])
            if f == s:
                ax.annotate("", xy=(s + 0.1, 0.2), xytext=(s - 0.1, 0.2),
                            arrowprops={"arrowstyle": "-|>", "color": "black",
                                        "connectionstyle": "arc3,rad=-2.2"})
            else:
                _arc(ax, s, f, 0.0, "solid", 0.0, "black")
            # E edges only where some action of the state's type gives E.
            if (t[ram.kappa[s], :, 1] > 0).any():
                color = "tab:red" if e == n - 1 else "tab:blue"
                if e != s:
                    rad = bend(abs(e - s), 0.2, 0.1)
                    _arc(ax, s, e, 0.0, "dashed", rad if e > s else -rad, color)
                else:
                    ax.text(s, -0.38, "E: self", ha="center", fontsize=6, color=color)
            if s > 0:
                _arc(ax, s, 0, 0.0, "dotted", bend(s, 0.25, 0.1), "0.4")
        rows = []
        for c in range(2):
            outs = [OUTCOME_NAMES[int(np.argmax(t[c, a]))] for a in range(m)]
            rows.append(f"t({TYPE_NAMES[c]}, .) = " + ", ".join(
                f"a{a}->{o}" for a, o in enumerate(outs)))
        ax.text(-0.5, -1.7, "   ".join(rows) + f"     (i* = {i_star}, j* = {j_star})",
                fontsize=8)
        ax.set_title(f"{variant}: {knows[variant]}", fontsize=10, loc="left")
    fig.text(0.02, 0.01, "F forward (solid; self-loop at s_{n-2}), E to the goal end (dashed; "
             "red = reaches the goal, blue = back to s_0), R reset (dotted)", fontsize=8)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------
# The command: ramrl reproduce lower-bounds
# ---------------------------------------------------------------------------------------


@click.command("lower-bounds", cls=RamrlCommand,
               context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="results/locks",
              show_default=True, help="Results folder.")
@click.option("--ns", default="8,16,32,64,128,256", show_default=True,
              type=IntList(3, MAX_LOCK_STATES),
              help=f"Numbers of states n, each in [3, {MAX_LOCK_STATES}].")
@click.option("--ms", default="2,4", show_default=True, type=IntList(2, MAX_LOCK_ACTIONS),
              help=f"Numbers of actions m, each in [2, {MAX_LOCK_ACTIONS}].")
@click.option("--seeds", type=BoundedInt(1, MAX_EXPERIMENTS), default=10, show_default=True,
              help="Seeds per (n, m): a fresh random (i*, j*) each.")
@click.option("--step-cap", type=BoundedInt(1, MAX_STEPS), default=None,
              help="Per-run step cap (default 10 m n^2 + 100).")
@click.option("--workers", type=BoundedInt(1, MAX_WORKERS), default=2, show_default=True,
              help="Worker processes (results do not depend on it).")
@click.option("--root-seed", type=BoundedInt(0, MAX_SEED), default=2007, show_default=True)
@click.option("--plot/--no-plot", default=True, show_default=True)
@click.option("--sample-complexity/--no-sample-complexity", "with_sc", default=True,
              show_default=True, help="Also count non-eps-optimal steps on two small locks.")
def command(out_dir, ns, ms, seeds, step_cap, workers, root_seed, plot, with_sc) -> None:
    """Reproduce the combination-lock bounds (section "Learning Problems and Analysis").

    Records the steps until the goal is first reached for each learner and knowledge
    setting, writes scaling.parquet / scaling.csv / slopes.csv (and scaling.png), and
    prints the fitted exponents beside the paper's Omega(m n^2) and O(n m k).
    """
    check_units(len(ns) * len(ms) * seeds * len(LEARNERS),
                f"{len(ns)} n x {len(ms)} m x {seeds} seeds x {len(LEARNERS)} learners")
    start = time.perf_counter()
    result = run_lower_bounds(out_dir, ns=ns, ms=ms, seeds=seeds, step_cap=step_cap,
                              workers=workers, root_seed=root_seed, plot=plot)
    df, slopes = result["frame"], result["slopes"]
    click.echo(f"{len(df)} runs ({df['censored'].sum()} censored) in {result['seconds']:.0f} s"
               f" with {workers} worker(s)")
    click.echo(f"  {'agent':12} {'variant':12} {'n exponent':>10} {'m exponent':>10} "
               f"{'expected':>12}  paper")
    for r in slopes.itertuples():
        paper = "O(n m k)" if r.agent in ("ram-rmax", "explorer") else "Omega(m n^2)"
        mark = "ok" if r.within else "OUT OF RANGE"
        click.echo(f"  {r.agent:12} {r.variant:12} {r.n_exponent:10.2f} {r.m_exponent:10.2f} "
                   f"{f'[{r.expected_low:g}, {r.expected_high:g}]':>12}  {paper}  {mark}")
    ram = df[df["agent"] == "ram-rmax"]
    if len(ram):
        ratio = (ram["steps_to_goal"] / ram["upper_n_m_k"]).max()
        click.echo(f"  RAM-Rmax: max steps / (n m k) = {ratio:.3f} (checked constant C = "
                   f"{RAM_RMAX_CONSTANT:g})")
    if with_sc:
        _lock_sample_complexity(root_seed)
    for key, path in result["paths"].items():
        click.echo(f"wrote {key}: {path}")
    click.echo(f"done in {time.perf_counter() - start:.0f} s")


def _lock_sample_complexity(root_seed: int, n: int = 16, m: int = 4, episodes: int = 20,
                            epsilon: float = 0.1, delta: float = 0.05,
                            gamma: float = 0.95) -> None:
    from ramrl.agents import RAMRmax, Rmax
    from ramrl.envs.combination_lock import CombinationLockEnv, knowledge
    from ramrl.experiments.sample_complexity import sample_complexity_report

    click.echo(f"measured sample complexity (steps whose action's Q* < V* - eps; eps = "
               f"{epsilon:g}, gamma = {gamma:g}, M = 1, {episodes} episodes) beside "
               f"Theorem 1's rough bound:")
    for variant in ("eta-known", "both-known"):
        env = CombinationLockEnv(n=n, m=m, variant=variant, seed=root_seed)
        kn = knowledge(env, "both-known")
        agents = {
            "ram-rmax": RAMRmax(kn.kappa, kn.eta, kn.type_reward, kn.type_terminal,
                                r_max=kn.r_max, M=1, gamma=gamma, seed=root_seed,
                                outcome_source="info"),
            "rmax": Rmax(kn.n_states, kn.n_actions, kn.reward, kn.terminal, r_max=kn.r_max,
                         M=1, gamma=gamma, seed=root_seed),
        }
        for name, agent in agents.items():
            rep = sample_complexity_report(env, agent, epsilon=epsilon, delta=delta,
                                           gamma=gamma, episodes=episodes, seed=0)
            side = "ram_rmax" if name == "ram-rmax" else "rmax"
            bound = rep["bound"][side]["rough"]["steps"]
            click.echo(f"  lock {variant:11} n={n} m={m}  {name:9} measured "
                       f"{rep['measured']['non_eps_optimal_steps']:6d} of "
                       f"{rep['measured']['steps']:6d} steps   bound ~ {fmt_number(bound)}")
