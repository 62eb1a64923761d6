"""Hand Decision Maker (dexavatar.fitting.hand_decision) on synthetic 2D tracks."""
from __future__ import annotations

import numpy as np
import pytest

from dexavatar.fitting.hand_decision import (
    Decision,
    HandClassifier,
    decision_accuracy,
    hand_features,
    released_rule,
    resolve,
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


# ------------------------------------------------------------------------------- track rule
from dexavatar.fitting.hand_decision import DECISION_RULES, decide_hand, track_rule, wrist_height  # noqa: E402


def test_track_rule_follows_motion_like_the_released_rule():
    for amp, want in (((0, 40), "right"), ((40, 0), "left")):
        xy, conf = track(left_amp=amp[0], right_amp=amp[1])
        d = track_rule(xy, conf)
        assert d.label == want == released_rule(xy, conf).label and d.scores["by"] == "motion"


def test_track_rule_falls_back_to_the_higher_wrist():
    # both wrists move alike (released: ambiguous -> left), but the right one is held 60 px higher
    xy, conf = track(left_amp=20, right_amp=20, seed=1)
    xy[:, 10, 1] -= 60
    assert released_rule(xy, conf).label == "ambiguous" and resolve(released_rule(xy, conf)) == "left"
    d = track_rule(xy, conf)
    assert d.label == "right" and d.scores["by"] == "height"
    assert d.scores["height_right"] < d.scores["height_left"] - d.scores["margin_px"]
    # mirrored: the left one higher
    xy2, conf2 = track(left_amp=20, right_amp=20, seed=1)
    xy2[:, 9, 1] -= 60
    assert track_rule(xy2, conf2).label == "left"


def test_track_rule_uses_a_wrist_the_motion_rule_cannot_see():
    # the right wrist is hidden by its own hand (confidence 0.25 < 0.3) yet placed high: motion
    # has no right score, so the released rule says "left"; the track rule sees it is raised
    xy, conf = track(left_amp=0, right_amp=30, seed=2)
    conf[:, 10] = 0.25
    assert released_rule(xy, conf).label == "left"  # only the (resting, noisy) left wrist has a score
    xy, conf = track(left_amp=0.0, right_amp=0.0, seed=2, noise=0.0)
    xy[:, 10, 1] -= 80
    conf[:, 10] = 0.25
    d = track_rule(xy, conf)
    assert d.label == "right" and d.scores["by"] == "height"


def test_track_rule_then_confidence_then_ambiguous():
    xy, conf = track(noise=0.0)  # nothing moves, same height
    conf[:, 9] = 0.5
    d = track_rule(xy, conf)
    assert d.label == "right" and d.scores["by"] == "confidence"
    conf[:] = 0.0
    d = track_rule(xy, conf)
    assert d.label == "ambiguous" and d.scores["by"] == "none"


def test_wrist_height_and_decide_hand():
    xy, conf = track(noise=0.0)
    h, n = wrist_height(xy, conf, 10)
    assert h == pytest.approx(330.0) and n == T
    conf[:, 10] = 0.0
    assert np.isnan(wrist_height(xy, conf, 10)[0])
    assert set(DECISION_RULES) == {"released", "track"}
    xy, conf = track(right_amp=40)
    assert decide_hand(xy, conf, "released").label == decide_hand(xy, conf, "track").label == "right"
    with pytest.raises(ValueError, match="decision"):
        decide_hand(xy, conf, "oracle")


# ------------------------------------------------------------- the decider in the pipeline
def _obs(window_xy, window_conf, track_xy=None, track_conf=None, one_handed=True, dominant="right"):
    from dexavatar.camera import PinholeCamera
    from dexavatar.fitting.observations import SignObservations

    cam = PinholeCamera(500.0, 500.0, 257.0, 150.0, 514, 300, np.eye(3), np.array([0.0, 0.0, 3.0]))
    tr = None if track_xy is None else {"kp2d": track_xy, "conf": track_conf}
    return SignObservations("S", window_xy, window_conf, cam, {"betas": np.zeros(10)}, one_handed=one_handed,
                            dominant=dominant, decision_track=tr)


def test_decide_sees_the_whole_track_with_the_track_rule():
    from dexavatar.fitting.fit import _decide
    from dexavatar.fitting.methods import load_method

    full_xy, full_conf = track(right_amp=40, T=60)
    win_xy, win_conf = track(noise=0.5, T=8, seed=5)   # 8 still frames: nothing to see
    obs = _obs(win_xy, win_conf, full_xy, full_conf)
    assert obs.decision_input()[0].shape == (60, 133, 2)
    track_m = load_method("dexavatar", decision="track")
    released_m = load_method("dexavatar", decision="released")
    d = _decide(obs, track_m)
    assert d["used"] == "right" and d["frames"] == 60 and d["decider"] == "track" and d["by"] == "motion"
    r = _decide(obs, released_m)
    assert r["frames"] == 8 and r["decider"] == "released"
    # a sub-window keeps the whole track; no track: the decider sees the window
    assert obs.take([0, 1, 2]).decision_input()[0].shape == (60, 133, 2)
    assert _decide(_obs(win_xy, win_conf), track_m)["frames"] == 8
    assert _decide(_obs(win_xy, win_conf, one_handed=False), track_m)["used"] is None


def test_decision_track_is_checked():
    xy, conf = track(T=8)
    with pytest.raises(ValueError, match="decision_track"):
        _obs(xy, conf, xy[:, :100], conf[:, :100])
    with pytest.raises(ValueError, match="decision_track"):
        _obs(xy, conf, xy, conf[:4])
    bad = xy.copy()
    bad[2, 10] = np.nan
    o = _obs(xy, conf, bad, conf)
    assert o.decision_track["conf"][2, 10] == 0.0 and np.isfinite(o.decision_track["kp2d"]).all()


def test_presets_accept_the_decision_rules():
    from dexavatar.fitting.methods import load_method

    assert load_method("dexavatar").decision == "track"
    assert load_method("eva_like").decision == "track"
    assert load_method("dexavatar", decision="released").decision == "released"
    with pytest.raises(ValueError, match="decision"):
        load_method("dexavatar", decision="oracle")


# ------------------------------------------------------- evaluation set, metrics and report
@pytest.fixture(scope="module")
def tiny_source(body_model):
    from dexavatar.experiments.fitting_runs import synthetic_source

    return synthetic_source("tiny", body_model, num_signs=6, one_handed=3)


def test_eval_set_one_handed_signs_carry_their_whole_track(tiny_source):
    es = tiny_source.eval_set
    seen = 0
    for s, a, o in zip(es.signs, es.arrays, tiny_source.observations):
        if not s["one_handed"]:
            assert "track_kp2d" not in a and o.decision_track is None
            continue
        seen += 1
        N, T = len(a["track_kp2d"]), len(a["kp2d"])
        assert N > T and a["track_conf"].shape == (N, 133)
        # the kept frames are exactly the fitted detections
        np.testing.assert_array_equal(a["track_kp2d"][a["frame_ids"]], a["kp2d"])
        np.testing.assert_array_equal(a["track_conf"][a["frame_ids"]], a["kp_conf"])
        assert o.decision_input()[0].shape == (N, 133, 2)
    assert seen == 3


def test_hand_decision_metrics_and_the_report_check(tiny_source, tmp_path):
    import json

    from dexavatar.experiments.fitting_runs import decision_report, hand_decision_metrics
    from dexavatar.experiments.report import build_report, check_hand_decision

    m = hand_decision_metrics(tiny_source)
    assert m["hand_decision_n"] == 3 and m["hand_decision_rule"] == "track"
    assert m["hand_decision_correct"] == round(m["hand_decision_accuracy"] * 3)
    assert len(m["hand_decision_wrong"]) == 3 - m["hand_decision_correct"]
    rep = decision_report(tiny_source)
    assert rep["track_rule"]["accuracy"] == pytest.approx(m["hand_decision_accuracy"])
    assert rep["released_rule"]["accuracy"] == pytest.approx(m["hand_decision_released_accuracy"])
    assert hand_decision_metrics(tiny_source, "dexavatar_free_global")["hand_decision_n"] == 3

    low = {"hand_decision_accuracy": 0.5, "hand_decision_n": 4, "hand_decision_correct": 2,
           "hand_decision_rule": "track", "hand_decision_wrong": ["A", "B"]}
    good = {**low, "hand_decision_accuracy": 0.95, "hand_decision_correct": 19, "hand_decision_n": 20,
            "hand_decision_wrong": ["C"]}
    checks = check_hand_decision({"06_main_table": low, "07_ablation_body_prior": good, "00_body_model": {}})
    assert [c["passed"] for c in checks] == [False, True]
    assert checks[0]["line"].startswith("- **FAIL**") and "2/4" in checks[0]["line"]
    for name, metrics in (("06_main_table", low), ("07_ablation_body_prior", good)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps({"data": "embedded synthetic", **metrics}))
    text = build_report(tmp_path).read_text()
    assert "## Checks" in text and "**FAIL**: 06_main_table" in text and "PASS: 07_ablation_body_prior" in text
