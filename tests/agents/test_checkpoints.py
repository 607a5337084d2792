"""Issue 12, class 4: checkpoints cannot lie.

Every failure to load is a CheckpointError naming the file and the entry, and leaves the
agent untouched; shapes are checked from the .npy headers before data is read; model
parameters must match (or be explicitly overridden); version-1 files still load. Most
tests run over every learner (``learner`` fixture, tests/agents/conftest.py).
"""

from __future__ import annotations

import io
import json
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from learners import factories, grid_env, rollout
from test_protocol import assert_same, everything

import ramrl.agents
from ramrl.agents import QLearning, RAMRmax, Rmax
from ramrl.agents.base import CHECKPOINT_VERSION
from ramrl.errors import CheckpointError, StateError

DATA = Path(__file__).parent / "data"
#: Learned arrays whose values may be negative (values and rewards); the others may not.
SIGNED = {"Q", "V", "reward", "term_value", "reward_sum", "entry_sum"}


# -- archive surgery ---------------------------------------------------------------------------

def read_members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {info.filename: z.read(info) for info in z.infolist()}


def write_members(path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return Path(path)


def npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(arr), allow_pickle=True)
    return buf.getvalue()


def load_npy(data: bytes) -> np.ndarray:
    return np.load(io.BytesIO(data), allow_pickle=False)


def get_meta(members) -> dict:
    return json.loads(load_npy(members["__meta__.npy"]).tobytes())


def put_meta(members, meta) -> dict[str, bytes]:
    return {**members, "__meta__.npy": npy(np.frombuffer(json.dumps(meta).encode(),
                                                         dtype=np.uint8))}


def saved(learner, tmp_path, steps: int = 60):
    """A trained agent, its checkpoint (saved mid-run) and the members of that file."""
    make, make_env = learner
    agent = make(3)
    rollout(make_env(), agent, steps, seed=5)
    path = tmp_path / "agent.npz"
    agent.save(path)
    return agent, path, read_members(path)


def refused(make, path, entry: str, **kwargs) -> CheckpointError:
    """Load ``path`` into a fresh agent: it must raise naming the file and ``entry``, and
    leave the agent as it was."""
    agent = make(0)
    before = everything(agent)
    with pytest.raises(CheckpointError) as info:
        agent.load(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    assert f"entry {entry!r}" in message, message
    assert_same(before, agent)
    return info.value


# -- round trips -------------------------------------------------------------------------------

def test_save_mid_episode_load_continue_equals_straight_through(learner, tmp_path):
    make, make_env = learner
    straight, env = make(3), make_env()
    trace, _ = rollout(env, straight, 120, seed=5)
    first, env = make(3), make_env()
    _, obs = rollout(env, first, 60, seed=5)
    assert first.state_dict()["episode_open"]          # saved mid-episode
    first.save(tmp_path / "mid.npz")
    fresh = make(99)                                    # another seed: the file's RNG wins
    fresh.load(tmp_path / "mid.npz")
    rest, _ = rollout(env, fresh, 60, obs=obs)          # no begin_episode: it is open
    assert trace[60:] == rest
    a, b = straight.state_dict(), fresh.state_dict()
    assert a.keys() == b.keys() and a["rng"] == b["rng"]
    for key in a:
        if isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        elif key != "plan_seconds":
            assert a[key] == b[key], key


def test_version_2_layout(tmp_path):
    make, _ = factories("ram-rmax")
    agent, path, members = saved(factories("ram-rmax"), tmp_path)
    names = {m[:-4] for m in members}
    assert names == {"__meta__", "params.kappa", "params.eta", "params.reward",
                     "params.terminal", *agent._array_state()}
    meta = get_meta(members)
    assert set(meta) == {"format", "version", "agent", "model_params", "run_params",
                         "scalars", "rng"}
    assert meta["version"] == CHECKPOINT_VERSION == 2
    assert set(meta["model_params"]) | {"kappa", "eta", "reward", "terminal"} == set(
        RAMRmax._model_params)
    assert set(meta["run_params"]) == set(RAMRmax._run_params) == {
        "seed", "planner", "tol", "max_iter", "replan", "prior", "prior_weight", "type_names",
        "action_names", "outcome_names"}
    assert meta["scalars"]["episode_open"] is True
    assert all(info.compress_type == zipfile.ZIP_STORED
               for info in zipfile.ZipFile(path).infolist())
    np.testing.assert_array_equal(load_npy(members["params.kappa.npy"]), agent.structure_.kappa)
    rebuilt = RAMRmax(**RAMRmax.checkpoint_params(path))
    rebuilt.load(path)
    np.testing.assert_array_equal(rebuilt.counts_, agent.counts_)


@pytest.mark.parametrize("name", ["ram_rmax", "rmax", "q_learning"])
def test_version_1_files_still_load_and_continue_identically(name):
    """Fixtures written by the version-1 code (tests/agents/data/make_v1_fixtures.py)."""
    path = DATA / f"{name}_v1.npz"
    expected = json.loads((DATA / "v1_expected.json").read_text())[name]
    cls = {"ram_rmax": RAMRmax, "rmax": Rmax, "q_learning": QLearning}[name]
    agent = cls(**cls.checkpoint_params(path))
    agent.load(path)
    assert agent.steps_ == expected["steps"]
    env = grid_env()
    env.reset(seed=5)
    for _s, a, _r, _s2 in expected["first"]:            # the env where the file was saved
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    obs = expected["obs"]
    with pytest.raises(StateError):                     # version 1 knew no open episode
        agent.act(obs)
    agent.begin_episode(obs)
    rest, _ = rollout(env, agent, len(expected["continuation"]), obs=obs)
    assert [list(step) for step in rest] == expected["continuation"]


def test_version_1_file_with_other_model_params_is_refused():
    make, _ = factories("ram-rmax")
    refused(lambda seed: make(seed, M=7), DATA / "ram_rmax_v1.npz", "params.M")


# -- model and run parameters -------------------------------------------------------------------

@pytest.mark.parametrize("kind, change, entry, ours, theirs", [
    ("ram-rmax", {"M": 7}, "params.M", "7", "3"),
    ("ram-rmax", {"r_max": 50.0}, "params.r_max", "50.0", "1.0"),
    ("ram-rmax", {"freeze_at_M": True}, "params.freeze_at_M", "True", "False"),
    ("rmax", {"M": 2}, "params.M", "2", "3"),
    ("q-learning", {"alpha": 0.5}, "params.alpha", "0.5", "0.1"),
    ("q-learning", {"gamma": 0.9}, "params.gamma", "0.9", "1.0"),
    ("kappa-only", {"M": 4}, "params.M", "4", "1"),
    ("explorer", {"outcome_source": "eta"}, "params.outcome_source", "'eta'", "'auto'"),
])
def test_model_parameter_mismatch_is_refused_with_both_values(kind, change, entry, ours,
                                                              theirs, tmp_path):
    make, make_env = factories(kind)
    _, path, _ = saved((make, make_env), tmp_path)
    error = refused(lambda seed: make(seed, **change), path, entry)
    assert f"this agent has {ours}, the checkpoint {theirs}" in str(error)
    other = make(0, **change)
    other.load(path, allow_model_mismatch=True)         # on explicit request
    assert other.get_params()[entry.split(".")[1]] == change[entry.split(".")[1]]


def test_model_array_mismatch_names_the_array(tmp_path):
    env = grid_env()
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=3, seed=0)
    agent.save(tmp_path / "a.npz")
    kappa = ram.kappa.copy()
    live = np.flatnonzero(~ram.terminal_states)
    kappa[live[0]] = kappa[live[1]] if kappa[live[0]] != kappa[live[1]] else kappa[live[2]]
    other = RAMRmax(kappa, ram.eta, ram.reward, ram.terminal, r_max=1.0, M=3)
    with pytest.raises(CheckpointError, match=r"entry 'params\.kappa': this agent has an "
                                              r"array of shape"):
        other.load(tmp_path / "a.npz")


def test_run_parameters_may_differ(tmp_path):
    make, make_env = factories("ram-rmax")
    agent, path, _ = saved((make, make_env), tmp_path)
    other = make(12345, tol=1e-6, max_iter=500, planner="value-iteration")
    other.load(path)
    np.testing.assert_array_equal(other.counts_, agent.counts_)
    assert other.get_params()["tol"] == 1e-6


def test_a_new_hyperparameter_is_one_name_in_a_tuple(tmp_path):
    """How a later change adds e.g. ``replan``: a name in ``_run_params`` (or
    ``_model_params``) and a constructor argument whose default keeps the old behaviour.
    Checkpoints written before it load with the default."""
    old = ramrl.agents.QLearning(4, 2, seed=0)
    old.begin_episode(0)
    old.observe(0, 1, -1.0, 2, False, False)
    old.save(tmp_path / "old.npz")

    class QLearning(ramrl.agents.QLearning):          # same name: the same agent class
        _run_params = (*ramrl.agents.QLearning._run_params, "replan")
        _model_params = (*ramrl.agents.QLearning._model_params, "prior")

        def __init__(self, *args, replan="every", prior=0.0, **kwargs):
            super().__init__(*args, **kwargs)
            self.replan, self.prior = replan, prior

    new = QLearning(4, 2, replan="doubling")
    new.load(tmp_path / "old.npz")                      # replan and prior: the defaults
    np.testing.assert_array_equal(new.Q_, old.Q_)
    assert QLearning.checkpoint_params(tmp_path / "old.npz")["prior"] == 0.0
    new.save(tmp_path / "new.npz")
    meta = get_meta(read_members(tmp_path / "new.npz"))
    assert meta["run_params"]["replan"] == "doubling" and meta["model_params"]["prior"] == 0.0
    with pytest.raises(CheckpointError, match=r"entry 'params\.prior': this agent has 1\.0, "
                                              r"the checkpoint 0\.0"):
        QLearning(4, 2, prior=1.0).load(tmp_path / "new.npz")
    with pytest.raises(CheckpointError, match=r"entry 'params\.(replan|prior)': unknown"):
        ramrl.agents.QLearning(4, 2).load(tmp_path / "new.npz")   # older code, newer file


# -- every entry, every corruption ---------------------------------------------------------------

def _corruptions(arr: np.ndarray, name: str):
    """(label, bad array) pairs for one member; each must be refused naming the member."""
    yield "string dtype", np.full(arr.shape, "x")
    yield "wrong shape", np.zeros(arr.shape + (2,), dtype=arr.dtype)
    if arr.ndim:
        yield "one longer", np.concatenate([arr, arr[-1:]])
    yield "scalar", np.array(arr.ravel()[0] if arr.size else 0, dtype=arr.dtype)
    if arr.dtype.kind == "f":
        bad = arr.copy()
        bad.flat[0] = np.nan
        yield "NaN", bad
    else:
        yield "float dtype", arr.astype(np.float64) + 0.5
    if name.split(".")[-1] not in SIGNED and not name.startswith("params."):
        bad = arr.astype(np.float64) if arr.dtype.kind == "b" else arr.copy()
        bad.flat[0] = -7
        yield "negative", bad
    yield "object dtype", np.array([None] * max(arr.size, 1), dtype=object)


def test_every_member_and_every_corruption_is_refused_naming_it(learner, tmp_path):
    make, _ = learner
    _, path, members = saved(learner, tmp_path)
    tried = 0
    for member, data in members.items():
        name = member[:-4]
        if name == "__meta__":
            continue
        for label, bad in _corruptions(load_npy(data), name):
            out = write_members(tmp_path / f"bad_{tried}.npz", {**members, member: npy(bad)})
            try:
                refused(make, out, name)
            except AssertionError as exc:
                raise AssertionError(f"{name}, {label}: {exc}") from None
            tried += 1
        out = write_members(tmp_path / f"gone_{tried}.npz",
                            {k: v for k, v in members.items() if k != member})
        refused(make, out, name)
    assert tried >= 6


def _scalar_corruptions(key: str, value):
    common = ["lots", None, [1], {"a": 1}]
    if isinstance(value, bool):
        return [*common, 1, 0]
    if isinstance(value, int):
        return [*common, 1.5, True, -5]
    return [*common, True, -1.0]


def test_every_scalar_and_the_rng_state_are_checked(learner, tmp_path):
    make, _ = learner
    _, path, members = saved(learner, tmp_path)
    meta = get_meta(members)
    for key, value in meta["scalars"].items():
        for bad in _scalar_corruptions(key, value):
            out = write_members(tmp_path / "bad.npz", put_meta(
                members, {**meta, "scalars": {**meta["scalars"], key: bad}}))
            refused(make, out, key)
    rng = meta["rng"]
    bad_rngs = ["x", {}, {**rng, "bit_generator": "MT19937"},
                {**rng, "state": {"state": "x", "inc": 1}},
                {**rng, "state": {"state": -1, "inc": rng["state"]["inc"]}},
                {**rng, "state": {"state": 2 ** 200, "inc": rng["state"]["inc"]}},
                {k: v for k, v in rng.items() if k != "has_uint32"}, {**rng, "uinteger": "x"}]
    for bad in bad_rngs:
        out = write_members(tmp_path / "bad.npz", put_meta(members, {**meta, "rng": bad}))
        refused(make, out, "rng")


def test_values_that_break_the_learners_invariants(tmp_path):
    """Well-typed values that cannot come from a run: refused naming the entry."""
    make, make_env = factories("ram-rmax")
    _, path, members = saved((make, make_env), tmp_path, steps=200)
    meta = get_meta(members)
    counts = load_npy(members["counts.npy"])
    z = load_npy(members["z.npy"])
    c, a = np.argwhere(z > 0)[0]

    def swap(member, arr):
        return write_members(tmp_path / "bad.npz", {**members, f"{member}.npy": npy(arr)})

    more = counts.copy()
    more[c, a, 0] += 1
    refused(make, swap("counts", more), "z")                      # z no longer their sum
    frac = counts.copy()
    frac[c, a] *= 0.5
    refused(make, swap("counts", frac), "z")
    known = load_npy(members["known.npy"]).copy()
    known[c, a] = ~known[c, a]
    refused(make, swap("known", known), "known")                  # known is z >= M
    t_hat = load_npy(members["t_hat.npy"]).copy()
    t_hat[c, a] = 1.5
    refused(make, swap("t_hat", t_hat), "t_hat")
    policy = load_npy(members["policy.npy"]).copy()
    policy[0] = 4
    refused(make, swap("policy", policy), "policy")               # action out of range
    Q = load_npy(members["Q.npy"]).copy()
    Q[0, 0] = np.inf
    refused(make, swap("Q", Q), "Q")
    for key, value in (("steps", 3), ("plan_calls", 10 ** 6), ("all_known_step", 10 ** 6)):
        out = write_members(tmp_path / "bad.npz", put_meta(
            members, {**meta, "scalars": {**meta["scalars"], key: value}}))
        refused(make, out, key)


def test_rmax_slot_table_is_checked(tmp_path):
    make, make_env = factories("rmax")
    _, path, members = saved((make, make_env), tmp_path, steps=100)
    eta = load_npy(members["eta.npy"])
    s = int(np.flatnonzero((eta >= 0).sum(axis=1) >= 2)[0])
    twice = eta.copy()
    twice[s, 1] = twice[s, 0]
    gap = eta.copy()
    gap[s, 0] = -1
    far = eta.copy()
    far[s, 0] = eta.shape[0]
    for bad in (twice, gap, far):
        refused(make, write_members(tmp_path / "bad.npz", {**members, "eta.npy": npy(bad)}),
                "eta")
    wide = {**members, "eta.npy": npy(np.concatenate([eta, np.full((eta.shape[0], 1), -1)], 1))}
    refused(make, write_members(tmp_path / "bad.npz", wide), "counts")   # widths disagree


def test_meta_keys_unknown_missing_and_wrong(learner, tmp_path):
    make, _ = learner
    _, path, members = saved(learner, tmp_path)
    meta = get_meta(members)

    def with_meta(new):
        return write_members(tmp_path / "bad.npz", put_meta(members, new))

    refused(make, with_meta({**meta, "bogus": 1}), "__meta__.bogus")
    for key in ("model_params", "run_params", "scalars", "rng"):
        refused(make, with_meta({k: v for k, v in meta.items() if k != key}), f"__meta__.{key}")
    refused(make, with_meta({**meta, "scalars": {**meta["scalars"], "bogus": 1}}), "bogus")
    refused(make, with_meta({**meta, "scalars": {k: v for k, v in meta["scalars"].items()
                                                 if k != "steps"}}), "steps")
    refused(make, with_meta({**meta, "run_params": {**meta["run_params"], "bogus": 1}}),
            "params.bogus")
    refused(make, with_meta({**meta, "model_params": {**meta["model_params"], "bogus": 1}}),
            "params.bogus")
    for version in (99, 0, "2", None, True):
        refused(make, with_meta({**meta, "version": version}), "__meta__.version")
    refused(make, with_meta({**meta, "agent": "Other"}), "__meta__.agent")
    raw = {**members, "__meta__.npy": npy(np.frombuffer(b'{"format": NaN', dtype=np.uint8))}
    refused(make, write_members(tmp_path / "bad.npz", raw), "__meta__")
    raw = {**members, "__meta__.npy": npy(np.frombuffer(b"\xff\xfe", dtype=np.uint8))}
    refused(make, write_members(tmp_path / "bad.npz", raw), "__meta__")
    raw = {**members, "__meta__.npy": npy(np.zeros(3))}
    refused(make, write_members(tmp_path / "bad.npz", raw), "__meta__")


# -- files that are not checkpoints -------------------------------------------------------------

def _file_refused(make, path) -> str:
    agent = make(0)
    before = everything(agent)
    with pytest.raises(CheckpointError) as info:
        agent.load(path)
    assert str(path) in str(info.value)
    assert_same(before, agent)
    return str(info.value)


def test_files_that_are_not_checkpoints(learner, tmp_path):
    make, _ = learner
    _, path, members = saved(learner, tmp_path)
    data = path.read_bytes()
    for label, blob in (("empty", b""), ("random", np.random.default_rng(0).bytes(len(data))),
                        ("text", b"not a checkpoint")):
        (tmp_path / f"{label}.npz").write_bytes(blob)
        _file_refused(make, tmp_path / f"{label}.npz")
    np.save(tmp_path / "plain.npy", np.arange(5))
    (tmp_path / "plain.npy").rename(tmp_path / "plain.npz")         # a .npy renamed .npz
    _file_refused(make, tmp_path / "plain.npz")
    np.savez(tmp_path / "other.npz", x=np.arange(3))                 # an npz, not ours
    assert "'__meta__'" in _file_refused(make, tmp_path / "other.npz")
    _file_refused(make, tmp_path / "missing.npz")
    _file_refused(make, tmp_path)                                    # a directory
    with pytest.raises(CheckpointError, match="missing.npz"):
        type(make(0)).checkpoint_params(tmp_path / "missing.npz")


def test_archive_tricks_are_refused_naming_the_member(tmp_path):
    make, make_env = factories("q-learning")
    _, path, members = saved((make, make_env), tmp_path)
    with zipfile.ZipFile(tmp_path / "c.npz", "w") as z:             # Q alone deflated
        for name, blob in members.items():
            z.writestr(name, blob, compress_type=zipfile.ZIP_DEFLATED if name == "Q.npy"
                       else zipfile.ZIP_STORED)
    assert "compressed" in str(refused(make, tmp_path / "c.npz", "Q"))
    with zipfile.ZipFile(tmp_path / "dup.npz", "w") as z:
        for name, blob in members.items():
            z.writestr(name, blob)
        with pytest.warns(UserWarning):
            z.writestr("Q.npy", members["Q.npy"])
    refused(make, tmp_path / "dup.npz", "Q")
    refused(make, write_members(tmp_path / "x.npz", {**members, "notes.txt": b"hi"}),
            "notes.txt")
    flipped = bytearray(members["Q.npy"])
    flipped[-1] ^= 0xFF
    data = path.read_bytes()
    i = data.index(bytes(members["Q.npy"]))
    bad = data[:i] + bytes(flipped) + data[i + len(flipped):]        # CRC no longer matches
    (tmp_path / "crc.npz").write_bytes(bad)
    assert "Q" in _file_refused(make, tmp_path / "crc.npz")
    header = members["Q.npy"]
    refused(make, write_members(tmp_path / "h.npz", {**members, "Q.npy": header[:40]}), "Q")


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 0.999))
def test_any_truncation_is_refused(cut, tmp_path):
    make, make_env = factories("ram-rmax")
    path = tmp_path / "whole.npz"
    if not path.exists():
        saved((make, make_env), tmp_path)
        (tmp_path / "agent.npz").rename(path)
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: int(cut * len(data))])
    _file_refused(make, tmp_path / "cut.npz")


def _lying_member(shape) -> bytes:
    """A .npy member whose header claims ``shape`` (float64) but holds 800 bytes."""
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                               "shape": shape})
    return buf.getvalue() + np.zeros(100).tobytes()


def test_a_huge_header_is_refused_without_allocating(tmp_path):
    make, make_env = factories("ram-rmax")
    _, path, members = saved((make, make_env), tmp_path)
    out = write_members(tmp_path / "huge.npz", {**members,
                                                "Q.npy": _lying_member((150_000_000,))})
    assert out.stat().st_size < 100_000
    tracemalloc.start()
    try:
        error = refused(make, out, "Q")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "150000000" in str(error) and peak < 5_000_000, peak      # 1.2 GB claimed
    # A member that really holds its (wrong) shape is not read either.
    big = np.zeros((400, 1000))
    out = write_members(tmp_path / "big.npz", {**members, "Q.npy": npy(big)})
    tracemalloc.start()
    try:
        refused(make, out, "Q")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < big.nbytes / 4, peak


# -- load_state_dict shares the checks ----------------------------------------------------------

def test_load_state_dict_checks_values_and_changes_nothing_on_failure(learner):
    make, make_env = learner
    agent = make(1)
    rollout(make_env(), agent, 40, seed=0)
    state = agent.state_dict()
    target = make(2)
    before = everything(target)
    for key, value in state.items():
        if isinstance(value, np.ndarray) and key not in SIGNED:
            bad = value.astype(np.float64) if value.dtype.kind == "b" else value.copy()
            bad.flat[0] = -3
            with pytest.raises(CheckpointError, match=f"entry '{key}'"):
                target.load_state_dict({**state, key: bad})
            assert_same(before, target)
    with pytest.raises(CheckpointError, match="entry 'steps'"):
        target.load_state_dict({**state, "steps": "lots"})
    with pytest.raises(CheckpointError, match="entry 'rng'"):
        target.load_state_dict({**state, "rng": {"bit_generator": "PCG64"}})
    assert_same(before, target)
    target.load_state_dict(state)
    assert target.state_dict()["rng"] == state["rng"]
