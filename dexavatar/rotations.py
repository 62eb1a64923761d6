"""Rotation conversions on numpy arrays, through roma (the kit's one rotation back-end).

roma works on torch tensors; these wrappers take array-likes, compute in float64 and return
float64 numpy arrays of the same leading shape, for the numpy call sites of the kit (the synthetic
world, the regressor formats, the video start values). Torch code calls roma directly.

- :func:`rotvec_to_rotmat` / :func:`rotmat_to_rotvec`: axis-angle ``(..., 3)`` <-> matrices
  ``(..., 3, 3)`` (rotation vectors of norm <= π; matrices off SO(3) are projected first);
- :func:`axis_angle_to_rotmat`: matrices about unit ``axis`` by ``angle`` radians (broadcast);
- :func:`euler_to_rotmat` / :func:`euler_to_rotvec`: Euler angles in a roma convention string
  (upper case intrinsic, ``"XYZ"``: R = Rx Ry Rz; lower case extrinsic), degrees by default;
- :func:`rotvec_composition`: the rotation vector of ``R_1 R_2 ... R_n``.

Bit-identity: the embedded corpora (and through them the shipped priors' data hashes and the
committed numbers) were generated with scipy's ``Rotation``. Where roma's own route gives other
last bits, and those reach float32 values of the corpora, the wrapper builds the same numbers
with roma's primitives instead (the Euler quaternions; the SO(3) projection); each place says so.

Foundation layer: imports nothing of the kit.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

__all__ = [
    "rotvec_to_rotmat",
    "rotmat_to_rotvec",
    "axis_angle_to_rotmat",
    "euler_to_rotmat",
    "euler_to_rotvec",
    "rotvec_composition",
]


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def rotvec_to_rotmat(rotvec) -> np.ndarray:
    """Axis-angle ``(..., 3)`` (radians) -> rotation matrices ``(..., 3, 3)``, float64
    (``roma.rotvec_to_rotmat``)."""
    return roma.rotvec_to_rotmat(_t(rotvec)).numpy()


def rotmat_to_rotvec(R) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` -> axis-angle ``(..., 3)`` of norm <= π, float64
    (``roma.rotmat_to_rotvec``).

    Matrices that are not orthonormal (``R Rᵀ`` off the identity by more than 1e-12, as products
    of many joint rotations and float32 files are) are first replaced by the nearest rotation
    ``U Vᵀ`` of their SVD, as scipy's ``Rotation.from_matrix`` does: without it the rotation
    vector of a matrix off SO(3) by ε moves by about ε (1e-8 for the signing world's arms).
    """
    R = np.array(R, dtype=np.float64)
    off = ~np.isclose(R @ np.swapaxes(R, -1, -2), np.eye(3), rtol=1e-5, atol=1e-12).all(axis=(-2, -1))
    if off.any():
        # numpy's SVD, not roma.special_procrustes: torch's SVD differs in the last bits, which
        # changes float32 values of the hand corpus (its near-zero wrist components)
        U, _, Vt = np.linalg.svd(R[off])
        U[np.linalg.det(U @ Vt) < 0, :, -1] *= -1.0  # a reflection's nearest rotation
        R[off] = U @ Vt
    return roma.rotmat_to_rotvec(torch.as_tensor(R)).numpy()


def axis_angle_to_rotmat(axis, angle) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` about unit ``axis (..., 3)`` by ``angle (...)`` radians
    (shapes broadcast), float64."""
    axis = np.asarray(axis, dtype=np.float64)
    angle = np.asarray(angle, dtype=np.float64)
    return rotvec_to_rotmat(axis * angle[..., None])


def _euler_unitquat(convention: str, angles, degrees: bool) -> torch.Tensor:
    """Unit quaternions (XYZW) of Euler angles: one elementary quaternion per axis, composed with
    ``roma.quat_product``.

    Not ``roma.euler_to_unitquat``: it builds the elementary quaternions through a sinc of the
    angle, and its rotation matrices differ from scipy's ``from_euler`` in the last bits, which
    reach float32 values of the hand corpus. Here (sin, cos) of the half angles are numpy's and
    the products come in scipy's order, which gives scipy's matrices bit for bit.
    """
    if not convention or len(convention) > 3 or not (set(convention) <= set("XYZ") or set(convention) <= set("xyz")):
        raise ValueError(
            f"Euler convention: 1 to 3 axes, all of 'XYZ' (intrinsic) or all of 'xyz' (extrinsic), got {convention!r}"
        )
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1:] != (len(convention),):
        raise ValueError(
            f"Euler angles: expected a last dimension of {len(convention)} for {convention!r}, got shape {angles.shape}"
        )
    half = (np.radians(angles) if degrees else angles) / 2.0
    s, c = np.sin(half), np.cos(half)
    quats = []
    for i, axis in enumerate(convention.upper()):
        qi = np.zeros(angles.shape[:-1] + (4,))
        qi[..., "XYZ".index(axis)] = s[..., i]
        qi[..., 3] = c[..., i]
        quats.append(torch.as_tensor(qi))
    q = quats[0]
    for p in quats[1:]:  # intrinsic: q p (later axes in the rotated frame); extrinsic: p q
        q = roma.quat_product(q, p) if convention.isupper() else roma.quat_product(p, q)
    return q


def euler_to_rotmat(convention: str, angles, degrees: bool = True) -> np.ndarray:
    """Euler angles ``(..., D)`` (one per axis of ``convention``, e.g. ``"XYZ"`` intrinsic, R =
    Rx Ry Rz) -> rotation matrices ``(..., 3, 3)``, float64; degrees unless ``degrees=False``
    (``roma.unitquat_to_rotmat``; the quaternions as :func:`_euler_unitquat` says)."""
    return roma.unitquat_to_rotmat(_euler_unitquat(convention, angles, degrees)).numpy()


def euler_to_rotvec(convention: str, angles, degrees: bool = True) -> np.ndarray:
    """Euler angles ``(..., D)`` -> axis-angle ``(..., 3)`` of norm <= π (see :func:`euler_to_rotmat`),
    float64 (``roma.unitquat_to_rotvec``)."""
    return roma.unitquat_to_rotvec(_euler_unitquat(convention, angles, degrees)).numpy()


def rotvec_composition(rotvecs) -> np.ndarray:
    """Axis-angle ``(..., 3)`` of norm <= π of the product ``R_1 R_2 ... R_n`` of the rotation
    vectors ``rotvecs`` (a non-empty sequence of ``(..., 3)``), float64 (``roma.rotvec_composition``)."""
    rotvecs = [_t(r) for r in rotvecs]
    if len(rotvecs) == 1:  # roma.rotvec_composition wants two or more
        return roma.unitquat_to_rotvec(roma.rotvec_to_unitquat(rotvecs[0])).numpy()
    return roma.rotvec_composition(rotvecs).numpy()
