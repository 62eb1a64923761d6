"""Vertex regions of the evaluation protocol (docs/conventions.md, "Evaluation protocol") for any SMPL-X-format model.

FBody (all vertices), UBody (above the pelvis), UBody(-H) (minus the head), UBody(-F) (minus
the face), head, face, LHand, RHand. Derived from the rest (T-pose) geometry and the skinning
weights, so the licensed SMPL-X and the open model both work; for the licensed SMPL-X the
official MANO vertex ids (``MANO_SMPLX_vertex_ids.pkl``) and the part segmentation
(``smplx_vert_segmentation.json``) are used instead when given.

Definitions (rest pose, model frame x left / y up / z forward):
- LHand / RHand: vertices of the arm beyond the plane through the wrist joint normal to the
  wrist -> middle-finger-base direction (the whole hand, nothing of the forearm).
- head: vertices skinned mostly to the head, jaw or eyes.
- face: head vertices in front of the ears and below the brow line.
- UBody: vertices above the pelvis joint's height.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np

from dexavatar.body_model.skeleton import joint_index
from dexavatar.safe_pickle import UnsafePickleError, load_pickle

__all__ = ["REGION_NAMES", "vertex_regions", "region_labels"]

REGION_NAMES = ("FBody", "UBody", "UBody(-H)", "UBody(-F)", "head", "face", "LHand", "RHand")

_ARM = {
    "L": [joint_index(n) for n in ("left_shoulder", "left_elbow", "left_wrist")] + list(range(25, 40)),
    "R": [joint_index(n) for n in ("right_shoulder", "right_elbow", "right_wrist")] + list(range(40, 55)),
}
_HEAD = [joint_index(n) for n in ("head", "jaw", "left_eye", "right_eye")]


def vertex_regions(
    model, hand_vertex_file: str | Path | None = None, part_segmentation_file: str | Path | None = None
) -> dict[str, np.ndarray]:
    """Boolean vertex masks (V,) per region name of :data:`REGION_NAMES`.

    ``model``: a :class:`~dexavatar.body_model.layer.BodyModel` or
    :class:`~dexavatar.body_model.model_file.ModelArrays`.
    """
    v = _np(model.v_template)  # (V, 3)
    W = _np(model.lbs_weights if hasattr(model, "lbs_weights") else model.weights)  # (V, 55)
    J = _np(model.J_regressor) @ v  # (55, 3)
    nV = v.shape[0]
    dom = W.argmax(1)

    hands = {}
    for side, wrist, middle in (("L", "left_wrist", "left_middle1"), ("R", "right_wrist", "right_middle1")):
        jw, jm = J[joint_index(wrist)], J[joint_index(middle)]
        axis = (jm - jw) / np.linalg.norm(jm - jw)
        arm = W[:, _ARM[side]].sum(1) > 0.5
        hands[side] = arm & ((v - jw) @ axis >= 0.0)
    if hand_vertex_file is not None:
        hands = _read_hand_ids(hand_vertex_file, nV)

    head = np.isin(dom, _HEAD)
    if part_segmentation_file is not None:
        head = _read_head_segmentation(part_segmentation_file, nV)

    eye_y = 0.5 * (J[joint_index("left_eye"), 1] + J[joint_index("right_eye"), 1])
    lm = getattr(model, "landmarks", {}) or {}
    if "lear" in lm and "rear" in lm:
        ear_z = 0.5 * (v[lm["lear"], 2] + v[lm["rear"], 2])
    else:
        ear_z = J[joint_index("head"), 2]
    face = head & (v[:, 2] > ear_z + 0.015) & (v[:, 1] < eye_y + 0.045)

    ubody = v[:, 1] > J[joint_index("pelvis"), 1]
    return {
        "FBody": np.ones(nV, dtype=bool),
        "UBody": ubody,
        "UBody(-H)": ubody & ~head,
        "UBody(-F)": ubody & ~face,
        "head": head,
        "face": face,
        "LHand": hands["L"],
        "RHand": hands["R"],
    }


def region_labels(regions: dict[str, np.ndarray]) -> tuple[np.ndarray, list[str]]:
    """One label per vertex for colouring: (V,) int and the label names.

    Order of precedence: face, head (rest of it), LHand, RHand, upper body, lower body.
    """
    names = ["lower body", "upper body", "LHand", "RHand", "head", "face"]
    lab = np.zeros(len(regions["FBody"]), dtype=np.int64)
    lab[regions["UBody"]] = 1
    lab[regions["LHand"]] = 2
    lab[regions["RHand"]] = 3
    lab[regions["head"]] = 4
    lab[regions["face"]] = 5
    return lab, names


def _np(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def _read_hand_ids(path: str | Path, n_vertices: int) -> dict[str, np.ndarray]:
    """Official ``MANO_SMPLX_vertex_ids.pkl`` (keys left_hand / right_hand, 778 ids each)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"hand vertex file {path} does not exist; expected MANO_SMPLX_vertex_ids.pkl from the "
            "SMPL-X download page (model correspondences)."
        )
    try:
        if path.suffix == ".json":
            data = json.loads(path.read_text())
        else:
            data = load_pickle(path, encoding="latin1")  # numpy arrays and dicts only: a pickle can run code
        ids = {"L": np.asarray(data["left_hand"], dtype=np.int64), "R": np.asarray(data["right_hand"], dtype=np.int64)}
    except UnsafePickleError:
        raise
    except (KeyError, pickle.UnpicklingError, EOFError, json.JSONDecodeError, TypeError) as exc:
        raise ValueError(f"{path}: expected a mapping with 'left_hand' and 'right_hand' vertex ids ({exc}).") from exc
    out = {}
    for side, idx in ids.items():
        if idx.min() < 0 or idx.max() >= n_vertices:
            raise ValueError(f"{path}: hand vertex ids outside [0, {n_vertices}) - is it for another model?")
        mask = np.zeros(n_vertices, dtype=bool)
        mask[idx] = True
        out[side] = mask
    return out


def _read_head_segmentation(path: str | Path, n_vertices: int) -> np.ndarray:
    """Head from the SMPL-X part segmentation json (parts head, eyeballs, leftEye, rightEye)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(
            f"part segmentation file {path} does not exist (expected smplx_vert_segmentation.json)."
        )
    data = json.loads(path.read_text())
    parts = [p for p in ("head", "eyeballs", "leftEye", "rightEye") if p in data]
    if "head" not in parts:
        raise ValueError(f"{path}: no 'head' part; found {sorted(data)}.")
    mask = np.zeros(n_vertices, dtype=bool)
    for p in parts:
        mask[np.asarray(data[p], dtype=np.int64)] = True
    return mask
