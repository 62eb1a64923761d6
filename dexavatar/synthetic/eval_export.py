"""Write the synthetic evaluation set in the real tools' layouts (docs/conventions.md, the synthetic signing world: "the synthetic world
writes the same formats the real loaders read, so the whole kit runs on it unchanged").

:func:`export_eval_set` writes, under ``folder``::

    signs.txt                         <Name> 0|~0 (one-handed / two-handed), CRLF as the real file
    segment.json                      {sign: [start, end]}: the central frames range(start, end)
    labels.json                       {sign: {dominant, one_handed, frames, kind, handshape, betas}}
                                      (the truly dominant hand: for evaluation only)
    <sign>/gt_meshes/<frame:06d>.obj  ground-truth SMPL-X mesh (world frame, metres; trimesh)
    <sign>/images/<frame:06d>.png     optional (frames=True): the GT mesh rendered with the
                                      set's camera over a plain background
    <sign>/keypoints/<sign>.json      COCO-WholeBody detections, MMPose --save-predictions form
                                      (a list of {frame_id, instances: [{keypoints (133, 2),
                                      keypoint_scores (133,), bbox [[x1, y1, x2, y2]],
                                      bbox_score}]}; :func:`dexavatar.io.detections.load_mmpose_wholebody`):
                                      the whole detected track of a one-handed sign (``track_kp2d``,
                                      every frame of its sequence, what the Hand Decision Maker
                                      reads), the central frames of the others
    <sign>/hamer/<frame:06d>.npz      the kit's HaMeR-style file (:mod:`dexavatar.io.regressors`)
    <sign>/smplerx/smplx/<frame:05d>_0.npz, <sign>/smplerx/meta/<frame:05d>_0.json
                                      SMPLer-X-style parameters (world frame, with the kit's
                                      ``cam_R`` / ``cam_t`` / ``img_size`` meta keys)

Frame numbers are the frames' indices in the sign's generated sequence (the set's
``frame_ids``, also in ``labels.json``), as a real folder numbers the frames of its clip:
the central frames are ``segment.json``'s range and the track's other frames lie around them.
A sign whose kept frames are not consecutive sequence frames (edge frames repeated for a
sequence shorter than ``frames_per_sign``) is numbered 0 .. T-1 and written without its track.
:func:`dexavatar.fitting.observations.load_observations` reads the folder back into the same
fitting inputs as :func:`~dexavatar.fitting.observations.from_eval_set`, frame numbers and the
decision track included (up to the files' float32 precision).

:func:`render_sign_frames` renders a sign's ground truth (used for ``images/``, overlays and the
robustness panels), with the set's corruption settings (``render_blur_frames``: motion blur by
averaging renders of the mesh moved along its motion; ``image_noise_std``: Gaussian noise).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dexavatar.io.jsonio import dumps_json
from dexavatar.io.regressors import write_hamer_frame, write_smplerx_frame
from dexavatar.render import render_mesh, save_png
from dexavatar.rotations import rotvec_to_rotmat
from dexavatar.synthetic.eval_set import EvalSetConfig, corrupted_config

__all__ = ["export_eval_set", "render_sign_frames", "gt_vertices", "BACKGROUND"]

#: plain background of the rendered frames (sRGB, 0-1)
BACKGROUND = (0.93, 0.93, 0.91)
_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]  # joints 0-21
_WRIST = {"left": 20, "right": 21}
_GT_KEYS = ("global_orient", "transl", "body_pose", "left_hand_pose", "right_hand_pose")


def gt_vertices(eval_set, i: int, model) -> np.ndarray:
    """(T, V, 3) ground-truth vertices of sign ``i`` (the model posed with the GT parameters)."""
    a = eval_set.sign(i)
    T = len(a["body_pose"])
    dtype = model.v_template.dtype
    with torch.no_grad():
        out = model(betas=torch.as_tensor(np.tile(a["betas"], (T, 1)), dtype=dtype),
                    **{k: torch.as_tensor(a[k], dtype=dtype) for k in _GT_KEYS})
    return out.vertices.double().numpy()


def _wrist_rotations(a) -> dict:
    """side -> (T, 3, 3) world rotation of the wrist joint (forward kinematics of the GT pose)."""
    T = len(a["body_pose"])
    local = np.concatenate([np.asarray(a["global_orient"], np.float64)[:, None],
                            np.asarray(a["body_pose"], np.float64)], axis=1)  # (T, 22, 3)
    Rl = rotvec_to_rotmat(local)
    G = np.zeros((T, 22, 3, 3))
    for j in range(22):
        G[:, j] = Rl[:, j] if _PARENTS[j] < 0 else G[:, _PARENTS[j]] @ Rl[:, j]
    return {s: G[:, j] for s, j in _WRIST.items()}


def _resolve_config(eval_set, corruption):
    if corruption is None:
        return eval_set.config
    if isinstance(corruption, EvalSetConfig):
        return corruption
    kind, level = corruption
    return corrupted_config(eval_set.config, kind, level)


def render_sign_frames(eval_set, i: int, model, corruption=None, background=BACKGROUND) -> np.ndarray:
    """(T, H, W, 3) uint8: sign ``i``'s ground-truth mesh rendered with the set's camera.

    ``corruption``: None (the set's own ``render_blur_frames`` / ``image_noise_std``, 0 for an
    uncorrupted set), a ``(kind, level)`` pair (:func:`~dexavatar.synthetic.eval_set.corrupted_config`
    of the set's config) or an :class:`~dexavatar.synthetic.eval_set.EvalSetConfig`. Motion blur: each
    frame averages renders of the mesh at sub-frame times spread over ``render_blur_frames``
    frames around it (vertices interpolated linearly between frames), i.e. blur along the image
    motion. Noise: N(0, ``image_noise_std``) grey levels, seeded by the set's seed and the sign.
    """
    cfg = _resolve_config(eval_set, corruption)
    verts = gt_vertices(eval_set, i, model)
    faces = model.faces_np
    cam = eval_set.camera(i)
    T = len(verts)
    exposure = float(cfg.render_blur_frames)
    n_sub = 1 if exposure <= 0 or T < 2 else int(np.clip(np.ceil(4 * exposure) + 1, 3, 9))
    frames = np.zeros((T, cam.height, cam.width, 3), np.uint8)
    for t in range(T):
        if n_sub == 1:
            img = render_mesh(verts[t], faces, cam, background=background)[..., :3].astype(np.float64)
        else:
            acc = np.zeros((cam.height, cam.width, 3))
            for s in np.linspace(t - exposure / 2, t + exposure / 2, n_sub):
                s = float(np.clip(s, 0, T - 1))
                lo = int(np.floor(s))
                hi = min(lo + 1, T - 1)
                w = s - lo
                v = (1 - w) * verts[lo] + w * verts[hi]
                acc += render_mesh(v, faces, cam, background=background)[..., :3]
            img = acc / n_sub
        if cfg.image_noise_std > 0:
            rng = np.random.default_rng([cfg.seed, 77, 2, i, t])
            img = img + rng.normal(0.0, cfg.image_noise_std, img.shape)
        frames[t] = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return frames


def _frame_numbers(a) -> tuple[np.ndarray, bool]:
    """``(ids (T,), by_sequence)``: the kept frames' sequence indices when they are consecutive
    (module doc), else 0 .. T-1 and False."""
    T = len(a["kp2d"])
    ids = np.asarray(a.get("frame_ids", np.arange(T)), np.int64).reshape(-1)
    if len(ids) == T and ids[0] >= 0 and (np.diff(ids) == 1).all():
        return ids, True
    return np.arange(T), False


def _mmpose_entries(kp2d, conf, width, height, frame_ids=None) -> list:
    """One MMPose entry per row of ``kp2d (N, 133, 2)`` / ``conf (N, 133)``, ``frame_id`` from
    ``frame_ids (N,)`` (default 0 .. N-1)."""
    ids = range(len(kp2d)) if frame_ids is None else frame_ids
    out = []
    for t in range(len(kp2d)):
        ok = conf[t] > 0
        if ok.any():
            lo, hi = kp2d[t][ok].min(0), kp2d[t][ok].max(0)
            box = [float(np.clip(lo[0], 0, width)), float(np.clip(lo[1], 0, height)),
                   float(np.clip(hi[0], 0, width)), float(np.clip(hi[1], 0, height))]
        else:
            box = [0.0, 0.0, float(width), float(height)]
        inst = {"keypoints": [[float(x), float(y)] for x, y in kp2d[t]],
                "keypoint_scores": [float(c) for c in conf[t]],
                "bbox": [box], "bbox_score": 1.0}
        out.append({"frame_id": int(ids[t]), "instances": [inst]})
    return out


def export_eval_set(eval_set, folder, model, meshes: bool = True, frames: bool = False,
                    progress: bool = True) -> dict:
    """Write ``eval_set`` under ``folder`` in the real layouts (module doc).

    ``meshes``: write ``gt_meshes/*.obj`` (the slow, large part: ~1 MB and ~0.15 s a frame with the
    open model, so ~2.8 GB for the full set); ``frames``: render
    ``images/*.png`` (:func:`render_sign_frames`; needs off-screen rendering). Returns a summary
    ``{"root", "signs", "frames", "files"}`` (files: how many were written).
    """
    import trimesh
    from tqdm.auto import tqdm


    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    cfg = eval_set.config
    W, H = cfg.width, cfg.height
    n_files = 0
    (root / "signs.txt").write_bytes("".join(
        f"{s['name']} {'0' if s['one_handed'] else '~0'}\r\n" for s in eval_set.signs).encode())
    numbers = [_frame_numbers(a) for a in eval_set.arrays]
    (root / "segment.json").write_text(dumps_json({s["name"]: [int(ids[0]), int(ids[-1]) + 1]
                                                   for s, (ids, _) in zip(eval_set.signs, numbers)}, indent=1))
    labels = {}
    for s, a in zip(eval_set.signs, eval_set.arrays):
        labels[s["name"]] = {"dominant": s["dominant"], "one_handed": bool(s["one_handed"]),
                             "frames": int(s["frames"]), "kind": s.get("kind"), "handshape": s.get("handshape"),
                             "betas": [float(b) for b in a["betas"]],
                             "frame_ids": [int(f) for f in a.get("frame_ids", range(s["frames"]))]}
    (root / "labels.json").write_text(dumps_json(labels, indent=1))
    n_files += 3
    faces = model.faces_np
    for i in tqdm(range(len(eval_set)), desc="export", disable=not progress):
        s, a = eval_set.signs[i], eval_set.arrays[i]
        name = s["name"]
        sdir = root / name
        cam = eval_set.camera(i)
        R, t_cam = np.asarray(cam.R, np.float64), np.asarray(cam.t, np.float64)
        T = len(a["kp2d"])
        ids, by_sequence = numbers[i]
        if meshes:
            verts = gt_vertices(eval_set, i, model)
            (sdir / "gt_meshes").mkdir(parents=True, exist_ok=True)
            for t in range(T):
                trimesh.Trimesh(verts[t], faces, process=False).export(sdir / "gt_meshes" / f"{ids[t]:06d}.obj")
            n_files += T
        if frames:
            imgs = render_sign_frames(eval_set, i, model)
            for t in range(T):
                save_png(imgs[t], sdir / "images" / f"{ids[t]:06d}.png")
            n_files += T
        kdir = sdir / "keypoints"
        kdir.mkdir(parents=True, exist_ok=True)
        if by_sequence and "track_kp2d" in a:  # the whole track, its central frames exactly the set's
            kp, kc = np.array(a["track_kp2d"]), np.array(a["track_conf"])
            kp[ids], kc[ids] = a["kp2d"], a["kp_conf"]
            entries = _mmpose_entries(kp, kc, W, H)
        else:
            entries = _mmpose_entries(a["kp2d"], a["kp_conf"], W, H, ids)
        (kdir / f"{name}.json").write_text(dumps_json(entries))
        n_files += 1
        wrists = _wrist_rotations(a)
        joints = np.asarray(a["joints3d"], np.float64)
        for t in range(T):
            hands = []
            for side, wj in _WRIST.items():
                hands.append({"side": side, "hand_pose": a[f"hamer_{side}_hand_pose"][t],
                              "global_orient": R @ wrists[side][t],
                              "kp2d": a[f"hamer_{side}_kp2d"][t],
                              "kp3d": np.asarray(a[f"hamer_{side}_kp3d"][t], np.float64) @ R.T,
                              "cam_t": R @ joints[t, wj] + t_cam})
            write_hamer_frame(sdir / "hamer" / f"{ids[t]:06d}.npz", hands, focal=cam.fx, image_size=(W, H))
            valid = a["kp_valid"]
            uv = a["gt_kp2d"][t][valid]
            lo, hi = uv.min(0), uv.max(0)
            params = {"global_orient": np.zeros(3), "body_pose": a["init_body_pose"][t],
                      "left_hand_pose": a["init_left_hand_pose"][t], "right_hand_pose": a["init_right_hand_pose"][t],
                      "betas": a["init_betas"], "transl": np.zeros(3)}
            write_smplerx_frame(sdir / "smplerx", int(ids[t]), params, focal=(cam.fx, cam.fy), princpt=(cam.cx, cam.cy),
                                bbox=(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]), cam_R=R,
                                cam_t=a["init_cam_t"][t], image_size=(W, H), img_path=f"images/{ids[t]:06d}.png")
            n_files += 3
    return {"root": root, "signs": len(eval_set), "frames": int(sum(s["frames"] for s in eval_set.signs)),
            "files": n_files}
