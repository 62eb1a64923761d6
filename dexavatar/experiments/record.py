"""Recording a notebook's outputs: metrics, figures and tables (called from the notebooks).

Every function takes the notebook's ``results_dir`` parameter (the runner injects it as an
absolute path) and writes below it::

    results_dir/metrics.json          record_metrics (merged across calls)
    results_dir/figures/NAME.png      save_figure
    results_dir/tables/NAME.csv|.md   save_table

Only the standard library is imported at module load; numpy, torch, pandas and matplotlib
objects are recognised when passed in.
"""
from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dexavatar import paths
from dexavatar.io.jsonio import to_jsonable, write_json
from dexavatar.render import save_video

__all__ = [
    "METRICS_FILE",
    "to_jsonable",
    "write_json",
    "load_metrics",
    "record_metrics",
    "save_figure",
    "save_table",
    "markdown_table",
]

METRICS_FILE = "metrics.json"


_STAGING = re.compile(r"(?<=[/\\])\.([^/\\]+)\.staging-[^/\\]+")


def portable(value: Any) -> Any:
    """``value`` with absolute paths made machine-independent, for what is committed and compared
    across machines (metrics, tables): a path inside the repository becomes relative to its root
    (``results/checkpoints/x.pt``), one inside the home folder ``~/...``; mappings, lists and
    pandas objects are converted element by element; everything else is returned unchanged. A
    path inside a staging folder (``.NAME.staging-XXXX``, :mod:`dexavatar.staging`) names the folder
    ``NAME`` the run is swapped into."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if isinstance(value, str):
        if not os.path.isabs(value):
            return value
        # a run writes into its staging folder .NAME.staging-XXXX, swapped in as NAME on success:
        # name the folder the file ends in (the staging name is random and gone after the swap)
        value = _STAGING.sub(r"\1", value)
        p = Path(value)
        for root, prefix in ((paths.REPO_ROOT, ""), (Path.home(), "~/")):
            for r in (root, root.resolve()):
                if p.is_relative_to(r):
                    rel = p.relative_to(r).as_posix()
                    return prefix + rel if rel != "." else (prefix.rstrip("/") or ".")
        return value
    if isinstance(value, Mapping):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(portable(v) for v in value) if isinstance(value, list) else tuple(portable(v) for v in value)
    module = type(value).__module__ or ""
    if module.startswith("pandas") and hasattr(value, "map"):  # DataFrame / Series
        return value.map(portable)
    return value


def load_metrics(results_dir: str | Path) -> dict:
    """The metrics recorded in ``results_dir/metrics.json`` ({} if none)."""
    path = Path(results_dir) / METRICS_FILE
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def record_metrics(results_dir: str | Path, metrics: Mapping[str, Any] | None = None, /, **kw: Any) -> dict:
    """Merge metrics into ``results_dir/metrics.json`` and return everything recorded so far.

    ``record_metrics(results_dir, mpjpe=12.3, pa_mpjpe=8.1)`` or ``record_metrics(results_dir, {"mpjpe": 12.3})``
    (both forms may be combined). Top-level keys replace earlier values of the same name.
    """
    new: dict[str, Any] = {}
    if metrics is not None:
        if not isinstance(metrics, Mapping):
            raise TypeError(f"metrics must be a mapping of name: value, got {type(metrics).__name__}")
        new.update(metrics)
    new.update(kw)
    results_dir = Path(results_dir)
    data = load_metrics(results_dir)
    data.update(portable(to_jsonable(new)))
    write_json(results_dir / METRICS_FILE, data)
    return data


def _stem(name: str, suffixes: Sequence[str]) -> str:
    name = str(name)
    for suffix in suffixes:
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    if not name or "/" in name or "\\" in name or name in (".", ".."):
        raise ValueError(f"invalid output name {name!r} (a plain file name without folders is expected)")
    return name


def save_figure(fig: Any, results_dir: str | Path, name: str, dpi: int = 120, close: bool = False) -> Path:
    """Save a matplotlib figure as ``results_dir/figures/NAME.png`` and return that path."""
    path = Path(results_dir) / "figures" / f"{_stem(name, ['.png'])}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    if close:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path


def save_image(image: Any, results_dir: str | Path, name: str) -> Path:
    """Save an ``(H, W, 3|4) uint8`` image (e.g. a render) as ``results_dir/figures/NAME.png``."""
    import numpy as np
    from PIL import Image

    path = Path(results_dir) / "figures" / f"{_stem(name, ['.png'])}.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(path)
    return path


def save_animation(frames: Sequence[Any], results_dir: str | Path, name: str, fps: float = 8.0) -> Path:
    """Save frames (each ``(H, W, 3|4) uint8``) as ``results_dir/figures/NAME.gif`` (or .mp4)."""
    stem = _stem(name, [".gif", ".mp4"])
    suffix = ".mp4" if str(name).lower().endswith(".mp4") else ".gif"
    return save_video(frames, Path(results_dir) / "figures" / f"{stem}{suffix}", fps=fps)


def _cell(value: Any, float_format: str) -> str:
    if isinstance(value, float) or type(value).__name__.startswith("float"):
        try:
            f = float(value)
        except (TypeError, ValueError):
            return str(value)
        text = "nan" if math.isnan(f) else float_format.format(f)
    elif value is None:
        text = ""
    else:
        text = str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(rows: Sequence[Sequence[Any]], headers: Sequence[str], float_format: str = "{:.4g}") -> str:
    """A GitHub-style Markdown table (padded so it also reads well in a terminal)."""
    cells = [[_cell(h, float_format) for h in headers]] + [[_cell(v, float_format) for v in r] for r in rows]
    widths = [max(3, *(len(r[i]) for r in cells)) for i in range(len(headers))]
    numeric = [
        bool(rows) and all(isinstance(r[i], (int, float)) and not isinstance(r[i], bool) or r[i] is None for r in rows)
        for i in range(len(headers))
    ]

    def line(r: Sequence[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if num else c.ljust(w) for c, w, num in zip(r, widths, numeric)) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if num else ("-" * (w + 2)) for w, num in zip(widths, numeric)) + "|"
    return "\n".join([line(cells[0]), rule, *(line(r) for r in cells[1:])]) + "\n"


def save_table(df: Any, results_dir: str | Path, name: str, index: bool = False, float_format: str = "{:.4g}") -> tuple[Path, Path]:
    """Write a pandas DataFrame as ``results_dir/tables/NAME.csv`` (full precision) and ``NAME.md``.

    Returns ``(csv_path, md_path)``. The Markdown is produced by :func:`markdown_table`, so it does
    not depend on the optional ``tabulate`` package.
    """
    stem = _stem(name, [".csv", ".md"])
    folder = Path(results_dir) / "tables"
    folder.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = folder / f"{stem}.csv", folder / f"{stem}.md"
    df = portable(df)
    df.to_csv(csv_path, index=index)
    frame = df.reset_index() if index else df
    rows = [[_native(v) for v in row] for row in frame.itertuples(index=False, name=None)]
    md_path.write_text(markdown_table(rows, [str(c) for c in frame.columns], float_format), encoding="utf-8")
    return csv_path, md_path


def _native(value: Any) -> Any:
    if type(value).__module__.startswith("numpy") and hasattr(value, "item"):
        try:
            return value.item()
        except (TypeError, ValueError):
            return value
    return value
