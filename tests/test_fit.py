"""The staged optimiser (dexavatar.fitting.fit) and the method presets (dexavatar.fitting.methods)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dexavatar.anatomy.poses import demo_pose
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project
from dexavatar.fitting.fit import FitResult, fit_signs, fit_vertices, reprojection_error
from dexavatar.fitting.methods import WEIGHT_KEYS, list_methods, load_method
from dexavatar.fitting.observations import SignObservations

#: a pure data fit: every prior, supervision and regulariser off (direct axis-angle poses)
DATA_ONLY = dict(body_prior="", hand_prior="", temporal=False, latent_init="encode", one_handed="off",
                 weights={k: 0.0 for k in WEIGHT_KEYS} | {"data": [1.0], "body_joints": [1.0], "hand_joints": [1.0],
                                                          "face_joints": [1.0]},
                 lbfgs={"iterations": 150})


def _camera(model):
    from dexavatar.synthetic.eval_set import _upper_body_camera

    with torch.no_grad():
        kp = model(**demo_pose("signer_space", model)).keypoints.numpy()
    return _upper_body_camera(kp.astype(np.float64), 514, 300)


def _observations(model, params: dict, camera, init: dict, name="test") -> SignObservations:
    T = len(params["body_pose"])
    with torch.no_grad():
        kp = model(**{k: torch.as_tensor(np.broadcast_to(v, (T, 10)).copy() if k == "betas" else v)
                      for k, v in params.items()}).keypoints.double().numpy()
    uv, valid = select(project(kp, camera), COCO_WHOLEBODY)
    conf = np.broadcast_to(valid.astype(np.float32), uv.shape[:2]).copy()
    return SignObservations(name, np.where(valid[None, :, None], uv, 0.0), conf, camera, init,
                            gt={k: np.asarray(v) for k, v in params.items()})


def _gt_vertices(model, params):
    return fit_vertices(FitResult("gt", "gt", {k: np.asarray(v) for k, v in params.items()}), model)


def _perturbed(model, T=2, seed=0, scale=0.08):
    pose = demo_pose("signer_space", model, batch=T)
    rng = np.random.default_rng(seed)
    gt = {k: pose[k].numpy().astype(np.float32) for k in ("body_pose", "left_hand_pose", "right_hand_pose")}
    gt["betas"] = np.zeros(10, np.float32)
    init = {k: (v + rng.normal(0, scale, v.shape)).astype(np.float32) if k != "betas" else v for k, v in gt.items()}
    # the legs and spine are not observed (lower body off, no depth): perturb the arms and hands only
    arms = [j - 1 for j in (13, 14, 16, 17, 18, 19, 20, 21)]
    keep = np.setdiff1d(np.arange(21), arms)
    init["body_pose"][:, keep] = gt["body_pose"][:, keep]
    return gt, init


def test_every_preset_loads_and_names_its_stages():
    names = list_methods()
    assert {"dexavatar", "smplifyx", "eva_like", "init_only"} <= set(names)
    for n in names:
        m = load_method(n)
        assert m.num_stages >= 1 and all(set(s) == set(WEIGHT_KEYS) for s in m.stages)
    dex = load_method("dexavatar")
    assert dex.num_stages == 3 and dex.free == ["body", "hands"] and dex.temporal
    assert [s["hand_joints"] for s in dex.stages] == [0.5, 1.5, 2.5]  # the released schedule (params/methods/dexavatar.yaml)
    assert [s["hand_prior"] for s in dex.stages] == [0.0, 4.78, 4.78]
    sx = load_method("smplifyx")
    assert sx.num_stages == 5 and [s["collision"] for s in sx.stages] == [0, 0, 0, 0.01, 1.0]
    assert not sx.temporal and sx.body_prior.startswith("vposer_like")
    # camera / orientation from the torso first, then fixed (the measurement in smplifyx.yaml)
    assert sx.camera_init["enabled"] and not {"global_orient", "transl"} & set(sx.free)
    assert not dex.camera_init["enabled"] and dex.hand_free == "dominant"  # the released choice (measured: within noise)
    eva = load_method("eva_like")  # base: smplifyx, overrides merged key by key
    assert eva.num_stages == 5 and eva.stages[0]["init_body_core"] == 1200 and eva.stages[0]["hand_prior"] == 404
    assert [s["body_prior"] for s in eva.stages] == [4.78] * 5 and not eva.camera_init["enabled"]


def test_preset_errors_name_the_problem(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: dexavatar\nweigths: {data: 1}\n")
    with pytest.raises(ValueError, match="weigths"):
        load_method(bad)
    bad.write_text("weights: {data: [1, 2], body_joints: [1, 2, 3]}\n")
    with pytest.raises(ValueError, match="one value per stage"):
        load_method(bad)
    with pytest.raises(FileNotFoundError, match="presets:"):
        load_method("no_such_method")


def test_recovers_a_known_pose_from_clean_keypoints(body_model):
    camera = _camera(body_model)
    gt, init = _perturbed(body_model)
    obs = _observations(body_model, gt, camera, init)
    before = np.linalg.norm(_gt_vertices(body_model, init) - _gt_vertices(body_model, gt), axis=-1).mean() * 1000
    res = fit_signs([obs], load_method("dexavatar", **DATA_ONLY), body_model, priors={"body": None, "hand": None},
                    progress=False)[0]
    err = np.linalg.norm(fit_vertices(res, body_model) - _gt_vertices(body_model, gt), axis=-1)
    assert before > 20.0  # the start is far off
    # 2.9 mm with 2 torch threads, 3.04 with 1 (the reduction order changes the LBFGS path): an
    # eighth of the start's error either way
    assert err.mean() * 1000 < 3.5, f"mean vertex error {err.mean() * 1000:.2f} mm (start {before:.1f} mm)"
    assert reprojection_error(res, obs, body_model)["all"] < 0.5
    h = res.history
    assert list(h.columns[:3]) == ["frame", "stage", "step"] and h["total"].iloc[-1] < h["total"].iloc[0] * 1e-3


def test_latent_fit_recovers_a_pose_the_prior_can_express(body_model):
    from dexavatar.priors.models import PoseVAE

    torch.manual_seed(0)
    body_prior, hand_prior = PoseVAE(21, 8, width=64, depth=2).eval(), PoseVAE(15, 6, width=64, depth=2).eval()
    for p in (*body_prior.parameters(), *hand_prior.parameters()):
        p.requires_grad_(False)
    z = torch.randn(2, 8) * 0.5
    zh = {s: torch.randn(2, 6) * 0.5 for s in ("left", "right")}
    gt = {"body_pose": body_prior.decode(z)["pose"].numpy(), "betas": np.zeros(10, np.float32)}
    for s in ("left", "right"):
        gt[f"{s}_hand_pose"] = hand_prior.decode_hand(zh[s], s)["pose"].numpy()
    camera = _camera(body_model)
    obs = _observations(body_model, gt, camera, {"betas": np.zeros(10)})
    method = load_method("dexavatar", **{**DATA_ONLY, "body_prior": "x", "hand_prior": "y", "latent_init": "zero"})
    res = fit_signs([obs], method, body_model, priors={"body": body_prior, "hand": hand_prior}, progress=False)[0]
    zero = {"body_pose": body_prior.decode(torch.zeros(2, 8))["pose"].numpy(), "betas": np.zeros(10, np.float32)}
    for s in ("left", "right"):
        zero[f"{s}_hand_pose"] = hand_prior.decode_hand(torch.zeros(2, 6), s)["pose"].numpy()
    res0 = FitResult("zero", "zero", zero)
    err = np.linalg.norm(fit_vertices(res, body_model) - _gt_vertices(body_model, gt), axis=-1).mean(-1) * 1000
    start = np.linalg.norm(fit_vertices(res0, body_model) - _gt_vertices(body_model, gt), axis=-1).mean() * 1000
    # frame 0 is recovered; frame 1, from the zero latent, ends in a local minimum at about 7.6 mm
    # with any one L-BFGS on it (torch's on that frame alone too)
    assert start > 10.0 and err[0] < 1.0 and err.mean() < 0.6 * start, f"vertex errors {err} mm (start {start:.1f} mm)"
    assert res.latents["body"].shape == (2, 8) and res.latents["left"].shape == (2, 6)


def test_bad_frames_finish_flagged_and_finite(body_model):
    camera = _camera(body_model)
    gt, init = _perturbed(body_model, T=4, scale=0.05)
    obs = _observations(body_model, gt, camera, init)
    kp, conf = obs.kp2d.copy(), obs.conf.copy()
    kp[1] = np.nan              # a frame of NaN keypoints
    conf[2, 91:] = 0.0          # a frame without hands
    obs = SignObservations("bad", kp, conf, camera, init)
    method = load_method("dexavatar", **{**DATA_ONLY, "temporal": True,
                                         "weights": DATA_ONLY["weights"] | {"temporal": [2000.0],
                                                                             "init_lhand": [10.0], "init_rhand": [10.0]},
                                         "lbfgs": {"iterations": 15}})
    res = fit_signs([obs], method, body_model, priors={"body": None, "hand": None}, progress=False)[0]
    for k, v in res.params.items():
        assert np.isfinite(v).all(), k
    assert "nonfinite_input" in res.flags[1] and "no_keypoints" in res.flags[1]
    assert "no_left_hand" in res.flags[2] and "no_right_hand" in res.flags[2]
    assert not res.flags[0] and not res.flags[3]
    assert set(res.flagged_frames()) == {1, 2}
    assert np.isfinite(res.history[list(res.history.columns[3:])].to_numpy()).all()


def test_one_nonfinite_element_does_not_poison_the_batch(body_model, monkeypatch):
    """Element 0's loss is made NaN: element 1 still converges, element 0 is flagged and kept finite."""
    from dexavatar.fitting import fit as fit_module

    camera = _camera(body_model)
    gt, init = _perturbed(body_model, T=1)
    obs = [_observations(body_model, gt, camera, init, name=n) for n in ("poisoned", "healthy")]
    original = fit_module._Fitter.terms

    def terms(self, v, b, w, pairs=None):
        T, p = original(self, v, b, w, pairs)
        poison = torch.tensor([float("nan"), 0.0], dtype=T["total"].dtype)
        return {**T, "total": T["total"] + poison}, p

    monkeypatch.setattr(fit_module._Fitter, "terms", terms)
    method = load_method("dexavatar", **DATA_ONLY)
    res = fit_signs(obs, method, body_model, priors={"body": None, "hand": None}, progress=False)
    assert "nonfinite_loss" in res[0].flags[0] and not res[1].flags[0]
    assert all(np.isfinite(v).all() for v in res[0].params.values())
    err = np.linalg.norm(fit_vertices(res[1], body_model) - _gt_vertices(body_model, gt), axis=-1).mean() * 1000
    assert err < 3.0


def test_one_handed_sign_ignores_the_other_hand(body_model):
    """With the decision fixed to the right hand, garbage on the left hand's keypoints does not move the fit."""
    camera = _camera(body_model)
    gt, init = _perturbed(body_model, T=1, scale=0.05)
    obs = _observations(body_model, gt, camera, init)
    kp = obs.kp2d.copy()
    kp[:, 91:112] += 60.0  # the (non-dominant) left hand's detections are far off
    kp[:, 9] += 60.0       # and so is the left wrist
    garbled = SignObservations("one", kp, obs.conf, camera, init, one_handed=True, dominant="right")
    method = load_method("dexavatar", **{**DATA_ONLY, "one_handed": "truth"})
    res = fit_signs([garbled], method, body_model, priors={"body": None, "hand": None}, progress=False)[0]
    assert res.decision["used"] == "right"
    err = np.linalg.norm(fit_vertices(res, body_model) - _gt_vertices(body_model, gt), axis=-1)
    from dexavatar.body_model.regions import vertex_regions

    rhand = vertex_regions(body_model)["RHand"]
    assert err[0][rhand].mean() * 1000 < 3.0


def test_init_only_returns_the_regressor_output(body_model):
    camera = _camera(body_model)
    gt, init = _perturbed(body_model, T=2)
    obs = _observations(body_model, gt, camera, init)
    res = fit_signs([obs], "init_only", body_model, progress=False)[0]
    np.testing.assert_array_equal(res.params["body_pose"], obs.init["body_pose"])
    assert res.history is None


def test_camera_init_recovers_a_known_orientation_and_translation(body_model):
    """Torso keypoints of a body turned 25 degrees and 30 cm further away: the camera
    initialisation (similar triangles, then orientation / translation) recovers both."""
    from scipy.spatial.transform import Rotation

    camera = _camera(body_model)
    gt, init = _perturbed(body_model, T=2, scale=0.0)
    true_orient = Rotation.from_euler("y", [[25.0], [-20.0]], degrees=True).as_rotvec().astype(np.float32)
    away = camera.R.T @ np.array([0.0, 0.0, 0.3])  # 30 cm along the optical axis, world frame
    gt["global_orient"], gt["transl"] = true_orient, np.tile(away.astype(np.float32), (2, 1))
    init = {**init, "global_orient": np.zeros((2, 3), np.float32), "transl": np.zeros((2, 3), np.float32)}
    obs = _observations(body_model, gt, camera, init)
    method = load_method("smplifyx", **{**DATA_ONLY, "free": ["body", "hands"], "lbfgs": {"iterations": 1},
                                        "camera_init": {"enabled": True, "iterations": 60}})
    res = fit_signs([obs], method, body_model, priors={"body": None, "hand": None}, progress=False)[0]
    assert res.stage_names[:2] == ["start", "camera"] and len(res.stage_params) == 2 + method.num_stages
    cam = res.stage_params[1]
    err = Rotation.from_rotvec(cam["global_orient"]).inv() * Rotation.from_rotvec(true_orient)
    start = Rotation.from_rotvec(res.stage_params[0]["global_orient"]).inv() * Rotation.from_rotvec(true_orient)
    assert np.degrees(start.magnitude()).min() > 19.0
    assert np.degrees(err.magnitude()).max() < 3.0, np.degrees(err.magnitude())
    assert np.abs(cam["transl"] - gt["transl"]).max() < 0.02, cam["transl"] - gt["transl"]
    assert (res.history["stage"] == -1).any()  # the camera stage's evaluations are in the history


def test_camera_init_preset_keys_are_checked(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: smplifyx\ncamera_init: {enabled: true, points: [5]}\n")
    with pytest.raises(ValueError, match="camera_init.points"):
        load_method(bad)
    bad.write_text("base: smplifyx\ncamera_init: {enabeld: true}\n")
    with pytest.raises(ValueError, match="camera_init"):
        load_method(bad)


def test_head_points_are_weighted_in_stage_one(body_model):
    """SMPLify-X's face weights (0 in stages 1-4) scale the face contour only: a detection of the
    nose, eyes and ears alone still gives a data term in stage 1."""
    from dexavatar.fitting import fit as fit_module

    camera = _camera(body_model)
    gt, init = _perturbed(body_model, T=1)
    obs = _observations(body_model, gt, camera, init)
    conf = np.zeros_like(obs.conf)
    conf[:, 0:5] = 1.0
    kp = obs.kp2d.copy()
    kp[:, 0:5] += 15.0  # the head points are off by 15 px
    head_only = SignObservations("head", kp, conf, camera, init)
    method = load_method("smplifyx", **{"body_prior": "", "hand_prior": ""})
    assert method.stages[0]["face_joints"] == 0.0
    fitter = fit_module._Fitter(method, body_model, {"body": None, "hand": None}, False)
    d = fit_module._decide(head_only, method)
    b = fit_module._Batch([(0, 0)], [head_only], [d], method, fitter.relaxed, fitter.dtype)
    v = fitter.init_vars(b, None)
    T, _ = fitter.terms(v, b, method.stages[0])
    assert float(T["data"][0].detach()) > 0.0
    body, hands, face = fit_module._coco_groups()
    assert body[0:5].all() and not face[0:5].any() and face[23:91].all()


def test_hands_given_to_the_wrong_side_are_put_back():
    from dexavatar.fitting.observations import hand_swaps, unswap_hands

    T = 4
    kp = np.zeros((T, 133, 2), np.float32)
    conf = np.zeros((T, 133), np.float32)
    kp[:, 5], kp[:, 6] = (300, 100), (200, 100)      # shoulders (left on the image right), width 100
    kp[:, 9], kp[:, 10] = (320, 220), (180, 220)     # body wrists
    conf[:, [5, 6, 9, 10]] = 0.9
    hand = np.random.default_rng(0).normal(0, 5, (21, 2))
    kp[:, 91:112], kp[:, 112:133] = kp[:, 9][:, None] + hand, kp[:, 10][:, None] + hand
    conf[:, 91:133] = 0.9
    kp[1, 91:112], kp[1, 112:133] = kp[0, 112:133], kp[0, 91:112]   # frame 1: hands exchanged
    conf[2, 10], conf[2, 91:112] = 0.0, 0.0                          # frame 2: right wrist missed, left hand missed,
    kp[2, 112:133] = kp[2, 9] + hand                                 # the one hand found sits at the left wrist
    kp[3, 9], kp[3, 10] = (250, 220), (255, 220)                     # frame 3: hands together: no evidence
    kp[3, 91:112], kp[3, 112:133] = kp[3, 10] + hand, kp[3, 9] + hand
    assert hand_swaps(kp, conf).tolist() == [False, True, True, False]
    fixed, fconf, swapped = unswap_hands(kp, conf)
    np.testing.assert_allclose(fixed[1, 91:112], kp[0, 91:112])
    np.testing.assert_allclose(fixed[2, 91:112], kp[2, 112:133])
    assert fconf[2, 91:112].min() == pytest.approx(0.9) and fconf[2, 112:133].max() == 0.0
    obs = _observations_from_arrays(kp, conf)
    assert [("hands_swapped" in f) for f in obs.input_flags()] == [False, True, True, False]


def _observations_from_arrays(kp, conf):
    from dexavatar.camera import front_camera
    from dexavatar.fitting.observations import SignObservations

    T = kp.shape[0]
    return SignObservations("x", kp, conf, front_camera(514, 300, target=(0, 0.3, 0), extent=1.0),
                            {"betas": np.zeros(10), "body_pose": np.zeros((T, 21, 3))})


@pytest.mark.parametrize("optimizer", ["batched", "torch"])
def test_a_sign_fits_the_same_alone_and_with_15_batch_mates(body_model64, no_prior_preset, optimizer):
    """A sign's fit does not depend on the other signs of its batch (BatchedLBFGS: one L-BFGS per
    problem). In float64 the only difference left is the rounding of the batched closure (about
    1e-15), so the fits agree to 1e-9 rad; torch's LBFGS over the summed loss shares curvature
    pairs and step lengths between the signs and moves this sign by orders of magnitude more."""
    model = body_model64
    camera = _camera(model)
    obs = []
    for k in range(16):  # different starts and, from the second sign on, different poses
        gt, init = _perturbed(model, T=2, seed=k, scale=0.08 + 0.02 * (k % 4))
        if k:
            gt["body_pose"][:, 18, 1] += 0.1 * k  # the right elbow bent further
        obs.append(_observations(model, gt, camera, init, name=f"s{k:02d}"))
    method = load_method(no_prior_preset, lbfgs={"optimizer": optimizer, "iterations": 20})
    none = {"body": None, "hand": None}
    alone = fit_signs(obs[:1], method, model, priors=none, progress=False)[0]
    together = fit_signs(obs, method, model, priors=none, progress=False)[0]
    moved = max(float(np.abs(alone.params[k] - together.params[k]).max()) for k in alone.params)
    if optimizer == "batched":
        assert moved < 1e-9, f"the batch mates moved the fit by {moved:.3g} rad"
        assert len(alone.history) == len(together.history)  # the same evaluations of its own problem
    else:
        assert moved > 1e-4, f"torch's summed LBFGS should couple the signs (moved {moved:.3g})"
