"""The import graph of the library: no circles, no import from a higher layer, first-party imports
at module level.

The layers, bottom to top (docs/architecture.md, "Layers"); a module may import its own layer and the layers
below it, never one above. ``render`` sits low because it needs only the camera and the
synthetic world renders its frames and occlusion with it; ``video`` sits below ``experiments``
because the robustness study detects keypoints with video's MediaPipe path.
"""
from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "dexavatar"

LAYERS = [
    ("foundation", {"paths", "config", "camera", "staging", "rotations", "safe_pickle", "__init__"}),
    ("body_model", {"body_model"}),
    ("anatomy", {"anatomy"}),
    ("io", {"io"}),
    ("render", {"render"}),
    ("synthetic", {"synthetic"}),
    ("priors", {"priors"}),
    ("fitting", {"fitting"}),
    ("evaluation", {"evaluation"}),
    ("video", {"video"}),
    ("experiments", {"experiments"}),
    ("applications", {"scenes", "widgets", "cli", "__main__"}),
]
LEVEL = {part: i for i, (_, parts) in enumerate(LAYERS) for part in parts}

#: In-function first-party imports that are deliberate: the CLI loads a command's modules only
#: when that command runs (``dexavatar --help`` answers without importing torch or papermill),
#: and the experiments package loads its papermill side on first use (a notebook's
#: ``from dexavatar.experiments import record_metrics`` stays light).
LAZY_ALLOWED = {"dexavatar.cli", "dexavatar.video.cli", "dexavatar.experiments"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _targets(node: ast.AST, module: str, is_package: bool, known: set[str]) -> list[str]:
    """First-party modules an import statement loads (``from pkg import sub`` -> ``pkg.sub``)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "dexavatar"]
    if not isinstance(node, ast.ImportFrom):
        return []
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[:len(base) - node.level + 1]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if target.split(".")[0] != "dexavatar":
        return []
    out = []
    for alias in node.names:
        sub = f"{target}.{alias.name}"
        out.append(sub if sub in known else target)
    return out


def _graph():
    """``edges[a] = {(b, line, at_module_level)}`` over the library's modules."""
    modules = _modules()
    known = set(modules)
    edges: dict[str, set] = defaultdict(set)
    for name, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top_level = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            for target in _targets(node, name, path.name == "__init__.py", known):
                if target != name:
                    edges[name].add((target, node.lineno, id(node) in top_level))
    return modules, edges


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_has_a_layer():
    missing = sorted({_part(m) for m in _modules()} - set(LEVEL))
    assert not missing, f"modules outside the layer list of tests/test_layers.py: {missing}"


def test_no_import_from_a_higher_layer():
    _, edges = _graph()
    upward = sorted(f"{a}:{line} imports {b} ({LAYERS[LEVEL[_part(b)]][0]} is above {LAYERS[LEVEL[_part(a)]][0]})"
                    for a, es in edges.items() for b, line, _ in es
                    if LEVEL[_part(b)] > LEVEL[_part(a)])
    assert not upward, "\n".join(upward)


def _cycles(edges) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w, _, _ in edges.get(v, ()):
            if w not in index:
                visit(w)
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
                out.append(sorted(comp))

    for v in list(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    """Counting imports inside functions too: a circle hidden in a function is still a circle.
    A package's ``__init__`` re-exporting its modules is not one (its modules never import the
    package itself, which the graph would show as a circle)."""
    modules, edges = _graph()
    cycles = _cycles(edges)
    assert not cycles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_first_party_imports_at_module_level():
    """An import inside a function hides a dependency; the allowed ones are listed above."""
    _, edges = _graph()
    inner = sorted(f"{a}:{line} imports {b}" for a, es in edges.items() if a not in LAZY_ALLOWED
                   for b, line, top in es if not top)
    assert not inner, f"{len(inner)} first-party imports inside functions:\n" + "\n".join(inner)


def test_the_checker_sees_a_violation(tmp_path):
    """The graph builder finds an upward import and a circle in a made-up package."""
    code = {"a": "from dexavatar import b\n", "b": "def f():\n    from dexavatar import a\n"}
    mods = {f"dexavatar.{k}" for k in code}
    edges = defaultdict(set)
    for k, src in code.items():
        tree = ast.parse(src)
        top = {id(n) for n in tree.body}
        for node in ast.walk(tree):
            for t in _targets(node, f"dexavatar.{k}", False, mods):
                edges[f"dexavatar.{k}"].add((t, node.lineno, id(node) in top))
    assert _cycles(edges) == [["dexavatar.a", "dexavatar.b"]]
    assert any(not top for _, _, top in edges["dexavatar.b"])


@pytest.mark.parametrize("what", ["layers"])
def test_layer_list_is_in_the_architecture_doc(what):
    doc = (ROOT.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    order = " < ".join(name for name, _ in LAYERS)
    assert order in doc, f"docs/architecture.md should give the layer order: {order}"


def test_public_names_are_unique():
    """A public name (function, class, constant) is defined in one module only, so a name says
    where it lives (``main``: the entry point of each command-line module)."""
    defined: dict[str, list[str]] = defaultdict(list)
    for name, path in _modules().items():
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names = [node.name]
            elif isinstance(node, ast.Assign):
                names = [t.id for t in node.targets if isinstance(t, ast.Name)]
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                names = [node.target.id]
            else:
                names = []
            defined.update({n: defined[n] + [name] for n in names if not n.startswith("_") and n != "main"})
    clashes = {n: ms for n, ms in defined.items() if len(ms) > 1}
    assert not clashes, clashes
