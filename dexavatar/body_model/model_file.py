"""Finding, validating and reading an SMPL-X-format model file (the licensed one or the open one).

Which model the kit uses, in order of precedence:
1. an explicit path (a parameter file's ``body_model.path``),
2. ``$DEXAVATAR_SMPLX_MODEL``,
3. the open model built by ``dexavatar build-model`` (built on first use if missing).
"""

from __future__ import annotations

import functools
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dexavatar import paths
from dexavatar.body_model.open_model import build_open_model, open_model_path
from dexavatar.body_model.skeleton import NUM_JOINTS, PARENTS

__all__ = ["ModelArrays", "resolve_model_path", "read_model_file", "smplx_hands_mean", "SMPLX_SOURCE"]

SMPLX_SOURCE = (
    "the official SMPL-X model (SMPLX_NEUTRAL.npz, SMPL-X v1.1) from https://smpl-x.is.tue.mpg.de "
    "(free registration, non-commercial licence)"
)
REQUIRED_KEYS = ("v_template", "f", "shapedirs", "J_regressor", "kintree_table", "weights")
SMPLX_NUM_VERTICES = 10475


@dataclass(frozen=True)
class ModelArrays:
    """The arrays of an SMPL-X-format model, validated. V vertices, F faces.

    v_template (V, 3), faces (F, 3) int64, shapedirs (V, 3, Nb), exprdirs (V, 3, Ne),
    posedirs (V, 3, 486) or None when all zero, J_regressor (55, V), weights (V, 55),
    parents (55,), landmarks: name -> vertex id (``smplx.vertex_ids`` keys).
    """

    path: Path
    kind: str  # "smplx" (licensed file) or "open"
    v_template: np.ndarray
    faces: np.ndarray
    shapedirs: np.ndarray
    exprdirs: np.ndarray
    posedirs: np.ndarray | None
    J_regressor: np.ndarray
    weights: np.ndarray
    parents: np.ndarray
    landmarks: dict[str, int]
    metadata: dict = field(default_factory=dict)


def resolve_model_path(path: str | Path | None = None, build: bool = True) -> tuple[Path, str]:
    """The model file to use and its kind (``"smplx"`` or ``"open"``); see the module doc."""
    if path in (None, "", "open"):
        path = paths.smplx_model_from_env()
    if path is None:
        default = open_model_path()
        if not default.exists() and build:
            default = build_open_model()
        return default, "open"
    path = Path(path).expanduser()
    if path.is_dir():
        candidate = path / "SMPLX_NEUTRAL.npz"
        if not candidate.exists():
            raise FileNotFoundError(
                f"SMPL-X model folder {path} has no SMPLX_NEUTRAL.npz; expected {SMPLX_SOURCE}. "
                "Point body_model.path (or $DEXAVATAR_SMPLX_MODEL) at the .npz file itself."
            )
        path = candidate
    kind = "open" if path.with_suffix(".json").exists() and _is_open_sidecar(path.with_suffix(".json")) else "smplx"
    return path, kind


def _is_open_sidecar(meta: Path) -> bool:
    try:
        return "recipe_version" in json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError):
        return False


def read_model_file(path: str | Path | None = None) -> ModelArrays:
    """Read and validate a model file (see :func:`resolve_model_path` for ``None``).

    Every array is checked for its shape (against the vertex count and the 55 joints) and every
    float array for NaN / inf. Raises FileNotFoundError / ValueError naming the file, the key,
    what was expected and where the file comes from.
    """
    resolved, kind = resolve_model_path(path)
    stat = resolved.stat() if resolved.exists() else None
    return _read_cached(str(resolved), kind, stat.st_mtime_ns if stat else 0)


@functools.lru_cache(maxsize=4)
def _read_cached(path_str: str, kind: str, _mtime: int) -> ModelArrays:
    path = Path(path_str)
    if not path.exists():
        raise FileNotFoundError(
            f"SMPL-X model file {path} does not exist. Expected {SMPLX_SOURCE}; "
            "or leave body_model.path empty (and $DEXAVATAR_SMPLX_MODEL unset) to use the open "
            "model built by `dexavatar build-model`."
        )
    if path.suffix == ".pkl":
        raise ValueError(
            f"{path}: the kit reads the .npz release of SMPL-X; download SMPLX_NEUTRAL.npz "
            f"({SMPLX_SOURCE}) instead of the .pkl."
        )
    if path.is_file() and not zipfile.is_zipfile(path):
        # np.load reads a non-zip file as a pickle and would advise loading it "unsafely"
        raise ValueError(f"{path} is not a readable .npz file (not a zip archive of arrays); expected {SMPLX_SOURCE}.")
    try:
        data = np.load(path, allow_pickle=False)
        arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable file gets the same clear message
        raise ValueError(f"{path} is not a readable .npz file ({exc}); expected {SMPLX_SOURCE}.") from exc
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise ValueError(
            f"{path} is not an SMPL-X model: keys {missing} are missing (found {sorted(arrays)}); "
            f"expected {SMPLX_SOURCE}."
        )
    arr_v = arrays["v_template"]
    if arr_v.ndim != 2 or arr_v.shape[1:] != (3,) or arr_v.shape[0] < 1:
        raise ValueError(f"{path}: v_template has shape {arr_v.shape}, expected (N, 3) for an SMPL-X model.")
    v = np.asarray(arr_v, dtype=np.float64)
    nV = v.shape[0]

    def check(key, shape, integer=False):
        a = arrays[key]
        ok = a.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, a.shape))
        if not ok:
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            raise ValueError(
                f"{path}: {key} has shape {a.shape}, expected {want} for an SMPL-X model with {nV} vertices."
            )
        if integer and not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{path}: {key} has dtype {a.dtype}, expected integers.")
        if not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
            raise ValueError(f"{path}: {key} has dtype {a.dtype}, expected numbers.")

    check("v_template", (None, 3))
    check("f", (None, 3), integer=True)
    check("shapedirs", (nV, 3, None))
    check("J_regressor", (NUM_JOINTS, nV))
    check("weights", (nV, NUM_JOINTS))
    check("kintree_table", (2, NUM_JOINTS), integer=True)
    n_pose = 9 * (NUM_JOINTS - 1)
    if "posedirs" in arrays:
        check("posedirs", (nV, 3, n_pose))
    optional = {
        "hands_componentsl": (None, 45),
        "hands_componentsr": (None, 45),
        "hands_meanl": (45,),
        "hands_meanr": (45,),
        "lmk_bary_coords": (None, 3),
    }
    for key, shape in optional.items():
        if key in arrays:
            check(key, shape)
    for key, a in arrays.items():  # every float array of the file, used or not, must be finite
        if np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a)):
            bad = int(a.size - np.count_nonzero(np.isfinite(a)))
            raise ValueError(
                f"{path}: {key} contains NaN or infinite values ({bad} of {a.size}); the file is "
                f"damaged: download or build it again."
            )
    parents = np.asarray(arrays["kintree_table"][0]).astype(np.int64)
    parents[0] = -1  # the official file stores 2**32 - 1 for the root
    if parents.tolist() != PARENTS:
        raise ValueError(f"{path}: the kinematic tree (kintree_table) differs from SMPL-X's 55-joint tree.")
    faces = np.asarray(arrays["f"]).astype(np.int64)
    if faces.min() < 0 or faces.max() >= nV:
        raise ValueError(f"{path}: face indices outside [0, {nV}).")

    shapedirs = np.asarray(arrays["shapedirs"], dtype=np.float64)
    # smplx's layout rule: 300 shape + 100 expression columns, or 10 + 10 in smaller files
    n_shape = 300 if shapedirs.shape[-1] >= 400 else min(10, shapedirs.shape[-1])
    exprdirs = shapedirs[..., n_shape : n_shape + (100 if n_shape == 300 else 10)]
    shapedirs = shapedirs[..., :n_shape]
    posedirs = arrays.get("posedirs")
    if posedirs is not None:
        posedirs = np.asarray(posedirs, dtype=np.float64)
        if not np.any(posedirs):
            posedirs = None

    metadata: dict = {}
    if kind == "open":
        metadata = json.loads(path.with_suffix(".json").read_text())
        landmarks = {k: int(i) for k, i in metadata["landmarks"].items()}
    elif nV == SMPLX_NUM_VERTICES:
        from smplx.vertex_ids import vertex_ids

        landmarks = {k: int(i) for k, i in vertex_ids["smplx"].items()}
    else:
        raise ValueError(
            f"{path}: {nV} vertices is neither the SMPL-X topology ({SMPLX_NUM_VERTICES}) nor an open "
            "model built by the kit (no metadata .json beside it); landmark vertices are unknown."
        )
    return ModelArrays(
        path=path,
        kind=kind,
        v_template=v,
        faces=faces,
        shapedirs=shapedirs,
        exprdirs=exprdirs,
        posedirs=posedirs,
        J_regressor=np.asarray(arrays["J_regressor"], dtype=np.float64),
        weights=np.asarray(arrays["weights"], dtype=np.float64),
        parents=parents,
        landmarks=landmarks,
        metadata=metadata,
    )


def smplx_hands_mean(model_path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(hands_meanl, hands_meanr)`` (45,) each, from an SMPL-X model ``.npz`` (licensed file).

    The open model's means are zero. Pass the result as ``hands_mean=`` to the SignAvatars
    loader / writer to convert between mean-relative and flat-hand poses.
    """
    model_path = Path(model_path)
    if not model_path.is_file():
        raise FileNotFoundError(f"{model_path}: no such SMPL-X model file.")
    try:
        with np.load(model_path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in ("hands_meanl", "hands_meanr") if k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{model_path}: cannot read as an SMPL-X model .npz ({type(exc).__name__}: {exc}).") from None
    missing = [k for k in ("hands_meanl", "hands_meanr") if k not in data]
    if missing:
        raise ValueError(
            f"{model_path}: no {missing} in the model file; expected an SMPL-X model .npz "
            "with 'hands_meanl' and 'hands_meanr' (45,) each."
        )
    out = []
    for k in ("hands_meanl", "hands_meanr"):
        v = np.asarray(data[k], np.float32).reshape(-1)
        if v.shape != (45,):
            raise ValueError(f"{model_path}: {k!r} has {v.size} values; expected 45.")
        out.append(v)
    return out[0], out[1]
