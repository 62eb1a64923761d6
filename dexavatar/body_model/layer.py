"""A stateless SMPL-X layer: parameters in, vertices, joints and keypoints out.

Built on the ``smplx`` package's linear-blend-skinning primitives (``smplx.lbs``); the model
holds only constant buffers, never the variables being optimised (those live with the
optimiser). Shapes: B = any number of leading batch dims, V vertices, J = 55 joints.

Frame (docs/conventions.md, "Frames and units"): x = the body's left, y = up, z = forward; metres. Rest pose = T-pose.
Parameters, all optional (zeros when omitted), axis-angle:

=================  ============  ==========================================
global_orient      (B, 3)        root orientation
body_pose          (B, 21, 3)    joints 1-21 (``(B, 63)`` accepted)
jaw_pose           (B, 3)
leye_pose          (B, 3)
reye_pose          (B, 3)
left_hand_pose     (B, 15, 3)    flat-hand mean (``(B, 45)`` accepted)
right_hand_pose    (B, 15, 3)
betas              (B, Nb)       Nb <= the model's shape directions
expression         (B, Ne)
transl             (B, 3)
=================  ============  ==========================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import roma
import torch
import torch.nn.functional as F
from smplx.lbs import blend_shapes, vertices2joints

from dexavatar.body_model.model_file import ModelArrays, read_model_file
from dexavatar.body_model.skeleton import NUM_JOINTS

__all__ = [
    "BodyModel",
    "BodyOutput",
    "load_body_model",
    "POSE_KEYS",
    "KEYPOINT_LANDMARKS",
    "KinematicLevels",
    "kinematic_levels",
    "rigid_transforms",
]

POSE_KEYS = {  # parameter -> (number of joints, first joint index in the full 55-joint pose)
    "global_orient": (1, 0),
    "body_pose": (21, 1),
    "jaw_pose": (1, 22),
    "leye_pose": (1, 23),
    "reye_pose": (1, 24),
    "left_hand_pose": (15, 25),
    "right_hand_pose": (15, 40),
}

# Extra keypoints after the 55 joints, in smplx's VertexJointSelector order:
# 55 nose, 56 R eye, 57 L eye, 58 R ear, 59 L ear, 60-65 feet, 66-70 left and 71-75 right tips.
KEYPOINT_LANDMARKS = (
    "nose",
    "reye",
    "leye",
    "rear",
    "lear",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
    "lthumb",
    "lindex",
    "lmiddle",
    "lring",
    "lpinky",
    "rthumb",
    "rindex",
    "rmiddle",
    "rring",
    "rpinky",
)


class KinematicLevels(NamedTuple):
    """A kinematic tree by depth (:func:`kinematic_levels`)."""

    levels: list  # levels[d]: LongTensor of the joints at depth d (ascending)
    gather: list  # gather[d]: each one's parent's position within levels[d - 1] (None at d = 0)
    inverse: torch.Tensor  # (J,) from the concatenated levels back to joint order
    parent: torch.Tensor  # (J - 1,) the parents of joints 1..J-1


def _skin(weights: torch.Tensor, A: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Linear blend skinning: the rest vertices ``v`` (N, V, 3) moved by the joints' rigid
    transforms ``A`` (N, J, 4, 4) blended with ``weights`` (V, J) -> (N, V, 3).

    Blends only the 3 x 4 ``[R | t]`` part of each transform, as one batched matrix product
    whose result is already laid out (N, V, 3, 4): about twice as fast on the CPU as an
    ``einsum`` over the whole 4 x 4, with the same numbers. A sparse blend over the non-zero
    weights was slower (docs/performance.md, "Body model").
    """
    A34 = A[..., :3, :].reshape(*A.shape[:2], 12)  # (N, J, 12): [R | t] row-major
    T = torch.matmul(weights, A34).reshape(A.shape[0], weights.shape[0], 3, 4)  # (N, V, 3, 4)
    return torch.einsum("nvab,nvb->nva", T[..., :3], v) + T[..., 3]


def kinematic_levels(parents) -> KinematicLevels:
    """Group the joints of ``parents (J,)`` (root first; any value at 0) by tree depth."""
    p = [int(x) for x in torch.as_tensor(parents).tolist()]
    depth = [0] * len(p)
    for j in range(1, len(p)):
        if not 0 <= p[j] < j:
            raise ValueError(f"parents[{j}] = {p[j]}: the kinematic tree must list every parent before its child")
        depth[j] = depth[p[j]] + 1
    levels = [[j for j in range(len(p)) if depth[j] == d] for d in range(max(depth) + 1)]
    where = {j: k for lv in levels for k, j in enumerate(lv)}
    gather = [None] + [torch.as_tensor([where[p[j]] for j in lv]) for lv in levels[1:]]
    order = [j for lv in levels for j in lv]
    return KinematicLevels(
        [torch.as_tensor(lv) for lv in levels],
        gather,
        torch.as_tensor(np.argsort(order)),
        torch.as_tensor(p[1:], dtype=torch.long),
    )


def rigid_transforms(
    rot: torch.Tensor, joints: torch.Tensor, tree: KinematicLevels
) -> tuple[torch.Tensor, torch.Tensor]:
    """Forward kinematics: ``rot (N, J, 3, 3)`` local rotations and rest ``joints (N, J, 3)`` ->
    posed joints ``(N, J, 3)`` and the skinning transforms ``(N, J, 4, 4)`` (rest pose removed).

    The same result as ``smplx.lbs.batch_rigid_transform`` (bit for bit: every joint's world
    transform is the same product of 4x4 matrices; ``tests/test_body_model.py`` compares them),
    but the chain is composed one tree level at a time (10 batched products for SMPL-X) instead
    of one joint at a time (54). A fit calls the layer hundreds of times on small batches, where
    the per-joint loop's Python and autograd overhead cost more than its arithmetic.
    """
    n, J = rot.shape[:2]
    j = joints.unsqueeze(-1)  # (N, J, 3, 1)
    rel = torch.cat([j[:, :1], j[:, 1:] - j[:, tree.parent]], dim=1)
    local = torch.cat([F.pad(rot, [0, 0, 0, 1]), F.pad(rel, [0, 0, 0, 1], value=1.0)], dim=-1)  # (N, J, 4, 4)
    chain = [local[:, tree.levels[0]]]
    for d in range(1, len(tree.levels)):
        chain.append(torch.matmul(chain[-1][:, tree.gather[d]], local[:, tree.levels[d]]))
    world = torch.cat(chain, dim=1)[:, tree.inverse]  # (N, J, 4, 4), joint order
    posed = world[:, :, :3, 3]
    rest = torch.matmul(world, F.pad(j, [0, 0, 0, 1]))  # (N, J, 4, 1)
    return posed, world - F.pad(rest, [3, 0, 0, 0, 0, 0, 0, 0])


@dataclass
class BodyOutput:
    """vertices (B, V, 3) (None with ``vertices=False``), joints (B, 55, 3), keypoints (B, 76, 3)
    = joints + landmark vertices."""

    vertices: torch.Tensor | None
    joints: torch.Tensor
    keypoints: torch.Tensor


class BodyModel(torch.nn.Module):
    """Stateless SMPL-X layer over an SMPL-X-format model file (licensed or open).

    Use :func:`load_body_model` to build one. ``model(**params)`` returns a :class:`BodyOutput`.
    """

    # buffers, registered in __init__ (declared here for the type checker)
    v_template: torch.Tensor
    faces: torch.Tensor
    shapedirs: torch.Tensor
    J_regressor: torch.Tensor
    lbs_weights: torch.Tensor
    parents: torch.Tensor
    posedirs: torch.Tensor | None
    landmark_ids: torch.Tensor
    J_template: torch.Tensor
    J_dirs: torch.Tensor

    def __init__(
        self, arrays: ModelArrays, num_betas: int = 10, num_expression: int = 10, dtype: torch.dtype = torch.float32
    ):
        super().__init__()
        if num_betas > arrays.shapedirs.shape[-1]:
            raise ValueError(
                f"num_betas={num_betas} but {arrays.path} has {arrays.shapedirs.shape[-1]} shape directions."
            )
        if num_expression > arrays.exprdirs.shape[-1]:
            raise ValueError(
                f"num_expression={num_expression} but {arrays.path} has {arrays.exprdirs.shape[-1]} expression directions."
            )
        self.path, self.kind = arrays.path, arrays.kind
        self.num_betas, self.num_expression = num_betas, num_expression
        self.landmarks = dict(arrays.landmarks)
        self.metadata = dict(arrays.metadata)

        def buf(name, a, dt=dtype):
            self.register_buffer(name, torch.as_tensor(np.ascontiguousarray(a), dtype=dt), persistent=False)

        buf("v_template", arrays.v_template)  # (V, 3)
        buf("faces", arrays.faces, torch.long)  # (F, 3)
        buf("shapedirs", np.concatenate([arrays.shapedirs[..., :num_betas], arrays.exprdirs[..., :num_expression]], -1))
        buf("J_regressor", arrays.J_regressor)  # (55, V)
        buf("lbs_weights", arrays.weights)  # (V, 55)
        buf("parents", arrays.parents, torch.long)
        self._tree = kinematic_levels(arrays.parents)  # plain tensors: the tree never moves to a device
        if arrays.posedirs is not None:
            nV = arrays.v_template.shape[0]
            buf("posedirs", arrays.posedirs.reshape(nV * 3, -1).T)  # (486, 3V), smplx's layout
        else:
            self.posedirs = None
        buf("landmark_ids", [arrays.landmarks[k] for k in KEYPOINT_LANDMARKS], torch.long)
        # joints and landmark vertices without the full mesh (``forward(..., vertices=False)``)
        self.register_buffer("J_template", self.J_regressor @ self.v_template, persistent=False)  # (55, 3)
        self.register_buffer("J_dirs", torch.einsum("jv,vcn->jcn", self.J_regressor, self.shapedirs), persistent=False)

    @property
    def num_vertices(self) -> int:
        return self.v_template.shape[0]

    @property
    def faces_np(self) -> np.ndarray:
        """(F, 3) int64 numpy copy of the triangle indices."""
        return self.faces.cpu().numpy()

    def full_pose(self, **params) -> tuple[torch.Tensor, tuple[int, ...]]:
        """The (N, 55, 3) axis-angle pose (N = product of the batch dims) and the batch shape."""
        batch = _batch_shape(params, self.v_template)
        n = int(np.prod(batch)) if batch else 1
        ref = self.v_template
        parts = []
        for key, (count, _start) in POSE_KEYS.items():  # POSE_KEYS is in joint order
            value = params.get(key)
            if value is None:
                parts.append(ref.new_zeros(n, count, 3))
                continue
            value = torch.as_tensor(value, dtype=ref.dtype, device=ref.device)
            if value.numel() != n * count * 3:
                want = (*batch, count, 3) if count > 1 else (*batch, 3)
                raise ValueError(f"{key} has shape {tuple(value.shape)}; expected {want} (batch {batch}).")
            parts.append(value.reshape(n, count, 3))
        return torch.cat(parts, dim=1), batch

    def forward(
        self,
        global_orient=None,
        body_pose=None,
        jaw_pose=None,
        leye_pose=None,
        reye_pose=None,
        left_hand_pose=None,
        right_hand_pose=None,
        betas=None,
        expression=None,
        transl=None,
        vertices=True,
        rotmats=None,
    ) -> BodyOutput:
        """Pose and shape the model (parameters as in the module doc).

        ``vertices=False`` skins only the landmark vertices: ``joints`` and ``keypoints`` are
        the same, ``vertices`` is None, and it costs a fraction of a full forward (for losses
        on keypoints only). ``vertices=ids`` (a LongTensor (K,)) skins only those vertices:
        ``vertices`` is then (B, K, 3) (e.g. a hand region, or a subsample for a mesh loss).

        ``rotmats``: rotation matrices of some pose parameters, ``{name: (B, J, 3, 3)}`` (names
        of :data:`POSE_KEYS`), used instead of their axis-angle values (which may then be
        omitted). For callers that hold the matrices already (a prior's decoder outputs them):
        converting them to axis-angle and back costs a fit two conversions a joint per evaluation.
        """
        params = dict(
            global_orient=global_orient,
            body_pose=body_pose,
            jaw_pose=jaw_pose,
            leye_pose=leye_pose,
            reye_pose=reye_pose,
            left_hand_pose=left_hand_pose,
            right_hand_pose=right_hand_pose,
            betas=betas,
            expression=expression,
            transl=transl,
        )
        pose, batch = self.full_pose(**params)
        n = pose.shape[0]
        coeffs = pose.new_zeros(n, self.num_betas + self.num_expression)
        if betas is not None:
            betas = torch.as_tensor(betas, dtype=pose.dtype, device=pose.device).reshape(n, -1)
            if betas.shape[1] > self.num_betas:
                raise ValueError(f"betas has {betas.shape[1]} coefficients; this model takes at most {self.num_betas}.")
            coeffs = torch.cat([betas, coeffs[:, betas.shape[1] :]], dim=1)
        if expression is not None:
            expression = torch.as_tensor(expression, dtype=pose.dtype, device=pose.device).reshape(n, -1)
            if expression.shape[1] > self.num_expression:
                raise ValueError(
                    f"expression has {expression.shape[1]} coefficients; this model takes at most {self.num_expression}."
                )
            nb = self.num_betas
            coeffs = torch.cat([coeffs[:, :nb], expression, coeffs[:, nb + expression.shape[1] :]], dim=1)

        if isinstance(vertices, bool):
            subset = None
            ids = None if vertices else self.landmark_ids
        else:  # a vertex subset plus the landmarks
            subset = torch.as_tensor(vertices, dtype=torch.long, device=pose.device).reshape(-1)
            ids = torch.cat([subset, self.landmark_ids])
        template, dirs, posedirs, weights = self._rows(ids, vertices is False)
        v_shaped = template + blend_shapes(coeffs, dirs)  # (N, V or L, 3)
        if ids is None:
            J = vertices2joints(self.J_regressor, v_shaped)  # (N, 55, 3)
        else:
            J = self.J_template + blend_shapes(coeffs, self.J_dirs)
        rot = self._rotations(pose, rotmats)  # (N, 55, 3, 3)
        if self.posedirs is not None:
            eye = torch.eye(3, dtype=pose.dtype, device=pose.device)
            feature = (rot[:, 1:] - eye).reshape(n, -1)
            v_shaped = v_shaped + (feature @ posedirs).reshape(n, -1, 3)
        J_posed, A = rigid_transforms(rot, J, self._tree)
        verts = _skin(weights, A, v_shaped)
        if transl is not None:
            t = torch.as_tensor(transl, dtype=pose.dtype, device=pose.device).reshape(n, 1, 3)
            verts, J_posed = verts + t, J_posed + t
        if ids is None:
            marks, out_verts = verts[:, self.landmark_ids], verts
        elif subset is None:
            marks, out_verts = verts, None
        else:
            marks, out_verts = verts[:, len(subset) :], verts[:, : len(subset)]
        keypoints = torch.cat([J_posed, marks], dim=1)
        shape = tuple(batch) if batch else (1,)
        return BodyOutput(
            vertices=out_verts.reshape(*shape, -1, 3) if out_verts is not None else None,
            joints=J_posed.reshape(*shape, NUM_JOINTS, 3),
            keypoints=keypoints.reshape(*shape, -1, 3),
        )

    @staticmethod
    def _rotations(pose: torch.Tensor, rotmats: dict | None) -> torch.Tensor:
        """``pose (N, 55, 3)`` axis-angle -> ``(N, 55, 3, 3)``, the parts in ``rotmats`` taken as given."""
        if not rotmats:
            return roma.rotvec_to_rotmat(pose)
        unknown = sorted(set(rotmats) - set(POSE_KEYS))
        if unknown:
            raise ValueError(f"rotmats: unknown pose parameters {unknown}; use names of {sorted(POSE_KEYS)}")
        n = pose.shape[0]
        rest = [
            j for key, (count, start) in POSE_KEYS.items() if key not in rotmats for j in range(start, start + count)
        ]
        converted = roma.rotvec_to_rotmat(pose[:, rest]) if rest else None  # one call for every axis-angle part
        parts, used = [], 0
        for key, (count, _start) in POSE_KEYS.items():  # joint order
            if key in rotmats:
                R = torch.as_tensor(rotmats[key], dtype=pose.dtype, device=pose.device)
                if R.numel() != n * count * 9:
                    raise ValueError(f"rotmats[{key!r}] has shape {tuple(R.shape)}; expected ({n}, {count}, 3, 3)")
                parts.append(R.reshape(n, count, 3, 3))
            else:
                assert converted is not None  # some part is not in rotmats
                parts.append(converted[:, used : used + count])
                used += count
        return torch.cat(parts, dim=1)

    def _rows(self, ids: torch.Tensor | None, landmarks_only: bool) -> tuple:
        """The template, shape directions, pose directions and skinning weights of the vertices
        ``ids`` (None: all). The gathers of the landmarks and of the last vertex subset are kept
        and reused while the same ids come again: a fit skins one subset for many evaluations."""
        if ids is None:
            return self.v_template, self.shapedirs, self.posedirs, self.lbs_weights
        cache = self.__dict__.setdefault("_row_cache", {})
        slot = "landmarks" if landmarks_only else "subset"
        # the buffers' identity and in-place version counters: a changed buffer is gathered again
        stamp = tuple(
            (id(t), t._version)
            for t in (self.v_template, self.shapedirs, self.posedirs, self.lbs_weights)
            if t is not None
        )
        hit = cache.get(slot)
        if (
            hit is not None
            and hit[0] == stamp
            and hit[1].shape == ids.shape
            and hit[1].device == ids.device
            and torch.equal(hit[1], ids)
        ):
            return hit[2]
        P = (
            None
            if self.posedirs is None
            else self.posedirs.reshape(self.posedirs.shape[0], -1, 3)[:, ids].reshape(self.posedirs.shape[0], -1)
        )
        rows = (self.v_template[ids], self.shapedirs[ids], P, self.lbs_weights[ids])
        cache[slot] = (stamp, ids.clone(), rows)
        return rows

    def _apply(self, fn, *args, **kwargs):  # .to() / .double() / ...: the cached gathers are stale
        self.__dict__.pop("_row_cache", None)
        return super()._apply(fn, *args, **kwargs)

    def extra_repr(self) -> str:
        return f"kind={self.kind}, path={self.path}, vertices={self.num_vertices}, betas={self.num_betas}"


def _batch_shape(params: dict, ref: torch.Tensor) -> tuple[int, ...]:
    """Leading batch dims, read from the first parameter given (its trailing dims stripped)."""
    trailing = {
        "global_orient": 1,
        "jaw_pose": 1,
        "leye_pose": 1,
        "reye_pose": 1,
        "transl": 1,
        "betas": 1,
        "expression": 1,
    }
    for key in (
        "global_orient",
        "body_pose",
        "left_hand_pose",
        "right_hand_pose",
        "jaw_pose",
        "leye_pose",
        "reye_pose",
        "betas",
        "expression",
        "transl",
    ):
        value = params.get(key)
        if value is None:
            continue
        shape = tuple(torch.as_tensor(value).shape)
        if key in trailing:
            return shape[:-1]
        count = POSE_KEYS[key][0]
        if len(shape) >= 2 and shape[-2:] == (count, 3):
            return shape[:-2]
        if shape and shape[-1] == count * 3:
            return shape[:-1]
        raise ValueError(f"{key} has shape {shape}; expected (..., {count}, 3) or (..., {count * 3}).")
    return ()


def load_body_model(
    path=None,
    num_betas: int = 10,
    num_expression: int = 10,
    dtype: torch.dtype = torch.float32,
    device: str | torch.device = "cpu",
) -> BodyModel:
    """The kit's SMPL-X layer over ``path`` (None: $DEXAVATAR_SMPLX_MODEL, else the open model).

    Examples
    --------
    >>> model = load_body_model()                       # the open model (built on first use)
    >>> out = model(body_pose=torch.zeros(4, 21, 3))    # out.vertices: (4, V, 3)
    """
    return BodyModel(read_model_file(path), num_betas=num_betas, num_expression=num_expression, dtype=dtype).to(device)
