"""A prior (type model file) in an experiment config (issue 14).

Relative paths are resolved against the config file's folder; the prior's content sha256
is part of the config (and of its hash), so a results folder refuses to resume with a
prior file of other content; a missing, corrupt or mismatched prior is a ConfigError
naming the file, the line and the key.
"""

from __future__ import annotations

import numpy as np
import pytest

from ramrl.agents import RAMRmax, TypeModel
from ramrl.envs.layout import load_layout
from ramrl.errors import ConfigError, ResultsError, ValidationError
from ramrl.experiments.config import config_hash, load_config, prior_from_params
from ramrl.experiments.preflight import check_runnable
from ramrl.experiments.runner import make_agent
from ramrl.experiments.storage import load_episodes
from ramrl.experiments.sweep import run_sweep

MAZE = load_layout("marble_maze").ram
LAYOUT = "+-+-+-+\\n|S . G|\\n+-+-+-+\\n"
CONFIG = f"""\
name = "prior"
root_seed = 1
experiments = 1
[env]
id = "ramrl/GridWorld-v0"
[env.kwargs]
layout = "{LAYOUT}"
[[agents]]
id = "ram-rmax"
kind = "ram-rmax"
episodes = 2
[agents.params]
r_max = 1.0
M = 5
prior = PRIOR
"""


def _config(folder, prior_toml: str = '"priors/maze.npz"'):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "sweep.toml"
    path.write_text(CONFIG.replace("PRIOR", prior_toml))
    return path


def _save(folder, samples: float = 10.0) -> TypeModel:
    (folder / "priors").mkdir(parents=True, exist_ok=True)
    model = TypeModel.from_ram(MAZE, samples)
    model.save(folder / "priors" / "maze.npz")
    return model


def test_a_relative_prior_is_resolved_against_the_config_folder(tmp_path,
                                                                monkeypatch) -> None:
    model = _save(tmp_path / "cfg")
    path = _config(tmp_path / "cfg")
    monkeypatch.chdir(tmp_path)              # not the config's folder
    cfg = load_config(path)
    prior = cfg.agents[0].params["prior"]
    assert prior == {"path": str(tmp_path / "cfg" / "priors" / "maze.npz"),
                     "sha256": model.fingerprint()}
    agent = make_agent("ram-rmax", MAZE, dict(cfg.agents[0].params), 0)
    assert isinstance(agent, RAMRmax) and agent.prior_model_.fingerprint() == prior["sha256"]
    assert agent.known_pairs_ == agent.pairs_            # 10 samples per pair >= M = 5
    # Pinned content: the same file passes, other content is refused.
    pinned = _config(tmp_path / "cfg", f'{{path = "priors/maze.npz", sha256 = '
                                       f'"{model.fingerprint()}"}}')
    assert load_config(pinned).agents[0].params["prior"] == prior
    _config(tmp_path / "cfg", '{path = "priors/maze.npz", sha256 = "abc"}')
    with pytest.raises(ConfigError, match=r"line 15: agents\[0\]\.params\.prior: .*sha256"):
        load_config(pinned)


@pytest.mark.parametrize("prior, what", [
    ('"nowhere.npz"', "no such file"),
    ('"sweep.toml"', "not a ramrl type model"),
    ("3", "expected the path of a type model file"),
    ('{file = "x.npz"}', "expected the path of a type model file")])
def test_bad_priors_name_file_line_and_key(tmp_path, prior, what) -> None:
    path = _config(tmp_path, prior)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    text = str(info.value)
    assert text.startswith(f"{path}, line 15: agents[0].params.prior: "), text
    assert what in text, text


def test_a_prior_whose_names_do_not_fit_the_env_is_a_config_error(tmp_path) -> None:
    (tmp_path / "priors").mkdir()
    TypeModel(("open",), ("jump",), ("north",), np.array([[[9.0]]])).save(
        tmp_path / "priors" / "maze.npz")
    cfg = load_config(_config(tmp_path))
    with pytest.raises(ConfigError, match=r"line 15: agents\[0\]\.params\.prior: .*action "
                                          r"'north' of the target is not in the prior"):
        check_runnable(cfg)


def test_resuming_with_another_prior_is_refused(tmp_path) -> None:
    model = _save(tmp_path)
    path = _config(tmp_path)
    out = tmp_path / "results"
    assert run_sweep(load_config(path), out, workers=1, progress=False).ok
    rows = load_episodes(out)
    assert len(rows) == 2
    first_hash = config_hash(load_config(path))
    # Same content, written again (other bytes: the archive stores times): resumes.
    model.save(tmp_path / "priors" / "maze.npz")
    report = run_sweep(load_config(path), out, workers=1, progress=False)
    assert report.ok and report.skipped == [("ram-rmax", 0)]
    assert config_hash(load_config(path)) == first_hash
    _save(tmp_path, samples=20.0)                          # other content
    assert config_hash(load_config(path)) != first_hash
    with pytest.raises(ResultsError, match=r"params\.prior\.sha256.*The prior \(type model "
                                           r"file\) differs"):
        run_sweep(load_config(path), out, workers=1, progress=False)


def test_the_unit_checks_the_file_again(tmp_path) -> None:
    _save(tmp_path)
    entry = load_config(_config(tmp_path)).agents[0].params["prior"]
    assert prior_from_params(entry).fingerprint() == entry["sha256"]
    _save(tmp_path, samples=3.0)
    with pytest.raises(ValidationError, match="prior: .*changed since"):
        prior_from_params(entry)
    assert prior_from_params("x.npz") == "x.npz" and prior_from_params(None) is None
