"""JupyterLab in a lesson: what the kit installs into its own environment (``make setup``), so
that working in Lab never changes a tracked file.

- **Saving keeps the committed source.** :func:`pre_save_hook` (jupyter_server's
  ``ContentsManager.pre_save_hook``) saves a notebook of ``notebooks/`` exactly as the nbstripout
  git filter commits it (no outputs, execution counts, widget state or Lab's ``language_info``
  additions; cell ids kept). The file's bytes stay those of the committed blob, so ``git status``
  stays clean after a save: with outputs in the file, its size would differ from the index's and
  git would list it as modified without running the filter, although ``git diff`` (which does
  run it) is empty. The notebook as run, with its outputs, is written beside the run's results,
  ``results/lab/NAME/NAME.ipynb``.
- **Reports open rendered.** Lab opens Markdown files (``results/REPORT.md``) in its Markdown
  preview instead of the text editor.
- **One torch thread.** Kernels start with ``OMP_NUM_THREADS`` = ``$DEXAVATAR_THREADS`` (default 1,
  unless already set), as the runner's kernels do: a fit run by hand then gives the reproduce run's
  numbers (they depend on the thread count), and runs faster on a laptop that other work shares
  (docs/decisions.md, "One torch thread a kernel").

:func:`install_lab_settings` writes these into ``{sys.prefix}`` (``etc/jupyter``,
``share/jupyter/lab/settings``, ``etc/ipython``), where the ``jupyter lab`` and the kernels of the
kit's ``.venv`` find them whatever the user's own Jupyter configuration.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from dexavatar import paths

__all__ = ["STRIP_KEYS", "KERNEL_THREADS_LINE", "seeded_cache", "strip_notebook", "pre_save_hook", "install_lab_settings", "lab_settings_files"]

#: the metadata the git filter strips besides outputs and execution counts: nbstripout's own
#: defaults, then the kit's (``NBSTRIP_KEYS`` of the Makefile; a test keeps the two equal)
_NBSTRIPOUT_DEFAULT_KEYS = ("metadata.signature", "metadata.widgets", "cell.metadata.collapsed",
                            "cell.metadata.ExecuteTime", "cell.metadata.execution", "cell.metadata.heading_collapsed",
                            "cell.metadata.hidden", "cell.metadata.scrolled")
STRIP_KEYS = ("metadata.widgets", "metadata.language_info.codemirror_mode", "metadata.language_info.file_extension",
              "metadata.language_info.mimetype", "metadata.language_info.nbconvert_exporter",
              "metadata.language_info.pygments_lexer", "metadata.language_info.version", "metadata.papermill",
              "cell.metadata.papermill", "cell.metadata.execution", "cell.metadata.scrolled", "cell.metadata.collapsed")
_HOOK = "dexavatar.experiments.lab.pre_save_hook"
#: run at every kernel start, before any cell (torch reads OMP_NUM_THREADS when it is imported)
KERNEL_THREADS_LINE = ("import os as _os; _os.environ.setdefault('OMP_NUM_THREADS', "
                       "_os.environ.get('DEXAVATAR_THREADS', '1')); del _os")


def strip_notebook(nb):
    """``nb`` (a notebook dict or node) as the git filter commits it: a new node, the input unchanged."""
    import copy

    import nbformat
    from nbstripout import strip_output

    node = nbformat.from_dict(copy.deepcopy(dict(nb)))
    keys = list(dict.fromkeys((*_NBSTRIPOUT_DEFAULT_KEYS, *STRIP_KEYS)))
    return strip_output(node, keep_output=False, keep_count=False, keep_id=True, extra_keys=keys)


def _is_source(os_path: Path) -> bool:
    try:
        return os_path.suffix == ".ipynb" and os_path.resolve().parent == paths.notebooks_dir().resolve()
    except OSError:
        return False


def pre_save_hook(model: dict, path: str, contents_manager=None, **kwargs) -> None:
    """Save a notebook of ``notebooks/`` as its committed source (module doc); its outputs go to
    ``results/lab/NAME/NAME.ipynb``. Other files are saved as they are."""
    if model.get("type") != "notebook" or not isinstance(model.get("content"), dict):
        return
    root = Path(getattr(contents_manager, "root_dir", "") or paths.REPO_ROOT)
    os_path = root / path.lstrip("/")
    if not _is_source(os_path):
        return
    import nbformat

    run = nbformat.from_dict(model["content"])
    if any(c.get("outputs") for c in run.cells if c.get("cell_type") == "code"):
        try:
            copy_to = paths.lab_results_root() / os_path.stem / os_path.name
            copy_to.parent.mkdir(parents=True, exist_ok=True)
            nbformat.write(run, str(copy_to))
        except OSError as exc:  # the copy is a convenience; the save itself must not fail over it
            print(f"dexavatar: could not keep the outputs of {os_path.name} in {copy_to}: {exc}", file=sys.stderr)
    model["content"] = strip_notebook(run)


def seeded_cache(folder, reference) -> Path:
    """``folder``, a cache of a run by hand (below ``results/lab/``), first given the files of the
    committed cache ``reference`` it lacks (notebook 11's footage detections: the lesson then fits
    the keypoints the committed table was made from, without detecting them again). New entries
    go to ``folder`` only, so the committed cache never changes. ``folder == reference`` (the
    runner's runs) changes nothing."""
    import shutil

    folder, reference = Path(folder), Path(reference)
    if reference.is_dir() and folder.resolve() != reference.resolve():
        for src in reference.iterdir():
            if src.is_file() and not (folder / src.name).exists():
                folder.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, folder / src.name)
    return folder


def lab_settings_files(prefix: str | Path | None = None) -> dict[Path, dict]:
    """``{file: JSON}`` that :func:`install_lab_settings` writes below ``prefix`` (default ``sys.prefix``)."""
    prefix = Path(prefix or sys.prefix)
    return {
        # (a file of its own: jupyter_server reads jupyter_server_config.d/ for extensions only)
        prefix / "etc" / "jupyter" / "jupyter_server_config.json": {"ContentsManager": {"pre_save_hook": _HOOK}},
        prefix / "share" / "jupyter" / "lab" / "settings" / "overrides.json":
            {"@jupyterlab/docmanager-extension:plugin": {"defaultViewers": {"markdown": "Markdown Preview"}}},
        prefix / "etc" / "ipython" / "ipython_kernel_config.json":
            {"InteractiveShellApp": {"exec_lines": [KERNEL_THREADS_LINE]}},
    }


def install_lab_settings(prefix: str | Path | None = None) -> list[Path]:
    """Write the kit's Jupyter settings (module doc) into the environment ``prefix`` (default
    ``sys.prefix``, the ``.venv``); a file that exists keeps its other entries. The files written."""
    written = []
    for path, value in lab_settings_files(prefix).items():
        if path.is_file():
            try:
                old = json.loads(path.read_text(encoding="utf-8"))
                value = {**old, **{k: {**old.get(k, {}), **v} for k, v in value.items()}}
            except (OSError, ValueError, TypeError):
                pass
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(value, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        written.append(path)
    return written


if __name__ == "__main__":  # make setup: python -m dexavatar.experiments.lab
    for p in install_lab_settings():
        print(f"Jupyter settings: {p}")
