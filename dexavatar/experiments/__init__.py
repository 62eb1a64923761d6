"""Experiments: parameter files, the notebook runner, and recording of results.

- :mod:`.record` (light, used inside notebooks): ``record_metrics``, ``save_figure``, ``save_image``,
  ``save_animation``, ``save_table``.
- :mod:`.params`: ``load_params``, ``notebook_parameters``, ``check_params``.
- :mod:`.runner`: ``run_notebook``, ``discover_notebooks``, ``RunRecord``; :mod:`.reproduction`: ``reproduce``.

Only :mod:`.record` is imported eagerly so that a notebook's ``from dexavatar.experiments import
record_metrics`` does not pull in papermill; the rest loads on first use.
"""
from __future__ import annotations

import importlib
from typing import Any

from .record import load_metrics, record_metrics, save_animation, save_figure, save_image, save_table, to_jsonable

_LAZY = {
    "load_params": "params",
    "notebook_parameters": "params",
    "check_params": "params",
    "NotebookParameter": "params",
    "run_notebook": "runner",
    "reproduce": "reproduction",
    "discover_notebooks": "runner",
    "resolve_notebook": "runner",
    "RunRecord": "runner",
    "ExperimentError": "runner",
    "UnknownNotebookError": "runner",
}

__all__ = ["load_metrics", "record_metrics", "save_animation", "save_figure", "save_image", "save_table",
           "to_jsonable", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
