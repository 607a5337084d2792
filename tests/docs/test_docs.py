"""The documentation site (issue 10, item 5): the getting-started code runs, and the API
reference covers every public name.

The site itself is built (strictly) by ``.ci/run``; these checks need no docs tools.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import re
import warnings
from pathlib import Path

import pytest

import ramrl

DOCS = Path(__file__).resolve().parents[2] / "docs"
API = DOCS / "api"
MKDOCS = DOCS.parent / "mkdocs.yml"

# Thin aliases of moved modules (they warn on import): not documented.
DEPRECATED = {
    "ramrl.experiments.figure4", "ramrl.experiments.lower_bounds", "ramrl.experiments.robot",
    "ramrl.analysis.lock_plots", "ramrl.analysis.robot_plots",
    "ramrl.cli_experiments", "ramrl.cli_locks", "ramrl.cli_robot",
}


def public_modules() -> list[str]:
    names = ["ramrl"] + [m.name for m in pkgutil.walk_packages(ramrl.__path__, "ramrl.")]
    return sorted(n for n in names
                  if not any(p.startswith("_") for p in n.split(".")) and n not in DEPRECATED)


def python_blocks(page: Path) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", page.read_text(), re.MULTILINE | re.DOTALL)


def test_getting_started_code_blocks_run(tmp_path, monkeypatch):
    blocks = python_blocks(DOCS / "getting-started.md")
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__getting_started__"}
    for i, block in enumerate(blocks):
        exec(compile(block, f"getting-started.md[python block {i}]", "exec"), namespace)
    assert os.listdir(tmp_path) == []            # the examples write nothing


def test_getting_started_shows_the_cli_and_the_wrapper():
    text = (DOCS / "getting-started.md").read_text()
    assert "ramrl reproduce figure4 --experiments 1 --runs 20" in text
    assert "RAMWrapper(" in text


@pytest.mark.parametrize("module", public_modules())
def test_every_public_name_is_in_the_api_reference(module):
    page = API / f"{module}.md"
    assert page.is_file(), (f"no API page for {module}: run "
                            "`.venv/bin/python docs/_scripts/gen_api_pages.py`")
    text = page.read_text()
    assert re.search(rf"^::: {re.escape(module)}$", text, re.MULTILINE), page
    listed = re.search(r"^      members: \[(.*)\]$", text, re.MULTILINE)
    rendered = set(listed.group(1).split(", ")) if listed else set()
    linked = set(re.findall(r"^\| `([^`]+)` \| \[`", text, re.MULTILINE))
    anchored = set(re.findall(rf"^\[\]\(\){{#{re.escape(module)}\.([^}}]+)}}$", text,
                              re.MULTILINE))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        names = getattr(importlib.import_module(module), "__all__", [])
    missing = [n for n in names if n not in rendered | linked | anchored]
    assert not missing, (f"{module}.__all__ names missing from {page.name}: {missing}; "
                         "run `.venv/bin/python docs/_scripts/gen_api_pages.py`")
    assert f"api/{module}.md" in MKDOCS.read_text(), f"{page.name} is not in mkdocs.yml's nav"


def test_no_api_page_for_a_deprecated_or_missing_module():
    pages = {p.stem for p in API.glob("ramrl*.md")}
    assert pages == set(public_modules())
