"""The sequence schedule of the fit (``schedule: sequence``): windows of frames fitted as one problem,
the temporal term between neighbouring frames inside the batch."""
from __future__ import annotations

import numpy as np
import pytest

from dexavatar.anatomy.poses import demo_pose
from dexavatar.fitting.fit import fit_signs
from dexavatar.fitting.methods import load_method
from test_fit import _camera, _observations

#: cheap: no priors, few iterations, one stage, a strong temporal term
FAST = dict(lbfgs={"iterations": 12}, weights={"temporal": 2000.0, "body_biomech": 0.0})


def _clip(model, T, seed=0, scale=0.05, moved: int | None = None):
    """T frames of one pose (keypoints exact), the init perturbed the same way in every frame;
    ``moved``: that frame's keypoints come from a pose with the right elbow bent further."""
    pose = demo_pose("signer_space", model, batch=T)
    gt = {k: pose[k].numpy().astype(np.float32).copy() for k in ("body_pose", "left_hand_pose", "right_hand_pose")}
    gt["betas"] = np.zeros(10, np.float32)
    if moved is not None:
        gt["body_pose"][moved, 18, 1] += 0.6  # body_pose row 18 = joint 19, the right elbow
    rng = np.random.default_rng(seed)
    noise = rng.normal(0, scale, gt["body_pose"].shape[1:]).astype(np.float32)
    init = {k: v.copy() for k, v in gt.items()}
    init["body_pose"] = (pose["body_pose"].numpy() + noise[None]).astype(np.float32)
    return _observations(model, gt, _camera(model), init)


def _method(preset, **kw):
    return load_method(preset, **{**FAST, **kw})


def test_sequence_couples_neighbours_both_ways(body_model, no_prior_preset):
    """Changing frame 2's keypoints moves frames 1 and 3 in a sequence window (the temporal term
    is live between them); frame after frame, it cannot move frame 1 (fitted before frame 2)."""
    T = 4
    base, moved = _clip(body_model, T), _clip(body_model, T, moved=2)
    seq = _method(no_prior_preset, schedule="sequence", window=T)
    frm = _method(no_prior_preset, schedule="frame")
    a, b = (fit_signs([o], seq, body_model, priors={"body": None, "hand": None}, progress=False)[0] for o in (base, moved))
    d = np.abs(a.params["body_pose"] - b.params["body_pose"]).max(axis=(1, 2))
    assert d[2] > 0.05, f"frame 2 should follow its moved keypoints (moved {d[2]:.4f} rad)"
    assert d[1] > 1e-3 and d[3] > 1e-3, f"sequence: neighbours of frame 2 did not move ({d})"
    fa, fb = (fit_signs([o], frm, body_model, priors={"body": None, "hand": None}, progress=False)[0] for o in (base, moved))
    df = np.abs(fa.params["body_pose"] - fb.params["body_pose"]).max(axis=(1, 2))
    assert df[1] < 1e-6, f"frame schedule: frame 1 is fitted before frame 2 and must not change ({df})"


def test_identical_frames_give_identical_fits(body_model, no_prior_preset):
    T = 6
    obs = _clip(body_model, T)
    r = fit_signs([obs], _method(no_prior_preset, schedule="sequence", window=0), body_model,
                  priors={"body": None, "hand": None}, progress=False)[0]
    bp = r.params["body_pose"]
    assert np.abs(bp - bp[:1]).max() < 2e-3, np.abs(bp - bp[:1]).max(axis=(1, 2))
    assert np.isfinite(bp).all() and not any(r.flags)


def test_windows_are_chained_and_packed(body_model, no_prior_preset):
    """Two signs of 5 frames, windows of 2: frames 0-1, 2-3, 4 of each sign; every frame fitted,
    the temporal term recorded for every frame, and a window's first frame is pulled to the
    previous window's last fit (its temporal term is small when the clip does not move)."""
    obs = [_clip(body_model, 5, seed=s) for s in (0, 1)]
    for i, o in enumerate(obs):
        o.name = f"s{i}"
    m = _method(no_prior_preset, schedule="sequence", window=2, batch_size=4)
    res = fit_signs(obs, m, body_model, priors={"body": None, "hand": None}, progress=False)
    for r in res:
        assert r.num_frames == 5 and set(r.history["frame"]) == set(range(5))
        last = r.history.groupby("frame").tail(1).set_index("frame")["temporal"]
        assert (last >= 0).all() and np.isfinite(last).all()


def test_a_window_fits_the_same_alone_and_packed_with_another(body_model64, no_prior_preset):
    """Sequence schedule with the per-problem LBFGS: a sign's window is one problem (its frames
    coupled by the temporal term), packed beside another sign's window in one batch or alone."""
    obs = [_clip(body_model64, 4, seed=s, moved=2 if s else None) for s in (0, 1)]
    for i, o in enumerate(obs):
        o.name = f"s{i}"
    m = _method(no_prior_preset, schedule="sequence", window=4, batch_size=8, lbfgs={"optimizer": "batched"})
    none = {"body": None, "hand": None}
    alone = fit_signs(obs[:1], m, body_model64, priors=none, progress=False)[0]
    packed = fit_signs(obs, m, body_model64, priors=none, progress=False)[0]
    assert np.abs(alone.params["body_pose"] - packed.params["body_pose"]).max() < 1e-9


def test_sequence_preset_errors(no_prior_preset):
    with pytest.raises(ValueError, match="temporal: true"):
        load_method(no_prior_preset, schedule="sequence", temporal=False)
    with pytest.raises(ValueError, match="schedule must be"):
        load_method(no_prior_preset, schedule="windows")
    with pytest.raises(ValueError, match="window must be"):
        load_method(no_prior_preset, schedule="sequence", window=-1)


def test_default_schedule_keeps_the_cache_key():
    """The released presets do not name the new keys in to_dict (their fit caches stay valid)."""
    d = load_method("dexavatar").to_dict()
    assert "schedule" not in d and "window" not in d
    assert load_method("dexavatar", schedule="sequence").to_dict()["schedule"] == "sequence"


def test_fit_video_schedule_choice():
    """fit-video: the measured default (VIDEO_SCHEDULE_DEFAULT) for temporal presets, 'frame' on
    request, --iterations kept, a preset's own sequence kept, independent presets untouched."""
    from dexavatar.video.fit_video import VIDEO_SCHEDULE_DEFAULT, _with_schedule

    d = _with_schedule(load_method("dexavatar"), None, None)
    assert (d.schedule, d.window, d.lbfgs["iterations"]) == ("sequence", VIDEO_SCHEDULE_DEFAULT["window"],
                                                            VIDEO_SCHEDULE_DEFAULT["iterations"])
    f = _with_schedule(load_method("dexavatar"), "frame", None)
    assert f.schedule == "frame" and f.lbfgs["iterations"] == 30
    k = _with_schedule(load_method("dexavatar", lbfgs={"iterations": 3}), None, 8, keep_iterations=True)
    assert (k.schedule, k.window, k.lbfgs["iterations"]) == ("sequence", 8, 3)
    s = _with_schedule(load_method("dexavatar_sequence"), None, None)
    assert (s.window, s.lbfgs["iterations"], s.batch_size) == (16, 60, 16)
    assert not _with_schedule(load_method("smplifyx"), None, None).temporal
    with pytest.raises(ValueError, match="temporal preset"):
        _with_schedule(load_method("smplifyx"), "sequence", None)
    with pytest.raises(ValueError, match="window must be"):
        _with_schedule(load_method("dexavatar"), "sequence", -2)
