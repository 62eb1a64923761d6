"""Footage as people film it: the synthetic signers rendered in the framings of users' own clips.

The evaluation set is framed like the SGNify crops (the whole upper body, the arms in view). Users
film themselves differently, and those framings are where a fit fails, so this module renders the
same synthetic signers, with their ground truth, the way a laptop webcam or a phone sees them:

===========  ==========  ================================================================
framing      image       what is in view
===========  ==========  ================================================================
``webcam``   640 x 480   head and shoulders; the elbows below the lower edge (a laptop lid)
``selfie``   540 x 720   a phone at arm's length held low, looking up: the elbows at the lower edge
``upper``    640 x 480   pelvis to above the head, the arms in view (the evaluation set's framing: the control)
``whole``    540 x 960   a whole-body standing photo (portrait)
===========  ==========  ================================================================

Each clip follows a sign script (:data:`SCRIPTS`): the dominant hand travels between signer-space
locations (:mod:`~dexavatar.synthetic.signing_space`: the chin, the cheek, the forehead, the
chest) with the elbow strongly bent, the other hand at rest (and so out of view in the close
framings), or both hands together; ``fast`` scripts move twice as fast and are rendered with
motion blur (sub-frame renders averaged). The motion, the IK and the range-of-motion repair are
the body corpus's own (:mod:`~dexavatar.synthetic.body_corpus`), so the signers sign as the
corpora and the evaluation set do.

Cameras (:func:`footage_camera`) are placed from the signer's rest joints: a framing names its
image size, its vertical field of view, where it looks, the direction it looks from, and where
the top of the head lands in the image; the distance follows. The focal length differs from the
one the video fit assumes (``max(W, H)``, :func:`dexavatar.video.initialise.default_focal`), as
a user's camera does.

Conventions: world frame of the body model (x = the body's left, y = up, z = forward), metres;
frames (T, H, W, 3) uint8; meshes (T, V, 3).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from dexavatar.anatomy import body_frames, hand_angles_to_pose, hand_frames
from dexavatar.camera import PinholeCamera, focal_from_fov, look_at, project
from dexavatar.render import render_mesh
from dexavatar.synthetic.body_corpus import _fit_swivels, _repair_swivels, _sway_keys
from dexavatar.synthetic.common import keyframe_trajectory
from dexavatar.synthetic.handshapes import handshape_angles
from dexavatar.synthetic.signing_space import arm_poses, local_to_body_pose, rest_joints, signer_location

__all__ = ["Framing", "FRAMINGS", "SignScript", "SCRIPTS", "FootageClip", "footage_camera", "footage_motion",
           "render_footage", "footage_clips"]


@dataclass(frozen=True)
class Framing:
    """How a camera sees the signer: image ``size`` (W, H), vertical field of view ``fov_deg``,
    the rest-pose point it looks at (``target``: joint index and an offset, metres), the direction
    from that point to the camera (``view``, world; normalised), and ``head_top`` the image row
    (a share of the height from the top) where the top of the head lands at rest."""

    name: str
    size: tuple[int, int]
    fov_deg: float
    target: tuple[int, tuple[float, float, float]]
    view: tuple[float, float, float]
    head_top: float
    blurb: str


#: The framings of the footage benchmark (module doc). Joint 9 = spine3, 12 = neck, 0 = pelvis.
FRAMINGS: dict[str, Framing] = {
    "webcam": Framing("webcam", (640, 480), 45.0, (12, (0.0, 0.0, 0.0)), (0.0, 0.05, 1.0), 0.05,
                      "laptop webcam: head and shoulders, the elbows out of view"),
    "selfie": Framing("selfie", (540, 720), 62.0, (12, (0.0, -0.10, 0.0)), (0.0, -0.30, 1.0), 0.05,
                      "phone selfie: camera low and close, the elbows at the lower edge"),
    "upper": Framing("upper", (640, 480), 45.0, (9, (0.0, 0.04, 0.0)), (0.0, 0.0, 1.0), 0.06,
                     "whole upper body, the arms in view (the evaluation set's framing; the control)"),
    "whole": Framing("whole", (540, 960), 50.0, (0, (0.0, -0.05, 0.0)), (0.0, 0.0, 1.0), 0.04,
                     "whole-body standing photo"),
}


@dataclass(frozen=True)
class SignScript:
    """A sign to perform: the dominant hand's ``holds`` (signer-space locations), the other hand's
    (``None``: at rest, out of view in the close framings; ``"mirror"``: the same locations,
    mirrored), the handshapes, a ``speed`` factor (2 = twice as fast) and ``blur`` (sub-frame
    renders averaged per frame, 1 = none)."""

    name: str
    holds: tuple[str, ...]
    other: str | None = None
    shape: str = "B"
    other_shape: str = "relaxed"
    speed: float = 1.0
    blur: int = 1
    blurb: str = ""


#: The sign scripts of the benchmark: the hand at the face with the elbow bent, both hands in
#: front of the chest, and a fast, blurred movement between the face and the chest.
SCRIPTS: dict[str, SignScript] = {
    "face": SignScript("face", ("chin", "cheek", "forehead", "chin", "chest"), None, "B",
                       blurb="one hand to the chin, cheek, forehead and chest; the other at rest"),
    "two_hands": SignScript("two_hands", ("chest", "neutral_22", "forehead", "chest_centre"), "mirror", "5", "5",
                            blurb="both hands in front of the chest and at the forehead"),
    "fast": SignScript("fast", ("forehead", "chest", "chin", "neutral_21", "cheek"), None, "point", speed=2.0,
                       blur=4, blurb="fast movements between the face and the chest, motion blur"),
}

_HOLD_S, _MOVE_S = 0.16, 0.36  # seconds at a location and between two, at speed 1


@dataclass
class FootageClip:
    """One rendered clip with its ground truth.

    ``frames`` (T, H, W, 3) uint8; ``camera`` the rendering camera (world -> image);
    ``vertices`` (T, V, 3) and ``keypoints`` (T, K, 3) world, metres; ``uv`` (T, K, 2) the
    keypoints' pixels; ``params`` the SMPL-X parameters (``betas`` (10,), ``global_orient`` /
    ``transl`` (T, 3), ``body_pose`` (T, 21, 3), hand poses (T, 15, 3)); ``one_handed`` and
    ``dominant`` as the evaluation protocol needs them; ``locations`` (T,) the dominant hand's
    location name while holding one (else "")."""

    name: str
    framing: str
    script: str
    frames: np.ndarray
    fps: float
    camera: PinholeCamera
    vertices: np.ndarray
    keypoints: np.ndarray
    uv: np.ndarray
    params: dict
    one_handed: bool
    dominant: str
    locations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=object))

    @property
    def num_frames(self) -> int:
        return int(self.vertices.shape[0])


# ----------------------------------------------------------------------------------- cameras
def footage_camera(framing: Framing | str, rest_keypoints: np.ndarray, rest_vertices: np.ndarray) -> PinholeCamera:
    """The camera of ``framing`` for a signer whose rest pose has ``rest_keypoints`` (K, 3) (the
    layer's keypoints, SMPL-X joints first) and ``rest_vertices`` (V, 3), world metres.

    The camera looks at the framing's target from its view direction; its distance is chosen
    (bisection) so that the top of the head lands ``head_top`` of the image height below the top.
    """
    fr = FRAMINGS[framing] if isinstance(framing, str) else framing
    W, H = fr.size
    f = focal_from_fov(H, fr.fov_deg)
    joint, offset = fr.target
    target = np.asarray(rest_keypoints[joint], np.float64) + np.asarray(offset)
    view = np.asarray(fr.view, np.float64)
    view = view / np.linalg.norm(view)
    top = rest_vertices[np.argmax(rest_vertices[:, 1])].astype(np.float64)
    lo, hi = 0.15, 20.0
    for _ in range(60):  # the head's top moves down the image as the camera moves away
        d = 0.5 * (lo + hi)
        cam = look_at(target + d * view, target, W, H, f)
        v = float(project(top[None], cam)[0, 1])
        if v < fr.head_top * H:
            lo = d
        else:
            hi = d
    return look_at(target + hi * view, target, W, H, f)


# ------------------------------------------------------------------------------------ motion
def footage_motion(body_model, script: SignScript | str, dominant: str = "right", betas=None, fps: float = 25.0,
                   seed: int = 0) -> dict:
    """The clean signing motion of ``script`` for one signer (the body corpus's IK and
    range-of-motion repair); returns ``{"body_pose" (T, 21, 3), "left_hand_pose",
    "right_hand_pose" (T, 15, 3), "betas" (10,), "locations" (T,) str}`` float64 arrays."""
    sc = SCRIPTS[script] if isinstance(script, str) else script
    rng = np.random.default_rng([int(seed), 29])
    betas = np.zeros(10) if betas is None else np.asarray(betas, np.float64).reshape(-1)
    J0 = rest_joints(body_model, betas[None])[0]
    fb, fh = body_frames(body_model), hand_frames(body_model)
    other = "left" if dominant == "right" else "right"
    sides = (dominant, other)

    def frames(seconds):
        return max(1, int(round(seconds / sc.speed * fps)))

    def hand(shape):
        return handshape_angles(shape) + rng.uniform(-2.0, 2.0, (15, 3)) * np.array([0.3, 1.0, 1.0])

    def rest(side):
        return {"target": signer_location(J0, "rest", side, rng.uniform(-0.01, 0.01, 3)), "swivel": 0.0,
                "pron": 0.0, "wrist": np.zeros(3), "hand": hand("relaxed")}

    keys, names = [{s: rest(s) for s in sides}], [""]
    for loc in sc.holds:
        jit = rng.uniform(-0.015, 0.015, 3)
        key = {dominant: {"target": signer_location(J0, loc, dominant, jit), "swivel": rng.uniform(-10, 10),
                          "pron": rng.uniform(-20, 40), "wrist": rng.uniform(-1, 1, 3) * np.array([15, 10, 20]),
                          "hand": hand(sc.shape)}}
        if sc.other == "mirror":
            key[other] = {"target": signer_location(J0, loc, other, jit), "swivel": key[dominant]["swivel"],
                          "pron": key[dominant]["pron"], "wrist": key[dominant]["wrist"], "hand": hand(sc.other_shape)}
        else:
            key[other] = rest(other)
        keys.append(key)
        names.append(loc)
    holds = [frames(0.2)] + [frames(_HOLD_S)] * len(sc.holds)
    moves = [frames(_MOVE_S)] * len(sc.holds)
    _fit_swivels(J0, keys, sides, fb)

    def stack(name, side):
        return np.stack([np.asarray(k[side][name], dtype=np.float64) for k in keys])

    traj = {s: {n: keyframe_trajectory(stack(n, s), holds, moves) for n in ("target", "swivel", "pron", "wrist", "hand")}
            for s in sides}
    T = len(traj[dominant]["target"])
    sway = _sway_keys(rng, T, fps) * 0.5
    Fw = {"left": fb.rotations[4].double().numpy(), "right": fb.rotations[5].double().numpy()}

    def pose_with(swivels):
        return arm_poses(J0, sway, {s: traj[s]["target"] for s in sides}, swivels,
                         {s: traj[s]["pron"] for s in sides}, {s: traj[s]["wrist"] for s in sides}, Fw, dominant)

    swivels = {s: traj[s]["swivel"] for s in sides}
    arms = pose_with(swivels)
    for _ in range(2):  # transitions between compliant keys can leave the bounds: bend them back
        swivels, changed = _repair_swivels(arms, swivels, J0, sway, traj, sides, fb, Fw, fps)
        if not changed:
            break
        arms = pose_with(swivels)
    hands = {s: hand_angles_to_pose(torch.as_tensor(traj[s]["hand"]), s, fh).double().numpy() for s in sides}
    loc = np.full(T, "", dtype=object)
    t = 0
    for k, h in enumerate(holds):
        loc[t:t + h] = names[k]
        t += h + (moves[k] if k < len(moves) else 0)
    return {"body_pose": local_to_body_pose(arms.local), "left_hand_pose": hands["left"],
            "right_hand_pose": hands["right"], "betas": betas, "locations": loc}


# --------------------------------------------------------------------------------- rendering
def render_footage(body_model, framing: Framing | str, script: SignScript | str, dominant: str = "right",
                   betas=None, fps: float = 25.0, max_frames: int | None = None, seed: int = 0,
                   background=(96, 104, 112), progress: bool = False) -> FootageClip:
    """Render one clip of ``script`` in ``framing`` (module doc) with its ground truth.

    ``max_frames`` keeps the clip's first frames (None: all, about 2 s at speed 1). Motion blur
    (``script.blur`` > 1) averages that many renders spread over the frame interval.
    """
    from tqdm.auto import tqdm

    fr = FRAMINGS[framing] if isinstance(framing, str) else framing
    sc = SCRIPTS[script] if isinstance(script, str) else script
    motion = footage_motion(body_model, sc, dominant, betas, fps, seed)
    T = len(motion["body_pose"]) if max_frames is None else min(int(max_frames), len(motion["body_pose"]))
    dtype = body_model.v_template.dtype
    betas_t = torch.as_tensor(np.tile(motion["betas"], (T, 1)), dtype=dtype)
    pose = {k: torch.as_tensor(motion[k][:T], dtype=dtype) for k in ("body_pose", "left_hand_pose", "right_hand_pose")}
    with torch.no_grad():
        rest = body_model(betas=betas_t[:1])
        out = body_model(betas=betas_t, **pose)
    verts = out.vertices.double().numpy()
    kp = out.keypoints.double().numpy()
    camera = footage_camera(fr, rest.keypoints[0].double().numpy(), rest.vertices[0].double().numpy())
    faces = body_model.faces_np
    blur = max(1, int(sc.blur))
    images = []
    for t in tqdm(range(T), desc=f"render {fr.name}/{sc.name}", disable=not progress):
        nxt = verts[min(t + 1, T - 1)]
        acc = np.zeros((fr.size[1], fr.size[0], 3), np.float64)
        for s in np.linspace(-0.5, 0.5, blur) if blur > 1 else (0.0,):
            v = verts[t] + max(s, 0.0) * (nxt - verts[t]) + min(s, 0.0) * (verts[t] - verts[max(t - 1, 0)])
            acc += render_mesh(v, faces, camera, background=background)[..., :3]
        images.append(np.clip(np.round(acc / (blur if blur > 1 else 1)), 0, 255).astype(np.uint8))
    zeros = np.zeros((T, 3), np.float32)
    params = {"betas": motion["betas"].astype(np.float32), "global_orient": zeros, "transl": zeros.copy(),
              **{k: v.numpy().astype(np.float32) for k, v in pose.items()}}
    return FootageClip(f"{fr.name}_{sc.name}", fr.name, sc.name, np.stack(images), float(fps), camera,
                       verts.astype(np.float32), kp.astype(np.float32), project(kp, camera).astype(np.float32),
                       params, one_handed=sc.other != "mirror", dominant=dominant,
                       locations=motion["locations"][:T])


def footage_clips(body_model, framings=tuple(FRAMINGS), scripts=tuple(SCRIPTS), max_frames: int | None = None,
                  seed: int = 0, betas_std: float = 0.8, progress: bool = False):
    """Yield every (framing, script) clip; each script has its own signer (shape drawn with
    ``betas_std`` from ``seed`` and the script's place in :data:`SCRIPTS`, so a clip is the same
    whichever other scripts are asked for; ``fast`` signed with the left hand), the same across
    framings."""
    for sc in scripts:
        i = list(SCRIPTS).index(sc)
        rng = np.random.default_rng([int(seed), 30, i])
        betas = rng.normal(0.0, betas_std, 10)
        betas[2:] *= 0.5
        dominant = "left" if SCRIPTS[sc].name == "fast" else "right"
        for fr in framings:
            yield render_footage(body_model, fr, sc, dominant=dominant, betas=betas, max_frames=max_frames,
                                 seed=seed + i, progress=progress)
