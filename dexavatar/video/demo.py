"""The demo clip of the classroom and the tests: a rendered signer moving both hands in front of
the chest, with its ground truth."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dexavatar.anatomy import hand_angles_to_pose, hand_frames
from dexavatar.anatomy.poses import axis_rotations
from dexavatar.body_model import load_body_model
from dexavatar.body_model.skeleton import joint_index
from dexavatar.camera import front_camera, project
from dexavatar.render import render_mesh, save_video

__all__ = ['demo_clip']


def _signing_pose(body_model, T: int) -> dict:
    """T frames of a two-handed signing motion: both hands in front of the chest, palms to the
    camera, fingers spread, the forearms swinging in and out in opposite phase."""
    body = torch.zeros(T, 21, 3)
    for t in range(T):
        phase = np.sin(2 * np.pi * t / max(T, 1))
        for joint, rot in (("left_shoulder", (("z", 25.0 + 10 * phase),)),
                           ("left_elbow", (("z", 80.0 - 15 * phase),)),
                           ("left_wrist", (("x", -90.0),)),
                           ("right_shoulder", (("z", -25.0 + 10 * phase),)),
                           ("right_elbow", (("z", -80.0 - 15 * phase),)),
                           ("right_wrist", (("x", -90.0),))):
            body[t, joint_index(joint) - 1] = torch.as_tensor(axis_rotations(*rot), dtype=torch.float32)
    splay = {"index": -12.0, "middle": 0.0, "pinky": 20.0, "ring": 10.0, "thumb": -20.0}
    angles = np.zeros((15, 3))
    for i, finger in enumerate(("index", "middle", "pinky", "ring", "thumb")):
        angles[3 * i, 1] = splay[finger]
    frames = hand_frames(body_model)
    hands = {s: hand_angles_to_pose(torch.as_tensor(angles), s, frames).float()[None].expand(T, 15, 3)
             for s in ("left", "right")}
    return {"body_pose": body, "left_hand_pose": hands["left"], "right_hand_pose": hands["right"]}


def demo_clip(path, body_model=None, frames: int = 8, size=(384, 288), fps: float = 10.0,
              background=(70, 90, 110), return_truth: bool = False, tilt_deg: float = 0.0,
              tilt_axis=(0.0, 0.0, 1.0), betas=None):
    """Render a short clip of the body model signing and write it as a video (.mp4 / .gif).

    The model faces the camera, both hands raised in front of the chest (palms to the camera,
    fingers spread), the forearms swinging in opposite phase and the body swaying a little.
    ``tilt_deg`` leans the whole body (global orientation, about the pelvis) by that angle about
    ``tilt_axis`` (world; the default, the camera's viewing axis, leans it sideways in the image,
    a positive angle to the image left; ``(1, 0, 0)`` pitches it toward the camera).
    Needs off-screen rendering (OSMesa); nothing is downloaded.

    Parameters
    ----------
    path : str or Path
        Output video.
    body_model : BodyModel, optional
        Default: :func:`dexavatar.body_model.load_body_model` (the open model).
    frames : int
        Number of frames.
    size : (W, H)
        Image size in pixels.
    fps : float
    background : RGB
    return_truth : bool
        Also return ``{"camera", "vertices" (T, V, 3), "keypoints" (T, 76, 3), "uv" (T, 76, 2),
        "params"}`` (``params`` holds ``global_orient`` (T, 3) too).
    tilt_deg : float
        Lean of the whole body from upright, degrees (0: upright, facing the camera).
    tilt_axis : (3,) array-like
        World axis of the lean (normalised here).
    betas : (10,) array-like, optional
        Body shape of the signer (default: the mean shape).

    Returns
    -------
    Path, or ``(Path, truth)``.
    """
    if body_model is None:
        body_model = load_body_model()
    T = int(frames)
    if T < 1:
        raise ValueError(f"demo_clip: frames must be >= 1, got {frames!r}")
    W, H = int(size[0]), int(size[1])
    camera = front_camera(W, H, target=(0.0, 0.3, 0.0), extent=1.3)
    pose = _signing_pose(body_model, T)
    transl = torch.tensor([[0.03 * np.sin(2 * np.pi * t / max(T, 1)), 0.0, 0.0] for t in range(T)],
                          dtype=torch.float32)
    axis = np.asarray(tilt_axis, np.float64).reshape(3)
    if not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9 or not np.isfinite(float(tilt_deg)):
        raise ValueError(f"demo_clip: tilt_axis must be a non-zero 3-vector and tilt_deg finite, got {tilt_axis!r}, {tilt_deg!r}")
    orient = torch.as_tensor(np.radians(float(tilt_deg)) * axis / np.linalg.norm(axis), dtype=torch.float32)
    global_orient = orient[None].expand(T, 3).contiguous()
    shape = {}
    if betas is not None:
        shape["betas"] = torch.as_tensor(np.asarray(betas, np.float32).reshape(1, -1)).expand(T, -1).contiguous()
    with torch.no_grad():
        out = body_model(**pose, global_orient=global_orient, transl=transl, **shape)
    vertices = out.vertices.numpy()
    images = np.stack([render_mesh(v, body_model.faces_np, camera, background=background)[..., :3] for v in vertices])
    path = Path(path)
    save_video(images, path, fps=fps)
    if not return_truth:
        return path
    kp = out.keypoints.numpy()
    return path, {"camera": camera, "vertices": vertices, "keypoints": kp, "uv": project(kp, camera),
                  "params": {k: v.numpy() for k, v in pose.items()} | {"transl": transl.numpy(),
                                                                        "global_orient": global_orient.numpy(),
                                                                        "betas": (np.zeros(10, np.float32) if betas is None
                                                                                  else np.asarray(betas, np.float32))}}


# ------------------------------------------------------------------------------------- input
