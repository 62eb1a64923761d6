"""Synthetic evaluation set (dexavatar.synthetic.eval_set): tiny configurations only."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dexavatar.camera import project
from dexavatar.synthetic.eval_set import LHAND, RHAND, EvalSetConfig, generate_eval_set, occluded_points

CLEAN = dict(kp_noise_px=0.0, hand_noise_px=0.0, blur_factor=0.0, conf_drop=0.0, swap_prob=0.0)


@pytest.fixture(scope="module")
def tiny(body_model):
    return generate_eval_set(EvalSetConfig.tiny(), body_model)


@pytest.fixture(scope="module")
def clean(body_model):
    return generate_eval_set(EvalSetConfig.tiny(**CLEAN), body_model)


def test_shapes_and_labels(tiny):
    cfg = tiny.config
    assert len(tiny) == len(tiny.signs) == 3
    for s in range(3):
        a = tiny.sign(s)
        T = cfg.frames_per_sign
        assert a["body_pose"].shape == (T, 21, 3)
        assert a["left_hand_pose"].shape == a["right_hand_pose"].shape == (T, 15, 3)
        assert a["kp2d"].shape == a["gt_kp2d"].shape == (T, 133, 2)
        assert a["kp_conf"].shape == a["occluded"].shape == (T, 133)
        assert a["joints3d"].shape == (T, 76, 3)
        for side in ("left", "right"):
            assert a[f"hamer_{side}_kp2d"].shape == (T, 21, 2)
            assert a[f"hamer_{side}_kp3d"].shape == (T, 21, 3)
            assert a[f"hamer_{side}_hand_pose"].shape == (T, 15, 3)
            assert a[f"init_{side}_hand_pose"].shape == (T, 15, 3)
        assert a["init_body_pose"].shape == (T, 21, 3) and a["init_cam_t"].shape == (T, 3)
        assert a["kp_valid"].sum() == 133 - 68
        for v in a.values():
            assert np.all(np.isfinite(v))
    df = tiny.summary()
    assert list(df["name"]) == [s["name"] for s in tiny.signs]
    assert set(df["dominant"]) <= {"left", "right"}
    assert not tiny.arrays[0]["occluded"].any()


def test_deterministic(body_model, tiny):
    again = generate_eval_set(EvalSetConfig.tiny(), body_model)
    assert [s["name"] for s in again.signs] == [s["name"] for s in tiny.signs]
    for a, b in zip(again.arrays, tiny.arrays):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    other = generate_eval_set(EvalSetConfig.tiny(seed=1), body_model)
    assert not np.allclose(other.sign(0)["betas"], tiny.sign(0)["betas"])


def test_one_handed_proportion(body_model):
    es = generate_eval_set(EvalSetConfig.tiny(num_signs=4, one_handed=2, frames_per_sign=4), body_model)
    assert sum(s["one_handed"] for s in es.signs) == 2
    for s, a in zip(es.signs, es.arrays):
        assert (s["kind"] == "one") == s["one_handed"]
        if s["one_handed"]:  # the non-dominant arm rests: its wrist barely moves
            wrist = 20 if s["dominant"] == "right" else 21
            assert np.ptp(a["joints3d"][:, wrist], axis=0).max() < 0.06
    with pytest.raises(ValueError):
        EvalSetConfig(num_signs=3, one_handed=4)


def test_noise_free_keypoints_are_the_projections(clean):
    for i in range(len(clean)):
        a = clean.sign(i)
        valid = a["kp_valid"]
        np.testing.assert_allclose(a["kp2d"][:, valid], a["gt_kp2d"][:, valid], atol=1e-3)
        uv = project(a["joints3d"].astype(np.float64), clean.camera(i))
        np.testing.assert_allclose(a["gt_kp2d"][:, 5], uv[:, 16], atol=1e-2)  # left shoulder
        np.testing.assert_allclose(a["hamer_right_kp2d"], a["gt_kp2d"][:, RHAND], atol=1e-2)
        assert not a["swapped"].any()
        # the upper body is framed (a resting hand may hang below the crop above the pelvis)
        assert a["in_frame"][:, 5:9].all()
        dom = RHAND if clean.signs[i]["dominant"] == "right" else LHAND
        assert a["in_frame"][:, dom].mean() > 0.5


def test_confidences(tiny, clean):
    for es in (tiny, clean):
        for a in es.arrays:
            c = a["kp_conf"]
            assert c.min() >= 0.0 and c.max() <= 1.0
            assert np.all(c[:, ~a["kp_valid"]] == 0.0)
            assert c[:, 5:11].mean() > 0.5


def test_swap_exchanges_the_hands(body_model):
    es = generate_eval_set(EvalSetConfig.tiny(**{**CLEAN, "swap_prob": 1.0}, num_signs=1, one_handed=0), body_model)
    a = es.sign(0)
    assert a["swapped"].all()
    np.testing.assert_allclose(a["kp2d"][:, LHAND], a["gt_kp2d"][:, RHAND], atol=1e-3)
    np.testing.assert_allclose(a["kp2d"][:, RHAND], a["gt_kp2d"][:, LHAND], atol=1e-3)
    np.testing.assert_allclose(a["kp2d"][:, :91], a["gt_kp2d"][:, :91], atol=1e-3)


def test_regressor_bias_pulls_toward_the_mean(body_model):
    es = generate_eval_set(EvalSetConfig.tiny(num_signs=1, one_handed=0, regressor_bias=0.5, param_noise=0.0),
                           body_model)
    a = es.sign(0)
    from dexavatar.anatomy.poses import demo_pose

    mean = demo_pose("arms_down", body_model)["body_pose"][0].numpy()  # the regressor's average pose
    np.testing.assert_allclose(a["init_body_pose"], 0.5 * a["body_pose"] + 0.5 * mean, atol=1e-5)


def test_saved_files(body_model, tmp_path):
    es = generate_eval_set(EvalSetConfig.tiny(num_signs=2, one_handed=1, frames_per_sign=3), body_model, tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert len(manifest["signs"]) == 2 and manifest["total_frames"] == 6
    for s, a in zip(manifest["signs"], es.arrays):
        with np.load(tmp_path / s["file"]) as z:
            np.testing.assert_array_equal(z["kp2d"], a["kp2d"])
            np.testing.assert_array_equal(z["body_pose"], a["body_pose"])


def _renders():
    from dexavatar.render import rendering_available

    return rendering_available()


@pytest.mark.skipif(not _renders(), reason="no offscreen renderer")
def test_occlusion_from_depth():
    from dexavatar.camera import front_camera

    cam = front_camera(64, 48, target=(0, 0, 0), extent=1.0)
    # a square plate at z = 0.2 (toward the camera) covering x, y in [-0.1, 0.1]
    plate = np.array([[-0.1, -0.1, 0.2], [0.1, -0.1, 0.2], [0.1, 0.1, 0.2], [-0.1, 0.1, 0.2]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 1], [0, 3, 2]])
    pts = np.array([[[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, 0.25]]])
    occ = occluded_points(plate[None], faces, pts, cam, tolerance=0.02)
    assert occ.tolist() == [[True, False, False]]


@pytest.mark.skipif(not _renders(), reason="no offscreen renderer")
def test_occlusion_lowers_confidence(body_model):
    cfg = EvalSetConfig.tiny(occlusion=True, conf_drop=0.0, frames_per_sign=6)
    es = generate_eval_set(cfg, body_model)
    occ = np.concatenate([a["occluded"][a["in_frame"]] for a in es.arrays])
    conf = np.concatenate([a["kp_conf"][a["in_frame"]] for a in es.arrays])
    valid = np.concatenate([np.broadcast_to(a["kp_valid"], a["occluded"].shape)[a["in_frame"]] for a in es.arrays])
    assert occ.any() and (~occ & valid).any()
    assert conf[occ].mean() < 0.6 * conf[~occ & valid].mean()


def test_frames_spread(body_model):
    es = generate_eval_set(EvalSetConfig.tiny(num_signs=3, frames_per_sign=10, frames_spread=0.5), body_model)
    frames = [s["frames"] for s in es.signs]
    assert all(5 <= f <= 15 for f in frames) and len(set(frames)) > 1
    for s, a in zip(es.signs, es.arrays):
        assert a["kp2d"].shape[0] == a["body_pose"].shape[0] == s["frames"]


# ------------------------------------------------------------------------------ corruptions
from dexavatar.synthetic.eval_set import ROBUSTNESS_KINDS, corrupted_config  # noqa: E402

_GT = ("betas", "global_orient", "transl", "body_pose", "left_hand_pose", "right_hand_pose", "joints3d",
       "gt_kp2d", "kp_valid", "in_frame", "frame_ids", "camera_K", "camera_R", "camera_t")


def _kp_error(es):
    return float(np.mean([np.linalg.norm(a["kp2d"] - a["gt_kp2d"], axis=-1)[:, a["kp_valid"]].mean()
                          for a in es.arrays]))


def test_corrupted_config_levels():
    base = EvalSetConfig.tiny()
    assert corrupted_config(base, "blur", 0) is base
    for kind in ROBUSTNESS_KINDS:
        cfg = corrupted_config(base, kind, 3)
        assert cfg.seed == base.seed and cfg.num_signs == base.num_signs
    assert corrupted_config(base, "occlusion", 1).occlusion
    half = corrupted_config(base, "noise", 1.5)
    lo, hi = corrupted_config(base, "noise", 1), corrupted_config(base, "noise", 2)
    assert lo.kp_noise_px < half.kp_noise_px < hi.kp_noise_px
    with pytest.raises(ValueError, match="unknown corruption"):
        corrupted_config(base, "rain", 1)
    with pytest.raises(ValueError, match="level"):
        corrupted_config(base, "blur", 4)


@pytest.mark.parametrize("kind", ["blur", "occlusion", "noise"])
def test_corruption_levels_raise_error_and_keep_ground_truth(body_model, tiny, kind):
    base = EvalSetConfig.tiny()
    errors, confs = [], []
    for level in range(4):
        es = tiny if level == 0 else generate_eval_set(corrupted_config(base, kind, level), body_model)
        assert [s["name"] for s in es.signs] == [s["name"] for s in tiny.signs]
        for a, b in zip(es.arrays, tiny.arrays):
            for k in _GT:
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{kind} {level}: {k}")
        errors.append(_kp_error(es))
        confs.append(float(np.mean([a["kp_conf"][:, a["kp_valid"]].mean() for a in es.arrays])))
    assert all(e1 < e2 for e1, e2 in zip(errors, errors[1:])), (kind, errors)
    assert confs[-1] < confs[0], (kind, confs)
