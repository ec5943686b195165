"""The import graph of ``secenv`` (an AST scan, nothing imported): no circle, no import upward.

Layers, lowest first, as DESIGN.md orders the pipeline (a scenario and its plan; the audit of the
planned chains; the certifier of the realized chains; the compiled plan and the simulation core
that applies only certified changes; the robots' filter and defenders; the env views; the
evaluation, figures and the CLI on top). A module may import its own layer and those below it.

How imports are counted:

- **module-level** imports (run at import time) form a graph with no circle, and none goes up;
- **function-local** imports (run on first call; used to keep ``import secenv`` light or to load
  a plug-in) follow the same layer rule; the few that go up are listed in :data:`LATE`, each
  with its reason, and the graph of module-level and function-local imports together may
  circle only through them. The security core (everything up to and including ``sim``) has
  none: nothing below the env imports upward, even lazily;
- ``if TYPE_CHECKING:`` imports never run (annotations only) and are not counted;
- ``from secenv.a.b import x`` is an edge to ``secenv.a.b`` only, not to the package
  ``secenv.a`` Python initializes first (every module would otherwise reach ``secenv/__init__``,
  which imports the public API); an import of a package itself (``from secenv.sim import
  SimCore``) is an edge to the package's ``__init__``.

``python -m tests.test_layers`` prints the tree, one line per module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGE = ROOT / "secenv"

#: lowest first; a prefix ``secenv.x`` names ``secenv.x`` and ``secenv.x.*`` (the most specific
#: prefix wins); ``secenv`` names the package's ``__init__`` only
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("secenv.errors", "secenv.inputs", "secenv.outputs", "secenv.geometry")),
    ("scenario", ("secenv.scenario", "secenv.mapping")),
    ("plan", ("secenv.plan",)),
    ("chain", ("secenv.chain",)),
    ("security", ("secenv.security",)),
    ("worlds", ("secenv.worlds",)),
    ("runtime", ("secenv.runtime",)),
    ("sim", ("secenv.sim",)),
    ("control", ("secenv.control",)),
    ("defenders", ("secenv.contracts", "secenv.defenders", "secenv.registry")),
    ("env", ("secenv.env",)),
    ("viz", ("secenv.viz",)),
    ("evaluate", ("secenv.evaluate", "secenv.warmup", "secenv.suites")),
    ("cli", ("secenv.cli", "secenv")),
]
#: the layers below which nothing imports upward, even in a function
CORE = "sim"

#: function-local imports that go up a layer or close a circle in one (importer, imported):
#: why each is late
LATE: dict[tuple[str, str], str] = {
    ("secenv.env.parallel", "secenv.env.homogeneous"): (
        "parallel_env(homogeneous=True) wraps the env in the wrapper built on its class"
    ),
    ("secenv.env.attacker", "secenv.viz.render"): "render() draws the env with matplotlib",
    ("secenv.env.parallel", "secenv.viz.render"): "render() draws the env with matplotlib",
    ("secenv.viz.recording", "secenv.evaluate.backends"): "a recording runs the episodes",
    ("secenv.viz.recording", "secenv.evaluate.rollout"): "a recording runs the episodes",
    ("secenv.viz.recording", "secenv.cli.common"): "names the policy as the CLI resolves it",
    ("secenv.viz.viewer", "secenv.evaluate.report"): "the viewer's episode summary sentence",
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _target(name: str) -> str | None:
    """The module an imported name lives in (its longest prefix that is a module)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> list[tuple[str, bool]]:
    """``(imported module, function-local)`` for every ``secenv`` import of ``module``."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: list[tuple[str, bool]] = []

    def visit(node: ast.AST, local: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for sub in child.orelse:  # the else branch runs
                    visit(sub, local)
                continue
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                visit(child, True)
                continue
            names: list[str] = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(up + ([child.module] if child.module else []))
                # ``from secenv import registry`` imports the module secenv.registry
                names = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                    for a in child.names
                ]
            for name in names:
                target = _target(name) if name.split(".")[0] == "secenv" else None
                if target is not None and target != module:
                    out.append((target, local))
            visit(child, local)

    visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return out


EDGES = {m: _imports(m) for m in MODULES}


def layer(module: str) -> int:
    """The index of ``module``'s layer in :data:`LAYERS` (the most specific prefix wins;
    ``secenv`` names only the package's ``__init__``, so a new module must be placed)."""
    hits = [
        (len(p), k)
        for k, (_, prefixes) in enumerate(LAYERS)
        for p in prefixes
        if module == p or (p != "secenv" and module.startswith(p + "."))
    ]
    assert hits, f"{module} is in no layer: add it to LAYERS (tests/test_layers.py)"
    return max(hits)[1]


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def test_every_module_has_a_layer():
    for m in MODULES:
        layer(m)


def test_no_import_circle_at_module_level():
    graph = {m: {t for t, local in e if not local} for m, e in EDGES.items()}
    assert _cycles(graph) == []


def test_no_import_circle_even_with_function_local_imports_except_through_late_ones():
    graph = {m: {t for t, _ in e if (m, t) not in LATE} for m, e in EDGES.items()}
    assert _cycles(graph) == []


def test_no_module_imports_a_layer_above_its_own():
    up = [
        f"{m} ({LAYERS[layer(m)][0]}) -> {t} ({LAYERS[layer(t)][0]}){' in a function' * local}"
        for m, e in EDGES.items()
        for t, local in e
        if layer(t) > layer(m) and not (local and (m, t) in LATE)
    ]
    assert up == []


def test_late_imports_are_function_local_above_the_core_and_still_needed():
    core = [name for name, _ in LAYERS].index(CORE)
    for (m, t), why in LATE.items():
        assert why
        assert layer(m) > core, f"{m}: the security core imports nothing upward"
        assert (t, True) in EDGES[m], f"{m} no longer imports {t} in a function: drop it"


@pytest.mark.parametrize(
    ("lower", "upper"),
    [
        ("secenv.chain", "secenv.security"),
        ("secenv.chain", "secenv.runtime"),
        ("secenv.security", "secenv.runtime"),
        ("secenv.runtime", "secenv.sim"),
        ("secenv.sim", "secenv.security"),  # the example: the core never runs the audit
        ("secenv.plan", "secenv.security"),
        ("secenv.sim", "secenv.env"),
    ],
)
def test_the_security_core_reaches_nothing_above_it(lower, upper):
    """Not even transitively, not even in a function: the planned chains (security) know
    nothing of the realized ones (runtime), and neither knows the simulation."""
    graph = {m: {t for t, _ in e} for m, e in EDGES.items()}
    seen: set[str] = set()
    todo = [m for m in MODULES if m == lower or m.startswith(lower + ".")]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(graph[m])
    assert not [m for m in seen if m == upper or m.startswith(upper + ".")]


#: names read from their home module only: the input readers (:mod:`secenv.inputs`) and the
#: atomic writers (:mod:`secenv.outputs`), not from the modules that use them for their own files
HOMES = {
    "secenv.inputs": ("secenv.scenario", "secenv.plan"),
    "secenv.outputs": ("secenv.plan",),
}


def _defined(module: str) -> set[str]:
    """The public names a module defines itself (functions, classes, assigned constants)."""
    body = ast.parse((ROOT / (module.replace(".", "/") + ".py")).read_text()).body
    out = set()
    for node in body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            out |= {t.id for t in targets if isinstance(t, ast.Name)}
    return {n for n in out if not n.startswith("_")}


def test_input_and_output_helpers_are_imported_from_their_home():
    """``from secenv.plan import atomic_write_text`` or ``from secenv.scenario import
    load_yaml`` would work (those modules import them for their own use), but the helpers
    live in :mod:`secenv.outputs` and :mod:`secenv.inputs`; no file of the repository takes
    them from elsewhere."""
    bad = []
    for home, users in HOMES.items():
        names = _defined(home)
        assert names, home
        for path in sorted(ROOT.glob("**/*.py")):
            rel = path.relative_to(ROOT)
            if rel.parts[0].startswith(".") or rel.parts[0] in ("build", "dist", "runs"):
                continue
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and node.module in users:
                    bad += [
                        f"{rel}: {a.name} from {node.module}" for a in node.names if a.name in names
                    ]
    assert not bad, f"import these from secenv.inputs / secenv.outputs: {bad}"


def tree() -> str:
    """One line per module: its layer and what it imports (``*``: in a function)."""
    lines = []
    for m in sorted(MODULES, key=lambda m: (layer(m), m)):
        deps = sorted({t + ("*" if local else "") for t, local in EDGES[m]})
        deps = [d.removeprefix("secenv.") for d in deps]
        lines.append(f"[{LAYERS[layer(m)][0]}] {m} -> {', '.join(deps) or '-'}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(tree())
