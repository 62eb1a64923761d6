"""Reading pickles without running their code: every pickle the kit reads goes through here.

A pickle names the functions and classes that rebuild its objects, and the standard unpickler
imports and calls whatever it names (``os.system`` included), so a downloaded data file could
run anything. :func:`load_pickle` admits only what the kit's data formats hold:

- Python's plain data: dict, list, tuple, set, frozenset, str, bytes, bytearray, int, float,
  complex, bool, None, ``collections.OrderedDict``;
- numpy arrays, dtypes and scalars (the reconstruct functions of numpy 1 and 2);
- ``scipy.sparse`` CSC / CSR matrices (SMPL-X / MANO pickles hold the joint regressor as one);
- torch tensors pickled with the plain pickle module (SignAvatars-style files written from
  torch): the tensor rebuild functions of ``torch._utils`` and a storage reader that uses
  ``torch.load(..., weights_only=True)``; torch is imported only when a file holds a tensor;
- joblib's array wrapper (SignAvatars' files are written by ``joblib.dump``), read through
  joblib's own unpickler with the same allow-list.

Anything else (``os.system``, ``builtins.eval``, an arbitrary class) is refused before it is
imported: :class:`UnsafePickleError`, a ``ValueError`` naming the refused ``module.name`` and
the file. ``chumpy`` objects (the licensed SMPL-X ``.pkl`` model) are refused with a pointer
to the model's ``.npz``. numpy and the standard library only at module level (a foundation
module: the body model and the io layers use it).
"""
from __future__ import annotations

import importlib
import io
import pickle
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["UnsafePickleError", "load_pickle", "loads_pickle", "load_npz", "npz_object_array"]


class UnsafePickleError(ValueError):
    """The pickle names a function or class outside the allow-list; nothing of it was run."""


def _torch_storage(data: bytes):
    """Stand-in for ``torch.storage._load_from_bytes`` (which calls ``torch.load`` with
    ``weights_only=False``): the same storage, read by torch's restricted loader."""
    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TypedStorage deprecation: the storage is rebuilt into a tensor at once
        return torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)


#: ``(module, name)`` a pickle may name -> where the object is taken from: ``"module:name"``
#: candidates tried in order (numpy 1 / 2 and scipy's old / new module names), or a callable
#: used in its place.
_ALLOWED: dict[tuple[str, str], tuple[str, ...] | Callable[..., Any]] = {
    **{("builtins", n): (f"builtins:{n}",) for n in
       ("dict", "list", "tuple", "set", "frozenset", "str", "bytes", "bytearray", "int", "float", "complex",
        "bool", "object")},
    ("_codecs", "encode"): ("_codecs:encode",),  # bytes in protocol 0-2 pickles
    ("copyreg", "_reconstructor"): ("copyreg:_reconstructor",),  # objects in protocol 0-1 pickles
    ("copy_reg", "_reconstructor"): ("copyreg:_reconstructor",),
    ("collections", "OrderedDict"): ("collections:OrderedDict",),
}
_ALLOWED.update({("__builtin__", n): t for (m, n), t in list(_ALLOWED.items()) if m == "builtins"})  # protocol 0-2
for _mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
    for _name in ("_reconstruct", "scalar"):
        _ALLOWED[(_mod, _name)] = (f"numpy._core.multiarray:{_name}", f"numpy.core.multiarray:{_name}")
for _mod in ("numpy.core.numeric", "numpy._core.numeric"):
    _ALLOWED[(_mod, "_frombuffer")] = ("numpy._core.numeric:_frombuffer", "numpy.core.numeric:_frombuffer")
_ALLOWED[("numpy", "ndarray")] = ("numpy:ndarray",)
_ALLOWED[("numpy", "dtype")] = ("numpy:dtype",)
for _kind in ("csc", "csr"):
    for _cls in (f"{_kind}_matrix", f"{_kind}_array"):
        for _mod in (f"scipy.sparse.{_kind}", f"scipy.sparse._{_kind}", "scipy.sparse"):
            _ALLOWED[(_mod, _cls)] = (f"scipy.sparse:{_cls}",)
_ALLOWED[("torch._utils", "_rebuild_tensor_v2")] = ("torch._utils:_rebuild_tensor_v2",)
_ALLOWED[("torch._utils", "_rebuild_parameter")] = ("torch._utils:_rebuild_parameter",)
_ALLOWED[("torch.storage", "_load_from_bytes")] = _torch_storage
_JOBLIB_WRAPPER = ("joblib.numpy_pickle", "NumpyArrayWrapper")
#: how the compressed files of ``joblib.dump`` begin (zlib, gzip, bz2, xz, lzma, lz4)
_COMPRESSED = (b"x", b"\x1f\x8b", b"BZh", b"\xfd7zXZ", b"\x5d\x00\x00", b"\x04\x22\x4d\x18")


class _JoblibFile(Exception):
    """Raised inside the plain unpickler when the file turns out to be a joblib pickle."""


def _refuse(module: str, name: str, source: str) -> UnsafePickleError:
    if module.split(".")[0] == "chumpy":
        return UnsafePickleError(
            f"{source}: holds chumpy objects ({module}.{name}), as the licensed SMPL-X / MANO .pkl models do; the "
            "kit does not unpickle them (a pickle can run code when read). Use the model's .npz instead "
            "(SMPLX_NEUTRAL.npz from the same SMPL-X download)")
    return UnsafePickleError(
        f"{source}: refused to unpickle {module}.{name} (nothing of the file was run); a pickle can run code when "
        "read, so the kit admits only numpy arrays, numbers, strings, lists, dicts, scipy sparse matrices and "
        "torch tensors. If the file is yours, save it again with plain arrays (np.savez); otherwise do not use it")


def _resolve(module: str, name: str, source: str):
    target = _ALLOWED.get((module, name))
    if target is None:
        raise _refuse(module, name, source)
    if not isinstance(target, tuple):  # a reconstructor of the kit's own
        return target
    for candidate in target:
        mod, _, attr = candidate.partition(":")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # numpy.core in numpy 2
                return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError):
            continue
    raise UnsafePickleError(f"{source}: needs {module}.{name}, which cannot be imported here "
                            f"(install {module.split('.')[0]} to read this file)")


class _Unpickler(pickle.Unpickler):
    def __init__(self, fh, source: str, encoding: str):
        super().__init__(fh, encoding=encoding)
        self._source = source

    def find_class(self, module, name):
        if (module, name) == _JOBLIB_WRAPPER:
            raise _JoblibFile
        return _resolve(module, name, self._source)


def loads_pickle(data: bytes, source: str = "pickle", encoding: str = "ASCII"):
    """Unpickle ``data`` (bytes) with the allow-list; ``source`` names it in errors."""
    try:
        return _Unpickler(io.BytesIO(data), source, encoding).load()
    except _JoblibFile:
        raise UnsafePickleError(f"{source}: is a joblib pickle; read it from its file (load_pickle)") from None


def load_pickle(path, encoding: str = "ASCII"):
    """The object pickled in the file ``path``, admitting only the data types listed in the module
    docstring. ``encoding``: how Python 2 strings are decoded (``"latin1"`` for Python 2 numpy
    pickles such as the SMPL-X / MANO files).

    Raises
    ------
    UnsafePickleError
        (a ValueError) the file names anything else: the message names ``module.name`` and the file.
    pickle.UnpicklingError, EOFError, ...
        the file is not a pickle (what ``pickle.load`` raises); callers word these for their format.
    """
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(6)
    if head.startswith(_COMPRESSED):  # joblib.dump(..., compress=...): joblib decompresses
        return _load_joblib(path)
    try:
        with open(path, "rb") as fh:
            return _Unpickler(fh, str(path), encoding).load()
    except _JoblibFile:
        return _load_joblib(path)


def _load_joblib(path: Path):
    """A ``joblib.dump`` file through joblib's unpickler with :func:`find_class` restricted; its
    arrays of Python objects are nested pickles, which joblib reads through the same hook."""
    try:
        from joblib import numpy_pickle as jnp
    except ImportError:
        raise ValueError(f"{path}: was written by joblib (as SignAvatars' files are); install joblib to read "
                         "it") from None
    validate = getattr(jnp, "_validate_fileobject_and_memmap", None)
    base = getattr(jnp, "NumpyUnpickler", None)
    if validate is None or base is None:
        raise ValueError(f"{path}: was written by joblib, and this joblib version ({getattr(jnp, '__version__', '?')}) "
                         "lacks the reader the kit restricts; install joblib 1.4 or newer")
    source = str(path)

    class _Restricted(base):  # type: ignore[misc, valid-type]  # joblib's class, found at run time
        def find_class(self, module, name):
            if (module, name) == _JOBLIB_WRAPPER:
                return jnp.NumpyArrayWrapper
            return _resolve(module, name, source)

    with open(path, "rb") as f, validate(f, str(path), None) as (fobj, _):
        if isinstance(fobj, str):  # joblib < 0.10: arrays in companion files, read by an unrestricted loader
            raise UnsafePickleError(f"{path}: is a joblib < 0.10 pickle (arrays in companion files), which the kit "
                                    "does not read; save it again with a current joblib or as .npz")
        return _Restricted(str(path), fobj, True).load()


def load_npz(path, allow_objects: bool = False) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` archive ``path`` as ``{key: array}``. With ``allow_objects``,
    arrays of Python objects (stored as pickles inside the archive) are read with the
    allow-list instead of numpy's unrestricted unpickler; without it they raise the ``ValueError``
    ``np.load`` gives (its message says ``allow_pickle``)."""
    path = Path(path)
    out = {}
    with np.load(path, allow_pickle=False) as z:
        for key in z.files:
            try:
                out[key] = z[key]
            except ValueError:
                if not allow_objects:
                    raise
                out[key] = npz_object_array(path, key)
    return out


def npz_object_array(path: Path, key: str) -> np.ndarray:
    """An object array of an npz: the ``.npy`` header (magic, version, header length, header),
    then the array pickled."""
    with zipfile.ZipFile(path) as zf, zf.open(key + ".npy") as fh:
        raw = fh.read()
    major = raw[6] if len(raw) > 7 else 0
    width = 2 if major == 1 else 4
    start = 8 + width + int.from_bytes(raw[8:8 + width], "little")
    obj = loads_pickle(raw[start:], source=f"{path} (key {key!r})")
    return np.asarray(obj)
