"""Build the open SMPL-X-format body model from the ``anny`` package's MakeHuman mesh (CC0).

The licensed SMPL-X model cannot ship with the kit, so the embedded default is a body model
written in exactly the SMPL-X ``.npz`` layout (``smplx.SMPLX`` loads it unchanged), built here
from the MakeHuman assets that ``anny`` installs. The recipe:

1. Sample ``N_PHENOTYPES`` adult phenotypes (gender, age, muscle, weight, height, proportions)
   from a fixed seed and let anny produce each rest mesh and its bone heads.
2. Convert anny's frame (x left, y back, z up) to SMPL-X's (x left, y up, z forward) and pose
   every sample into the SMPL-X T-pose (docs/conventions.md) with anny's own skinning weights: upper
   arms and forearms along ±x, hand axis along ±x with the palm facing −y, fingers straightened
   in the palm plane (their spread kept), thumbs straightened (they point forward, +z).
3. The 55 SMPL-X joints sit at the heads of the matching anny bones (``JOINT_BONES``); anny
   bones without an SMPL-X counterpart are merged into their SMPL-X joint (metacarpals into
   the wrist, twist segments into their limb, extra spine and neck bones into the nearest
   spine joint, toes into the foot). Skinning weights are summed the same way.
4. Shape: a PCA of the T-posed samples gives the template (their mean) and ``N_BETAS`` shape
   directions scaled so that betas ~ N(0, 1) span the sampled population.
5. ``J_regressor``: for every joint, weights on nearby vertices fitted (least squares with the
   weights summing to one) so the regressed joint follows shape across all samples.
6. Expression: ten of anny's ARKit-style facial actions (``EXPRESSIONS``) as the expression
   directions (coefficient 1 = the full action). Pose correctives are zero. The jaw joint is
   placed at the jaw hinge but carries no skinning weight (anny's rig has no jaw bone): jaw
   rotations do nothing on this model; the ``jawOpen`` expression opens the mouth.
7. Landmark vertices (nose, eyes, ears, fingertips) are chosen by geometry and stored in the
   metadata record beside the ``.npz``.

Deterministic: a rebuild gives the same arrays (fixed seed, float64 CPU arithmetic).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from dexavatar import paths
from dexavatar.body_model.skeleton import (
    JOINT_NAMES,
    NUM_JOINTS,
    PARENTS,
)

__all__ = ["RECIPE_VERSION", "build_open_model", "open_model_path", "open_model_metadata_path"]

log = logging.getLogger(__name__)

RECIPE_VERSION = 1
SEED = 20260
N_PHENOTYPES = 192
N_BETAS = 10
N_EXPRESSIONS = 10
NUM_POSE_BASIS = (NUM_JOINTS - 1) * 9  # 486, as in SMPL-X

# Facial actions of anny used as expression directions (same count as SMPL-X's default 10).
EXPRESSIONS = (
    "jawOpen",
    "mouthSmileLeft",
    "mouthSmileRight",
    "mouthFunnel",
    "mouthPucker",
    "browInnerUp",
    "browDownLeft",
    "browDownRight",
    "eyeBlinkLeft",
    "eyeBlinkRight",
)

# Adult phenotype ranges sampled uniformly (anny's parameters lie in [0, 1]; for age,
# 2/3 is anny's "young" adult anchor and 1 its "old" anchor).
PHENOTYPE_RANGES = {
    "gender": (0.0, 1.0),
    "age": (0.62, 0.9),
    "muscle": (0.1, 0.9),
    "weight": (0.1, 0.9),
    "height": (0.2, 0.55),  # anny's full range spans 1.29-2.38 m; this keeps ~1.55-1.95 m
    "proportions": (0.0, 1.0),
}

# Approximate real SMPL-X rest pelvis (docs/conventions.md, "The open body model"): the open template is shifted to it, so
# translations and cameras written for SMPL-X place both models alike.
PELVIS_REST = (0.0, -0.351, 0.012)

# anny frame (x left, y back, z up) -> SMPL-X frame (x left, y up, z forward).
ANNY_TO_SMPLX = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _side_bones(side: str) -> dict[str, list[str]]:
    s = side
    return {
        "collar": [f"clavicle.{s}", f"shoulder01.{s}"],
        "shoulder": [f"upperarm01.{s}", f"upperarm02.{s}"],
        "elbow": [f"lowerarm01.{s}", f"lowerarm02.{s}"],
        "wrist": [f"wrist.{s}"] + [f"metacarpal{k}.{s}" for k in range(1, 5)],
        "hip": [f"upperleg01.{s}", f"upperleg02.{s}", f"pelvis.{s}"],
        "knee": [f"lowerleg01.{s}", f"lowerleg02.{s}"],
        "ankle": [f"foot.{s}"],
        "foot": [f"toe{t}-{k}.{s}" for t in range(1, 6) for k in range(1, 4) if not (t == 1 and k == 3)],
        "eye": [f"eye.{s}"],
        # anny: finger1 = thumb, finger2 = index, ..., finger5 = pinky
        **{
            f"{name}{k}": [f"finger{f}-{k}.{s}"]
            for name, f in (("index", 2), ("middle", 3), ("pinky", 5), ("ring", 4), ("thumb", 1))
            for k in (1, 2, 3)
        },
    }


def _joint_bones() -> list[list[str]]:
    """anny bones merged into each of the 55 SMPL-X joints (first bone: where the joint sits)."""
    L, R = _side_bones("L"), _side_bones("R")
    table = {
        "pelvis": ["root", "spine05"],
        "spine1": ["spine04", "spine03"],
        "spine2": ["spine02"],
        "spine3": ["spine01"],
        "neck": ["neck01", "neck02", "neck03"],
        "head": ["head"],
        "jaw": [],
    }
    out = []
    for name in JOINT_NAMES:
        if name in table:
            out.append(table[name])
        elif name.startswith("left_"):
            out.append(L[name[len("left_") :]])
        elif name.startswith("right_"):
            out.append(R[name[len("right_") :]])
        else:  # pragma: no cover - the joint table covers all 55 names
            raise KeyError(name)
    return out


JOINT_BONES = _joint_bones()


# --------------------------------------------------------------------------------------------
# small geometry helpers (float64 numpy, batched over leading dims)
# --------------------------------------------------------------------------------------------
def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotations taking unit directions ``a`` (S, 3) onto ``b`` (S, 3) -> (S, 3, 3)."""
    # Kept by hand, not roma: roma has no rotation between two directions, and this builds the
    # open model (every corpus, prior and committed number depends on its arrays); a roma
    # formulation (rotvec_to_rotmat of a x b scaled to atan2(|a x b|, a . b)) is not bit-identical.
    a, b = _normalize(a), _normalize(np.broadcast_to(b, a.shape))
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    vx = np.zeros(a.shape[:-1] + (3, 3))
    vx[..., 0, 1], vx[..., 0, 2] = -v[..., 2], v[..., 1]
    vx[..., 1, 0], vx[..., 1, 2] = v[..., 2], -v[..., 0]
    vx[..., 2, 0], vx[..., 2, 1] = -v[..., 1], v[..., 0]
    k = (1.0 / (1.0 + c))[..., None, None]  # the arms are never antiparallel to their target
    return np.eye(3) + vx + vx @ vx * k


def _frame_align(a: np.ndarray, n: np.ndarray, a_t: np.ndarray, n_t: np.ndarray) -> np.ndarray:
    """Rotations mapping the frame (axis ``a``, normal ``n``) onto (``a_t``, ``n_t``): (S, 3, 3)."""

    def frame(x, y):
        x = _normalize(x)
        y = _normalize(y - np.sum(x * y, -1, keepdims=True) * x)
        return np.stack([x, y, np.cross(x, y)], axis=-1)  # columns

    src = frame(a, n)
    dst = frame(np.broadcast_to(a_t, a.shape), np.broadcast_to(n_t, n.shape))
    return dst @ np.swapaxes(src, -1, -2)


# --------------------------------------------------------------------------------------------
# T-posing
# --------------------------------------------------------------------------------------------
class _Rig:
    """anny bone labels and parents with name lookup."""

    def __init__(self, labels: list[str], parents: list[int]):
        self.labels = list(labels)
        self.parents = np.asarray(parents)
        self.index = {name: i for i, name in enumerate(self.labels)}
        if any(p >= i for i, p in enumerate(self.parents) if p >= 0):
            raise RuntimeError("anny bones are expected in topological order (parents first)")

    def __getitem__(self, name: str) -> int:
        return self.index[name]


def _t_pose_rotations(heads: np.ndarray, ends: np.ndarray, rig: _Rig) -> np.ndarray:
    """Per-bone world rotations posing samples into the SMPL-X T-pose.

    heads: (S, B, 3) rest bone heads in the SMPL-X frame; ends: (S, B, 3) a point along each
    bone (the centroid of the vertices it moves; used for the distal phalanges, which have no
    child bone). Returns Q: (S, B, 3, 3), the extra world rotation each bone applies on top of
    its parent's (identity for most bones).
    """
    S, B, _ = heads.shape
    Q = np.broadcast_to(np.eye(3), (S, B, 3, 3)).copy()
    R = np.broadcast_to(np.eye(3), (S, B, 3, 3)).copy()  # accumulated world rotations
    P = heads.copy()  # posed heads

    def posed(b: int, point: np.ndarray) -> np.ndarray:
        """Where ``point`` (rigidly attached to bone b, rest coordinates) goes under R[b]."""
        return np.einsum("sij,sj->si", R[:, b], point - heads[:, b]) + P[:, b]

    targets: dict[int, tuple] = {}
    for side, sign in (("L", 1.0), ("R", -1.0)):
        x_t = np.array([sign, 0.0, 0.0])
        targets[rig[f"upperarm01.{side}"]] = ("dir", f"lowerarm01.{side}", x_t)
        targets[rig[f"lowerarm01.{side}"]] = ("dir", f"wrist.{side}", x_t)
        targets[rig[f"wrist.{side}"]] = ("hand", side, sign)
        for f in range(1, 6):
            targets[rig[f"finger{f}-1.{side}"]] = ("finger", side, f, 1)
            targets[rig[f"finger{f}-2.{side}"]] = ("finger", side, f, 2)
            targets[rig[f"finger{f}-3.{side}"]] = ("finger", side, f, 3)

    finger_dirs: dict[tuple[str, int], np.ndarray] = {}
    for b in range(B):
        p = rig.parents[b]
        if p >= 0:
            P[:, b] = posed(p, heads[:, b])
            R[:, b] = R[:, p]
        spec = targets.get(b)
        q = None
        if spec is None:
            pass
        elif spec[0] == "dir":
            child = rig[spec[1]]
            cur = np.einsum("sij,sj->si", R[:, b], heads[:, child] - heads[:, b])
            q = _align(cur, spec[2])
        elif spec[0] == "hand":
            side, sign = spec[1], spec[2]
            w = heads[:, b]
            ix, mid, pk = (heads[:, rig[f"finger{f}-1.{side}"]] for f in (2, 3, 5))
            axis = np.einsum("sij,sj->si", R[:, b], mid - w)
            dorsal = sign * np.cross(ix - w, pk - w)  # back of the hand (see module doc)
            dorsal = np.einsum("sij,sj->si", R[:, b], dorsal)
            q = _frame_align(axis, dorsal, np.array([sign, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
        elif spec[0] == "finger":
            side, f, k = spec[1], spec[2], spec[3]
            nxt = rig[f"finger{f}-{k + 1}.{side}"] if k < 3 else None
            if nxt is None:  # distal phalanx: its own vertices give its direction
                cur = np.einsum("sij,sj->si", R[:, b], ends[:, b] - heads[:, b])
                q = _align(cur, finger_dirs[side, f])
            else:
                cur = np.einsum("sij,sj->si", R[:, b], heads[:, nxt] - heads[:, b])
                if k == 1:  # keep the spread, remove the flexion: project into the palm plane
                    target = cur.copy()
                    target[:, 1] = 0.0
                    finger_dirs[side, f] = _normalize(target)
                q = _align(cur, finger_dirs[side, f])
        if q is not None:
            Q[:, b] = q
            R[:, b] = q @ R[:, b]
    return Q


def _pose_samples(vertices: np.ndarray, heads: np.ndarray, weights: np.ndarray, rig: _Rig):
    """Linear-blend-skin samples into the T-pose.

    vertices (S, V, 3), heads (S, B, 3) in the SMPL-X frame, weights (V, B).
    Returns posed vertices (S, V, 3) and posed bone heads (S, B, 3).
    """
    dominant = weights.argmax(1)
    ends = np.stack(
        [vertices[:, dominant == b].mean(1) if np.any(dominant == b) else heads[:, b] for b in range(heads.shape[1])],
        axis=1,
    )
    Q = _t_pose_rotations(heads, ends, rig)
    S, B = heads.shape[:2]
    R = np.empty_like(Q)
    P = np.empty_like(heads)
    for b in range(B):
        p = rig.parents[b]
        if p < 0:
            R[:, b], P[:, b] = Q[:, b], heads[:, b]
        else:
            P[:, b] = np.einsum("sij,sj->si", R[:, p], heads[:, b] - heads[:, p]) + P[:, p]
            R[:, b] = Q[:, b] @ R[:, p]
    t = P - np.einsum("sbij,sbj->sbi", R, heads)  # x -> R x + t
    A = np.concatenate([R, t[..., None]], axis=-1)  # (S, B, 3, 4)
    out = np.empty_like(vertices)
    for s in range(S):
        T = np.einsum("vb,bij->vij", weights, A[s])  # (V, 3, 4)
        out[s] = np.einsum("vij,vj->vi", T[..., :3], vertices[s]) + T[..., 3]
    return out, P


# --------------------------------------------------------------------------------------------
# joints, regressor, landmarks
# --------------------------------------------------------------------------------------------
def _merge_weights(weights: np.ndarray, rig: _Rig) -> np.ndarray:
    """Sum anny bone weights (V, B) into the 55 SMPL-X joints -> (V, 55)."""
    W = np.zeros((weights.shape[0], NUM_JOINTS))
    seen = set()
    for j, bones in enumerate(JOINT_BONES):
        for name in bones:
            W[:, j] += weights[:, rig[name]]
            seen.add(name)
    missing = set(rig.labels) - seen
    if missing:
        raise RuntimeError(f"anny bones not mapped onto SMPL-X joints: {sorted(missing)}")
    return W


def _joint_positions(P: np.ndarray, rig: _Rig) -> np.ndarray:
    """SMPL-X joints (S, 55, 3) from posed anny bone heads (S, B, 3); the jaw is set later."""
    J = np.zeros(P.shape[:1] + (NUM_JOINTS, 3))
    for j, bones in enumerate(JOINT_BONES):
        name = JOINT_NAMES[j]
        if not bones:
            continue
        if name.endswith("_foot"):  # ball of the foot: mean of the toe bases
            side = "L" if name.startswith("left") else "R"
            J[:, j] = np.mean([P[:, rig[f"toe{t}-1.{side}"]] for t in range(1, 6)], axis=0)
        else:
            J[:, j] = P[:, rig[bones[0]]]
    return J


def _fit_regressor(V: np.ndarray, J: np.ndarray, W: np.ndarray, k_body=200, k_hand=48, ridge=1e-4):
    """Joint regressor (55, V) fitted on samples V (S, V, 3) -> J (S, 55, 3).

    For joint j the candidates are the k vertices nearest to it (in the mean shape) among those
    skinned mainly to j, its parent or its children; weights minimise the regression error over
    all samples plus a small ridge towards uniform weights, under sum(w) = 1.
    """
    S, nV, _ = V.shape
    mean = V.mean(0)
    dominant = W.argmax(1)
    children = {j: [c for c in range(NUM_JOINTS) if PARENTS[c] == j] for j in range(NUM_JOINTS)}
    reg = np.zeros((NUM_JOINTS, nV))
    residual_mm = np.zeros(NUM_JOINTS)
    for j in range(NUM_JOINTS):
        near = {j, *children[j]} | ({PARENTS[j]} if PARENTS[j] >= 0 else set())
        cand = np.flatnonzero(np.isin(dominant, list(near)))
        k = k_hand if j >= 25 else k_body
        d = np.linalg.norm(mean[cand] - J.mean(0)[j], axis=1)
        cand = cand[np.argsort(d, kind="stable")[:k]]
        A = V[:, cand, :].transpose(0, 2, 1).reshape(S * 3, len(cand))  # (3S, k)
        y = J[:, j, :].reshape(S * 3)
        n = len(cand)
        lam = ridge * np.trace(A.T @ A) / n
        w0 = np.full(n, 1.0 / n)
        # KKT system of: min |A w - y|^2 + lam |w - w0|^2  s.t.  1^T w = 1
        K = np.zeros((n + 1, n + 1))
        K[:n, :n] = 2 * (A.T @ A + lam * np.eye(n))
        K[:n, n] = K[n, :n] = 1.0
        rhs = np.concatenate([2 * (A.T @ y + lam * w0), [1.0]])
        w = np.linalg.solve(K, rhs)[:n]
        reg[j, cand] = w
        residual_mm[j] = 1000 * np.sqrt(np.mean(np.sum((np.einsum("k,skc->sc", w, V[:, cand]) - J[:, j]) ** 2, -1)))
    return reg, residual_mm


def _landmarks(v: np.ndarray, W: np.ndarray, J: np.ndarray) -> dict[str, int]:
    """Landmark vertex ids chosen by geometry on the template v (V, 3), weights (V, 55), joints J.

    Keys follow ``smplx.vertex_ids`` (nose, reye, leye, rear, lear, LBigToe, LSmallToe, LHeel,
    RBigToe, RSmallToe, RHeel, lthumb … lpinky, rthumb … rpinky), so the same keypoint code
    serves the real SMPL-X and the open model.
    """
    idx = {n: i for i, n in enumerate(JOINT_NAMES)}
    dom = W.argmax(1)
    head = np.flatnonzero(dom == idx["head"])
    eye_y = 0.5 * (J[idx["left_eye"], 1] + J[idx["right_eye"], 1])
    out: dict[str, int] = {}
    face = head[(np.abs(v[head, 0]) < 0.012) & (v[head, 1] < eye_y) & (v[head, 1] > eye_y - 0.07)]
    out["nose"] = int(face[np.argmax(v[face, 2])])  # the most forward point below the eyes
    for side, s, sgn in (("right", "r", -1.0), ("left", "l", 1.0)):
        eye = np.flatnonzero(dom == idx[f"{side}_eye"])
        if len(eye) == 0:  # no eyeball mesh: the head vertices nearest to the eye joint
            eye = head[np.argsort(np.linalg.norm(v[head] - J[idx[f"{side}_eye"]], axis=1))[:50]]
        out[f"{s}eye"] = int(eye[np.argmax(v[eye, 2])])  # front of the eyeball
        # the ear: the most lateral head point at eye level, behind the face
        band = head[(np.abs(v[head, 1] - (eye_y - 0.02)) < 0.03) & (v[head, 2] < J[idx["head"], 2] + 0.04)]
        out[f"{s}ear"] = int(band[np.argmax(sgn * v[band, 0])])
    for side, s, sgn in (("left", "L", 1.0), ("right", "R", -1.0)):
        foot = np.flatnonzero(np.isin(dom, [idx[f"{side}_foot"], idx[f"{side}_ankle"]]))
        toes = foot[dom[foot] == idx[f"{side}_foot"]]
        cx = J[idx[f"{side}_foot"], 0]
        medial = toes[sgn * (v[toes, 0] - cx) < 0]  # the big toe is on the inner side
        lateral = toes[sgn * (v[toes, 0] - cx) > 0.02]
        out[f"{s}BigToe"] = int(medial[np.argmax(v[medial, 2])])
        out[f"{s}SmallToe"] = int(lateral[np.argmax(v[lateral, 2])])
        low = foot[v[foot, 1] < np.min(v[foot, 1]) + 0.03]
        out[f"{s}Heel"] = int(low[np.argmin(v[low, 2])])
    for side, s in (("right", "r"), ("left", "l")):
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            j3 = idx[f"{side}_{finger}3"]
            seg = np.flatnonzero(dom == j3)
            direction = _normalize(J[j3] - J[idx[f"{side}_{finger}2"]])
            out[f"{s}{finger}"] = int(seg[np.argmax((v[seg] - J[j3]) @ direction)])  # fingertip
    return out


def _jaw_regressor_row(landmarks: dict[str, int], n_vertices: int) -> np.ndarray:
    """Jaw hinge ~ midway between the ears, 15 % of the way towards the nose (affine weights)."""
    row = np.zeros(n_vertices)
    row[landmarks["lear"]] += 0.425
    row[landmarks["rear"]] += 0.425
    row[landmarks["nose"]] += 0.15
    return row


# --------------------------------------------------------------------------------------------
# the build
# --------------------------------------------------------------------------------------------
def open_model_path() -> Path:
    """Path of the built open model ``.npz`` (it may not exist yet)."""
    return paths.open_model_dir() / "SMPLX_OPEN.npz"


def open_model_metadata_path() -> Path:
    return paths.open_model_dir() / "SMPLX_OPEN.json"


def _anny_version() -> str:
    import importlib.metadata

    return importlib.metadata.version("anny")


def _is_current(npz: Path, meta: Path) -> bool:
    if not (npz.exists() and meta.exists()):
        return False
    try:
        record = json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return record.get("recipe_version") == RECIPE_VERSION and record.get("anny_version") == _anny_version()


def _load_anny():
    try:
        import anny
        import anny.paths
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError(
            "Building the open body model needs the 'anny' package: "
            "`pip install --no-deps anny==0.6.2` (the README's `make` targets install it), "
            "or point `body_model.path` / $DEXAVATAR_SMPLX_MODEL at a licensed SMPL-X .npz."
        ) from exc
    anny.paths.set_anny_cache_path(paths.anny_cache_dir())
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "fallback to lbs skinning" (warp is optional)
        return anny.Anny(facial_actions=list(EXPRESSIONS))


#: BLAS threads of the build, whatever the machine's cores (two: the split the published caches were
#: built with; a build on another count differs at 1e-11 and moves every fit downstream)
BUILD_BLAS_THREADS = 2


def build_open_model(force: bool = False, out_dir: Path | None = None, progress: bool = True) -> Path:
    """Build (or reuse) the open SMPL-X-format model and return the path of its ``.npz``.

    The first build runs anny's own model build (a few minutes, ~800 MB of cache under
    ``paths.anny_cache_dir()``); later builds of the same recipe reuse the cached ``.npz``.
    ``out_dir`` overrides the cache folder (used by tests of determinism).
    """
    out_dir = Path(out_dir) if out_dir is not None else paths.open_model_dir()
    npz_path, meta_path = out_dir / "SMPLX_OPEN.npz", out_dir / "SMPLX_OPEN.json"
    if not force and _is_current(npz_path, meta_path):
        return npz_path
    from threadpoolctl import threadpool_limits

    # the PCA's and regressor's sums depend on how BLAS splits them: the same split on every machine
    with threadpool_limits(limits=BUILD_BLAS_THREADS, user_api="blas"):
        _build(npz_path, meta_path, out_dir, progress)
    return npz_path


def _build(npz_path: Path, meta_path: Path, out_dir: Path, progress: bool) -> None:
    from tqdm.auto import tqdm

    t0 = time.time()
    steps = tqdm(total=6, desc="open model", disable=not progress)
    steps.set_postfix_str("anny model (first build: minutes)")
    model = _load_anny()
    steps.update()

    rig = _Rig(model.bone_labels, model.bone_parents)
    steps.set_postfix_str("sampling phenotypes")
    rest_v, rest_h, weights, faces, expr = _sample_anny(model)
    steps.update()

    steps.set_postfix_str("T-posing samples")
    posed_v, posed_h = _pose_samples(rest_v, rest_h, weights, rig)
    steps.update()

    steps.set_postfix_str("shape PCA")
    mean, shapedirs, std, explained = _shape_basis(posed_v)
    exprdirs = np.stack(expr, axis=-1)  # (V, 3, 10); the head is not moved by T-posing
    steps.update()

    steps.set_postfix_str("joints and regressor")
    W = _merge_weights(weights, rig)
    mean, reg, residual_mm, landmarks = _joint_regressor(posed_v, posed_h, mean, W, rig)
    steps.update()

    steps.set_postfix_str("writing")
    arrays = _model_arrays(mean, faces, np.concatenate([shapedirs, exprdirs], axis=-1), reg, W, landmarks)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = npz_path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
    tmp.replace(npz_path)
    meta = _model_meta(posed_v.shape[:2], len(faces), explained, std, landmarks, residual_mm, digest, t0)
    meta_path.write_text(json.dumps(meta, indent=1))  # plain types; io.jsonio is a layer above body_model
    steps.update()
    steps.close()


def _model_meta(
    samples_vertices: tuple[int, int],
    n_faces: int,
    explained: float,
    std: np.ndarray,
    landmarks: dict,
    residual_mm: np.ndarray,
    digest: str,
    t0: float,
) -> dict[str, Any]:
    """SMPLX_OPEN.json: the recipe (version, anny's, seed, phenotypes), the shape basis, the
    landmarks, the joint regressor's residuals, the file's SHA-256 and the build's seconds;
    ``samples_vertices`` (S, V)."""
    S, nV = samples_vertices
    return {
        "name": "DexAvatar open SMPL-X-format model (from anny / MakeHuman, CC0 assets)",
        "recipe_version": RECIPE_VERSION,
        "anny_version": _anny_version(),
        "seed": SEED,
        "n_phenotype_samples": S,
        "phenotype_ranges": PHENOTYPE_RANGES,
        "n_betas": N_BETAS,
        "shape_variance_explained": explained,
        "beta_rms_displacement_mm": (1000 * std / np.sqrt(nV)).round(2).tolist(),
        "expressions": list(EXPRESSIONS),
        "n_vertices": int(nV),
        "n_faces": int(n_faces),
        "landmarks": landmarks,
        "joint_regressor_rms_mm": {
            n: (None if np.isnan(r) else round(float(r), 3)) for n, r in zip(JOINT_NAMES, residual_mm)
        },
        "jaw": "joint placed at the jaw hinge; no skinning weight (jaw pose has no effect)",
        "joint_bones": dict(zip(JOINT_NAMES, JOINT_BONES)),
        "sha256": digest,
        "build_seconds": round(time.time() - t0, 1),
    }


def _sample_anny(model) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """anny at :data:`N_PHENOTYPES` phenotypes drawn from :data:`PHENOTYPE_RANGES` (seed
    :data:`SEED`), in the SMPL-X frame: rest vertices (S, V, 3), rest bone heads (S, B, 3), the
    skinning weights (V, B), the faces (F, 3), and per expression of :data:`EXPRESSIONS` its
    displacement (V, 3) of the mean phenotype."""
    import torch

    rng = np.random.default_rng(SEED)
    pheno = {k: rng.uniform(lo, hi, N_PHENOTYPES) for k, (lo, hi) in PHENOTYPE_RANGES.items()}
    with torch.no_grad():
        out = model(phenotype_kwargs={k: torch.as_tensor(v, dtype=torch.float64) for k, v in pheno.items()})
        rest_v = out["rest_vertices"].double().numpy() @ ANNY_TO_SMPLX.T  # (S, V, 3)
        rest_h = out["rest_bone_heads"].double().numpy() @ ANNY_TO_SMPLX.T  # (S, B, 3)
        weights = model.dense_vertex_bone_weights.double().numpy()  # (V, B)
        faces = model.faces.numpy().astype(np.int64)
        base = (
            model(
                phenotype_kwargs={k: torch.tensor([float(np.mean(v))], dtype=torch.float64) for k, v in pheno.items()}
            )["rest_vertices"][0]
            .double()
            .numpy()
        )
        expr = []
        for name in EXPRESSIONS:
            o = model(
                phenotype_kwargs={k: torch.tensor([float(np.mean(v))], dtype=torch.float64) for k, v in pheno.items()},
                facial_actions={name: 1.0},
            )
            expr.append((o["rest_vertices"][0].double().numpy() - base) @ ANNY_TO_SMPLX.T)
    return rest_v, rest_h, weights, faces, expr


def _shape_basis(posed_v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The shape PCA of the T-posed samples ``posed_v`` (S, V, 3): the mean (V, 3), the
    :data:`N_BETAS` directions scaled by their standard deviations (V, 3, N_BETAS) with a
    deterministic sign (each direction's largest entry positive), the deviations and the share
    of the variance they explain."""
    S, nV, _ = posed_v.shape
    mean = posed_v.mean(0)
    X = (posed_v - mean).reshape(S, -1)
    U, sig, Vt = np.linalg.svd(X, full_matrices=False)
    comps = Vt[:N_BETAS]
    for k in range(N_BETAS):  # deterministic sign: stature grows with the first coefficient, etc.
        if comps[k][np.argmax(np.abs(comps[k]))] < 0:
            comps[k] = -comps[k]
    std = sig[:N_BETAS] / np.sqrt(S - 1)
    explained = float(np.sum(sig[:N_BETAS] ** 2) / np.sum(sig**2))
    shapedirs = (comps * std[:, None]).reshape(N_BETAS, nV, 3).transpose(1, 2, 0)  # (V, 3, 10)
    return mean, shapedirs, std, explained


def _joint_regressor(
    posed_v: np.ndarray, posed_h: np.ndarray, mean: np.ndarray, W: np.ndarray, rig: _Rig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """The joint regressor (J, V) fitted to the samples' joints, its residual per joint (mm; NaN
    for the jaw, placed at the hinge from landmarks), the landmarks, and the template ``mean``
    moved so that the pelvis lies at :data:`PELVIS_REST` as in SMPL-X's; returns
    ``(mean, regressor, residual_mm, landmarks)``."""
    J = _joint_positions(posed_h, rig)
    reg, residual_mm = _fit_regressor(posed_v, J, W)
    J_mean = reg @ mean
    landmarks = _landmarks(mean, W, J_mean)
    reg[JOINT_NAMES.index("jaw")] = _jaw_regressor_row(landmarks, posed_v.shape[1])
    residual_mm[JOINT_NAMES.index("jaw")] = np.nan  # no anny bone to compare with
    # place the body like SMPL-X's template (pelvis at PELVIS_REST; regressor rows sum to one)
    offset = np.asarray(PELVIS_REST) - reg[0] @ mean
    return mean + offset, reg, residual_mm, landmarks


def _model_arrays(
    mean: np.ndarray, faces: np.ndarray, shapedirs: np.ndarray, reg: np.ndarray, W: np.ndarray, landmarks: dict
) -> dict[str, Any]:
    """The arrays of the model file in the SMPL-X layout (shape and expression directions in
    ``shapedirs``, no pose correctives, identity hand PCA, landmark slots at the nose)."""
    nV = len(mean)
    lmk_face = int(np.flatnonzero((faces == landmarks["nose"]).any(1))[0])
    return dict(
        v_template=mean.astype(np.float64),
        f=faces.astype(np.uint32),
        shapedirs=shapedirs,
        posedirs=np.zeros((nV, 3, NUM_POSE_BASIS)),
        J_regressor=reg,
        kintree_table=np.stack([np.asarray(PARENTS, dtype=np.int64), np.arange(NUM_JOINTS)]),
        weights=W,
        # PCA hand basis in the SMPL-X layout: identity components and a flat-hand mean
        hands_componentsl=np.eye(45),
        hands_componentsr=np.eye(45),
        hands_meanl=np.zeros(45),
        hands_meanr=np.zeros(45),
        # 51 facial-landmark slots smplx expects; the open model defines no iBUG landmarks,
        # so every slot points at the nose-tip face (the kit never reads them)
        lmk_faces_idx=np.full(51, lmk_face, dtype=np.int64),
        lmk_bary_coords=np.tile([1.0, 0.0, 0.0], (51, 1)),
    )
