"""Pinhole cameras in the OpenCV convention, and the views the kit renders from.

World frame (SMPL-X's): x = the body's left, y = up, z = forward (the body faces +z), metres.

Camera frame (OpenCV): x = image right, y = image down, z = viewing direction. A world point
maps to the camera as ``X_cam = R @ X_world + t`` and to pixels as

    u = fx * X / Z + cx,    v = fy * Y / Z + cy,

with pixel centres at integer coordinates (``u = 0`` is the centre of the leftmost column, row
0 at the top). :func:`project` works on numpy arrays and on torch tensors (differentiably, any
leading batch dimensions). This module imports torch only if the caller already did.

Views:

- :func:`front_camera` stands on world +z looking toward -z, image up = world +y, so a body
  standing at the origin is upright and faces the viewer; its left side (world +x) is on the
  image right, as in a photograph of a person facing you.
- :func:`orbit_camera` turns a camera about the vertical (world y) axis through a target
  (turntables).
- :func:`camera_to_opengl_pose` gives the camera-to-world pose in the OpenGL convention
  (x right, y up, looking along -z) that pyrender expects.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "PinholeCamera",
    "DEFAULT_TARGET",
    "DEFAULT_FOV_DEG",
    "DEFAULT_EXTENT",
    "look_at",
    "front_camera",
    "orbit_camera",
    "world_to_camera",
    "project",
    "camera_to_opengl_pose",
    "focal_from_fov",
    "body_camera",
    "wide_camera",
    "upper_body_camera",
    "hand_camera",
    "framing_camera",
    "HAND_CLOSEUP_DIRECTION",
]

#: Default point the front camera looks at: roughly the chest of an SMPL-X body with zero
#: translation, i.e. the middle of the upper body (hips to the top of the head).
DEFAULT_TARGET = (0.0, 0.1, 0.0)
#: Default vertical field of view of :func:`front_camera`, degrees.
DEFAULT_FOV_DEG = 40.0
#: Default vertical extent (metres, at the target's depth) that :func:`front_camera` frames:
#: 1.0 m holds an upper body with signing hands raised above the head.
DEFAULT_EXTENT = 1.0


def _as_readonly(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Copy ``value`` into a read-only float64 array of ``shape``; ValueError otherwise."""
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"PinholeCamera.{name}: expected shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"PinholeCamera.{name}: expected finite values, got {array.tolist()}")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """A pinhole camera in the OpenCV convention (x right, y down, looking along +z).

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels (positive).
    cx, cy : float
        Principal point in pixels (pixel centres at integer coordinates, row 0 at the top).
    width, height : int
        Image size in pixels.
    R : (3, 3) array
        World-to-camera rotation (orthonormal, determinant +1).
    t : (3,) array
        World-to-camera translation: ``X_cam = R @ X_world + t``.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            value = float(getattr(self, name))
            if not value > 0 or not math.isfinite(value):
                raise ValueError(f"PinholeCamera.{name}: expected a positive focal length, got {value}")
            object.__setattr__(self, name, value)
        for name in ("cx", "cy"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("width", "height"):
            value = getattr(self, name)
            if int(value) != value or int(value) < 1:
                raise ValueError(f"PinholeCamera.{name}: expected a positive integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        rotation = _as_readonly(self.R, (3, 3), "R")
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ValueError(f"PinholeCamera.R: expected a rotation matrix, got {rotation.tolist()}")
        object.__setattr__(self, "R", rotation)
        object.__setattr__(self, "t", _as_readonly(self.t, (3,), "t"))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, ``-R.T @ t``."""
        return -self.R.T @ self.t

    @property
    def image_size(self) -> tuple[int, int]:
        """``(height, width)``, the shape of images from this camera."""
        return self.height, self.width

    def __repr__(self) -> str:
        c = np.round(self.center, 3).tolist()
        return (
            f"PinholeCamera(fx={self.fx:.1f}, fy={self.fy:.1f}, cx={self.cx:.1f}, cy={self.cy:.1f}, "
            f"width={self.width}, height={self.height}, center={c})"
        )


def focal_from_fov(size_px: float, fov_deg: float) -> float:
    """Focal length in pixels giving a field of view of ``fov_deg`` across ``size_px`` pixels."""
    if not 0 < fov_deg < 180:
        raise ValueError(f"fov_deg: expected a field of view in (0, 180) degrees, got {fov_deg}")
    return (size_px / 2.0) / math.tan(math.radians(fov_deg) / 2.0)


def look_at(eye, target, width: int, height: int, focal: float, up=(0.0, 1.0, 0.0)) -> PinholeCamera:
    """A camera at ``eye`` looking at ``target`` with image up along world ``up``.

    Parameters
    ----------
    eye, target : (3,) array-like
        Camera centre and the point it looks at (world, metres); must differ.
    width, height : int
        Image size in pixels; the principal point is the image centre
        ``((width - 1) / 2, (height - 1) / 2)``.
    focal : float
        Focal length in pixels (``fx = fy``).
    up : (3,) array-like
        World direction that appears up in the image; must not be parallel to the view.

    Returns
    -------
    PinholeCamera
    """
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    forward = np.asarray(target, dtype=np.float64).reshape(3) - eye
    if np.linalg.norm(forward) < 1e-12:
        raise ValueError(f"look_at: expected eye and target to differ, got both {eye.tolist()}")
    z_axis = forward / np.linalg.norm(forward)
    x_axis = np.cross(z_axis, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x_axis) < 1e-9:
        raise ValueError(f"look_at: expected 'up' not parallel to the view direction, got up={list(up)}")
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)  # image down
    rotation = np.stack([x_axis, y_axis, z_axis])
    return PinholeCamera(
        fx=focal,
        fy=focal,
        cx=(width - 1) / 2.0,
        cy=(height - 1) / 2.0,
        width=width,
        height=height,
        R=rotation,
        t=-rotation @ eye,
    )


def front_camera(
    width: int = 514,
    height: int = 300,
    focal: float | None = None,
    distance: float | None = None,
    target=DEFAULT_TARGET,
    fov_deg: float = DEFAULT_FOV_DEG,
    extent: float = DEFAULT_EXTENT,
) -> PinholeCamera:
    """A camera in front of the body (on world +z, looking toward -z, image up = world +y).

    A body standing at the origin appears upright and facing the viewer, its left side
    (world +x) on the image right.

    Parameters
    ----------
    width, height : int
        Image size in pixels (default 514 x 300, landscape, as the kit's figures).
    focal : float, optional
        Focal length in pixels; default: the one giving a vertical field of view of
        ``fov_deg`` (40 degrees: 412 px at height 300).
    distance : float, optional
        Distance in metres from the target along world +z; default: the distance at which a
        vertical span of ``extent`` metres at the target's depth fills the image height
        (1.37 m for the defaults: hips to above the head, about 1.7 m across).
    target : (3,) array-like
        The point looked at (default ``(0, 0.1, 0)``, the chest of an SMPL-X body at the
        origin). Frame a whole 1.7 m body with e.g. ``target=(0, -0.3, 0), extent=2.0``.
    fov_deg : float
        Vertical field of view in degrees, used when ``focal`` is None.
    extent : float
        Vertical span in metres framed when ``distance`` is None.

    Returns
    -------
    PinholeCamera
    """
    if focal is None:
        focal = focal_from_fov(height, fov_deg)
    if distance is None:
        if not extent > 0:
            raise ValueError(f"extent: expected a positive span in metres, got {extent}")
        distance = (extent / 2.0) * focal / (height / 2.0)
    if not distance > 0:
        raise ValueError(f"distance: expected a positive distance in metres, got {distance}")
    target = np.asarray(target, dtype=np.float64).reshape(3)
    eye = target + np.array([0.0, 0.0, distance])
    return look_at(eye, target, width, height, focal)


def _rotation_y(angle_deg: float) -> np.ndarray:
    """(3, 3) rotation by ``angle_deg`` about world +y (right-handed: +z turns toward +x)."""
    # Written out, not roma: roma.euler_to_rotmat("y", ...) (and dexavatar.rotations') goes through
    # a quaternion and differs in float32 for 22 of 861 orbit angles checked, which would move the
    # committed orbit views and overlays by a bit; kept for their bit-identity.
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def orbit_camera(
    angle_deg: float, camera: PinholeCamera | None = None, target=DEFAULT_TARGET, **front_kwargs
) -> PinholeCamera:
    """``camera`` turned by ``angle_deg`` about the vertical (world y) axis through ``target``.

    Positive angles move a front camera toward the body's left (world +x): at 90 degrees it
    sees the body's left side, at 180 degrees its back. The intrinsics are unchanged.

    Parameters
    ----------
    angle_deg : float
        Turn in degrees.
    camera : PinholeCamera, optional
        The camera to turn; default ``front_camera(target=target, **front_kwargs)``.
    target : (3,) array-like
        A point on the vertical axis of the turn (only its x and z matter).
    **front_kwargs
        Passed to :func:`front_camera` when ``camera`` is None.

    Returns
    -------
    PinholeCamera
    """
    if camera is None:
        camera = front_camera(target=target, **front_kwargs)
    elif front_kwargs:
        raise ValueError(
            f"orbit_camera: expected either a camera or front_camera arguments, "
            f"got both (camera and {sorted(front_kwargs)})"
        )
    target = np.asarray(target, dtype=np.float64).reshape(3)
    turn = _rotation_y(angle_deg)
    center = target + turn @ (camera.center - target)
    rotation = camera.R @ turn.T
    return PinholeCamera(
        fx=camera.fx,
        fy=camera.fy,
        cx=camera.cx,
        cy=camera.cy,
        width=camera.width,
        height=camera.height,
        R=rotation,
        t=-rotation @ center,
    )


def _torch_of(points):
    """The torch module if ``points`` is a torch tensor, else None (never imports torch)."""
    torch = sys.modules.get("torch")
    if torch is not None and isinstance(points, torch.Tensor):
        return torch
    return None


def _check_points(points, name: str = "points") -> None:
    if points.ndim < 1 or points.shape[-1] != 3:
        raise ValueError(f"{name}: expected shape (..., 3), got {tuple(points.shape)}")


def world_to_camera(points, camera: PinholeCamera):
    """World points to camera coordinates, ``R @ X + t``.

    Parameters
    ----------
    points : (..., 3) numpy array or torch tensor
        World points in metres.
    camera : PinholeCamera

    Returns
    -------
    (..., 3) array of the same kind (and, for torch, dtype and device)
        Camera coordinates; the last entry is the depth along the viewing direction.
    """
    torch = _torch_of(points)
    if torch is None:
        points = np.asarray(points)
        _check_points(points)
        dtype = points.dtype if np.issubdtype(points.dtype, np.floating) else np.float64
        return (points @ camera.R.T.astype(dtype) + camera.t.astype(dtype)).astype(dtype, copy=False)
    _check_points(points)
    dtype = points.dtype if points.is_floating_point() else torch.float32
    rotation = torch.tensor(camera.R.tolist(), dtype=dtype, device=points.device)  # R is read-only
    translation = torch.tensor(camera.t.tolist(), dtype=dtype, device=points.device)
    return points.to(dtype) @ rotation.T + translation


def project(points, camera: PinholeCamera):
    """Project world points to pixels.

    Parameters
    ----------
    points : (..., 3) numpy array or torch tensor
        World points in metres, any leading batch dimensions, e.g. ``(B, V, 3)``.
    camera : PinholeCamera

    Returns
    -------
    (..., 2) array of the same kind
        ``(u, v)`` pixel coordinates (u to the right, v down). Differentiable for torch
        tensors. Points at or behind the camera plane (``Z <= 0``) give meaningless (or
        infinite) values; check ``world_to_camera(points, camera)[..., 2] > 0``.
    """
    cam = world_to_camera(points, camera)
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    torch = _torch_of(cam)
    if torch is not None:
        return torch.stack([camera.fx * x / z + camera.cx, camera.fy * y / z + camera.cy], dim=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([camera.fx * x / z + camera.cx, camera.fy * y / z + camera.cy], axis=-1)


def camera_to_opengl_pose(camera: PinholeCamera) -> np.ndarray:
    """Camera-to-world pose in the OpenGL convention (x right, y up, looking along -z).

    Parameters
    ----------
    camera : PinholeCamera

    Returns
    -------
    (4, 4) float64 array
        ``[[R_gl, c], [0, 0, 0, 1]]`` with ``c`` the camera centre and ``R_gl`` the OpenCV
        camera-to-world rotation ``R.T`` with its y and z axes flipped; the pose pyrender
        expects for a camera node.
    """
    pose = np.eye(4)
    pose[:3, :3] = camera.R.T @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = camera.center
    return pose


# ---------------------------------------------------------------- views of a body at the origin
def body_camera(width: int = 360, height: int = 600) -> PinholeCamera:
    """A front camera framing a whole standing SMPL-X body (pelvis at y ~ -0.35)."""
    return front_camera(width=width, height=height, target=(0.0, -0.35, 0.0), extent=2.0)


def wide_camera(width: int = 600, height: int = 520) -> PinholeCamera:
    """Front camera framing a T-posed body including the outstretched arms."""
    return front_camera(width=width, height=height, target=(0.0, -0.35, 0.0), extent=2.05)


def upper_body_camera(width: int = 300, height: int = 320) -> PinholeCamera:
    """A front camera framing the upper body and signer space of a body at the origin."""
    return front_camera(width=width, height=height, target=(0.0, 0.05, 0.0), extent=1.25)


def hand_camera(model, side: str = "right", pose=None, width: int = 320, height: int = 260):
    """A camera looking down-forward at one hand (world position from the posed wrist of
    ``model``, a :class:`~dexavatar.body_model.BodyModel`, in ``pose``: keyword parameters)."""
    out = model(**(pose or {}))
    J = out.joints[0].detach().numpy()
    wrist = J[20 if side == "left" else 21]
    tip = out.keypoints[0, 68 if side == "left" else 73].detach().numpy()
    centre = 0.5 * (wrist + tip)
    eye = centre + np.array([0.0, 0.22, 0.28])
    return look_at(eye, centre, width, height, focal=focal_from_fov(height, 40.0))


#: the hand close-ups' viewing direction (from the hand to the camera, world axes): in front of and
#: below the hand of a T-posed arm, so the camera looks at the palm (palms face down in the T-pose)
#: and sees the curled fingers and the thumb of a fist; the body is far outside the narrow view
HAND_CLOSEUP_DIRECTION = (0.0, -0.8, 0.6)


def framing_camera(
    points, direction, width: int = 320, height: int = 260, fill: float = 0.85, distance: float = 0.6
) -> PinholeCamera:
    """A camera ``distance`` metres from the centre of ``points``' bounding box along ``direction``,
    looking at it, its focal length set so the projected points span ``fill`` of the image (of its
    width or of its height, whichever they reach first)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    centre = 0.5 * (pts.min(0) + pts.max(0))
    d = np.asarray(direction, dtype=np.float64)
    eye = centre + distance * d / np.linalg.norm(d)
    unit = look_at(eye, centre, width, height, focal=1.0)
    uv = np.asarray(project(pts, unit))
    reach = max(
        np.abs(uv[:, 0] - (width - 1) / 2).max() / (width / 2), np.abs(uv[:, 1] - (height - 1) / 2).max() / (height / 2)
    )
    return look_at(eye, centre, width, height, focal=fill / max(reach, 1e-9))
