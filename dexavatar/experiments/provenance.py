"""Provenance of a run: the code's commit (and whether its tree is clean), package versions, times.

Every run record (``provenance.json``), the reproduce summary and REPORT.md take these from here.
"""
from __future__ import annotations

import datetime as _dt
import importlib.metadata
import subprocess
from collections.abc import Iterable

from dexavatar import paths

__all__ = ["TRACKED_PACKAGES", "git_info", "package_versions", "now_iso", "fmt_duration"]

TRACKED_PACKAGES = (
    "dexavatar", "torch", "numpy", "scipy", "smplx", "trimesh", "roma", "pandas", "matplotlib",
    "papermill", "nbclient", "nbconvert", "ipykernel", "jupyter_client", "pyrender", "pyrender2", "anny",
)  # fmt: skip



def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=paths.REPO_ROOT, capture_output=True, text=True, timeout=20, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_info() -> dict:
    """``{"commit", "dirty", "branch"}`` of the repository; "unknown" for what git cannot tell.

    ``dirty`` is about the code, parameters and notebooks: changes under ``results/`` (what the
    runs themselves write) do not count, so a reproduce run at a clean commit says so in every
    notebook it runs."""
    inside = _git("rev-parse", "--is-inside-work-tree") == "true"
    if not inside:
        return {"commit": "unknown", "dirty": "unknown", "branch": "unknown"}
    status = _git("status", "--porcelain", "--", ".", ":(exclude)results")
    return {
        "commit": _git("rev-parse", "HEAD") or "unknown",  # unknown also before the first commit
        "dirty": bool(status) if status is not None else "unknown",
        "branch": _git("rev-parse", "--abbrev-ref", "HEAD") or "unknown",
    }


def package_versions(names: Iterable[str] = TRACKED_PACKAGES) -> dict:
    """Installed versions of ``names`` (packages that are not installed are left out)."""
    out = {}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def now_iso() -> str:
    """The local time now, ISO 8601 with its UTC offset, to the second."""
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def fmt_duration(seconds: float) -> str:
    """``12.3 s``, ``4 min 05 s`` or ``1 h 02 min``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, sec = divmod(int(round(seconds)), 60)
    return f"{minutes} min {sec:02d} s" if minutes < 60 else f"{minutes // 60} h {minutes % 60:02d} min"
