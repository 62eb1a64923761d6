"""Video input, MediaPipe detection, .pose files, initialisation, overlays and exports.

Everything is built here: a short clip rendered from the open model (hands raised, fingers
spread, palms to the camera), no file from ../shared is read.
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch

from dexavatar.camera import front_camera, project
from dexavatar.io.detections import DetectionFormatError, Keypoints2D
from dexavatar.render import rendering_available
from dexavatar.video.io import VideoInputError, read_frames, write_video

needs_render = pytest.mark.skipif(not rendering_available(), reason="off-screen rendering (OSMesa) unavailable")
HAS_MEDIAPIPE = importlib.util.find_spec("mediapipe") is not None
HAS_POSE_FORMAT = importlib.util.find_spec("pose_format") is not None
needs_mediapipe = pytest.mark.skipif(
    not HAS_MEDIAPIPE, reason="mediapipe not installed (in environment.txt: `make setup`)")
needs_pose_format = pytest.mark.skipif(
    not HAS_POSE_FORMAT, reason="pose-format not installed (in environment.txt: `make setup`)")

W, H, T = 384, 288, 6
BACKGROUND = (70, 90, 110)


def _hands_up_pose(model):
    """Left hand raised high (image right), right hand low and out; palms to the camera, fingers spread."""
    from dexavatar.anatomy import hand_angles_to_pose, hand_frames
    from dexavatar.anatomy.poses import axis_rotations
    from dexavatar.body_model.skeleton import joint_index

    body = torch.zeros(1, 21, 3)
    for joint, rot in (("left_shoulder", (("z", 20.0),)), ("left_elbow", (("z", 80.0),)),
                       ("left_wrist", (("x", -90.0),)), ("right_shoulder", (("z", 60.0),)),
                       ("right_elbow", (("z", -90.0),)), ("right_wrist", (("x", -90.0),))):
        body[0, joint_index(joint) - 1] = torch.as_tensor(axis_rotations(*rot), dtype=torch.float32)
    splay = {"index": -12.0, "middle": 0.0, "pinky": 20.0, "ring": 10.0, "thumb": -20.0}
    angles = np.zeros((15, 3))
    for i, finger in enumerate(("index", "middle", "pinky", "ring", "thumb")):
        angles[3 * i, 1] = splay[finger]
    frames = hand_frames(model)
    hands = {side: hand_angles_to_pose(torch.as_tensor(angles), side, frames).float()[None] for side in ("left", "right")}
    return {"body_pose": body, "left_hand_pose": hands["left"], "right_hand_pose": hands["right"]}


@pytest.fixture(scope="module")
def clip(body_model, tmp_path_factory):
    """A 6-frame mp4 of the model swaying sideways, its frames, and the projected model keypoints."""
    from dexavatar.render import render_mesh

    pose = _hands_up_pose(body_model)
    camera = front_camera(W, H, target=(0.0, 0.3, 0.0), extent=1.3)
    shift = torch.tensor([[0.015 * t - 0.04, 0.0, 0.0] for t in range(T)])
    with torch.no_grad():
        out = body_model(**{k: v.expand(T, *v.shape[1:]) for k, v in pose.items()}, transl=shift)
    vertices = out.vertices.numpy()
    frames = np.stack([render_mesh(v, body_model.faces_np, camera, background=BACKGROUND)[..., :3] for v in vertices])
    path = tmp_path_factory.mktemp("clip") / "signer.mp4"
    write_video(frames, path, fps=10)
    uv = project(out.keypoints.numpy(), camera)  # (T, 76, 2)
    return {"path": path, "frames": frames, "uv": uv, "vertices": vertices, "camera": camera,
            "faces": body_model.faces_np}


# ------------------------------------------------------------------------------------ video io
@needs_render
def test_read_frames_video_and_folder(clip, tmp_path):
    frames, fps = read_frames(clip["path"], progress=False)
    assert frames.shape == (T, H, W, 3) and frames.dtype == np.uint8
    assert fps == pytest.approx(10.0)
    assert np.abs(frames.astype(int) - clip["frames"].astype(int)).mean() < 6  # H.264 is lossy
    sub, fps2 = read_frames(clip["path"], max_frames=2, stride=2, progress=False)
    assert len(sub) == 2 and fps2 == pytest.approx(5.0)
    from PIL import Image

    folder = tmp_path / "frames"
    folder.mkdir()
    for t in (0, 1, 10):  # natural order: 10 comes last
        Image.fromarray(clip["frames"][min(t, T - 1)]).save(folder / f"frame_{t}.png")
    got, fps3 = read_frames(folder, progress=False, folder_fps=30)
    assert got.shape == (3, H, W, 3) and fps3 == 30
    np.testing.assert_array_equal(got[2], clip["frames"][T - 1])


def test_read_frames_errors(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    with pytest.raises(VideoInputError, match="broken.mp4"):
        read_frames(bad, progress=False)
    with pytest.raises(VideoInputError, match="no such file"):
        read_frames(tmp_path / "missing.mp4", progress=False)
    (tmp_path / "empty.mp4").write_bytes(b"")
    with pytest.raises(VideoInputError, match=r"empty.mp4: an empty file \(0 bytes\), not a video"):
        read_frames(tmp_path / "empty.mp4", progress=False)
    (tmp_path / "notes.mp4").write_text("hello, not a video\n")
    with pytest.raises(VideoInputError, match="notes.mp4: a text file \\(it starts 'hello, not a video'\\), not a video"):
        read_frames(tmp_path / "notes.mp4", progress=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(VideoInputError, match="no image frames"):
        read_frames(empty, progress=False)
    assert issubclass(VideoInputError, ValueError)


# ------------------------------------------------------------------------------------ mediapipe
@needs_mediapipe
@needs_render
def test_detect_holistic_on_rendered_clip(clip):
    from dexavatar.video.detect import detect_holistic

    frames, _ = read_frames(clip["path"], progress=False)
    kp, raw = detect_holistic(frames, progress=False, return_raw=True)
    assert isinstance(kp, Keypoints2D) and kp.layout == "coco_wholebody"
    assert kp.xy.shape == (T, 133, 2) and kp.image_size == (W, H)
    assert (kp.conf[:, [5, 6]] > 0.9).all(), "shoulders not confidently found"
    uv = clip["uv"]
    # body wrists (COCO 9 / 10 = model joints 20 / 21) and shoulders, person's left/right
    for coco, joint in ((5, 16), (6, 17), (9, 20), (10, 21)):
        err = np.linalg.norm(kp.xy[:, coco] - uv[:, joint], axis=-1)
        assert err.max() < 15, f"COCO {coco} vs model joint {joint}: errors {err.round(1)} px"
    left_found, right_found = kp.conf[:, 91] > 0, kp.conf[:, 112] > 0
    assert left_found.sum() >= T - 1 and right_found.sum() >= T - 1, (left_found, right_found)
    # hand roots at the model's wrists: MediaPipe's left hand is the person's left (image right)
    for start, joint, found in ((91, 20, left_found), (112, 21, right_found)):
        err = np.linalg.norm(kp.xy[found, start] - uv[found, joint], axis=-1)
        assert err.max() < 15, f"hand root {start}: errors {err.round(1)} px"
    assert (kp.xy[left_found, 91, 0] > W / 2).all() and (kp.xy[right_found, 112, 0] < W / 2).all()
    # fingertips: middle tip (COCO 91 + 12) near the model's left middle fingertip (keypoint 68)
    err = np.linalg.norm(kp.xy[left_found, 103] - uv[left_found, 68], axis=-1)
    assert err.max() < 15, f"left middle fingertip errors {err.round(1)} px"
    assert (kp.conf[:, 23:91] == 0).all()  # face left out
    assert raw["face"].shape == (T, 468, 3) and raw["found_face"].all()


@needs_mediapipe
def test_detect_holistic_no_person_and_offline_levels(tmp_path):
    from dexavatar.video.detect import DetectorUnavailable, detect_holistic

    rng = np.random.default_rng(1)
    frames = np.concatenate([np.full((2, 120, 160, 3), 128, np.uint8),
                             rng.integers(0, 256, (2, 120, 160, 3), dtype=np.uint8)])
    kp = detect_holistic(frames, progress=False)
    assert kp.num_frames == 4 and (kp.conf == 0).all() and (kp.xy == 0).all()
    with pytest.raises(DetectorUnavailable, match="model_complexity=1"):
        detect_holistic(frames[:1], model_complexity=2, progress=False)


def test_detect_without_mediapipe_names_the_install(monkeypatch):
    import builtins

    from dexavatar.video import detect

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name.startswith("mediapipe"):
            raise ImportError("No module named 'mediapipe'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(detect.DetectorUnavailable, match="environment.txt"):
        detect.detect_holistic(np.zeros((1, 8, 8, 3), np.uint8), progress=False)


# ------------------------------------------------------------------------------------ .pose files
def _write_pose(path, components, data, conf, width=640, height=480, fps=25.0):
    from pose_format import Pose
    from pose_format.numpy import NumPyPoseBody
    from pose_format.pose_header import PoseHeader, PoseHeaderDimensions

    header = PoseHeader(version=0.2, dimensions=PoseHeaderDimensions(width=width, height=height, depth=0),
                        components=components)
    body = NumPyPoseBody(fps=fps, data=data, confidence=conf)
    with open(path, "wb") as f:
        Pose(header, body).write(f)
    return path


def _holistic_components(with_hands=True):
    from pose_format.pose_header import PoseHeaderComponent

    from dexavatar.video.detect import MEDIAPIPE_HAND_NAMES, MEDIAPIPE_POSE_NAMES

    comps = [PoseHeaderComponent("POSE_LANDMARKS", list(MEDIAPIPE_POSE_NAMES), [(11, 12)], [(255, 0, 0)], "XYZC"),
             PoseHeaderComponent("FACE_LANDMARKS", [str(i) for i in range(468)], [(0, 1)], [(128, 0, 0)], "XYZC")]
    if with_hands:
        comps += [PoseHeaderComponent(n, list(MEDIAPIPE_HAND_NAMES), [(0, 1)], [(0, 255, 0)], "XYZC")
                  for n in ("LEFT_HAND_LANDMARKS", "RIGHT_HAND_LANDMARKS")]
    return comps


@needs_pose_format
def test_pose_file_holistic(tmp_path):
    from dexavatar.video.pose_file import load_pose_file

    n_points = 33 + 468 + 21 + 21
    rng = np.random.default_rng(2)
    values = rng.uniform(10, 400, (3, 1, n_points, 3)).astype(np.float32)
    conf = np.ones((3, 1, n_points), np.float32)
    conf[:, 0, :33] = 0.8
    mask = np.zeros_like(values, bool)
    mask[1, 0, 33 + 468:33 + 468 + 21] = True  # frame 1: left hand missing (masked)
    conf[1, 0, 33 + 468:33 + 468 + 21] = 0.0
    conf[2, 0, 33 + 468 + 21 + 5] = 0.0  # one right-hand point with confidence 0
    data = np.ma.masked_array(values, mask=mask)
    path = _write_pose(tmp_path / "holistic.pose", _holistic_components(), data, conf)
    kp = load_pose_file(path)
    assert kp.xy.shape == (3, 133, 2) and kp.image_size == (640, 480)
    np.testing.assert_allclose(kp.xy[:, 5], values[:, 0, 11, :2] - 0.5, atol=1e-4)  # L shoulder
    np.testing.assert_allclose(kp.xy[:, 10], values[:, 0, 16, :2] - 0.5, atol=1e-4)  # R wrist
    np.testing.assert_allclose(kp.conf[:, 5], 0.8, atol=1e-6)
    lh, rh = 33 + 468, 33 + 468 + 21
    np.testing.assert_allclose(kp.xy[0, 91:112], values[0, 0, lh:lh + 21, :2] - 0.5, atol=1e-4)
    np.testing.assert_allclose(kp.xy[2, 112 + 8], values[2, 0, rh + 8, :2] - 0.5, atol=1e-4)  # R index tip
    assert (kp.conf[1, 91:112] == 0).all() and (kp.conf[0, 91:112] == 1).all()
    assert kp.conf[2, 112 + 5] == 0 and kp.conf[2, 112 + 6] == 1
    assert (kp.conf[:, 23:91] == 0).all() and (kp.conf[:, [18, 21]] == 0).all()


@needs_pose_format
def test_pose_file_without_hands_and_openpose(tmp_path):
    from pose_format.utils.openpose import OpenPose_Components

    from dexavatar.video.pose_file import load_pose_file

    n = 33 + 468
    data = np.ma.masked_array(np.ones((2, 1, n, 3), np.float32))
    path = _write_pose(tmp_path / "nohands.pose", _holistic_components(with_hands=False), data, np.ones((2, 1, n)))
    with pytest.raises(DetectionFormatError, match=r"nohands\.pose.*LEFT_HAND_LANDMARKS.*FACE_LANDMARKS"):
        load_pose_file(path)
    with pytest.raises(DetectionFormatError, match="no such file"):
        load_pose_file(tmp_path / "absent.pose")
    (tmp_path / "junk.pose").write_bytes(b"\x01\x02garbage")
    with pytest.raises(DetectionFormatError, match="junk.pose"):
        load_pose_file(tmp_path / "junk.pose")

    counts = [len(c.points) for c in OpenPose_Components]  # 25, 70, 21, 21
    total = sum(counts)
    rng = np.random.default_rng(3)
    values = rng.uniform(0, 300, (2, 2, total, 2)).astype(np.float32)
    conf = np.full((2, 2, total), 0.9, np.float32)
    conf[:, 1] = 0.2  # the second person is less confident: person 0 is kept
    values[0, 0, 25 + 70 + 3] = np.nan  # a NaN left-hand point
    path = _write_pose(tmp_path / "openpose.pose", OpenPose_Components, np.ma.masked_array(values), conf)
    kp = load_pose_file(path)
    np.testing.assert_allclose(kp.xy[:, 5], values[:, 0, 5])  # LShoulder is BODY25 5
    np.testing.assert_allclose(kp.xy[:, 6], values[:, 0, 2])  # RShoulder is BODY25 2
    np.testing.assert_allclose(kp.xy[:, 23], values[:, 0, 25])  # face point 0
    np.testing.assert_allclose(kp.xy[1, 112:133], values[1, 0, 25 + 70 + 21:])
    assert kp.conf[0, 91 + 3] == 0 and kp.conf[0, 91 + 4] == pytest.approx(0.9)
    np.testing.assert_allclose(kp.conf[:, 1], 0.9, atol=1e-6)


# ------------------------------------------------------------------------------------ initialise
def test_camera_from_torso_recovers_depth_and_position(body_model):
    from dexavatar.video.initialise import camera_from_torso, video_camera

    size = (514, 300)
    camera = video_camera(size)
    T_ = 7
    true = np.stack([np.array([0.1 - 0.03 * t, -0.25 + 0.01 * t, -2.0 - 0.05 * t]) for t in range(T_)]).astype(np.float32)
    pose = {"body_pose": torch.zeros(T_, 21, 3)}
    pose["body_pose"][:, 16 - 1] = torch.tensor([0.0, 0.0, -1.1])  # left arm lowered (shoulders stay)
    betas = torch.zeros(T_, 10)
    betas[:, 0] = 1.0
    with torch.no_grad():
        out = body_model(**pose, betas=betas, transl=torch.as_tensor(true))
    from dexavatar.body_model.joint_maps import to_coco_wholebody

    coco, valid = to_coco_wholebody(out.keypoints.numpy())
    uv = project(coco, camera)
    conf = np.tile(valid.astype(np.float32), (T_, 1))
    conf[3] = 0.0  # a frame without a person
    conf[5, 6] = 0.0  # right shoulder missing: nose + left shoulder fallback
    cam, transl = camera_from_torso(uv, conf, size, body_model, betas=betas[0].numpy(), window=1)
    assert cam.fx == 514 and cam.width == 514 and cam.height == 300
    depth_err = np.abs(transl[:, 2] - true[:, 2]) / np.abs(true[:, 2])
    assert depth_err[[0, 1, 2, 4, 6]].max() < 0.01, depth_err
    assert depth_err[5] < 0.08, depth_err  # nose-height fallback is approximate
    sh_true = uv[:, [5, 6]].mean(1)
    with torch.no_grad():
        fit = body_model(**pose, betas=betas, transl=torch.as_tensor(transl)).keypoints.numpy()
    sh_fit = project(fit[:, [16, 17]], cam).mean(1)
    err = np.linalg.norm(sh_fit - sh_true, axis=-1)
    assert err[[0, 1, 2, 4, 6]].max() < 2.0, err
    assert np.all(np.isfinite(transl[3])) and abs(transl[3, 2] - (transl[2, 2] + transl[4, 2]) / 2) < 1e-3
    # the default median smoothing keeps a steady sequence close
    _, smooth = camera_from_torso(Keypoints2D(uv, conf, "coco_wholebody", size), body_model=body_model,
                                  betas=betas[0].numpy())
    assert (np.abs(smooth[:, 2] - true[:, 2]) / np.abs(true[:, 2])).max() < 0.08
    with pytest.raises(ValueError, match="no frame"):
        camera_from_torso(uv, np.zeros_like(conf), size, body_model)


def test_body_tilt_and_orientation_prior():
    from dexavatar.video.upright import body_tilt, orientation_prior

    r = np.radians
    go = np.array([[0, 0, 0], [0, 0, r(15)], [r(15), 0, 0], [0, r(30), 0], [0, 0, 0]], np.float32)
    bp = np.zeros((5, 21, 3), np.float32)
    bp[4, [2, 5, 8], 0] = r(10)  # the spine bent forward 3 x 10 degrees, the pelvis upright
    t = body_tilt(go, bp)
    assert np.allclose(t["tilt_deg"], [0, 15, 15, 0, 30], atol=1e-3), t["tilt_deg"]
    assert np.allclose(t["roll_deg"], [0, 15, 0, 0, 0], atol=1e-3) and np.allclose(t["pitch_deg"], [0, 0, 15, 0, 30], atol=1e-3)
    assert np.allclose(t["yaw_deg"], [0, 0, 0, 30, 0], atol=1e-3)
    assert np.allclose(t["orient_tilt_deg"], [0, 15, 15, 0, 0], atol=1e-3)  # orientation alone misses the spine
    # the prior: zero upright, one unit at one standard deviation, per camera axis
    g = torch.as_tensor(go[:4], dtype=torch.float64)
    p = orientation_prior(g, {"pitch": 15.0, "yaw": 30.0, "roll": 7.5})
    assert torch.allclose(p, torch.tensor([0.0, 4.0, 1.0, 1.0], dtype=torch.float64), atol=1e-6), p
    with pytest.raises(ValueError, match="positive pitch, yaw and roll"):
        orientation_prior(g, {"pitch": 0.0, "yaw": 1.0, "roll": 1.0})


def test_fit_orientation_recovers_a_lean_from_the_torso(body_model):
    """Keypoints of a body leaning 15 degrees sideways, arms in a pose unlike the held one: the
    torso stage recovers the lean; the arms (which it never uses) cannot turn it; a frame with
    no torso point stays upright."""
    from dexavatar.body_model.joint_maps import to_coco_wholebody
    from dexavatar.video.initialise import camera_from_torso, video_camera
    from dexavatar.video.upright import body_tilt, fit_orientation

    size = (384, 288)
    camera = video_camera(size)
    T_ = 4
    go = torch.zeros(T_, 3)
    go[:, 2] = float(np.radians(15.0))
    go[1, 2] = float(np.radians(-10.0))
    bp = torch.zeros(T_, 21, 3)
    bp[:, 16 - 1] = torch.tensor([0.0, 0.0, -1.1])  # left arm lowered
    bp[:, 19 - 1] = torch.tensor([0.0, -1.5, 0.0])  # right elbow bent
    transl = torch.tensor([0.05, -0.1, -2.2]).expand(T_, 3)
    with torch.no_grad():
        out = body_model(global_orient=go, body_pose=bp, transl=transl)
    coco, valid = to_coco_wholebody(out.keypoints.numpy())
    uv = project(coco, camera)
    conf = np.tile(valid.astype(np.float32), (T_, 1))
    conf[:, 11:] = 0.0
    conf[:, 91:] = 1.0  # hands seen
    conf[3, :7] = 0.0  # frame 3: no torso point, only the arms and hands
    conf[3, 5] = 1.0  # (one shoulder, so that the camera still places it)
    _, t0 = camera_from_torso(uv, conf, size, body_model, window=1)
    res = fit_orientation(uv, conf, camera, body_model, t0)  # held pose: zeros (arms in the T-pose)
    tilt = body_tilt(res["global_orient"])
    assert abs(tilt["roll_deg"][0] - 15.0) < 5.0 and abs(tilt["roll_deg"][2] - 15.0) < 5.0, tilt["roll_deg"]
    assert abs(tilt["roll_deg"][1] + 10.0) < 5.0, tilt["roll_deg"]
    assert np.abs(tilt["pitch_deg"][:3]).max() < 5.0 and np.abs(tilt["yaw_deg"][:3]).max() < 10.0, tilt
    assert tilt["tilt_deg"][3] < 5.0, tilt["tilt_deg"]  # one shoulder alone: the prior keeps it upright
    assert res["used"][:, 7:11].sum() == 0 and not res["hips_used"].any()
    # confident hips are used, doubtful ones are not
    conf2 = conf.copy()
    conf2[:, [11, 12]] = [0.9, 0.4]
    res2 = fit_orientation(uv, conf2, camera, body_model, t0)
    assert res2["used"][:, 11].all() and not res2["used"][:, 12].any() and res2["hips_used"].all()
    with pytest.raises(ValueError, match="expected keypoints"):
        fit_orientation(uv[:, :20], conf, camera, body_model, t0)


# ------------------------------------------------------------------------------------ export
def test_export_obj_and_gltf(body_model, tmp_path):
    import trimesh

    from dexavatar.io.meshes import export_gltf, export_obj_sequence, read_glb_json

    faces = body_model.faces_np
    with torch.no_grad():
        v = body_model(body_pose=torch.randn(3, 21, 3) * 0.1).vertices.numpy()
    paths = export_obj_sequence(v, faces, tmp_path / "objs")
    assert [p.name for p in paths] == ["frame_000000.obj", "frame_000001.obj", "frame_000002.obj"]
    mesh = trimesh.load(paths[1], process=False, force="mesh")
    assert mesh.vertices.shape == v[1].shape and len(mesh.faces) == len(faces)
    np.testing.assert_allclose(mesh.vertices, v[1], atol=2e-6)

    glb = export_gltf(v, faces, tmp_path / "fit.glb", fps=10)
    gltf, binary = read_glb_json(glb)
    V = v.shape[1]
    prim = gltf["meshes"][0]["primitives"][0]
    acc = gltf["accessors"]
    assert acc[prim["attributes"]["POSITION"]]["count"] == V and acc[prim["indices"]]["count"] == faces.size
    assert len(prim["targets"]) == 2 and all(acc[t["POSITION"]]["count"] == V for t in prim["targets"])
    sampler = gltf["animations"][0]["samplers"][0]
    assert acc[sampler["input"]]["count"] == 3 and acc[sampler["output"]]["count"] == 3 * 2
    assert len(binary) == gltf["buffers"][0]["byteLength"]
    # frame 2 = base + target 1, decoded from the binary chunk
    def read(i):
        view = gltf["bufferViews"][acc[i]["bufferView"]]
        return np.frombuffer(binary, np.float32, acc[i]["count"] * 3, view["byteOffset"]).reshape(-1, 3)
    np.testing.assert_allclose(read(prim["attributes"]["POSITION"]) + read(prim["targets"][1]["POSITION"]), v[2], atol=1e-5)
    assert glb.stat().st_size < 12 * V * 3 + 4 * faces.size + 10_000
    loaded = trimesh.load(glb, force="mesh", process=False)
    assert len(loaded.vertices) == V
    single = export_gltf(v[0], faces, tmp_path / "one.glb")
    assert "animations" not in read_glb_json(single)[0]


# ------------------------------------------------------------------------------------ overlays
@needs_render
def test_overlay_and_side_by_side_videos(clip, tmp_path):
    from dexavatar.video.overlay import overlay_frames, overlay_video, side_by_side_video

    frames, vertices, camera = clip["frames"][:3], clip["vertices"][:3], clip["camera"]
    blank = np.zeros_like(frames)
    kp = np.concatenate([clip["uv"][:3, :10], np.ones((3, 10, 1))], axis=-1)
    images = overlay_frames(blank, vertices, clip["faces"], camera, keypoints=kp, progress=False)
    assert images.shape == frames.shape and images.reshape(3, -1).max(1).min() > 0
    path = overlay_video(frames, vertices, clip["faces"], camera, tmp_path / "overlay.mp4", fps=5,
                         progress=False)
    got, _ = read_frames(path, progress=False)
    assert got.shape == frames.shape
    path = side_by_side_video(frames, vertices, clip["faces"], camera, tmp_path / "sbs.mp4", fps=5,
                              progress=False)
    got, _ = read_frames(path, progress=False)
    assert len(got) == 3 and got.shape[2] > 2 * W
    with pytest.raises(ValueError, match="camera"):
        overlay_video(frames[:, :100], vertices, clip["faces"], camera, tmp_path / "x.mp4", progress=False)
