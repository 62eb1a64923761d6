"""Interpenetration term L_pen of the fitting objective on the CPU (paper §3.4).

SMPLify-X detects colliding triangle pairs with a CUDA-only BVH and penalises them with a conic
distance field. This module is the CPU path:

- :func:`find_collisions`: colliding triangle pairs found with python-fcl (``fcl.BVHModel``,
  OBB-RSS trees, BVH-vs-BVH ``fcl.collide`` with contacts, which carry the triangle ids
  ``b1``/``b2``).
- :func:`penetration_loss`: a differentiable, batched torch penalty: the bi-directional
  intrusion depth of each colliding pair.
- :class:`PenetrationTerm`: detection under ``no_grad`` on the current vertices, then the
  penalty; a callable for the optimiser.

Self-intersection filter (the analogue of SMPLify-X's part-segmentation filter, which ignores
collisions between neighbouring parts): triangles are labelled with a *part*, the group of
skinning joints dominating their vertices (:data:`BODY_PARTS`: torso, head, upper arms, forearms,
hands, thighs, shins, feet). Parts are collided pairwise; pairs of parts that are adjacent in the
kinematic tree (:data:`ADJACENT_PARTS`: torso-head, torso-upper arm, upper arm-forearm,
forearm-hand, torso-thigh, thigh-shin, shin-foot), whose triangles touch or cross at the seams
in any pose, are skipped, and so is a part against itself (no finger-finger or within-torso
collisions; self-contact within a hand is not penalised). Triangle pairs sharing a vertex are
dropped. Part pairs whose axis-aligned bounding boxes do not overlap are skipped before any BVH is
built; the others are cropped to the triangles touching the overlap of the two boxes, each crop
then to the boxes of 16 runs of the other crop's triangles (sorted along their widest axis), and
only the crops get a BVH (python-fcl has no refit, so trees are rebuilt each call; the crops are
small). No crop drops a triangle that meets one of the other part's, so the pairs are those of the
whole parts; the run boxes build about half the triangles that whole-box crops do
(docs/performance.md, "Interpenetration").

Known limit of the penalty: it is local to the detected pairs (the triangles crossing the other
surface), like SMPLify-X's, so with re-detection it measures the crossing region, not the volume
of the intrusion; it is zero for a part entirely inside another (no crossing triangles).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from dexavatar.body_model.skeleton import JOINT_NAMES, joint_index

__all__ = [
    "BODY_PARTS", "ADJACENT_PARTS", "face_parts", "part_pairs", "find_collisions",
    "penetration_loss", "index_pairs", "PairIndex", "PenetrationTerm",
]

_LH = list(range(25, 40))
_RH = list(range(40, 55))

#: part name -> SMPL-X joints whose skinning weight dominates the part's vertices
BODY_PARTS: dict[str, list[int]] = {
    "torso": [joint_index(n) for n in ("pelvis", "spine1", "spine2", "spine3", "neck",
                                          "left_collar", "right_collar")],
    "head": [joint_index(n) for n in ("head", "jaw", "left_eye", "right_eye")],
    "left_upper_arm": [joint_index("left_shoulder")],
    "right_upper_arm": [joint_index("right_shoulder")],
    "left_forearm": [joint_index("left_elbow")],
    "right_forearm": [joint_index("right_elbow")],
    "left_hand": [joint_index("left_wrist")] + _LH,
    "right_hand": [joint_index("right_wrist")] + _RH,
    "left_thigh": [joint_index("left_hip")],
    "right_thigh": [joint_index("right_hip")],
    "left_shin": [joint_index("left_knee")],
    "right_shin": [joint_index("right_knee")],
    "left_foot": [joint_index("left_ankle"), joint_index("left_foot")],
    "right_foot": [joint_index("right_ankle"), joint_index("right_foot")],
}
assert sorted(j for js in BODY_PARTS.values() for j in js) == list(range(len(JOINT_NAMES)))

#: part pairs never tested: neighbours in the kinematic tree (their surfaces meet at the seams)
ADJACENT_PARTS: frozenset[frozenset[str]] = frozenset(frozenset(p) for p in [
    ("torso", "head"),
    *[(a.format(s), b.format(s)) for s in ("left", "right") for a, b in [
        ("torso", "{}_upper_arm"), ("{}_upper_arm", "{}_forearm"), ("{}_forearm", "{}_hand"),
        ("torso", "{}_thigh"), ("{}_thigh", "{}_shin"), ("{}_shin", "{}_foot")]],
])


def _np(x, dtype=np.float64) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=dtype)


def face_parts(lbs_weights, faces) -> tuple[np.ndarray, list[str]]:
    """Part label (F,) of every triangle and the part names (order of :data:`BODY_PARTS`).

    A vertex belongs to the part of its dominant skinning joint; a triangle to the part most of its
    vertices belong to (the first vertex's on a three-way tie).
    """
    W = _np(lbs_weights)
    F = _np(faces, np.int64)
    names = list(BODY_PARTS)
    joint_part = np.empty(W.shape[1], dtype=np.int64)
    for k, n in enumerate(names):
        joint_part[BODY_PARTS[n]] = k
    vp = joint_part[W.argmax(1)]
    fp = vp[F]  # (F, 3)
    lab = fp[:, 0].copy()
    same12 = fp[:, 1] == fp[:, 2]
    lab[same12] = fp[same12, 1]
    return lab, names


def part_pairs(names: list[str], skip_adjacent: bool = True) -> list[tuple[int, int]]:
    """Index pairs (i < j) of parts to collide: all distinct pairs minus :data:`ADJACENT_PARTS`."""
    out = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if skip_adjacent and frozenset((names[i], names[j])) in ADJACENT_PARTS:
                continue
            out.append((i, j))
    return out


def _bvh(v: np.ndarray, f: np.ndarray):
    import fcl

    used, f = np.unique(f, return_inverse=True)  # only the vertices the triangles use
    v = np.ascontiguousarray(v[used])
    f = np.ascontiguousarray(f.reshape(-1, 3).astype(np.int32))
    m = fcl.BVHModel()
    m.beginModel(len(f), len(v))  # (triangles, vertices)
    m.addSubModel(v, f)
    m.endModel()
    return fcl.CollisionObject(m, fcl.Transform())


_GROUPS: dict = {}


def _group_index(lab: np.ndarray, F: np.ndarray) -> tuple:
    """Per group: its triangles (ascending ids), and the vertices they use, in one order with the
    starts of each group's run (for ``reduceat``); cached for the last few (labels, faces) pairs
    (the fit's one)."""
    key = (lab.shape, hash(lab.tobytes()), hash(F.tobytes()))
    hit = _GROUPS.get(key)
    if hit is None:
        groups = np.unique(lab)
        tris = {int(g): np.flatnonzero(lab == g) for g in groups}
        verts = [np.unique(F[tris[int(g)]]) for g in groups]
        vorder = np.concatenate(verts)
        vstarts = np.cumsum([0] + [len(x) for x in verts[:-1]])
        hit = (groups, tris, vorder, vstarts)
        if len(_GROUPS) > 8:
            _GROUPS.clear()
        _GROUPS[key] = hit
    return hit


def _touching(lo: np.ndarray, hi: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
    """Which boxes ``(n, 3)`` lo / hi touch the box ``box_lo`` / ``box_hi`` ``(3,)``: (n,) bool."""
    return ((lo[:, 0] <= box_hi[0]) & (lo[:, 1] <= box_hi[1]) & (lo[:, 2] <= box_hi[2])
            & (hi[:, 0] >= box_lo[0]) & (hi[:, 1] >= box_lo[1]) & (hi[:, 2] >= box_lo[2]))


def _chunk_boxes(lo: np.ndarray, hi: np.ndarray, chunks: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Boxes ``(k, 3)`` lo / hi of up to ``chunks`` runs of the triangles' boxes ``lo`` / ``hi``
    ``(n, 3)``, the triangles ordered along the axis their centres spread most on (a one-level
    bounding-volume split: every triangle box lies inside its run's box)."""
    c = lo + hi
    order = np.argsort(c[:, int(np.argmax(c.max(axis=0) - c.min(axis=0)))], kind="stable")
    starts = np.arange(0, len(order), max(1, -(-len(order) // chunks)))
    return np.minimum.reduceat(lo[order], starts, axis=0), np.maximum.reduceat(hi[order], starts, axis=0)


def _touching_any(lo: np.ndarray, hi: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
    """Which boxes ``(n, 3)`` lo / hi touch any of the boxes ``(k, 3)`` box_lo / box_hi: (n,) bool."""
    return ((lo[:, None, :] <= box_hi[None]) & (hi[:, None, :] >= box_lo[None])).all(axis=-1).any(axis=1)


def find_collisions(vertices, faces, face_labels=None, candidate_pairs=None,
                    max_contacts: int = 100000) -> np.ndarray:
    """Colliding triangle pairs ``(P, 2)`` int64 (sorted rows, each pair once).

    ``vertices``: (V, 3) numpy array or tensor (one mesh); ``faces``: (F, 3).
    ``face_labels`` (F,) int: triangle groups (e.g. :func:`face_parts`); triangles are only tested
    against triangles of other groups, listed in ``candidate_pairs`` (a list of label pairs; None:
    all distinct label pairs; a pair (g, g) tests a group against itself). ``face_labels=None``:
    one group, the mesh against itself as a whole (meaningful for meshes made of separate
    components: neighbouring triangles of a connected surface touch at their edges).
    Pairs of triangles sharing a vertex are always dropped. Each tested group pair is first
    cropped to the triangles touching the overlap of the two groups' bounding boxes, then each
    crop to the other crop's box, and BVHs are built for those crops only (python-fcl has no
    refit; the crops are small). ``max_contacts``
    bounds the contacts fcl reports per group pair.
    """
    F = np.ascontiguousarray(_np(faces, np.int64))
    if face_labels is None:
        face_labels = np.zeros(len(F), dtype=np.int64)
        candidate_pairs = [(0, 0)]
    index = _group_index(_np(face_labels, np.int64), F)
    if candidate_pairs is None:
        groups = index[0]
        candidate_pairs = [(int(a), int(b)) for i, a in enumerate(groups) for b in groups[i + 1:]]
    return _find_collisions(vertices, F, index, candidate_pairs, max_contacts)


def _find_collisions(vertices, F: np.ndarray, index: tuple, candidate_pairs, max_contacts: int = 100000) -> np.ndarray:
    """:func:`find_collisions` with the faces ``F`` (F, 3) int64 and their :func:`_group_index`
    given (a fit detects on one mesh topology hundreds of times)."""
    import fcl

    v = np.ascontiguousarray(_np(vertices))
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3) (one mesh), got {v.shape}")
    groups, tris, vorder, vstarts = index
    # a group's box is the box of the vertices its triangles use: no per-triangle boxes yet
    vg = v[vorder]
    glo, ghi = np.minimum.reduceat(vg, vstarts, axis=0), np.maximum.reduceat(vg, vstarts, axis=0)
    pos = {int(g): k for k, g in enumerate(groups)}
    cand = [(int(a), int(b)) for a, b in candidate_pairs if a in pos and b in pos]
    if not cand:
        return np.zeros((0, 2), dtype=np.int64)
    ka, kb = np.array([pos[a] for a, _ in cand]), np.array([pos[b] for _, b in cand])
    olo, ohi = np.maximum(glo[ka], glo[kb]), np.minimum(ghi[ka], ghi[kb])  # the boxes' overlaps (C, 3)
    overlapping = np.flatnonzero((olo <= ohi).all(axis=1))
    boxes: dict = {}  # group -> its triangles' boxes (lo, hi), each (n, 3); only the groups needed

    def tri_boxes(g):
        if g not in boxes:
            t = F[tris[g]]
            c0, c1, c2 = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]  # elementwise: faster than a reduce over axis 1
            boxes[g] = (np.minimum(np.minimum(c0, c1), c2), np.maximum(np.maximum(c0, c1), c2))
        return boxes[g]

    found = []
    for c in overlapping.tolist():  # only the part pairs whose boxes overlap
        (a, b), blo, bhi = cand[c], olo[c], ohi[c]
        # crop both parts to the triangles touching the boxes' overlap: small trees to build
        sub, lh = [], []
        for g in (a, b):
            l, h = tri_boxes(g)
            keep = _touching(l, h, blo, bhi)
            sub.append(tris[g][keep])
            lh.append((l[keep], h[keep]))
        # then each crop to the boxes of chunks of the other crop's triangles (a triangle touching
        # none of them meets none of the other's triangles): fewer triangles to build trees of, the
        # same pairs
        for k in (0, 1):
            if len(sub[0]) == 0 or len(sub[1]) == 0:
                break
            (l, h), (lo_, hi_) = lh[k], lh[1 - k]
            keep = _touching_any(l, h, *_chunk_boxes(lo_, hi_))
            sub[k], lh[k] = sub[k][keep], (l[keep], h[keep])
        if len(sub[0]) == 0 or len(sub[1]) == 0:
            continue
        oa, ob = (_bvh(v, F[ii].astype(np.int32)) for ii in sub)
        # enable_contact=False: fcl still reports the colliding triangles (b1, b2) of each contact, without
        # computing contact points and depths, which the penalty does not use (same pairs, ~5 % faster)
        req = fcl.CollisionRequest(num_max_contacts=max_contacts, enable_contact=False)
        res = fcl.CollisionResult()
        if fcl.collide(oa, ob, req, res) == 0:
            continue
        c = np.array([(ct.b1, ct.b2) for ct in res.contacts], dtype=np.int64).reshape(-1, 2)
        found.append(np.stack([sub[0][c[:, 0]], sub[1][c[:, 1]]], axis=1))
    if not found:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.concatenate(found)
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    # drop pairs sharing a vertex (neighbours on the surface)
    fa, fb = F[pairs[:, 0]], F[pairs[:, 1]]
    share = (fa[:, :, None] == fb[:, None, :]).any(axis=(1, 2))
    pairs = pairs[~share]
    return np.unique(pairs, axis=0)


def _one_way(p: torch.Tensor, q: torch.Tensor, max_depth: float | None, margin: float) -> torch.Tensor:
    """Depths (B, P, 3) of the vertices p (B, P, 3, 3) behind the planes of triangles q (B, P, 3, 3).

    Zero for vertices in front of the plane, deeper than ``max_depth`` or whose projection on the
    plane lies outside the triangle grown by ``margin`` (in barycentric units).
    """
    e1 = q[..., 1, :] - q[..., 0, :]
    e2 = q[..., 2, :] - q[..., 0, :]
    n = torch.linalg.cross(e1, e2, dim=-1)
    n = n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    r = p - q[..., :1, :]
    d = (r * n[..., None, :]).sum(-1)  # (B, P, 3) signed distance
    depth = (-d).clamp_min(0.0)
    with torch.no_grad():  # barycentric coordinates of the projection (a mask, no gradient)
        d11, d12, d22 = (e1 * e1).sum(-1), (e1 * e2).sum(-1), (e2 * e2).sum(-1)
        r1, r2 = (r * e1[..., None, :]).sum(-1), (r * e2[..., None, :]).sum(-1)
        den = (d11 * d22 - d12 * d12).clamp_min(1e-30)[..., None]
        b1 = (d22[..., None] * r1 - d12[..., None] * r2) / den
        b2 = (d11[..., None] * r2 - d12[..., None] * r1) / den
        keep = (b1 >= -margin) & (b2 >= -margin) & (1.0 - b1 - b2 >= -margin)
        if max_depth is not None:
            keep &= depth <= max_depth
    return torch.where(keep, depth, torch.zeros_like(depth))


class PairIndex(NamedTuple):
    """The gathers of :func:`penetration_loss` for fixed pairs (:func:`index_pairs`): a fit
    detects every few evaluations and evaluates the penalty at each, on the same pairs.

    ``a`` / ``b`` ``(P, 3)``: the flat vertex ids (``element * V + vertex``) of each pair's two
    triangles; ``scatter (6P,)``: ``a`` then ``b`` flattened (where each depth is scattered);
    ``count (B,)``: each element's distinct pair vertices (the "mean" reduction); ``batch``,
    ``num_vertices``: the ``B``, ``V`` it was made for."""

    a: torch.Tensor
    b: torch.Tensor
    scatter: torch.Tensor
    count: torch.Tensor
    batch: int
    num_vertices: int


def index_pairs(faces, pairs, batch: int, num_vertices: int, device=None) -> PairIndex:
    """:class:`PairIndex` of ``pairs`` (one ``(P, 2)`` array of triangle ids shared by the ``batch``
    elements, or a list of ``batch`` such arrays) on meshes of ``num_vertices`` with ``faces``;
    its tensors on ``device`` (default: the CPU)."""
    F = torch.as_tensor(_np(faces, np.int64))
    if isinstance(pairs, (list, tuple)):
        if len(pairs) != batch:
            raise ValueError(f"{len(pairs)} pair arrays for a batch of {batch}")
        prs = [torch.as_tensor(_np(p, np.int64)).reshape(-1, 2) for p in pairs]
    else:
        prs = [torch.as_tensor(_np(pairs, np.int64)).reshape(-1, 2)] * batch
    elem = torch.cat([torch.full((len(p),), i, dtype=torch.long) for i, p in enumerate(prs)])
    pr = torch.cat(prs)
    offset = (elem * num_vertices)[:, None]
    a, b = F[pr[:, 0]] + offset, F[pr[:, 1]] + offset
    scatter = torch.cat([a.reshape(-1), b.reshape(-1)])
    seen = torch.zeros(batch * num_vertices, dtype=torch.bool)
    seen[scatter] = True
    count = seen.reshape(batch, num_vertices).sum(-1)
    return PairIndex(*(x.to(device) for x in (a, b, scatter, count)), batch, num_vertices)


def penetration_loss(vertices: torch.Tensor, faces, pairs, max_depth: float | None = None,
                     margin: float = 0.5, reduction: str = "sum") -> torch.Tensor:
    """Bi-directional intrusion depth of colliding triangle pairs, ``(B,)``.

    For each pair (a, b): the depth behind b's plane (b's outward normal, from the mesh winding)
    of each vertex of a lying in b's inner half-space with its projection inside b grown by
    ``margin`` (barycentric units), and the same with a and b swapped. Each intruding vertex counts
    once, with its largest depth over its pairs; the loss is the sum ("sum") or mean ("mean") of
    the squared depths. The triangles of a detected pair intersect, so the intruding vertices lie
    within about a triangle size of the other plane; ``max_depth`` (model units) optionally ignores
    deeper ones (e.g. a vertex on the far side of a thin part). The gradient pushes a's vertices out along b's
    normal and b's vertices back along it (and vice versa): the surfaces separate.

    ``vertices`` (B, V, 3) or (V, 3); ``pairs`` (P, 2) triangle ids (the same for every batch
    element), a list of B such arrays, or their :class:`PairIndex` (:func:`index_pairs`; then
    ``faces`` is not used). Exactly zero (with a zero gradient) when there are no pairs.
    """
    squeeze = vertices.ndim == 2
    if squeeze:
        vertices = vertices[None]
    B, V = vertices.shape[:2]
    idx = pairs if isinstance(pairs, PairIndex) else index_pairs(faces, pairs, B, V, vertices.device)
    if (idx.batch, idx.num_vertices) != (B, V):
        raise ValueError(f"pairs indexed for {idx.batch} meshes of {idx.num_vertices} vertices, "
                         f"vertices are {B} x {V}")
    if idx.a.shape[0] == 0:
        out = (vertices * 0.0).sum(dim=(-1, -2))
        return out[0] if squeeze else out
    flat = vertices.reshape(B * V, 3)
    ta = flat.index_select(0, idx.a.reshape(-1)).reshape(1, -1, 3, 3)  # (1, P, 3, 3)
    tb = flat.index_select(0, idx.b.reshape(-1)).reshape(1, -1, 3, 3)
    # depths of a's vertices behind b, then of b's behind a: one pass over both directions
    dep = _one_way(torch.cat([ta, tb], dim=1), torch.cat([tb, ta], dim=1), max_depth, margin).reshape(-1)
    # each intruding vertex counts once, with its largest depth over the pairs it is in
    per_vertex = vertices.new_zeros(B * V).scatter_reduce(0, idx.scatter, dep, reduce="amax",
                                                          include_self=True).reshape(B, V)
    sq = per_vertex ** 2
    if reduction == "sum":
        out = sq.sum(-1)
    elif reduction == "mean":  # each element over its own intruding-candidate vertices
        out = sq.sum(-1) / idx.count.clamp(min=1).to(sq.dtype)
    else:
        raise ValueError(f"reduction must be 'sum' or 'mean', got {reduction!r}")
    return out[0] if squeeze else out


class PenetrationTerm:
    """L_pen for the optimiser: ``term(vertices (B, V, 3)) -> (B,)`` loss.

    Detection (:func:`find_collisions` with the part filter, per batch element, under no_grad)
    runs on the current vertices every call; the penalty (:func:`penetration_loss`) is
    differentiable. ``parts``: None (the :data:`BODY_PARTS` split of ``model``'s skinning weights)
    or a ``(face_labels, candidate_pairs)`` tuple of your own. ``max_pairs``: keep at most this many
    pairs per element (the first ones, in triangle order) to bound the cost. ``max_depth``,
    ``margin``, ``reduction``: as in :func:`penetration_loss`. ``last_pairs``: the pairs of the
    last call, one array per batch element.
    """

    def __init__(self, model, parts=None, max_pairs: int | None = 20000,
                 max_depth: float | None = None, margin: float = 0.5, reduction: str = "sum"):
        self.faces = _np(model.faces, np.int64)
        if parts is None:
            lab, names = face_parts(model.lbs_weights, self.faces)
            self.face_labels, self.candidate_pairs = lab, part_pairs(names)
            self.part_names = names
        else:
            self.face_labels, self.candidate_pairs = _np(parts[0], np.int64), list(parts[1])
            self.part_names = None
        self.max_pairs = max_pairs
        self.max_depth = max_depth
        self.margin = margin
        self.reduction = reduction
        self.last_pairs: list[np.ndarray] = []
        self._index = None  # the faces' group index, made on the first detection

    def detect(self, vertices) -> list[np.ndarray]:
        v = _np(vertices)
        if v.ndim == 2:
            v = v[None]
        out = []
        if self._index is None:
            self._index = _group_index(self.face_labels, self.faces)
        for b in range(v.shape[0]):
            p = _find_collisions(v[b], self.faces, self._index, self.candidate_pairs)
            if self.max_pairs is not None:
                p = p[: self.max_pairs]
            out.append(p)
        return out

    def __call__(self, vertices: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            pairs = self.detect(vertices)
        self.last_pairs = pairs
        if vertices.ndim == 2:
            return penetration_loss(vertices, self.faces, pairs[0], max_depth=self.max_depth, margin=self.margin,
                                    reduction=self.reduction)
        return penetration_loss(vertices, self.faces, pairs, max_depth=self.max_depth, margin=self.margin,
                                    reduction=self.reduction)
