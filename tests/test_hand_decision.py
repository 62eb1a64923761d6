"""Hand Decision Maker (dexavatar.fitting.hand_decision) on synthetic 2D tracks."""
from __future__ import annotations

import numpy as np
import pytest

from dexavatar.fitting.hand_decision import (
    Decision, HandClassifier, decision_accuracy, hand_features, released_rule, resolve,
)

T = 40
OPEN = np.stack([np.r_[0.0, np.repeat(np.linspace(-8, 8, 5), 4)],
                 np.r_[0.0, -np.tile(np.arange(1, 5) * 6.0, 5)]], -1)      # 21 x 2, wrist first
FIST = np.stack([np.r_[0.0, np.repeat(np.linspace(-6, 6, 5), 4)] * 0.5,
                 np.r_[0.0, -np.tile([4.0, 6.0, 4.0, 2.0], 5)]], -1)


def track(left_amp=0.0, right_amp=0.0, T=T, seed=0, noise=0.2, left_pose=OPEN, right_pose=OPEN,
          right_pose2=None):
    """A seated signer: nose, shoulders, wrists at rest; a wrist with amplitude > 0 moves up and
    down (sinusoid, ``amp`` px); hand keypoints follow their wrist (right hand optionally switches
    to ``right_pose2`` in the second half)."""
    rng = np.random.default_rng(seed)
    xy = np.zeros((T, 133, 2))
    xy[:, 0] = [250, 100]
    xy[:, 5], xy[:, 6] = [300, 180], [200, 180]                 # left shoulder on image right
    ph = np.linspace(0, 4 * np.pi, T)
    xy[:, 9] = np.c_[np.full(T, 310.0), 330 - left_amp * (1 - np.cos(ph))]
    xy[:, 10] = np.c_[np.full(T, 190.0), 330 - right_amp * (1 - np.cos(ph))]
    xy += rng.normal(0, noise, xy.shape)
    mirror = np.array([-1.0, 1.0])
    xy[:, 91:112] = xy[:, 9:10] + left_pose * mirror
    xy[:, 112:133] = xy[:, 10:11] + right_pose
    if right_pose2 is not None:
        xy[T // 2:, 112:133] = xy[T // 2:, 10:11] + right_pose2
    return xy, np.full((T, 133), 0.9)


def test_right_dominant():
    d = released_rule(*track(right_amp=40))
    assert isinstance(d, Decision) and d.label == "right" and resolve(d) == "right"
    assert d.scores["right"] > 1.2 * d.scores["left"] and d.scores["n_right"] == T - 1


def test_left_dominant():
    d = released_rule(*track(left_amp=40))
    assert d.label == "left" and resolve(d) == "left"


def test_both_moving_is_ambiguous_resolved_left():
    d = released_rule(*track(left_amp=40, right_amp=38, seed=1))
    assert d.label == "ambiguous" and 1.0 <= d.scores["ratio"] < 1.2
    assert resolve(d) == "left" and resolve("ambiguous") == "left"
    with pytest.raises(ValueError):
        resolve("both")


def test_ratio_threshold():
    xy, conf = track(left_amp=40, right_amp=30, noise=0.0)
    assert released_rule(xy, conf, ratio=1.2).label == "left"
    assert released_rule(xy, conf, ratio=2.0).label == "ambiguous"


def test_low_confidence_frames_ignored():
    xy, conf = track(right_amp=10)
    xy[::3, 9] += [0, 200]                      # left-wrist detector jumps, all low confidence
    conf[::3, 9] = 0.1
    d = released_rule(xy, conf)
    assert d.label == "right"
    assert d.scores["n_left"] < T - 1 and d.scores["left"] < 1.0
    conf[:, 9] = 0.0                            # the left wrist never seen: it has no score
    d = released_rule(xy, conf)
    assert np.isnan(d.scores["left"]) and d.scores["n_left"] == 0 and d.label == "right"
    conf[:, 10] = 0.0                           # neither seen
    assert released_rule(xy, conf).label == "ambiguous"


def test_nan_frames_do_not_crash():
    xy, conf = track(right_amp=40)
    xy[5] = np.nan
    conf[7] = np.nan
    xy[9:12, 10] = np.inf
    d = released_rule(xy, conf)
    assert d.label == "right" and np.isfinite(d.scores["right"])
    f = hand_features(xy, conf)
    assert all(np.isfinite(f[k]) for k in ("v1", "v3", "v5"))
    xy[:] = np.nan
    f = hand_features(xy, conf)
    assert np.isnan(f["v1"]) and np.isnan(f["v3"]) and f["label"] == "ambiguous"


def test_bad_shapes():
    with pytest.raises(ValueError):
        released_rule(np.zeros((5, 17, 2)), np.zeros((5, 17)))


def test_features():
    one = hand_features(*track(right_amp=40))
    two = hand_features(*track(left_amp=40, right_amp=40))
    assert one["v1"] < 0.1 and two["v1"] > 0.5            # nose-neck height 80 px, range 80 px
    assert one["v3"] < 1e-3 and two["v3"] < 1e-3           # same (mirrored) open hands
    assert hand_features(*track(right_amp=40, right_pose=FIST))["v3"] > 0.05
    assert one["v5"] < 1e-3
    assert hand_features(*track(right_amp=40, right_pose2=FIST))["v5"] > 0.05


def toy_set(seeds):
    feats, labels = [], []
    for s in seeds:
        r = np.random.default_rng(100 + s)
        if s % 2:
            a = r.uniform(25, 50)
            feats.append(hand_features(*track(a, a * r.uniform(0.8, 1.2), seed=s)))
            labels.append("two")
        else:
            amp = r.uniform(25, 50)
            lr = (amp, r.uniform(0, 3)) if s % 4 == 0 else (r.uniform(0, 3), amp)
            feats.append(hand_features(*track(*lr, seed=s)))
            labels.append("one")
    return feats, labels


def test_classifier_learns_and_generalises():
    feats, labels = toy_set(range(20))
    clf = HandClassifier().fit(feats, labels)
    assert clf.train_errors_ == 0 and "v1" in clf.describe()
    test_f, test_l = toy_set(range(20, 36))
    pred = clf.predict(test_f)
    res = decision_accuracy(pred, test_l)
    assert res["accuracy"] == 1.0 and res["confusion"]["two"]["two"] == 8
    assert clf.predict(test_f[0]) == test_l[0]
    hands = [clf.decide(f) for f in test_f]
    # seeds 20, 24, 28, 32 (s % 4 == 0) are left-handed; 22, 26, ... right-handed; odd: two
    expect = ["two" if s % 2 else "left" if s % 4 == 0 else "right" for s in range(20, 36)]
    assert hands == expect


def test_classifier_deterministic_and_nan():
    feats, labels = toy_set(range(12))
    a, b = HandClassifier().fit(feats, labels), HandClassifier().fit(feats[::-1], labels[::-1])
    assert a.tree_ == b.tree_ and a.describe() == b.describe()
    nanf = dict(feats[0], v1=float("nan"), v3=float("nan"), v5=float("nan"))
    assert a.predict(nanf) in ("one", "two")
    with pytest.raises(RuntimeError):
        HandClassifier().predict(feats[0])
    with pytest.raises(ValueError):
        HandClassifier().fit(feats, labels[:-1])


def test_depth_two_needed():
    # XOR-like on (v1, v3): no stump separates it, a depth-2 tree does
    feats = [{"v1": x, "v3": z, "v5": 0.0} for x in (0.1, 0.2, 0.8, 0.9) for z in (0.1, 0.9)]
    labels = ["two" if (f["v1"] > 0.5) != (f["v3"] > 0.5) else "one" for f in feats]
    clf = HandClassifier().fit(feats, labels)
    assert clf.train_errors_ == 0 and clf.predict(feats) == labels


def test_decision_accuracy():
    r = decision_accuracy(["left", "right", "two", "left"], ["left", "left", "two", "left"])
    assert r["accuracy"] == 0.75 and r["n"] == 4
    assert r["confusion"]["left"] == {"left": 2, "right": 1, "two": 0}
    assert np.isnan(decision_accuracy([], [])["accuracy"])
    with pytest.raises(ValueError):
        decision_accuracy(["a"], [])
