"""Hand Decision Maker (paper §3.4): one-handed (which hand) or two-handed, from 2D tracks.

Inputs are COCO-WholeBody 2D keypoint tracks: ``xy`` of shape (T, 133, 2) in pixels (y down) and
``conf`` of shape (T, 133). Layout used here (docs/conventions.md, keypoints): 0 nose, 5/6 left/right shoulder,
9/10 left/right wrist, 91-111 left hand, 112-132 right hand (21 points each, wrist first).

Two deciders:

- :func:`released_rule`, the released code's rule for one-handed signs: each wrist is scored by its
  mean frame-to-frame displacement over the consecutive frame pairs where that wrist is confident
  (confidence > ``min_conf`` in *both* frames, coordinates finite); the dominant hand is the one
  whose score exceeds the other's by a ratio >= ``ratio``, otherwise the sign is ``"ambiguous"``.
  :func:`resolve` reproduces what the released code does with it: ambiguous goes to the LEFT-hand
  branch. A wrist with no confident pair has no score (NaN); if exactly one wrist has a positive
  score it is dominant, if neither has, the sign is ambiguous.
- :func:`track_rule`, the kit's rule (the default of the presets that use the decider, ``decision:
  track``; the released rule stays available as ``decision: released``). It is meant for the
  sign's whole detected track (:meth:`~dexavatar.fitting.observations.SignObservations.decision_input`),
  not only the frames being fitted, and it does not send an undecided sign to the left hand:
  (1) the released motion rule on the track; if that is ambiguous, (2) the *higher* wrist: the
  one whose raised height (the 10th percentile of its image y over the frames where its
  confidence exceeds ``height_conf``, smaller y = higher) is above the other's by more than
  ``height_margin`` x the median shoulder width (px), since in a one-handed sign the other arm
  rests low; otherwise (3) the *more confident* wrist (mean confidence over the track).
  Only a track where neither wrist is ever seen stays ``"ambiguous"``.
- :class:`HandClassifier`, in the spirit of SGNify's classifier: a depth-2 decision tree on
  :func:`hand_features` (v1, v3, v5, see there) found by exhaustive threshold search (fewest
  training errors, deterministic tie-breaks), deciding ``"one"`` vs ``"two"``; for a one-handed
  sign the hand comes from the motion scores (the released rule, then :func:`resolve`).

:func:`decision_accuracy` scores predictions against ground truth (accuracy and confusion counts).

Differences from SGNify (not reproduced): SGNify computes its features from 3D/MANO hand poses of
its per-frame regressor and trains on its own labelled corpus; here the reference hand poses are
2D keypoints relative to the wrist, and the left hand is mirrored in x before comparing it with the
right (so mirror-symmetric two-handed signs give a small v3).
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

NOSE, L_SHOULDER, R_SHOULDER, L_WRIST, R_WRIST = 0, 5, 6, 9, 10
LEFT_HAND = np.arange(91, 112)
RIGHT_HAND = np.arange(112, 133)
FEATURES = ("v1", "v3", "v5")


@dataclass
class Decision:
    """Result of :func:`released_rule`: ``label`` in {"left", "right", "ambiguous"}; ``scores``
    holds ``left``/``right`` (mean wrist displacement, px/frame, NaN if never confident),
    ``n_left``/``n_right`` (confident frame pairs used) and ``ratio`` (larger / smaller score)."""
    label: str
    scores: dict = field(default_factory=dict)


def _check(xy, conf):
    xy = np.asarray(xy, dtype=float)
    conf = np.asarray(conf, dtype=float)
    if xy.ndim != 3 or xy.shape[1:] != (133, 2) or conf.shape != xy.shape[:2]:
        raise ValueError(f"expected xy (T,133,2) and conf (T,133), got {xy.shape}, {conf.shape}")
    conf = np.where(np.isfinite(conf), conf, 0.0)
    return xy, conf


def _ok(xy, conf, k, min_conf):
    """Frames where keypoint(s) ``k`` are confident and finite (all of them if ``k`` is a list)."""
    good = (conf[:, k] > min_conf) & np.isfinite(xy[:, k]).all(-1)
    return good if good.ndim == 1 else good.all(-1)


def wrist_motion(xy, conf, wrist: int, min_conf: float = 0.3):
    """Mean frame-to-frame displacement of one wrist over confident consecutive pairs: (score, n)."""
    xy, conf = _check(xy, conf)
    ok = _ok(xy, conf, wrist, min_conf)
    pair = ok[:-1] & ok[1:]
    if not pair.any():
        return float("nan"), 0
    i = np.flatnonzero(pair)
    d = np.linalg.norm(xy[i + 1, wrist] - xy[i, wrist], axis=-1)
    return float(d.mean()), int(pair.sum())


def _label_from_scores(sl: float, sr: float, ratio: float) -> tuple[str, float]:
    vl = sl if np.isfinite(sl) else 0.0
    vr = sr if np.isfinite(sr) else 0.0
    hi, lo = max(vl, vr), min(vl, vr)
    if hi <= 0.0:
        return "ambiguous", float("nan")
    r = float("inf") if lo <= 0.0 else hi / lo
    if r >= ratio:
        return ("right" if vr > vl else "left"), r
    return "ambiguous", r


def released_rule(xy, conf, ratio: float = 1.2, min_conf: float = 0.3) -> Decision:
    """The released code's dominant-hand rule (see the module docstring)."""
    sl, nl = wrist_motion(xy, conf, L_WRIST, min_conf)
    sr, nr = wrist_motion(xy, conf, R_WRIST, min_conf)
    label, r = _label_from_scores(sl, sr, ratio)
    return Decision(label, {"left": sl, "right": sr, "n_left": nl, "n_right": nr, "ratio": r})


#: the dominant-hand rules a preset's ``decision`` key can name (:func:`decide_hand`)
DECISION_RULES = ("released", "track")


def _height_margin_px(xy, conf, min_conf: float) -> float:
    ok = _ok(xy, conf, [L_SHOULDER, R_SHOULDER], min_conf)
    if not ok.any():
        return 0.0
    return float(np.median(np.linalg.norm(xy[ok, L_SHOULDER] - xy[ok, R_SHOULDER], axis=-1)))


def wrist_height(xy, conf, wrist: int, min_conf: float = 0.1, q: float = 10.0) -> tuple[float, int]:
    """How high a wrist gets: the ``q``-th percentile of its image y (pixels, y down, so smaller
    is higher) over the frames where it is finite and its confidence exceeds ``min_conf``;
    ``(NaN, 0)`` when there is no such frame. Also the number of frames used."""
    xy, conf = _check(xy, conf)
    ok = _ok(xy, conf, wrist, min_conf)
    if not ok.any():
        return float("nan"), 0
    return float(np.percentile(xy[ok, wrist, 1], q)), int(ok.sum())


def track_rule(xy, conf, ratio: float = 1.2, min_conf: float = 0.3, height_conf: float = 0.1,
               height_margin: float = 0.1) -> Decision:
    """The kit's dominant-hand rule (module doc): motion, then the higher wrist, then the more
    confident one.

    ``xy`` (N, 133, 2) pixels and ``conf`` (N, 133): best the sign's whole detected track. The
    :class:`Decision` has ``label`` "left" / "right" ("ambiguous" only when neither wrist is ever
    finite with confidence > 0), ``scores`` as :func:`released_rule`'s plus ``height_left`` /
    ``height_right`` (:func:`wrist_height`, px), ``margin_px`` (the height margin in pixels),
    ``conf_left`` / ``conf_right`` (mean confidence) and ``by``: which step decided
    ("motion", "height", "confidence" or "none")."""
    xy, conf = _check(xy, conf)
    d = released_rule(xy, conf, ratio=ratio, min_conf=min_conf)
    hl, _ = wrist_height(xy, conf, L_WRIST, height_conf)
    hr, _ = wrist_height(xy, conf, R_WRIST, height_conf)
    margin = height_margin * _height_margin_px(xy, conf, min_conf)
    cl, cr = (float(np.where(np.isfinite(xy[:, w]).all(-1), conf[:, w], 0.0).mean()) for w in (L_WRIST, R_WRIST))
    scores = {**d.scores, "height_left": hl, "height_right": hr, "margin_px": margin, "conf_left": cl,
              "conf_right": cr}
    if d.label != "ambiguous":
        return Decision(d.label, {**scores, "by": "motion"})
    if np.isfinite(hl) and np.isfinite(hr) and abs(hl - hr) > margin:
        return Decision("left" if hl < hr else "right", {**scores, "by": "height"})
    if np.isfinite(hl) != np.isfinite(hr):  # only one wrist is ever seen well enough to place
        return Decision("left" if np.isfinite(hl) else "right", {**scores, "by": "height"})
    if cl != cr and max(cl, cr) > 0:
        return Decision("left" if cl > cr else "right", {**scores, "by": "confidence"})
    return Decision("ambiguous", {**scores, "by": "none"})


def decide_hand(xy, conf, rule: str = "track") -> Decision:
    """The dominant hand of a one-handed sign by ``rule`` (:data:`DECISION_RULES`):
    ``"released"`` (:func:`released_rule`) or ``"track"`` (:func:`track_rule`)."""
    if rule == "released":
        return released_rule(xy, conf)
    if rule == "track":
        return track_rule(xy, conf)
    raise ValueError(f"unknown hand decision rule {rule!r}; choose one of {DECISION_RULES} "
                     f"(the preset key 'decision')")


def resolve(decision) -> str:
    """"left"/"right" for a :class:`Decision` (or its label): the released code sends an
    "ambiguous" sign to the LEFT-hand branch, so ambiguous resolves to "left"."""
    label = decision.label if isinstance(decision, Decision) else str(decision)
    if label not in ("left", "right", "ambiguous"):
        raise ValueError(f"unknown decision label {label!r}")
    return "right" if label == "right" else "left"


# ----------------------------------------------------------------------------------- features
def _unit_hand(xy_t, hand, mirror):
    v = xy_t[hand] - xy_t[hand[0]]
    if mirror:
        v = v * np.array([-1.0, 1.0])
    v = v.ravel()
    n = np.linalg.norm(v)
    return v / n if np.isfinite(n) and n > 0 else None


def reference_pose(xy, conf, hand, frames=None, mirror=False, min_conf=0.3):
    """Unit vector of the 21 hand keypoints relative to the wrist (flattened, L2-normalised) at the
    frame (within ``frames``) of maximum mean hand confidence; if no frame has all 21 points finite
    and above ``min_conf``, the median frame of ``frames`` with finite points; None if none."""
    xy, conf = _check(xy, conf)
    hand = np.asarray(hand)
    frames = np.arange(len(xy)) if frames is None else np.asarray(frames)
    if len(frames) == 0:
        return None
    good = _ok(xy[frames], conf[frames], hand, min_conf)
    if good.any():
        mc = np.where(good, conf[frames][:, hand].mean(-1), -np.inf)
        return _unit_hand(xy[frames[int(np.argmax(mc))]], hand, mirror)
    fin = frames[np.isfinite(xy[frames][:, hand]).all((-1, -2))]
    if len(fin) == 0:
        return None
    return _unit_hand(xy[fin[len(fin) // 2]], hand, mirror)


def _cos_dist(a, b) -> float:
    if a is None or b is None:
        return float("nan")
    return float(1.0 - np.clip(np.dot(a, b), -1.0, 1.0))


def hand_features(xy, conf, min_conf: float = 0.3, ratio: float = 1.2) -> dict:
    """SGNify-style features of one sign (NaN where not computable):

    - ``v1``: the smaller of the two wrists' vertical ranges (confident frames) divided by the median
      nose-neck height (neck = shoulder midpoint; frames where nose and shoulders are confident);
    - ``v3``: cosine distance between the left (mirrored in x) and right reference hand poses
      (:func:`reference_pose` over the whole sign);
    - ``v5``: the larger, over the two hands, of the cosine distance between the hand's reference
      pose in the first half and in the second half of the sign;
    - also ``range_left``/``range_right`` (px), ``nose_neck`` (px), ``score_left``/``score_right``
      (wrist motion, see :func:`released_rule`) and ``label`` (the released rule's decision).
    """
    xy, conf = _check(xy, conf)
    T = len(xy)
    rng = {}
    for name, w in (("left", L_WRIST), ("right", R_WRIST)):
        ok = _ok(xy, conf, w, min_conf)
        rng[name] = float(np.ptp(xy[ok, w, 1])) if ok.any() else float("nan")
    okh = _ok(xy, conf, [NOSE, L_SHOULDER, R_SHOULDER], min_conf)
    neck = 0.5 * (xy[okh, L_SHOULDER] + xy[okh, R_SHOULDER])
    nn = float(np.median(np.abs(neck[:, 1] - xy[okh, NOSE, 1]))) if okh.any() else float("nan")
    ranges = [r for r in rng.values() if np.isfinite(r)]
    small = min(ranges) if len(ranges) == 2 else 0.0 if ranges else float("nan")
    v1 = small / nn if np.isfinite(nn) and nn > 0 else float("nan")

    v3 = _cos_dist(reference_pose(xy, conf, LEFT_HAND, mirror=True, min_conf=min_conf),
                   reference_pose(xy, conf, RIGHT_HAND, min_conf=min_conf))
    half = np.arange(T // 2), np.arange(T // 2, T)
    v5s = [_cos_dist(reference_pose(xy, conf, h, half[0], min_conf=min_conf),
                     reference_pose(xy, conf, h, half[1], min_conf=min_conf))
           for h in (LEFT_HAND, RIGHT_HAND)]
    v5s = [v for v in v5s if np.isfinite(v)]
    v5 = max(v5s) if v5s else float("nan")

    d = released_rule(xy, conf, ratio=ratio, min_conf=min_conf)
    return {"v1": v1, "v3": v3, "v5": v5, "range_left": rng["left"], "range_right": rng["right"],
            "nose_neck": nn, "score_left": d.scores["left"], "score_right": d.scores["right"],
            "label": d.label}


# --------------------------------------------------------------------------------- classifier
class HandClassifier:
    """Depth-2 decision tree "one" vs "two" on :func:`hand_features` (default v1, v3, v5).

    Fitting is an exhaustive search: every root split (feature, threshold at a midpoint between
    consecutive distinct training values), and for each side the best single split or a leaf;
    the tree with the fewest training errors wins. Ties go to the earlier feature, then the lower
    threshold, then a leaf over a split, so fitting is deterministic. Leaves predict the majority
    label (ties: the overall majority, then "two"). A NaN feature value goes to the ``<=`` side
    (treated as the smallest value: a never-seen hand has no range, i.e. looks one-handed).
    """

    LABELS = ("one", "two")

    def __init__(self, features: Sequence[str] = FEATURES, ratio: float = 1.2):
        self.features = tuple(features)
        self.ratio = ratio
        self.tree_ = None

    def _matrix(self, feats) -> np.ndarray:
        X = np.array([[float(f[k]) for k in self.features] for f in feats], dtype=float)
        return np.where(np.isfinite(X), X, -np.inf)

    def _leaf(self, y):
        n1 = int(y.sum())
        n0 = len(y) - n1
        lab = 1 if n1 > n0 else 0 if n0 > n1 else self._default
        return ("leaf", lab), min(n0, n1)

    def _best(self, X, y, depth):
        best, err = self._leaf(y)
        if depth == 0 or err == 0:
            return best, err
        for j in range(X.shape[1]):
            vals = np.unique(X[:, j])
            for t in (vals[:-1] + vals[1:]) / 2:  # NaN is -inf: its "midpoint" is -inf
                m = X[:, j] <= t
                lo, el = self._best(X[m], y[m], depth - 1)
                hi, eh = self._best(X[~m], y[~m], depth - 1)
                if el + eh < err:
                    best, err = ("split", j, float(t), lo, hi), el + eh
        return best, err

    def fit(self, features: Sequence[dict], labels: Sequence[str]) -> HandClassifier:
        y = np.array([self.LABELS.index(lab) for lab in labels], dtype=int)
        if len(y) == 0 or len(y) != len(features):
            raise ValueError("need as many labels as feature dicts (at least one)")
        self._default = 1 if 2 * y.sum() >= len(y) else 0
        self.tree_, self.train_errors_ = self._best(self._matrix(features), y, 2)
        return self

    def _predict_row(self, x):
        node = self.tree_
        while node[0] == "split":
            node = node[3] if x[node[1]] <= node[2] else node[4]
        return self.LABELS[node[1]]

    def predict(self, features):
        """"one"/"two" for a feature dict, or a list of those for a list of dicts."""
        if self.tree_ is None:
            raise RuntimeError("fit first")
        single = isinstance(features, dict)
        X = self._matrix([features] if single else list(features))
        out = [self._predict_row(x) for x in X]
        return out[0] if single else out

    def decide(self, features: dict) -> str:
        """"two", or for a one-handed sign its hand ("left"/"right") from the motion scores
        (released rule with this classifier's ``ratio``; ambiguous resolves to "left")."""
        if self.predict(features) == "two":
            return "two"
        label, _ = _label_from_scores(features["score_left"], features["score_right"], self.ratio)
        return resolve(label)

    def describe(self) -> str:
        """The fitted tree as indented text."""
        def rec(node, ind):
            if node[0] == "leaf":
                return f"{ind}-> {self.LABELS[node[1]]}\n"
            f = self.features[node[1]]
            return (f"{ind}{f} <= {node[2]:.4g}\n" + rec(node[3], ind + "  ")
                    + f"{ind}{f} > {node[2]:.4g}\n" + rec(node[4], ind + "  "))
        return rec(self.tree_, "") if self.tree_ is not None else "(unfitted)"


def decision_accuracy(predictions: Iterable[str], truths: Iterable[str]) -> dict:
    """``accuracy`` (fraction equal; NaN if empty), ``n`` and ``confusion``:
    {truth: {prediction: count}} over the sorted union of labels seen."""
    p, t = list(predictions), list(truths)
    if len(p) != len(t):
        raise ValueError(f"{len(p)} predictions vs {len(t)} truths")
    labels = sorted(set(p) | set(t))
    conf = {a: {b: 0 for b in labels} for a in labels}
    for a, b in zip(t, p):
        conf[a][b] += 1
    acc = float(np.mean([a == b for a, b in zip(p, t)])) if p else float("nan")
    return {"accuracy": acc, "n": len(p), "confusion": conf}
