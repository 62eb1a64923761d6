"""Fit outputs on disk, per sign and method (what ``dexavatar fit`` and the notebooks write).

``<out>/<sign>/``:

=====================  =============================================================================
``params.npz``         per-frame SMPL-X parameters (``global_orient``, ``transl``, ``body_pose``,
                       ``left_hand_pose``, ``right_hand_pose`` (T, ...), ``betas``), the latents
                       (``latent_body``, ``latent_left``, ``latent_right``) where a prior was used,
                       the camera (``camera_K`` (3, 3), ``camera_R``, ``camera_t``, ``image_size``)
``fit.json``           method, decision of the Hand Decision Maker, per-frame flags, seconds, the
                       ``run_id`` of the fit and ``files``: every other file of the sign folder with
                       its SHA-256 (``dexavatar evaluate`` checks the meshes against it)
``losses.csv``         the per-term loss history (frame, stage, step, terms)
``meshes/``            ``<frame:06d>.obj`` per frame (optional; ~1 MB each for the open model)
``overlays/``          ``<frame:06d>.png`` the fit drawn over the input frame (optional)
=====================  =============================================================================

``<frame>`` is the frame's number in the input (the observations' ``frame_ids``, e.g. the
segment's frames of an SGNify folder, which need not start at 0 nor be contiguous), so
``dexavatar evaluate`` matches each mesh with the ground truth of its frame; ``params.npz``
(``frame_ids`` (T,)) and ``fit.json`` (``frame_ids``) record them. Without frame numbers (a fit
saved without its observations) the frames are numbered 0 .. T-1.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from dexavatar.camera import PinholeCamera
from dexavatar.fitting.fit import FitResult, fit_vertices
from dexavatar.io.jsonio import dumps_json
from dexavatar.render import draw_keypoints, overlay, render_mesh, save_png
from dexavatar.staging import file_hashes, new_run_id

__all__ = ["save_fit", "load_fit", "save_fits", "write_meshes", "render_overlays"]

_PARAMS = ("global_orient", "transl", "body_pose", "left_hand_pose", "right_hand_pose", "betas")


def _camera_arrays(camera) -> dict:
    if camera is None:
        return {}
    K = np.array([[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy], [0, 0, 1]], np.float64)
    return {"camera_K": K, "camera_R": np.asarray(camera.R, np.float64), "camera_t": np.asarray(camera.t, np.float64),
            "image_size": np.array([camera.width, camera.height])}


def write_meshes(vertices: np.ndarray, faces: np.ndarray, folder, frame_ids=None) -> list[Path]:
    """``vertices (T, V, 3)`` -> ``folder/<frame:06d>.obj`` (plain OBJ, vertex order kept), one
    per frame number of ``frame_ids`` (T,) (default 0 .. T-1)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ids = range(len(vertices)) if frame_ids is None else frame_ids
    faces = np.asarray(faces) + 1
    face_text = "\n".join(f"f {a} {b} {c}" for a, b, c in faces)
    out = []
    for fid, v in zip(ids, vertices):
        path = folder / f"{int(fid):06d}.obj"
        with open(path, "w") as fh:
            fh.write("# DexAvatar kit fit\n")
            np.savetxt(fh, v, fmt="v %.6f %.6f %.6f")
            fh.write(face_text + "\n")
        out.append(path)
    return out


def render_overlays(vertices, faces, camera, frames=None, keypoints=None, conf=None, alpha: float = 0.75):
    """The fit rendered with its camera over ``frames (T, H, W, 3)`` (white when None), detected
    keypoints (``(T, 133, 2)``, confident ones) drawn on top. Returns ``(T, H, W, 3)`` uint8."""
    T = len(vertices)
    out = []
    for t in range(T):
        rgba = render_mesh(vertices[t], faces, camera)
        base = frames[t] if frames is not None else np.full((camera.height, camera.width, 3), 255, np.uint8)
        img = overlay(base, rgba, alpha=alpha)
        if keypoints is not None:
            c = None if conf is None else conf[t]
            img = draw_keypoints(img, keypoints[t], c, radius=1.5)
        out.append(img)
    return np.stack(out)


def save_fit(result: FitResult, folder, body_model=None, meshes: bool = False, overlays: bool = False,
             frames=None, observations=None, run_id: str | None = None, frame_ids=None) -> Path:
    """Write one sign's fit to ``folder/<sign>/`` (module doc). ``meshes`` / ``overlays`` need
    ``body_model``; overlays use ``frames`` (T, H, W, 3) when given and draw
    ``observations``' keypoints. ``run_id``: the run the fit belongs to (default: a new id).
    ``frame_ids`` (T,): the frames' numbers, which name the meshes and overlays (default: the
    ``observations``' ``frame_ids``, else 0 .. T-1).

    The sign folder ends holding this fit only: outputs of an earlier fit there (``meshes/``,
    ``overlays/``, ``losses.csv``) are removed first, and ``fit.json`` (written last) lists every
    file with its SHA-256."""
    if (meshes or overlays) and body_model is None:
        raise ValueError("save_fit: meshes / overlays need the body model")
    out = Path(folder) / result.name
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("meshes", "overlays"):
        if (out / stale).is_dir():
            shutil.rmtree(out / stale)
    for stale in ("losses.csv", "fit.json"):
        (out / stale).unlink(missing_ok=True)
    ids = _frame_ids(result, observations, frame_ids)
    arrays = {k: np.asarray(result.params[k]) for k in _PARAMS}
    if ids is not None:
        arrays["frame_ids"] = ids
    arrays.update({f"latent_{k}": v for k, v in result.latents.items()})
    arrays.update(_camera_arrays(result.camera))
    for j, stage in enumerate(result.stage_params):  # the parameters after each stage (stage_trace)
        arrays.update({f"stage{j}__{k}": np.asarray(v) for k, v in stage.items()})
    np.savez_compressed(out / "params.npz", **arrays)
    if result.history is not None:
        result.history.to_csv(out / "losses.csv", index=False, float_format="%.6g")
    if meshes or overlays:
        verts = fit_vertices(result, body_model)
        if meshes:
            write_meshes(verts, body_model.faces_np, out / "meshes", frame_ids=ids)
        if overlays:
            kp = conf = None
            if observations is not None:
                kp, conf = observations.kp2d, observations.conf
            imgs = render_overlays(verts, body_model.faces_np, result.camera, frames, kp, conf)
            for t, img in enumerate(imgs):
                save_png(img, out / "overlays" / f"{int(ids[t]) if ids is not None else t:06d}.png")
    meta = {"sign": result.name, "method": result.method, "frames": result.num_frames, "seconds": round(result.seconds, 4),
            "decision": result.decision, "flags": result.flags, "stage_names": list(result.stage_names),
            "run_id": run_id or new_run_id(),
            **({"frame_ids": [int(f) for f in ids]} if ids is not None else {}),
            "files": file_hashes(out, exclude=("fit.json",))}
    (out / "fit.json").write_text(dumps_json(meta, indent=1))
    return out


def _frame_ids(result: FitResult, observations, frame_ids) -> np.ndarray | None:
    """The fit's frame numbers (T,) int64: ``frame_ids``, else the observations' (None when they
    cannot name files: not one distinct number >= 0 a frame, e.g. a synthetic sign whose edge
    frames repeat), else None (the frames are numbered by position)."""
    if frame_ids is None and observations is not None:
        ids = np.asarray(observations.frame_ids).reshape(-1)
        usable = (ids.shape == (result.num_frames,) and np.issubdtype(ids.dtype, np.integer)
                  and len(set(ids.tolist())) == len(ids) and not (ids < 0).any())
        return ids.astype(np.int64) if usable else None
    if frame_ids is None:
        return None
    ids = np.asarray(frame_ids).reshape(-1)
    if ids.shape != (result.num_frames,) or not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"save_fit: sign {result.name!r} has {result.num_frames} frames; expected as many integer "
                         f"frame numbers, got {ids.dtype} {ids.shape}")
    if len(set(ids.tolist())) != len(ids) or (ids < 0).any():
        raise ValueError(f"save_fit: sign {result.name!r}: frame numbers must be distinct and >= 0 (they name "
                         f"the meshes), got {ids.tolist()[:10]}")
    return ids.astype(np.int64)


def save_fits(results, folder, body_model=None, meshes: bool = False) -> list[Path]:
    return [save_fit(r, folder, body_model, meshes=meshes) for r in results]




def load_fit(sign_folder) -> FitResult:
    """Read back what :func:`save_fit` wrote (``folder/<sign>``)."""
    folder = Path(sign_folder)
    path = folder / "params.npz"
    if not path.exists():
        raise FileNotFoundError(f"no fit in {folder} (expected {path.name}, written by save_fit / dexavatar fit)")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads((folder / "fit.json").read_text()) if (folder / "fit.json").exists() else {}
    camera = None
    if "camera_K" in arrays:
        K, (w, h) = arrays["camera_K"], arrays["image_size"]
        camera = PinholeCamera(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(w), int(h),
                               arrays["camera_R"], arrays["camera_t"])
    hist = pd.read_csv(folder / "losses.csv") if (folder / "losses.csv").exists() else None
    names = list(meta.get("stage_names", []))
    stages = [{k.split("__", 1)[1]: v for k, v in arrays.items() if k.startswith(f"stage{j}__")} for j in range(len(names))]
    return FitResult(meta.get("sign", folder.name), meta.get("method", ""), {k: arrays[k] for k in _PARAMS},
                     {k[len("latent_"):]: v for k, v in arrays.items() if k.startswith("latent_")},
                     meta.get("flags", []), hist, meta.get("decision", {}), float(meta.get("seconds", 0.0)), camera,
                     stage_params=stages if all(stages) else [], stage_names=names if all(stages) else [])
