"""Motion loaders and writers (dexavatar.io.motion). Every fixture is built in tmp_path."""
from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from dexavatar.io import (
    AMASS_SMPLH_COLUMNS,
    AMASS_SMPLX_COLUMNS,
    SIGNAVATARS_COLUMNS,
    MotionSequence,
    load_amass_npz,
    load_motion,
    load_signavatars_pkl,
    load_smplx_params_npz,
    save_amass_npz,
    save_signavatars_pkl,
    save_smplx_params_npz,
)

T = 7


def rng(seed=0):
    return np.random.default_rng(seed)


def random_seq(T=T, seed=0, expression=True, eyes=True, per_frame_betas=False, fps=30.0) -> MotionSequence:
    r = rng(seed)

    def a(*shape, s=0.3):
        return (r.standard_normal(shape) * s).astype(np.float32)

    return MotionSequence(
        global_orient=a(T, 3), body_pose=a(T, 21, 3), left_hand_pose=a(T, 15, 3), right_hand_pose=a(T, 15, 3),
        jaw_pose=a(T, 3, s=0.1), transl=a(T, 3, s=1.0),
        betas=a(T, 10, s=1.0) if per_frame_betas else a(10, s=1.0), fps=fps,
        expression=a(T, 10, s=1.0) if expression else None, gender="neutral", layout="smplx",
        meta={"signer": "s01", "note": [1, 2]}, frame_data={"label": np.arange(T, dtype=np.int64)},
        leye_pose=a(T, 3, s=0.05) if eyes else None, reye_pose=a(T, 3, s=0.05) if eyes else None,
    )


def assert_seq_equal(a: MotionSequence, b: MotionSequence, fields=None, atol=0.0):
    names = fields or ("global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose",
                       "transl", "betas", "expression", "leye_pose", "reye_pose")
    for name in names:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, f"{name}: {x is None} vs {y is None}"
            continue
        assert x.shape == y.shape, f"{name}: {x.shape} vs {y.shape}"
        assert x.dtype == np.float32 and y.dtype == np.float32, name
        np.testing.assert_allclose(x, y, atol=atol, rtol=0, err_msg=name)
    assert a.fps == pytest.approx(b.fps)


def marked_columns(width, T=T):
    """(T, width) with value 1000*frame + column everywhere: every entry says where it came from."""
    return (np.arange(T)[:, None] * 1000 + np.arange(width)[None, :]).astype(np.float64)


def check_columns(arr, first_col, T=T):
    """``arr`` (T, ..., 3) flattened per frame must equal columns first_col.. of marked_columns."""
    flat = arr.reshape(T, -1)
    want = np.arange(T)[:, None] * 1000 + first_col + np.arange(flat.shape[1])[None, :]
    np.testing.assert_array_equal(flat, want.astype(np.float32))


# --- the dataclass -------------------------------------------------------------------------


def test_sequence_basics():
    s = random_seq()
    assert len(s) == T and s.num_frames == T and s.duration == pytest.approx(T / 30)
    assert s.validate() is s
    assert "T=7" in repr(s)
    flat = MotionSequence(global_orient=s.global_orient, body_pose=s.body_pose.reshape(T, 63),
                          left_hand_pose=s.left_hand_pose.reshape(T, 45), right_hand_pose=s.right_hand_pose.reshape(T, 45),
                          jaw_pose=s.jaw_pose, transl=s.transl, betas=s.betas.astype(np.float64), fps=30)
    assert flat.body_pose.shape == (T, 21, 3) and flat.left_hand_pose.shape == (T, 15, 3)
    assert flat.betas.dtype == np.float32


def test_slice():
    s = random_seq(T=10, per_frame_betas=True)
    sub = s.slice(2, 9, 3)
    assert len(sub) == 3 and sub.fps == pytest.approx(10.0)
    np.testing.assert_array_equal(sub.body_pose, s.body_pose[2:9:3])
    np.testing.assert_array_equal(sub.betas, s.betas[2:9:3])
    np.testing.assert_array_equal(sub.frame_data["label"], [2, 5, 8])
    assert sub.meta == s.meta and sub.meta is not s.meta
    assert len(s.slice(-3)) == 3
    with pytest.raises(ValueError, match="step"):
        s.slice(0, 5, 0)


def test_concat():
    a, b = random_seq(T=4, seed=1), random_seq(T=3, seed=2, expression=False, eyes=False)
    c = MotionSequence.concat([a, b])
    assert len(c) == 7
    np.testing.assert_array_equal(c.body_pose, np.concatenate([a.body_pose, b.body_pose]))
    assert c.betas.shape == (7, 10)  # different betas -> per frame
    np.testing.assert_array_equal(c.betas[:4], np.broadcast_to(a.betas, (4, 10)))
    np.testing.assert_array_equal(c.expression[4:], 0)  # zero-filled where b had none
    np.testing.assert_array_equal(c.leye_pose[:4], a.leye_pose)
    np.testing.assert_array_equal(c.frame_data["label"], [0, 1, 2, 3, 0, 1, 2])
    assert c.meta["sources"] == [a.source, b.source]
    c.validate()
    same = MotionSequence.concat([a, a.slice(0, 2)])
    assert same.betas.shape == (10,)
    with pytest.raises(ValueError, match="fps"):
        MotionSequence.concat([a, random_seq(fps=25)])
    with pytest.raises(ValueError, match="at least one"):
        MotionSequence.concat([])


@pytest.mark.parametrize("field,value,match", [
    ("body_pose", np.zeros((T, 20, 3)), r"'body_pose' has shape \(7, 20, 3\); expected \(T, 21, 3\)"),
    ("transl", np.zeros((T - 1, 3)), "'transl' has 6 frames"),
    ("jaw_pose", np.full((T, 3), np.nan), "'jaw_pose' has 21 NaN/inf"),
    ("betas", np.array([0.0, np.inf]), "'betas' has 1 NaN/inf"),
    ("fps", 0.0, "'fps' is 0.0"),
    ("layout", "smpl", "'layout' is 'smpl'"),
])
def test_validate_names_source_and_field(field, value, match):
    s = random_seq()
    s.source = "my/file.npz"
    setattr(s, field, value if not isinstance(value, np.ndarray) else value.astype(np.float32))
    with pytest.raises(ValueError, match=match) as err:
        s.validate()
    assert "my/file.npz" in str(err.value)


def test_to_params_feeds_body_model(body_model):
    s = random_seq(T=3, per_frame_betas=False)
    p = s.to_params()
    assert set(p) == {"global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "transl",
                      "betas", "expression", "leye_pose", "reye_pose"}
    assert p["betas"].shape == (3, 10) and p["body_pose"].shape == (3, 21, 3)
    assert all(v.dtype == torch.float32 for v in p.values())
    out = body_model(**p)
    assert out.vertices.shape == (3, body_model.num_vertices, 3)
    assert torch.isfinite(out.vertices).all()
    # 16 AMASS betas into a 10-beta model: truncate
    s16 = random_seq(T=2)
    s16.betas = np.zeros(16, np.float32)
    assert body_model(**s16.to_params(num_betas=10)).vertices.shape[0] == 2
    s64 = s.to_params(dtype=torch.float64)
    assert s64["transl"].dtype == torch.float64


def test_from_params_round_trip():
    s = random_seq(T=4)
    back = MotionSequence.from_params(s.to_params(), fps=s.fps)
    assert_seq_equal(s, MotionSequence.from_params(s.to_params(), fps=s.fps), fields=(
        "global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "transl",
        "expression", "leye_pose", "reye_pose"))
    assert back.betas.shape == (4, 10)
    only_body = MotionSequence.from_params({"body_pose": torch.zeros(5, 21, 3)}, fps=25)
    assert len(only_body.validate()) == 5 and only_body.betas.shape == (10,)
    with pytest.raises(ValueError, match="unknown parameter"):
        MotionSequence.from_params({"body_pose": np.zeros((2, 63)), "poses": np.zeros((2, 3))}, fps=30)


# --- AMASS ---------------------------------------------------------------------------------


def write_npz(path, **arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def test_amass_smplh_columns(tmp_path):
    poses = marked_columns(156)
    f = write_npz(tmp_path / "a_poses.npz", poses=poses, trans=marked_columns(3), betas=np.arange(16.0),
                  mocap_framerate=np.array(120.0), gender=np.array("female"), dmpls=np.zeros((T, 8)))
    s = load_amass_npz(f)
    assert s.layout == "smplh" and s.fps == 120.0 and s.gender == "female" and s.betas.shape == (16,)
    for name, (a, b) in AMASS_SMPLH_COLUMNS.items():
        check_columns(getattr(s, name), a)
        assert getattr(s, name).reshape(T, -1).shape[1] == b - a
    assert s.left_hand_pose.shape == (T, 15, 3) and s.right_hand_pose.shape == (T, 15, 3)
    np.testing.assert_array_equal(s.jaw_pose, 0)
    assert s.leye_pose is None and s.expression is None
    assert s.meta["dmpls"].shape == (T, 8) and s.meta["hand_pose_convention"] == "flat"
    assert load_motion(f).layout == "smplh"


def test_amass_smplx_columns_and_split_keys(tmp_path):
    poses = marked_columns(165)
    f = write_npz(tmp_path / "x_stageii.npz", poses=poses, trans=marked_columns(3), betas=np.arange(16.0),
                  mocap_frame_rate=np.array(60.0), gender=np.array(b"male"), surface_model_type=np.array("smplx"))
    s = load_amass_npz(f)
    assert s.layout == "smplx" and s.fps == 60.0 and s.gender == "male"
    for name, (a, _b) in AMASS_SMPLX_COLUMNS.items():
        check_columns(getattr(s, name), a)
    # the same data as split keys only (MoSh++'s turn_fullpose_into_parts slices)
    split = dict(root_orient=poses[:, 0:3], pose_body=poses[:, 3:66], pose_jaw=poses[:, 66:69],
                 pose_eye=poses[:, 69:75], pose_hand=poses[:, 75:165])
    g = write_npz(tmp_path / "split.npz", **split, trans=marked_columns(3), mocap_frame_rate=np.array(60.0))
    s2 = load_motion(g)
    assert s2.layout == "smplx" and s2.betas.shape == (16,)
    assert_seq_equal(s, s2, fields=("global_orient", "body_pose", "left_hand_pose", "right_hand_pose",
                                    "jaw_pose", "leye_pose", "reye_pose", "transl"))
    # both present and consistent: fine; inconsistent: error
    h = write_npz(tmp_path / "both.npz", poses=poses, **split, trans=marked_columns(3), mocap_frame_rate=np.array(60.0))
    assert load_amass_npz(h).layout == "smplx"
    bad = dict(split, pose_hand=split["pose_hand"] + 1)
    k = write_npz(tmp_path / "both_bad.npz", poses=poses, **bad, trans=marked_columns(3), mocap_frame_rate=np.array(60.0))
    with pytest.raises(ValueError, match=r"both_bad\.npz.*'left_hand_pose' disagrees"):
        load_amass_npz(k)


def test_amass_split_keys_are_the_poses_columns():
    """The split keys' reader gives, field for field, the columns of ``poses`` they were cut from."""
    from dexavatar.io.motion.amass import _poses_columns, _split_pose_keys

    poses = marked_columns(165)
    split = dict(root_orient=poses[:, 0:3], pose_body=poses[:, 3:66], pose_jaw=poses[:, 66:69],
                 pose_eye=poses[:, 69:75], pose_hand=poses[:, 75:165])
    layout, columns = _poses_columns({"poses": poses}, Path("x.npz"))
    parts = _split_pose_keys(split, set(split), Path("x.npz"))
    assert layout == "smplx" and set(parts) == set(columns) == set(AMASS_SMPLX_COLUMNS)
    for name in parts:
        assert np.array_equal(parts[name], columns[name]), name
    with pytest.raises(ValueError, match=r"x\.npz: 'poses' has shape \(4, 72\).*SMPL, which has no hands"):
        _poses_columns({"poses": np.zeros((4, 72), np.float32)}, Path("x.npz"))


@pytest.mark.parametrize("layout", ["smplx", "smplh"])
def test_amass_round_trip(tmp_path, layout):
    s = random_seq(expression=(layout == "smplx"), eyes=(layout == "smplx"))
    if layout == "smplh":
        s.jaw_pose[:] = 0
    f = save_amass_npz(s, tmp_path / f"rt_{layout}.npz", layout=layout)
    assert f.name == f"rt_{layout}.npz"
    back = load_motion(f)
    assert back.layout == layout and back.gender == "neutral"
    assert_seq_equal(s, back)
    np.testing.assert_array_equal(back.frame_data["label"], s.frame_data["label"])
    assert back.meta["signer"] == "s01" and back.meta["note"] == [1, 2]
    keys = set(np.load(f).files)
    if layout == "smplh":
        assert "mocap_framerate" in keys and np.load(f)["poses"].shape == (T, 156)
    else:
        assert {"mocap_frame_rate", "root_orient", "pose_body", "pose_hand", "pose_jaw", "pose_eye"} <= keys
        assert np.load(f)["poses"].shape == (T, 165)
    again = save_amass_npz(back, tmp_path / "again.npz", layout=layout)  # loaded -> saved -> loaded
    assert_seq_equal(s, load_amass_npz(again))


def test_amass_writer_refuses_lossy(tmp_path):
    s = random_seq()
    with pytest.raises(ValueError, match="SMPL-H has no jaw_pose"):
        save_amass_npz(s, tmp_path / "x.npz", layout="smplh")
    back = load_amass_npz(save_amass_npz(s, tmp_path / "x.npz", layout="smplh", lossy=True))
    np.testing.assert_array_equal(back.jaw_pose, 0)
    varying = random_seq(per_frame_betas=True)
    with pytest.raises(ValueError, match="per-frame betas"):
        save_amass_npz(varying, tmp_path / "y.npz")
    with pytest.raises(ValueError, match="layout"):
        save_amass_npz(s, tmp_path / "z.npz", layout="smpl")


def test_amass_fps(tmp_path):
    f = write_npz(tmp_path / "nofps.npz", poses=np.zeros((T, 156)), trans=np.zeros((T, 3)))
    with pytest.raises(ValueError, match=r"nofps\.npz: no frame rate.*pass fps="):
        load_amass_npz(f)
    s = load_amass_npz(f, fps=50)
    assert s.fps == 50 and "file_fps" not in s.meta
    g = write_npz(tmp_path / "fps.npz", poses=np.zeros((T, 156)), trans=np.zeros((T, 3)), mocap_framerate=np.array(120.0))
    s2 = load_motion(g, fps=30)
    assert s2.fps == 30 and s2.meta["file_fps"] == 120
    h = write_npz(tmp_path / "badfps.npz", poses=np.zeros((T, 156)), trans=np.zeros((T, 3)), mocap_framerate=np.array(-1.0))
    with pytest.raises(ValueError, match="'mocap_framerate' is"):
        load_amass_npz(h)


@pytest.mark.parametrize("arrays,match", [
    (dict(betas=np.zeros(16), gender=np.array("male")), r"not an AMASS motion file; found keys \['betas', 'gender'\].*shape\.npz"),
    (dict(mean=np.zeros(63), std=np.ones(63)), r"found keys \['mean', 'std'\], expected 'poses'"),
    (dict(poses=np.zeros((T, 100)), trans=np.zeros((T, 3)), mocap_framerate=np.array(30.0)),
     r"'poses' has shape \(7, 100\); expected \(T, 156\).*\(T, 165\)"),
    (dict(poses=np.zeros((T, 72)), trans=np.zeros((T, 3)), mocap_framerate=np.array(30.0)), "SMPL, which has no hands"),
    (dict(poses=np.zeros(156), trans=np.zeros((T, 3)), mocap_framerate=np.array(30.0)), r"'poses' has shape \(156,\)"),
    (dict(poses=np.zeros((T, 156)), mocap_framerate=np.array(30.0)), "missing key 'trans'"),
    (dict(poses=np.zeros((T, 156)), trans=np.zeros((T - 2, 3)), mocap_framerate=np.array(30.0)),
     r"inconsistent frame counts.*'trans': 5"),
    (dict(poses=np.zeros((T, 156)), trans=np.zeros((T, 2)), mocap_framerate=np.array(30.0)), r"'trans' has shape \(7, 2\)"),
    (dict(poses=np.zeros((0, 156)), trans=np.zeros((0, 3)), mocap_framerate=np.array(30.0)), "no frames"),
    (dict(poses=np.zeros((T, 156)), trans=np.zeros((T, 3)), betas=np.zeros((3, 16)), mocap_framerate=np.array(30.0)),
     r"'betas' has shape \(3, 16\)"),
    (dict(poses=np.zeros((T, 165)), trans=np.zeros((T, 3)), mocap_frame_rate=np.array(30.0),
          surface_model_type=np.array("smplh")), "'surface_model_type' says 'smplh'"),
])
def test_amass_bad_files(tmp_path, arrays, match):
    f = write_npz(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match=match) as err:
        load_amass_npz(f)
    assert str(f) in str(err.value)


def test_amass_nan_reports_frame_and_column(tmp_path):
    poses = np.zeros((T, 156))
    poses[4, 70] = np.nan
    f = write_npz(tmp_path / "nan.npz", poses=poses, trans=np.zeros((T, 3)), mocap_framerate=np.array(30.0))
    with pytest.raises(ValueError, match=r"nan\.npz: 'poses' has 1 NaN/inf value\(s\) \(first at frame 4, column 70\)"):
        load_amass_npz(f)


# --- plain SMPL-X parameters --------------------------------------------------------------


def test_params_round_trip(tmp_path):
    s = random_seq(per_frame_betas=True)
    s.layout = "smplh"
    f = save_smplx_params_npz(s, tmp_path / "fit.npz")
    back = load_motion(f)
    assert_seq_equal(s, back)
    assert back.layout == "smplh" and back.gender == "neutral" and back.meta["signer"] == "s01"
    np.testing.assert_array_equal(back.frame_data["label"], s.frame_data["label"])


def test_params_optional_keys_and_flat_shapes(tmp_path):
    body = rng(3).standard_normal((T, 63))
    f = write_npz(tmp_path / "p.npz", body_pose=body, betas=np.ones((1, 10)), left_hand_pose=np.ones((T, 45)))
    with pytest.raises(ValueError, match=r"p\.npz: no frame rate.*pass fps="):
        load_smplx_params_npz(f)
    s = load_motion(f, fps=25)
    assert s.body_pose.shape == (T, 21, 3)
    np.testing.assert_allclose(s.body_pose.reshape(T, 63), body.astype(np.float32))
    assert s.betas.shape == (10,) and s.left_hand_pose.shape == (T, 15, 3)
    for name in ("global_orient", "right_hand_pose", "jaw_pose", "transl"):
        np.testing.assert_array_equal(getattr(s, name), 0)
    assert s.expression is None and s.leye_pose is None and s.layout == "smplx"


@pytest.mark.parametrize("arrays,match", [
    (dict(body_pose=np.zeros((T, 60)), fps=np.array(30.0)), r"'body_pose' has shape \(7, 60\); expected \(T, 63\) or \(T, 21, 3\)"),
    (dict(body_pose=np.zeros((T, 63)), transl=np.zeros((T + 1, 3)), fps=np.array(30.0)), "inconsistent frame counts"),
    (dict(body_pose=np.zeros((T, 63)), betas=np.zeros((2, 10)), fps=np.array(30.0)), r"'betas' has shape \(2, 10\)"),
    (dict(body_pose=np.zeros((T, 63)), fps=np.array(30.0), layout=np.array("smpl")), "'layout' is 'smpl'"),
    (dict(body_pose=np.zeros((T, 63)), global_orient=np.full((T, 3), np.inf), fps=np.array(30.0)),
     r"'global_orient' has 21 NaN/inf"),
])
def test_params_bad_files(tmp_path, arrays, match):
    f = write_npz(tmp_path / "badp.npz", **arrays)
    with pytest.raises(ValueError, match=match) as err:
        load_smplx_params_npz(f)
    assert str(f) in str(err.value)


# --- SignAvatars ---------------------------------------------------------------------------


def write_pkl(path, obj):
    with open(path, "wb") as fh:
        pickle.dump(obj, fh)
    return path


def test_signavatars_columns(tmp_path):
    f = write_pkl(tmp_path / "clip.pkl", {"smplx": marked_columns(182), "total_valid_index": np.arange(T), "width": 1280})
    s = load_signavatars_pkl(f)
    assert s.layout == "smplx" and s.gender == "neutral" and s.fps == 30.0 and s.meta["fps_assumed"] is True
    for name, (a, _b) in SIGNAVATARS_COLUMNS.items():
        check_columns(getattr(s, name), a)
    assert s.betas.shape == (T, 10) and s.expression.shape == (T, 10)
    assert s.meta["width"] == 1280 and s.meta["total_valid_index"].shape == (T,)
    assert s.meta["transl_frame"] == "camera" and s.meta["hand_pose_convention"] == "smplx_hands_mean_relative"
    assert load_motion(f, fps=25).fps == 25


def test_signavatars_torch_tensors_and_hands_mean(tmp_path):
    cols = rng(5).standard_normal((T, 182)).astype(np.float32)
    f = write_pkl(tmp_path / "t.pkl", {"smplx": torch.from_numpy(cols), "fps": 24})
    lm, rm = np.full(45, 0.5, np.float32), np.full(45, -0.25, np.float32)
    s = load_signavatars_pkl(f, hands_mean=(lm, rm))
    assert s.fps == 24 and "fps_assumed" not in s.meta and s.meta["hand_pose_convention"] == "flat"
    np.testing.assert_allclose(s.left_hand_pose.reshape(T, 45), cols[:, 66:111] + 0.5, atol=1e-6)
    np.testing.assert_allclose(s.right_hand_pose.reshape(T, 45), cols[:, 111:156] - 0.25, atol=1e-6)
    # writer subtracts the mean again: the file's columns come back
    g = save_signavatars_pkl(s, tmp_path / "w.pkl", hands_mean=(lm, rm))
    with open(g, "rb") as fh:
        raw = pickle.load(fh)
    np.testing.assert_allclose(raw["smplx"], cols, atol=1e-6)
    # a model file as the mean source
    model = write_npz(tmp_path / "SMPLX_NEUTRAL.npz", hands_meanl=lm, hands_meanr=rm)
    s2 = load_signavatars_pkl(f, hands_mean=model)
    np.testing.assert_allclose(s2.left_hand_pose, s.left_hand_pose)


def test_signavatars_round_trip(tmp_path):
    s = random_seq(eyes=False, per_frame_betas=True)
    back = load_motion(save_signavatars_pkl(s, tmp_path / "rt.pkl"))
    assert_seq_equal(s, back)
    assert back.meta["signer"] == "s01"


@pytest.mark.parametrize("obj,match", [
    ([1, 2, 3], "holds a list; expected a dict with key 'smplx'"),
    ({"pose": np.zeros((T, 182))}, r"no 'smplx' entry; found keys \['pose'\].*global_orient 0:3"),
    ({"smplx": np.zeros((T, 179))}, r"'smplx' has shape \(7, 179\); expected \(N, 182\)"),
    ({"smplx": np.zeros((0, 182))}, "no frames"),
    ({"smplx": np.full((T, 182), np.nan)}, r"'smplx' has 1274 NaN/inf value\(s\) \(first at frame 0, column 0\)"),
    ({"smplx": "abc"}, "'smplx' is not a numeric array"),
])
def test_signavatars_bad_files(tmp_path, obj, match):
    f = write_pkl(tmp_path / "bad.pkl", obj)
    with pytest.raises(ValueError, match=match) as err:
        load_signavatars_pkl(f)
    assert str(f) in str(err.value)


# --- dispatch and unreadable files ---------------------------------------------------------


def test_missing_file(tmp_path):
    for loader in (load_motion, load_amass_npz, load_smplx_params_npz, load_signavatars_pkl):
        with pytest.raises(FileNotFoundError, match=r"nothere\.npz: no such motion file"):
            loader(tmp_path / "nothere.npz")


def test_unreadable_files(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip archive")
    for loader in (load_motion, load_amass_npz):
        with pytest.raises(ValueError, match=r"junk\.npz: cannot read as \.npz \(not a zip archive") as err:
            loader(junk)
        assert "unsafely" not in str(err.value)  # numpy's advice for a file it takes for a pickle
    npy = tmp_path / "single.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ValueError, match="single .npy array"):
        load_motion(npy)
    with pytest.raises(ValueError, match="single .npy array"):
        load_amass_npz(npy)
    bad_pkl = tmp_path / "junk.pkl"
    bad_pkl.write_bytes(b"\x00\x01garbage")
    with pytest.raises(ValueError, match=r"junk\.pkl: cannot read as a pickle"):
        load_motion(bad_pkl)
    with pytest.raises(ValueError, match="is not a file"):
        load_motion(tmp_path)


def test_dispatch_errors(tmp_path):
    other = write_npz(tmp_path / "stats.npz", mean=np.zeros(3))
    with pytest.raises(ValueError, match=r"stats\.npz: an \.npz with keys \['mean'\] is none of the supported.*SignAvatars"):
        load_motion(other)
    txt = tmp_path / "motion.bvh"
    txt.write_text("HIERARCHY")
    with pytest.raises(ValueError, match=r"unsupported extension '\.bvh'; supported formats: AMASS"):
        load_motion(txt)


def test_object_arrays_need_allow_pickle(tmp_path):
    f = write_npz(tmp_path / "obj.npz", poses=np.zeros((T, 156)), trans=np.zeros((T, 3)),
                  mocap_framerate=np.array(30.0), gender=np.array({"a": 1}, dtype=object))
    with pytest.raises(ValueError, match="'gender' holds Python objects.*allow_pickle=True"):
        load_amass_npz(f)
    with pytest.raises(ValueError, match="'gender' is"):  # with pickles allowed, still not a string
        load_amass_npz(f, allow_pickle=True)


def test_loaded_sequence_runs_through_model(tmp_path, body_model):
    s = random_seq(T=4)
    f = save_amass_npz(s, tmp_path / "m.npz")
    back = load_motion(f)
    out = body_model(**back.to_params())
    ref = body_model(**s.to_params())
    assert out.vertices.shape == (4, body_model.num_vertices, 3)
    torch.testing.assert_close(out.vertices, ref.vertices)


def test_rotate_world_rotates_every_vertex(body_model):
    from dexavatar.io import Z_UP_TO_Y_UP

    s = random_seq(T=3, per_frame_betas=True)
    s.meta["up_axis"] = "z"
    p = s.to_params()
    rest = body_model(betas=p["betas"], expression=p["expression"])  # zero pose, zero transl
    j0 = rest.joints[:, 0].numpy()
    r = s.rotate_world(Z_UP_TO_Y_UP, j0)
    assert r.meta["up_axis"] == "y" and s.meta["up_axis"] == "z"
    want = body_model(**p).vertices @ torch.as_tensor(Z_UP_TO_Y_UP, dtype=torch.float32).T
    torch.testing.assert_close(body_model(**r.to_params()).vertices, want, atol=2e-5, rtol=0)
    np.testing.assert_array_equal(r.body_pose, s.body_pose)
    with pytest.raises(ValueError, match=r"\(3, 3\) rotation"):
        s.rotate_world(np.eye(4), j0)


def test_up_axis_recorded(tmp_path):
    f = write_npz(tmp_path / "amass.npz", poses=np.zeros((T, 156)), trans=np.zeros((T, 3)), mocap_framerate=np.array(30.0))
    assert load_amass_npz(f).meta["up_axis"] == "z"  # external AMASS file
    g = save_amass_npz(random_seq(), tmp_path / "kit.npz")
    assert load_amass_npz(g).meta["up_axis"] == "y"  # written by the kit (y-up) and read back
