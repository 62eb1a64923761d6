"""The kit's one JSON helper: every JSON file it writes goes through :func:`write_json` (or
:func:`dumps_json` for a string), every JSON file it reads through :func:`read_json`.

numpy / torch / pandas values, paths, dates and dataclasses become plain JSON; NaN and infinities
become ``null`` (JSON has no NaN), so every file the kit writes is strict JSON that any tool reads.
Only the standard library is imported; numpy, torch and pandas objects are recognised by their
module when passed in.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["to_jsonable", "dumps_json", "write_json", "read_json"]


def _float(x: float) -> float | None:
    return x if math.isfinite(x) else None  # NaN / ±inf are not JSON


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` to plain JSON types: numpy / torch scalars and arrays to numbers and lists,
    NaN and infinities to None, paths and dates to strings, tuples and sets to lists, dataclasses
    to mappings of their fields."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _float(float(obj))
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return [to_jsonable(v) for v in sorted(obj, key=repr)]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, (_dt.datetime, _dt.date, _dt.time)):
        return obj.isoformat()
    module = type(obj).__module__ or ""
    if module.startswith("torch"):
        if hasattr(obj, "detach"):  # tensor
            obj = obj.detach().cpu()
            return to_jsonable(obj.item() if obj.numel() == 1 and obj.dim() == 0 else obj.tolist())
    if module.startswith("numpy"):
        if hasattr(obj, "tolist"):  # ndarray and numpy scalars
            return to_jsonable(obj.tolist())
    if module.startswith("pandas"):
        if hasattr(obj, "to_dict"):
            return to_jsonable(obj.to_dict())
        if hasattr(obj, "isoformat"):
            return obj.isoformat()
    if hasattr(obj, "item") and callable(obj.item):  # other array-likes with a scalar view
        try:
            return to_jsonable(obj.item())
        except (TypeError, ValueError):
            pass
    if hasattr(obj, "tolist") and callable(obj.tolist):
        return to_jsonable(obj.tolist())
    if isinstance(obj, complex):
        return {"real": _float(obj.real), "imag": _float(obj.imag)}
    return str(obj)


def dumps_json(data: Any, indent: int | None = None, **dumps) -> str:
    """``data`` made JSON-safe (:func:`to_jsonable`) as a strict JSON string."""
    return json.dumps(to_jsonable(data), indent=indent, allow_nan=False, **dumps)


def write_json(path: str | Path, data: Any, indent: int | None = 2, **dumps) -> Path:
    """Write ``data`` (made JSON-safe by :func:`to_jsonable`) to ``path`` atomically (a temporary
    file beside it, then renamed), ``indent`` spaces a level; ``dumps``: more :func:`json.dumps` options."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = dumps_json(data, indent=indent, **dumps) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_json(path: str | Path, error: type[Exception] = ValueError, what: str = "JSON file") -> Any:
    """The content of a JSON file; a missing, unreadable or malformed file raises ``error`` with a
    message that names the path and the problem. NaN / Infinity literals are accepted (MMPose
    writes them)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such {what}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read ({e})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{path}: not valid JSON ({e})") from None
