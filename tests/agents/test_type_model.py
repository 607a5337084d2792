"""The type model file (issue 14): round trip, mapping by name, bad input."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from learners import small_maze

from ramrl.agents import RAMRmax, TypeModel
from ramrl.envs.layout import load_layout
from ramrl.errors import CheckpointError, ValidationError
from ramrl.ram import RAM

MAZE = load_layout("marble_maze").ram


def _model() -> TypeModel:
    return TypeModel.from_ram(MAZE, 20.0, source="test")


def test_round_trip(tmp_path) -> None:
    tm = _model()
    tm.save(tmp_path / "m.npz")
    back = TypeModel.load(tmp_path / "m.npz")
    assert back.type_names == tm.type_names and back.action_names == tm.action_names
    assert back.outcome_names == tm.outcome_names and back.source == "test"
    assert np.array_equal(back.counts, tm.counts) and np.array_equal(back.t, tm.t)
    assert "pit" not in back.type_names and "goal" not in back.type_names


def test_from_agent_keeps_real_samples() -> None:
    agent = RAMRmax.from_ram(MAZE, r_max=1.0, seed=0)
    agent.counts_[0, 0, 0] = 3.0
    tm = TypeModel.from_agent(agent, MAZE)
    assert tm.counts[tm.type_names.index("open"), 0, 0] == 3.0
    assert tm.z.sum() == 3.0


def _permuted(ram: RAM, perm: np.ndarray) -> RAM:
    """The same world with its type indices permuted (type c becomes perm[c])."""
    inv = np.argsort(perm)
    names = tuple(np.asarray(ram.type_names, dtype=object)[inv].tolist())
    return RAM(perm[ram.kappa], ram.t[inv], ram.eta, ram.reward[inv], ram.terminal[inv],
               ram.action_names, names, ram.outcome_names)


def test_permuted_type_indices_map_by_name() -> None:
    tm = TypeModel.from_ram(MAZE, 10.0)
    perm = np.random.default_rng(3).permutation(MAZE.n_types)
    target = _permuted(MAZE, perm)
    counts, covered = tm.align(target)
    live = ~target.terminal
    assert covered[live].all() and not covered[~live].any()
    assert np.allclose(counts[live], target.t[live] * 10.0)


def test_target_outcomes_the_prior_lacks_start_at_zero() -> None:
    tm = TypeModel(("open",), ("north",), ("north", "stay"), np.array([[[8.0, 2.0]]]))
    target = RAM([0, 1], None, [[1, 0, 1], [1, 1, 1]], [[-1.0], [1.0]], [False, True],
                 ("north",), ("open", "goal"), ("stay", "jump", "north"))
    counts, covered = tm.align(target)
    assert counts[0, 0].tolist() == [2.0, 0.0, 8.0] and covered.tolist() == [[True], [False]]


def test_mismatches_are_named() -> None:
    tm = TypeModel(("open",), ("north",), ("north", "stay"), np.array([[[8.0, 2.0]]]))
    base = dict(kappa=[0, 1], t=None, eta=[[1, 0], [1, 1]], reward=[[-1.0], [1.0]],
                terminal=[False, True])
    with pytest.raises(ValidationError, match="action 'jump' of the target"):
        tm.align(RAM(**base, action_names=("jump",), type_names=("open", "goal"),
                     outcome_names=("north", "stay")))
    with pytest.raises(ValidationError, match="outcome 'stay' of the prior"):
        tm.align(RAM(**base, action_names=("north",), type_names=("open", "goal"),
                     outcome_names=("north", "east")))
    with pytest.raises(ValidationError, match="type 'NESW' .*never seen"):
        tm.align(RAM(**base, action_names=("north",), type_names=("NESW", "goal"),
                     outcome_names=("north", "stay")))
    two = RAM([0, 1, 2], None, [[2, 0], [2, 1], [2, 2]], [[-1.0], [-1.0], [1.0]],
              [False, False, True], ("north",), ("open", "ice", "goal"), ("north", "stay"))
    assert tm.align(two)[1].tolist() == [[True], [False], [False]]
    with pytest.raises(ValidationError, match="type 'ice' of the target was never seen"):
        tm.align(two, strict=True)


def _rewrite(src, dst, meta=None, drop=(), extra=None) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            name = info.filename[:-4]
            if name in drop:
                continue
            data = zin.read(info)
            if name == "__meta__" and meta is not None:
                m = json.loads(np.load(src)["__meta__"].tobytes())
                meta(m)
                import io
                buf = io.BytesIO()
                np.save(buf, np.frombuffer(json.dumps(m).encode(), dtype=np.uint8))
                data = buf.getvalue()
            zout.writestr(info.filename, data)
        for name, arr in (extra or {}).items():
            import io
            buf = io.BytesIO()
            np.save(buf, arr)
            zout.writestr(name + ".npy", buf.getvalue())


def test_bad_files_raise_named_errors(tmp_path) -> None:
    good = tmp_path / "good.npz"
    _model().save(good)
    raw = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="trunc.npz"):
        TypeModel.load(tmp_path / "trunc.npz")
    (tmp_path / "junk.npz").write_bytes(b"\x00" * 100)
    with pytest.raises(CheckpointError, match="not a ramrl type model"):
        TypeModel.load(tmp_path / "junk.npz")
    with pytest.raises(CheckpointError, match="no such file"):
        TypeModel.load(tmp_path / "none.npz")

    def future(m):
        m["version"] = 99
    _rewrite(good, tmp_path / "future.npz", meta=future)
    with pytest.raises(CheckpointError, match="version 99"):
        TypeModel.load(tmp_path / "future.npz")

    def bad_types(m):
        m["type_names"] = m["type_names"][:-1] + [m["type_names"][0]]
    _rewrite(good, tmp_path / "dup.npz", meta=bad_types)
    with pytest.raises(CheckpointError, match="type_names.*unique"):
        TypeModel.load(tmp_path / "dup.npz")

    def short(m):
        m["action_names"] = m["action_names"][:2]
    _rewrite(good, tmp_path / "short.npz", meta=short)
    with pytest.raises(CheckpointError, match="entry 'counts'.*expected"):
        TypeModel.load(tmp_path / "short.npz")
    _rewrite(good, tmp_path / "not.npz", drop=("t",))
    with pytest.raises(CheckpointError, match="entry 't': missing"):
        TypeModel.load(tmp_path / "not.npz")
    _rewrite(good, tmp_path / "extra.npz", extra={"x": np.zeros(2)})
    with pytest.raises(CheckpointError, match="entry 'x': unknown"):
        TypeModel.load(tmp_path / "extra.npz")
    tm = _model()
    bad = np.array(tm.t)
    bad[0, 0, 0] += 0.5
    _rewrite(good, tmp_path / "t.npz", drop=("t",), extra={"t": bad})
    with pytest.raises(CheckpointError, match="entry 't'.*inconsistent"):
        TypeModel.load(tmp_path / "t.npz")
    neg = np.array(tm.counts)
    neg[1, 1, 1] = -1.0
    _rewrite(good, tmp_path / "neg.npz", drop=("counts",), extra={"counts": neg})
    with pytest.raises(CheckpointError, match="entry 'counts'"):
        TypeModel.load(tmp_path / "neg.npz")


# -- the prior in RAM-Rmax --------------------------------------------------------------------
SMALL = small_maze()


def _run(agent: RAMRmax, env, episodes: int, seed: int = 0) -> None:
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        agent.begin_episode(obs)
        done = False
        while not done:
            a = agent.act(obs)
            nxt, r, term, trunc, info = env.step(a)
            agent.observe(obs, a, r, nxt, term, trunc, info)
            obs, done = nxt, term or trunc


def test_a_true_prior_gives_the_optimal_policy_from_step_1() -> None:
    from ramrl.envs.gridworld import GridWorldEnv
    from ramrl.planning import solve

    layout = load_layout(SMALL)
    ram = layout.ram
    # The prior from another world (the marble maze), as the true t x 1000 samples.
    prior = TypeModel.from_ram(MAZE, 1000.0)
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=5, prior=prior, seed=0)
    assert agent.known_pairs_ == agent.pairs_ and agent.all_known_step_ == 0
    opt = solve(ram, gamma=1.0)
    assert np.allclose(agent.V_, opt.V, atol=1e-9)
    _run(agent, GridWorldEnv(layout), 5)
    assert agent.relearned_.shape == (0, 3)


def test_knownness_from_the_prior_is_weight_times_z_at_least_M() -> None:
    prior = TypeModel.from_ram(MAZE, 4.0)
    assert RAMRmax.from_ram(MAZE, r_max=1.0, M=5, prior=prior).known_pairs_ == 0
    agent = RAMRmax.from_ram(MAZE, r_max=1.0, M=5, prior=prior, prior_weight=1.25)
    assert agent.known_pairs_ == agent.pairs_
    assert np.allclose(agent.pseudo_.sum(axis=2)[agent._live_pairs], 5.0)
    assert TypeModel.from_agent(agent, MAZE).z.sum() == 0.0      # pseudo-counts not exported


def test_checkpoint_with_a_prior_continues_exactly(tmp_path) -> None:
    from ramrl.envs.gridworld import GridWorldEnv

    layout = load_layout(SMALL)
    TypeModel.from_ram(MAZE, 50.0).save(tmp_path / "prior.npz")
    kw = dict(r_max=1.0, M=5, prior=str(tmp_path / "prior.npz"), seed=1)
    a = RAMRmax.from_ram(layout.ram, **kw)
    _run(a, GridWorldEnv(layout), 3)
    a.save(tmp_path / "ck.npz")
    b = RAMRmax(**RAMRmax.checkpoint_params(tmp_path / "ck.npz"))
    b.load(tmp_path / "ck.npz")
    _run(a, GridWorldEnv(layout), 3, seed=10)
    _run(b, GridWorldEnv(layout), 3, seed=10)
    for key in ("counts", "pseudo", "ref", "win", "llr", "Q"):
        assert np.array_equal(getattr(a, key + "_"), getattr(b, key + "_")), key


def test_a_prior_without_names_is_refused() -> None:
    with pytest.raises(ValidationError, match="no type_names"):
        RAMRmax(MAZE.kappa, MAZE.eta, MAZE.reward, MAZE.terminal, r_max=1.0,
                prior=TypeModel.from_ram(MAZE))
