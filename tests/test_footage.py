"""Footage framed as people film themselves (dexavatar.synthetic.footage) and fit-video on it
(dexavatar.video.benchmark): the framings put the joints where a webcam / phone puts them, a
close-up with the hand at the face is fitted with the hand on the detection, and a fitted hand
far from a confident detection is flagged (report.json, overlay).

Everything is rendered here from the open model; the priors are the ones shipped with the kit
(nothing is trained), as ``dexavatar fit-video`` uses them on a fresh clone.
"""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from dexavatar.render import rendering_available

needs_render = pytest.mark.skipif(not rendering_available(), reason="off-screen rendering (OSMesa) unavailable")
needs_mediapipe = pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None,
                                     reason="mediapipe not installed (in environment.txt: `make setup`)")


@pytest.fixture(scope="module")
def shipped_priors(body_model, tmp_path_factory):
    """The DexAvatar preset's shipped priors, looked up from an empty results folder."""
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEXAVATAR_RESULTS", str(tmp_path_factory.mktemp("results")))
        return load_priors(load_method("dexavatar"), body_model, train_if_missing="fit", shipped=True)


def test_motion_reaches_its_locations(body_model):
    from dexavatar.synthetic.footage import footage_motion
    from dexavatar.synthetic.signing_space import rest_joints, signer_location

    m = footage_motion(body_model, "face", dominant="right")
    T = len(m["body_pose"])
    assert m["body_pose"].shape == (T, 21, 3) and m["right_hand_pose"].shape == (T, 15, 3)
    import torch

    with torch.no_grad():
        out = body_model(body_pose=torch.as_tensor(m["body_pose"], dtype=torch.float32))
    wrist = out.joints[:, 21].double().numpy()
    J0 = rest_joints(body_model, np.zeros((1, 10)))[0]
    for loc in ("chin", "forehead"):
        t = np.flatnonzero(m["locations"] == loc)
        assert len(t) > 0
        target = J0[9] + signer_location(J0, loc, "right")  # the sway moves the torso a little
        assert np.linalg.norm(wrist[t].mean(0) - target) < 0.06, loc
    # the elbow is strongly bent while the hand is at the chin
    el = out.joints[:, 19].double().numpy()
    sh = out.joints[:, 17].double().numpy()
    t = np.flatnonzero(m["locations"] == "chin")
    upper, fore = el[t] - sh[t], wrist[t] - el[t]
    cos = np.sum(upper * fore, -1) / np.linalg.norm(upper, axis=-1) / np.linalg.norm(fore, axis=-1)
    assert np.degrees(np.arccos(cos)).min() > 90


@needs_render
def test_framings_put_the_joints_where_users_cameras_do(body_model):
    from dexavatar.synthetic.footage import FRAMINGS, render_footage

    clips = {f: render_footage(body_model, f, "face", max_frames=24) for f in FRAMINGS}
    for name, c in clips.items():
        W, H = FRAMINGS[name].size
        assert c.frames.shape == (24, H, W, 3) and c.frames.dtype == np.uint8
        assert 0 < c.uv[0, 15, 1] < H * 0.35, name  # the head near the top
    at_chin = np.flatnonzero(clips["webcam"].locations == "chin")
    assert len(at_chin)
    wc = clips["webcam"]
    assert (wc.uv[:, 18, 1] > wc.frames.shape[1]).all()  # webcam: the resting elbow below the frame
    assert (wc.uv[:, 20, 1] > wc.frames.shape[1]).all()  # and the resting hand
    assert (wc.uv[at_chin, 21, 1] < wc.frames.shape[1] / 2).all()  # the signing hand at the face
    up = clips["upper"]
    assert ((up.uv[:, 16:22] > 0) & (up.uv[:, 16:22] < [640, 480])).all()  # the control: the arms in view
    wh = clips["whole"]
    assert (wh.uv[:, 7:9, 1] < 960).all() and (wh.uv[:, 7:9, 1] > 800).all()  # a whole-body photo: the ankles in


@needs_render
@needs_mediapipe
@pytest.mark.slow
def test_close_up_hand_at_the_face_is_fitted_on_the_hand(body_model, shipped_priors):
    """A selfie close-up: the dominant hand goes to the chin with the elbow bent at the image's
    lower edge. Measured on this clip (24 frames, shipped priors): hands 13.9 px, no frame more
    than 100 px off, UBody(-F) 120 mm; before the body init held the translation and reached the
    hand (arm left down): hands 30-260 px with frames 145-850 px off, UBody(-F) 200-250 mm. The
    bounds leave room for run-to-run changes of the renderer and MediaPipe."""
    from dexavatar.video.benchmark import run_footage_benchmark

    keep = {}
    rows = run_footage_benchmark(["selfie"], ["face"], max_frames=24, body_model=body_model, priors=shipped_priors,
                                 progress=False, keep=keep)
    row = rows.iloc[0]
    assert row["hand_frames"] >= 8
    assert row["reproj_hands_px"] < 25.0
    assert row["lost_hand_frames"] <= 1
    assert row["UBody(-F)"] < 180.0
    clip, fit = keep["selfie_face"]
    assert fit.report["hands_far"]["threshold_px"] == pytest.approx(72.0)
    assert len(fit.report["hands_far"]["frames"]) <= 1
    assert fit.report["threads"] >= 1


def test_a_hand_far_from_its_detection_is_flagged(body_model):
    """hands_far: a frame whose confident right-hand detection sits 200 px from the fitted hand
    is flagged; frames on the detection, and hands without a confident detection, are not."""
    import torch

    from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
    from dexavatar.camera import project
    from dexavatar.fitting.fit import FitResult
    from dexavatar.fitting.observations import SignObservations
    from dexavatar.video.fit_video import hands_far
    from dexavatar.video.initialise import video_camera

    T = 4
    params = {"betas": np.zeros(10, np.float32), "global_orient": np.zeros((T, 3), np.float32),
              "transl": np.tile(np.float32([0.0, 0.2, -2.0]), (T, 1)), "body_pose": np.zeros((T, 21, 3), np.float32),
              "left_hand_pose": np.zeros((T, 15, 3), np.float32), "right_hand_pose": np.zeros((T, 15, 3), np.float32)}
    camera = video_camera((640, 480))
    with torch.no_grad():
        kp = body_model(**{k: torch.as_tensor(v) for k, v in params.items() if k != "betas"}).keypoints.numpy()
    uv, valid = select(project(kp.astype(np.float64), camera), COCO_WHOLEBODY)
    conf = np.where(valid[None], 1.0, 0.0).repeat(T, 0).astype(np.float32)
    uv = uv.copy()
    uv[2, 112:133] += [0.0, -200.0]  # frame 2: the right hand detected 200 px above the fitted one
    uv[3, 91:112] += [0.0, -200.0]
    conf[3, 91:112] = 0.2  # frame 3: the left hand far, but not confidently detected
    obs = SignObservations("s", uv.astype(np.float32), conf, camera, dict(params))
    result = FitResult("s", "m", params)
    far = hands_far(result, obs, body_model, (640, 480))
    assert far["frames"] == [2]
    assert far["threshold_px"] == pytest.approx(48.0)
    assert far["per_frame_px"]["right"][2] == pytest.approx(200.0, abs=1e-3)
    assert np.isnan(far["per_frame_px"]["left"][3]) and far["per_frame_px"]["right"][0] < 1e-3


def test_a_frame_that_lost_its_torso_is_refit(body_model, shipped_priors):
    """refit_lost_frames: a frame whose fitted spine folded (the head 100+ px from its detection,
    the initialisation on it) is found, fitted again from the initialisation and flagged; the
    other frames keep their fit."""
    import torch

    from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
    from dexavatar.camera import project
    from dexavatar.fitting.fit import FitResult
    from dexavatar.fitting.methods import load_method
    from dexavatar.fitting.observations import SignObservations
    from dexavatar.video.initialise import video_camera
    from dexavatar.video.refit import TORSO_LOST_SHARE, refit_lost_frames, torso_lost

    T = 3
    params = {"betas": np.zeros(10, np.float32), "global_orient": np.zeros((T, 3), np.float32),
              "transl": np.tile(np.float32([0.0, -0.2, -1.2]), (T, 1)), "body_pose": np.zeros((T, 21, 3), np.float32),
              "left_hand_pose": np.zeros((T, 15, 3), np.float32), "right_hand_pose": np.zeros((T, 15, 3), np.float32)}
    camera = video_camera((640, 480))
    with torch.no_grad():
        kp = body_model(**{k: torch.as_tensor(v) for k, v in params.items() if k != "betas"}).keypoints.numpy()
    uv, valid = select(project(kp.astype(np.float64), camera), COCO_WHOLEBODY)
    conf = np.where(valid[None], 1.0, 0.0).repeat(T, 0).astype(np.float32)
    obs = SignObservations("s", uv.astype(np.float32), conf, camera, {k: v.copy() for k, v in params.items()})
    folded = {k: v.copy() for k, v in params.items()}
    folded["body_pose"][1, [2, 5, 8]] = [0.7, 0.0, 0.0]  # frame 1: spine1-3 bent forward 40 degrees each
    result = FitResult("s", "m", folded, flags=[[] for _ in range(T)])
    lost = torso_lost(result, obs, body_model, 480)
    assert lost["frames"] == [1]
    assert lost["fit_px"][1] > TORSO_LOST_SHARE * 480 and lost["init_px"][1] < 1.0
    method = load_method("dexavatar", lbfgs={"iterations": 10})
    fixed, info = refit_lost_frames(result, obs, method, body_model, shipped_priors, 480)
    assert info["frames"] == [1] and info["kept"] == [1]
    assert info["torso_px_after"][0] < 0.5 * TORSO_LOST_SHARE * 480
    assert fixed.flags[1] == ["refit_torso_lost"] and fixed.flags[0] == []
    np.testing.assert_array_equal(fixed.params["body_pose"][[0, 2]], folded["body_pose"][[0, 2]])
    assert not np.allclose(fixed.params["body_pose"][1], folded["body_pose"][1])


@needs_render
def test_overlay_marks_frames(body_model):
    import torch

    from dexavatar.camera import front_camera
    from dexavatar.video.overlay import MARK_COLOR, overlay_frames

    with torch.no_grad():
        v = body_model().vertices.numpy()
    v = np.repeat(v, 2, 0)
    frames = np.full((2, 120, 160, 3), 100, np.uint8)
    out = overlay_frames(frames, v, body_model.faces_np, front_camera(160, 120), progress=False,
                         marked=[False, True])
    assert (out[1, 0, 80] == MARK_COLOR).all() and (out[1, 60, 0] == MARK_COLOR).all()
    assert not (out[0, 0, 80] == MARK_COLOR).all()
    with pytest.raises(ValueError, match="marked"):
        overlay_frames(frames, v, body_model.faces_np, front_camera(160, 120), progress=False, marked=[True])
