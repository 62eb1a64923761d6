"""Tests of dexavatar.camera: conventions (OpenCV camera, SMPL-X world), numpy/torch parity."""
import numpy as np
import pytest
import torch

from dexavatar.camera import (
    PinholeCamera,
    camera_to_opengl_pose,
    focal_from_fov,
    front_camera,
    look_at,
    orbit_camera,
    project,
    world_to_camera,
)


def _on_axis(camera: PinholeCamera, depth: float) -> np.ndarray:
    """The world point ``depth`` metres along the camera's viewing direction."""
    return camera.center + depth * camera.R[2]


def test_front_camera_defaults_are_documented_values():
    camera = front_camera()
    assert (camera.width, camera.height) == (514, 300)
    assert camera.fx == pytest.approx(focal_from_fov(300, 40.0)) == pytest.approx(412.1, abs=0.1)
    assert camera.center == pytest.approx([0.0, 0.1, 0.5 * camera.fx / 150.0])
    assert project(np.array([0.0, 0.1, 0.0]), camera) == pytest.approx([camera.cx, camera.cy])


@pytest.mark.parametrize("camera", [
    front_camera(),
    front_camera(width=320, height=240, focal=500.0, distance=3.0, target=(0.2, -0.3, 0.1)),
    orbit_camera(37.0),
    PinholeCamera(fx=300.0, fy=320.0, cx=10.0, cy=200.0, width=64, height=48,
                  R=orbit_camera(-120.0).R, t=np.array([0.1, 0.2, 3.0])),
])
def test_viewing_direction_projects_to_principal_point(camera):
    for depth in (0.5, 2.0, 10.0):
        assert project(_on_axis(camera, depth), camera) == pytest.approx([camera.cx, camera.cy], abs=1e-9)


def test_front_camera_body_left_is_image_right_and_up_is_image_up():
    camera = front_camera()
    centre, left, up = project(np.array([[0.0, 0.1, 0.0], [0.3, 0.1, 0.0], [0.0, 0.4, 0.0]]), camera)
    assert left[0] > centre[0] + 10 and left[1] == pytest.approx(centre[1])
    assert up[1] < centre[1] - 10 and up[0] == pytest.approx(centre[0])
    # The camera stands in front of the body (on world +z) and looks toward -z.
    assert camera.center[2] > 0 and camera.R[2] == pytest.approx([0.0, 0.0, -1.0])


def test_rotation_is_proper():
    for camera in (front_camera(), orbit_camera(73.0), look_at((1, 2, 3), (0, 0, 0), 10, 10, 5.0)):
        assert camera.R @ camera.R.T == pytest.approx(np.eye(3))
        assert np.linalg.det(camera.R) == pytest.approx(1.0)


def test_orbit_camera_turns_about_vertical_axis():
    front = front_camera()
    assert orbit_camera(0.0).R == pytest.approx(front.R)
    assert orbit_camera(360.0).center == pytest.approx(front.center)
    left = orbit_camera(90.0)  # toward the body's left (world +x)
    target = np.array([0.0, 0.1, 0.0])
    assert left.center == pytest.approx(target + [np.linalg.norm(front.center - target), 0.0, 0.0])
    assert project(target, left) == pytest.approx([left.cx, left.cy])
    # Seen from the body's left, the body's front (+z) is on the image left.
    assert project(target + [0.0, 0.0, 0.2], left)[0] < left.cx
    back = orbit_camera(180.0)
    assert project(target + [0.2, 0.0, 0.0], back)[0] < back.cx  # mirror of the front view
    # Turning a given camera keeps its intrinsics.
    custom = front_camera(width=100, height=80, focal=90.0)
    turned = orbit_camera(45.0, camera=custom)
    assert (turned.fx, turned.cx, turned.width, turned.height) == (90.0, custom.cx, 100, 80)


def test_numpy_and_torch_agree_with_batch_dims():
    camera = orbit_camera(20.0)
    rng = np.random.default_rng(0)
    points = rng.normal(scale=0.3, size=(2, 5, 7, 3))
    expected = project(points, camera)
    assert expected.shape == (2, 5, 7, 2)
    got = project(torch.from_numpy(points), camera)
    assert isinstance(got, torch.Tensor) and got.dtype == torch.float64
    assert got.numpy() == pytest.approx(expected, abs=1e-9)
    got32 = project(torch.from_numpy(points).float(), camera)
    assert got32.dtype == torch.float32 and got32.numpy() == pytest.approx(expected, abs=1e-3)
    assert project(points[0, 0, 0], camera).shape == (2,)
    assert world_to_camera(points, camera).shape == points.shape


def test_torch_gradients_flow():
    camera = front_camera()
    points = torch.tensor([[0.1, 0.2, -0.3], [0.0, 0.1, 0.0]], dtype=torch.float64, requires_grad=True)
    uv = project(points, camera)
    uv[:, 0].sum().backward()
    # front camera: u = fx * x / (d - z) + cx  ->  du/dx = fx / depth.
    depth = world_to_camera(points.detach(), camera)[:, 2]
    assert points.grad[:, 0].numpy() == pytest.approx((camera.fx / depth).numpy())
    assert torch.all(torch.isfinite(points.grad))
    assert points.grad[:, 2].abs().sum() > 0  # depth changes u for off-centre points


def test_camera_to_opengl_pose():
    camera = orbit_camera(30.0)
    pose = camera_to_opengl_pose(camera)
    assert pose.shape == (4, 4) and pose[3] == pytest.approx([0, 0, 0, 1])
    assert pose[:3, 3] == pytest.approx(camera.center)
    assert pose[:3, 0] == pytest.approx(camera.R[0])    # x: image right
    assert pose[:3, 1] == pytest.approx(-camera.R[1])   # y: image up
    assert -pose[:3, 2] == pytest.approx(camera.R[2])   # looks along -z
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)


def test_camera_is_frozen_and_read_only():
    camera = front_camera()
    with pytest.raises(AttributeError):
        camera.fx = 1.0
    with pytest.raises(ValueError):
        camera.R[0, 0] = 2.0
    assert camera.K == pytest.approx(np.array([[camera.fx, 0, camera.cx], [0, camera.fy, camera.cy], [0, 0, 1]]))


@pytest.mark.parametrize("kwargs, message", [
    (dict(R=np.eye(4)), "expected shape (3, 3)"),
    (dict(R=np.diag([1.0, 1.0, -1.0])), "expected a rotation"),
    (dict(t=np.zeros(2)), "expected shape (3,)"),
    (dict(fx=-1.0), "positive focal"),
    (dict(width=0), "positive integer"),
])
def test_camera_validation(kwargs, message):
    args = dict(fx=100.0, fy=100.0, cx=50.0, cy=50.0, width=100, height=100) | kwargs
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        PinholeCamera(**args)


def test_input_errors_name_expectation():
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 3\), got \(4, 2\)"):
        project(np.zeros((4, 2)), front_camera())
    with pytest.raises(ValueError, match="eye and target to differ"):
        look_at((0, 0, 0), (0, 0, 0), 10, 10, 5.0)
    with pytest.raises(ValueError, match="not parallel"):
        look_at((0, 1, 0), (0, 0, 0), 10, 10, 5.0)
    with pytest.raises(ValueError, match="either a camera or"):
        orbit_camera(10.0, camera=front_camera(), width=10)
