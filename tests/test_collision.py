"""L_pen on the CPU (dexavatar.fitting.collision): detection with python-fcl, torch penalty."""
from __future__ import annotations

import numpy as np
import pytest
import torch

fcl = pytest.importorskip("fcl")
trimesh = pytest.importorskip("trimesh")

from dexavatar.anatomy.poses import demo_pose  # noqa: E402
from dexavatar.fitting import PenetrationTerm, face_parts, find_collisions, penetration_loss  # noqa: E402


def two_spheres(offset: float):
    """Two unit icospheres, the second shifted by ``offset`` along x: vertices, faces, labels."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    v0 = np.asarray(s.vertices)
    f0 = np.asarray(s.faces, dtype=np.int64)
    v = np.concatenate([v0, v0 + [offset, 0.0, 0.0]])
    f = np.concatenate([f0, f0 + len(v0)])
    lab = np.repeat([0, 1], len(f0))
    return v, f, lab, len(v0)


def two_boxes(offset: float):
    b = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    b = b.subdivide().subdivide()
    v0, f0 = np.asarray(b.vertices), np.asarray(b.faces, dtype=np.int64)
    v = np.concatenate([v0, v0 + [offset, 0.2, 0.1]])
    f = np.concatenate([f0, f0 + len(v0)])
    return v, f, np.repeat([0, 1], len(f0)), len(v0)


@pytest.mark.parametrize("make,overlap,apart", [(two_spheres, 1.6, 2.2), (two_boxes, 0.8, 1.2)])
def test_overlapping_meshes(make, overlap, apart):
    v, f, lab, n0 = make(overlap)
    pairs = find_collisions(v, f, lab)
    assert len(pairs) > 0
    assert np.all(lab[pairs[:, 0]] != lab[pairs[:, 1]])
    # the same without labels: separate components, one group
    assert len(find_collisions(v, f)) == len(pairs)
    x = torch.tensor(v, dtype=torch.float64, requires_grad=True)
    loss = penetration_loss(x, f, pairs)
    assert loss.shape == () and float(loss.detach()) > 0
    loss.backward()
    g = x.grad
    assert torch.isfinite(g).all()
    # the gradient separates the meshes: the second one is pushed along +x, the first along -x
    assert g[n0:, 0].sum() < 0 < g[:n0, 0].sum()
    # moving the second mesh rigidly along the (mean) negative gradient lowers the loss: a small
    # step for the same pairs; a larger one with re-detected pairs (the pair set is discrete)
    shift = torch.zeros_like(x)
    shift[n0:, 0] = 0.02
    big = torch.zeros_like(x)
    big[n0:, 0] = 0.5 * (apart - overlap)
    with torch.no_grad():
        l1 = penetration_loss(x + shift, f, pairs)
        l1_det = penetration_loss(x + big, f, find_collisions((x + big).numpy(), f, lab))
    assert float(l1) < float(loss.detach()) and float(l1_det) < float(loss.detach())
    # batched: (B, V, 3) -> (B,)
    xb = torch.stack([x.detach(), x.detach() + shift])
    lb = penetration_loss(xb, f, pairs)
    assert lb.shape == (2,) and lb[1] < lb[0]

    # apart: no pairs, loss exactly 0 with a zero gradient
    v2, f2, lab2, _ = make(apart)
    p2 = find_collisions(v2, f2, lab2)
    assert p2.shape == (0, 2)
    x2 = torch.tensor(v2, requires_grad=True)
    l2 = penetration_loss(x2[None], f2, p2)
    assert l2.shape == (1,) and float(l2.detach()[0]) == 0.0
    l2.sum().backward()
    assert torch.count_nonzero(x2.grad) == 0


def test_candidate_pairs_filter():
    v, f, lab, _ = two_spheres(1.6)
    assert len(find_collisions(v, f, lab, candidate_pairs=[])) == 0
    assert len(find_collisions(v, f, lab, candidate_pairs=[(0, 1)])) > 0


# --- the open body model --------------------------------------------------------------------


@pytest.fixture(scope="module")
def term(body_model):
    return PenetrationTerm(body_model)


def test_face_parts_cover_the_body(body_model):
    lab, names = face_parts(body_model.lbs_weights, body_model.faces)
    assert lab.shape == (body_model.faces.shape[0],)
    assert set(np.unique(lab)) == set(range(len(names)))


@pytest.mark.parametrize("name", ["t_pose", "arms_down", "signer_space", "point"])
def test_rest_and_demo_poses_have_few_collisions(body_model, term, name):
    from dexavatar.anatomy.poses import demo_pose

    v = body_model(**demo_pose(name, body_model)).vertices
    pairs = term.detect(v)[0]
    assert len(pairs) <= 5, f"{name}: {len(pairs)} colliding pairs"


def test_hand_through_chest(body_model, term):
    from dexavatar.body_model.skeleton import joint_index

    p = demo_pose("hand_through_chest", body_model)
    body = p["body_pose"].clone().requires_grad_(True)
    out = body_model(**{**p, "body_pose": body})
    loss = term(out.vertices)
    pairs = term.last_pairs[0]
    assert loss.shape == (1,) and len(pairs) > 20 and float(loss.detach()[0]) > 0
    names = term.part_names
    parts = {frozenset((names[term.face_labels[a]], names[term.face_labels[b]])) for a, b in pairs}
    assert frozenset(("torso", "right_forearm")) in parts or frozenset(("torso", "right_hand")) in parts
    loss.sum().backward()
    g = body.grad
    assert torch.isfinite(g).all()
    assert g[0, joint_index("right_shoulder") - 1].abs().sum() > 0
    l0 = float(loss.detach()[0])
    with torch.no_grad():
        # a small step along the negative gradient lowers the loss for the same pairs ...
        small = body - 0.02 * g / g.norm()
        v_small = body_model(**{**p, "body_pose": small}).vertices
        assert float(penetration_loss(v_small, body_model.faces, pairs)[0]) < l0
        # ... and one normalised step of 0.2 rad moves the hand out: re-detected loss and pairs drop
        v_new = body_model(**{**p, "body_pose": body - 0.2 * g / g.norm()}).vertices
        l_new = term(v_new)
    assert float(l_new[0]) < l0 and len(term.last_pairs[0]) < len(pairs)


def test_optimising_the_body_pose_removes_the_penetration(body_model, term):
    """A few Adam steps on L_pen alone (re-detecting each step) take the hand out of the chest."""
    p = demo_pose("hand_through_chest", body_model)
    body = p["body_pose"].clone().requires_grad_(True)
    opt = torch.optim.Adam([body], lr=0.02)
    n_pairs = []
    for _ in range(20):
        opt.zero_grad()
        loss = term(body_model(**{**p, "body_pose": body}).vertices).sum()
        n_pairs.append(len(term.last_pairs[0]))
        if n_pairs[-1] == 0:
            break
        (1000.0 * loss).backward()
        assert torch.isfinite(body.grad).all()
        opt.step()
    assert n_pairs[0] > 20 and n_pairs[-1] == 0, n_pairs
    assert (body - p["body_pose"]).abs().max() < 0.5  # a small correction, not a new pose


def test_batched_term(body_model, term):
    from dexavatar.anatomy.poses import demo_pose

    p0, p1 = demo_pose("t_pose", body_model), demo_pose("hand_through_chest", body_model)
    p = {k: torch.cat([p0[k], p1[k]]) for k in p0}
    v = body_model(**p).vertices.detach().requires_grad_(True)
    loss = term(v)
    assert loss.shape == (2,) and float(loss.detach()[0]) == 0.0 and float(loss.detach()[1]) > 0
    assert len(term.last_pairs[0]) == 0 and len(term.last_pairs[1]) > 0
    loss.sum().backward()
    assert torch.isfinite(v.grad).all() and torch.count_nonzero(v.grad[0]) == 0
    # the vertex gradient of the penetrating frame lives on the right arm / hand and the torso only
    lab = term.face_labels
    names = term.part_names
    moved = np.unique(body_model.faces.numpy()[np.isin(lab, [names.index(n) for n in ("torso", "right_forearm", "right_hand")])])
    g = v.grad[1].abs().sum(-1).numpy()
    assert g[np.setdiff1d(np.arange(len(g)), moved)].max() == 0 and g.max() > 0


def _uncropped_pairs(v, f, lab, candidate_pairs):
    """Reference detection: whole parts against whole parts with fcl, no box crops."""
    found = []
    for a, b in candidate_pairs:
        ia, ib = np.flatnonzero(lab == a), np.flatnonzero(lab == b)
        objs = []
        for ii in (ia, ib):
            m = fcl.BVHModel()
            m.beginModel(len(v), len(ii))
            m.addSubModel(np.ascontiguousarray(v, np.float64), np.ascontiguousarray(f[ii], np.int32))
            m.endModel()
            objs.append(fcl.CollisionObject(m, fcl.Transform()))
        res = fcl.CollisionResult()
        fcl.collide(*objs, fcl.CollisionRequest(num_max_contacts=100000, enable_contact=True), res)
        found += [(ia[c.b1], ib[c.b2]) for c in res.contacts]
    if not found:
        return np.zeros((0, 2), np.int64)
    p = np.sort(np.asarray(found, np.int64), axis=1)
    share = (f[p[:, 0]][:, :, None] == f[p[:, 1]][:, None, :]).any(axis=(1, 2))
    return np.unique(p[~share], axis=0)


def test_box_crops_find_the_same_pairs_as_whole_parts(body_model, term):
    """The crops (to the parts' box overlap, then to each other's box) lose no pair."""
    g = torch.Generator().manual_seed(2)
    p = demo_pose("hand_through_chest", body_model)
    poses = [p["body_pose"]] + [p["body_pose"] + 0.15 * torch.randn(1, 21, 3, generator=g) for _ in range(2)]
    faces = body_model.faces.numpy()
    total = 0
    for body in poses:
        v = body_model(**{**p, "body_pose": body}).vertices[0].detach().numpy().astype(np.float64)
        ours = find_collisions(v, faces, term.face_labels, term.candidate_pairs)
        ref = _uncropped_pairs(v, faces, term.face_labels, term.candidate_pairs)
        assert np.array_equal(ours, ref)
        total += len(ref)
    assert total > 20  # the poses do collide


@pytest.mark.parametrize("reduction", ["sum", "mean"])
def test_penalty_over_per_element_pairs_is_each_element_alone(body_model, term, reduction):
    """penetration_loss with one pair array per element (one pass over the batch) gives each
    element what it gives alone, values and gradients; an element without pairs gives 0."""
    p0, p1 = demo_pose("t_pose", body_model), demo_pose("hand_through_chest", body_model)
    g = torch.Generator().manual_seed(5)
    body = torch.cat([p1["body_pose"], p0["body_pose"], p1["body_pose"] + 0.1 * torch.randn(1, 21, 3, generator=g)])
    p = {k: torch.cat([p1[k], p0[k], p1[k]]) for k in p0 if k != "body_pose"}
    v = body_model(**p, body_pose=body).vertices.detach().requires_grad_(True)
    pairs = term.detect(v)
    assert len(pairs[0]) > 0 and len(pairs[1]) == 0 and len(pairs[2]) > 0
    batched = penetration_loss(v, body_model.faces, pairs, reduction=reduction)
    grad, = torch.autograd.grad(batched.sum(), v)
    for i in range(3):
        vi = v[i].detach().clone().requires_grad_(True)
        alone = penetration_loss(vi, body_model.faces, pairs[i], reduction=reduction)
        gi, = torch.autograd.grad(alone, vi)
        assert torch.equal(batched[i], alone) and torch.equal(grad[i], gi)
    assert float(batched[1].detach()) == 0.0 and float(batched[0].detach()) > 0


def test_fit_reuses_a_detection_only_for_the_same_variables(body_model, term):
    """The fit's detection (_Fitter._detect): a frame whose variables are exactly those of its last
    detection, or of its sign's previous frame's, keeps those pairs; a frame whose variables
    changed at all is detected again and gets what a fresh detection of its vertices gives."""
    from types import SimpleNamespace

    from dexavatar.fitting.fit import _Fitter
    from dexavatar.fitting.methods import WEIGHT_KEYS, load_method

    weights = {k: 0.0 for k in WEIGHT_KEYS} | {"data": [1.0], "collision": [1.0]}
    method = load_method("dexavatar", body_prior="", hand_prior="", temporal=False, one_handed="off", weights=weights)
    fitter = _Fitter(method, body_model, {"body": None, "hand": None}, False)
    p0, p1 = demo_pose("t_pose", body_model), demo_pose("hand_through_chest", body_model)
    p = {k: torch.cat([p0[k], p1[k]]) for k in p0}
    v = {"body": p["body_pose"].clone(), "left": p["left_hand_pose"].clone(), "right": p["right_hand_pose"].clone(),
         "global_orient": p.get("global_orient", torch.zeros(2, 3)).clone(), "transl": torch.zeros(2, 3),
         "betas": torch.zeros(2, 10)}

    def fresh(v):
        out = body_model(global_orient=v["global_orient"], body_pose=v["body"], left_hand_pose=v["left"],
                         right_hand_pose=v["right"], betas=v["betas"], transl=v["transl"])
        return term.detect(out.vertices)

    with torch.no_grad():
        first = fitter._detect(v, SimpleNamespace(rows=[(0, 0), (1, 0)]))
        assert fitter.detections == {"run": 2, "reused": 0}
        assert len(first[0]) == 0 and len(first[1]) > 20
        assert all(np.array_equal(a, b) for a, b in zip(first, fresh(v)))
        # the next frame starts where frame 0 was detected: both reuse its pairs
        again = fitter._detect(v, SimpleNamespace(rows=[(0, 1), (1, 1)]))
        assert fitter.detections == {"run": 2, "reused": 2} and again[1] is first[1]
        moved = {k: x.clone() for k, x in v.items()}
        moved["body"][1, 15] += 1e-4  # the second frame's elbow moves a little: detected again
        got = fitter._detect(moved, SimpleNamespace(rows=[(0, 1), (1, 1)]))
        assert fitter.detections == {"run": 3, "reused": 3}
        assert all(np.array_equal(a, b) for a, b in zip(got, fresh(moved))) and got[1] is not first[1]
        moved["body"][1] += 0.15
        got = fitter._detect(moved, SimpleNamespace(rows=[(0, 1), (1, 1)]))
        assert all(np.array_equal(a, b) for a, b in zip(got, fresh(moved))) and not np.array_equal(got[1], first[1])


def _batch_of_poses(body_model, n: int = 6):
    g = torch.Generator().manual_seed(5)
    p = demo_pose("hand_through_chest", body_model)
    poses = torch.cat([p["body_pose"]] + [p["body_pose"] + 0.1 * torch.randn(1, 21, 3, generator=g) for _ in range(n - 1)])
    return body_model(body_pose=poses).vertices


def test_indexed_pairs_give_the_same_penalty(body_model, term):
    """penetration_loss on a PairIndex made once equals the penalty indexed at the call, value and
    gradient (the fit indexes the pairs once per detection)."""
    from dexavatar.fitting.collision import index_pairs

    v = _batch_of_poses(body_model, 3).detach()
    pairs = term.detect(v)
    faces = body_model.faces.numpy()
    for reduction in ("sum", "mean"):
        x1, x2 = v.clone().requires_grad_(True), v.clone().requires_grad_(True)
        l1 = penetration_loss(x1, faces, pairs, reduction=reduction)
        l2 = penetration_loss(x2, None, index_pairs(faces, pairs, *v.shape[:2]), reduction=reduction)
        assert torch.equal(l1, l2) and float(l1.detach().sum()) > 0
        l1.sum().backward()
        l2.sum().backward()
        assert torch.equal(x1.grad, x2.grad)
    with pytest.raises(ValueError, match="indexed for"):
        penetration_loss(v[:2], None, index_pairs(faces, pairs, *v.shape[:2]))
