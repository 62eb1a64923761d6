"""The default environment installs everything the library and the notebooks import.

`make reproduce` and `make test` install exactly ``environment.txt``; a module that some code path
imports (at module level or lazily inside a function, e.g. MediaPipe for notebook 11) but that
file does not pin would make that path fail on a fresh clone, as notebook 11 once did. These tests
read every import statement of ``dexavatar/`` and of the notebooks' code cells and check that
each third-party module comes from a distribution pinned in ``environment.txt``.
"""
from __future__ import annotations

import ast
import importlib.metadata
import json
import re
import sys
from pathlib import Path

import pytest

from dexavatar import paths

ROOT = paths.REPO_ROOT


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def pinned_distributions(lock: Path = ROOT / "environment.txt") -> set[str]:
    """Canonical names of the distributions ``lock`` pins (``name==version`` lines)."""
    out = set()
    for line in lock.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            out.add(_canonical(re.split(r"[=<>!~\[; ]", line, maxsplit=1)[0]))
    return out


def imported_modules(source: str, where: str) -> dict[str, str]:
    """Top-level names of the absolute imports in ``source`` -> ``where:line`` of the first one."""
    found: dict[str, str] = {}
    for node in ast.walk(ast.parse(source, filename=where)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        for n in names:
            found.setdefault(n.split(".")[0], f"{where}:{node.lineno}")
    return found


def _code_sources():
    for py in sorted((ROOT / "dexavatar").rglob("*.py")):
        yield str(py.relative_to(ROOT)), py.read_text(encoding="utf-8")
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text(encoding="utf-8"))["cells"]
        for i, c in enumerate(cells):
            if c.get("cell_type") == "code":
                src = "".join(c["source"])
                # IPython magics and shell escapes are not Python
                src = "\n".join(line for line in src.splitlines() if not line.lstrip().startswith(("%", "!")))
                yield f"{nb.relative_to(ROOT)}[cell {i}]", src


def third_party_imports() -> dict[str, str]:
    """Every third-party top-level module the library and the notebooks import -> first place."""
    skip = set(sys.stdlib_module_names) | {"dexavatar", "__future__"}
    out: dict[str, str] = {}
    for where, src in _code_sources():
        for mod, loc in imported_modules(src, where).items():
            if mod not in skip:
                out.setdefault(mod, loc)
    return out


def test_imported_modules_are_found():
    mods = third_party_imports()
    # the scan must see the lazy, optional imports too, or it guards nothing
    for expected in ("torch", "smplx", "pyrender", "mediapipe"):
        assert expected in mods, f"the import scan missed {expected}"


def test_every_import_comes_from_environment_txt():
    pinned = pinned_distributions()
    providers = importlib.metadata.packages_distributions()
    problems = []
    for mod, loc in sorted(third_party_imports().items()):
        dists = {_canonical(d) for d in providers.get(mod, [])}
        if not dists:
            problems.append(f"{mod} (imported at {loc}) is not installed in this environment")
        elif not dists & pinned:
            problems.append(f"{mod} (imported at {loc}) comes from {sorted(dists)}, which environment.txt does not pin")
    assert not problems, "the default environment lacks modules the code imports:\n" + "\n".join(problems)


def test_pinned_parser_reads_names_only(tmp_path):
    lock = tmp_path / "env.txt"
    lock.write_text("# comment\nFoo_Bar==1.0  # note\nbaz>=2\n\nopencv-contrib-python-headless==4.1\n")
    assert pinned_distributions(lock) == {"foo-bar", "baz", "opencv-contrib-python-headless"}


@pytest.mark.parametrize("src,expected", [
    ("import a.b\nfrom c.d import e\nfrom . import f\n", {"a", "c"}),
    ("def g():\n    import mediapipe as mp\n", {"mediapipe"}),
])
def test_import_scan(src, expected):
    assert set(imported_modules(src, "x.py")) == expected
