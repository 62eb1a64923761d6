"""Shared private helpers of the motion formats: npz / pickle reading with clear errors, array
and scalar checks, and the npz ``meta`` / ``frame_data`` keys (the meta JSON). Imported by the
format modules (and the ``load_motion`` dispatcher) only."""

from __future__ import annotations

import json
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from dexavatar.io.motion.sequence import _check_finite, _to_numpy
from dexavatar.safe_pickle import UnsafePickleError, load_pickle, npz_object_array

_META_JSON_KEY = "dexavatar_meta_json"
_META_PREFIX = "meta__"
_FRAME_PREFIX = "frame__"


def _require_file(path: Path) -> None:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such motion file.")
    if not path.is_file():
        raise ValueError(f"{path}: is not a file (a folder?); expected a motion file.")


def _require_zip(path: Path) -> None:
    """A file that is not a zip (nor a .npy) is not an .npz: np.load would read it as a pickle and
    advise loading it "unsafely"."""
    if not path.is_file():
        return  # np.load names the missing file
    with open(path, "rb") as f:
        is_npy = f.read(6) == b"\x93NUMPY"
    if not is_npy and not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: cannot read as .npz (not a zip archive of arrays).")


def _npz_keys(path: Path) -> set[str]:
    _require_zip(path)
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: cannot read as .npz ({type(exc).__name__}: {exc}).") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):  # a .npy renamed .npz
        raise ValueError(f"{path}: is a single .npy array, not an .npz archive of named arrays.")
    with loaded:
        return set(loaded.files)


def _read_npz(path: Path, allow_pickle: bool) -> dict[str, np.ndarray]:
    """Every array of the npz; with ``allow_pickle``, arrays of Python objects are read with the
    kit's allow-list (:func:`dexavatar.safe_pickle.load_npz`), never with numpy's unpickler."""
    _require_file(path)
    _require_zip(path)
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: cannot read as .npz ({type(exc).__name__}: {exc}).") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: is a single .npy array, not an .npz archive of named arrays.")
    out = {}
    with loaded:
        for key in loaded.files:
            try:
                out[key] = loaded[key]
            except ValueError as exc:  # object arrays without allow_pickle
                if not allow_pickle:
                    raise ValueError(
                        f"{path}: key {key!r} holds Python objects ({exc}); pass allow_pickle=True "
                        "if you trust the file."
                    ) from None
                try:
                    out[key] = npz_object_array(path, key)
                except UnsafePickleError:
                    raise
                except (OSError, ValueError, zipfile.BadZipFile, EOFError, pickle.UnpicklingError) as exc2:
                    raise ValueError(f"{path}: key {key!r} is unreadable ({type(exc2).__name__}: {exc2}).") from None
            except (OSError, zipfile.BadZipFile, EOFError) as exc:
                raise ValueError(f"{path}: key {key!r} is unreadable ({type(exc).__name__}: {exc}).") from None
    return out


def _read_pickle(path: Path):
    """The object in a SignAvatars-style pickle, read with the kit's allow-list
    (:func:`dexavatar.safe_pickle.load_pickle`: plain data, numpy arrays, torch tensors, joblib
    files); a torch-format file (``torch.save``) is read with ``torch.load(weights_only=True)``."""
    _require_file(path)
    try:
        return load_pickle(path, encoding="latin1")
    except UnsafePickleError:
        raise
    except ValueError as exc:  # joblib missing or unreadable, as worded by load_pickle
        raise ValueError(str(exc)) from None
    except Exception as exc:  # noqa: BLE001 - pickle raises many types; try torch's format next
        try:
            return torch.load(path, map_location="cpu", weights_only=True)
        except Exception:  # noqa: BLE001
            raise ValueError(
                f"{path}: cannot read as a pickle ({type(exc).__name__}: {exc}); expected a "
                "SignAvatars .pkl (a dict with 'smplx' (N, 182))."
            ) from None


def _array(data: Mapping, key: str, path: Path, width: int | None = None, ndim: int | None = None) -> np.ndarray:
    if key not in data:
        raise ValueError(f"{path}: missing key {key!r}; found keys {sorted(data)}.")
    raw = data[key]
    try:
        a = np.asarray(raw, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {key!r} is not numeric (dtype {getattr(raw, 'dtype', type(raw))}).") from None
    if width is not None:
        ndim = 2
    if ndim is not None and a.ndim != ndim:
        want = f"(T, {width})" if width is not None else f"{ndim} dimensions"
        raise ValueError(f"{path}: {key!r} has shape {a.shape}; expected {want}.")
    if width is not None and a.shape[1] != width:
        raise ValueError(f"{path}: {key!r} has shape {a.shape}; expected (T, {width}).")
    _check_finite(a, str(path), repr(key), columns=a.ndim == 2)
    return a


def _scalar(value, path: Path, key: str) -> float:
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {key!r} is {value!r}; expected a number (frames per second).") from None
    if a.size != 1 or not np.isfinite(a[0]) or a[0] <= 0:
        raise ValueError(f"{path}: {key!r} is {value!r}; expected one positive number (frames per second).")
    return float(a[0])


def _str_value(value, path: Path, key: str) -> str | None:
    if value is None:
        return None
    v = value.item() if isinstance(value, np.ndarray) and value.size == 1 else value
    if isinstance(v, bytes):
        v = v.decode("utf-8", errors="replace")
    if not isinstance(v, str):
        raise ValueError(f"{path}: {key!r} is {value!r}; expected a string.")
    return v.strip() or None


def _meta_value(value):
    value = _to_numpy(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.item()
    return value


def _meta_from_npz(data: Mapping[str, np.ndarray], used: set[str]) -> dict:
    meta: dict = {}
    if _META_JSON_KEY in data:
        try:
            meta.update(json.loads(str(data[_META_JSON_KEY])))
        except json.JSONDecodeError:
            meta[_META_JSON_KEY] = str(data[_META_JSON_KEY])
    for key, value in data.items():
        if key in used or key == _META_JSON_KEY or key.startswith(_FRAME_PREFIX):
            continue
        name = key[len(_META_PREFIX) :] if key.startswith(_META_PREFIX) else key
        meta[name] = _meta_value(value)
    return meta


def _frame_data_from_npz(data: Mapping[str, np.ndarray]) -> dict:
    return {k[len(_FRAME_PREFIX) :]: v for k, v in data.items() if k.startswith(_FRAME_PREFIX)}


def _write_npz(path: Path, arrays: dict, meta: dict, frame_data: dict) -> None:
    out = dict(arrays)
    plain = {}
    for key, value in meta.items():
        value = _to_numpy(value)
        if isinstance(value, np.ndarray):
            out[_META_PREFIX + str(key)] = value
        else:
            plain[str(key)] = value
    if plain:
        try:
            out[_META_JSON_KEY] = np.array(json.dumps(plain, default=_json_default))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{path}: meta entries {sorted(plain)} cannot be written ({exc}); use JSON-"
                "serialisable values or numpy arrays."
            ) from None
    for key, value in frame_data.items():
        out[_FRAME_PREFIX + str(key)] = np.asarray(value)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:  # a file handle: numpy would otherwise append ".npz"
        np.savez(fh, **out)


# not dexavatar.io.jsonio.to_jsonable: that one stringifies what it does not know, and a motion
# file's meta must round-trip, so an unserialisable entry is refused (the ValueError above)
def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, (set, tuple)):
        return list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")
