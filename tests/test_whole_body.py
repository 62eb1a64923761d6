"""Whole-body input (issue 18): the hips and legs are fitted when they are detected.

The input is the open model standing 3 m in front of the video camera in a known pose (legs off
the rest pose, turned 15 degrees), its keypoints projected with the kit's camera and written as
an OpenPose BODY25 + hands JSON (the format of the issue's phone photo); the same input cropped
above the pelvis must still take the upper-body path. The priors are tiny ones trained here into
a temporary results folder (DexAvatar's, and the generic VPoser-like prior the whole-body fits
use); the tiny generic prior cannot reach the feet (body 17.7 px = 2.2 % of the height, the feet
30-50 px off, measured), so the accuracy bounds of the issue (body error < 2 % of the height,
orientation within 10 degrees) are checked with the prior-free preset of conftest, whose fit is
the whole-body geometry alone (measured: body 1.1 px, orientation 1.5 degrees), and the
DexAvatar fit with the tiny priors is held to the 5 % bad-fit line. With the fit-budget priors
of results/checkpoints the DexAvatar fit of this input reaches body 2.6 px (0.33 %), orientation
5.1 degrees off (30 iterations; /tmp measurement, not a test). Nothing from ../shared is read.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

SIZE = (600, 800)
#: fast fits: 10 LBFGS iterations a stage
ITER = {"lbfgs": {"iterations": 10}}


@pytest.fixture(scope="module")
def env(tiny_prior_env, body_model):
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    generic = load_priors(load_method("dexavatar_vposer_hp_f_bio"), body_model, train_if_missing="tiny")["body"]
    return {**tiny_prior_env, "priors": {**tiny_prior_env["priors"], "whole_body": generic}}


@pytest.fixture(scope="module")
def standing(body_model):
    from dexavatar.video.whole_body import standing_keypoints

    return standing_keypoints(body_model, image_size=SIZE, distance_m=3.0, yaw_deg=15.0)


def _orientation_error_deg(fitted, true) -> float:
    r = Rotation.from_rotvec(np.asarray(fitted, np.float64)).inv() * Rotation.from_rotvec(np.asarray(true, np.float64))
    return float(np.degrees(r.magnitude()))


@pytest.fixture(scope="module")
def whole_fit(env, body_model, standing, tmp_path_factory):
    from dexavatar.render import rendering_available
    from dexavatar.video.fit_video import fit_video
    from dexavatar.video.whole_body import write_openpose_json

    folder = tmp_path_factory.mktemp("standing")
    path = write_openpose_json(folder / "standing_keypoints.json", standing["openpose"])
    fit = fit_video(path, out=folder / "fit", body_model=body_model, priors=env["priors"], progress=False,
                    export=False, videos=rendering_available(), image_size=SIZE, method_overrides=ITER)
    return fit


def test_whole_body_fit_uses_the_legs(whole_fit, standing, body_model):
    """DexAvatar with the tiny priors: the legs are used, with the generic prior, and the fit is
    not a bad one; the depth came from the torso."""
    fit = whole_fit
    r = fit.report
    assert r["body_parts"] == ["upper", "legs"], r["body_parts_reason"]
    assert "legs visible" in r["body_parts_reason"]
    assert r["whole_body"]["body_prior"] == "vposer_like_u_z32" and "replaced" in r["whole_body"]["prior_note"]
    assert fit.observations.lower_body is True
    assert not r["fit_quality"]["bad_fit"], r["fit_quality"]
    err = _orientation_error_deg(fit.result.params["global_orient"][0], standing["params"]["global_orient"][0])
    assert err < 10.0, f"global orientation {err:.1f} degrees off the truth"
    # turned 15 degrees: the torso height is the less foreshortened segment
    cam = r["whole_body"]["camera"]
    assert cam["depth_from"] == ["torso height"] and abs(cam["depth_m"][0] - 3.0) < 0.15, cam
    report = json.loads((fit.out / "report.json").read_text())
    assert report["body_parts"] == ["upper", "legs"] and report["body_parts_reason"] == r["body_parts_reason"]
    if "overlay" in fit.files:
        assert fit.files["overlay"].is_file()


def test_whole_body_fit_is_accurate(standing, body_model, no_prior_preset, tmp_path):
    """The issue's bounds, prior-free preset: body reprojection < 2 % of the image height,
    global orientation within 10 degrees, the ankles on the input ankles."""
    from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
    from dexavatar.camera import project
    from dexavatar.fitting.fit import fit_vertices
    from dexavatar.video.fit_video import fit_video
    from dexavatar.video.whole_body import write_openpose_json

    path = write_openpose_json(tmp_path / "standing_keypoints.json", standing["openpose"])
    fit = fit_video(path, out=None, method=no_prior_preset, body_model=body_model, progress=False, videos=False,
                    export=False, image_size=SIZE, method_overrides=ITER)
    r = fit.report
    assert r["body_parts"] == ["upper", "legs"] and r["whole_body"]["body_prior"] is None
    share = r["fit_quality"]["reprojection_share_of_height"]["body"]
    assert share < 0.02, f"body reprojection {r['reprojection_px']['body']:.1f} px = {100 * share:.2f} % of the height"
    err = _orientation_error_deg(fit.result.params["global_orient"][0], standing["params"]["global_orient"][0])
    assert err < 10.0, f"global orientation {err:.1f} degrees off the truth"
    _, k3 = fit_vertices(fit.result, body_model, keypoints=True)
    uv, _ = select(project(k3.astype(np.float64), fit.observations.camera), COCO_WHOLEBODY)
    ankles = np.linalg.norm(uv[0, [15, 16]] - standing["keypoints"].xy[0, [15, 16]], axis=-1)
    assert ankles.max() < 0.02 * SIZE[1], f"fitted ankles {ankles.round(1)} px from the input"
    # the upper-body treatment of the same input leaves the legs where the prior puts them
    off = fit_video(path, out=None, method=no_prior_preset, body_model=body_model, progress=False, videos=False,
                    export=False, image_size=SIZE, method_overrides=ITER, whole_body="off")
    assert off.report["body_parts"] == ["upper"]
    assert off.report["reprojection_px"]["body"] > r["reprojection_px"]["body"]


def test_cropped_above_the_pelvis_takes_the_upper_body_path(env, body_model, standing, tmp_path):
    """The same person cropped above the pelvis: no hip, knee or ankle in the image -> the
    paper's upper-body treatment, which still fits the upper body."""
    from dexavatar.video.fit_video import fit_video
    from dexavatar.video.whole_body import write_openpose_json

    kp = standing["keypoints"]
    hip_y = float(kp.xy[0, [11, 12], 1].min())
    H = int(hip_y - 0.02 * SIZE[1])  # crop a little above the hips
    keep = {part: rows[:, 1] < H for part, rows in standing["openpose"].items()}
    assert keep["body"].sum() >= 8 and not keep["body"][[8, 9, 12, 10, 13, 11, 14]].any()  # BODY25 hips, knees, ankles
    path = write_openpose_json(tmp_path / "cropped_keypoints.json", standing["openpose"], keep=keep)
    fit = fit_video(path, out=None, body_model=body_model, priors=env["priors"], progress=False, videos=False,
                    export=False, image_size=(SIZE[0], H), method_overrides=ITER)
    r = fit.report
    assert r["body_parts"] == ["upper"] and "upper body only" in r["body_parts_reason"]
    assert r["whole_body"]["body_prior"] == "signbposer_f+bio_z33_b1.5" and r["whole_body"]["prior_note"] is None
    assert fit.observations.lower_body is False
    share = r["fit_quality"]["reprojection_share_of_height"]["body"]
    assert share < 0.05, f"upper-body reprojection {r['reprojection_px']['body']:.1f} px = {100 * share:.1f} % of {H} px"
    assert r["orientation"]["tilt_max_deg"] < 20.0


def test_whole_body_off_keeps_the_paper_treatment(env, body_model, standing, tmp_path):
    from dexavatar.video.whole_body import plan_body_parts

    plan = plan_body_parts(standing["keypoints"], "off")
    assert plan["body_parts"] == ["upper"] and plan["reason"].startswith("whole_body='off'")
    assert plan_body_parts(standing["keypoints"], True)["legs"] and not plan_body_parts(standing["keypoints"], False)["legs"]
    low = standing["keypoints"].conf.copy()
    low[:, [13, 14, 15, 16]] = 0.2  # a detector guessing knees and ankles outside the image
    auto = plan_body_parts(low)
    assert auto["body_parts"] == ["upper"] and auto["frames_with_legs"] == 0
    with pytest.raises(ValueError, match="whole_body must be one of"):
        plan_body_parts(low, "legs")
    with pytest.raises(ValueError, match=r"\(T, 133\)"):
        plan_body_parts(np.zeros((2, 67)))


def test_paper_observations_keep_the_lower_body_off(standing):
    """SignObservations default to lower_body=False: the data term's mask zeroes COCO 11-22,
    as the paper-protocol fits (notebooks 05-09) always did; lower_body=True opens them."""
    import torch

    from dexavatar.fitting.fit import _Batch
    from dexavatar.fitting.methods import load_method
    from dexavatar.fitting.observations import SignObservations

    kp = standing["keypoints"]
    init = {"betas": np.zeros(10, np.float32)}
    m = load_method("dexavatar")
    dec = [{"used": None}]
    relaxed = {s: torch.zeros(15, 3) for s in ("left", "right")}

    paper = SignObservations("p", kp.xy, kp.conf, standing["camera"], init)
    assert paper.lower_body is False
    mask = _Batch([(0, 0)], [paper], dec, m, relaxed, torch.float32).mask[0]
    assert (mask[11:23] == 0).all() and (mask[5:11] > 0).all()
    whole = SignObservations("w", kp.xy, kp.conf, standing["camera"], init, lower_body=True)
    mask = _Batch([(0, 0)], [whole], dec, m, relaxed, torch.float32).mask[0]
    assert (mask[11:23] > 0).all()


def test_whole_body_method_swaps_only_signing_priors():
    from dexavatar.fitting.methods import load_method
    from dexavatar.video.whole_body import GENERIC_BODY_PRIOR, whole_body_method

    m, note = whole_body_method(load_method("dexavatar"))
    assert m.body_prior == GENERIC_BODY_PRIOR and m.hand_prior == "signhposer_f+bio_z23_b1.5" and "replaced" in note
    assert load_method("dexavatar").body_prior.startswith("signbposer")  # the preset itself untouched
    sx = load_method("smplifyx")
    assert whole_body_method(sx)[0] is sx


@pytest.mark.parametrize("yaw, pitch, expect", [(50.0, 0.0, "torso height"), (0.0, 40.0, "shoulder width")])
def test_camera_depth_from_the_less_foreshortened_segment(body_model, yaw, pitch, expect):
    """Turned 50 degrees the shoulders look narrow (depth from the torso height); leaning 40
    degrees toward the camera the torso looks short (depth from the shoulder width). Measured
    (open model, 3.01 m): turned, translation depth 3.000 m (the upper-body camera 2.41 m, 20 %
    off, its nose fallback); leaning, 2.78 m (the shoulders are 0.2 m nearer than the pelvis;
    the upper-body camera gives 2.79 m too)."""
    from dexavatar.video.initialise import camera_from_torso
    from dexavatar.video.whole_body import camera_from_body, standing_keypoints

    pose = np.zeros((21, 3), np.float32)
    # a pitch leans the trunk (spine1) toward the camera, the legs stay upright
    pose[2] = Rotation.from_euler("x", pitch, degrees=True).as_rotvec()
    s = standing_keypoints(body_model, image_size=SIZE, distance_m=3.0, yaw_deg=yaw, body_pose=pose)
    _, transl, info = camera_from_body(s["keypoints"], body_model)
    assert info["depth_from"] == [expect]
    true_z = float(s["params"]["transl"][0, 2])
    assert abs(transl[0, 2] - true_z) / abs(true_z) < (0.1 if pitch else 0.02), (transl[0], true_z)
    if yaw:
        _, upper = camera_from_torso(s["keypoints"], body_model=body_model)
        assert abs(upper[0, 2] - true_z) / abs(true_z) > 0.15  # the shoulder width alone is fooled


def test_orientation_start_from_hips_and_shoulders(body_model):
    from dexavatar.video.whole_body import orientation_from_torso, standing_keypoints

    s = standing_keypoints(body_model, image_size=SIZE, yaw_deg=0.0, roll_deg=20.0)
    go = orientation_from_torso(s["keypoints"])
    assert abs(np.degrees(go[0, 2]) - 20.0) < 3.0 and np.abs(go[0, :2]).max() < 0.05
    back = standing_keypoints(body_model, image_size=SIZE, yaw_deg=180.0)
    go = orientation_from_torso(back["keypoints"])
    assert _orientation_error_deg(go[0], back["params"]["global_orient"][0]) < 5.0


def test_cli_prints_the_body_parts(env, standing, tmp_path, capsys):
    from dexavatar.cli import main
    from dexavatar.video.whole_body import write_openpose_json

    path = write_openpose_json(tmp_path / "one_keypoints.json", standing["openpose"])
    rc = main(["fit-video", str(path), "--out", str(tmp_path / "out"), "--image-size", f"{SIZE[0]}x{SIZE[1]}",
               "--iterations", "2", "--prior-budget", "tiny", "--no-videos", "--no-export", "--no-progress",
               "--whole-body", "off"])
    assert rc in (0, None)
    out = capsys.readouterr().out
    assert "body parts fitted: upper (whole_body='off'" in out
    assert json.loads((tmp_path / "out" / "report.json").read_text())["body_parts"] == ["upper"]
