"""Hands that MediaPipe Holistic misses: MediaPipe Hands on the frame and on a wrist crop, then short gaps bridged.

Holistic finds a hand only from a region its pose model proposes; on real footage it loses the
signing hand on blurred frames and where the hand moves fast (on real phone and ASL clips, a fifth
to over half of the signing hand's frames). :func:`recover_hands` works on the frames and sides
where Holistic returned no hand:

1. **Full frame**: MediaPipe Hands (palm detector + hand landmarks, ``static_image_mode``,
   two hands, ``model_complexity=1``, bundled in the wheel) on the whole frame.
2. **Wrist crop**: where the side is still missing and the wrist is in view, Hands again on a
   square crop around where the hand should be, upscaled to :data:`CROP_SIZE` pixels (the palm
   detector works on a 192x192 input, so a small hand in a full frame is a few pixels to it).
   The crop's centre is the hand the body pose predicts (the mean of Holistic's pose wrist,
   index, pinky and thumb points), moved by the wrist's motion from the nearest frame where the
   hand was found when that frame is within :data:`MAX_BRIDGE_GAP` frames; its side is
   :data:`CROP_SCALE` times the hand's size (the found hand's extent, else the forearm length).
3. **Assignment** of each detected hand to the left or right wrist: the hand's wrist landmark
   must lie within :data:`ASSIGN_RADIUS` hand sizes of that side's predicted wrist and nearer to it
   than to the other wrist; a hand over the hand Holistic already found for the other side is
   skipped. When both wrists are about as near (ratio over 0.7), MediaPipe's handedness decides
   where its score is over 0.8; MediaPipe Hands labels handedness "assuming the input image is
   mirrored" (MediaPipe Hands documentation, ``multi_handedness``), so on an unmirrored video
   its "Left" is the person's right hand.
4. **Bridging**: a run of at most :data:`MAX_BRIDGE_GAP` missing frames between two frames
   where the side's hand was found, every one with the wrist in view, is filled by interpolating
   the hand's points relative to its wrist landmark and placing them at the pose wrist of each
   frame (following the wrist; plus the interpolated offset between the hand's and the pose's
   wrist), at confidence :data:`BRIDGE_CONF` times the lower of the two ends. Longer gaps, gaps at
   the start or end of the clip, and frames where the wrist is out of the image stay missing.

"Wrist in view": the pose wrist's visibility is at least 0.3 and it lies inside the image.
Hands found by the fallback get confidence :data:`FALLBACK_CONF` (Holistic's are 1).
"""
from __future__ import annotations

import time

import numpy as np

from dexavatar.io.detections import Keypoints2D
from dexavatar.video.detect import LEFT_HAND_START, RIGHT_HAND_START, DetectorUnavailable, _mediapipe

__all__ = ["recover_hands", "hands_landmarks", "wrist_in_view", "bridge_gaps", "assign_hands", "wrist_crop",
           "MAX_BRIDGE_GAP", "BRIDGE_CONF", "FALLBACK_CONF", "CROP_SIZE", "CROP_SCALE", "ASSIGN_RADIUS"]

#: longest run of missing frames that is bridged by interpolation
MAX_BRIDGE_GAP = 3
#: confidence of a bridged hand point, times the lower confidence of the two ends
BRIDGE_CONF = 0.5
#: confidence of hand points found by the MediaPipe Hands fallback
FALLBACK_CONF = 0.8
#: the wrist crop is resized to CROP_SIZE x CROP_SIZE pixels before detection
CROP_SIZE = 256
#: the crop's side in hand sizes
CROP_SCALE = 2.6
#: a detected hand's wrist must be within this many hand sizes of the predicted wrist
ASSIGN_RADIUS = 1.2
_VIS = 0.3
_SIDES = (("left", LEFT_HAND_START, 9, 7), ("right", RIGHT_HAND_START, 10, 8))  # side, hand start, wrist, elbow
# MediaPipe pose indices: wrist, pinky, index, thumb per side
_POSE_HAND = {"left": (15, 17, 19, 21), "right": (16, 18, 20, 22)}


def _hands_model(max_num_hands=2, min_detection_confidence=0.5):
    _mediapipe()
    try:
        from mediapipe.python.solutions import hands
    except ImportError as e:  # pragma: no cover - mediapipe without the hands solution
        raise DetectorUnavailable(f"MediaPipe Hands is not available ({e})") from None
    return hands.Hands(static_image_mode=True, max_num_hands=max_num_hands, model_complexity=1,
                       min_detection_confidence=min_detection_confidence)


def hands_landmarks(model, image: np.ndarray, offset=(0.0, 0.0), scale: float = 1.0) -> list[dict]:
    """Run a MediaPipe Hands ``model`` on one RGB image; every hand as ``{"xy" (21, 2) pixels of
    the original frame (``xy = crop_px / scale + offset``, 0 at the first pixel's centre),
    "label" ("Left" / "Right", MediaPipe's mirrored convention), "score"}``."""
    image = np.ascontiguousarray(image[..., :3], dtype=np.uint8)
    h, w = image.shape[:2]
    result = model.process(image)
    out = []
    if result.multi_hand_landmarks:
        labels = result.multi_handedness or [None] * len(result.multi_hand_landmarks)
        for lm, hd in zip(result.multi_hand_landmarks, labels):
            pts = np.array([(p.x * w - 0.5, p.y * h - 0.5) for p in lm.landmark], np.float64)
            pts = (pts + 0.5) / scale - 0.5 + np.asarray(offset, np.float64)
            c = hd.classification[0] if hd is not None else None
            out.append({"xy": pts, "label": c.label if c is not None else "", "score": float(c.score) if c else 0.0})
    return out


def wrist_in_view(kp: Keypoints2D, min_vis: float = _VIS) -> dict[str, np.ndarray]:
    """Per side, (T,) bool: the pose wrist is confident (>= ``min_vis``) and inside the image."""
    W, H = kp.image_size
    out = {}
    for side, _, wrist, _ in _SIDES:
        xy = kp.xy[:, wrist]
        out[side] = ((kp.conf[:, wrist] >= min_vis) & (xy[:, 0] >= -0.5) & (xy[:, 0] <= W - 0.5)
                     & (xy[:, 1] >= -0.5) & (xy[:, 1] <= H - 0.5))
    return out


def _hand_size(points: np.ndarray) -> float:
    return float(np.ptp(points, axis=0).max())


def _predicted(kp: Keypoints2D, raw: dict | None, side: str, t: int, found: np.ndarray, max_gap: int,
               hands_xy: np.ndarray | None = None):
    """Predicted (wrist xy, hand centre xy, hand size px) of ``side`` at frame ``t``; ``hands_xy``
    (T, 133, 2) the keypoints with the hands found so far (default ``kp.xy``)."""
    hands_xy = kp.xy if hands_xy is None else hands_xy
    _, start, wi, ei = next(s for s in _SIDES if s[0] == side)
    wrist, elbow = kp.xy[t, wi].astype(np.float64), kp.xy[t, ei].astype(np.float64)
    forearm = float(np.linalg.norm(wrist - elbow)) if kp.conf[t, ei] >= _VIS else 0.0
    size = 0.8 * forearm
    centre = wrist + 0.35 * (wrist - elbow) if forearm > 0 else wrist.copy()
    if raw is not None and raw.get("found_pose", np.ones(1, bool))[t]:
        pose = np.asarray(raw["pose"][t], np.float64)
        idx = _POSE_HAND[side]
        if (pose[list(idx), 3] >= _VIS).all():
            centre = pose[list(idx), :2].mean(axis=0)
    # the nearest frame (within max_gap) where the hand was found: its hand, moved with the wrist
    T = len(found)
    for d in range(1, max_gap + 1):
        for u in (t - d, t + d):
            if 0 <= u < T and found[u]:
                hand = hands_xy[u, start:start + 21].astype(np.float64)
                size = max(size, _hand_size(hand))
                if kp.conf[u, wi] >= _VIS:
                    centre = hand.mean(axis=0) + (wrist - kp.xy[u, wi])
                return wrist, centre, max(size, 16.0)
    return wrist, centre, max(size, 16.0)


def assign_hands(candidates: list[dict], wrists: dict, sizes: dict, missing: dict, taken: dict) -> dict:
    """Assign detected hands to sides (module doc, step 3).

    ``wrists`` / ``sizes``: per side the predicted wrist (2,) and hand size (px); ``missing``:
    per side whether it needs a hand; ``taken``: per side the hand (21, 2) already found (or None).
    Returns ``{side: candidate}`` for the sides that got one.
    """
    out: dict = {}
    scored = []
    for i, c in enumerate(candidates):
        w = c["xy"][0]
        if any(h is not None and np.linalg.norm(w - h[0]) < 0.5 * max(_hand_size(h), 1.0) for h in taken.values()):
            continue  # the hand Holistic already found
        d = {s: float(np.linalg.norm(w - wrists[s])) for s in wrists}
        for s in wrists:
            if not missing.get(s):
                continue
            other = "right" if s == "left" else "left"
            if d[s] > ASSIGN_RADIUS * sizes[s]:
                continue
            ratio = d[s] / max(d.get(other, np.inf), 1e-6)
            if ratio > 1.0 / 0.7:
                continue  # clearly nearer the other wrist
            if ratio > 0.7 and c["score"] > 0.8:
                # ambiguous distance: MediaPipe's label is mirrored ("Left" = the person's right)
                person = {"Left": "right", "Right": "left"}.get(c["label"])
                if person is not None and person != s:
                    continue
            scored.append((d[s], i, s))
    used = set()
    for _, i, s in sorted(scored):
        if s in out or i in used:
            continue
        out[s] = candidates[i]
        used.add(i)
    return out


def bridge_gaps(xy: np.ndarray, conf: np.ndarray, kp_wrist: np.ndarray, wrist_ok: np.ndarray, found: np.ndarray,
                max_gap: int = MAX_BRIDGE_GAP, bridge_conf: float = BRIDGE_CONF):
    """Fill runs of at most ``max_gap`` missing frames of one hand (module doc, step 4).

    ``xy`` (T, 21, 2) and ``conf`` (T, 21) the hand's points (changed in place), ``kp_wrist``
    (T, 2) the pose wrist, ``wrist_ok`` (T,) wrist in view, ``found`` (T,) the hand found.
    Returns the (T,) bool of bridged frames.
    """
    T = len(found)
    bridged = np.zeros(T, bool)
    idx = np.flatnonzero(found)
    for a, b in zip(idx[:-1], idx[1:]):
        gap = b - a - 1
        if gap < 1 or gap > max_gap or not wrist_ok[a + 1:b].all():
            continue
        ha, hb = xy[a].astype(np.float64), xy[b].astype(np.float64)
        rel_a, rel_b = ha - ha[0], hb - hb[0]
        off_a, off_b = ha[0] - kp_wrist[a], hb[0] - kp_wrist[b]
        c = bridge_conf * min(float(conf[a].min()), float(conf[b].min()))
        for t in range(a + 1, b):
            s = (t - a) / (b - a)
            anchor = kp_wrist[t] + (1 - s) * off_a + s * off_b
            xy[t] = anchor + (1 - s) * rel_a + s * rel_b
            conf[t] = c
            bridged[t] = True
    return bridged


def recover_hands(frames, kp: Keypoints2D, raw: dict | None = None, crop: bool = True, bridge: bool = True,
                  max_gap: int = MAX_BRIDGE_GAP, progress: bool = False, model=None) -> tuple[Keypoints2D, dict]:
    """Find the hands Holistic missed (module doc); returns ``(keypoints, report)``.

    Parameters
    ----------
    frames : (T, H, W, 3) uint8
    kp : Keypoints2D
        Holistic's COCO-WholeBody keypoints (:func:`~dexavatar.video.detect.detect_holistic`);
        not changed (a copy is returned).
    raw : dict, optional
        Holistic's raw landmarks (``return_raw=True``): the pose's hand points place the crops.
    crop, bridge : bool
        Run the wrist-crop step / the gap bridging.
    max_gap : int
        Longest bridged gap (frames).
    model : optional
        A MediaPipe Hands object to reuse (default: one made here, closed at the end).

    Returns
    -------
    keypoints : Keypoints2D
        Hands filled in where found or bridged.
    report : dict
        ``frames``; ``wrist_in_view`` (share of frames, per side); ``detection_rate`` per side
        ``holistic`` / ``after_fallback`` / ``after_bridging`` (share of all frames);
        ``detection_rate_in_view`` the same over the frames with the wrist in view; per side
        frame lists ``found_by`` ("holistic", "hands_full", "hands_crop", "bridged", or None);
        ``counts``; ``max_gap``; ``seconds`` and ``seconds_per_frame`` of the fallback.
    """
    t0 = time.perf_counter()
    frames = np.asarray(frames)
    T = kp.num_frames
    if len(frames) != T:
        raise ValueError(f"recover_hands: {len(frames)} frames but {T} keypoint frames")
    xy, conf = kp.xy.astype(np.float32).copy(), kp.conf.astype(np.float32).copy()
    in_view = wrist_in_view(kp)
    found = {s: conf[:, st] > 0 for s, st, _, _ in _SIDES}
    holistic = {s: f.copy() for s, f in found.items()}
    by = {s: ["holistic" if f else None for f in found[s]] for s in found}
    own = model is None
    if own and any((~found[s]).any() for s in found):
        model = _hands_model()
    try:
        todo = [t for t in range(T) if not (found["left"][t] and found["right"][t])]
        if progress:
            from tqdm.auto import tqdm

            todo = tqdm(todo, desc="MediaPipe Hands fallback", unit="frame", leave=False)
        for t in todo:
            _fallback_frame(model, frames[t], t, kp, raw, xy, conf, found, by, in_view, crop, max_gap)
    finally:
        if own and model is not None:
            model.close()
    after_fallback = {s: f.copy() for s, f in found.items()}
    if bridge:
        for s, st, wi, _ in _SIDES:
            hx, hc = xy[:, st:st + 21], conf[:, st:st + 21]
            bridged = bridge_gaps(hx, hc, kp.xy[:, wi].astype(np.float64), in_view[s], found[s], max_gap)
            xy[:, st:st + 21], conf[:, st:st + 21] = hx, hc
            for t in np.flatnonzero(bridged):
                by[s][t] = "bridged"
                found[s][t] = True
    seconds = time.perf_counter() - t0
    report = _fallback_report(T, max_gap, crop, bridge, in_view, {"holistic": holistic, "after_fallback": after_fallback,
                                                                  "after_bridging": found}, by, seconds)
    out = Keypoints2D(xy, conf, kp.layout, kp.image_size, kp.source, list(kp.frame_ids))
    return out, report


def _fallback_frame(model, frame: np.ndarray, t: int, kp: Keypoints2D, raw: dict | None, xy: np.ndarray,
                    conf: np.ndarray, found: dict, by: dict, in_view: dict, crop: bool, max_gap: int) -> None:
    """MediaPipe Hands on frame ``t`` (``frame`` (H, W, 3)) for the sides ``found`` lacks there:
    on the whole frame, then on a wrist crop of each side still missing (``crop``). A hand found
    is written into ``xy`` (T, 133, 2) and ``conf`` (T, 133), ``found`` and ``by`` (per side)."""
    for attempt in ("hands_full", "hands_crop"):
        missing = {s: not found[s][t] for s in found}
        if not any(missing.values()):
            break
        pred = {s: _predicted(kp, raw, s, t, found[s], max_gap, xy) for s in found}
        wrists = {s: pred[s][0] for s in pred}
        sizes = {s: pred[s][2] for s in pred}
        taken = {s: (xy[t, st:st + 21] if found[s][t] else None) for s, st, _, _ in _SIDES}
        if attempt == "hands_full":
            got = assign_hands(hands_landmarks(model, frame), wrists, sizes, missing, taken)
        elif not crop:
            break
        else:
            got = {}
            for s in found:
                patch = wrist_crop(frame, pred[s][1], pred[s][2]) if missing[s] and in_view[s][t] else None
                if patch is None:
                    continue
                big, offset, scale = patch
                cands = hands_landmarks(model, big, offset=offset, scale=scale)
                got.update(assign_hands(cands, wrists, sizes, {k: k == s for k in missing}, taken))
        for s, c in got.items():
            st = LEFT_HAND_START if s == "left" else RIGHT_HAND_START
            xy[t, st:st + 21] = c["xy"]
            conf[t, st:st + 21] = FALLBACK_CONF
            found[s][t] = True
            by[s][t] = attempt


def wrist_crop(frame: np.ndarray, centre, size: float) -> tuple[np.ndarray, tuple[int, int], float] | None:
    """The square crop of ``frame`` (H, W, 3) around a hand's predicted ``centre`` (x, y) px, of
    side :data:`CROP_SCALE` times its ``size`` (at least 24 px; zeros beyond the image), upscaled
    to :data:`CROP_SIZE`. Returns ``(crop (CROP_SIZE, CROP_SIZE, 3), (x0, y0) its corner in the
    frame, scale crop px / frame px)``, or None when the crop lies outside the image."""
    import cv2

    H, W = frame.shape[:2]
    half = max(CROP_SCALE * size / 2.0, 12.0)
    x0, y0 = int(np.floor(centre[0] - half)), int(np.floor(centre[1] - half))
    side_px = int(np.ceil(2 * half))
    patch = np.zeros((side_px, side_px, 3), np.uint8)
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x0 + side_px, W), min(y0 + side_px, H)
    if xb <= xa or yb <= ya:
        return None
    patch[ya - y0:yb - y0, xa - x0:xb - x0] = frame[ya:yb, xa:xb]
    big = cv2.resize(patch, (CROP_SIZE, CROP_SIZE), interpolation=cv2.INTER_CUBIC)
    return big, (x0, y0), CROP_SIZE / side_px


def _fallback_report(T: int, max_gap: int, crop: bool, bridge: bool, in_view: dict, found_after: dict, by: dict,
                     seconds: float) -> dict:
    """:func:`recover_hands`'s report; ``found_after`` per step (``holistic``, ``after_fallback``,
    ``after_bridging``) and side the (T,) bool of frames with the hand."""

    def rate(d, mask=None):
        out = {}
        for s in d:
            m = np.ones(T, bool) if mask is None else mask[s]
            out[s] = round(float(d[s][m].mean()), 4) if m.any() else None
        return out

    return {
        "frames": T, "max_gap": int(max_gap), "crop": bool(crop), "bridge": bool(bridge),
        "wrist_in_view": {s: round(float(in_view[s].mean()), 4) for s in in_view},
        "detection_rate": {k: rate(f) for k, f in found_after.items()},
        "detection_rate_in_view": {k: rate(f, in_view) for k, f in found_after.items()},
        "counts": {s: {k: int(sum(1 for b in by[s] if b == k)) for k in ("holistic", "hands_full", "hands_crop", "bridged")}
                   | {"missing": int(sum(1 for b in by[s] if b is None))} for s in by},
        "found_by": by,
        "seconds": round(seconds, 3), "seconds_per_frame": round(seconds / max(T, 1), 4),
    }
