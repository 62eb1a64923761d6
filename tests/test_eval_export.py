"""Exporting the synthetic evaluation set in the real layouts and reading it back
(dexavatar.synthetic.eval_export, dexavatar.io.regressors, observations.load_observations)."""
from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

from dexavatar.fitting.observations import (
    MissingInputWarning,
    ObservationFormatError,
    from_eval_set,
    load_keypoints_folder,
    load_observations,
    load_sign_folder,
)
from dexavatar.io.detections import DetectionFormatError
from dexavatar.io.regressors import (
    RegressorFormatError,
    load_hamer_folder,
    load_smplerx_folder,
    mirror_axis_angle,
    write_smplerx_frame,
)
from dexavatar.io.sgnify import SgnifyEvalSet
from dexavatar.synthetic.eval_export import export_eval_set, gt_vertices, render_sign_frames
from dexavatar.synthetic.eval_set import EvalSetConfig, generate_eval_set


@pytest.fixture(scope="module")
def tiny(body_model):
    return generate_eval_set(EvalSetConfig.tiny(frames_per_sign=8), body_model)  # the tests below drop and corrupt frames 4-7


@pytest.fixture(scope="module")
def exported(tiny, body_model, tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    summary = export_eval_set(tiny, root, body_model, meshes=True, frames=False, progress=False)
    assert summary["signs"] == tiny.config.num_signs and summary["frames"] == tiny.config.num_signs * tiny.config.frames_per_sign
    return root


def _copy_sign(exported, tmp_path, i=0):
    name = sorted(p.name for p in exported.iterdir() if p.is_dir())[i]
    dst = tmp_path / name
    shutil.copytree(exported / name, dst)
    shutil.copy(exported / "signs.txt", tmp_path / "signs.txt")
    return dst


def test_sgnify_layout_round_trip(tiny, exported, body_model):
    ev = SgnifyEvalSet(exported)
    assert ev.signs == [(s["name"], s["one_handed"]) for s in tiny.signs]
    assert ev.total_frames() == 24
    assert ev.is_complete(ev.validate(check_images=False))
    assert (exported / "signs.txt").read_bytes().count(b"\r\n") == 3
    labels = json.loads((exported / "labels.json").read_text())
    for i, s in enumerate(tiny.signs):
        ids = list(tiny.sign(i)["frame_ids"])  # numbered as in the sign's sequence, as a real clip's frames
        assert list(ev.central_frames(s["name"])) == ids and labels[s["name"]]["frame_ids"] == ids
        assert labels[s["name"]]["dominant"] == s["dominant"]
        verts = gt_vertices(tiny, i, body_model)
        for t in (0, s["frames"] - 1):
            v, faces = ev.gt_mesh(s["name"], ids[t])
            np.testing.assert_allclose(v, verts[t], atol=1e-5)
            np.testing.assert_array_equal(faces, body_model.faces_np)


def test_load_observations_equals_from_eval_set(tiny, exported):
    obs = load_observations(exported)
    assert [o.name for o in obs] == [s["name"] for s in tiny.signs]
    for i, o in enumerate(obs):
        ref = from_eval_set(tiny, i)
        np.testing.assert_allclose(o.kp2d, ref.kp2d, atol=1e-4)
        np.testing.assert_allclose(o.conf, ref.conf, atol=1e-6)
        assert o.one_handed == ref.one_handed and o.dominant == ref.dominant and o.gt is None
        for k in ref.init:
            np.testing.assert_allclose(o.init[k], ref.init[k], atol=1e-5, err_msg=k)
        for side in ("left", "right"):
            np.testing.assert_allclose(o.hands[side], ref.hands[side], atol=1e-5)
        for k in ("fx", "fy", "cx", "cy", "width", "height"):
            assert getattr(o.camera, k) == pytest.approx(getattr(ref.camera, k))
        np.testing.assert_allclose(o.camera.R, ref.camera.R, atol=1e-9)
        np.testing.assert_allclose(o.camera.t, ref.camera.t, atol=1e-6)
        assert not any(o.input_flags()[t] and "nonfinite_input" in o.input_flags()[t] for t in range(8))


def test_export_reads_back_as_exactly_the_fitting_inputs(tiny, exported):
    """Issue 31: from the exported folder the Hand Decision Maker picked another hand than from
    the embedded set, because the export kept only the segment's frames of the decision track.
    Every field of the fitting inputs now reads back: the frames and their numbers, keypoints,
    camera, initialisation, hands, the flags, and the whole decision track."""
    from dexavatar.fitting.hand_decision import decide_hand, resolve

    obs = load_observations(exported)
    assert [o.name for o in obs] == [s["name"] for s in tiny.signs]
    assert any(tiny.signs[i]["one_handed"] for i in range(len(obs)))
    for i, o in enumerate(obs):
        ref = from_eval_set(tiny, i)
        assert (o.name, o.one_handed, o.dominant, o.lower_body) == (ref.name, ref.one_handed, ref.dominant, ref.lower_body)
        np.testing.assert_array_equal(o.frame_ids, ref.frame_ids)
        np.testing.assert_array_equal(o.kp2d, ref.kp2d)  # JSON holds float32 values exactly
        np.testing.assert_array_equal(o.conf, ref.conf)
        np.testing.assert_array_equal(o.nonfinite, ref.nonfinite)
        np.testing.assert_array_equal(o.swapped, ref.swapped)
        assert o.input_flags() == ref.input_flags()
        assert set(o.init) == set(ref.init)
        for k in ref.init:
            np.testing.assert_allclose(o.init[k], ref.init[k], atol=1e-5, err_msg=k)
        assert set(o.hands) == set(ref.hands)
        for side in ref.hands:
            np.testing.assert_allclose(o.hands[side], ref.hands[side], atol=1e-5, err_msg=side)
        for k in ("fx", "fy", "cx", "cy", "width", "height"):
            assert getattr(o.camera, k) == pytest.approx(getattr(ref.camera, k), rel=1e-9), k
        np.testing.assert_allclose(o.camera.R, ref.camera.R, atol=1e-9)
        np.testing.assert_allclose(o.camera.t, ref.camera.t, atol=1e-6)
        for got, want in zip(o.decision_input(), ref.decision_input()):  # the Hand Decision Maker's input
            np.testing.assert_array_equal(got, want)
        if ref.decision_track is not None:
            assert len(ref.decision_track["kp2d"]) > o.num_frames  # the whole track, not the segment
            np.testing.assert_array_equal(o.decision_track["frame_ids"], ref.decision_track["frame_ids"])
            for rule in ("track", "released"):
                xy, conf = (o.kp2d, o.conf) if rule == "released" else o.decision_input()
                rxy, rconf = (ref.kp2d, ref.conf) if rule == "released" else ref.decision_input()
                assert resolve(decide_hand(xy, conf, rule)) == resolve(decide_hand(rxy, rconf, rule))


def test_mmpose_file_is_what_the_loader_reads(tiny, exported):
    name = tiny.signs[1]["name"]
    xy, conf, ids, kind = load_keypoints_folder(exported / name / "keypoints")
    assert kind == "mmpose" and ids == list(tiny.sign(1)["frame_ids"])
    np.testing.assert_allclose(xy, tiny.sign(1)["kp2d"], atol=1e-4)
    data = json.loads((exported / name / "keypoints" / f"{name}.json").read_text())
    inst = data[0]["instances"][0]
    assert len(inst["keypoints"]) == 133 and len(inst["keypoint_scores"]) == 133 and len(inst["bbox"][0]) == 4


def test_hamer_files_mirror_left_hands(tiny, exported):
    a, cam = tiny.sign(0), tiny.camera(0)
    raw = np.load(exported / tiny.signs[0]["name"] / "hamer" / f"{a['frame_ids'][3]:06d}.npz")
    left = int(np.flatnonzero(raw["is_right"] == 0)[0])
    from scipy.spatial.transform import Rotation

    stored = Rotation.from_matrix(raw["pred_mano_params.hand_pose"][left]).as_rotvec()
    np.testing.assert_allclose(stored, mirror_axis_angle(a["hamer_left_hand_pose"][3]), atol=1e-5)
    hands = load_hamer_folder(exported / tiny.signs[0]["name"] / "hamer")
    assert hands.num_frames == 8 and all(hands.valid[s].all() for s in ("left", "right"))
    R = np.asarray(cam.R)
    for side in ("left", "right"):
        np.testing.assert_allclose(hands.hand_pose[side], a[f"hamer_{side}_hand_pose"], atol=1e-5)
        np.testing.assert_allclose(hands.kp3d[side], a[f"hamer_{side}_kp3d"] @ R.T, atol=1e-5)
        np.testing.assert_allclose(hands.kp2d[side], a[f"hamer_{side}_kp2d"], atol=1e-4)
        wrist = 20 if side == "left" else 21
        np.testing.assert_allclose(hands.cam_t[side], a["joints3d"][:, wrist] @ R.T + cam.t, atol=1e-5)
        det = np.linalg.det(hands.global_orient[side])
        np.testing.assert_allclose(det, 1.0, atol=1e-5)


def test_missing_and_nan_inputs_are_flagged_not_dropped(tiny, exported, tmp_path):
    sign = _copy_sign(exported, tmp_path)
    kp_file = next((sign / "keypoints").glob("*.json"))
    data = json.loads(kp_file.read_text())
    data[2]["instances"][0]["keypoints"][5] = [float("nan"), 10.0]        # NaN point
    data[5]["instances"][0]["keypoint_scores"][91:112] = [0.0] * 21       # no left hand
    del data[4]                                                           # no person in frame 4
    kp_file.write_text(json.dumps(data))
    ids = tiny.sign(0)["frame_ids"]                                       # sign 0 is two-handed: no track
    (sign / "hamer" / f"{ids[3]:06d}.npz").unlink()                       # no HaMeR hands
    (sign / "smplerx" / "smplx" / f"{ids[6]:05d}_0.npz").unlink()         # no SMPLer-X result
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        obs = load_sign_folder(sign)
    messages = [str(w.message) for w in caught if issubclass(w.category, MissingInputWarning)]
    assert any(f"HaMeR left hand in frames [{ids[3]}]" in m for m in messages)
    assert any(f"SMPLer-X result for frames [{ids[6]}]" in m for m in messages)
    assert obs.num_frames == 8 and obs.one_handed == tiny.signs[0]["one_handed"]
    flags = obs.input_flags()
    assert "nonfinite_input" in flags[2] and obs.conf[2, 5] == 0
    assert "no_keypoints" in flags[4] and obs.conf[4].max() == 0
    assert "no_left_hand" in flags[5] and "no_right_hand" not in flags[5]
    assert flags[0] == []
    ref = from_eval_set(tiny, 0)
    np.testing.assert_allclose(obs.hands["left"][3], ref.init["left_hand_pose"][3], atol=1e-6)
    np.testing.assert_allclose(obs.init["body_pose"][6], ref.init["body_pose"][5], atol=1e-6)  # nearest


def test_frame_count_mismatch_names_the_sign(tiny, exported, tmp_path):
    sign = _copy_sign(exported, tmp_path, 1)
    for sub in ("smplx", "meta"):
        for f in (sign / "smplerx" / sub).glob(f"{tiny.sign(1)['frame_ids'][7]:05d}_0.*"):
            f.unlink()
    with pytest.raises(ObservationFormatError, match=rf"{sign.name}.*keypoints 8, smplerx 7"):
        load_sign_folder(sign)


def test_malformed_files_give_clear_errors(tiny, exported, tmp_path):
    sign = _copy_sign(exported, tmp_path, 2)
    ids = tiny.sign(2)["frame_ids"]
    bad = sign / "hamer" / f"{ids[1]:06d}.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(RegressorFormatError, match=rf"{bad.name}: not a readable .npz \(not a zip") as err:
        load_hamer_folder(sign / "hamer")
    assert "unsafely" not in str(err.value)
    np.savez(bad, is_right=np.ones(1))
    with pytest.raises(RegressorFormatError, match=f"{bad.name}: missing key 'pred_mano_params"):
        load_hamer_folder(sign / "hamer")
    meta = sign / "smplerx" / "meta" / f"{ids[2]:05d}_0.json"
    meta.write_text(json.dumps({"princpt": [1, 2]}))
    with pytest.raises(RegressorFormatError, match=f"{meta.name}: missing key 'focal'"):
        load_smplerx_folder(sign / "smplerx")
    np.savez(sign / "smplerx" / "smplx" / f"{ids[3]:05d}_0.npz", body_pose=np.zeros(5))
    with pytest.raises(RegressorFormatError, match=f"{ids[3]:05d}_0.npz: missing key"):
        load_smplerx_folder(sign / "smplerx", frame_ids=[int(ids[3])])
    kp_file = next((sign / "keypoints").glob("*.json"))
    kp_file.write_text("[{\"frame_id\": 0, \"instances\": [{\"keypoints\": [[1, 2]], \"keypoint_scores\": [1]}]}]")
    with pytest.raises(DetectionFormatError, match=r"\.json: frame_id 0, instance 0 keypoints has 2 values"):
        load_sign_folder(sign)
    for err in (RegressorFormatError, ObservationFormatError):
        assert issubclass(err, ValueError)


def test_smplerx_camera_frame_output(tmp_path):
    """SMPLer-X's own files (no cam_R / cam_t): camera frame, transl = the camera translation."""
    rng = np.random.default_rng(0)
    transl = np.array([0.0, 0.2, 3.0]) + rng.normal(0, 0.01, (4, 3))
    for f in range(4):
        write_smplerx_frame(tmp_path, f, {"body_pose": np.full((21, 3), 0.1), "betas": np.arange(10) / 10,
                                          "global_orient": [np.pi, 0, 0], "transl": transl[f]},
                            focal=(5000 + f, 5000 + f), princpt=(250, 150), bbox=(0, 0, 100, 200))
    write_smplerx_frame(tmp_path, 2, {"transl": [9, 9, 9]}, focal=(1, 1), princpt=(0, 0), bbox=(0, 0, 5, 5),
                        bbox_id=1)  # a smaller second person: ignored
    p = load_smplerx_folder(tmp_path)
    assert p.num_frames == 4 and p.missing == []
    np.testing.assert_allclose(p.camera.R, np.eye(3))
    np.testing.assert_allclose(p.camera.t, np.median(transl, 0), atol=1e-6)
    assert p.camera.fx == pytest.approx(5001.5) and (p.camera.width, p.camera.height) == (500, 300)
    init = p.init()
    np.testing.assert_allclose(init["transl"], transl - np.median(transl, 0), atol=1e-6)
    np.testing.assert_allclose(init["global_orient"][:, 0], np.pi, atol=1e-6)
    np.testing.assert_allclose(init["betas"], np.arange(10) / 10, atol=1e-6)


def test_openpose_and_sapiens_keypoint_folders(tiny, tmp_path):
    a = tiny.sign(0)
    xy, conf = a["kp2d"], a["kp_conf"]
    body25 = {0: 0, 16: 1, 15: 2, 18: 3, 17: 4, 5: 5, 2: 6, 6: 7, 3: 8, 7: 9, 4: 10, 12: 11, 9: 12, 13: 13,
              10: 14, 14: 15, 11: 16, 19: 17, 20: 18, 21: 19, 22: 20, 23: 21, 24: 22}
    op, sp = tmp_path / "op", tmp_path / "sp"
    op.mkdir()
    sp.mkdir()
    for t in range(len(xy)):
        trip = lambda idx: [float(v) for j in idx for v in (*xy[t, j], conf[t, j])]  # noqa: E731
        pose = [0.0] * 75
        for b, c in body25.items():
            pose[3 * b:3 * b + 3] = [float(xy[t, c, 0]), float(xy[t, c, 1]), float(conf[t, c])]
        person = {"pose_keypoints_2d": pose, "hand_left_keypoints_2d": trip(range(91, 112)),
                  "hand_right_keypoints_2d": trip(range(112, 133)), "face_keypoints_2d": []}
        (op / f"frame_{t:06d}_keypoints.json").write_text(json.dumps({"people": [person]}))
        (sp / f"{t:06d}.json").write_text(json.dumps({"instance_info": [
            {"keypoints": xy[t].tolist(), "keypoint_scores": conf[t].tolist()}]}))
    for folder, kind in ((op, "openpose"), (sp, "sapiens")):
        got_xy, got_conf, ids, got_kind = load_keypoints_folder(folder)
        assert got_kind == kind and ids == list(range(8))
        keep = np.r_[0:23, 91:133]
        np.testing.assert_allclose(got_xy[:, keep], xy[:, keep], atol=1e-4)
        np.testing.assert_allclose(got_conf[:, keep], conf[:, keep], atol=1e-6)


def test_render_sign_frames_and_corruptions(body_model):
    from dexavatar.render import rendering_available

    if not rendering_available():
        pytest.skip("off-screen rendering unavailable")
    es = generate_eval_set(EvalSetConfig.tiny(num_signs=1, one_handed=0, frames_per_sign=4), body_model)
    clean = render_sign_frames(es, 0, body_model)
    assert clean.shape == (4, 300, 514, 3) and clean.dtype == np.uint8
    assert (clean != clean[0, 0, 0]).any(axis=-1).mean() > 0.05  # the body covers the frame
    noisy = render_sign_frames(es, 0, body_model, corruption=("noise", 3))
    assert 25 < np.std(noisy.astype(float) - clean) < 55
    blurred = render_sign_frames(es, 0, body_model, corruption=("blur", 3))
    moved = np.abs(blurred.astype(float) - clean).max(-1) > 8
    assert moved.sum() > 100 and moved.mean() < 0.2  # smeared edges, not a different picture


def test_export_with_frames(body_model, tmp_path):
    from dexavatar.render import rendering_available

    if not rendering_available():
        pytest.skip("off-screen rendering unavailable")
    es = generate_eval_set(EvalSetConfig.tiny(num_signs=1, one_handed=0, frames_per_sign=2), body_model)
    export_eval_set(es, tmp_path, body_model, meshes=False, frames=True, progress=False)
    ev = SgnifyEvalSet(tmp_path)
    report = ev.validate(check_meshes=False)
    assert ev.is_complete(report), ev.format_report(report)
