"""Detection loaders and the SGNify evaluation folder, on synthetic fixtures in tmp_path."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dexavatar.body_model import joint_maps
from dexavatar.io.detections import (
    NUM_COCO_WHOLEBODY,
    NUM_OPENPOSE,
    DetectionFormatError,
    Keypoints2D,
    load_coco_wholebody,
    load_mmpose_wholebody,
    load_openpose_folder,
    load_sapiens_json,
)
from dexavatar.io.sgnify import (
    SgnifyEvalSet,
    SgnifyFormatError,
    SgnifyLayout,
    read_segments,
    read_signs,
    total_central_frames,
)

K = NUM_COCO_WHOLEBODY


def _instance(rng, score=0.8, k=K):
    return {
        "keypoints": (rng.uniform(0, 300, (k, 2))).tolist(),
        "keypoint_scores": np.full(k, score).tolist(),
        "bbox": [[0.0, 0.0, 100.0, 200.0]],
    }


def test_layout_sizes_match_joint_maps():
    assert NUM_COCO_WHOLEBODY == len(joint_maps.COCO_WHOLEBODY)
    n = len(joint_maps.OPENPOSE_BODY25) + len(joint_maps.OPENPOSE_LHAND) + len(joint_maps.OPENPOSE_RHAND)
    assert NUM_OPENPOSE == n == 67


# ----------------------------------------------------------------------------------- MMPose
def test_mmpose_gaps_empty_frames_nan_and_best_instance(tmp_path):
    rng = np.random.default_rng(0)
    low, high = _instance(rng, 0.3), _instance(rng, 0.9)
    nan = _instance(rng, 0.7)
    nan["keypoints"][5] = [float("nan"), 3.0]
    nan["keypoint_scores"][6] = float("nan")
    frames = [
        {"frame_id": 2, "instances": [low, high]},
        {"frame_id": 3, "instances": []},          # no person
        {"frame_id": 5, "instances": [nan]},       # frame 4 missing from the list
    ]
    p = tmp_path / "pred.json"
    p.write_text(json.dumps(frames))               # json writes NaN literals
    kp = load_mmpose_wholebody(p)
    # sparse: one row per listed frame (frame 4 is not in the file, so it has no row)
    assert kp.layout == "coco_wholebody" and kp.frame_ids == [2, 3, 5]
    assert kp.xy.shape == (3, K, 2) and kp.conf.shape == (3, K)
    assert kp.xy.dtype == np.float32 and kp.conf.dtype == np.float32
    np.testing.assert_allclose(kp.xy[0], np.asarray(high["keypoints"], np.float32))
    np.testing.assert_allclose(kp.conf[0], 0.9, rtol=1e-6)
    assert not kp.conf[1].any() and not kp.xy[1].any()
    assert kp.conf[2, 5] == 0 and (kp.xy[2, 5] == 0).all()
    assert kp.conf[2, 6] == 0 and kp.conf[2, 7] == pytest.approx(0.7)
    assert np.isfinite(kp.xy).all() and np.isfinite(kp.conf).all()
    assert kp.with_conf().shape == (3, K, 3)
    assert kp.source == str(p) and kp.image_size is None


def test_mmpose_scores_clipped(tmp_path):
    inst = _instance(np.random.default_rng(1), 1.06)
    p = tmp_path / "p.json"
    p.write_text(json.dumps([{"frame_id": 0, "instances": [inst]}]))
    assert load_mmpose_wholebody(p).conf.max() == 1.0


@pytest.mark.parametrize("content, problem", [
    ("{not json", "not valid JSON"),
    ('{"a": 1}', "expected a list"),
    ('[{"instances": []}]', "frame_id"),
    ('[{"frame_id": 0, "instances": [{"keypoints": [[1, 2]], "keypoint_scores": [1]}]}]',
     r"keypoints has 2 values, expected shape \(133, 2\)"),
    ('[{"frame_id": 0, "instances": []}, {"frame_id": 0, "instances": []}]', "appears twice"),
    ('[{"frame_id": 0, "instances": [{"keypoints": []}]}]', "keypoint_scores"),
])
def test_mmpose_errors_name_file_and_problem(tmp_path, content, problem):
    p = tmp_path / "bad_pred.json"
    p.write_text(content)
    with pytest.raises(DetectionFormatError, match=problem) as e:
        load_mmpose_wholebody(p)
    assert "bad_pred.json" in str(e.value)


def test_missing_file_error(tmp_path):
    with pytest.raises(DetectionFormatError, match="nope.json: no such file"):
        load_mmpose_wholebody(tmp_path / "nope.json")


# ----------------------------------------------------------------------------------- COCO
def _coco_ann(aid, image_id, rng, vis=2):
    def trip(n):
        a = np.zeros((n, 3))
        a[:, :2] = rng.uniform(0, 400, (n, 2))
        a[:, 2] = vis
        return a.ravel().tolist()
    return {"id": aid, "image_id": image_id, "keypoints": trip(17), "foot_kpts": trip(6),
            "face_kpts": trip(68), "lefthand_kpts": trip(21), "righthand_kpts": trip(21)}


def test_coco_wholebody_order_visibility_and_image(tmp_path):
    rng = np.random.default_rng(2)
    a1, a2, a3 = _coco_ann(10, 1, rng), _coco_ann(11, 1, rng, vis=1), _coco_ann(12, 2, rng)
    a1["righthand_kpts"][2] = 0            # right-hand root unlabelled
    a1["face_kpts"][5] = 0
    data = {"images": [{"id": 1, "width": 640, "height": 480}, {"id": 2, "width": 10, "height": 5}],
            "annotations": [a1, a2, a3]}
    p = tmp_path / "ann.json"
    p.write_text(json.dumps(data))
    kp = load_coco_wholebody(p)
    assert kp.xy.shape == (3, K, 2) and kp.frame_ids == [10, 11, 12] and kp.image_size is None
    np.testing.assert_allclose(kp.xy[0, :17], np.reshape(a1["keypoints"], (17, 3))[:, :2], rtol=1e-6)
    np.testing.assert_allclose(kp.xy[0, 17:23], np.reshape(a1["foot_kpts"], (6, 3))[:, :2], rtol=1e-6)
    np.testing.assert_allclose(kp.xy[0, 91:112], np.reshape(a1["lefthand_kpts"], (21, 3))[:, :2], rtol=1e-6)
    assert kp.conf[0, 112] == 0 and kp.conf[0, 23 + 1] == 0 and kp.conf[0, 0] == 1
    assert (kp.conf[1] == 1).all()          # v = 1 (occluded but labelled) counts
    one = load_coco_wholebody(p, image_id=1)
    assert one.frame_ids == [10, 11] and one.image_size == (640, 480)
    with pytest.raises(DetectionFormatError, match="image_id 7"):
        load_coco_wholebody(p, image_id=7)
    del a3["foot_kpts"]
    p.write_text(json.dumps(data))
    with pytest.raises(DetectionFormatError, match=r"ann.json: annotation 12: missing 'foot_kpts'"):
        load_coco_wholebody(p)


# ----------------------------------------------------------------------------------- Sapiens
def test_sapiens_folder_and_single_file(tmp_path):
    rng = np.random.default_rng(3)
    d = tmp_path / "sapiens"
    d.mkdir()
    (d / "frame_000001.json").write_text(json.dumps({"instance_info": [_instance(rng, 0.2), _instance(rng, 0.6)]}))
    (d / "frame_000002.json").write_text(json.dumps({"instance_info": []}))
    kp = load_sapiens_json(d)
    assert kp.frame_ids == [1, 2] and kp.xy.shape == (2, K, 2)
    np.testing.assert_allclose(kp.conf[0], 0.6, rtol=1e-6)
    assert not kp.conf[1].any()
    single = load_sapiens_json(d / "frame_000001.json")
    assert single.num_frames == 1 and single.frame_ids == [1]
    (d / "frame_000003.json").write_text(json.dumps({"instances": []}))
    with pytest.raises(DetectionFormatError, match="frame_000003.json: expected a dict with 'instance_info'"):
        load_sapiens_json(d)
    empty = tmp_path / "sapiens_empty"
    empty.mkdir()
    with pytest.raises(DetectionFormatError, match="no \\*.json"):
        load_sapiens_json(empty)


# ----------------------------------------------------------------------------------- OpenPose
def _op_person(rng, c=0.9, hands=True):
    def trip(n):
        a = np.zeros((n, 3))
        a[:, :2] = rng.uniform(0, 500, (n, 2))
        a[:, 2] = c
        return a.ravel().tolist()
    return {"person_id": [-1], "pose_keypoints_2d": trip(25), "face_keypoints_2d": trip(70),
            "hand_left_keypoints_2d": trip(21) if hands else [],
            "hand_right_keypoints_2d": trip(21) if hands else []}


def test_openpose_folder(tmp_path):
    rng = np.random.default_rng(4)
    weak, strong = _op_person(rng, 0.3), _op_person(rng, 0.8)
    nanp = _op_person(rng, 0.5, hands=False)
    nanp["pose_keypoints_2d"][3] = None          # JSON null
    nanp["pose_keypoints_2d"][5] = float("nan")   # confidence of point 1
    files = {"clip_000000000002_keypoints.json": {"version": 1.3, "people": [weak, strong]},
             "clip_000000000000_keypoints.json": {"version": 1.3, "people": []},
             "clip_000000000001_keypoints.json": {"version": 1.3, "people": [nanp]}}
    for name, data in files.items():
        (tmp_path / name).write_text(json.dumps(data))
    (tmp_path / "notes.json").write_text("{}")   # ignored: not *_keypoints.json
    kp = load_openpose_folder(tmp_path)
    assert kp.layout == "openpose" and kp.xy.shape == (3, 67, 2) and kp.frame_ids == [0, 1, 2]
    assert not kp.conf[0].any()
    assert kp.conf[1, 1] == 0 and (kp.xy[1, 1] == 0).all()
    assert kp.conf[1, 0] == pytest.approx(0.5) and not kp.conf[1, 25:].any()
    body = np.reshape(strong["pose_keypoints_2d"], (25, 3))
    rhand = np.reshape(strong["hand_right_keypoints_2d"], (21, 3))
    np.testing.assert_allclose(kp.xy[2, :25], body[:, :2], rtol=1e-6)
    np.testing.assert_allclose(kp.xy[2, 46:], rhand[:, :2], rtol=1e-6)
    np.testing.assert_allclose(kp.conf[2], 0.8, rtol=1e-6)
    bad = _op_person(rng)
    bad["hand_left_keypoints_2d"] = bad["hand_left_keypoints_2d"][:60]
    (tmp_path / "clip_000000000003_keypoints.json").write_text(json.dumps({"people": [bad]}))
    with pytest.raises(DetectionFormatError, match=r"clip_000000000003_keypoints.json: person 0 'hand_left_keypoints_2d' has 60 values"):
        load_openpose_folder(tmp_path)


def test_openpose_empty_folder(tmp_path):
    with pytest.raises(DetectionFormatError, match="no \\*_keypoints.json"):
        load_openpose_folder(tmp_path)


def test_keypoints2d_validates_shapes():
    with pytest.raises(ValueError, match="layout"):
        Keypoints2D(np.zeros((1, 133, 2)), np.zeros((1, 133)), "smplx")
    with pytest.raises(ValueError, match=r"\(T, 67, 2\)"):
        Keypoints2D(np.zeros((1, 133, 2)), np.zeros((1, 133)), "openpose")
    kp = Keypoints2D(np.zeros((2, 67, 2)), np.full((2, 67), 2.0), "openpose")
    assert kp.frame_ids == [0, 1] and kp.conf.max() == 1.0


# ----------------------------------------------------------------------------------- SGNify
def _write_obj(path, offset=0.0):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"v {offset} 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")


@pytest.fixture()
def sgnify_root(tmp_path):
    root = tmp_path / "sgnify"
    root.mkdir()
    (root / "signs.txt").write_bytes(b"Blitz 0\r\nArzt ~0\r\nZiel ~0\r\n")
    (root / "segment.json").write_text(json.dumps({"Blitz": [2, 5], "Arzt": [0, 2], "Ziel": [1, 3]}))
    for f in range(2, 5):
        _write_obj(root / "Blitz" / "gt_meshes" / f"{f:06d}.obj", offset=f)
        (root / "Blitz" / "images").mkdir(parents=True, exist_ok=True)
        (root / "Blitz" / "images" / f"{f:06d}.png").write_bytes(b"")
    for i in range(2):                                      # fallback layout: sorted gt/*.obj
        _write_obj(root / "Arzt" / "gt" / f"mesh_{i:03d}.obj", offset=10 + i)
        (root / "Arzt" / "images").mkdir(parents=True, exist_ok=True)
        (root / "Arzt" / "images" / f"{i:06d}.jpg").write_bytes(b"")
    return root


def test_sgnify_parsers(sgnify_root, tmp_path):
    assert read_signs(sgnify_root / "signs.txt") == [("Blitz", True), ("Arzt", False), ("Ziel", False)]
    seg = read_segments(sgnify_root / "segment.json")
    assert seg == {"Blitz": (2, 5), "Arzt": (0, 2), "Ziel": (1, 3)}
    assert total_central_frames(seg) == 3 + 2 + 2
    bad = tmp_path / "signs_bad.txt"
    bad.write_text("Blitz 0\nArzt 1\n")
    with pytest.raises(SgnifyFormatError, match="signs_bad.txt, line 2"):
        read_signs(bad)
    bad_seg = tmp_path / "seg_bad.json"
    bad_seg.write_text(json.dumps({"Blitz": [5, 2]}))
    with pytest.raises(SgnifyFormatError, match="seg_bad.json: sign 'Blitz'"):
        read_segments(bad_seg)


def test_sgnify_eval_set(sgnify_root):
    ev = SgnifyEvalSet(sgnify_root)
    assert ev.central_frames("Blitz") == range(2, 5) and ev.total_frames() == 7
    assert ev.one_handed("Blitz") and not ev.one_handed("Arzt")
    v, f = ev.gt_mesh("Blitz", 3)
    assert v.shape == (3, 3) and f.shape == (1, 3) and v[0, 0] == 3.0
    v, _ = ev.gt_mesh("Arzt", 1)                           # from the gt/ fallback, file 1
    assert v[0, 0] == 11.0
    assert ev.gt_mesh("Blitz", 2, as_trimesh=True).vertices.shape == (3, 3)
    with pytest.raises(FileNotFoundError, match="'Blitz' frame 9"):
        ev.gt_mesh("Blitz", 9)
    rep = ev.validate()
    assert rep["no_folder"] == ["Ziel"] and rep["no_segment"] == [] and rep["no_sign"] == []
    assert rep["missing_meshes"] == {} and rep["missing_images"] == {}
    (sgnify_root / "Blitz" / "gt_meshes" / "000003.obj").unlink()
    rep = SgnifyEvalSet(sgnify_root).validate()
    assert rep["missing_meshes"] == {"Blitz": [3]}
    assert "missing_meshes: Blitz: 1 frames (3)" in SgnifyEvalSet.format_report(rep)
    assert not SgnifyEvalSet.is_complete(rep)


def test_sgnify_custom_layout(sgnify_root):
    import shutil

    shutil.move(sgnify_root / "Blitz" / "gt_meshes", sgnify_root / "Blitz" / "objs")
    lay = SgnifyLayout(mesh="{sign}/objs/{frame:06d}.obj", mesh_fallback_dirs=())
    ev = SgnifyEvalSet(sgnify_root, layout=lay)
    assert ev.gt_mesh("Blitz", 4)[0][0, 0] == 4.0
    assert ev.validate(check_images=False)["missing_meshes"] == {"Arzt": [0, 1]}


def test_image_size_argument_and_null_values(tmp_path):
    inst = _instance(np.random.default_rng(5), 0.5)
    inst["keypoint_scores"][0] = None
    inst["keypoints"][1] = [None, None]
    p = tmp_path / "p.json"
    p.write_text(json.dumps([{"frame_id": 0, "instances": [inst]}]))
    kp = load_mmpose_wholebody(p, image_size=(320, 240))
    assert kp.image_size == (320, 240)
    assert kp.conf[0, 0] == 0 and kp.conf[0, 1] == 0 and (kp.xy[0, 1] == 0).all() and kp.conf[0, 2] == 0.5
    p.write_text(json.dumps([{"frame_id": 0, "instances": [{"keypoints": "abc", "keypoint_scores": []}]}]))
    with pytest.raises(DetectionFormatError, match="p.json: frame_id 0, instance 0 keypoints is not numeric"):
        load_mmpose_wholebody(p)
