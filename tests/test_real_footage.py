"""Issue 19: real footage. Input orientation metadata, the bad-fit flag, one image (+ OpenPose
JSON), the MediaPipe Hands fallback with gap bridging, and the clip's body shape.

Everything is rendered here from the open model; nothing from ../shared is read. The priors are
tiny ones trained into a temporary results folder (as in test_fit_video.py).
"""
from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
import torch

from dexavatar.io.detections import Keypoints2D
from dexavatar.render import rendering_available

needs_render = pytest.mark.skipif(not rendering_available(), reason="off-screen rendering (OSMesa) unavailable")
needs_mediapipe = pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None,
                                     reason="mediapipe not installed (in environment.txt: `make setup`)")
ITER = {"lbfgs": {"iterations": 3}, "latent_init": "encode"}
#: betas of the open model for a signer 20 % taller than the mean at the mean shoulder width
#: (found by a grid search over the first two components: height x1.200, shoulder width x1.001)
TALL_BETAS = np.array([2.9, 3.2, 0, 0, 0, 0, 0, 0, 0, 0], np.float32)
#: the shape test's view: portrait, the whole body (head to ankles) in the image
WHOLE_BODY_VIEW = {"size": (288, 384), "target": (0.0, -0.1, 0.0), "extent": 2.4}


@pytest.fixture(scope="module")
def env(tiny_prior_env):
    return tiny_prior_env


def _render_frames(body_model, T=4, betas=None, size=(384, 288), target=(0.0, 0.3, 0.0), extent=1.3):
    """T frames of demo_clip's signing motion rendered losslessly; ``truth["uv"]`` is for the
    default (upper-body) view only."""
    import tempfile
    from pathlib import Path

    from dexavatar.video.demo import demo_clip

    with tempfile.TemporaryDirectory() as d:
        path, truth = demo_clip(Path(d) / "c.gif", body_model, frames=T, betas=betas, return_truth=True)
    from dexavatar.camera import front_camera
    from dexavatar.render import render_mesh

    camera = front_camera(*size, target=target, extent=extent)
    frames = np.stack([render_mesh(v, body_model.faces_np, camera, background=(70, 90, 110))[..., :3]
                       for v in truth["vertices"]])
    return frames, truth


@pytest.fixture(scope="module")
def rendered(body_model):
    """4 frames of the mean-shape signer (lossless), with the truth."""
    return _render_frames(body_model, 4)


# ------------------------------------------------------------------------- orientation metadata
def test_exif_orientation_applied(rendered, tmp_path):
    from PIL import Image

    from dexavatar.video.io import read_frames

    upright = rendered[0][0]
    Image.fromarray(upright).save(tmp_path / "upright.png")
    stored = np.ascontiguousarray(np.rot90(upright, k=1))  # what a camera held sideways stores
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 degrees clockwise to display"
    Image.fromarray(stored).save(tmp_path / "phone.png", exif=exif)
    Image.fromarray(stored).save(tmp_path / "phone.jpg", exif=exif, quality=95)
    a, _, ia = read_frames(tmp_path / "upright.png", return_info=True)
    b, _, ib = read_frames(tmp_path / "phone.png", return_info=True)
    assert ia["orientation"]["exif_orientation"] == 1 and not ia["orientation"]["applied"]
    assert ib["orientation"]["exif_orientation"] == 6 and ib["orientation"]["applied"]
    assert ib["orientation"]["stored_size"] == [288, 384] and ib["orientation"]["size"] == [384, 288]
    assert np.array_equal(a, b)
    c, _ = read_frames(tmp_path / "phone.jpg")
    assert c.shape == a.shape and np.abs(c.astype(int) - a).mean() < 3  # JPEG: lossy, but the same way up


def test_video_rotation_tag_reported(tmp_path):
    import subprocess

    import imageio_ffmpeg

    from dexavatar.video.io import read_frames, write_video

    frames = np.zeros((3, 96, 128, 3), np.uint8)
    frames[:, :20, :30] = 255  # a white top-left corner
    write_video(frames, tmp_path / "plain.mp4", fps=10)
    r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-display_rotation", "-90",
                        "-i", str(tmp_path / "plain.mp4"), "-c", "copy", str(tmp_path / "rot.mp4")], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"this ffmpeg cannot tag a rotation: {r.stderr[-200:]!r}")
    plain, _, ip = read_frames(tmp_path / "plain.mp4", return_info=True, progress=False)
    rot, _, ir = read_frames(tmp_path / "rot.mp4", return_info=True, progress=False)
    assert ip["orientation"]["rotation_deg"] in (0.0, None) and not ip["orientation"]["applied"]
    assert ir["orientation"]["rotation_deg"] == 90.0 and ir["orientation"]["applied"]
    assert rot.shape[1:3] == (128, 96)  # portrait: turned 90 degrees clockwise
    assert np.abs(rot.astype(int) - np.rot90(plain, k=-1, axes=(1, 2))).mean() < 4
    assert rot[0, :30, -20:].mean() > 200 and rot[0, :30, :20].mean() < 50  # the top-left corner is now top-right


def test_fit_quality_flag():
    from dexavatar.video.fit_video import BAD_FIT_SHARE, fit_quality

    good = {"mean_all": 4.0, "mean_body": 5.0, "mean_hands": 3.0, "all": np.array([4.0, 3.0, np.nan])}
    q = fit_quality(good, (640, 480))
    assert not q["bad_fit"] and q["warning"] is None and q["threshold"] == BAD_FIT_SHARE
    assert q["reprojection_share_of_height"]["all"] == pytest.approx(4.0 / 480, abs=1e-4)
    bad = {"mean_all": 0.3 * 480, "mean_body": 150.0, "mean_hands": float("nan"), "all": np.array([10.0, 200.0])}
    q = fit_quality(bad, (640, 480))
    assert q["bad_fit"] and "30.0 %" in q["warning"] and q["bad_frames"] == [1]
    assert q["reprojection_share_of_height"]["hands"] is None


@needs_render
@needs_mediapipe
def test_exif_photo_fits_like_upright(env, rendered, body_model, tmp_path):
    """One image through fit_video (MediaPipe on a still): the EXIF-6 photo gives the keypoints and
    the fit of the same photo stored upright; the report records the orientation."""
    from PIL import Image

    from dexavatar.video.fit_video import fit_video

    upright = rendered[0][1]
    Image.fromarray(upright).save(tmp_path / "upright.png")
    exif = Image.Exif()
    exif[0x0112] = 6
    Image.fromarray(np.ascontiguousarray(np.rot90(upright, k=1))).save(tmp_path / "phone.png", exif=exif)
    kw = dict(body_model=body_model, priors=env["priors"], progress=False, export=False,
              method_overrides={"lbfgs": {"iterations": 2}}, fit_shape=False)
    a = fit_video(tmp_path / "upright.png", out=tmp_path / "a", **kw)
    b = fit_video(tmp_path / "phone.png", out=tmp_path / "b", **kw)
    assert a.keypoints.num_frames == 1 and (a.keypoints.conf[0, [5, 6, 9, 10]] > 0.5).all()
    assert np.array_equal(a.keypoints.xy, b.keypoints.xy) and np.array_equal(a.keypoints.conf, b.keypoints.conf)
    assert np.allclose(a.vertices, b.vertices, atol=1e-5)
    report = json.loads((tmp_path / "b" / "report.json").read_text())
    assert report["input"] == "image" and report["input_orientation"]["exif_orientation"] == 6
    assert report["input_orientation"]["applied"] is True and report["image_size"] == [384, 288]
    assert "fit_quality" in report and report["fit_quality"]["bad_fit"] == (
        report["fit_quality"]["reprojection_share_of_height"]["all"] > report["fit_quality"]["threshold"])
    assert (tmp_path / "b" / "overlay.png").is_file() and not (tmp_path / "b" / "overlay.mp4").exists()


# ------------------------------------------------------------------------- image + OpenPose JSON
@pytest.fixture(scope="module")
def shipped(env, body_model):
    """The DexAvatar preset's priors as fit-video finds them here (the tiny checkpoints of ``env``
    are weaker than the fit budget): the shipped ones."""
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    return load_priors(load_method("dexavatar"), body_model, train_if_missing="fit", shipped=True)


@needs_render
def test_image_with_openpose_json(env, shipped, rendered, body_model, tmp_path):
    """One image + an OpenPose *_keypoints.json (BODY25, hands, 70-point face; written from the
    rendered model's projected keypoints, confidence 0.9): the fit lands near them."""
    from PIL import Image

    from dexavatar.body_model.joint_maps import to_openpose
    from dexavatar.io.detections import load_openpose_file
    from dexavatar.video.fit_video import fit_video

    frames, truth = rendered
    Image.fromarray(frames[2]).save(tmp_path / "signer.png")
    op = to_openpose(truth["uv"][2])

    def trip(a, n):
        out = np.zeros((n, 3))
        out[:len(a), :2], out[:len(a), 2] = a, 0.9
        out[(a == 0).all(-1).nonzero()[0], 2] = 0.0  # points the model does not have
        return out.ravel().tolist()

    face = np.zeros((70, 3))  # the open model has no face points: OpenPose's zeros
    person = {"pose_keypoints_2d": trip(op["body"], 25), "hand_left_keypoints_2d": trip(op["lhand"], 21),
              "hand_right_keypoints_2d": trip(op["rhand"], 21), "face_keypoints_2d": face.ravel().tolist()}
    js = tmp_path / "signer_000000000000_keypoints.json"
    js.write_text(json.dumps({"version": 1.3, "people": [person]}))
    kp = load_openpose_file(js, image_size=(384, 288))
    assert kp.xy.shape == (1, 133, 2) and np.allclose(kp.xy[0, 9], truth["uv"][2, 20], atol=1e-3)  # left wrist
    fit = fit_video(tmp_path / "signer.png", keypoints=js, out=tmp_path / "out", body_model=body_model,
                    priors=shipped, progress=False, method_overrides=ITER, fit_shape=True)
    r = fit.report
    assert r["input"] == "image+keypoints" and r["frames"] == 1 and r["hands"] is None
    # the shipped priors, shape fit on: measured body 5.7, hands 6.8, all 6.6 px (with the tiny priors
    # the arm cannot be raised: body 85 px)
    assert r["reprojection_px"]["body"] < 15.0 and r["reprojection_px"]["hands"] < 20.0, r["reprojection_px"]
    assert r["fit_quality"]["bad_fit"] == (r["fit_quality"]["reprojection_share_of_height"]["all"] > 0.05)
    files = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"params.npz", "avatar.glb", "meshes", "overlay.png", "report.json"} <= files
    assert "overlay.mp4" not in files and "side_by_side.mp4" not in files


# ------------------------------------------------------------------------- hands Holistic misses
class _NoHands:
    """A MediaPipe Hands stand-in that never finds a hand (the bridging alone)."""

    def process(self, image):
        return type("R", (), {"multi_hand_landmarks": None, "multi_handedness": None})()

    def close(self):
        pass


def _moving_hands(T=40, W=320, H=240):
    """Keypoints of a body whose wrists move on straight lines; both hands found in every frame."""
    xy = np.zeros((T, 133, 2), np.float32)
    conf = np.zeros((T, 133), np.float32)
    t = np.arange(T, dtype=np.float32)
    shape = np.stack([np.cos(np.linspace(0, 3, 21)), np.sin(np.linspace(0, 3, 21))], -1) * 15
    for wrist, elbow, start, x0 in ((9, 7, 91, 200.0), (10, 8, 112, 100.0)):
        w = np.stack([x0 + 2 * t, 120 + t], -1)
        xy[:, wrist], xy[:, elbow] = w, w + [0, 50]
        xy[:, start:start + 21] = w[:, None] + shape[None]
        conf[:, [wrist, elbow]] = 0.9
        conf[:, start:start + 21] = 1.0
    return Keypoints2D(xy, conf, "coco_wholebody", (W, H), "synthetic", list(range(T)))


def test_bridging_short_gap_not_long():
    from dexavatar.video.hands import BRIDGE_CONF, MAX_BRIDGE_GAP, recover_hands

    full = _moving_hands()
    kp = Keypoints2D(full.xy.copy(), full.conf.copy(), full.layout, full.image_size, "", full.frame_ids)
    kp.conf[5:7, 91:112] = 0  # left: a gap of 2 frames
    kp.xy[5:7, 91:112] = 0
    kp.conf[5:35, 112:133] = 0  # right: a gap of 30
    kp.xy[5:35, 112:133] = 0
    frames = np.zeros((40, 240, 320, 3), np.uint8)
    out, rep = recover_hands(frames, kp, model=_NoHands())
    assert 2 <= MAX_BRIDGE_GAP < 30
    assert rep["found_by"]["left"][5:7] == ["bridged", "bridged"] and rep["counts"]["left"]["bridged"] == 2
    assert np.allclose(out.xy[5:7, 91:112], full.xy[5:7, 91:112], atol=1e-3)  # follows the wrist
    assert np.allclose(out.conf[5:7, 91:112], BRIDGE_CONF)
    assert (out.conf[5:35, 112:133] == 0).all() and rep["counts"]["right"]["missing"] == 30
    assert rep["detection_rate"]["holistic"]["left"] == pytest.approx(38 / 40)
    assert rep["detection_rate"]["after_bridging"]["left"] == 1.0
    assert rep["detection_rate"]["after_bridging"]["right"] == pytest.approx(10 / 40)
    # the wrist out of the image in the gap: nothing invented
    kp.xy[6, 9] = [-50.0, 120.0]
    out, rep = recover_hands(frames, kp, model=_NoHands())
    assert (out.conf[5:7, 91:112] == 0).all() and rep["wrist_in_view"]["left"] == pytest.approx(39 / 40)


def test_wrist_crop_maps_back_to_the_frame():
    """The wrist crop is the frame's square around the hand, upscaled; pixels beyond the image
    are black, and a crop wholly outside the image is None."""
    from dexavatar.video.hands import CROP_SCALE, CROP_SIZE, wrist_crop

    frame = np.zeros((120, 160, 3), np.uint8)
    frame[50:70, 70:90] = 200  # the "hand", 20 px square at (80, 60)
    big, (x0, y0), scale = wrist_crop(frame, (80.0, 60.0), 20.0)
    assert big.shape == (CROP_SIZE, CROP_SIZE, 3) and scale == pytest.approx(CROP_SIZE / np.ceil(CROP_SCALE * 20.0))
    u, v = (np.array([80.0, 60.0]) - [x0, y0]) * scale  # the hand's centre in the crop
    assert big[int(v), int(u)].tolist() == [200, 200, 200]
    edge, (ex, ey), _ = wrist_crop(frame, (2.0, 2.0), 20.0)  # at the corner: the outside stays black
    assert ex < 0 and ey < 0 and (edge[:5, :5] == 0).all()
    assert wrist_crop(frame, (-500.0, 60.0), 20.0) is None


@needs_render
@needs_mediapipe
def test_hands_fallback_finds_masked_hands(rendered):
    """Holistic's hands masked on some frames: MediaPipe Hands (frame or wrist crop) finds them
    again, each on its own side, where Holistic had them."""
    from dexavatar.video.detect import LEFT_HAND_START as L
    from dexavatar.video.detect import RIGHT_HAND_START as R
    from dexavatar.video.detect import detect_holistic
    from dexavatar.video.hands import FALLBACK_CONF, recover_hands

    frames = rendered[0]
    kp, raw = detect_holistic(frames, progress=False, return_raw=True)
    assert (kp.conf[:, L] > 0).all() and (kp.conf[:, R] > 0).all(), "Holistic should find both rendered hands"
    masked = Keypoints2D(kp.xy.copy(), kp.conf.copy(), kp.layout, kp.image_size, "", kp.frame_ids)
    for t, start in ((1, L), (2, L), (2, R), (3, R)):
        masked.xy[t, start:start + 21], masked.conf[t, start:start + 21] = 0, 0
    out, rep = recover_hands(frames, masked, raw, bridge=False)
    for t, start, side in ((1, L, "left"), (2, L, "left"), (2, R, "right"), (3, R, "right")):
        assert rep["found_by"][side][t] in ("hands_full", "hands_crop"), (side, t, rep["found_by"])
        err = np.linalg.norm(out.xy[t, start:start + 21] - kp.xy[t, start:start + 21], axis=-1).mean()
        size = np.ptp(kp.xy[t, start:start + 21], axis=0).max()
        assert err < 0.25 * size, f"{side} hand at frame {t}: {err:.1f} px from Holistic's (hand {size:.0f} px)"
        assert np.allclose(out.conf[t, start:start + 21], FALLBACK_CONF)
    assert rep["detection_rate"]["holistic"] == {"left": 0.5, "right": 0.5}
    assert rep["detection_rate"]["after_fallback"] == {"left": 1.0, "right": 1.0}
    assert rep["seconds_per_frame"] > 0


# ------------------------------------------------------------------------- the signer's proportions
@pytest.fixture(scope="module")
def whole_env(env, body_model):
    """The module's tiny priors plus the generic body prior whole-body fits use (test_whole_body.py)."""
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    generic = load_priors(load_method("dexavatar_vposer_hp_f_bio"), body_model, train_if_missing="tiny")["body"]
    return {**env, "priors": {**env["priors"], "whole_body": generic}}


@needs_render
@needs_mediapipe
def test_tall_signer_shape(whole_env, body_model, tmp_path):
    """A signer 20 % taller than the mean (same shoulder-joint width), filmed whole: the clip shape
    fit makes the avatar taller (taller than the mean signer's fit in the same view, which stays
    under the line) and lowers the body reprojection error against the mean shape.

    The legs are in view because the height is not observable from the upper body alone
    (:func:`test_upper_body_height_not_observable`). The body reprojection is compared within the
    shape stage (the same joint fit of pose and depth, with ``betas`` free or held at the mean):
    after it, the tiny priors' fit is what decides the error (measured, tall clip, body px, mean
    shape -> fitted shape: 21.6 -> 23.0 at 3 iterations, 36.6 -> 40.5 at 10, where more iterations
    alone move the mean-shape fit by 15 px). Measured (tiny priors, ITER): tall 1.060x the mean-shape height, the
    mean signer 1.025x; the stage's body error 7.42 px with the mean shape, 6.92 with the fitted
    one. With the fit-budget priors (10 iterations): 1.087x / 1.033x, and the fit's body error
    9.54 px with the mean shape, 7.89 with the fitted one.
    """
    from dexavatar.video.fit_video import fit_video
    from dexavatar.video.io import write_video
    from dexavatar.video.shape import model_height

    h0 = model_height(body_model, np.zeros(10))
    assert model_height(body_model, TALL_BETAS) / h0 == pytest.approx(1.2, abs=0.01)
    for label, betas in (("tall", TALL_BETAS), ("mean", None)):
        frames, _ = _render_frames(body_model, 4, betas=betas, **WHOLE_BODY_VIEW)
        write_video(frames, tmp_path / f"{label}.mp4", fps=10)
    kw = dict(body_model=body_model, priors=whole_env["priors"], progress=False, videos=False, export=False,
              method_overrides=ITER)
    mean = fit_video(tmp_path / "tall.mp4", fit_shape=False, **kw)
    shaped = fit_video(tmp_path / "tall.mp4", fit_shape=True, **kw)
    other = fit_video(tmp_path / "mean.mp4", fit_shape=True, **kw)
    s, s_other = shaped.report["shape"], other.report["shape"]
    assert shaped.report["body_parts"] == ["upper", "legs"], shaped.report["body_parts_reason"]
    assert s["enabled"] and not mean.report["shape"]["enabled"]
    assert s["height_m_mean_shape"] == pytest.approx(h0, abs=1e-3)
    assert s["height_m"] > 1.05 * h0, s
    assert s_other["height_m"] < 1.05 * h0, s_other  # the mean signer is not made tall
    assert s["height_m"] - s_other["height_m"] > 0.02 * h0, (s, s_other)
    assert s["error_px_after"] < s["error_px_before"], s
    assert s["error_px_after"] < s["error_px_mean_shape"], s  # body reprojection: fitted vs mean shape
    assert np.allclose(shaped.result.params["betas"], s["betas"], atol=1e-4)  # the fit held the clip's shape


@needs_render
@needs_mediapipe
def test_upper_body_height_not_observable(rendered, body_model):
    """Why the shape test films the legs. In the signing clips' upper-body framing, MediaPipe's
    points on the tall signer (head, shoulders, elbows, wrists) are those on the mean signer scaled
    up (by ~1.14, as a mean signer nearer the camera would be), to within less than the detector's
    own scatter about the true model's keypoints; no fit can tell the two apart by more than that
    scatter, and the clip shape fit gives both about the same height (1.057x / 1.073x the mean
    shape with the tiny priors, 1.047x / 1.054x with the fit-budget ones, measured). MediaPipe
    puts the mean signer's shoulders 13 % inside its shoulder joints and the tall one's 4 %, so the
    "same shoulder width" of TALL_BETAS is not what it sees.
    Measured: scale 1.13-1.14, residual after it 1.2-2.3 px RMS per frame, scatter 4.2-4.7 px per axis.
    """
    from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
    from dexavatar.video.detect import detect_holistic

    pts = list(range(11))  # the mean signer's hips are below the image
    tall_frames, tall_truth = _render_frames(body_model, 4, betas=TALL_BETAS)
    mean_frames, mean_truth = rendered
    tall, mean = detect_holistic(tall_frames, progress=False), detect_holistic(mean_frames, progress=False)
    assert (tall.conf[:, pts] > 0.5).all() and (mean.conf[:, pts] > 0.5).all()
    scatter = []
    for kp, truth in ((tall, tall_truth), (mean, mean_truth)):
        uv = select(torch.as_tensor(truth["uv"]), COCO_WHOLEBODY)[0].numpy()[:, pts]
        scatter.append(float(np.sqrt(np.square(kp.xy[:, pts] - uv).mean())))  # per axis
    for t in range(4):
        x, y = mean.xy[t, pts].astype(np.float64), tall.xy[t, pts].astype(np.float64)
        xc, yc = x - x.mean(0), y - y.mean(0)
        scale = float((xc * yc).sum() / (xc * xc).sum())
        residual = float(np.sqrt(np.square(scale * xc - yc).sum(-1).mean()))  # 2D RMS, px
        assert scale > 1.1, scale
        assert residual < min(scatter), (t, scale, residual, scatter)
