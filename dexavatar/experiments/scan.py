"""What is committed under ``results/`` must read the same on every machine.

- :func:`absolute_paths` finds machine paths in a text (``/home/...``, ``/root/...``, the
  repository's own location, ``C:\\...``) so a test can scan every committed md / json / csv;
- :func:`git_ignored` tells which files git would not commit, so REPORT.md links only figures that
  are kept in the repository;
- :func:`report_image_links` lists the images a Markdown file links, for the check that each exists.
"""
from __future__ import annotations

import re
import subprocess
from collections.abc import Iterable
from pathlib import Path

from .. import paths

__all__ = ["TEXT_SUFFIXES", "absolute_paths", "git_ignored", "committed_files", "report_image_links",
           "scan_files"]

TEXT_SUFFIXES = (".md", ".json", ".csv")

# a POSIX absolute path under a usual top-level folder, not part of a URL or a relative path
_POSIX = re.compile(r"(?<![\w.:/~-])/(?:home|root|Users|tmp|work|mnt|opt|srv|var|usr|data|scratch|private)/[^\s\"'`,|)\]]*")
_WINDOWS = re.compile(r"\b[A-Za-z]:\\\\?[^\s\"'`,|]+")


def absolute_paths(text: str, extra: Iterable[str] = ()) -> list[str]:
    """Machine-specific absolute paths in ``text`` (first 20): POSIX paths under the usual roots,
    Windows drive paths, and any of ``extra`` (e.g. the repository root, the home folder)."""
    found = [m.group(0) for m in _POSIX.finditer(text)] + [m.group(0) for m in _WINDOWS.finditer(text)]
    for e in extra:
        if e and len(e) > 1 and e in text and not any(e in f for f in found):
            found.append(e)
    return found[:20]


def _git(args: list[str], cwd: Path, stdin: str | None = None) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", *args], cwd=cwd, input=stdin, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None


def git_ignored(files: Iterable[Path], repo: Path | None = None) -> set[Path]:
    """The subset of ``files`` that git ignores (would not commit); empty outside a git checkout."""
    repo = Path(repo or paths.REPO_ROOT)
    files = [Path(f).resolve() for f in files]
    inside = [f for f in files if f.is_relative_to(repo.resolve())]
    if not inside:
        return set()
    out = _git(["check-ignore", "--no-index", "--stdin"], repo, "\n".join(str(f) for f in inside) + "\n")
    if out is None or out.returncode not in (0, 1):
        return set()
    return {Path(line).resolve() for line in out.stdout.splitlines() if line.strip()}


def committed_files(under: str = "results", repo: Path | None = None) -> list[Path]:
    """Files git tracks below ``under`` (relative to the repository root)."""
    repo = Path(repo or paths.REPO_ROOT)
    out = _git(["ls-files", "-z", "--", under], repo)
    if out is None or out.returncode != 0:
        raise RuntimeError(f"git ls-files failed in {repo}")
    return [repo / p for p in out.stdout.split("\0") if p]


_MD_IMAGE = re.compile(r"!\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_HTML_IMAGE = re.compile(r"<img[^>]+src=[\"']([^\"']+)[\"']", re.I)


def report_image_links(markdown: str) -> list[str]:
    """Targets of the images a Markdown text shows (``![..](x)`` and ``<img src="x">``), and of
    its links to image files (``[..](x.png)``), URLs and data URIs left out."""
    links = _MD_IMAGE.findall(markdown) + _HTML_IMAGE.findall(markdown)
    links += re.findall(r"(?<!!)\[[^\]]*\]\(([^)\s]+\.(?:png|gif|jpe?g|svg|mp4))\)", markdown, flags=re.I)
    return [l for l in links if not re.match(r"^(?:[a-z]+:|#)", l, flags=re.I)]


def scan_files(files: Iterable[Path], root: Path | None = None) -> dict[str, list[str]]:
    """``{file: absolute paths found}`` for the md / json / csv among ``files`` (clean ones left out)."""
    root = Path(root or paths.REPO_ROOT)
    extra = [str(paths.REPO_ROOT), str(Path.home()), str(root.resolve())]
    problems = {}
    for f in files:
        f = Path(f)
        if f.suffix.lower() not in TEXT_SUFFIXES or not f.is_file():
            continue
        hits = absolute_paths(f.read_text(encoding="utf-8", errors="replace"), extra)
        if hits:
            problems[f.relative_to(root).as_posix() if f.is_relative_to(root) else str(f)] = hits
    return problems
