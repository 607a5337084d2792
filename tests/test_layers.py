"""The layers of ``src/ramrl``, read from the code's imports: no circle, no upward import.

Every import counts: module level, inside functions, under ``TYPE_CHECKING``, and the
dynamic ones a static reading would miss (``importlib.import_module`` / ``__import__`` with a
constant name, Gymnasium entry points ``"module:attr"``, the studies that ``ramrl
reproduce`` loads from :mod:`ramrl.studies`, and the targets of the deprecated aliases).
A module may import its own layer or below. A package ``__init__`` may import its own
children; a child never imports its own package's ``__init__`` (nor the root ``ramrl``).
The deprecated aliases (:mod:`ramrl._compat`) are the only modules allowed to point up.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import ramrl

SRC = Path(ramrl.__file__).resolve().parent

#: The layer table, bottom up (the longest matching prefix decides a module's layer).
LAYERS: dict[int, tuple[str, ...]] = {
    0: ("ramrl.errors", "ramrl._validate", "ramrl._json", "ramrl._format", "ramrl._version",
        "ramrl._compat", "ramrl._click", "ramrl._files"),
    1: ("ramrl.ram", "ramrl.mdp", "ramrl._linalg", "ramrl.bounds"),
    2: ("ramrl.planning",),
    3: ("ramrl.envs",),
    4: ("ramrl.agents", "ramrl.testing", "ramrl.analysis"),
    5: ("ramrl.experiments",),
    6: ("ramrl.studies",),
    7: ("ramrl.cli", "ramrl.cli_experiments", "ramrl.cli_locks", "ramrl.cli_robot"),
    8: ("ramrl",),   # the root package: the public facade, imported by nobody inside
}

#: Deprecated aliases: the only modules whose (lazy) imports may go up a layer.
ALIASES = frozenset({
    "ramrl.analysis.lock_plots", "ramrl.analysis.robot_plots", "ramrl.cli_experiments",
    "ramrl.cli_locks", "ramrl.cli_robot", "ramrl.experiments.figure4",
    "ramrl.experiments.lower_bounds", "ramrl.experiments.robot",
})


def layer_of(module: str) -> int:
    best, layer = -1, None
    for level, prefixes in LAYERS.items():
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, layer = len(prefix), level
    if layer is None:
        raise AssertionError(f"{module} is in no layer of LAYERS")
    return layer


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = ("ramrl",) + path.relative_to(SRC).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()
PACKAGES = {name for name, path in MODULES.items() if path.name == "__init__.py"}


def _resolve(name: str) -> str:
    """The module an imported dotted name lives in (``ramrl.a.b.c`` -> ``ramrl.a.b``)."""
    while name not in MODULES and "." in name:
        name = name.rsplit(".", 1)[0]
    return name


def imports_of(module: str, path: Path) -> set[str]:
    """Every ramrl module ``module`` imports, statically or by a constant name."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if module in PACKAGES else module.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:   # "from pkg import child" imports the child module
                full = f"{base}.{alias.name}"
                found.add(full if full in MODULES else base)
        elif isinstance(node, ast.Call):
            fn = node.func
            name = getattr(fn, "attr", getattr(fn, "id", ""))
            if (name in ("import_module", "__import__") and node.args
                    and isinstance(node.args[0], ast.Constant)
                    and isinstance(node.args[0].value, str)):
                found.add(node.args[0].value)
        if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                and node.value.startswith("ramrl.") and ":" in node.value
                and " " not in node.value):      # entry points and alias targets
            found.add(node.value.split(":")[0])
        if isinstance(node, ast.Dict) and module in ALIASES:
            found.update(v.value.split(":")[0] for v in node.values
                         if isinstance(v, ast.Constant) and isinstance(v.value, str))
    if module == "ramrl.cli.reproduce":           # the studies registry, loaded by name
        from ramrl import studies
        found.update(f"ramrl.studies.{n.replace('-', '_')}" for n in studies.study_names())
    return {_resolve(name) for name in found if name == "ramrl" or name.startswith("ramrl.")}


def graph() -> dict[str, set[str]]:
    return {module: imports_of(module, path) - {module} for module, path in MODULES.items()}


def violations(edges: dict[str, set[str]]) -> list[str]:
    """Upward imports, children importing their own package, and import circles."""
    problems = []
    for a, targets in sorted(edges.items()):
        for b in sorted(targets):
            own_package = b in PACKAGES | {"ramrl"} and a.startswith(b + ".")
            if own_package and a not in ALIASES:
                problems.append(f"{a} imports its own package's __init__ {b}")
            elif layer_of(b) > layer_of(a) and a not in ALIASES:
                problems.append(f"{a} (layer {layer_of(a)}) imports {b} (layer {layer_of(b)})")
    # Circles: strongly connected components of the import graph (Tarjan), aliases aside.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if v in ALIASES:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                problems.append("import circle: " + " -> ".join(sorted(component)))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return problems


def test_every_module_has_a_layer() -> None:
    for module in MODULES:
        layer_of(module)


def test_no_upward_import_and_no_circle() -> None:
    problems = violations(graph())
    assert not problems, "\n".join(problems)


def test_the_reading_sees_lazy_and_dynamic_imports() -> None:
    edges = graph()
    assert "ramrl.envs.layout" in edges["ramrl.analysis.maze_plot"]    # TYPE_CHECKING
    assert "ramrl.studies.figure4" in edges["ramrl.cli.experiments"]   # inside a function
    assert "ramrl.studies.figure5" in edges["ramrl.cli.reproduce"]     # the registry
    assert "ramrl.envs.robot" in edges["ramrl.envs.registration"]      # an entry point
    assert "ramrl.studies.figure4" in edges["ramrl.experiments.figure4"]  # an alias


@pytest.mark.parametrize("bad, expect", [
    ({"ramrl.ram": {"ramrl.planning"}}, "imports ramrl.planning (layer 2)"),
    ({"ramrl.envs.gridworld": {"ramrl.envs"}}, "its own package"),
    ({"ramrl.agents.base": {"ramrl"}}, "its own package"),
    ({"ramrl.planning.kernels": {"ramrl.planning.solvers"},
      "ramrl.planning.solvers": {"ramrl.planning.kernels"}}, "import circle"),
])
def test_the_check_fails_on_each_kind_of_violation(bad, expect) -> None:
    edges = {**graph(), **bad}
    assert any(expect in p for p in violations(edges)), violations(edges)
