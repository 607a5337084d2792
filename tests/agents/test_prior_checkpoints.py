"""A RAM-Rmax checkpoint embeds its prior (issue 14): self-contained, and honest about it.

The prior's names and content sha256 are in ``run_params.prior``, its counts in the member
``run.prior.counts``; ``checkpoint_params`` rebuilds the agent without the prior's file,
whether the prior was given as a path or as an object, and ``load`` refuses a checkpoint
whose prior differs from the agent's (a prior file that changed since).
"""

from __future__ import annotations

import numpy as np
import pytest
from learners import small_maze
from test_checkpoints import get_meta, npy, put_meta, read_members, write_members
from test_protocol import assert_same, everything

from ramrl.agents import RAMRmax, TypeModel
from ramrl.envs.gridworld import GridWorldEnv
from ramrl.envs.layout import load_layout, parse_layout
from ramrl.errors import CheckpointError

MAZE = load_layout("marble_maze").ram
SMALL = parse_layout(small_maze())


def _trace(agent: RAMRmax, episodes: int, seed: int) -> list[tuple[int, int]]:
    """(state, action) of every step of ``episodes`` runs on the small maze."""
    env, out = GridWorldEnv(SMALL), []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        agent.begin_episode(obs)
        done = False
        while not done:
            a = agent.act(obs)
            nxt, r, term, trunc, info = env.step(a)
            agent.observe(obs, a, r, nxt, term, trunc, info)
            out.append((int(obs), a))
            obs, done = nxt, term or trunc
    return out


def _same_state(a: RAMRmax, b: RAMRmax) -> None:
    """Equal learned state (state_dict: arrays, scalars, RNG), timings aside."""
    sa, sb = a.state_dict(), b.state_dict()
    assert set(sa) == set(sb)
    for key, value in sa.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, sb[key], err_msg=key)
        elif key != "plan_seconds":
            assert value == sb[key], key


def _prior(samples: float = 6.0) -> TypeModel:
    # 6 samples per pair at M = 5: known from step 1, and the change test on.
    return TypeModel.from_ram(MAZE, samples, source="test prior")


def _saved(tmp_path, prior) -> tuple[RAMRmax, object]:
    agent = RAMRmax.from_ram(SMALL.ram, r_max=1.0, M=5, prior=prior, seed=3)
    _trace(agent, 2, seed=0)
    path = tmp_path / "ck.npz"
    agent.save(path)
    return agent, path


@pytest.mark.parametrize("as_path", [False, True], ids=["object", "path"])
def test_round_trip_rebuilds_the_agent_without_the_file(tmp_path, as_path) -> None:
    model = _prior()
    if as_path:
        model.save(tmp_path / "prior.npz")
    agent, path = _saved(tmp_path, str(tmp_path / "prior.npz") if as_path else model)
    meta = get_meta(read_members(path))
    record = meta["run_params"]["prior"]
    assert record["sha256"] == model.fingerprint() and record["source"] == "test prior"
    assert record["path"] == (str(tmp_path / "prior.npz") if as_path else None)
    if as_path:                      # the file is not needed any more
        (tmp_path / "prior.npz").unlink()
    params = RAMRmax.checkpoint_params(path)
    assert isinstance(params["prior"], TypeModel)
    assert params["prior"].fingerprint() == model.fingerprint()
    rebuilt = RAMRmax(**params)
    rebuilt.load(path)
    _same_state(agent, rebuilt)
    assert _trace(agent, 3, seed=10) == _trace(rebuilt, 3, seed=10)
    _same_state(agent, rebuilt)
    # Saved again, the rebuilt agent embeds the same prior.
    rebuilt.save(tmp_path / "again.npz")
    again = get_meta(read_members(tmp_path / "again.npz"))["run_params"]["prior"]
    assert again["sha256"] == model.fingerprint()


def test_a_prior_file_that_changed_is_refused(tmp_path) -> None:
    _prior().save(tmp_path / "prior.npz")
    _agent, path = _saved(tmp_path, str(tmp_path / "prior.npz"))
    _prior(7.0).save(tmp_path / "prior.npz")                 # the file changed since
    other = RAMRmax.from_ram(SMALL.ram, r_max=1.0, M=5, prior=str(tmp_path / "prior.npz"))
    before = everything(other)
    with pytest.raises(CheckpointError, match=r"entry 'run\.prior\.counts': this agent has a "
                                              r"prior read from .*prior\.npz.* sha256"):
        other.load(path)
    assert_same(before, other)
    # checkpoint_params never reads the file: it rebuilds the agent that was saved.
    rebuilt = RAMRmax(**RAMRmax.checkpoint_params(path))
    rebuilt.load(path)
    assert rebuilt.prior_model_.fingerprint() == _prior().fingerprint()
    # An agent without a prior (the change test on, so its members match) is refused too.
    with pytest.raises(CheckpointError, match="this agent has no prior"):
        RAMRmax.from_ram(SMALL.ram, r_max=1.0, M=5, detect_changes=True).load(path)
    # allow_model_mismatch installs the state anyway.
    other.load(path, allow_model_mismatch=True)
    assert np.array_equal(other.counts_, rebuilt.counts_)


def test_a_corrupt_or_mismatched_embedded_prior_is_named(tmp_path) -> None:
    _agent, path = _saved(tmp_path, _prior())
    members = read_members(path)
    meta = get_meta(members)
    counts = np.array(_prior().counts)

    def refused(new_members: dict, entry: str, what: str) -> None:
        bad = write_members(tmp_path / "bad.npz", new_members)
        for call in (lambda: RAMRmax.checkpoint_params(bad),
                     lambda: RAMRmax.from_ram(SMALL.ram, r_max=1.0, M=5,
                                              prior=_prior()).load(bad)):
            with pytest.raises(CheckpointError) as info:
                call()
            message = str(info.value)
            assert str(bad) in message and f"entry {entry!r}" in message, message
            assert what in message, message

    changed = counts.copy()
    changed[0, 0, 0] += 1.0
    refused({**members, "run.prior.counts.npy": npy(changed)}, "run.prior.counts",
            "corrupt")
    refused({k: b for k, b in members.items() if k != "run.prior.counts.npy"},
            "run.prior.counts", "missing")
    refused({**members, "run.prior.counts.npy": npy(counts[:, :2])}, "run.prior.counts",
            "expected float (k, m, l)")
    negative = counts.copy()
    negative[1, 1, 1] = -2.0
    refused({**members, "run.prior.counts.npy": npy(negative)}, "run.prior.counts",
            "not a finite number >= 0")
    record = meta["run_params"]["prior"]
    for key, value, entry, what in (
            ("version", 99, "__meta__.run_params.prior.version", "format version 99"),
            ("type_names", record["type_names"][:-1], "run.prior.counts", "expected float"),
            ("action_names", ["north"] * 4, "__meta__.run_params.prior.action_names",
             "unique"),
            ("sha256", "0" * 64, "run.prior.counts", "corrupt")):
        bad_meta = {**meta, "run_params": {**meta["run_params"],
                                           "prior": {**record, key: value}}}
        refused(put_meta(members, bad_meta), entry, what)
    extra = {**record, "weight": 2.0}
    refused(put_meta(members, {**meta, "run_params": {**meta["run_params"], "prior": extra}}),
            "__meta__.run_params.prior.weight", "unknown key")
    none = {**meta, "run_params": {**meta["run_params"], "prior": None}}
    refused(put_meta(members, none), "run.prior.counts", "embeds no type model")
    refused({**members, "run.other.npy": npy(np.zeros(2))}, "run.other", "unknown entry")


def test_an_agent_without_a_prior_writes_no_run_members(tmp_path) -> None:
    agent = RAMRmax.from_ram(SMALL.ram, r_max=1.0, M=5, seed=0)
    agent.save(tmp_path / "plain.npz")
    members = read_members(tmp_path / "plain.npz")
    assert not [m for m in members if m.startswith("run.")]
    assert get_meta(members)["run_params"]["prior"] is None
    assert RAMRmax.checkpoint_params(tmp_path / "plain.npz")["prior"] is None


def test_checkpoints_from_before_embedding_still_load(tmp_path) -> None:
    """Written by the first transfer code: run_params.prior a path (or None), no member."""
    _prior().save(tmp_path / "prior.npz")
    agent, path = _saved(tmp_path, str(tmp_path / "prior.npz"))
    members = read_members(path)
    meta = get_meta(members)
    old = {k: b for k, b in members.items() if not k.startswith("run.")}
    meta["run_params"]["prior"] = str(tmp_path / "prior.npz")
    write_members(tmp_path / "old.npz", put_meta(old, meta))
    params = RAMRmax.checkpoint_params(tmp_path / "old.npz")
    assert params["prior"] == str(tmp_path / "prior.npz")
    rebuilt = RAMRmax(**params)
    rebuilt.load(tmp_path / "old.npz")
    _same_state(agent, rebuilt)
