"""The staged LBFGS fit (paper §3.4; docs/conventions.md, Fitting): observations + a method preset -> SMPL-X per frame.

:func:`fit_signs` fits a list of :class:`~dexavatar.fitting.observations.SignObservations` with
a :class:`~dexavatar.fitting.methods.Method`. Two schedules:

- **temporal** presets (DexAvatar), ``schedule: frame`` (the released protocol, the default):
  frame after frame, each frame's body pose pulled towards the previous frame's fit (frame 0:
  towards the regressor's pose), every sign's frame t optimised together in one batch (the signs
  are independent problems, each its own L-BFGS in one set of tensor operations, which is what
  lets two cores work on 10+ signs at once);
- **temporal** presets with ``schedule: sequence`` (preset key ``window``, W frames, 0 = the whole
  clip): the frames of a window ``[kW, (k+1)W)`` are the elements of one batch and one joint
  problem. The temporal term of frame t pulls its body pose ``(21, 3)`` towards frame t-1's pose
  *of the same batch* (differentiable both ways, so each frame is pulled by both neighbours);
  the window's first frame is pulled to the previous window's last fit (fixed), the clip's first
  frame to the regressor's pose. Windows of several signs are packed into one batch up to
  ``batch_size`` frames (whole windows, at least one). A sign's window is one L-BFGS problem
  (the gradient of frame t includes frame t+1's temporal term), the windows of a batch are
  independent problems. Every frame starts as ``latent_init`` says (no warm start from the previous frame: the frames
  of a window are solved together). A clip of T frames costs ceil(T / W) optimisations instead of
  T;
- **independent** presets (SMPLify-X, EVA*-like): every frame of every sign on its own, in
  batches of ``batch_size``.

Per stage: L-BFGS with a strong-Wolfe line search (``lr``, ``iterations``, tolerances from the
preset), by default :class:`~dexavatar.fitting.lbfgs.BatchedLBFGS`, one problem per frame of a sign
(or per window of a sign), so that a sign's fit does not depend on what else is in its batch
(``lbfgs.optimizer: torch``: one ``torch.optim.LBFGS`` over the batch's summed loss), over the free
variables: the priors' latents (or axis-angle poses where a preset has no prior), optionally global
orientation, translation and shape. The loss terms are those of :mod:`dexavatar.fitting.objective`
and :mod:`dexavatar.fitting.collision`, weighted as :mod:`dexavatar.fitting.methods` documents.

Guards: a batch element whose loss or gradient turns non-finite gets a zero gradient and its
trial point counts as failed (it cannot poison the others), and after each stage an element whose
variables are non-finite is reset to its values before the stage and flagged. Frames without
keypoints still finish (priors and init supervision decide them) and are flagged. Per-term loss
histories are kept for every evaluation (``stage`` -1: the camera initialisation).

Camera / orientation initialisation (preset key ``camera_init``, SMPLify-X's first step): before
the pose stages, global orientation and translation are fitted to the torso keypoints (depth by
similar triangles, then LBFGS), see :meth:`_Fitter.camera_init`. The parameters at the start,
after that initialisation and after every stage are kept in ``FitResult.stage_params``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import roma
import torch

from dexavatar import paths
from dexavatar.anatomy import (
    body_frames,
    hand_angles_to_pose,
    hand_frames,
    load_body_limits,
    load_hand_limits,
)
from dexavatar.anatomy.poses import demo_handshape_angles
from dexavatar.body_model.joint_maps import COCO_WHOLEBODY, select
from dexavatar.camera import project
from dexavatar.fitting.collision import PenetrationTerm, index_pairs, penetration_loss
from dexavatar.fitting.hand_decision import decide_hand, resolve
from dexavatar.fitting.lbfgs import BatchedLBFGS
from dexavatar.fitting.methods import Method, load_method
from dexavatar.fitting.objective import (
    COCO_LEFT_HAND,
    COCO_LOWER_BODY,
    COCO_RIGHT_HAND,
    body_biomech_loss,
    gmof,
    hands_biomech_loss,
    joint_weights,
    temporal_loss,
)
from dexavatar.fitting.observations import SignObservations
from dexavatar.paths import portable_path
from dexavatar.priors import load_checkpoint
from dexavatar.priors.explore import checkpoint_budget
from dexavatar.priors.models import prior_config_from_name
from dexavatar.priors.ready import announce, find_prior, load_ready_prior

__all__ = ["FitResult", "fit_signs", "fit_sign", "load_priors", "fit_vertices", "FIT_TERMS", "FIT_FLAGS",
           "reprojection_error", "reprojection_errors"]

#: loss terms recorded in the histories (weighted, per element)
FIT_TERMS = ("total", "data", "init", "body_prior", "hand_prior", "temporal", "collision", "body_biomech",
         "hand_biomech", "shape")
#: flags a fit can add to a frame (besides the input flags of SignObservations.input_flags)
FIT_FLAGS = ("nonfinite_loss", "reset_nonfinite", "optimizer_error")

_PARAM_KEYS = ("global_orient", "transl", "body_pose", "left_hand_pose", "right_hand_pose")
_CORE = 11  # body_pose joints 0-10 (hips, spine, knees, ankles, feet): the released "core"


@dataclass
class FitResult:
    """One sign fitted by one method.

    ``params``: ``betas (10,)`` or ``(T, 10)``, ``global_orient``/``transl (T, 3)``, ``body_pose
    (T, 21, 3)``, ``left_hand_pose``/``right_hand_pose (T, 15, 3)`` (numpy float32); ``latents``:
    ``body``/``left``/``right`` ``(T, L)`` where a prior was used; ``flags``: per frame, a list of
    input / fit flags; ``history``: one row per loss evaluation (frame, stage, step, :data:`FIT_TERMS`);
    ``decision``: the Hand Decision Maker's verdict; ``seconds``: this sign's share of the time.
    ``stage_params``: the parameters (each dict like ``params``, ``(T, ...)`` arrays) at the start
    (index 0, before any stage) and at the end of every stage, named by ``stage_names``
    (``"start"``, ``"camera"`` for the camera / orientation initialisation, ``"stage 1"``, ...);
    empty for init-only fits and for fits read back from an older cache.
    """

    name: str
    method: str
    params: dict
    latents: dict = field(default_factory=dict)
    flags: list = field(default_factory=list)
    history: pd.DataFrame | None = None
    decision: dict = field(default_factory=dict)
    seconds: float = 0.0
    camera: object = None
    stage_params: list = field(default_factory=list)
    stage_names: list = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.params["body_pose"].shape[0])

    def flagged_frames(self) -> dict[int, list[str]]:
        return {t: f for t, f in enumerate(self.flags) if f}


# ----------------------------------------------------------------------------------- priors
def load_priors(method: Method, body_model=None, train_if_missing: str | None = "fit", progress: bool = False,
                shipped: bool = False) -> dict:
    """The priors a preset names, ``{"body": prior or None, "hand": prior or None}``.

    Each is looked up by budget (:func:`~dexavatar.priors.ready.find_prior`): the checkpoint
    ``results/checkpoints/NAME.pt`` when it was trained with at least the ``train_if_missing``
    budget (tiny < quick < fit < full); one that is missing or weaker is trained now with that
    budget on the embedded corpus and saved (the fitting budget "fit" by default: the quick sweep
    priors reconstruct too coarsely for a latent-space fit). ``None``: use what is there, and a
    missing checkpoint is an error that says which notebook writes it.

    ``shipped=True`` (the ``fit`` / ``fit-video`` commands, the classroom notebooks run by hand):
    the checkpoint shipped with the kit (:mod:`dexavatar.priors.ready`) is a candidate too, and
    the stronger of the two is used (a tie: ``results/checkpoints``), before any training or
    instead of the error; using it is said once (stderr). The reproduce run keeps the default
    False: it trains its own.

    Each prior carries ``checkpoint_info``: the lookup's ``{"name", "checkpoint", "source",
    "train_profile", "trained_here"}``, so a notebook can say and record which checkpoint it used.
    """
    out = {}
    for part in ("body", "hand"):
        name = getattr(method, f"{part}_prior")
        if not name:
            out[part] = None
            continue
        config = prior_config_from_name(name)
        if train_if_missing:
            prior, info = load_ready_prior(config, body_model, at_least=train_if_missing, shipped=shipped,
                                           training=train_if_missing, progress=progress)
        else:
            path = paths.checkpoint_path(name)
            info = find_prior(name, None, shipped, config)
            if info is None and path.exists():  # what is there, whatever it holds
                info = {"name": name, "checkpoint": str(path), "source": "results",
                        "train_profile": checkpoint_budget(path)}
            if info is None:
                raise FileNotFoundError(f"method {method.name!r} needs the prior checkpoint {path}; train it with "
                                        f"`dexavatar run 03_train_prior` (or pass a training budget)")
            if info["source"] == "shipped":
                announce(name, Path(info["checkpoint"]), f"{portable_path(path)} does not exist")
            prior, _, _ = load_checkpoint(info["checkpoint"], expected_config=config if info["source"] == "shipped"
                                          else None)
            info = {**info, "trained_here": False}
        prior.eval()
        for p in prior.parameters():
            p.requires_grad_(False)
        prior.checkpoint_info = info
        out[part] = prior
    return out


# ----------------------------------------------------------------------------------- helpers
def _relaxed_hands(body_model) -> dict:
    fh = hand_frames(body_model)
    return {s: hand_angles_to_pose(torch.as_tensor(demo_handshape_angles("relaxed")), s, fh).float() for s in ("left", "right")}


def _coco_groups():
    # SMPLify-X's code weights every OpenPose keypoint 1 and its face weights scale only the face
    # contour (COCO 23-90): nose, eyes and ears (COCO 0-4) are body points there, so they are here.
    face = np.zeros(133, bool)
    face[23:91] = True
    body = np.zeros(133, bool)
    body[0:23] = True
    hands = np.zeros(133, bool)
    hands[list(COCO_LEFT_HAND + COCO_RIGHT_HAND)] = True
    return body, hands, face


def _decide(obs: SignObservations, method: Method) -> dict:
    """The Hand Decision Maker's verdict for one sign under the preset's ``one_handed`` /
    ``decision`` keys: ``used`` ("left" / "right", or None for two-handed signs and ``off``),
    ``rule`` (the decider's label), ``decider`` (the preset's ``decision``), ``by`` (which step of
    the track rule decided), ``frames`` (how many frames the decider saw) and ``scores``.
    ``decision: released`` sees the fitted frames (``kp2d``, as the released code); ``track``
    sees the sign's whole detected track (:meth:`SignObservations.decision_input`)."""
    out = {"one_handed": bool(obs.one_handed), "truth": obs.dominant, "used": None, "rule": None}
    if not obs.one_handed or method.one_handed == "off":
        return out
    if method.one_handed == "truth":
        if obs.dominant is None:
            raise ValueError(f"{obs.name}: the preset asks for the true dominant hand, which these observations lack")
        out["used"] = obs.dominant
        return out
    rule = method.decision
    xy, conf = (obs.kp2d, obs.conf) if rule == "released" else obs.decision_input()
    d = decide_hand(xy, conf, rule)
    out.update(used=resolve(d), rule=d.label, decider=rule, by=d.scores.get("by", "motion"), frames=int(len(xy)),
               scores={k: float(v) for k, v in d.scores.items() if k != "by"})
    return out


def _project(points, R, t, f, c):
    """points (B, N, 3) world -> (B, N, 2) pixels with per-element cameras."""
    cam = torch.einsum("bij,bnj->bni", R, points) + t[:, None]
    z = cam[..., 2:3].clamp(min=1e-3)
    return cam[..., :2] / z * f[:, None] + c[:, None]


class _Batch:
    """Constants of one batch of elements (each one frame of one sign)."""

    def __init__(self, rows, obs_list, decisions, method, relaxed, dtype):
        self.rows = rows  # list of (sign index, frame)
        B = len(rows)
        g = lambda f: torch.as_tensor(np.stack([f(obs_list[s], t) for s, t in rows]), dtype=dtype)  # noqa: E731
        self.kp = g(lambda o, t: o.kp2d[t])
        self.conf = g(lambda o, t: o.conf[t])
        mask = []
        for s, _ in rows:
            d = decisions[s]["used"]
            mask.append(joint_weights(lower_body_off=not obs_list[s].lower_body, one_handed=d).numpy())
        self.mask = torch.as_tensor(np.stack(mask), dtype=dtype)
        cams = [obs_list[s].camera for s, _ in rows]
        self.R = torch.as_tensor(np.stack([np.asarray(c.R) for c in cams]), dtype=dtype)
        self.t = torch.as_tensor(np.stack([np.asarray(c.t) for c in cams]), dtype=dtype)
        self.f = torch.as_tensor([[c.fx, c.fy] for c in cams], dtype=dtype)
        self.c = torch.as_tensor([[c.cx, c.cy] for c in cams], dtype=dtype)
        self.H = torch.as_tensor([float(c.height) for c in cams], dtype=dtype)
        self.betas = g(lambda o, t: o.init["betas"])
        self.orient = g(lambda o, t: o.init["global_orient"][t])
        self.transl = g(lambda o, t: o.init["transl"][t])
        self.body_target = g(lambda o, t: o.init["body_pose"][t])
        tgt = {}
        for side in ("left", "right"):
            key = f"{side}_hand_pose"
            if method.hand_target == "hamer":
                tgt[side] = g(lambda o, t, side=side, key=key: (o.hands[side][t] if o.hands is not None else o.init[key][t]))
            else:
                tgt[side] = g(lambda o, t, key=key: o.init[key][t])
        self.hand_target = tgt
        self.relaxed = {s: relaxed[s].to(dtype).expand(B, 15, 3) for s in relaxed}
        # hand_free "dominant": in one-handed signs the other hand's variables stay at their start
        self.hand_frozen = {side: torch.as_tensor([method.hand_free == "dominant" and decisions[s]["used"] not in (None, side)
                                                   for s, _ in rows]) for side in ("left", "right")}
        self.problem = None       # (B,) long: the LBFGS problem of each element (None: each its own)
        self.temporal_ref = None  # (B, 21, 3) fixed reference body pose of each element's temporal term
        self.prev_index = None    # (B,) long: row of the element's previous frame in this batch, -1: none


# ----------------------------------------------------------------------------------- the fit
class _Fitter:
    def __init__(self, method: Method, body_model, priors: dict, progress: bool):
        self.m = method
        self.model = body_model
        self.priors = priors
        self.progress = progress
        self.dtype = body_model.v_template.dtype
        self.fb, self.fh = body_frames(body_model), hand_frames(body_model)
        self.body_limits, self.hand_limits = load_body_limits(), load_hand_limits()
        self.relaxed = _relaxed_hands(body_model)
        body, hands, face = _coco_groups()
        self.groups = {k: torch.as_tensor(v) for k, v in (("body", body), ("hands", hands), ("face", face))}
        self.pen = None
        if any(s["collision"] > 0 for s in method.stages):
            self.pen = PenetrationTerm(body_model, max_pairs=method.penetration["max_pairs"])
        self._detected: dict = {}  # (sign, frame) -> (its variables, its pairs) at its last detection (_detect)
        self.detections = {"run": 0, "reused": 0}  # element detections run / reused (_detect)
        self.faces = torch.as_tensor(np.asarray(body_model.faces_np, np.int64))

    # -- variables ---------------------------------------------------------------------------
    def init_vars(self, b: _Batch, previous: dict | None) -> dict:
        m, B = self.m, len(b.rows)
        free = set(m.free)
        v = {}
        if previous is not None:
            v = {k: x.detach().clone() for k, x in previous.items()}
        else:
            bp, hp = self.priors["body"], self.priors["hand"]
            if bp is not None:
                v["body"] = (bp.encode(b.body_target).mean.detach() if m.latent_init == "encode"
                             else torch.zeros(B, bp.latent_dim, dtype=self.dtype))
            else:
                v["body"] = b.body_target.clone() if m.latent_init == "encode" else torch.zeros(B, 21, 3, dtype=self.dtype)
            for side in ("left", "right"):
                if hp is not None:
                    v[side] = (hp.encode_hand(b.hand_target[side], side).mean.detach() if m.latent_init == "encode"
                               else torch.zeros(B, hp.latent_dim, dtype=self.dtype))
                else:
                    v[side] = (b.hand_target[side].clone() if m.latent_init == "encode" else b.relaxed[side].clone())
            v["global_orient"], v["transl"], v["betas"] = b.orient.clone(), b.transl.clone(), b.betas.clone()
        for k, x in v.items():
            x.requires_grad_(k in free or (k in ("left", "right") and "hands" in free) or (k == "body" and "body" in free))
        return v

    def decode(self, v: dict) -> dict:
        """The variables -> the model's parameters: ``global_orient``, ``transl``, ``betas``, the
        poses ``body_pose (B, 21, 3)``, ``left_hand_pose`` / ``right_hand_pose (B, 15, 3)``
        (axis-angle, for the init and temporal terms and the results) and ``rotmats``, the same
        poses as rotation matrices ``{name: (B, J, 3, 3)}`` (for the body layer and the
        bio-mechanical terms).

        A prior's decoder gives matrices: all of them are converted to axis-angle in one call, and
        the layer and the angles use the matrices themselves (converting them to axis-angle and
        back, per part and per use, was a fifth of a DexAvatar evaluation's forward). The hands
        share one pass of the hand prior's network. Poses without a prior are axis-angle variables,
        converted to matrices once here."""
        bp, hp = self.priors["body"], self.priors["hand"]
        out = {"global_orient": v["global_orient"], "transl": v["transl"], "betas": v["betas"]}
        R = {}
        if bp is not None:
            R["body_pose"] = bp.decode(v["body"], rotvec=False)["rotmat"]
        if hp is not None:
            h = hp.decode_hands(v["left"], v["right"])
            R["left_hand_pose"], R["right_hand_pose"] = h["left"], h["right"]
        if R:
            aa = roma.rotmat_to_rotvec(torch.cat([r.reshape(-1, 3, 3) for r in R.values()]))
            for k, part in zip(R, aa.split([r.shape[0] * r.shape[1] for r in R.values()])):
                out[k] = part.reshape(*R[k].shape[:2], 3)
        free = {"body_pose": v["body"]} if bp is None else {}
        if hp is None:
            free.update(left_hand_pose=v["left"], right_hand_pose=v["right"])
        for k, x in free.items():
            out[k], R[k] = x, roma.rotvec_to_rotmat(x)
        out["rotmats"] = R
        return out

    # -- loss ------------------------------------------------------------------------------
    def terms(self, v: dict, b: _Batch, w: dict, pairs=None) -> tuple[dict, dict]:
        m = self.m
        p = self.decode(v)
        out = self.model(global_orient=p["global_orient"], betas=p["betas"], transl=p["transl"], rotmats=p["rotmats"],
                         vertices=pairs[0] if pairs is not None else False)
        uv = _project(out.keypoints, b.R, b.t, b.f, b.c)
        proj, valid = select(uv, COCO_WHOLEBODY)
        gamma = (w["body_joints"] * self.groups["body"] + w["hand_joints"] * self.groups["hands"]
                 + w["face_joints"] * self.groups["face"]).to(self.dtype)
        gamma = gamma * torch.as_tensor(valid, dtype=self.dtype) * b.mask
        wj = gamma * b.conf
        active = wj != 0
        res = torch.where(active[..., None], proj - b.kp, torch.zeros_like(proj))
        scale = w["data"] * 1000.0 / b.H
        T = {}
        T["data"] = scale ** 2 * (wj ** 2 * gmof(res, m.sigma_px).sum(-1)).sum(-1)
        bp_ = p["body_pose"]
        T["init"] = (w["init_body_core"] * (bp_[:, :_CORE] - b.body_target[:, :_CORE]).abs().flatten(1).sum(-1)
                     + w["init_body_rest"] * (bp_[:, _CORE:] - b.body_target[:, _CORE:]).abs().flatten(1).sum(-1)
                     + w["init_lhand"] * self._hand_init(p["left_hand_pose"] - b.hand_target["left"])
                     + w["init_rhand"] * self._hand_init(p["right_hand_pose"] - b.hand_target["right"]))
        if self.priors["body"] is not None:
            T["body_prior"] = w["body_prior"] ** 2 * v["body"].square().sum(-1)
        else:
            T["body_prior"] = w["body_prior"] ** 2 * v["body"].square().flatten(1).sum(-1)
        if self.priors["hand"] is not None:
            T["hand_prior"] = w["hand_prior"] ** 2 * (v["left"].square().sum(-1) + v["right"].square().sum(-1))
        else:
            T["hand_prior"] = w["hand_prior"] ** 2 * sum((v[s] - b.relaxed[s]).square().flatten(1).sum(-1)
                                                         for s in ("left", "right"))
        zero = bp_.new_zeros(bp_.shape[0])
        if w["temporal"] > 0 and b.temporal_ref is not None:
            ref = b.temporal_ref
            if b.prev_index is not None:  # sequence schedule: the previous frame of the same batch, live
                inside = (b.prev_index >= 0)[:, None, None]
                ref = torch.where(inside, bp_[b.prev_index.clamp(min=0)], ref)
            T["temporal"] = w["temporal"] * temporal_loss(bp_, ref, sigma=100.0)
        else:
            T["temporal"] = zero
        R = p["rotmats"]
        T["body_biomech"] = (w["body_biomech"] * body_biomech_loss(None, self.fb, self.body_limits, mode=m.biomech_mode,
                                                                   rotmat=R["body_pose"])
                             if w["body_biomech"] > 0 else zero)
        T["hand_biomech"] = (w["hand_biomech"] * hands_biomech_loss(None, None, self.fh, self.hand_limits,
                                                                    mode=m.biomech_mode,
                                                                    rotmats=(R["left_hand_pose"], R["right_hand_pose"]))
                             if w["hand_biomech"] > 0 else zero)
        T["shape"] = (w["shape"] ** 2 * v["betas"].square().sum(-1)) if "betas" in m.free else zero
        if pairs is not None:
            unit = float(m.penetration["unit_m"])
            T["collision"] = w["collision"] * penetration_loss(out.vertices, None, pairs[1]) / unit ** 2
        else:
            T["collision"] = zero
        T["total"] = sum(T[k] for k in FIT_TERMS if k != "total")
        return T, p

    def _hand_init(self, r: torch.Tensor) -> torch.Tensor:
        """Init supervision of one hand: ``(B, 15, 3)`` pose residual -> ``(B,)``; L1, or
        Geman-McClure per coordinate when the preset's ``hand_init_sigma`` is > 0."""
        sigma = float(self.m.hand_init_sigma)
        return (gmof(r, sigma) if sigma > 0 else r.abs()).flatten(1).sum(-1)

    # -- camera / orientation initialisation ------------------------------------------------
    def _torso_keypoints(self, v: dict, pts: torch.Tensor):
        """Model keypoints ``(B, P, 3)`` (world) of the COCO points ``pts`` for the variables ``v``."""
        p = self.decode(v)
        out = self.model(global_orient=p["global_orient"], betas=p["betas"], transl=p["transl"], rotmats=p["rotmats"])
        kp, valid = select(out.keypoints, COCO_WHOLEBODY)
        if not bool(np.all(valid[pts.numpy()])):
            raise ValueError(f"camera_init.points {pts.tolist()}: the model provides no keypoint for "
                             f"{pts[~torch.as_tensor(valid[pts.numpy()])].tolist()}; use body points (COCO 0-22)")
        return kp[:, pts]

    def camera_init(self, b: _Batch, v: dict, history: list, flags: list) -> None:
        """SMPLify-X's camera initialisation, for a fixed camera: global orientation and
        translation of the body fitted to the torso keypoints (``camera_init.points``, default
        shoulders and hips; points below ``min_conf`` are dropped, so upper-body footage uses the
        shoulders) before the pose stages, the pose held at its start.

        1. Depth by similar triangles: for every pair of usable torso points, ``z = f L / l``
           (``L`` the model segment's length in the camera's image plane, ``l`` the detected
           one, pixels); the median over pairs. The body is then moved so that the torso centre
           sits at that depth on the ray through the detected torso centre.
        2. LBFGS over ``global_orient`` and ``transl`` on the torso points (Geman-McClure, the
           detections' confidences) plus ``depth_weight`` x (depth change)² (SMPLify-X's depth
           term, metres). Elements with fewer than 2 usable points keep the regressor's values.
        """
        ci = self.m.camera_init
        pts = torch.as_tensor([int(i) for i in ci["points"]], dtype=torch.long)
        # confidences alone: the torso is seen whatever the fit's masks (lower body off, the
        # non-dominant arm of one-handed signs) do to the pose stages
        conf = b.conf[:, pts].clone()
        conf[~(conf > float(ci["min_conf"]))] = 0.0
        kp2 = b.kp[:, pts]
        conf[~torch.isfinite(kp2).all(-1)] = 0.0
        kp2 = torch.nan_to_num(kp2)
        ok = (conf > 0).sum(-1) >= 2  # (B,)
        if not bool(ok.any()):
            return
        orient, transl = v["global_orient"], v["transl"]
        f = b.f.mean(-1)  # (B,)
        with torch.no_grad():
            X = torch.einsum("bij,bpj->bpi", b.R, self._torso_keypoints(v, pts)) + b.t[:, None]  # camera coords
            P = len(pts)
            ii, jj = torch.triu_indices(P, P, 1)
            L = (X[:, ii, :2] - X[:, jj, :2]).norm(dim=-1)                    # (B, E) metres
            l = (kp2[:, ii] - kp2[:, jj]).norm(dim=-1)                         # (B, E) pixels
            use = (conf[:, ii] > 0) & (conf[:, jj] > 0) & (l > 1.0)
            z = torch.where(use, f[:, None] * L / l.clamp(min=1e-6), torch.full_like(L, float("nan")))
            z = torch.nanmedian(z, dim=-1).values                             # (B,)
            good = ok & torch.isfinite(z) & (z > 0)
            wsum = conf.sum(-1, keepdim=True).clamp(min=1e-9)
            c2 = (conf[..., None] * kp2).sum(1) / wsum                         # detected torso centre, pixels
            c3 = (conf[..., None] * X).sum(1) / wsum                           # model torso centre, camera coords
            ray = torch.cat([(c2 - b.c) / b.f, torch.ones_like(z)[:, None]], -1)
            target = ray * torch.where(good, z, c3[:, 2])[:, None]
            shift = torch.einsum("bji,bj->bi", b.R, target - c3)              # R^T (target - c3): world
            transl[good] += shift[good]
            guess = transl.detach().clone()
        orient.requires_grad_(True)
        transl.requires_grad_(True)
        opt = BatchedLBFGS([orient, transl], lr=self.m.lbfgs["lr"], max_iter=int(ci["iterations"]),
                           tolerance_grad=self.m.lbfgs["tolerance_grad"],
                           tolerance_change=self.m.lbfgs["tolerance_change"],
                           history_size=int(self.m.lbfgs["history_size"]))
        gate = good.to(self.dtype)
        scale = 1000.0 / b.H
        state = {"evals": 0}
        zeros = torch.zeros(len(b.rows), len(FIT_TERMS), dtype=self.dtype)

        def closure():
            opt.zero_grad()
            X = torch.einsum("bij,bpj->bpi", b.R, self._torso_keypoints(v, pts)) + b.t[:, None]
            uv = X[..., :2] / X[..., 2:3].clamp(min=1e-3) * b.f[:, None] + b.c[:, None]
            data = scale ** 2 * (conf ** 2 * gmof(uv - kp2, self.m.sigma_px).sum(-1)).sum(-1)
            depth = float(ci["depth_weight"]) * torch.einsum("bij,bj->bi", b.R, transl - guess)[:, 2].square()
            total = gate * (data + depth)
            loss = total.sum()
            loss.backward()
            for x in (orient, transl):
                if x.grad is not None:
                    x.grad.copy_(torch.nan_to_num(x.grad, nan=0.0, posinf=0.0, neginf=0.0))
            rec = zeros.clone()
            rec[:, FIT_TERMS.index("total")] = total.detach()
            rec[:, FIT_TERMS.index("data")] = (gate * data).detach()
            history.append((-1, state["evals"], rec.numpy(), opt.live.numpy().copy()))
            state["evals"] += 1
            return total.detach()

        snapshot = {k: v[k].detach().clone() for k in ("global_orient", "transl")}
        try:
            opt.step(closure)
        except (RuntimeError, ValueError):
            with torch.no_grad():
                for k in snapshot:
                    v[k].copy_(snapshot[k])
            for i in range(len(b.rows)):
                flags[i].add("optimizer_error")
        free = set(self.m.free)
        with torch.no_grad():
            for i in range(len(b.rows)):
                if not (torch.isfinite(orient[i]).all() and torch.isfinite(transl[i]).all()):
                    orient[i], transl[i] = snapshot["global_orient"][i], snapshot["transl"][i]
                    flags[i].add("reset_nonfinite")
        orient.requires_grad_("global_orient" in free)
        transl.requires_grad_("transl" in free)

    def _snap(self, v: dict) -> dict:
        with torch.no_grad():
            p = self.decode(v)
        return {k: p[k].detach().clone() for k in (*_PARAM_KEYS, "betas")}

    # -- one batch through every stage -----------------------------------------------------
    def run(self, b: _Batch, v: dict, history: list, flags: list, bar=None, snaps: list | None = None) -> dict:
        """Every stage on one batch; ``snaps`` (a list) receives ``(name, decoded params)`` at the
        start, after the camera initialisation (when the preset has one) and after every stage."""
        m = self.m
        if snaps is not None:
            snaps.append(("start", self._snap(v)))
        if m.camera_init["enabled"]:
            self.camera_init(b, v, history, flags)
            if snaps is not None:
                snaps.append(("camera", self._snap(v)))
        params = [x for x in v.values() if x.requires_grad]
        B = len(b.rows)
        for si, w in enumerate(m.stages):
            if not params:
                break
            snapshot = {k: x.detach().clone() for k, x in v.items()}
            use_pen = self.pen is not None and w["collision"] > 0
            state = {"evals": 0, "pairs": None}
            opt = self._optimizer(params, b)

            def closure():
                opt.zero_grad()
                pairs = None
                if use_pen:
                    # every refresh-th evaluation, the first included; "nothing collides" (pairs None)
                    # is kept until the next refresh like any other result (re-detecting at every
                    # evaluation then cost a full-mesh forward each: fit-video's clips rarely collide);
                    # an element still at the variables of its last detection reuses it (_detect)
                    if state["evals"] % int(m.penetration["refresh"]) == 0:
                        with torch.no_grad():
                            state["pairs"] = self._local_pairs(self._detect(v, b))
                    pairs = state["pairs"]
                T, _ = self.terms(v, b, w, pairs)
                total = T["total"]
                finite = torch.isfinite(total)
                loss = torch.where(finite, total, torch.zeros_like(total)).sum()
                if loss.requires_grad:
                    loss.backward()
                bad = ~finite
                for side in ("left", "right"):
                    x = v[side]
                    if x.grad is not None and bool(b.hand_frozen[side].any()):
                        x.grad[b.hand_frozen[side]] = 0.0
                for x in params:
                    if x.grad is not None:
                        g = torch.nan_to_num(x.grad, nan=0.0, posinf=0.0, neginf=0.0)
                        if bad.any():
                            g[bad] = 0.0
                        x.grad.copy_(g)
                if bad.any():
                    for i in torch.nonzero(bad).flatten().tolist():
                        flags[i].add("nonfinite_loss")
                live = opt.live.numpy().copy() if isinstance(opt, BatchedLBFGS) else None
                history.append((si, state["evals"], torch.stack([T[k].detach() for k in FIT_TERMS], -1).numpy().copy(),
                                live))
                state["evals"] += 1
                state["sum"] = loss
                return total.detach()  # per element (BatchedLBFGS); torch's LBFGS gets the sum

            try:
                self._steps(opt, closure, state)
            except (RuntimeError, ValueError):
                for k, x in v.items():
                    with torch.no_grad():
                        x.copy_(snapshot[k])
                for i in range(B):
                    flags[i].add("optimizer_error")
            with torch.no_grad():
                for i in range(B):
                    if not all(torch.isfinite(x[i]).all() for x in v.values()):
                        for k, x in v.items():
                            x[i] = snapshot[k][i]
                        flags[i].add("reset_nonfinite")
            if bar is not None:
                bar.set_postfix(stage=si + 1, refresh=False)
            if snaps is not None:
                snaps.append((f"stage {si + 1}", self._snap(v)))
        return v

    def _optimizer(self, params: list, b: _Batch):
        """The stage's L-BFGS: one per problem of the batch (``batched``) or torch's over the sum."""
        lb = self.m.lbfgs
        if lb.get("optimizer", "batched") == "batched":
            return BatchedLBFGS(params, groups=b.problem, lr=lb["lr"], max_iter=int(lb["iterations"]),
                                tolerance_grad=lb["tolerance_grad"], tolerance_change=lb["tolerance_change"],
                                history_size=int(lb["history_size"]))
        return torch.optim.LBFGS(params, lr=lb["lr"], max_iter=int(lb["iterations"]),
                                 tolerance_grad=lb["tolerance_grad"], tolerance_change=lb["tolerance_change"],
                                 history_size=int(lb["history_size"]), line_search_fn="strong_wolfe")

    def _steps(self, opt, closure, state: dict) -> None:
        """``lbfgs.steps`` calls of ``opt.step``, the released outer loop: stop when the loss stalls
        (per problem with :class:`BatchedLBFGS`, each problem on its own loss)."""
        tol, steps = self.m.lbfgs["tolerance_change"], int(self.m.lbfgs.get("steps", 1))
        if isinstance(opt, torch.optim.LBFGS):
            prev = None
            for _ in range(steps):
                loss = float(opt.step(lambda: (closure(), state["sum"])[1]).detach())
                if prev is not None and abs(prev - loss) <= tol * max(abs(prev), abs(loss), 1.0):
                    break
                prev = loss
            return
        going, prev_g = None, None
        for _ in range(steps):
            out = opt.step(closure, active=going)
            if prev_g is not None:
                stalled = (prev_g - out).abs() <= tol * torch.maximum(prev_g.abs(), out.abs()).clamp_min(1.0)
                going = going & ~stalled
                if not bool(going.any()):
                    break
            else:
                going = torch.isfinite(out)
            prev_g = out

    def _local_pairs(self, pairs: list) -> tuple | None:
        """Detected pairs (face ids, per element) -> the vertex subset ``(K,)`` they touch and the
        pairs' :class:`~dexavatar.fitting.collision.PairIndex` on the batch's subsets (the
        penalty then skins only these vertices, and gathers them without re-indexing at every
        evaluation). None when nothing collides anywhere in the batch."""
        nonempty = [p for p in pairs if len(p)]
        if not nonempty:
            return None
        faces = self.faces.numpy()
        used_f = np.unique(np.concatenate([p.reshape(-1) for p in nonempty]))
        ids = np.unique(faces[used_f].reshape(-1))
        local_faces = np.searchsorted(ids, faces[used_f])
        local_pairs = [np.searchsorted(used_f, p) if len(p) else np.zeros((0, 2), np.int64) for p in pairs]
        return torch.as_tensor(ids), index_pairs(local_faces, local_pairs, len(pairs), len(ids))

    def _detect(self, v: dict, b: _Batch) -> list:
        """Colliding triangle pairs ``(P, 2)`` of every batch element on the variables ``v``.

        An element whose variables are exactly those of an earlier detection (its own last one,
        or its sign's previous frame's last one, which the frame schedule warm-starts from) reuses
        that detection's pairs: the same variables give the same vertices, so the same pairs. A
        stage that ends on a refresh leaves the next stage (or frame) starting where it was last
        detected, so this skips one element detection in seven (DexAvatar, 16 signs x 6 frames of
        the quick set: 160 of 1,152) without changing a bit of the fit.
        """
        out, need = [None] * len(b.rows), []
        for i, (s, t) in enumerate(b.rows):
            for key in ((s, t), (s, t - 1)):
                hit = self._detected.get(key)
                if hit is not None and all(torch.equal(hit[0][k], x[i]) for k, x in v.items()):
                    out[i] = hit[1]
                    break
            else:
                need.append(i)
        if need:
            p = self.decode(v)
            verts = self.model(**{k: p[k] for k in ("global_orient", "transl", "betas", "rotmats")}).vertices
            for i, pairs in zip(need, self.pen.detect(verts[need])):
                out[i] = pairs
        keep = {r for s, t in b.rows for r in ((s, t), (s, t - 1))}  # only what a later call can reuse
        self._detected = {k: x for k, x in self._detected.items() if k in keep}
        for i, row in enumerate(b.rows):
            self._detected[row] = ({k: x[i].detach().clone() for k, x in v.items()}, out[i])
        self.detections["run"] += len(need)
        self.detections["reused"] += len(b.rows) - len(need)
        return out


def _init_only(obs: SignObservations, method: Method, decision: dict) -> FitResult:
    params = {k: obs.init[k].copy() for k in _PARAM_KEYS}
    params["betas"] = obs.init["betas"].copy()
    return FitResult(obs.name, method.name, params, {}, [list(f) for f in obs.input_flags()], None, decision, 0.0,
                     obs.camera)


def _batches(method: Method, n_frames: list[int]):
    """The batches of a fit in their order, each a list of ``(sign, frame)`` rows (module doc):
    windows of every sign (sequence), frame t of every sign (frame after frame), or all frames
    in chunks of ``batch_size`` (independent presets)."""
    if method.temporal and method.schedule == "sequence":
        W = int(method.window) or max(n_frames)
        cap = max(1, int(method.batch_size))
        for k in range(-(-max(n_frames) // W)):  # window k of every sign after window k-1 of all
            rows: list = []
            for s in range(len(n_frames)):
                win = [(s, t) for t in range(k * W, min((k + 1) * W, n_frames[s]))]
                if not win:
                    continue
                if rows and len(rows) + len(win) > cap:
                    yield rows
                    rows = []
                rows.extend(win)
            if rows:
                yield rows
    elif method.temporal:
        for t in range(max(n_frames)):
            yield [(s, t) for s in range(len(n_frames)) if n_frames[s] > t]
    else:
        rows = [(s, t) for s in range(len(n_frames)) for t in range(n_frames[s])]
        size = max(1, int(method.batch_size))
        for i in range(0, len(rows), size):
            yield rows[i:i + size]


def _batch_bar(method: Method, n_frames: list[int], progress: bool):
    """:func:`_batches` behind a progress bar (a batch a step; frames for frame after frame)."""
    from tqdm.auto import tqdm

    if method.temporal and method.schedule == "sequence":
        plan = list(_batches(method, n_frames))
        return tqdm(plan, total=len(plan), desc=f"fit {method.label} (windows of {int(method.window) or 'all'})",
                    unit="batch", disable=not progress)
    total = max(n_frames) if method.temporal else -(-sum(n_frames) // max(1, int(method.batch_size)))
    return tqdm(_batches(method, n_frames), total=total, desc=f"fit {method.label}",
                unit="frame" if method.temporal else "batch", disable=not progress)


class _Outputs:
    """The per-sign outputs of :func:`fit_signs`, filled batch by batch."""

    def __init__(self, obs_list: list, n_frames: list[int]):
        shapes = (("global_orient", (3,)), ("transl", (3,)), ("body_pose", (21, 3)), ("left_hand_pose", (15, 3)),
                  ("right_hand_pose", (15, 3)), ("betas", (10,)))
        self.n_frames = n_frames
        self.params = [{k: np.zeros((n, *sh), np.float32) for k, sh in shapes} for n in n_frames]
        self.latents: list[dict] = [{} for _ in obs_list]
        self.flags = [[set() for _ in range(n)] for n in n_frames]
        self.history: list[list] = [[] for _ in obs_list]
        self.seconds = np.zeros(len(obs_list))
        self.stage_params: list[list] = [[] for _ in obs_list]
        self.stage_names: list[list] = [[] for _ in obs_list]
        self.prev_vars: dict = {}  # sign -> its last fitted frame's variables (warm start)
        self.prev_pose: dict = {}  # sign -> its last fitted frame's body pose (temporal term)

    def batch(self, rows: list, obs_list: list, decisions: list, fitter: _Fitter) -> tuple[_Batch, dict | None]:
        """The constants of a batch, its temporal references and (frame after frame) its warm start."""
        method = fitter.m
        b = _Batch(rows, obs_list, decisions, method, fitter.relaxed, fitter.dtype)
        previous = None
        if method.temporal:
            ref = [self.prev_pose.get(s, obs_list[s].init["body_pose"][0]) for s, _ in rows]
            b.temporal_ref = torch.as_tensor(np.stack(ref), dtype=fitter.dtype)
        if method.temporal and method.schedule == "sequence":
            where = {row: i for i, row in enumerate(rows)}
            b.prev_index = torch.as_tensor([where.get((s, t - 1), -1) for s, t in rows], dtype=torch.long)
            b.problem = torch.as_tensor([s for s, _ in rows], dtype=torch.long)  # a sign's window: one problem
        elif method.temporal and method.warm_start and all(s in self.prev_vars for s, _ in rows):
            previous = {k: torch.stack([self.prev_vars[s][k] for s, _ in rows]) for k in self.prev_vars[rows[0][0]]}
        return b, previous

    def store(self, rows: list, v: dict, fitter: _Fitter, flags: list, snaps: list, history: list,
              seconds: float) -> None:
        """One fitted batch's parameters, latents, flags, stage snapshots and loss history."""
        with torch.no_grad():
            p = fitter.decode(v)
        for i, (s, t) in enumerate(rows):
            for k in _PARAM_KEYS:
                self.params[s][k][t] = p[k][i].detach().numpy()
            self.params[s]["betas"][t] = p["betas"][i].detach().numpy()
            for k in ("body", "left", "right"):
                if k in v and fitter.priors.get("body" if k == "body" else "hand") is not None:
                    lat = self.latents[s].setdefault(k, np.zeros((self.n_frames[s], v[k].shape[-1]), np.float32))
                    lat[t] = v[k][i].detach().numpy()
            self.flags[s][t] |= flags[i]
            if not self.stage_params[s]:
                self.stage_names[s] = [n for n, _ in snaps]
                self.stage_params[s] = [{k: np.zeros_like(self.params[s][k]) for k in self.params[s]} for _ in snaps]
            for j, (_, sp) in enumerate(snaps[:len(self.stage_params[s])]):
                for k in self.stage_params[s][j]:
                    self.stage_params[s][j][k][t] = sp[k][i].numpy()
            self.prev_vars[s] = {k: x[i].detach() for k, x in v.items()}
            self.prev_pose[s] = p["body_pose"][i].detach().numpy()
        for si, step, vals, live in history:
            for i, (s, t) in enumerate(rows):
                if live is None or live[i]:  # an evaluation of the element's own problem
                    self.history[s].append((t, si, step, *vals[i].tolist()))
        for s, _ in rows:
            self.seconds[s] += seconds / len(rows)

    def results(self, obs_list: list, method: Method, decisions: list) -> list[FitResult]:
        out = []
        for s, o in enumerate(obs_list):
            params, sp = self.params[s], self.stage_params[s]
            if "betas" not in method.free:  # shape fixed: the regressor's betas, in every stage too
                params["betas"] = o.init["betas"].copy()
                for d in sp:
                    d["betas"] = o.init["betas"].copy()
            flags = [sorted(set(fi) | set(ff)) for fi, ff in zip(o.input_flags(), self.flags[s])]
            hist = pd.DataFrame(self.history[s], columns=["frame", "stage", "step", *FIT_TERMS])
            out.append(FitResult(o.name, method.name, params, self.latents[s], flags, hist, decisions[s],
                                 float(self.seconds[s]), o.camera, sp, self.stage_names[s]))
        return out


def fit_signs(observations, method, body_model, priors: dict | None = None, progress: bool = True,
              train_if_missing: str | None = "fit") -> list[FitResult]:
    """Fit every sign of ``observations`` (a list of SignObservations) with ``method`` (a
    :class:`Method` or a preset name). ``priors``: ``{"body": .., "hand": ..}`` to reuse loaded
    priors (default: :func:`load_priors`). Returns one :class:`FitResult` per sign, in order."""
    method = load_method(method) if isinstance(method, str) else method
    obs_list = list(observations)
    if not obs_list:
        raise ValueError("fit_signs: no observations given")
    decisions = [_decide(o, method) for o in obs_list]
    if method.kind == "init_only":
        return [_init_only(o, method, d) for o, d in zip(obs_list, decisions)]
    priors = load_priors(method, body_model, train_if_missing) if priors is None else priors
    fitter = _Fitter(method, body_model, priors, progress)
    n_frames = [o.num_frames for o in obs_list]
    out = _Outputs(obs_list, n_frames)
    bar = _batch_bar(method, n_frames, progress)
    for rows in bar:
        t0 = time.perf_counter()
        b, previous = out.batch(rows, obs_list, decisions, fitter)
        v = fitter.init_vars(b, previous)
        history: list = []
        flags: list = [set() for _ in rows]
        snaps: list = []
        v = fitter.run(b, v, history, flags, bar, snaps)
        out.store(rows, v, fitter, flags, snaps, history, time.perf_counter() - t0)
    return out.results(obs_list, method, decisions)


def fit_sign(observations: SignObservations, method, body_model, **kw) -> FitResult:
    """One sign (:func:`fit_signs` with a list of one)."""
    return fit_signs([observations], method, body_model, **kw)[0]


def _params_tensors(result: FitResult, dtype) -> dict:
    T = result.num_frames
    shapes = {"global_orient": (3,), "transl": (3,), "body_pose": (21, 3), "left_hand_pose": (15, 3),
              "right_hand_pose": (15, 3)}
    p = {k: torch.as_tensor(result.params[k], dtype=dtype) if k in result.params else torch.zeros(T, *shapes[k], dtype=dtype)
         for k in _PARAM_KEYS}
    betas = np.asarray(result.params["betas"])
    p["betas"] = torch.as_tensor(np.broadcast_to(betas, (T, betas.shape[-1])).copy(), dtype=dtype)
    return p


@torch.no_grad()
def fit_vertices(result: FitResult, body_model, batch: int = 64, keypoints: bool = False):
    """The fitted meshes ``(T, V, 3)`` (and, with ``keypoints=True``, the model keypoints
    ``(T, 76, 3)``), world metres, numpy float32."""
    p = _params_tensors(result, body_model.v_template.dtype)
    verts, kps = [], []
    for i in range(0, result.num_frames, batch):
        out = body_model(**{k: x[i:i + batch] for k, x in p.items()})
        verts.append(out.vertices.numpy())
        kps.append(out.keypoints.numpy())
    v = np.concatenate(verts).astype(np.float32)
    return (v, np.concatenate(kps).astype(np.float32)) if keypoints else v


@torch.no_grad()
def reprojection_errors(result: FitResult, observations: SignObservations, body_model, min_conf: float = 0.3) -> dict:
    """Pixel distance between the fit's projected keypoints and the detections with confidence
    > ``min_conf`` (COCO-WholeBody points the model provides), for ``all``, ``body`` and ``hands``:
    per frame (``(T,)`` arrays, NaN where a frame has no such point) and ``mean_<group>`` over
    every point of the sign. Only points the fit sees count: the lower body (COCO 11-22) only
    where ``observations.lower_body`` (an upper-body fit gives it no weight)."""
    _, kp = fit_vertices(result, body_model, keypoints=True)
    uv, valid = select(project(kp.astype(np.float64), observations.camera), COCO_WHOLEBODY)
    err = np.linalg.norm(uv - observations.kp2d, axis=-1)
    seen = valid.copy()
    if not observations.lower_body:
        seen[list(COCO_LOWER_BODY)] = False
    ok = (observations.conf > min_conf) & seen[None]
    out = {}
    for name, sl in (("all", slice(0, 133)), ("body", slice(0, 23)), ("hands", slice(91, 133))):
        e, m = err[:, sl], ok[:, sl]
        n = m.sum(1)
        out[name] = np.where(n > 0, (e * m).sum(1) / np.maximum(n, 1), np.nan)
        out[f"mean_{name}"] = float(e[m].mean()) if m.any() else float("nan")
    return out


def reprojection_error(result: FitResult, observations: SignObservations, body_model, min_conf: float = 0.3) -> dict:
    """The sign's mean pixel errors ``{"all", "body", "hands"}`` (:func:`reprojection_errors`)."""
    e = reprojection_errors(result, observations, body_model, min_conf)
    return {k: e[f"mean_{k}"] for k in ("all", "body", "hands")}
