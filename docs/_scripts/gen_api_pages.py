"""Generate the API reference pages docs/api/*.md and the API part of mkdocs.yml's nav.

Run by hand after adding a module or changing an ``__all__``, and commit the output:

    .venv/bin/python docs/_scripts/gen_api_pages.py

One page per public module (every module of ``ramrl`` whose dotted path has no part
starting with ``_``, minus the deprecated aliases). A name in a module's ``__all__`` is
documented on the page of the public module that defines it (found with griffe, as
mkdocstrings sees it); other pages that export it link there in an "Also exported here"
table. ``tests/docs/test_docs.py`` checks that every ``__all__`` name is on its page.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
import sys
import warnings
from pathlib import Path

import griffe

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api"
MKDOCS = ROOT / "mkdocs.yml"

# Thin aliases of moved modules (they warn on import): not documented, see docs/api/index.md.
DEPRECATED = {
    "ramrl.experiments.figure4": "ramrl.studies.figure4",
    "ramrl.experiments.lower_bounds": "ramrl.studies.lower_bounds",
    "ramrl.experiments.robot": "ramrl.studies.figure5, ramrl.studies.robot_resolution",
    "ramrl.analysis.lock_plots": "ramrl.studies.lower_bounds",
    "ramrl.analysis.robot_plots": "ramrl.studies.figure5, ramrl.studies.robot_resolution",
    "ramrl.cli_experiments": "ramrl.cli.experiments",
    "ramrl.cli_locks": "ramrl.cli.bounds, ramrl.cli.reproduce",
    "ramrl.cli_robot": "ramrl.cli.reproduce",
}

# The layers of docs/architecture.md, for grouping the nav (first matching prefix wins).
LAYERS = [
    ("Package", ["ramrl"]),
    ("Models (layer 0-1)", ["ramrl.errors", "ramrl.ram", "ramrl.mdp", "ramrl.bounds"]),
    ("Planning (layer 2)", ["ramrl.planning"]),
    ("Environments (layer 3)", ["ramrl.envs"]),
    ("Agents, testing, analysis (layer 4)", ["ramrl.agents", "ramrl.testing",
                                              "ramrl.analysis"]),
    ("Experiments (layer 5)", ["ramrl.experiments"]),
    ("Studies (layer 6)", ["ramrl.studies"]),
    ("Command line (layer 7)", ["ramrl.cli"]),
]


def public_modules() -> list[str]:
    """Dotted names of the documented modules, sorted (packages before their children)."""
    import ramrl

    names = ["ramrl"] + [m.name for m in pkgutil.walk_packages(ramrl.__path__, "ramrl.")]
    keep = [n for n in names
            if not any(p.startswith("_") for p in n.split(".")) and n not in DEPRECATED]
    return sorted(keep, key=lambda n: (layer_index(n), n.split(".")))


def runtime_all(name: str) -> list[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        module = importlib.import_module(name)
    return list(getattr(module, "__all__", []))


def layer_index(name: str) -> int:
    return [title for title, _ in LAYERS].index(layer_of(name))


def layer_of(name: str) -> str:
    for title, prefixes in LAYERS:
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            if title == "Package" and name != "ramrl":
                continue
            return title
    raise SystemExit(f"gen_api_pages: no layer for {name}; add it to LAYERS")


def first_line(obj: griffe.Object | griffe.Alias) -> str:
    try:
        doc = obj.docstring
    except Exception:  # an alias that does not resolve
        return ""
    if doc is None:
        return ""
    line = doc.value.strip().split("\n\n")[0].replace("\n", " ")
    line = re.sub(r":(?:class|func|mod|meth|attr|data|exc):`~?([^`]+)`", r"`\1`", line)
    return line.replace("|", "\\|")


def build() -> dict[str, str]:
    modules = public_modules()
    alls = {m: runtime_all(m) for m in modules}
    package = griffe.load("ramrl", search_paths=[str(ROOT / "src")],
                          docstring_parser="google", resolve_aliases=True,
                          resolve_external=False)
    pages: dict[str, str] = {}
    for name in modules:
        gmod = package if name == "ramrl" else package[name.removeprefix("ramrl.")]
        local, elsewhere, unseen = [], [], []
        for member in alls[name]:
            try:
                obj = gmod[member]
            except KeyError:
                # Griffe does not see it (e.g. a tuple assignment ``A, B = 0, 1``): listed
                # with its value and an explicit anchor instead of rendered.
                unseen.append(member)
                continue
            home = None
            if not obj.is_alias and obj.is_module and obj.path != name and obj.path in alls:
                home = obj.path
            elif obj.is_alias:
                try:
                    target = obj.final_target
                except griffe.AliasResolutionError:
                    path = obj.target_path
                    owner, _, short = path.rpartition(".")
                    if owner != name and owner in alls and short in alls[owner]:
                        home = path
                else:
                    if target.is_module and target.path in alls:
                        home = target.path
                    else:
                        owner = target.parent.path if target.parent else ""
                        if owner != name and owner in alls and target.name in alls[owner]:
                            home = target.path
            if home is None:
                local.append(member)
            else:
                elsewhere.append((member, home, first_line(obj)))
        lines = [f"::: {name}", "    options:", "      show_root_heading: true",
                 "      heading_level: 1"]
        lines.append(f"      members: [{', '.join(local)}]" if local else "      members: false")
        lines.append("")
        if unseen:
            module = importlib.import_module(name)
            lines += ["## Constants", ""]
            for member in unseen:
                value = repr(getattr(module, member))
                lines += [f"[](){{#{name}.{member}}}", f"`{member} = {value}`", ""]
        if elsewhere:
            lines += ["## Also exported here", "",
                      "Documented where they are defined:", "",
                      "| name | defined as | |", "|---|---|---|"]
            for member, home, summary in elsewhere:
                lines.append(f"| `{member}` | [`{home}`][{home}] | {summary} |")
            lines.append("")
        pages[name] = "\n".join(lines)
    return pages


def index_page(modules: list[str]) -> str:
    lines = ["# API reference", "",
             "Generated from the docstrings: one page per public module, listing every name",
             "in the module's `__all__`. A name is documented where it is defined; a package",
             "that re-exports it links there. Layers are described in",
             "[Architecture](../architecture.md).", ""]
    current = None
    for name in modules:
        layer = layer_of(name)
        if layer != current:
            lines += ["", f"## {layer}", ""]
            current = layer
        lines.append(f"- [`{name}`]({name}.md)")
    lines += ["", "## Moved modules", "",
              "These old module paths still import, with a `DeprecationWarning`, and are not",
              "documented; use the new home instead.", "",
              "| old path | new home |", "|---|---|"]
    lines += [f"| `{old}` | `{new}` |" for old, new in DEPRECATED.items()]
    return "\n".join(lines) + "\n"


def nav_block(modules: list[str]) -> str:
    out = ["  - API reference:", "      - api/index.md"]
    current = None
    for name in modules:
        layer = layer_of(name)
        if layer != current:
            out.append(f"      - {layer}:")
            current = layer
        out.append(f"          - {name}: api/{name}.md")
    return "\n".join(out)


def main() -> int:
    pages = build()
    modules = list(pages)
    for old in API.glob("ramrl*.md"):
        if old.stem not in pages:
            old.unlink()
    for name, text in pages.items():
        (API / f"{name}.md").write_text(text)
    (API / "index.md").write_text(index_page(modules))
    yml = MKDOCS.read_text()
    begin, end = "  # BEGIN api nav (docs/_scripts/gen_api_pages.py)\n", "  # END api nav\n"
    head, rest = yml.split(begin)
    _, tail = rest.split(end)
    MKDOCS.write_text(head + begin + nav_block(modules) + "\n" + end + tail)
    print(f"gen_api_pages: {len(pages)} module pages in {API.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
