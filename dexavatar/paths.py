"""Every path and cache location the kit uses, in one place.

Nothing else in the kit builds a path from string pieces: notebooks, the runner and the CLI
ask this module. Environment variables override the defaults:

- ``DEXAVATAR_CACHE``: the user cache folder (default ``~/.cache/dexavatar``); the open body
  model and anny's own build cache live below it.
- ``DEXAVATAR_RESULTS``: where experiment outputs go (default ``<repo>/results``); notebooks run
  by hand write below it in ``lab/`` (:func:`resolve_results_dir`).
- ``DEXAVATAR_SMPLX_MODEL``: a licensed SMPL-X ``.npz`` to use instead of the open model
  (a parameter file's ``body_model.path`` takes precedence).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

__all__ = [
    "positive_int_env",
    "scoped_env",
    "REPO_ROOT",
    "PACKAGE_ROOT",
    "cache_dir",
    "anny_cache_dir",
    "open_model_dir",
    "corpus_dir",
    "checkpoints_dir",
    "checkpoint_path",
    "results_root",
    "results_dir",
    "LAB_FOLDER",
    "lab_results_root",
    "resolve_results_dir",
    "notebooks_dir",
    "notebook_path",
    "params_dir",
    "params_path",
    "smplx_model_from_env",
    "portable_path",
]

PACKAGE_ROOT = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_ROOT.parent


def cache_dir() -> Path:
    """The kit's user cache folder (``$DEXAVATAR_CACHE`` or ``~/.cache/dexavatar``)."""
    return Path(os.environ.get("DEXAVATAR_CACHE", Path.home() / ".cache" / "dexavatar")).expanduser()


def anny_cache_dir() -> Path:
    """Where the ``anny`` package caches its built model data (``$ANNY_CACHE_DIR`` if set)."""
    env = os.environ.get("ANNY_CACHE_DIR")
    return Path(env).expanduser() if env else cache_dir() / "anny"


def open_model_dir() -> Path:
    """Folder holding the built open SMPL-X-format model and its metadata."""
    return cache_dir() / "open_model"


def corpus_dir(kind: str, profile: str) -> Path:
    """Where the embedded synthetic corpus ``kind`` (body / hand / generic) of a profile is kept."""
    return cache_dir() / "corpora" / f"{kind}_{profile}"


def results_root() -> Path:
    """Root of all experiment outputs (``$DEXAVATAR_RESULTS`` or ``<repo>/results``)."""
    return Path(os.environ.get("DEXAVATAR_RESULTS", REPO_ROOT / "results")).expanduser()


def results_dir(name: str) -> Path:
    """Output folder of one experiment, e.g. ``results/00_body_model``."""
    return results_root() / name


#: the folder below the results root that notebooks run by hand write to (git ignores it)
LAB_FOLDER = "lab"


def lab_results_root() -> Path:
    """Where notebooks run by hand (JupyterLab, ``jupyter nbconvert --execute``) write:
    ``results/lab/`` (below ``$DEXAVATAR_RESULTS`` when that is set), ignored by git."""
    return results_root() / LAB_FOLDER


def resolve_results_dir(results_dir: str | os.PathLike) -> Path:
    """A notebook's ``results_dir`` parameter as an absolute folder, wherever the notebook runs.

    An absolute path (what the runner injects: ``make reproduce``, ``dexavatar run``) is kept:
    the runner writes the reference results ``results/NAME``. A relative one means the notebook
    runs by hand, e.g. opened in JupyterLab with its default ``"results/NAME"``: it writes to
    ``results/lab/NAME`` (:func:`lab_results_root`, not tracked), so a lesson never changes the
    committed results or what REPORT.md shows. Other relative paths are taken from the repository
    root, not from the kernel's working directory (``notebooks/`` in JupyterLab). The caches
    (``results/checkpoints``, ``results/fits``) stay shared: prior checkpoints are looked up by
    training budget, and fits by a key of their inputs."""
    path = Path(results_dir).expanduser()
    if path.is_absolute():
        return path
    parts = path.parts
    if parts and parts[0] == "results":
        if len(parts) > 1 and parts[1] == LAB_FOLDER:
            parts = parts[1:]
        return lab_results_root().joinpath(*parts[1:])
    return REPO_ROOT / path


def notebooks_dir() -> Path:
    return REPO_ROOT / "notebooks"


def notebook_path(name: str) -> Path:
    """``notebooks/NAME.ipynb``; ``name`` may be given with or without the suffix."""
    name = name[: -len(".ipynb")] if name.endswith(".ipynb") else name
    return notebooks_dir() / f"{name}.ipynb"


def params_dir() -> Path:
    return REPO_ROOT / "params"


def params_path(name: str) -> Path:
    """``params/NAME.yaml``, the default parameter file of notebook ``NAME``."""
    return params_dir() / f"{name}.yaml"


def smplx_model_from_env() -> Path | None:
    """The licensed SMPL-X file named by ``$DEXAVATAR_SMPLX_MODEL``, or None."""
    env = os.environ.get("DEXAVATAR_SMPLX_MODEL")
    return Path(env).expanduser() if env else None


def checkpoints_dir() -> Path:
    """Where trained prior checkpoints are kept (``results/checkpoints``); later notebooks find
    them here by name (``checkpoint_path("signbposer_f")``)."""
    return results_root() / "checkpoints"


def checkpoint_path(name: str) -> Path:
    """``results/checkpoints/NAME.pt``."""
    return checkpoints_dir() / f"{name}.pt"


def positive_int_env(name: str, default: int, what: str) -> int:
    """``$name`` as a positive integer (``default`` when unset or empty); a clear error naming the
    variable and ``what`` it sets otherwise."""
    raw = os.environ.get(name, "")
    if not raw:
        return default
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{name} must be a positive integer ({what}), got {raw!r}")
    return n


@contextlib.contextmanager
def scoped_env(values: dict):
    """Set the environment variables ``values`` for the ``with`` block, then put back what was
    there before (unset ones are unset again)."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update({k: str(v) for k, v in values.items()})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def portable_path(path: str | os.PathLike) -> str:
    """``path`` as notes and reports show it: relative to the repository (``results/x``,
    ``dexavatar/priors/shipped/y.pt``), else below the home folder as ``~/...``, else as given."""
    p = Path(path).expanduser()
    for base, prefix in ((REPO_ROOT, ""), (Path.home(), "~/")):
        try:
            return prefix + p.resolve().relative_to(base.resolve()).as_posix()
        except (ValueError, OSError):
            continue
    return str(path)
