"""Ready-made views of the body model for notebooks: facts, regions, joint maps, poses, shapes.

Each function returns an RGB ``(H, W, 3) uint8`` image (or a dict of numbers) so a notebook
step is one call followed by ``save_png`` / ``imshow``. Rendering goes through
:mod:`dexavatar.render` (off-screen, OSMesa).
"""
from __future__ import annotations

import numpy as np
import torch

from dexavatar import camera as cam
from dexavatar import render
from dexavatar.anatomy.poses import demo_pose
from dexavatar.body_model import joint_maps
from dexavatar.body_model.regions import REGION_NAMES, region_labels, vertex_regions
from dexavatar.priors.cleaning import hand_examples

__all__ = [
    "model_facts", "hand_closeups",
    "render_regions", "render_joint_map", "render_poses", "render_hands", "render_shapes", "render_turntable",
    "render_frames", "render_hand_comparison", "render_rectification_examples",
]

REGION_COLORS = {  # lower body, upper body, LHand, RHand, head, face
    0: (0.62, 0.62, 0.66), 1: (0.35, 0.55, 0.85), 2: (0.95, 0.55, 0.15), 3: (0.90, 0.25, 0.30),
    4: (0.45, 0.75, 0.45), 5: (0.95, 0.85, 0.35),
}


def model_facts(model) -> dict:
    """Numbers a student asks first: sizes, shape space, rest-pose measurements (m)."""
    out = model()
    v, J = out.vertices[0].detach().numpy(), out.joints[0].detach().numpy()
    regions = vertex_regions(model)
    facts = {
        "model_kind": model.kind,
        "model_path": str(model.path),
        "vertices": int(model.num_vertices),
        "faces": int(model.faces.shape[0]),
        "joints": int(J.shape[0]),
        "keypoints": int(out.keypoints.shape[1]),
        "shape_directions": int(model.num_betas),
        "expression_directions": int(model.num_expression),
        "pose_correctives": model.posedirs is not None,
        "stature_m": float(np.ptp(v[:, 1])),
        "arm_span_m": float(np.ptp(v[:, 0])),
        "region_vertices": {name: int(regions[name].sum()) for name in REGION_NAMES},
    }
    meta = model.metadata
    if meta:
        facts["shape_variance_explained"] = meta.get("shape_variance_explained")
        rms = [x for x in meta.get("joint_regressor_rms_mm", {}).values() if x is not None]
        facts["joint_regressor_worst_rms_mm"] = max(rms) if rms else None
        facts["recipe_version"] = meta.get("recipe_version")
        facts["anny_version"] = meta.get("anny_version")
    return facts


def hand_closeups(model, names=("flat_hand", "fist", "point"), side: str = "right", width: int = 320,
                  height: int = 260) -> list[tuple]:
    """What :func:`render_hands` draws: per named pose ``(vertices, faces, camera)``.

    Only the pose's handshapes are kept: the arms stay in the T-pose (the arm poses of ``fist`` /
    ``point`` put the hand in front of the hips, with the body behind it), so the hand is alone at
    the end of the outstretched arm; the camera frames that hand's vertices (the evaluation's
    LHand / RHand region) from in front of and below its palm (:data:`cam.HAND_CLOSEUP_DIRECTION`)."""

    hand = vertex_regions(model)["LHand" if side == "left" else "RHand"]
    out = []
    for name in names:
        params = demo_pose(name, model)
        params["body_pose"] = torch.zeros_like(params["body_pose"])
        v, f, _ = _mesh(model, params)
        out.append((v, f, cam.framing_camera(v[hand], cam.HAND_CLOSEUP_DIRECTION, width, height)))
    return out


def _mesh(model, params=None):
    out = model(**(params or {}))
    return out.vertices[0].detach().numpy(), model.faces_np, out


def render_regions(model, regions=None) -> np.ndarray:
    """The evaluation regions coloured on the T-pose, front and side, with a legend row."""
    regions = regions or vertex_regions(model)
    labels, names = region_labels(regions)
    palette = [REGION_COLORS[i] for i in range(len(names))]
    colors = render.colors_by_labels(labels, palette=palette)
    v, f, _ = _mesh(model)
    front = render.render_mesh(v, f, cam.wide_camera(), vertex_colors=colors, supersample=2)
    side = render.render_mesh(v, f, cam.orbit_camera(90.0, cam.wide_camera(360, 520), target=(0, -0.35, 0)),
                              vertex_colors=colors, supersample=2)
    legend = _legend(names, palette)
    return render.side_by_side([front, side, legend], titles=["front", "left side", "regions"])


def _legend(names, palette, size=(200, 520)) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.new("RGB", size, (255, 255, 255))
    draw = ImageDraw.Draw(img)
    for i, (name, c) in enumerate(zip(names, palette)):
        y = 40 + 34 * i
        draw.rectangle([10, y, 34, y + 22], fill=tuple(int(255 * x) for x in c))
        draw.text((44, y + 4), name, fill=(0, 0, 0))
    return np.asarray(img)


def render_joint_map(model, layout: str = "coco_wholebody", params=None) -> np.ndarray:
    """Model keypoints mapped to a detector layout, projected on the rendered body.

    layout: ``"coco_wholebody"`` (133; its 68 face points are not provided by the model) or
    ``"openpose"`` (BODY25 + 2 x 21 hands). Body points red, left hand orange, right hand
    magenta, landmark vertices (nose, eyes, ears, toes, fingertips) cyan.
    """
    v, f, out = _mesh(model, params)
    camera = cam.wide_camera(700, 600)
    image = render.render_mesh(v, f, camera, color=(0.85, 0.85, 0.85), background=(255, 255, 255), supersample=2)
    kp = out.keypoints[0].detach().numpy()
    if layout == "coco_wholebody":
        index = np.asarray(joint_maps.COCO_WHOLEBODY)
        groups = {"body": range(0, 23), "lhand": range(91, 112), "rhand": range(112, 133)}
    elif layout == "openpose":
        index = np.asarray(joint_maps.OPENPOSE_BODY25 + joint_maps.OPENPOSE_LHAND + joint_maps.OPENPOSE_RHAND)
        groups = {"body": range(0, 25), "lhand": range(25, 46), "rhand": range(46, 67)}
    else:
        raise ValueError(f"unknown layout {layout!r}; expected 'coco_wholebody' or 'openpose'")
    colors = {"body": (220, 30, 30), "lhand": (240, 140, 0), "rhand": (200, 0, 200)}
    for group, rows in groups.items():
        ids = index[list(rows)]
        ids = ids[ids >= 0]
        joints = ids[ids < 55]
        marks = ids[ids >= 55]
        image = render.draw_keypoints(image[..., :3], cam.project(kp[joints], camera), color=colors[group], radius=3.5)
        image = render.draw_keypoints(image, cam.project(kp[marks], camera), color=(0, 170, 220), radius=3.5)
    return image


def render_poses(model, names=("t_pose", "signer_space", "fist", "point"), betas=None) -> np.ndarray:
    """Named demonstration poses side by side (see :mod:`dexavatar.anatomy.poses`)."""
    images = []
    for name in names:
        params = demo_pose(name, model)
        if betas is not None:
            params["betas"] = torch.as_tensor(betas, dtype=torch.float32).reshape(1, -1)
        v, f, _ = _mesh(model, params)
        camera = cam.wide_camera(420, 520) if name == "t_pose" else cam.body_camera(300, 520)
        images.append(render.render_mesh(v, f, camera, supersample=2))
    return render.side_by_side(images, titles=[n.replace("_", " ") for n in names])


def render_hands(model, names=("flat_hand", "fist", "point"), side: str = "right") -> np.ndarray:
    """Close-ups of one hand in the handshapes of several named poses (flat hand = the rest pose),
    the hand alone, seen from its palm side (:func:`hand_closeups`)."""
    images = [render.render_mesh(v, f, camera, supersample=2) for v, f, camera in hand_closeups(model, names, side)]
    return render.side_by_side(images, titles=[f"{side} hand: {n.replace('_', ' ')} (palm side)" for n in names])


def render_shapes(model, betas_list, titles=None, pose: str = "arms_down") -> np.ndarray:
    """The same pose on several body shapes (each ``betas`` a sequence of coefficients)."""
    images = []
    for betas in betas_list:
        params = demo_pose(pose, model)
        params["betas"] = torch.as_tensor(np.asarray(betas, dtype=np.float32)).reshape(1, -1)
        v, f, _ = _mesh(model, params)
        images.append(render.render_mesh(v, f, cam.body_camera(300, 560), supersample=2))
    titles = titles or [f"betas {np.round(np.asarray(b), 1).tolist()}" for b in betas_list]
    return render.side_by_side(images, titles=titles)


def render_turntable(model, pose: str = "signer_space", n_views: int = 12) -> list[np.ndarray]:
    """RGBA frames of a posed body seen from ``n_views`` angles around it."""
    v, f, _ = _mesh(model, demo_pose(pose, model))
    camera, target = render.turntable_camera(v, n_views, 300, 520)  # the whole body in every view
    return render.turntable(v, f, n_views=n_views, camera=camera, target=target)


def _index(params: dict, i: int) -> dict:
    return {k: v[i:i + 1] for k, v in params.items() if v is not None}


def render_frames(model, params: dict, titles=None, color=None) -> np.ndarray:
    """Upper-body renders, side by side, of every frame of a batch of parameters (each ``(N, ...)``)."""
    n = len(next(iter(params.values())))
    images = []
    for i in range(n):
        v, f, _ = _mesh(model, _index(params, int(i)))
        kwargs = {} if color is None else {"color": color}
        images.append(render.render_mesh(v, f, cam.upper_body_camera(), supersample=2, **kwargs))
    if not images:
        raise ValueError("render_frames: no frames to render")
    return render.side_by_side(images, titles=titles, title_size=10)


def render_hand_comparison(model, side: str, poses: dict, frame: int = 0) -> np.ndarray:
    """One frame of one hand under several labelled poses (e.g. raw / rectified / clean).

    ``poses``: label -> hand pose ``(N, 15, 3)`` (axis-angle).
    """
    images, camera = [], cam.hand_camera(model, side, None, 260, 220)  # one camera for every pose
    for pose in poses.values():
        params = {f"{side}_hand_pose": torch.as_tensor(pose[frame:frame + 1], dtype=torch.float32)}
        v, f, _ = _mesh(model, params)
        images.append(render.render_mesh(v, f, camera, supersample=2))
    return render.side_by_side(images, titles=list(poses))


def render_rectification_examples(model, rect, side: str = "right", n: int = 3) -> np.ndarray:
    """Rows of raw / rectified (/ clean) renders of the ``n`` most-corrected frames of one hand
    (``rect``: :class:`dexavatar.priors.cleaning.HandCorpusRectification`)."""
    poses = {"raw": rect.raw[side], "rectified": rect.rectified[side]}
    if rect.clean[side] is not None:
        poses["clean"] = rect.clean[side]
    rows = []
    for i in hand_examples(rect, side, n):
        row = render_hand_comparison(model, side, poses, i)
        rows.append(render.side_by_side([row], titles=[f"frame {i}: total correction "
                                                       f"{rect.results[side].correction_deg[i].sum():.0f} deg"]))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    return np.concatenate(rows, axis=0)
