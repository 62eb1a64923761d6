"""The SMPL-X layer, the open model and model-file validation."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from conftest import assert_close
from dexavatar.body_model import PARENTS, joint_index, load_body_model
from dexavatar.body_model.model_file import read_model_file


def random_params(batch, seed, scale=0.4, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)

    def r(*shape, s=scale):
        return (torch.randn(*shape, generator=g) * s).to(dtype)

    return dict(
        global_orient=r(batch, 3), body_pose=r(batch, 21, 3), jaw_pose=r(batch, 3, s=0.1),
        left_hand_pose=r(batch, 15, 3), right_hand_pose=r(batch, 15, 3),
        betas=r(batch, 10, s=1.0), expression=r(batch, 10, s=1.0), transl=r(batch, 3, s=1.0),
    )


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_layer_matches_smplx_package(open_model_path, dtype):
    smplx = pytest.importorskip("smplx")
    model = load_body_model(open_model_path, dtype=dtype)
    ref = smplx.SMPLX(str(open_model_path), use_pca=False, flat_hand_mean=True, num_betas=10,
                      num_expression_coeffs=10, dtype=dtype)
    for seed in range(3):
        p = random_params(5, seed, dtype=dtype)
        ours = model(**p)
        theirs = ref(**{k: v.reshape(5, -1) for k, v in p.items()},
                     leye_pose=torch.zeros(5, 3, dtype=dtype), reye_pose=torch.zeros(5, 3, dtype=dtype))
        assert_close(ours.vertices, theirs.vertices, atol=1e-5, what="vertices")
        assert_close(ours.joints, theirs.joints[:, :55], atol=1e-5, what="joints")


def test_batch_dims_and_flat_inputs(body_model):
    p = random_params(6, 1)
    out = body_model(**p)
    nested = body_model(**{k: v.reshape(2, 3, *v.shape[1:]) for k, v in p.items()})
    flat = body_model(**{k: v.reshape(6, -1) for k, v in p.items()})
    assert nested.vertices.shape == (2, 3, body_model.num_vertices, 3)
    assert_close(nested.vertices.reshape(6, -1, 3), out.vertices, atol=1e-6)
    assert_close(flat.vertices, out.vertices, atol=1e-6)
    assert body_model().vertices.shape == (1, body_model.num_vertices, 3)
    with pytest.raises(ValueError, match="body_pose"):
        body_model(body_pose=torch.zeros(2, 20, 3))
    with pytest.raises(ValueError, match="betas"):
        body_model(betas=torch.zeros(1, 11))


def test_gradients_flow(body_model):
    pose = torch.zeros(2, 21, 3, requires_grad=True)
    betas = torch.zeros(2, 10, requires_grad=True)
    body_model(body_pose=pose, betas=betas).vertices.square().sum().backward()
    assert pose.grad.abs().sum() > 0 and betas.grad.abs().sum() > 0


def test_kinematic_tree_is_smplx(body_model):
    assert body_model.parents.tolist() == PARENTS
    smplx = pytest.importorskip("smplx")
    ref = smplx.SMPLX(str(body_model.path), use_pca=False)
    assert ref.parents.tolist() == PARENTS


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_level_wise_chain_is_smplx_bit_for_bit(dtype):
    """The layer composes the kinematic chain one tree level at a time; smplx does it joint by
    joint. Same products, so the same bits; the gradients agree to rounding (a parent's gradient
    sums its children's contributions in another order)."""
    import roma
    from smplx.lbs import batch_rigid_transform

    from dexavatar.body_model.layer import kinematic_levels, rigid_transforms

    g = torch.Generator().manual_seed(3)
    rot = roma.rotvec_to_rotmat(0.5 * torch.randn(6, 55, 3, generator=g, dtype=dtype)).requires_grad_()
    joints = torch.randn(6, 55, 3, generator=g, dtype=dtype)
    tree = kinematic_levels(torch.as_tensor(PARENTS))
    assert len(tree.levels) == 11 and sorted(torch.cat(tree.levels).tolist()) == list(range(55))
    ours = rigid_transforms(rot, joints, tree)
    theirs = batch_rigid_transform(rot, joints, torch.as_tensor(PARENTS), dtype=dtype)
    assert torch.equal(ours[0], theirs[0]) and torch.equal(ours[1], theirs[1])
    g1, = torch.autograd.grad(ours[1].square().sum(), rot)
    g2, = torch.autograd.grad(theirs[1].square().sum(), rot)
    scale = float(g2.abs().max())  # rounding relative to the largest gradient (sums cancel)
    assert_close(g1, g2, atol=(1e-6 if dtype == torch.float32 else 1e-13) * scale, what="gradient")
    with pytest.raises(ValueError, match="parent before its child"):
        kinematic_levels(torch.as_tensor([-1, 2, 0]))


def test_t_pose_geometry(body_model64):
    out = body_model64()
    J = out.joints[0].numpy()
    kp = out.keypoints[0].numpy()
    for side, sign in (("left", 1.0), ("right", -1.0)):
        sh, el, wr = (J[joint_index(f"{side}_{n}")] for n in ("shoulder", "elbow", "wrist"))
        for a, b in ((sh, el), (el, wr)):
            d = (b - a) / np.linalg.norm(b - a)
            assert d[0] * sign > np.cos(np.radians(2)), f"{side} arm segment not along {sign:+}x: {d}"
        # fingers point along the arm; thumb forward
        hand = 25 if side == "left" else 40
        tips = kp[66:71] if side == "left" else kp[71:76]
        assert np.all((tips[1:, 0] - wr[0]) * sign > 0.12), "fingertips must lie beyond the wrist along the arm"
        thumb_tip = tips[0]
        assert thumb_tip[2] - wr[2] > 0.03, f"{side} thumb must point forward (+z)"
        # straight, flat fingers: the four fingers' joints lie in a horizontal plane
        finger_joints = J[hand:hand + 12]
        assert np.ptp(finger_joints[:, 1]) < 0.02, "finger joints should be flat (palm plane horizontal)"
    # the body faces +z: the nose is in front of the head joint; left is +x
    assert kp[55, 2] > J[joint_index("head"), 2] + 0.05
    assert J[joint_index("left_hip"), 0] > 0 > J[joint_index("right_hip"), 0]
    assert J[joint_index("head"), 1] > J[joint_index("neck"), 1] > J[joint_index("pelvis"), 1]


def test_palms_face_down(body_model64):
    """Finger bones sit nearer the back of the hand than the palm (the pads are palmar), so in
    the T-pose the skin below the proximal phalanges (-y) is thicker than above (+y)."""
    W = body_model64.lbs_weights.numpy()
    v = body_model64().vertices[0].numpy()
    J = body_model64().joints[0].numpy()
    for side in ("left", "right"):
        for finger in ("index", "middle", "ring"):
            j1, j2 = joint_index(f"{side}_{finger}1"), joint_index(f"{side}_{finger}2")
            seg = v[W.argmax(1) == j1]
            bone_y = 0.5 * (J[j1, 1] + J[j2, 1])
            palmar, dorsal = bone_y - seg[:, 1].min(), seg[:, 1].max() - bone_y
            assert palmar > dorsal, f"{side} {finger}: palm side should face -y ({palmar:.4f} vs {dorsal:.4f})"


def test_right_elbow_flexion_brings_forearm_forward(body_model64):
    pose = torch.zeros(1, 21, 3, dtype=torch.float64)
    pose[0, joint_index("right_elbow") - 1] = torch.tensor([0.0, np.pi / 2, 0.0])
    rest, flexed = body_model64().joints[0], body_model64(body_pose=pose).joints[0]
    wrist = joint_index("right_wrist")
    forearm = torch.linalg.norm(rest[wrist] - rest[joint_index("right_elbow")])
    assert flexed[wrist, 2] - rest[wrist, 2] > 0.9 * forearm  # moved forward by ~ the forearm
    assert abs(flexed[wrist, 1] - rest[wrist, 1]) < 0.02


def test_shape_directions_change_stature_and_girth_smoothly(body_model64):
    betas = torch.zeros(9, 10, dtype=torch.float64)
    betas[:, 0] = torch.linspace(-2, 2, 9)
    v = body_model64(betas=betas).vertices.numpy()
    stature = v[:, :, 1].max(1) - v[:, :, 1].min(1)
    assert np.all(np.diff(stature) > 0) or np.all(np.diff(stature) < 0), "stature must be monotone in beta_0"
    assert abs(stature[-1] - stature[0]) > 0.08
    # smooth: neighbouring vertices move together (edges stretch by bounded factors)
    faces = body_model64.faces_np
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    rest = np.linalg.norm(np.diff(body_model64().vertices[0].numpy()[edges], axis=1)[:, 0], axis=-1)
    ok = rest > 1e-4
    for k in range(10):
        for s in (-2.0, 2.0):
            b = torch.zeros(1, 10, dtype=torch.float64)
            b[0, k] = s
            vk = body_model64(betas=b).vertices[0].numpy()
            ratio = np.linalg.norm(np.diff(vk[edges], axis=1)[:, 0], axis=-1)[ok] / rest[ok]
            assert 0.4 < ratio.min() and ratio.max() < 2.5, f"beta {k}={s}: edge stretch {ratio.min():.2f}-{ratio.max():.2f}"
    # some direction changes girth more than stature (waist width at the navel height)
    J0 = body_model64().joints[0].numpy()
    waist_y = J0[joint_index("spine1"), 1]
    found = False
    for k in range(1, 10):
        b = torch.zeros(2, 10, dtype=torch.float64)
        b[:, k] = torch.tensor([-2.0, 2.0])
        vk = body_model64(betas=b).vertices.numpy()
        band = [x[np.abs(x[:, 1] - waist_y) < 0.02] for x in vk]
        girth = [np.ptp(x[np.abs(x[:, 0]) < 0.25, 2]) for x in band]  # front-back depth
        height = [np.ptp(x[:, 1]) for x in vk]
        if abs(girth[1] - girth[0]) > 0.01 and abs(girth[1] - girth[0]) > abs(height[1] - height[0]):
            found = True
    assert found, "no shape direction changes the waist girth more than the stature"


def test_open_model_metadata(body_model):
    meta = body_model.metadata
    assert meta["recipe_version"] >= 1 and meta["anny_version"]
    assert set(body_model.landmarks) >= {"nose", "leye", "reye", "lear", "rear", "lthumb", "rpinky"}
    assert meta["n_betas"] >= 10
    worst = max(v for v in meta["joint_regressor_rms_mm"].values() if v is not None)
    assert worst < 15.0, f"joint regressor follows shape poorly ({worst} mm)"


@pytest.mark.slow
def test_open_model_shape_basis_on_its_own():
    """The shape PCA step: directions scaled by their standard deviation, each one's largest
    entry positive, the same basis for samples given in another order or with flipped deviations."""
    from dexavatar.body_model.open_model import N_BETAS, _shape_basis

    rng = np.random.default_rng(1)
    posed = rng.normal(size=(40, 30, 3)) * np.linspace(2.0, 0.1, 30)[None, :, None]
    mean, dirs, std, explained = _shape_basis(posed)
    assert np.allclose(mean, posed.mean(0)) and dirs.shape == (30, 3, N_BETAS) and 0 < explained <= 1
    flat = dirs.transpose(2, 0, 1).reshape(N_BETAS, -1)
    assert np.allclose(np.linalg.norm(flat, axis=1), std) and (np.diff(std) <= 1e-12).all()
    assert all(row[np.argmax(np.abs(row))] > 0 for row in flat)
    mirrored = 2 * posed.mean(0) - posed[::-1]  # deviations flipped, samples reversed
    _, dirs2, std2, _ = _shape_basis(mirrored)
    assert np.allclose(dirs2, dirs) and np.allclose(std2, std)


def test_open_model_build_is_deterministic(open_model_path, tmp_path):
    """A fresh build gives the cached model's bytes, whatever BLAS thread count the caller runs
    (the build fixes its own: a build on another split differs at 1e-11)."""
    from threadpoolctl import threadpool_limits

    from dexavatar.body_model.open_model import build_open_model

    with threadpool_limits(limits=1, user_api="blas"):
        again = build_open_model(force=True, out_dir=tmp_path, progress=False)
    a, b = np.load(open_model_path), np.load(again)
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        assert np.array_equal(a[k], b[k]), f"{k} differs between builds"
    assert json.loads(again.with_suffix(".json").read_text())["landmarks"] == \
        json.loads(open_model_path.with_suffix(".json").read_text())["landmarks"]


# ----------------------------------------------------------------------------------------
# model files: errors name the file and the problem
# ----------------------------------------------------------------------------------------
def _smplx_like(path, n_vertices=10475, **changes):
    """A synthetic file in the official layout (random geometry, SMPL-X sizes)."""
    rng = np.random.default_rng(0)
    W = np.zeros((n_vertices, 55))
    W[np.arange(n_vertices), rng.integers(0, 55, n_vertices)] = 1.0
    arrays = dict(
        v_template=rng.normal(size=(n_vertices, 3)) * 0.3,
        f=rng.integers(0, n_vertices, size=(200, 3)).astype(np.uint32),
        shapedirs=rng.normal(size=(n_vertices, 3, 400)) * 1e-3,
        posedirs=rng.normal(size=(n_vertices, 3, 486)) * 1e-4,
        J_regressor=np.full((55, n_vertices), 1.0 / n_vertices),
        kintree_table=np.stack([np.array([2**32 - 1] + PARENTS[1:], dtype=np.uint32), np.arange(55, dtype=np.uint32)]),
        weights=W,
    )
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)
    return path


def test_reads_official_layout(tmp_path):
    path = _smplx_like(tmp_path / "SMPLX_NEUTRAL.npz")
    arrays = read_model_file(path)
    assert arrays.kind == "smplx" and arrays.shapedirs.shape[-1] == 300 and arrays.exprdirs.shape[-1] == 100
    assert arrays.landmarks["nose"] == 9120 and arrays.landmarks["lthumb"] == 5361  # the open model's landmark vertices
    model = load_body_model(tmp_path)  # a folder holding SMPLX_NEUTRAL.npz works too
    assert model(betas=torch.zeros(1, 10)).vertices.shape == (1, 10475, 3)


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(J_regressor=None), r"keys \['J_regressor'\] are missing"),
        (dict(weights=np.ones((10475, 54))), "weights has shape"),
        (dict(v_template=np.full((10475, 3), np.nan)), "NaN"),
    ],
)
def test_malformed_files_say_what_is_wrong(tmp_path, changes, message):
    path = _smplx_like(tmp_path / "bad.npz", **changes)
    with pytest.raises(ValueError, match=message) as err:
        read_model_file(path)
    assert str(path) in str(err.value)


def test_missing_and_wrong_format_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="smpl-x.is.tue.mpg.de") as err:
        read_model_file(tmp_path / "nowhere.npz")
    assert "nowhere.npz" in str(err.value)
    pkl = tmp_path / "SMPLX_NEUTRAL.pkl"
    pkl.write_bytes(b"junk")
    with pytest.raises(ValueError, match=".npz release"):
        read_model_file(pkl)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=r"not a readable .npz file \(not a zip archive of arrays\)") as err:
        read_model_file(garbage)
    assert "unsafely" not in str(err.value) and "allow_pickle" not in str(err.value)  # numpy's advice for pickles
    with pytest.raises(FileNotFoundError, match="no SMPLX_NEUTRAL.npz"):
        read_model_file(tmp_path)


def test_environment_variable_selects_the_model(tmp_path, monkeypatch):
    path = _smplx_like(tmp_path / "SMPLX_NEUTRAL.npz")
    monkeypatch.setenv("DEXAVATAR_SMPLX_MODEL", str(path))
    assert load_body_model().kind == "smplx"


def test_keypoints_only_forward_matches_the_full_one(body_model, tmp_path):
    p = random_params(4, 7)
    full = body_model(**p)
    light = body_model(**p, vertices=False)
    assert light.vertices is None
    ids = torch.tensor([0, 5, 100, body_model.num_vertices - 1])
    some = body_model(**p, vertices=ids)
    assert_close(some.vertices, full.vertices[:, ids], atol=2e-5, what="vertex subset")
    assert_close(some.keypoints, full.keypoints, atol=2e-5, what="keypoints with a vertex subset")
    assert_close(light.joints, full.joints, atol=2e-5, what="joints")
    assert_close(light.keypoints, full.keypoints, atol=2e-5, what="keypoints")
    # with pose correctives too (a synthetic official-layout file has random posedirs)
    model = load_body_model(_smplx_like(tmp_path / "SMPLX_NEUTRAL.npz"))
    q = random_params(2, 8)
    assert_close(model(**q, vertices=False).keypoints, model(**q).keypoints, atol=1e-4, what="keypoints with posedirs")


def test_vertex_subset_rows_are_reused_but_never_stale(open_model_path):
    """The layer keeps the gathered rows of the last vertex subset: the same subset gives the
    same numbers as a full forward, another subset its own, and a buffer changed in place (or a
    dtype change) is seen."""
    model = load_body_model(open_model_path)
    p = random_params(3, 11)
    full = model(**p).vertices
    a, b = torch.arange(0, 400, 3), torch.arange(1000, 1300)
    first = model(**p, vertices=a).vertices
    assert_close(first, full[:, a], atol=1e-6, what="subset vs full")
    for ids in (a, b, a.clone()):  # cached, another subset, the first again (gathered anew)
        out = model(**p, vertices=ids).vertices
        assert torch.equal(out, first) if ids is not b else out.shape == (3, len(b), 3)
    with torch.no_grad():
        model.v_template[a[:5]] += 0.01  # in place: the cached rows must not be used
    moved = model(**p).vertices  # a full forward gathers nothing
    assert not torch.equal(moved[:, a], full[:, a])
    assert_close(model(**p, vertices=a).vertices, moved[:, a], atol=1e-6, what="after the in-place change")
    m64 = model.double()
    assert m64(**{k: v.double() for k, v in p.items()}, vertices=b).vertices.dtype == torch.float64


def test_rotation_matrices_in_place_of_axis_angle(body_model):
    """``rotmats`` gives the layer the poses' matrices: the same mesh as their axis-angle
    (to float rounding), any subset of parts, gradients through the matrices; a bad name or
    shape is refused by name."""
    import roma

    g = torch.Generator().manual_seed(3)
    p = {"global_orient": 0.3 * torch.randn(2, 3, generator=g), "body_pose": 0.4 * torch.randn(2, 21, 3, generator=g),
         "left_hand_pose": 0.3 * torch.randn(2, 15, 3, generator=g), "right_hand_pose": 0.3 * torch.randn(2, 15, 3, generator=g),
         "transl": torch.randn(2, 3, generator=g)}
    ref = body_model(**p)
    for keys in (["body_pose"], ["left_hand_pose", "right_hand_pose"], ["body_pose", "left_hand_pose", "right_hand_pose"]):
        R = {k: roma.rotvec_to_rotmat(p[k]) for k in keys}
        out = body_model(**{k: x for k, x in p.items() if k not in keys}, rotmats=R)
        assert (out.vertices - ref.vertices).abs().max() < 1e-5
        assert (out.keypoints - ref.keypoints).abs().max() < 1e-5
    R = roma.rotvec_to_rotmat(p["body_pose"]).requires_grad_(True)
    body_model(global_orient=p["global_orient"], rotmats={"body_pose": R}, vertices=False).keypoints.sum().backward()
    assert torch.isfinite(R.grad).all() and R.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="unknown pose parameters"):
        body_model(global_orient=p["global_orient"], rotmats={"bodypose": R.detach()})
    with pytest.raises(ValueError, match="rotmats\\['body_pose'\\]"):
        body_model(global_orient=p["global_orient"], rotmats={"body_pose": R.detach()[:, :20]})
