"""Does a fresh run give the committed numbers? (``dexavatar reproduce --check``)

The committed ``results/`` of the kit hold, per notebook, ``tables/*.csv`` and ``metrics.json``
from a run at the commit REPORT.md names. :func:`reference_results` reads those files as they
were committed (``git show HEAD:...``; without git, as they are on disk before the run), and
:func:`compare_results` compares them with what a run wrote, cell by cell and metric by metric,
exactly (the runs are deterministic on one machine: a difference is a change, not noise).
Timing columns and keys (seconds, per-frame times, throughput, dates) are left out: they measure
the machine, not the method; so is the ``reused`` bookkeeping of the fit cache.
"""
from __future__ import annotations

import csv
import io
import json
import re
import subprocess
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from dexavatar import paths

__all__ = ["Difference", "is_timing", "reference_results", "compare_results", "format_differences"]

#: words of a column / metric name (split at "_", " ", "/") that mark a time or a speed
_TIME_WORDS = {"seconds", "secs", "sec", "s", "duration", "elapsed", "wall", "time", "date", "timestamp"}


def is_timing(name: str) -> bool:
    """True for a column or metric key that holds a time or a speed: one of its words is a time
    word (``seconds``, ``duration``, ``time``, ``s`` as in ``duration_s``...) or it is a rate
    (``s_per_frame``, ``samples_per_s``)."""
    words = [w for w in re.split(r"[_\s/]+", str(name).lower()) if w]
    return bool(set(words) & _TIME_WORDS)


@dataclass(frozen=True)
class Difference:
    """One cell or metric that differs: ``file`` (relative to the results folder), ``where``
    (``row 3, column UBody(-F)`` or a metric key path), the committed and the fresh value
    (``None`` where one side lacks it)."""

    file: str
    where: str
    committed: str | None
    fresh: str | None

    def __str__(self) -> str:
        return f"{self.file}: {self.where}: committed {self.committed!r}, fresh {self.fresh!r}"


def _tracked_files(root: Path) -> list[str] | None:
    """The comparable files git tracks under ``root`` (relative to it), or None without git."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--", "."], cwd=root, capture_output=True, timeout=30,
                             check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    names = [n for n in out.stdout.decode().split("\0") if n]
    return sorted(n for n in names if _comparable(n))


def _comparable(rel: str) -> bool:
    p = Path(rel)
    return (p.suffix == ".csv" and p.parent.name == "tables") or p.name == "metrics.json"


def reference_results(results_root: str | Path | None = None, notebooks: Iterable[str] | None = None) -> dict[str, str]:
    """The committed tables and metrics, ``{path relative to the results folder: text}``.

    From git's ``HEAD`` when the results folder is inside a git work tree (so earlier uncommitted
    runs do not become the reference), else the files on disk. ``notebooks``: only those folders.
    Call it before the run that is to be checked."""
    root = Path(results_root) if results_root is not None else paths.results_root()
    keep = (lambda rel: rel.split("/", 1)[0] in set(notebooks)) if notebooks is not None else (lambda rel: True)
    tracked = _tracked_files(root) if root.is_dir() else None
    out: dict[str, str] = {}
    if tracked is not None:
        for rel in filter(keep, tracked):
            shown = subprocess.run(["git", "show", f"HEAD:./{rel}"], cwd=root, capture_output=True, timeout=30,
                                   check=False)
            if shown.returncode == 0:
                out[rel] = shown.stdout.decode("utf-8")
        return out
    if root.is_dir():
        for p in sorted(root.rglob("*")):
            rel = p.relative_to(root).as_posix()
            if p.is_file() and _comparable(rel) and keep(rel):
                out[rel] = p.read_text(encoding="utf-8")
    return out


def _rows(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text)))


def _compare_csv(rel: str, old: str, new: str) -> list[Difference]:
    a, b = _rows(old), _rows(new)
    if not a or not b:
        return [] if a == b else [Difference(rel, "content", "(empty)" if not a else "table", "(empty)" if not b else "table")]
    head_a, head_b = a[0], b[0]
    diffs = []
    if head_a != head_b:
        diffs.append(Difference(rel, "header", ",".join(head_a), ",".join(head_b)))
    cols = [c for c in head_a if c in head_b and not is_timing(c)]
    ia, ib = {c: i for i, c in enumerate(head_a)}, {c: i for i, c in enumerate(head_b)}
    for r in range(max(len(a), len(b)) - 1):
        ra = a[r + 1] if r + 1 < len(a) else None
        rb = b[r + 1] if r + 1 < len(b) else None
        label = (ra or rb)[0] if (ra or rb) else ""
        if ra is None or rb is None:
            diffs.append(Difference(rel, f"row {r + 1} ({label})", None if ra is None else ",".join(ra),
                                    None if rb is None else ",".join(rb)))
            continue
        for c in cols:
            va = ra[ia[c]] if ia[c] < len(ra) else None
            vb = rb[ib[c]] if ib[c] < len(rb) else None
            if va != vb:
                diffs.append(Difference(rel, f"row {r + 1} ({label}), column {c}", va, vb))
    return diffs


def _leaves(obj, prefix: str = ""):
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{prefix}[{i}]")
    else:
        yield prefix, obj


#: metric keys that record the run's bookkeeping, not a result: ``reused`` says whether a fit came
#: from the cache, which depends on the notebooks run before (``--only``), not on the code
_BOOKKEEPING_KEYS = {"reused"}


def _compare_json(rel: str, old: str, new: str) -> list[Difference]:
    try:
        a, b = dict(_leaves(json.loads(old))), dict(_leaves(json.loads(new)))
    except json.JSONDecodeError as exc:
        return [Difference(rel, f"not valid JSON ({exc})", None, None)]
    diffs = []
    for key in sorted(set(a) | set(b)):
        parts = [part for part in re.split(r"[.\[\]]", key) if part]
        if any(is_timing(part) for part in parts) or (parts and parts[0] in _BOOKKEEPING_KEYS):
            continue
        va, vb = a.get(key, ...), b.get(key, ...)
        if va != vb:
            diffs.append(Difference(rel, key, None if va is ... else json.dumps(va), None if vb is ... else json.dumps(vb)))
    return diffs


def compare_results(reference: Mapping[str, str], results_root: str | Path | None = None) -> list[Difference]:
    """Every cell / metric of ``reference`` (:func:`reference_results`) that the files now in the
    results folder give differently, timing aside; a file of the reference that the run did not
    write is one difference."""
    root = Path(results_root) if results_root is not None else paths.results_root()
    diffs: list[Difference] = []
    for rel, old in sorted(reference.items()):
        path = root / rel
        if not path.is_file():
            diffs.append(Difference(rel, "file", "present", None))
            continue
        new = path.read_text(encoding="utf-8")
        diffs += _compare_json(rel, old, new) if rel.endswith(".json") else _compare_csv(rel, old, new)
    return diffs


def format_differences(diffs: list[Difference], n_files: int) -> str:
    """The check's report: one line per difference, then the count."""
    lines = [str(d) for d in diffs]
    changed = len({d.file for d in diffs})
    lines.append(f"check: {len(diffs)} differing cells in {changed} of {n_files} committed tables / metrics files "
                 f"(timing columns aside)")
    return "\n".join(lines) + "\n"
