"""The curated public API: ``ramrl.__all__`` is pinned, and the README example runs."""

from __future__ import annotations

import doctest
import pathlib
import re

import ramrl

PUBLIC = [
    "MDP",
    "RAM",
    "TIE_TOL",
    "PlanResult",
    "PolicyEvaluation",
    "__version__",
    "bellman_backup",
    "empirical_model",
    "envs",
    "errors",
    "evaluate_policy",
    "expected_horizon_tolerance",
    "from_mdp",
    "greedy",
    "policy_iteration",
    "representation_size",
    "size_formulas",
    "solve",
    "ties",
    "to_mdp",
    "value_iteration",
]

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_all_is_pinned():
    assert sorted(ramrl.__all__) == sorted(PUBLIC)
    for name in ramrl.__all__:
        assert hasattr(ramrl, name), name


def test_public_functions_have_docstrings():
    for name in ramrl.__all__:
        obj = getattr(ramrl, name)
        if callable(obj):
            assert obj.__doc__, name


def test_module_doctests():
    for module in (ramrl.ram, ramrl.planning):
        failures, _ = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert failures == 0, module.__name__


def test_readme_library_example_runs():
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README.md has no python example"
    parser = doctest.DocTestParser()
    for i, block in enumerate(blocks):
        test = parser.get_doctest(block, {}, f"README[{i}]", str(README), 0)
        runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
        runner.run(test)
        assert runner.failures == 0, f"README example {i} failed"


def test_readme_opens_with_the_two_commands():
    lines = [x for x in README.read_text(encoding="utf-8").splitlines() if x.strip()]
    commands = [x for x in lines if x.startswith("python3.11 -m venv")]
    assert len(commands) >= 2
    assert "pip install -e ." in commands[0] and "ramrl reproduce figure4" in commands[0]
    install = re.search(r"pip install -e ('\.\[[a-z,]+\]')", commands[1])
    assert install and "test" in install.group(1) and commands[1].endswith("pytest")
    # CI installs exactly what the README's test command installs, then runs pytest.
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8")
    assert f"install --quiet -e {install.group(1)}" in ci
    assert '"$VENV/bin/pytest"' in ci
