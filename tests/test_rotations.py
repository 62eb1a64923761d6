"""dexavatar.rotations, the numpy face of roma, against scipy's Rotation as a reference."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dexavatar import rotations as rot


@pytest.fixture(scope="module")
def rotvecs():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(500, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True) * rng.uniform(0.0, np.pi, (500, 1))


def test_rotvec_and_matrix_round_trip(rotvecs):
    R = rot.rotvec_to_rotmat(rotvecs.reshape(5, 100, 3))
    assert R.shape == (5, 100, 3, 3) and R.dtype == np.float64
    np.testing.assert_allclose(R.reshape(-1, 3, 3), Rotation.from_rotvec(rotvecs).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.rotmat_to_rotvec(R).reshape(-1, 3), rotvecs, atol=1e-9)
    assert rot.rotvec_to_rotmat([0.0, 0.0, 0.5]).shape == (3, 3) and rot.rotmat_to_rotvec(np.eye(3)).shape == (3,)


def test_matrices_off_so3_are_projected_first(rotvecs):
    """Like scipy's from_matrix: a matrix off SO(3) (float32 files, long products) gives the rotation
    vector of its nearest rotation."""
    R = Rotation.from_rotvec(rotvecs).as_matrix()
    noisy = R + np.random.default_rng(1).normal(0.0, 1e-6, R.shape)
    np.testing.assert_allclose(rot.rotmat_to_rotvec(noisy), Rotation.from_matrix(noisy).as_rotvec(), atol=1e-12)
    f32 = R.astype(np.float32)
    np.testing.assert_allclose(rot.rotmat_to_rotvec(f32), Rotation.from_matrix(f32.astype(np.float64)).as_rotvec(),
                               atol=1e-12)


def test_axis_angle_euler_and_composition(rotvecs):
    axis = np.array([0.0, 0.6, 0.8])
    angle = np.linspace(-3.0, 3.0, 7)
    np.testing.assert_allclose(rot.axis_angle_to_rotmat(axis, angle),
                               Rotation.from_rotvec(axis * angle[:, None]).as_matrix(), atol=1e-12)
    deg = np.random.default_rng(2).uniform(-170.0, 170.0, (50, 3))
    for conv in ("XYZ", "xyz", "ZYX"):
        np.testing.assert_allclose(rot.euler_to_rotmat(conv, deg),
                                   Rotation.from_euler(conv, deg, degrees=True).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(rot.euler_to_rotvec(conv, deg),
                                   Rotation.from_euler(conv, deg, degrees=True).as_rotvec(), atol=1e-9)
    a, b = rotvecs[:250], rotvecs[250:]
    np.testing.assert_allclose(rot.rotvec_composition([a, b]),
                               (Rotation.from_rotvec(a) * Rotation.from_rotvec(b)).as_rotvec(), atol=1e-9)
    # one rotation: its canonical rotation vector (norm <= pi)
    np.testing.assert_allclose(rot.rotvec_composition([[0.0, 0.0, 1.5 * np.pi]]), [0.0, 0.0, -0.5 * np.pi], atol=1e-12)
