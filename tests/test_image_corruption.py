"""Image corruptions of the robustness study (issue 12) and the MediaPipe-based source on them."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from dexavatar.synthetic.corruption import (
    IMAGE_KINDS,
    MAX_LEVEL,
    blur_kernel,
    corrupt_frame,
    corruption_centres,
    degraded_config,
    image_motion,
    level_parameters,
    motion_blur,
    occlude,
    sensor_noise,
)
from dexavatar.synthetic.eval_set import EvalSetConfig, generate_eval_set

HAS_MEDIAPIPE = importlib.util.find_spec("mediapipe") is not None


def _needs_rendering():
    from dexavatar.render import rendering_available

    if not rendering_available():
        pytest.skip("off-screen rendering unavailable")


@pytest.fixture(scope="module")
def rendered(body_model):
    """A tiny set's sign 0: its rendered frames (T, H, W, 3), ground-truth 2D points and validity."""
    _needs_rendering()
    from dexavatar.synthetic.eval_export import render_sign_frames

    es = generate_eval_set(EvalSetConfig.tiny(num_signs=1, one_handed=0, frames_per_sign=3), body_model)
    a = es.sign(0)
    return render_sign_frames(es, 0, body_model), a["gt_kp2d"], a["kp_valid"]


def _hand_pixels(frame, gt, valid, radius=10):
    """Body pixels (not background) within ``radius`` px of a true hand point."""
    H, W = frame.shape[:2]
    yy, xx = np.mgrid[:H, :W]
    near = np.zeros((H, W), bool)
    for u, v in gt[91:133][valid[91:133]]:
        near |= (xx - u) ** 2 + (yy - v) ** 2 <= radius ** 2
    body = np.abs(frame.astype(int) - frame[0, 0].astype(int)).max(-1) > 6
    return near & body


def _gradient_energy(img):
    g = img.astype(np.float64).mean(-1)
    return float((np.diff(g, axis=0) ** 2).mean() + (np.diff(g, axis=1) ** 2).mean())


def test_image_corruptions_are_monotone_in_their_level_on_a_rendered_frame(rendered):
    frames, gt, valid = rendered
    t = 1
    frame = frames[t]
    direction = image_motion(gt, valid, frame.shape[1], frame.shape[0])[t]
    centres = corruption_centres(gt[t], valid)
    hand = _hand_pixels(frame, gt[t], valid)
    assert hand.sum() > 200  # the hands are on the frame
    energy, covered, resid = [], [], []
    for level in range(MAX_LEVEL + 1):
        blurred = corrupt_frame(frame, "blur", level, direction=direction)
        energy.append(_gradient_energy(blurred))
        rng = np.random.default_rng([0, 1])  # the same draws at every level, as the study does
        occluded, mask = corrupt_frame(frame, "occlusion", level, centres=centres, rng=rng, return_mask=True)
        covered.append(mask[hand].mean())
        assert (occluded[~mask] == frame[~mask]).all()  # only the patches change
        noisy = corrupt_frame(frame, "noise", level, rng=np.random.default_rng([0, 3]))
        resid.append(np.std(noisy.astype(float) - frame))
    # level 0 is the clean frame for every kind
    assert energy[0] == pytest.approx(_gradient_energy(frame)) and covered[0] == 0 and resid[0] == 0
    assert all(b < a for a, b in zip(energy, energy[1:])), energy      # blur: sharpness falls
    assert all(b > a for a, b in zip(covered, covered[1:])), covered   # occlusion: more of the hands hidden
    assert covered[-1] > 0.3  # 46 % on this frame (36 px patches; hand pixels: within 10 px of a hand point)
    assert all(b > a for a, b in zip(resid, resid[1:])), resid         # noise: larger residual
    sigma = level_parameters("noise", MAX_LEVEL)["sigma"]
    assert 0.8 * sigma < resid[-1] < 1.05 * sigma                      # ~sigma (clipping trims a little)


def test_corruption_functions():
    k = blur_kernel((0.0, 1.0), 9)
    assert k.sum() == pytest.approx(1.0) and k.shape[0] == k.shape[1]
    c = k.shape[0] // 2
    assert k[:, c].sum() > 0.95  # a vertical direction gives a vertical segment
    img = np.zeros((40, 40, 3), np.uint8)
    img[20, 20] = 255
    out = motion_blur(img, (1.0, 0.0), 11)
    row = out[20, :, 0].astype(int)
    assert (row > 0).sum() >= 9 and (out[15, :, 0] == 0).all()  # spread along x only
    assert (motion_blur(img, (1, 0), 0) == img).all()
    occ, mask = occlude(img, [[10, 10], [np.nan, np.nan]], 8, np.random.default_rng(0), return_mask=True)
    assert 40 <= mask.sum() <= 100 and (occ[~mask] == img[~mask]).all()
    assert (sensor_noise(img, 0, np.random.default_rng(0)) == img).all()
    with pytest.raises(ValueError, match="level"):
        level_parameters("blur", 4)
    with pytest.raises(ValueError, match="unknown image corruption"):
        level_parameters("rain", 1)
    for kind in IMAGE_KINDS:
        values = [list(level_parameters(kind, lv).values())[0] for lv in range(MAX_LEVEL + 1)]
        assert values[0] == 0 and all(b > a for a, b in zip(values, values[1:]))


def test_degraded_regressors_keep_the_ground_truth(body_model):
    base = EvalSetConfig.tiny(num_signs=2, frames_per_sign=3)
    assert degraded_config(base, 0) is base
    a0 = generate_eval_set(base, body_model)
    a3 = generate_eval_set(degraded_config(base, MAX_LEVEL), body_model)
    for i in range(2):
        s0, s3 = a0.sign(i), a3.sign(i)
        for key in ("body_pose", "left_hand_pose", "gt_kp2d", "betas"):
            np.testing.assert_array_equal(s0[key], s3[key])
        e0 = np.abs(s0["init_body_pose"] - s0["body_pose"]).mean()
        e3 = np.abs(s3["init_body_pose"] - s3["body_pose"]).mean()
        h0 = np.abs(s0["hamer_right_hand_pose"] - s0["right_hand_pose"]).mean()
        h3 = np.abs(s3["hamer_right_hand_pose"] - s3["right_hand_pose"]).mean()
        assert e3 > e0 and h3 > 2 * h0  # the regressors' start is worse at the top level


@pytest.mark.skipif(not HAS_MEDIAPIPE, reason="mediapipe not installed")
def test_image_source_detects_on_corrupted_renders(body_model, tmp_path, monkeypatch):
    _needs_rendering()
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    from dexavatar.experiments.robustness import detection_monotone, detection_table, image_source, image_sources

    srcs = image_sources(body_model, kinds=IMAGE_KINDS, levels=(0, MAX_LEVEL), eval_profile="tiny",
                         num_signs=2, frames_per_sign=3)
    assert set(srcs) == {(k, lv) for k in IMAGE_KINDS for lv in (0, MAX_LEVEL)}
    assert srcs[("blur", 0)] is srcs[("noise", 0)]  # level 0: one clean set for every kind
    clean, worst = srcs[("blur", 0)], srcs[("blur", MAX_LEVEL)]
    assert len({s.key for s in srcs.values()}) == 1 + len(IMAGE_KINDS)  # distinct fit caches
    for src in srcs.values():
        assert src.info["corruption_source"] == "image" and not src.info["detect_cached"]
        for o in src.observations:
            assert np.isfinite(o.kp2d).all() and ((o.conf >= 0) & (o.conf <= 1)).all()
            if src is clean:  # on the clean renders MediaPipe finds the body (corrupted: maybe nobody, conf 0)
                assert (o.conf[:, :17] > 0.5).any()
            assert o.decision_track is None and o.num_frames == 3
            for side, sl in (("left", slice(91, 112)), ("right", slice(112, 133))):
                missed = (o.conf[:, sl] <= 0.1).all(-1)  # a missed hand: confidence 0, HaMeR-like dropped
                np.testing.assert_array_equal(o.hands[side][missed], o.init[f"{side}_hand_pose"][missed])
    for a, b in zip(clean.observations, worst.observations):  # the ground truth is the same at every level
        np.testing.assert_array_equal(a.gt["body_pose"], b.gt["body_pose"])
    det = detection_table(srcs).set_index(["kind", "level"])
    for kind in IMAGE_KINDS:  # every corruption at its top level: fewer hands found on these 2 x 3 frames
        assert det.loc[(kind, MAX_LEVEL), "hand_rate"] < det.loc[(kind, 0), "hand_rate"], det
    for kind in ("occlusion", "noise"):  # and a larger 2D error over the points still detected
        assert det.loc[(kind, MAX_LEVEL), "kp_error_px"] > det.loc[(kind, 0), "kp_error_px"], det
    # blur is not asserted on the error: at level 3 no hand is found on these frames, and the error over the
    # detected points is then the body's alone (7.0 -> 6.5 px measured), below the clean frames' body + hands
    mono = detection_monotone(det.reset_index())
    assert set(mono) == set(IMAGE_KINDS) and mono["noise"]["levels"] == [0, MAX_LEVEL]
    assert mono["noise"]["kp_error_rises"] is True and mono["blur"]["hand_rate_falls"] is True
    # the detections are cached: a rerun reads them back unchanged
    again = image_source(body_model, "blur", MAX_LEVEL, "tiny", num_signs=2, frames_per_sign=3)
    assert again.info["detect_cached"] and again.key == worst.key
    for a, b in zip(again.observations, worst.observations):
        np.testing.assert_array_equal(a.kp2d, b.kp2d)
        np.testing.assert_array_equal(a.conf, b.conf)


@pytest.mark.skipif(not HAS_MEDIAPIPE, reason="mediapipe not installed")
def test_robustness_study_long_table_both_corruption_sources(body_model, tmp_path, monkeypatch):
    """The study's long table with intervals, on the instant init-only preset, from images and
    from the keypoint-level model."""
    _needs_rendering()
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    from dexavatar.experiments.robustness import detection_table, robustness_study, robustness_summary

    for how in ("image", "keypoints"):
        df, runs, sources = robustness_study(["init_only"], body_model, kinds=("noise",), levels=(0, MAX_LEVEL),
                                             eval_profile="tiny", num_signs=2, frames_per_sign=3, progress=False,
                                             corruption_source=how, prior_training="")
        assert list(df["level"]) == [0, MAX_LEVEL] and set(runs) == {("noise", 0), ("noise", MAX_LEVEL)}
        assert ((df["lo"] <= df["UBody(-F)"]) & (df["UBody(-F)"] <= df["hi"])).all(), df
        assert (df["lo"] < df["hi"]).all()  # two signs: a real spread
        assert all(s.info["corruption_source"] == how for s in sources.values())
        det = detection_table(sources).set_index("level")
        # the 2D error at the top level is larger than on the clean set, either way
        assert det.loc[MAX_LEVEL, "kp_error_px"] > det.loc[0, "kp_error_px"], (how, det)
        summary = robustness_summary(df)
        assert {"from lo", "to hi", "increase"} <= set(summary.columns)
    with pytest.raises(ValueError, match="corruption_source"):
        robustness_study(["init_only"], body_model, corruption_source="pixels")


def test_the_common_point_error_sees_through_a_detector_that_drops_its_worst_points():
    """A detector that, at the higher level, misses the points it placed worst: the error over
    its own detections falls, the error over the points found at every level rises."""
    from types import SimpleNamespace

    from dexavatar.experiments.robustness import detection_metrics, detection_monotone, detection_table

    rng = np.random.default_rng(0)
    T = 4
    gt = rng.uniform(50, 250, (T, 133, 2))
    valid = np.ones(133, bool)
    es = SimpleNamespace(sign=lambda i: {"gt_kp2d": gt, "kp_valid": valid})
    off = np.zeros((T, 133, 2))
    off[..., 0] = rng.uniform(0, 10, (T, 133))  # 0-10 px off, per point
    sources = {}
    for level, (scale, keep) in enumerate([(1.0, 10.0), (1.2, 10.0), (1.4, 5.0)]):
        conf = np.ones((T, 133))
        conf[..., 17:] = 0  # body points only
        conf[(off[..., 0] > keep)] = 0.0  # level 2: the points 5-10 px off are lost
        obs = SimpleNamespace(kp2d=gt + off * scale, conf=conf, image_size=(300, 300))
        sources[("blur", level)] = SimpleNamespace(observations=[obs], eval_set=es,
                                                   info={"detection": detection_metrics([obs], es)})
    det = detection_table(sources).set_index("level")
    assert det.loc[2, "kp_error_px"] < det.loc[1, "kp_error_px"]                # selection: falls
    assert det.loc[0, "kp_error_common_px"] < det.loc[1, "kp_error_common_px"] < det.loc[2, "kp_error_common_px"]
    mono = detection_monotone(det.reset_index())["blur"]
    assert mono["kp_error_rises"] is True and mono["kp_error_detected_rises"] is False
