"""The combination-lock reproduction: tables, bounds, slopes, seeds, atomic writes, plots."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from ramrl.agents import RAMRmax, Rmax
from ramrl.bounds import lock_bounds
from ramrl.envs.combination_lock import CombinationLockEnv, knowledge
from ramrl.errors import ResultsError, ValidationError
from ramrl.experiments.sample_complexity import (
    count_non_eps_optimal_steps,
    sample_complexity_report,
)
from ramrl.studies import lower_bounds as lb
from ramrl.studies.lower_bounds import command as lower_bounds_cmd

REQUIRED = ["agent", "variant", "n", "m", "k", "seed", "steps_to_goal", "censored"]
NS, MS, SEEDS = (8, 16, 32, 64), (2, 4), 8


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("locks")
    return lb.run_lower_bounds(out, ns=NS, ms=MS, seeds=SEEDS, workers=1, plot=True)


def test_tables_have_the_required_columns_and_match(sweep) -> None:
    df = sweep["frame"]
    assert list(df.columns[:8]) == ["agent", "variant", "n", "m", "k"] + REQUIRED[5:]
    assert set(REQUIRED) <= set(df.columns)
    assert len(df) == len(lb.LEARNERS) * len(NS) * len(MS) * SEEDS
    assert not df["censored"].any()
    assert (df["k"] == 3).all()
    assert (df["step_cap"] == 10 * df["m"] * df["n"] ** 2 + 100).all()
    stored = pd.read_parquet(sweep["paths"]["parquet"])
    pd.testing.assert_frame_equal(stored, df)
    csv = pd.read_csv(sweep["paths"]["csv"])
    assert csv[REQUIRED].astype(str).equals(df[REQUIRED].astype(str))
    for key in ("plot", "constructions"):
        assert sweep["paths"][key].stat().st_size > 10_000


def test_ram_rmax_within_its_bound_on_every_seed(sweep) -> None:
    df = sweep["frame"]
    ram = df[df["agent"] == "ram-rmax"]
    assert len(ram) == len(NS) * len(MS) * SEEDS
    C = lb.RAM_RMAX_CONSTANT
    assert (ram["steps_to_goal"] <= C * ram["n"] * ram["m"] * ram["k"]).all()
    explorer = df[df["agent"] == "explorer"]
    worst = [lock_bounds(n, m)["explorer_worst_case"]
             for n, m in zip(explorer["n"], explorer["m"], strict=True)]
    assert (explorer["steps_to_goal"].to_numpy() <= np.array(worst)).all()


def test_fitted_slopes_are_in_the_stated_ranges(sweep) -> None:
    slopes = sweep["slopes"].set_index(["agent", "variant"])
    for agent, variant in lb.LEARNERS:
        row = slopes.loc[(agent, variant)]
        low, high = lb.EXPECTED_SLOPES[agent]
        assert low <= row["n_exponent"] <= high, (agent, variant, row["n_exponent"])
        assert bool(row["within"])
    # The separation the paper proves: one-known learners grow faster than both-known ones.
    fast = slopes.loc[("ram-rmax", "both-known"), "n_exponent"]
    for agent, variant in lb.LEARNERS:
        if agent not in ("ram-rmax", "explorer"):
            assert slopes.loc[(agent, variant), "n_exponent"] > fast + 0.6
    stored = pd.read_csv(sweep["paths"]["slopes"])
    assert len(stored) == len(lb.LEARNERS)


def test_one_known_learners_are_quadratic_both_known_linear(sweep) -> None:
    df = sweep["frame"]
    mean = df.groupby(["agent", "variant", "m", "n"])["steps_to_goal"].mean()
    for m in MS:
        n = NS[-1]
        both = mean[("ram-rmax", "both-known", m, n)]
        for agent, variant in (("eta-only", "eta-known"), ("rmax", "eta-known"),
                               ("kappa-only", "kappa-known"), ("q-learning", "kappa-known")):
            assert mean[(agent, variant, m, n)] > 5 * both


def test_locks_are_paired_and_seeds_stable(sweep) -> None:
    df = sweep["frame"]
    key = ["n", "m", "seed"]
    both = df[df["agent"] == "ram-rmax"].set_index(key)[["i_star", "j_star"]].sort_index()
    kappa = df[df["agent"] == "kappa-only"].set_index(key)[["i_star", "j_star"]].sort_index()
    pd.testing.assert_frame_equal(both, kappa)          # same lock for one seed
    run = lb._Run("q-learning", "eta-known", 16, 4, 3, 10_000, 2007)
    assert lb.run_one(run) == lb.run_one(run)
    row = df[(df["agent"] == "q-learning") & (df["variant"] == "eta-known") & (df["n"] == 16)
             & (df["m"] == 4) & (df["seed"] == 3)].iloc[0]
    assert lb.run_one(run)["steps_to_goal"] == row["steps_to_goal"]
    # Stable keys: a seed's lock does not depend on which other seeds / sizes are run.
    assert lb.lock_seed(2007, "eta-known", 16, 4, 3) == lb.lock_seed(2007, "eta-known", 16, 4, 3)
    assert lb.lock_seed(2007, "eta-known", 16, 4, 3) != lb.lock_seed(2007, "eta-known", 16, 4, 4)


def test_workers_do_not_change_results(tmp_path) -> None:
    learners = (("rmax", "kappa-known"), ("explorer", "both-known"))
    one = lb.run_lower_bounds(tmp_path / "a", ns=(8, 16), ms=(3,), seeds=2, workers=1,
                              learners=learners, plot=False)["frame"]
    two = lb.run_lower_bounds(tmp_path / "b", ns=(8, 16), ms=(3,), seeds=2, workers=2,
                              learners=learners, plot=False)["frame"]
    pd.testing.assert_frame_equal(one, two)


def test_step_cap_censors(tmp_path) -> None:
    df = lb.run_lower_bounds(tmp_path, ns=(32,), ms=(4,), seeds=[1, 2], step_cap=20,
                             learners=(("rmax", "eta-known"),), plot=False)["frame"]
    assert df["censored"].all() and (df["steps_to_goal"] == 20).all()
    slopes = lb.fit_slopes(df)
    assert slopes.loc[0, "censored"] == 2 and not slopes.loc[0, "within"]


def test_bad_parameters_and_unwritable_folder(tmp_path) -> None:
    with pytest.raises(ValidationError, match="ns"):
        lb.run_lower_bounds(tmp_path, ns=(2,), plot=False)
    with pytest.raises(ValidationError, match="agent"):
        lb.run_lower_bounds(tmp_path, ns=(8,), learners=(("oracle", "eta-known"),))
    with pytest.raises(ValidationError, match="needs kappa"):
        lb.make_lock_agent("ram-rmax", knowledge(CombinationLockEnv(n=5, m=2,
                                                                    variant="eta-known")), 0)
    if os.geteuid() == 0:
        pytest.skip("root can write anywhere")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(ResultsError, match="not writable"):
            lb.run_lower_bounds(ro / "out", ns=(8,), seeds=1, plot=False)
    finally:
        ro.chmod(0o700)


def test_failed_write_keeps_the_old_table(tmp_path, monkeypatch) -> None:
    from ramrl.experiments import storage

    learners = (("explorer", "both-known"),)
    lb.run_lower_bounds(tmp_path, ns=(8,), ms=(2,), seeds=1, learners=learners, plot=False)
    before = (tmp_path / "scaling.csv").read_bytes()

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(storage, "_write_all", full)
    with pytest.raises(ResultsError, match="disk full"):
        lb.run_lower_bounds(tmp_path, ns=(8, 16), ms=(2,), seeds=1, learners=learners,
                            plot=False)
    assert (tmp_path / "scaling.csv").read_bytes() == before
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]


class _Oracle:
    """Follows the true optimal policy (for the sample-complexity counter)."""

    def __init__(self, policy) -> None:
        self.policy = policy

    def begin_episode(self, obs) -> None:
        pass

    def act(self, obs) -> int:
        return int(self.policy[obs])

    def observe(self, *args) -> None:
        pass


def test_sample_complexity_counts_non_eps_optimal_actions() -> None:
    import ramrl

    env = CombinationLockEnv(n=10, m=3, variant="eta-known", i_star=6, j_star=2)
    plan = ramrl.solve(env.ram, gamma=1.0)
    out = count_non_eps_optimal_steps(env, _Oracle(plan.policy), epsilon=0.5, episodes=3)
    assert out["non_eps_optimal_steps"] == 0 and out["steps"] == 3 * 7 and out["episodes"] == 3
    # Resetting from s_1 is 2 steps worse than going on: a mistake for eps < 2 only.
    bad_policy = plan.policy.copy()
    bad_policy[1] = 1
    out = count_non_eps_optimal_steps(env, _Oracle(bad_policy), epsilon=0.5, max_steps=50)
    assert out["truncated"] and out["non_eps_optimal_steps"] == 25
    out = count_non_eps_optimal_steps(env, _Oracle(bad_policy), epsilon=2.5, max_steps=50)
    assert out["non_eps_optimal_steps"] == 0


def test_sample_complexity_ram_rmax_below_rmax_and_bound() -> None:
    env = CombinationLockEnv(n=16, m=4, variant="eta-known", i_star=12, j_star=3)
    kn = knowledge(env, "both-known")
    counts = {}
    for name, agent in (
            ("ram", RAMRmax(kn.kappa, kn.eta, kn.type_reward, kn.type_terminal,
                            r_max=kn.r_max, M=1, gamma=0.95, seed=0)),
            ("flat", Rmax(16, 4, kn.reward, kn.terminal, r_max=kn.r_max, M=1, gamma=0.95,
                          seed=0))):
        rep = sample_complexity_report(env, agent, epsilon=0.1, delta=0.05, gamma=0.95,
                                       episodes=10)
        counts[name] = rep["measured"]["non_eps_optimal_steps"]
        assert rep["params"] == {"n": 16, "m": 4, "k": 3, "l": 3}
        assert counts[name] < rep["bound"]["ram_rmax"]["rough"]["steps"]
        # Once explored, the learner is optimal: later episodes make no mistakes.
        assert rep["measured"]["per_episode"][-1] == 0
    assert 0 < counts["ram"] < counts["flat"]


def test_lower_bounds_command(tmp_path) -> None:
    res = CliRunner().invoke(lower_bounds_cmd, ["--out", str(tmp_path), "--ns", "8,16",
                                                "--ms", "2", "--seeds", "2", "--workers", "1",
                                                "--no-plot", "--no-sample-complexity"])
    assert res.exit_code == 0, res.output
    assert "n exponent" in res.output and "RAM-Rmax: max steps / (n m k)" in res.output
    assert (tmp_path / "scaling.parquet").exists() and (tmp_path / "scaling.csv").exists()
    res = CliRunner().invoke(lower_bounds_cmd, ["--out", str(tmp_path), "--ns", "8,x"])
    assert res.exit_code == 2


def test_sample_complexity_command_on_the_marble_maze() -> None:
    from ramrl.cli.bounds import sample_complexity as sc_cmd

    res = CliRunner().invoke(sc_cmd, ["--env", "ramrl/MarbleMaze-v0", "--episodes", "3",
                                      "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["params"] == {"n": 81, "m": 4, "k": 18, "l": 5}
    assert 0 < data["measured"]["non_eps_optimal_steps"] <= data["measured"]["steps"]
    assert data["bound"]["vacuous"] is True
