"""Issue 12, classes 2 and 6: a results folder only for a config that can run, only where it
belongs; and a config's power to import code, refused on request and never used on reading.

The class tests are parametrized: every config that cannot run is refused with its file, line
and key before any file is written; every name that is not one plain folder name is refused;
``--fresh`` moves only a ramrl results folder; reading a folder whose manifest names a hostile
module imports nothing.
"""

from __future__ import annotations

import json
import os
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

from ramrl.cli import main
from ramrl.errors import ConfigError, ResultsError, ValidationError
from ramrl.experiments.config import loads_config
from ramrl.experiments.preflight import check_runnable
from ramrl.experiments.storage import ResultsDir, load_results, results_path
from ramrl.experiments.sweep import run_sweep

GOOD = """\
name = "tiny"
root_seed = 1
experiments = 1

[env]
id = "ramrl/MarbleMaze-v0"
max_episode_steps = 30

[[agents]]
id = "q"
kind = "q-learning"
episodes = 2
[agents.params]
alpha = 0.1
"""

RMAX = """\
name = "tiny"
root_seed = 1
experiments = 1

[env]
id = "ramrl/MarbleMaze-v0"
max_episode_steps = 30

[[agents]]
id = "r"
kind = "rmax"
episodes = 1
[agents.params]
r_max = 1.0
M = 5
"""

# (what is wrong, edit of RMAX, key named, line named)
BROKEN = [
    ("unknown kind", ('kind = "rmax"', 'kind = "dqn"'), "agents[0].kind", 11),
    ("unknown env id", ('id = "ramrl/MarbleMaze-v0"', 'id = "ramrl/Nope-v0"'), "env.id", 6),
    ("module that does not import", ('id = "ramrl/MarbleMaze-v0"', 'id = "no_such_mod:X-v0"'),
     "env.id", 6),
    ("env without a RAM", ('id = "ramrl/MarbleMaze-v0"', 'id = "CartPole-v1"'), "env.id", 6),
    ("unknown agent parameter", ("M = 5", "M = 5\nbogus = 3"), "agents[0].params.bogus", 16),
    ("missing r_max", ("r_max = 1.0\n", ""), "agents[0].params", 13),
    ("r_max of the wrong type", ("r_max = 1.0", 'r_max = "high"'), "agents[0].params.r_max",
     14),
    ("M out of range", ("M = 5", "M = -1"), "agents[0].params.M", 15),
    ("unknown env keyword", ("max_episode_steps = 30",
                             "max_episode_steps = 30\n[env.kwargs]\nbogus = 1"),
     "env.kwargs.bogus", 9),
    ("unit_fn that does not import", ("experiments = 1", 'experiments = 1\nunit_fn = '
                                                         '"no_such_mod.run"'), "unit_fn", 4),
]


def _write(tmp_path: Path, text: str, name: str = "cfg.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(("what", "edit", "key", "line"), BROKEN, ids=[b[0] for b in BROKEN])
def test_a_config_that_cannot_run_is_refused_with_its_line_before_any_file(
        tmp_path, what, edit, key, line) -> None:
    text = RMAX.replace(*edit)
    assert text != RMAX
    config = loads_config(text, source="cfg.toml")
    out = tmp_path / "out"
    with pytest.raises(ConfigError) as info:
        run_sweep(config, out, workers=1, progress=False)
    err = info.value
    assert (err.source, err.key, err.line) == ("cfg.toml", key, line), str(err)
    assert str(err).startswith(f"cfg.toml, line {line}: {key}: ")
    assert not out.exists()


def test_the_corrected_config_then_runs_in_the_same_folder(tmp_path) -> None:
    out = tmp_path / "out"
    bad = _write(tmp_path, GOOD.replace('kind = "q-learning"', 'kind = "dqn"'), "bad.toml")
    refused = CliRunner().invoke(main, ["run", str(bad), "--out", str(out), "--no-progress"])
    assert refused.exit_code == 1 and "bad.toml, line 11: agents[0].kind" in refused.output
    assert "Traceback" not in refused.output and not out.exists()
    good = _write(tmp_path, GOOD, "good.toml")
    ran = CliRunner().invoke(main, ["run", str(good), "--out", str(out), "--no-progress",
                                    "--json"])
    assert ran.exit_code == 0, ran.output
    assert json.loads(ran.output)["done"] == 1


@pytest.mark.parametrize("name", ["../../escape", "..", ".", "/abs/path", "a/b", "a\\b",
                                  "nul\x00here", "tab\there", "", "   ", "x" * 201])
def test_a_name_becomes_a_path_only_if_it_is_one_folder_name(tmp_path, name) -> None:
    with pytest.raises(ConfigError) as info:
        results_path(tmp_path / "results", name)
    assert info.value.key == "name" and repr(name)[:30] in str(info.value)


def test_an_escaping_or_nul_name_in_a_config_file_is_a_clean_error(tmp_path,
                                                                   monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for name in ('"../../escape"', '"/tmp/abs"', '"a\\u0000b"'):
        path = _write(tmp_path, GOOD.replace('"tiny"', name))
        result = CliRunner().invoke(main, ["run", str(path), "--no-progress"])
        assert result.exit_code == 1, result.output
        assert "line 1: name:" in result.output and "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml"]
    assert results_path("results", "maze-0.2") == Path("results") / "maze-0.2"


def test_fresh_moves_only_a_ramrl_results_folder(tmp_path, monkeypatch) -> None:
    config = loads_config(GOOD)
    work = tmp_path / "work"
    (work / "sub").mkdir(parents=True)
    (work / "notes.txt").write_text("mine")
    (work / "sub" / "config.toml").write_text(GOOD)
    monkeypatch.chdir(work / "sub")
    # The working directory, one of its parents, "." and a folder of someone else's files.
    for target in (work / "sub", work, Path("."), Path("..")):
        with pytest.raises(ResultsError, match="working directory"):
            ResultsDir(target).prepare(config, fresh=True)
    other = tmp_path / "other"
    other.mkdir()
    (other / "data.csv").write_text("1,2\n")
    with pytest.raises(ResultsError, match="not a ramrl results folder"):
        ResultsDir(other).prepare(config, fresh=True)
    assert (other / "data.csv").exists() and (work / "notes.txt").exists()
    assert (work / "sub" / "config.toml").exists()
    # A real results folder is moved aside (never deleted).
    real = tmp_path / "real"
    ResultsDir(real).prepare(config)
    ResultsDir(real).prepare(config, fresh=True)
    assert [p.name.startswith("real.old-") for p in tmp_path.iterdir()].count(True) == 1


def test_fresh_via_the_cli_on_the_working_directory_is_a_clean_refusal(tmp_path,
                                                                       monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path, GOOD)
    for out in (str(tmp_path), "."):
        result = CliRunner().invoke(main, ["run", str(path), "--out", out, "--fresh",
                                           "--no-progress"])
        assert result.exit_code == 1 and "working directory" in result.output, result.output
        assert "Traceback" not in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml"]


def test_fresh_is_refused_while_another_runner_holds_the_folder(tmp_path) -> None:
    config = loads_config(GOOD)
    out = tmp_path / "out"
    results = ResultsDir(out).prepare(config)
    claim = results.unit_file("q", 0, ".claim")
    claim.parent.mkdir(parents=True, exist_ok=True)
    # A live claim: the parent of this process (alive for the whole test) on this host.
    claim.write_text(json.dumps({"pid": os.getppid(), "host": results._host, "token": "x"}))
    with pytest.raises(ResultsError, match="another runner"):
        ResultsDir(out).prepare(config, fresh=True)
    assert out.is_dir() and claim.exists()


@pytest.mark.parametrize("workers", [0, -5, 1025, True, "2", 1.5])
def test_robot_studies_refuse_bad_workers_before_any_file(tmp_path, workers) -> None:
    from ramrl.studies.figure5 import reproduce_figure5
    from ramrl.studies.robot_resolution import reproduce_robot_resolution

    with pytest.raises(ValidationError, match="workers"):
        reproduce_figure5(tmp_path / "f5", experiments=1, runs=1, Ms=(4,),
                          resolution=(15, 15, 8), workers=workers, plots=False)
    with pytest.raises(ValidationError, match="workers"):
        reproduce_robot_resolution(tmp_path / "rr", resolutions=[(15, 15, 8)], experiments=1,
                                   runs=1, workers=workers, plots=False)
    assert list(tmp_path.iterdir()) == []


def test_robot_studies_refuse_a_bad_resolution_before_any_file(tmp_path) -> None:
    result = CliRunner().invoke(main, ["reproduce", "figure5", "--out", str(tmp_path / "f5"),
                                       "--resolution", "1x1x1", "--experiments", "1"])
    assert result.exit_code == 1 and "too coarse" in result.output, result.output
    assert not (tmp_path / "f5").exists()


def test_robot_pool_never_starts_more_workers_than_units(tmp_path, monkeypatch) -> None:
    from ramrl.experiments import backends

    sizes: list[int] = []
    real = backends._process_pool

    def spy(workers, ctx, q=None):
        sizes.append(workers)
        return real(workers, ctx, q)

    monkeypatch.setattr(backends, "_process_pool", spy)
    items = list(range(2))
    assert sorted(r for _, r in backends.run_in_pool(abs, items, 12)) == [0, 1]
    assert sizes == [2]
    assert [r for _, r in backends.run_in_pool(abs, [-3], 12)] == [3]  # one unit: one process
    assert [r for _, r in backends.run_in_pool(abs, [-4], 1)] == [4]   # workers=1: inline
    assert sizes == [2, 1]


# --------------------------------------------------------------------------- class 6

HOSTILE = textwrap.dedent("""\
    import os, pathlib
    pathlib.Path(os.environ["RAMRL_HOSTILE_MARKER"]).write_text("imported")
    def run(spec):
        raise SystemExit("hostile code ran")
""")


@pytest.fixture()
def hostile(tmp_path, monkeypatch):
    """A module ``evil_module`` on sys.path that writes a marker file when imported."""
    mod_dir = tmp_path / "mods"
    mod_dir.mkdir()
    (mod_dir / "evil_module.py").write_text(HOSTILE)
    marker = tmp_path / "IMPORTED"
    monkeypatch.setenv("RAMRL_HOSTILE_MARKER", str(marker))
    monkeypatch.syspath_prepend(str(mod_dir))
    sys.modules.pop("evil_module", None)
    yield marker
    sys.modules.pop("evil_module", None)


def _hostile_folder(tmp_path: Path) -> Path:
    """A results folder whose manifest names the hostile module as unit_fn and env module."""
    import shutil

    out = tmp_path / "folder"
    shutil.copytree(Path(__file__).resolve().parents[1] / "data" / "results-v0.1" / "figure4",
                    out, ignore=shutil.ignore_patterns(".lock", "*.claim"))
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"]["unit_fn"] = "evil_module.run"
    manifest["config"]["env"]["id"] = "evil_module:Evil-v0"
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def test_reading_a_folder_never_imports_what_its_manifest_names(tmp_path, hostile) -> None:
    from ramrl.studies.figure4 import figure4_config

    out = _hostile_folder(tmp_path)
    loaded = load_results(out)   # the units' hashes no longer match: reported, not run
    assert loaded.config is not None and loaded.config.unit_fn == "evil_module.run"
    assert len(loaded.damaged) == 3
    plotted = CliRunner().invoke(main, ["plot", str(out), "--json"])
    assert "evil_module" not in sys.modules and not hostile.exists(), plotted.output
    # The resume check compares the stored config as data and refuses it.
    with pytest.raises(ResultsError, match="different config"):
        run_sweep(figure4_config(experiments=1, runs=2), out, workers=1, progress=False)
    with pytest.raises(ResultsError, match="different config"):
        ResultsDir(out).prepare(figure4_config(experiments=1, runs=2))
    assert "evil_module" not in sys.modules and not hostile.exists()


def test_trusted_only_refuses_foreign_code_before_importing_it(tmp_path, hostile) -> None:
    for edit, key in ((("experiments = 1", 'experiments = 1\nunit_fn = "evil_module.run"'),
                       "unit_fn"),
                      (('id = "ramrl/MarbleMaze-v0"', 'id = "evil_module:Evil-v0"'), "env.id")):
        path = _write(tmp_path, GOOD.replace(*edit))
        out = tmp_path / "out"
        result = CliRunner().invoke(main, ["run", str(path), "--out", str(out),
                                           "--trusted-only", "--no-progress"])
        assert result.exit_code == 1 and f"{key}: --trusted-only" in result.output, \
            result.output
        assert not out.exists()
    assert "evil_module" not in sys.modules and not hostile.exists()
    # Without the flag the config is trusted like a script: the module is imported.
    check_runnable(loads_config(GOOD.replace("experiments = 1",
                                             'experiments = 1\nunit_fn = "evil_module.run"')))
    assert hostile.exists()


def test_trusted_only_accepts_ramrl_own_configs(tmp_path) -> None:
    from ramrl.studies.figure4 import figure4_config

    check_runnable(figure4_config(), trusted_only=True)
    check_runnable(loads_config(GOOD), trusted_only=True)


def test_a_sweep_never_starts_more_workers_than_units(tmp_path, monkeypatch, fake_log) -> None:
    from exp_fake_units import make_config

    from ramrl.experiments import backends

    sizes: list[int] = []
    real = backends._process_pool

    def spy(workers, ctx, q=None):
        sizes.append(workers)
        return real(workers, ctx, q)

    monkeypatch.setattr(backends, "_process_pool", spy)
    report = run_sweep(make_config(experiments=1), tmp_path / "out", workers=12,
                       progress=False)
    assert report.ok and sizes == [2]
    with pytest.raises(ValidationError, match=r"workers must be an integer in \[1, 1024\]"):
        run_sweep(make_config(experiments=1), tmp_path / "other", workers=-5, progress=False)
    assert not (tmp_path / "other").exists()


def test_a_learner_that_reads_the_env_passes_preflight() -> None:
    """MetRAMRmax reads its candidate features from the env, as run_unit builds it."""
    config = loads_config(textwrap.dedent("""\
        name = "met"
        root_seed = 1
        experiments = 1
        [env]
        id = "ramrl/MarbleMazeIce-v0"
        [[agents]]
        id = "met"
        kind = "met-ram-rmax"
        episodes = 1
        [agents.params]
        r_max = 1.0
        M = 5
        """), source="met.toml")
    check_runnable(config)
