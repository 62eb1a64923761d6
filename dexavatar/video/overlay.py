"""Videos of a fit: the rendered body over the input frames, and beside a turning 3D view.

Both functions render with :func:`dexavatar.render.render_mesh` (off-screen OSMesa; a missing
renderer raises :class:`dexavatar.render.RenderUnavailable` with the install command) and
write through :func:`dexavatar.render.save_video` (.mp4 via imageio-ffmpeg, or .gif).
"""
from __future__ import annotations

import numpy as np

from dexavatar.camera import PinholeCamera, look_at, orbit_camera
from dexavatar.render import draw_keypoints, overlay, render_mesh, save_video, side_by_side

__all__ = ["overlay_frames", "overlay_video", "side_by_side_video"]

_BODY_COLOR, _LEFT_COLOR, _RIGHT_COLOR = (255, 60, 60), (60, 220, 60), (60, 120, 255)


def _numpy(a):
    return a.detach().cpu().numpy() if hasattr(a, "detach") else np.asarray(a)


def _check(frames, vertices, faces, camera: PinholeCamera):
    frames = frames if isinstance(frames, np.ndarray) else np.stack([np.asarray(f) for f in frames])
    vertices = _numpy(vertices).astype(np.float32)
    if vertices.ndim == 2:
        vertices = np.broadcast_to(vertices, (len(frames),) + vertices.shape)
    if frames.ndim != 4 or frames.shape[-1] not in (3, 4):
        raise ValueError(f"frames: expected (T, H, W, 3), got {frames.shape}")
    if vertices.ndim != 3 or len(vertices) != len(frames):
        raise ValueError(f"vertices: expected ({len(frames)}, V, 3) (one mesh per frame), got {vertices.shape}")
    if frames.shape[1:3] != (camera.height, camera.width):
        raise ValueError(f"frames are {frames.shape[2]}x{frames.shape[1]} but the camera is "
                         f"{camera.width}x{camera.height}; use the camera of the fit (same image size)")
    return frames[..., :3], vertices, _numpy(faces)


def _keypoint_arrays(keypoints, T):
    if keypoints is None:
        return None
    if hasattr(keypoints, "xy"):
        xy, conf = keypoints.xy, keypoints.conf
    else:
        kp = _numpy(keypoints)
        xy = kp[..., :2]
        conf = kp[..., 2] if kp.shape[-1] > 2 else np.ones(kp.shape[:-1], np.float32)
    if len(xy) != T:
        raise ValueError(f"keypoints: expected {T} frames, got {len(xy)}")
    return np.asarray(xy), np.asarray(conf)


def _draw(image, xy, conf, min_conf):
    K = xy.shape[0]
    if K == 133:  # COCO-WholeBody: body+feet+face red, left hand green, right hand blue
        parts = ((slice(0, 91), _BODY_COLOR, 3.0), (slice(91, 112), _LEFT_COLOR, 2.0), (slice(112, 133), _RIGHT_COLOR, 2.0))
    else:
        parts = ((slice(0, K), _BODY_COLOR, 2.5),)
    for sl, color, radius in parts:
        image = draw_keypoints(image, xy[sl], conf[sl], color=color, radius=radius, min_conf=min_conf)
    return image


def _iter(n, desc, progress):
    if not progress:
        return range(n)
    from tqdm.auto import tqdm

    return tqdm(range(n), desc=desc, unit="frame", leave=False)


#: colour and width (px) of the border drawn around the frames :func:`overlay_frames` marks
MARK_COLOR, MARK_WIDTH = (230, 30, 30), 4


def overlay_frames(frames, vertices, faces, camera: PinholeCamera, keypoints=None, alpha: float = 0.7,
                   min_conf: float = 0.3, progress: bool = True, desc: str = "overlay", marked=None) -> np.ndarray:
    """(T, H, W, 3) uint8: each frame with its mesh rendered over it (and keypoints drawn);
    ``marked`` (T,) bool: frames framed by a red border (:data:`MARK_COLOR`), e.g. those whose
    fitted hand is far from a confident detection."""
    frames, vertices, faces = _check(frames, vertices, faces, camera)
    kps = _keypoint_arrays(keypoints, len(frames))
    marked = np.zeros(len(frames), bool) if marked is None else np.asarray(marked, bool).reshape(-1)
    if len(marked) != len(frames):
        raise ValueError(f"marked: expected {len(frames)} frames, got {len(marked)}")
    out = np.empty_like(frames)
    b = MARK_WIDTH
    for t in _iter(len(frames), desc, progress):
        image = overlay(frames[t], render_mesh(vertices[t], faces, camera), alpha=alpha)
        if kps is not None:
            image = _draw(image, kps[0][t], kps[1][t], min_conf)
        if marked[t]:
            image = image.copy()
            image[:b], image[-b:], image[:, :b], image[:, -b:] = MARK_COLOR, MARK_COLOR, MARK_COLOR, MARK_COLOR
        out[t] = image
    return out


def overlay_video(frames, vertices, faces, camera: PinholeCamera, path, fps: float = 25.0, keypoints=None,
                  alpha: float = 0.7, min_conf: float = 0.3, progress: bool = True):
    """Write the fit rendered over each input frame as a video; returns the path.

    Parameters
    ----------
    frames : (T, H, W, 3) uint8
        The input video (``camera``'s image size).
    vertices : (T, V, 3) array
        The fitted mesh of each frame, world coordinates of ``camera``.
    faces : (F, 3) int array
    camera : PinholeCamera
        The fit's camera (e.g. :func:`dexavatar.video.initialise.video_camera`).
    path : str or Path
        ``.mp4`` or ``.gif``.
    fps : float
    keypoints : Keypoints2D, or (T, K, 2|3) array, optional
        2D keypoints drawn on top (COCO-WholeBody: body red, left hand green, right hand blue);
        points with confidence <= ``min_conf`` are skipped.
    alpha : float
        Opacity of the rendered body.
    progress : bool
        tqdm progress bar.
    """
    images = overlay_frames(frames, vertices, faces, camera, keypoints, alpha, min_conf, progress)
    return save_video(images, path, fps=fps)


def side_by_side_video(frames, vertices, faces, camera: PinholeCamera, path, fps: float = 25.0,
                       keypoints=None, turns: float = 1.0, alpha: float = 0.7, min_conf: float = 0.3,
                       progress: bool = True, titles=("fit", "3D")):
    """Overlay (left) beside a turning 3D view of the same mesh (right); returns the path.

    The 3D view is a camera with ``camera``'s intrinsics, in front of the centre of all frames'
    meshes (far enough to hold them from every side) and looking at it, orbited about the vertical axis through that centre
    (:func:`dexavatar.camera.orbit_camera`) by ``360 · turns · t / T`` degrees at
    frame ``t`` (toward the body's left first), on a white background.
    """
    frames, vertices, faces = _check(frames, vertices, faces, camera)
    kps = _keypoint_arrays(keypoints, len(frames))
    lo, hi = vertices.min(axis=(0, 1)), vertices.max(axis=(0, 1))
    centre = (lo + hi) / 2.0
    T = len(frames)
    # the 3D view looks at the meshes' centre from far enough to hold them at every angle, then turns
    radius = float(np.linalg.norm((vertices - centre)[..., [0, 2]], axis=-1).max())
    half_height = float(hi[1] - lo[1]) / 2.0
    distance = 1.1 * max(half_height * camera.fy / (camera.height / 2.0), radius * camera.fx / (camera.width / 2.0)) + radius
    front = look_at(centre + np.array([0.0, 0.0, distance]), centre, camera.width, camera.height, camera.fx)
    images = []
    for t in _iter(T, "side by side", progress):
        left = overlay(frames[t], render_mesh(vertices[t], faces, camera), alpha=alpha)
        if kps is not None:
            left = _draw(left, kps[0][t], kps[1][t], min_conf)
        view = orbit_camera(360.0 * turns * t / max(T, 1), camera=front, target=centre)
        right = render_mesh(vertices[t], faces, view, background=(255, 255, 255))
        images.append(side_by_side([left, right[..., :3]], titles=list(titles) if titles else None))
    return save_video(np.stack(images), path, fps=fps)
