"""Planning speed: one Bellman sweep on grid-like RAMs, and full solves (docs/performance.md).

Usage (from the repo root, with the ``bench`` extra for mdptoolbox-hiive)::

    .venv/bin/pip install -e '.[bench]'
    .venv/bin/python benchmarks/bench_planning.py [--sizes 1e3 1e4 1e5 1e6] [--repeats 21]
                                                  [--json out.json]

Sweeps: on a sqrt(n) x sqrt(n) grid with random thin walls (k = 16 wall-pattern types,
m = 4 actions, l = 5 outcomes, the paper's grid dynamics), the seconds per full Jacobi
Bellman sweep V -> max_a Q of

* ``ram-parallel``: the compiled RAM kernel ``ramrl.planning.kernels.ram_sweep_parallel``
  (all cores),
* ``ram-serial``: the compiled single-thread kernel
  ``ramrl.planning.kernels.ram_sweep``,
* ``flat``: ramrl's flat path (``ramrl.planning._inputs._flat_backup`` + max) on ``to_mdp(ram)``,
* ``scipy-csr``: a plain ``(R + gamma * (P @ V).reshape(n, m)).max(1)`` on the same CSR,
* ``mdptoolbox``: mdptoolbox-hiive's ``_bellmanOperator`` (``skip_check=True``).

Each is the median of ``--repeats`` timed sweeps after a warm-up (numba compiled and
cached first). The memory floor of a RAM sweep is the bytes it must touch, 37 per state
(eta as int32: 20, kappa as uint8: 1, V read: 8, V' written: 8), over the copy bandwidth
(bytes read + written per second) of a large ``numpy.copyto`` measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import numba
import numpy as np

import ramrl
from ramrl.planning import _inputs, kernels

WALL_BITS = (1, 2, 4, 8)                       # N, E, S, W
MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))
BYTES_PER_STATE = 37


def grid_action_model() -> np.ndarray:
    """The paper's grid dynamics per wall pattern: intended move 0.8, each side 0.1;
    a move into a wall becomes "stay" (outcome 4)."""
    t = np.zeros((16, 4, 5))
    for c in range(16):
        for a in range(4):
            for d, p in ((a, 0.8), ((a + 1) % 4, 0.1), ((a + 3) % 4, 0.1)):
                t[c, a, 4 if c & WALL_BITS[d] else d] += p
    return t


def grid_from_walls(h: np.ndarray, vw: np.ndarray, goal: int | None = None,
                    step: float = -0.001, goal_reward: float = 1.0) -> ramrl.RAM:
    """A RAM of a grid with thin walls: h (rows+1, cols) above each cell, vw (rows, cols+1)
    left of each cell. With ``goal``, that cell gets a 17th, terminal type."""
    rows, cols = vw.shape[0], h.shape[1]
    n = rows * cols
    r, c = np.divmod(np.arange(n), cols)
    walls = (h[r, c] * 1) | (vw[r, c + 1] * 2) | (h[r + 1, c] * 4) | (vw[r, c] * 8)
    eta = np.empty((n, 5), dtype=np.int64)
    for d, (dr, dc) in enumerate(MOVES):
        eta[:, d] = np.where(walls & WALL_BITS[d], -1, (r + dr) * cols + (c + dc))
    eta[:, 4] = np.arange(n)
    kappa = walls.astype(np.int64)
    t = grid_action_model()
    reward = np.full((16, 4), step)
    terminal = np.zeros(16, dtype=bool)
    if goal is not None:
        kappa[goal] = 16
        t = np.concatenate([t, np.zeros((1, 4, 5))])
        t[16, :, 4] = 1.0
        reward = np.vstack([reward, np.full((1, 4), goal_reward)])
        terminal = np.append(terminal, True)
    return ramrl.RAM(kappa, t, eta, reward, terminal)


def random_walls(rows: int, cols: int, p: float, rng: np.random.Generator):
    h = rng.random((rows + 1, cols)) < p
    vw = rng.random((rows, cols + 1)) < p
    h[0], h[-1], vw[:, 0], vw[:, -1] = True, True, True, True
    return h, vw


def maze_walls(rows: int, cols: int, p_open: float, rng: np.random.Generator):
    """A random depth-first spanning-tree maze (every cell reachable), then each remaining
    interior wall removed with probability ``p_open``."""
    h = np.ones((rows + 1, cols), dtype=bool)
    vw = np.ones((rows, cols + 1), dtype=bool)
    seen = np.zeros((rows, cols), dtype=bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        r, c = stack[-1]
        options = [(dr, dc) for dr, dc in MOVES
                   if 0 <= r + dr < rows and 0 <= c + dc < cols and not seen[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        dr, dc = options[int(rng.integers(len(options)))]
        if dr:
            h[r + max(dr, 0), c] = False
        else:
            vw[r, c + max(dc, 0)] = False
        seen[r + dr, c + dc] = True
        stack.append((r + dr, c + dc))
    h[1:-1] &= rng.random((rows - 1, cols)) >= p_open
    vw[:, 1:-1] &= rng.random((rows, cols - 1)) >= p_open
    return h, vw


def median_time(fn, repeats: int) -> float:
    fn()                                                    # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def copy_bandwidth(repeats: int) -> float:
    """Bytes read + written per second by numpy.copyto on 256 MiB arrays."""
    a = np.ones(2**25)
    b = np.empty_like(a)
    return 2 * a.nbytes / median_time(lambda: np.copyto(b, a), repeats)


def sweep_benchmark(n: int, repeats: int, bandwidth: float, gamma: float,
                    rng: np.random.Generator, peers: bool) -> dict:
    side = int(round(math.sqrt(n)))
    ram = grid_from_walls(*random_walls(side, side, 0.25, rng))
    n = ram.n_states
    arr = _inputs._ram_arrays(ram, None, None, None)
    r_eff, gt = kernels.fold_known(arr.kappa, arr.t, arr.reward, arr.term, arr.known, arr.r_max,
                               gamma)
    V = rng.normal(size=n)
    out = np.empty(n)
    nblocks = 8 * numba.get_num_threads()
    rows: dict[str, float] = {}
    rows["ram-parallel"] = median_time(
        lambda: kernels.ram_sweep_parallel(V, out, arr.kappa, arr.eta, r_eff, gt, nblocks),
        repeats)
    ref = out.copy()
    rows["ram-serial"] = median_time(
        lambda: kernels.ram_sweep(V, out, arr.kappa, arr.eta, r_eff, gt), repeats)
    np.testing.assert_array_equal(out, ref)
    mdp = ramrl.to_mdp(ram)
    known = np.ones((n, 4), dtype=bool)
    flat_out = _inputs._flat_backup(mdp, V, gamma, known, 0.0).max(axis=1)
    np.testing.assert_allclose(flat_out, ref, atol=1e-9)
    rows["flat"] = median_time(
        lambda: _inputs._flat_backup(mdp, V, gamma, known, 0.0).max(axis=1), repeats)
    P, R = mdp.P, np.asarray(mdp.R)
    rows["scipy-csr"] = median_time(lambda: (R + gamma * (P @ V).reshape(n, 4)).max(axis=1),
                                    repeats)
    if peers:
        try:
            from hiive.mdptoolbox.mdp import MDP as ToolboxMDP
        except ImportError:
            print("mdptoolbox-hiive not installed (pip install -e '.[bench]'); skipped",
                  file=sys.stderr)
        else:
            P_list = [P[a::4].tocsr() for a in range(4)]
            vi = ToolboxMDP(P_list, R, gamma, 0.01, 1000, skip_check=True)
            _, v_tb = vi._bellmanOperator(V)
            np.testing.assert_allclose(v_tb, ref, atol=1e-9)
            rows["mdptoolbox"] = median_time(lambda: vi._bellmanOperator(V), repeats)
    floor = BYTES_PER_STATE * n / bandwidth
    updates = n * 4 * 5
    return {
        "n": n, "floor_s": floor,
        "solvers": {name: {"seconds": s, "sweeps_per_s": 1 / s, "updates_per_s": updates / s,
                           "x_floor": s / floor, "x_vs_ram_parallel": s / rows["ram-parallel"]}
                    for name, s in rows.items()},
    }


def solve_benchmark(name: str, ram: ramrl.RAM, repeats: int) -> list[dict]:
    exact = ramrl.policy_iteration(ram, gamma=1.0)
    steps = ramrl.evaluate_policy(ram, exact.policy, on_improper="flag").steps
    runs = {
        "value-iteration/gauss-seidel": lambda: ramrl.value_iteration(
            ram, gamma=1.0, tol=1e-10, method="gauss-seidel"),
        "value-iteration/jacobi": lambda: ramrl.value_iteration(
            ram, gamma=1.0, tol=1e-10, method="jacobi"),
        "policy-iteration": lambda: ramrl.policy_iteration(ram, gamma=1.0),
        "solve": lambda: ramrl.solve(ram, gamma=1.0),
    }
    out = []
    for label, fn in runs.items():
        res = fn()
        seconds = median_time(fn, repeats)
        finite = np.isfinite(exact.V)
        out.append({"model": name, "n": ram.n_states, "solver": label,
                    "iterations": res.iterations, "converged": res.converged,
                    "seconds": seconds,
                    "max_error": float(np.max(np.abs(res.V[finite] - exact.V[finite]))),
                    "max_expected_steps": float(np.max(steps[np.isfinite(steps)]))})
    return out


def machine() -> dict:
    info = {"python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "threads": numba.get_num_threads(),
            "cpus": os.cpu_count(), "platform": platform.platform()}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next(x.split(":", 1)[1].strip() for x in f if x.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="+", type=float, default=[1e3, 1e4, 1e5, 1e6])
    parser.add_argument("--repeats", type=int, default=21)
    parser.add_argument("--gamma", type=float, default=0.95)
    parser.add_argument("--seed", type=int, default=20070722)
    parser.add_argument("--no-peers", action="store_true", help="skip mdptoolbox-hiive")
    parser.add_argument("--no-solves", action="store_true", help="skip the full solves")
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args(argv)
    seeds = np.random.SeedSequence(args.seed).spawn(len(args.sizes) + 1)
    bandwidth = copy_bandwidth(args.repeats)
    report = {"machine": machine(), "copy_bandwidth_GBps": bandwidth / 1e9, "sweeps": [],
              "solves": []}
    print(f"copy bandwidth {bandwidth / 1e9:.2f} GB/s (read + write); "
          f"{numba.get_num_threads()} numba threads")
    header = (f"{'n':>9} {'solver':<13} {'ms/sweep':>10} {'sweeps/s':>10} {'updates/s':>10} "
              f"{'x floor':>8} {'x ram-par':>9}")
    print(header)
    for size, seed in zip(args.sizes, seeds, strict=False):
        row = sweep_benchmark(int(size), args.repeats, bandwidth, args.gamma,
                              np.random.default_rng(seed), not args.no_peers)
        report["sweeps"].append(row)
        for name, r in row["solvers"].items():
            print(f"{row['n']:>9} {name:<13} {1e3 * r['seconds']:>10.3f} "
                  f"{r['sweeps_per_s']:>10.1f} {r['updates_per_s']:>10.3g} "
                  f"{r['x_floor']:>8.2f} {r['x_vs_ram_parallel']:>9.2f}")
        print(f"{row['n']:>9} {'(floor)':<13} {1e3 * row['floor_s']:>10.3f}")
    if not args.no_solves:
        rng = np.random.default_rng(seeds[-1])
        models = {"maze-100x100": grid_from_walls(*maze_walls(100, 100, 0.1, rng), goal=0)}
        try:
            from ramrl.envs import load_layout
            models["marble-maze-9x9"] = load_layout("marble_maze").ram
        except Exception as exc:  # noqa: BLE001 - the env is optional here
            print(f"marble maze unavailable ({exc}); using a 9x9 maze", file=sys.stderr)
            models["maze-9x9"] = grid_from_walls(*maze_walls(9, 9, 0.1, rng), goal=0)
        print(f"\n{'model':<16} {'solver':<29} {'iterations':>10} {'seconds':>9} "
              f"{'max |V - V*|':>12}")
        for name, ram in models.items():
            for r in solve_benchmark(name, ram, max(3, args.repeats // 4)):
                report["solves"].append(r)
                print(f"{name:<16} {r['solver']:<29} {r['iterations']:>10} "
                      f"{r['seconds']:>9.4f} {r['max_error']:>12.2e}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
