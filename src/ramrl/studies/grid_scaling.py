"""Issue 11, item 4: how RAM-Rmax's compute and samples scale with the size of the world.

RAM-Rmax (each replanning schedule ``"every"``, ``"on-known"``, ``"doubling"``), Rmax and
Q-learning on generated worlds (:mod:`ramrl.envs.generate`, kind ``random-walls``, wall
density 0.3, pit density 0.05, layout seed = the unit's seed, step reward -1/(4L) so that
V*(start) stays near 0.6) of N x N cells, n = N^2 states.

**Units.** One unit is one (learner, N, seed) run; each runs in its own process (so its
peak RSS is its own: ``ru_maxrss`` inside the worker minus the RSS after building the
environment and solving it for V*) after an untimed warm-up episode on a 9 x 9 world
(numba's on-disk cache). A unit runs whole episodes with :func:`ramrl.experiments.runner.
run_episodes` in chunks of ``eval_every`` episodes (``eval_every=`` of that function: the
exact greedy policy value from the start after the chunk, sparse LU above DENSE_MAX; its
time is measured and taken out of the episode wall times), until

* the policy value has been >= 0.9 V*(start) at ``confirm`` consecutive evaluations
  (status ``elbow``), or
* ``max_runs`` episodes (``max-runs``, censored), or
* the unit's wall budget ``budget_s`` (default 30 min) is used up between chunks
  (``budget``, censored); a unit still inside an episode ``grace`` seconds after its budget
  is killed by the parent (``killed``, censored) and reported with the last progress its
  worker wrote (every ~5 s: episodes done and, from a watcher thread, steps, planning
  seconds and knownness inside the running episode).

Censored units are reported with what they reached, never dropped.

**The elbow** is Figure 4's (:func:`ramrl.studies.figure4.elbow`) over the evaluated runs:
the first evaluated run after which every later evaluation of the unit is >= 0.9 V*; with
``eval_every`` > 1 it is found to within ``eval_every`` runs (late, never early). Planning
seconds and wall seconds are totals from step 1 to the end of the elbow run (of all runs
done if there is no elbow); per-step costs are those totals over the steps. Wall time
includes planning. Exploration steps = ``all_known_step_`` (the step at which every live
(type, action) pair became known; for Rmax the pairs are (state, action)); Q-learning has
none.

**The default grid** (3 seeds: 0, 1, 2; M = 5, r_max = 1, gamma = 1; Q-learning alpha 0.1,
epsilon 0, q0 = 0 as in Figure 4):

=========================  =============================
learner                    N
=========================  =============================
ram-rmax-on-known          9, 30, 35, 100, 316, 1000
ram-rmax-doubling          9, 30, 35, 100, 316, 1000
ram-rmax-every             9, 30, 35, 100, 316
rmax, q-learning           9, 30, 35, 100
=========================  =============================

75 units. N = 35 is there for the paper's claim (15x the states of N = 9). **Default wall
time: at most 2 hours** (``max_hours``; plus at most 2 minutes of grace for a unit killed
inside an episode, and the tables): units run cheapest first on ``workers`` processes, and a
unit that would run past the study's deadline (its warm-up, build and V* solve included)
gets only the time left; a unit cut that way is censored with status ``deadline`` and is
run again (with its full budget) when the command is repeated, whereas units that finished
or were censored by their own budget are kept (the study is resumable: ``units/<name>.json``).

``--quick`` (CI): N = 9 and 15, seed 0, every learner, budget 5 s, 100 runs, ~30-60 s.

Files in ``out_dir`` (each written atomically): ``config.json``; ``units/<name>.json`` and
``units/<name>.parquet`` per unit; ``units.parquet`` / ``units.csv`` (one row per unit),
``episodes.parquet`` / ``episodes.csv`` (one row per episode), ``grid-scaling.png`` /
``.svg`` (log-log panels), ``summary.md`` / ``summary.json`` (the issue's targets beside
our numbers, each met or not with the reason).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import resource
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from ramrl._click import (
    MAX_RUNS,
    MAX_WORKERS,
    BoundedInt,
    FiniteFloat,
    IntList,
    RamrlCommand,
)
from ramrl._json import dumps, jsonable
from ramrl.errors import ResultsError, ValidationError

__all__ = ["DEFAULT_GRID", "LEARNERS", "TARGETS", "GridUnit", "command", "default_units",
           "reproduce_grid_scaling", "run_unit", "summarize", "summary_markdown"]

#: Learner name -> (agent kind, params) for :func:`ramrl.experiments.runner.make_agent`.
LEARNERS: dict[str, tuple[str, dict[str, Any]]] = {
    "ram-rmax-every": ("ram-rmax", {"r_max": 1.0, "M": 5, "gamma": 1.0, "replan": "every"}),
    "ram-rmax-on-known": ("ram-rmax", {"r_max": 1.0, "M": 5, "gamma": 1.0,
                                       "replan": "on-known"}),
    "ram-rmax-doubling": ("ram-rmax", {"r_max": 1.0, "M": 5, "gamma": 1.0,
                                       "replan": "doubling"}),
    "rmax": ("rmax", {"r_max": 1.0, "M": 5, "gamma": 1.0}),
    "q-learning": ("q-learning", {"alpha": 0.1, "epsilon": 0.0, "gamma": 1.0, "q0": 0.0}),
}
#: The default grid: the sizes N at which each learner runs.
DEFAULT_GRID: dict[str, tuple[int, ...]] = {
    "ram-rmax-on-known": (9, 30, 35, 100, 316, 1000),
    "ram-rmax-doubling": (9, 30, 35, 100, 316, 1000),
    "ram-rmax-every": (9, 30, 35, 100, 316),
    "rmax": (9, 30, 35, 100),
    "q-learning": (9, 30, 35, 100),
}
QUICK_SIZES = (9, 15)
#: The generated world of every unit (layout seed = the unit's seed).
WORLD: dict[str, Any] = {"kind": "random-walls", "wall_density": 0.3, "pit_density": 0.05}
#: The issue's targets, printed beside our numbers.
TARGETS: dict[str, str] = {
    "explore": "RAM-Rmax's exploration steps (until all live pairs are known) grow <= 1.5x "
               "from N = 9 to N = 35 (15x the states), measured beside Rmax's",
    "every_1e4": '"every" <= 1 ms per step at n = 10^4 (planning plus wall time from step 1 '
                 "to the end of the elbow run over 3 seeds, divided by the steps)",
    "schedules_1e4": '"on-known" and "doubling" <= 20 us per step at n = 10^4 (same measure)',
    "on_known_1e6": 'n = 10^6, "on-known": to the elbow in <= 10 minutes wall, within 1 GB '
                    "(peak RSS minus RSS after building the env)",
}
_FRAC = 0.9
_PROGRESS_EVERY_S = 5.0
#: Seconds a worker may take to warm up, build its world and solve it for V*.
_SETUP_LIMIT_S = 900.0


@dataclass(frozen=True)
class GridUnit:
    """One (learner, N, seed) run."""

    learner: str
    N: int
    seed: int
    budget_s: float = 1800.0
    max_runs: int = 3000
    eval_every: int = 1
    confirm: int = 3

    @property
    def name(self) -> str:
        """File stem of the unit."""
        return f"{self.learner}-N{self.N:04d}-s{self.seed}"

    @property
    def n(self) -> int:
        """States n = N^2."""
        return self.N * self.N

    def cost_rank(self) -> float:
        """A rough cost order (cheapest first)."""
        factor = {"ram-rmax-every": 100.0, "rmax": 100.0, "q-learning": 10.0}
        return self.n * factor.get(self.learner, 1.0)


def default_units(*, seeds: int = 3, sizes: tuple[int, ...] | None = None,
                  learners: tuple[str, ...] | None = None, budget_s: float = 1800.0,
                  max_runs: int = 3000, eval_every: int = 1, confirm: int = 3,
                  quick: bool = False) -> list[GridUnit]:
    """The units of the study, cheapest first.

    ``sizes`` replaces the default Ns (a learner then runs at each given N that is at most
    its largest default N, or at every given N with ``quick``); ``learners`` selects.
    """
    chosen = tuple(LEARNERS) if learners is None else learners
    for name in chosen:
        if name not in LEARNERS:
            raise ValidationError(f"learners must be among {list(LEARNERS)}, got {name!r}")
    out = []
    for name in chosen:
        grid = DEFAULT_GRID[name]
        if quick:
            Ns: tuple[int, ...] = sizes or QUICK_SIZES
        elif sizes is None:
            Ns = grid
        else:
            Ns = tuple(N for N in sizes if N <= max(grid))
        for N in Ns:
            for seed in range(seeds):
                out.append(GridUnit(name, int(N), seed, float(budget_s), int(max_runs),
                                    int(eval_every), int(confirm)))
    return sorted(out, key=lambda u: (u.cost_rank(), u.N, u.learner, u.seed))


# -- one unit (in its own process) -------------------------------------------------------------
def _rss_mb() -> float:
    """Current resident set size in MB (``/proc/self/statm``; 0 if unavailable)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _world(N: int, seed: int):
    import gymnasium as gym

    import ramrl.envs  # noqa: F401  (registers the ramrl ids)

    return gym.make("ramrl/GeneratedGrid-v0", size=N, seed=seed, **WORLD)


def _write_json(path: Path, data: Any) -> None:
    from ramrl.experiments.storage import atomic_write_json

    atomic_write_json(path, jsonable(data))


def run_unit(unit: GridUnit, units_dir: str | Path | None = None,
             deadline_s: float | None = None) -> dict[str, Any]:
    """Run one unit; return ``{"row": dict, "episodes": list[dict]}``.

    With ``units_dir``, progress is written to ``<name>.progress.json`` every ~5 s.
    ``deadline_s`` (seconds from now) shortens the budget; a unit stopped by it has
    status ``deadline``.
    """
    import ramrl.experiments.runner as runner
    from ramrl.planning import solve

    t_unit = time.perf_counter()
    kind, params = LEARNERS[unit.learner]
    # Warm-up (numba's cache and JIT: the small path, n > EXACT_SMALL_MAX = 450, n >
    # DENSE_MAX), untimed.
    for size in (9, 25, 40) if unit.N >= 40 else (9, 25):
        warm = _world(size, 0)
        agent = runner.make_agent(kind, warm.unwrapped.ram, dict(params), 0)
        runner.run_episodes(warm, agent, 1, env_seed=0)
        runner.policy_value(warm.unwrapped.ram, agent.Q_, int(warm.unwrapped.start_state))
    del warm, agent
    t0 = time.perf_counter()
    env = _world(unit.N, unit.seed)
    base = env.unwrapped
    ram, start = base.ram, int(base.start_state)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    v_star = float(solve(ram, gamma=1.0).V[start])
    v_star_s = time.perf_counter() - t0
    agent = runner.make_agent(kind, ram, dict(params), unit.seed)
    rss_env = _rss_mb()
    is_rmax = hasattr(agent, "all_known_step_")

    eval_s = [0.0]
    real_value = runner.policy_value

    def timed_value(*a: Any, **k: Any) -> float:
        t = time.perf_counter()
        try:
            return real_value(*a, **k)
        finally:
            eval_s[0] += time.perf_counter() - t

    runner.policy_value = timed_value        # this process only: the unit's own worker
    # The study's deadline counts the warm-up, the build and V* too.
    left = None if deadline_s is None else deadline_s - (time.perf_counter() - t_unit)
    budget = unit.budget_s if left is None else max(0.0, min(unit.budget_s, left))
    cut_by_deadline = left is not None and left < unit.budget_s
    episodes: list[dict[str, Any]] = []
    status, good = "max-runs", 0
    inflight: dict[str, Any] = {}
    stop = threading.Event()
    progress_path = None if units_dir is None else Path(units_dir) / f"{unit.name}.progress.json"

    def snapshot() -> dict[str, Any]:
        snap = {"episodes_done": len(episodes), "time_s": time.perf_counter() - t_run}
        if is_rmax:
            snap.update(steps=int(agent.steps_), plan_seconds=float(agent.plan_seconds_),
                        known_pairs=int(agent.known_pairs_), pairs=int(agent.pairs_),
                        all_known_step=int(agent.all_known_step_))
        return snap

    def write_progress() -> None:
        if progress_path is not None:
            try:
                inflight.update(snapshot())
                _write_json(progress_path, {"row": _row(), "episodes": list(episodes),
                                            "inflight": dict(inflight)})
            except Exception:  # progress is best effort; the final file is not
                pass

    def watch() -> None:
        while not stop.wait(_PROGRESS_EVERY_S):
            write_progress()

    def _row() -> dict[str, Any]:
        return _unit_row(unit, episodes, v_star, status, is_rmax and agent, rss_env,
                         build_s, v_star_s, time.perf_counter() - t_unit, eval_s[0])

    t_run = time.perf_counter()
    # The first progress file (in this thread, so that every import is done before the
    # watcher runs): it tells the parent that the unit's clock has started.
    write_progress()
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    try:
        while len(episodes) < unit.max_runs:
            if time.perf_counter() - t_run >= budget:
                status = "deadline" if cut_by_deadline else "budget"
                break
            chunk = min(unit.eval_every, unit.max_runs - len(episodes))
            plan0 = float(getattr(agent, "plan_seconds_", 0.0))
            e0 = eval_s[0]
            rows = runner.run_episodes(env, agent, chunk,
                                       env_seed=unit.seed if not episodes else None,
                                       eval_every=chunk)
            rows[-1]["wall_time"] -= eval_s[0] - e0      # the evaluation is not timed
            plan = float(getattr(agent, "plan_seconds_", 0.0)) - plan0
            for i, r in enumerate(rows):
                episodes.append({
                    "episode": len(episodes), "steps": int(r["steps"]),
                    "return": float(r["return"]), "outcome": r["outcome"],
                    "wall_time": float(r["wall_time"]),
                    # per chunk: all of its planning is booked on its last episode
                    "plan_seconds": plan if i == len(rows) - 1 else 0.0,
                    "policy_value": float(r["policy_value"]),
                    "evaluated": i == len(rows) - 1,
                    "known_pairs": r["known_pairs"], "pairs": r["pairs"]})
            value = episodes[-1]["policy_value"]
            good = good + 1 if np.isfinite(value) and value >= _FRAC * v_star else 0
            if good >= unit.confirm:
                status = "elbow"
                break
    finally:
        stop.set()
        runner.policy_value = real_value
    row = _row()
    return {"row": row, "episodes": episodes}


def _unit_row(unit: GridUnit, episodes: list[dict[str, Any]], v_star: float, status: str,
              agent: Any, rss_env: float, build_s: float, v_star_s: float, unit_s: float,
              eval_s: float) -> dict[str, Any]:
    from ramrl.studies.figure4 import elbow

    kind, params = LEARNERS[unit.learner]
    values = np.array([e["policy_value"] for e in episodes], dtype=float)
    evaluated = np.flatnonzero([bool(e["evaluated"]) for e in episodes])
    el = None
    if status == "elbow" and evaluated.size:
        # Figure 4's elbow over the evaluated runs, mapped back to run numbers.
        idx = elbow(values[evaluated], v_star, _FRAC)
        el = None if idx is None else int(evaluated[idx - 1] + 1)
    upto = el if el is not None else len(episodes)
    steps = int(sum(e["steps"] for e in episodes[:upto]))
    wall = float(sum(e["wall_time"] for e in episodes[:upto]))
    plan = float(sum(e["plan_seconds"] for e in episodes[:upto]))
    last = values[evaluated[-1]] if evaluated.size else float("nan")
    explore = None
    if agent is not False and agent is not None and agent.all_known_step_ >= 0:
        explore = int(agent.all_known_step_)
    peak = _peak_mb()
    return {
        "learner": unit.learner, "agent": kind, "replan": params.get("replan"),
        "N": unit.N, "n": unit.n, "seed": unit.seed, "world": WORLD["kind"],
        "status": status, "censored": status != "elbow", "elbow_run": el,
        "runs": len(episodes), "steps_to_elbow": steps, "wall_seconds": wall,
        "plan_seconds": plan, "us_per_step": 1e6 * wall / steps if steps else None,
        "plan_us_per_step": 1e6 * plan / steps if steps else None,
        "steps_total": int(sum(e["steps"] for e in episodes)),
        "explore_steps": explore,
        "known_pairs": None if not agent else int(agent.known_pairs_),
        "pairs": None if not agent else int(agent.pairs_),
        "v_star": v_star, "final_value": float(last),
        "final_value_over_v_star": float(last / v_star) if v_star else None,
        "peak_rss_mb": peak, "rss_after_env_mb": rss_env,
        "learner_mb": max(peak - rss_env, 0.0), "env_build_seconds": build_s,
        "v_star_seconds": v_star_s, "eval_seconds": eval_s, "unit_seconds": unit_s,
        "budget_s": unit.budget_s, "max_runs": unit.max_runs, "eval_every": unit.eval_every,
    }


def _store(units_dir: Path, unit: GridUnit, result: dict[str, Any]) -> None:
    from ramrl.experiments.storage import atomic_write_bytes

    frame = pd.DataFrame(result["episodes"], columns=_EPISODE_COLUMNS)
    frame.insert(0, "seed", unit.seed)
    frame.insert(0, "n", unit.n)
    frame.insert(0, "N", unit.N)
    frame.insert(0, "learner", unit.learner)
    frame["known_pairs"] = frame["known_pairs"].astype("float64")
    frame["pairs"] = frame["pairs"].astype("float64")
    atomic_write_bytes(units_dir / f"{unit.name}.parquet", frame.to_parquet(index=False))
    # The JSON is written last: its presence marks the unit finished.
    _write_json(units_dir / f"{unit.name}.json", result["row"])
    progress = units_dir / f"{unit.name}.progress.json"
    if progress.exists():
        progress.unlink()


_EPISODE_COLUMNS = ["episode", "steps", "return", "outcome", "wall_time", "plan_seconds",
                    "policy_value", "evaluated", "known_pairs", "pairs"]


def _worker(unit: GridUnit, units_dir: str, deadline_s: float | None) -> None:
    result = run_unit(unit, units_dir, deadline_s)
    _store(Path(units_dir), unit, result)


def _killed(units_dir: Path, unit: GridUnit, seconds: float, deadline: bool) -> None:
    """Store a unit whose worker was killed, from its last progress file."""
    path = units_dir / f"{unit.name}.progress.json"
    status = "deadline" if deadline else "killed"
    try:
        data = json.loads(path.read_text())
        row, episodes, inflight = data["row"], data["episodes"], data.get("inflight", {})
    except (OSError, ValueError, KeyError):
        row, episodes, inflight = None, [], {}
    kind, params = LEARNERS[unit.learner]
    if row is None:
        row = {"learner": unit.learner, "agent": kind, "replan": params.get("replan"),
               "N": unit.N, "n": unit.n, "seed": unit.seed, "world": WORLD["kind"],
               "runs": 0, "steps_to_elbow": 0, "wall_seconds": 0.0, "plan_seconds": 0.0,
               "us_per_step": None, "plan_us_per_step": None, "steps_total": 0,
               "explore_steps": None, "known_pairs": None, "pairs": None, "v_star": None,
               "final_value": None, "final_value_over_v_star": None, "peak_rss_mb": None,
               "rss_after_env_mb": None, "learner_mb": None, "budget_s": unit.budget_s,
               "max_runs": unit.max_runs, "eval_every": unit.eval_every}
    row.update(status=status, censored=True, elbow_run=None, unit_seconds=seconds)
    # Inside the running episode (watcher thread): the steps and planning done so far.
    if inflight.get("steps"):
        steps, plan = int(inflight["steps"]), float(inflight["plan_seconds"])
        row.update(steps_to_elbow=steps, steps_total=steps, plan_seconds=plan,
                   wall_seconds=float(inflight["time_s"]),
                   us_per_step=1e6 * float(inflight["time_s"]) / steps,
                   plan_us_per_step=1e6 * plan / steps,
                   known_pairs=inflight["known_pairs"], pairs=inflight["pairs"])
        if inflight.get("all_known_step", -1) >= 0:
            row["explore_steps"] = int(inflight["all_known_step"])
    row["killed_note"] = ("killed inside an episode after its budget; numbers from the "
                          "last progress (<= 5 s old)")
    _store(units_dir, unit, {"row": row, "episodes": episodes})


def _load_row(units_dir: Path, unit: GridUnit) -> dict[str, Any] | None:
    path = units_dir / f"{unit.name}.json"
    if not (path.exists() and (units_dir / f"{unit.name}.parquet").exists()):
        return None
    try:
        row = json.loads(path.read_text())
    except ValueError:
        os.replace(path, path.with_name(path.name + ".damaged"))
        return None
    if row.get("status") == "deadline":
        return None          # cut short by the study's deadline: run again
    return row


def _run_all(out: Path, units: list[GridUnit], workers: int, max_hours: float,
             progress: bool) -> None:
    units_dir = out / "units"
    todo = [u for u in units if _load_row(units_dir, u) is None]
    ctx = multiprocessing.get_context("fork")
    t_start = time.perf_counter()
    deadline = t_start + 3600.0 * max_hours
    running: dict[str, tuple[Any, GridUnit, float, bool, float, float | None]] = {}
    done = 0
    pending = list(todo)
    while pending or running:
        while pending and len(running) < workers:
            unit = pending.pop(0)
            left = max(deadline - time.perf_counter(), 0.0)
            proc = ctx.Process(target=_worker, args=(unit, str(units_dir), left))
            proc.start()
            running[unit.name] = (proc, unit, left, False, time.perf_counter(), None)
        time.sleep(0.2)
        for name, (proc, unit, budget, cut, spawned, began) in list(running.items()):
            now = time.perf_counter()
            if began is None and (units_dir / f"{name}.progress.json").exists():
                # The worker's clock starts after its warm-up and the env's build.
                began = now
                running[name] = (proc, unit, budget, cut, spawned, began)
            grace = min(120.0, max(5.0, 0.25 * unit.budget_s))
            ends = min(began + unit.budget_s if began is not None
                       else spawned + _SETUP_LIMIT_S + unit.budget_s, deadline)
            cut = ends == deadline
            if proc.exitcode is None and now > ends + grace:
                proc.kill()
                proc.join()
                _killed(units_dir, unit, unit.budget_s + grace, cut)
            elif proc.exitcode is None:
                continue
            elif proc.exitcode != 0 and _load_row(units_dir, unit) is None:
                raise ResultsError(f"unit {name} failed (exit code {proc.exitcode}); "
                                   f"run it alone: ramrl.studies.grid_scaling.run_unit")
            del running[name]
            done += 1
            if progress:
                print(f"[{done}/{len(todo)}] {name} "
                      f"({time.perf_counter() - t_start:.0f} s)", flush=True)


# -- tables, summary, plots ---------------------------------------------------------------------
def _tables(out: Path, units: list[GridUnit]) -> tuple[pd.DataFrame, pd.DataFrame]:
    from ramrl.experiments.storage import atomic_write_bytes

    units_dir = out / "units"
    rows, parts = [], []
    for u in units:
        path = units_dir / f"{u.name}.json"
        if not path.exists():
            raise ResultsError(f"unit {u.name} has no result in {units_dir}")
        rows.append(json.loads(path.read_text()))
        parts.append(pd.read_parquet(units_dir / f"{u.name}.parquet"))
    table = pd.DataFrame(rows)
    episodes = pd.concat(parts, ignore_index=True)
    for stem, frame in (("units", table), ("episodes", episodes)):
        atomic_write_bytes(out / f"{stem}.parquet", frame.to_parquet(index=False))
        atomic_write_bytes(out / f"{stem}.csv", frame.to_csv(index=False).encode())
    return table, episodes


def _med(x: pd.Series) -> float | None:
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(x.median()) if len(x) else None


def _max(x: pd.Series) -> float | None:
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(x.max()) if len(x) else None


def summarize(table: pd.DataFrame) -> dict[str, Any]:
    """Per (learner, N) medians and the issue's targets, each met or not with the reason."""
    groups = []
    for (learner, N), g in table.groupby(["learner", "N"], sort=True):
        groups.append({
            "learner": learner, "N": int(N), "n": int(N) ** 2, "units": len(g),
            "elbow": int((g.status == "elbow").sum()),
            "censored": {s: int(c) for s, c in g[g.censored].status.value_counts().items()},
            "runs_to_elbow_median": _med(g.elbow_run),
            "steps_median": _med(g.steps_to_elbow),
            "wall_seconds_median": _med(g.wall_seconds),
            "plan_seconds_median": _med(g.plan_seconds),
            "us_per_step_pooled": (1e6 * float(g.wall_seconds.sum())
                                   / float(g.steps_to_elbow.sum())
                                   if g.steps_to_elbow.sum() else None),
            "plan_us_per_step_pooled": (1e6 * float(g.plan_seconds.sum())
                                        / float(g.steps_to_elbow.sum())
                                        if g.steps_to_elbow.sum() else None),
            "explore_steps_median": _med(g.explore_steps),
            "explore_reached": int(pd.to_numeric(g.explore_steps, errors="coerce")
                                   .notna().sum()),
            "final_value_over_v_star_median": _med(g.final_value_over_v_star),
            "learner_mb_max": _max(g.learner_mb),
        })
    by = {(g["learner"], g["N"]): g for g in groups}
    return {"groups": groups, "targets": _targets(table, by),
            "units": len(table), "censored_units": int(table.censored.sum())}


def _targets(table: pd.DataFrame, by: dict) -> dict[str, Any]:
    out: dict[str, Any] = {}

    def ratio(learner: str) -> tuple[float | None, str]:
        a, b = by.get((learner, 9)), by.get((learner, 35))
        if a is None or b is None:
            return None, f"{learner}: N = 9 or N = 35 not in this run"
        if a["explore_reached"] < a["units"] or b["explore_reached"] < b["units"]:
            return None, (f"{learner}: all live pairs known in {a['explore_reached']}/"
                          f"{a['units']} units at N = 9 and {b['explore_reached']}/"
                          f"{b['units']} at N = 35 (censored)")
        return b["explore_steps_median"] / a["explore_steps_median"], (
            f"{learner}: {a['explore_steps_median']:.0f} -> {b['explore_steps_median']:.0f} "
            f"steps (medians)")

    rams = [(s, *ratio(s)) for s in ("ram-rmax-every", "ram-rmax-on-known",
                                     "ram-rmax-doubling")]
    rm = ratio("rmax")
    measured = "; ".join(f"{why} = {r:.2f}x" if r is not None else why for _, r, why in rams)
    measured += f"; beside it {rm[1]}" + (f" = {rm[0]:.2f}x" if rm[0] is not None else "")
    known = [r for _, r, _ in rams if r is not None]
    out["explore"] = {"target": TARGETS["explore"], "measured": measured,
                      "met": bool(known) and all(r <= 1.5 for r in known),
                      "why": ("every measured schedule grows <= 1.5x" if known and
                              all(r <= 1.5 for r in known) else
                              "not measured" if not known else
                              "a schedule grows more than 1.5x")}

    def per_step(learners: tuple[str, ...], limit_us: float, key: str) -> None:
        parts, met, why = [], True, []
        for s in learners:
            g = by.get((s, 100))
            if g is None:
                parts.append(f"{s}: not in this run")
                met = False
                why.append(f"{s} not run at N = 100")
                continue
            us = g["us_per_step_pooled"]
            parts.append(f"{s}: {us:.1f} us/step over {g['units']} seeds, "
                         f"{g['elbow']}/{g['units']} to the elbow" if us is not None
                         else f"{s}: no steps")
            if g["elbow"] < g["units"]:
                met = False
                why.append(f"{s}: {g['units'] - g['elbow']} unit(s) censored "
                           f"({g['censored']}), so not 'to the elbow'")
            if us is None or us > limit_us:
                met = False
                why.append(f"{s}: {us if us is None else round(us, 1)} us > {limit_us:g} us")
        out[key] = {"target": TARGETS[key], "measured": "; ".join(parts), "met": met,
                    "why": "; ".join(why) or f"<= {limit_us:g} us per step, every seed at "
                                              f"its elbow"}

    per_step(("ram-rmax-every",), 1000.0, "every_1e4")
    per_step(("ram-rmax-on-known", "ram-rmax-doubling"), 20.0, "schedules_1e4")
    g = table[(table.learner == "ram-rmax-on-known") & (table.N == 1000)]
    if not len(g):
        out["on_known_1e6"] = {"target": TARGETS["on_known_1e6"], "met": False,
                               "measured": "N = 1000 not in this run",
                               "why": "not measured"}
    else:
        wall = [float(w) for w in g.wall_seconds]
        mb = pd.to_numeric(g.learner_mb, errors="coerce")
        ok_time = bool((g.status == "elbow").all()) and max(wall) <= 600.0
        ok_mem = bool(mb.notna().all()) and float(mb.max()) <= 1024.0
        out["on_known_1e6"] = {
            "target": TARGETS["on_known_1e6"], "met": ok_time and ok_mem,
            "measured": (f"{int((g.status == 'elbow').sum())}/{len(g)} units at the elbow; "
                         f"wall to the elbow (or to the stop) {', '.join(f'{w:.0f}' for w in wall)}"
                         f" s; learner memory max {float(mb.max()):.0f} MB"
                         if mb.notna().any() else "no memory measured"),
            "why": ("within 10 min and 1 GB" if ok_time and ok_mem else
                    "; ".join(x for x in (
                        None if ok_time else "not every unit reached the elbow within "
                                             "600 s",
                        None if ok_mem else "memory above 1 GB or not measured") if x))}
    return out


def _fmt(x: Any, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    if isinstance(x, float):
        return f"{x:,.{digits}f}"
    return f"{x:,}" if isinstance(x, int) else str(x)


def summary_markdown(s: dict[str, Any]) -> str:
    """``summary.md``: the per-(learner, N) table, then each target beside our number."""
    lines = ["# Grid scaling study (issue 11, item 4): summary", "",
             f"{s['units']} units, {s['censored_units']} censored (status budget / killed / "
             f"max-runs / deadline).", "",
             "Medians over seeds; us / step pooled over seeds (total wall seconds to the "
             "elbow, or to the stop if censored, over total steps; wall includes planning).",
             "",
             "| learner | N | n | elbow / units | censored | runs to elbow | steps | wall s "
             "| plan s | us / step | plan us / step | explore steps | final V / V* | learner "
             "MB (max) |",
             "|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for g in s["groups"]:
        cens = ", ".join(f"{k} {v}" for k, v in g["censored"].items()) or "-"
        lines.append(
            f"| {g['learner']} | {g['N']} | {g['n']:,} | {g['elbow']}/{g['units']} | {cens} "
            f"| {_fmt(g['runs_to_elbow_median'], 0)} | {_fmt(g['steps_median'], 0)} | "
            f"{_fmt(g['wall_seconds_median'], 2)} | {_fmt(g['plan_seconds_median'], 2)} | "
            f"{_fmt(g['us_per_step_pooled'])} | {_fmt(g['plan_us_per_step_pooled'])} | "
            f"{_fmt(g['explore_steps_median'], 0)} ({g['explore_reached']}/{g['units']}) | "
            f"{_fmt(g['final_value_over_v_star_median'], 3)} | "
            f"{_fmt(g['learner_mb_max'], 0)} |")
    lines += ["", "## Targets", ""]
    for t in s["targets"].values():
        lines += [f"- **{'met' if t['met'] else 'not met'}**: {t['target']}",
                  f"  - measured: {t['measured']}", f"  - why: {t['why']}"]
    return "\n".join(lines) + "\n"


def _plot(table: pd.DataFrame, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ramrl.experiments.storage import atomic_write_bytes

    panels = (("us_per_step", "wall us / step (to elbow or stop)"),
              ("plan_seconds", "planning seconds"),
              ("explore_steps", "steps until all live pairs known"),
              ("learner_mb", "peak RSS - RSS after env (MB)"))
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for ax, (col, label) in zip(axes.ravel(), panels, strict=True):
        for learner, g in table.groupby("learner", sort=False):
            vals = pd.to_numeric(g[col], errors="coerce")
            med = vals.groupby(g.n).median()
            med = med[med > 0]
            if not len(med):
                continue
            (line,) = ax.plot(med.index, med.values, "-o", label=learner)
            cens = g[g.censored & (vals > 0)]
            if len(cens):
                ax.scatter(cens.n, pd.to_numeric(cens[col], errors="coerce"),
                           facecolors="none", edgecolors=line.get_color(), s=80)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("states n")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Grid scaling (medians over seeds; open circles: censored units)")
    fig.tight_layout()
    files = []
    for ext in ("png", "svg"):
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format=ext, dpi=120)
        atomic_write_bytes(out / f"grid-scaling.{ext}", buf.getvalue())
        files.append(str(out / f"grid-scaling.{ext}"))
    plt.close(fig)
    return files


def reproduce_grid_scaling(out_dir: str | Path, *, quick: bool = False, seeds: int = 3,
                           sizes: tuple[int, ...] | None = None,
                           learners: tuple[str, ...] | None = None,
                           budget_s: float = 1800.0, max_runs: int = 3000,
                           eval_every: int = 1, confirm: int = 3, workers: int = 2,
                           max_hours: float = 2.0, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) the study, then write the tables, plots and summary.

    Returns:
        ``{"summary": dict, "files": [...], "seconds": float}``.
    """
    from ramrl.experiments.backends import check_workers
    from ramrl.experiments.storage import atomic_write_bytes

    t0 = time.perf_counter()
    workers = check_workers(workers)
    if quick:
        seeds, budget_s, max_runs = 1, min(budget_s, 5.0), min(max_runs, 100)
    units = default_units(seeds=seeds, sizes=sizes, learners=learners, budget_s=budget_s,
                          max_runs=max_runs, eval_every=eval_every, confirm=confirm,
                          quick=quick)
    if not units:
        raise ValidationError("no units: the sizes given exceed every learner's largest N")
    out = Path(out_dir)
    (out / "units").mkdir(parents=True, exist_ok=True)
    config = {"units": [asdict(u) for u in units], "world": WORLD,
              "learners": {k: LEARNERS[k] for k in sorted({u.learner for u in units})}}
    cfg_path = out / "config.json"
    if cfg_path.exists():
        if json.loads(cfg_path.read_text()) != json.loads(dumps(config)):
            raise ResultsError(f"{out} holds results of another configuration ({cfg_path}); "
                               f"use a new --out folder or delete it")
    else:
        _write_json(cfg_path, config)
    _run_all(out, units, workers, max_hours, progress)
    table, _ = _tables(out, units)
    summary = summarize(table)
    summary["seconds"] = time.perf_counter() - t0
    _write_json(out / "summary.json", summary)
    atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
    files = _plot(table, out)
    return {"summary": summary, "files": files, "seconds": summary["seconds"]}


@click.command("grid-scaling", cls=RamrlCommand)
@click.option("--out", default="results/grid-scaling", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--quick", is_flag=True,
              help="N = 9 and 15, 1 seed, 5 s and 100 runs per unit (~30-60 s; CI).")
@click.option("--seeds", default=3, show_default=True, type=BoundedInt(1, 100),
              help="Seeds 0 .. SEEDS-1 (layout and learner).")
@click.option("--sizes", default=None, type=IntList(2, 1000),
              help="Sizes N (e.g. 9,35,100) [default: the grid in the module doc]; a "
                   "learner runs at those up to its largest default N.")
@click.option("--learner", "learners", multiple=True, type=click.Choice(list(LEARNERS)),
              help="Only these learners (repeat the option) [default: all].")
@click.option("--budget-s", default=1800.0, show_default=True,
              type=FiniteFloat(1.0, 86400.0), help="Wall budget per unit, seconds; a unit "
                                                  "that uses it is censored.")
@click.option("--max-runs", default=3000, show_default=True, type=BoundedInt(1, MAX_RUNS),
              help="Episode budget per unit.")
@click.option("--eval-every", default=1, show_default=True, type=BoundedInt(1, MAX_RUNS),
              help="Evaluate the greedy policy every this many episodes.")
@click.option("--confirm", default=3, show_default=True, type=BoundedInt(1, 1000),
              help="Stop a unit after this many consecutive evaluations >= 0.9 V*.")
@click.option("--workers", default=2, show_default=True, type=BoundedInt(1, MAX_WORKERS),
              help="Units run at once (one process each).")
@click.option("--max-hours", default=2.0, show_default=True,
              type=FiniteFloat(0.001, 1000.0),
              help="Wall time of the whole study; units cut by it are rerun on resume.")
@click.option("--no-progress", is_flag=True, help="No progress lines.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def command(out: str, quick: bool, seeds: int, sizes: tuple[int, ...] | None,
            learners: tuple[str, ...], budget_s: float, max_runs: int, eval_every: int,
            confirm: int, workers: int, max_hours: float, no_progress: bool,
            as_json: bool) -> None:
    """Scaling with the world's size: RAM-Rmax (each schedule), Rmax, Q-learning.

    Generated random-walls worlds of N x N cells (default N = 9, 30, 35, 100, 316, 1000;
    see ramrl.studies.grid_scaling), 3 seeds; each (learner, N, seed) in its own process
    with a wall budget (default 30 min; censored when used up). Default wall time at most
    2 hours (--max-hours) on --workers 2. Writes units/episodes tables (parquet + csv),
    grid-scaling.png/svg, summary.md/json; rerunning resumes.
    """
    result = reproduce_grid_scaling(out, quick=quick, seeds=seeds, sizes=sizes,
                                    learners=learners or None, budget_s=budget_s,
                                    max_runs=max_runs, eval_every=eval_every,
                                    confirm=confirm, workers=workers, max_hours=max_hours,
                                    progress=not no_progress)
    if as_json:
        click.echo(dumps(result["summary"], indent=1))
    else:
        click.echo(summary_markdown(result["summary"]))
        click.echo("Files: " + ", ".join(result["files"]))
