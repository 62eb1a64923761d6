"""Ready priors (dexavatar.priors.ready): the checkpoints shipped with the kit, their use by
fit / fit-video when results/checkpoints lacks them, and ``dexavatar train-priors``."""
from __future__ import annotations

import time

import pytest
import torch

from dexavatar.priors import ready
from dexavatar.priors.ready import SHIPPED_PRIORS, compare_checkpoints, shipped_dir, shipped_manifest


def _no_training(monkeypatch):
    """Any prior training fails the test."""
    import dexavatar.experiments.fitting_runs as fitting_runs
    import dexavatar.priors as priors_pkg
    import dexavatar.priors.explore as explore

    def boom(*a, **k):
        raise AssertionError("a prior was trained; the shipped one should have been used")

    for module in (explore, ready, fitting_runs):  # every module that calls it (imported at module level)
        monkeypatch.setattr(module, "load_or_train_prior", boom)
    monkeypatch.setattr(explore, "train_prior", boom)
    monkeypatch.setattr(priors_pkg, "train_prior", boom)
    monkeypatch.setattr(ready, "train_checkpoint", boom)


def test_shipped_files_match_the_manifest():
    from dexavatar.priors import load_checkpoint
    from dexavatar.priors.models import prior_config_from_name

    man = shipped_manifest()["priors"]
    assert set(SHIPPED_PRIORS) <= set(man)
    total = 0
    for name in SHIPPED_PRIORS:
        e = man[name]
        path = shipped_dir() / e["file"]
        assert path.is_file() and path.stat().st_size == e["bytes"]
        assert ready._sha256(path) == e["sha256"], f"{path} changed without its manifest entry"
        _, cfg, meta = load_checkpoint(path, expected_config=prior_config_from_name(name))
        assert meta["data_hash"] == e["data_hash"] and meta["train_config"].profile == e["budget"] == "fit"
        total += path.stat().st_size
    assert total < 12e6, f"shipped priors take {total / 1e6:.1f} MB"


def test_load_priors_takes_the_shipped_ones_and_says_so_once(tmp_path, monkeypatch, capsys):
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    monkeypatch.setattr(ready, "_announced", set())
    _no_training(monkeypatch)
    m = load_method("dexavatar")
    t0 = time.perf_counter()
    p = load_priors(m, None, train_if_missing="fit", shipped=True)
    assert time.perf_counter() - t0 < 60
    assert p["body"].latent_dim == 33 and p["hand"].latent_dim == 23
    load_priors(m, None, train_if_missing="quick", shipped=True)
    err = capsys.readouterr().err
    assert err.count("shipped with the kit") == 2 and SHIPPED_PRIORS[0] in err  # once per prior
    assert not (tmp_path / "results" / "checkpoints").exists()  # nothing written
    # the notebooks' default (shipped=False) trains its own
    with pytest.raises(AssertionError, match="a prior was trained"):
        load_priors(m, None, train_if_missing="tiny")
    # a budget above the shipped one's trains too
    with pytest.raises(AssertionError, match="a prior was trained"):
        load_priors(m, None, train_if_missing="full", shipped=True)


def test_fit_video_without_checkpoints_starts_without_training(body_model, tmp_path, monkeypatch, capsys):
    from dexavatar.render import rendering_available
    from dexavatar.video.demo import demo_clip
    from dexavatar.video.fit_video import fit_video

    if not rendering_available():
        pytest.skip("needs off-screen rendering for the demo clip")
    pytest.importorskip("mediapipe")
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    monkeypatch.setattr(ready, "_announced", set())
    clip = demo_clip(tmp_path / "signer.mp4", body_model, frames=2)
    _no_training(monkeypatch)
    fit = fit_video(clip, out=None, body_model=body_model, progress=False, export=False, videos=False,
                    hand_fallback=False, method_overrides={"lbfgs": {"iterations": 2}})
    assert fit.report["frames"] == 2 and fit.result.params["body_pose"].shape == (2, 21, 3)
    assert "shipped with the kit" in capsys.readouterr().err


def test_compare_checkpoints_same_and_differs(body_model, tmp_path):
    """Two trainings of one prior at the tiny budget are the same; a changed weight differs."""
    from dexavatar.priors import load_checkpoint, save_checkpoint
    from dexavatar.priors.models import prior_config_from_name

    name = SHIPPED_PRIORS[1]  # the hand prior (smaller corpus)
    cfg = prior_config_from_name(name)
    ref = tmp_path / "ref"
    ready.train_checkpoint(cfg, "tiny", body_model, ref / f"{name}.pt")
    ready.write_shipped_manifest(ref, [name])
    reports = ready.train_priors(names=[name], reference=ref, check=True, body_model=body_model, progress=False)
    (r,) = reports
    assert r["verdict"] == "same", r
    assert r["budget"] == "tiny" and r["path"] is None and r["max_abs_weight_diff"] == 0.0
    model, c, meta = load_checkpoint(ref / f"{name}.pt")
    with torch.no_grad():
        next(model.parameters()).add_(1e-3)
    save_checkpoint(tmp_path / "changed.pt", model, c, meta["train_config"], meta["data_hash"])
    d = compare_checkpoints(ref / f"{name}.pt", tmp_path / "changed.pt")
    assert d["verdict"] == "differs" and d["differences"] == ["weights"] and d["max_abs_weight_diff"] > 5e-4
    save_checkpoint(tmp_path / "otherdata.pt", model, c, meta["train_config"], "0" * 64)
    assert compare_checkpoints(ref / f"{name}.pt", tmp_path / "otherdata.pt")["differences"] == ["data_hash", "weights"]


def test_cli_train_priors_usage_errors(capsys):
    from dexavatar.cli import main

    assert main(["train-priors", "--names", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
    assert main(["train-priors", "--check", "--out", "x"]) == 2


def test_find_prior_takes_the_strongest_and_never_a_weaker_one(tmp_path, monkeypatch):
    """The lookup by budget: a tiny checkpoint in results/checkpoints never takes over the shipped
    (fit) one, a stronger one (full) does, a tie goes to results/checkpoints; without shipped
    priors (the reproduce run) only results/checkpoints counts."""
    import dataclasses
    import shutil

    from dexavatar import paths
    from dexavatar.priors import build_prior, load_checkpoint, save_checkpoint, train_config
    from dexavatar.priors.ready import find_prior

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    name = SHIPPED_PRIORS[1]
    shipped = shipped_dir() / f"{name}.pt"
    assert find_prior(name, "fit")["source"] == "shipped"
    assert find_prior(name, "fit", shipped=False) is None
    assert find_prior(name, "full") is None  # nothing that strong: train
    model, cfg, meta = load_checkpoint(shipped)
    path = paths.checkpoint_path(name)
    path.parent.mkdir(parents=True)
    for budget, at_least, source in (("tiny", "tiny", "shipped"), ("tiny", None, "shipped"), ("quick", "quick", "shipped"),
                                     ("fit", "fit", "results"), ("full", "fit", "results"), ("full", "full", "results")):
        save_checkpoint(path, model, cfg, train_config(budget), meta["data_hash"])
        found = find_prior(name, at_least)
        assert found["source"] == source and found["train_profile"] == (budget if source == "results" else "fit"), \
            (budget, at_least, found)
    save_checkpoint(path, model, cfg, train_config("tiny"), meta["data_hash"])
    assert find_prior(name, None, shipped=False)["source"] == "results"  # what is there (the reproduce run's rule)
    assert find_prior(name, "quick", shipped=False) is None
    other = dataclasses.replace(cfg, c6=cfg.c6 + 1.0)  # another configuration under the name: never taken
    save_checkpoint(path, build_prior(other), other, train_config("full"), meta["data_hash"])
    assert find_prior(name, "fit")["source"] == "shipped"
    shutil.rmtree(path.parent)


def test_every_shipped_prior_is_float32_and_small():
    from dexavatar.priors import load_checkpoint

    for name in SHIPPED_PRIORS:
        model, _, _ = load_checkpoint(shipped_dir() / shipped_manifest()["priors"][name]["file"])
        dtypes = {p.dtype for p in model.parameters()}
        assert dtypes == {torch.float32}, (name, dtypes)
        assert (shipped_dir() / f"{name}.pt").stat().st_size < 4e6, name
