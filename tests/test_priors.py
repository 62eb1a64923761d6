"""Pose priors (paper §3.3): networks, loss terms, data variants, training, checkpoints, evaluation.

Tiny networks (width 64) and tiny corpora keep the whole file to a few tens of seconds on 2 cores.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import roma
import torch

from conftest import assert_close
from dexavatar.anatomy import (
    body_angles_to_pose,
    body_frames,
    filter_body,
    hand_angles_to_pose,
    hand_frames,
    load_body_limits,
    load_hand_limits,
    mirror_hand_pose,
    violations,
)
from dexavatar.priors import (
    DEFAULT_WEIGHTS,
    PRIOR_TERMS,
    PoseVAE,
    PriorConfig,
    TrainConfig,
    VPoserLike,
    biomech_term,
    build_prior,
    canonical_rotvec,
    data_hash,
    evaluate_prior,
    kl_term,
    load_checkpoint,
    loss_context,
    mesh_term,
    mesh_vertex_ids,
    mirror_rotmat,
    orth_term,
    prior_dataset,
    prior_loss,
    recon_term,
    reconstruction_errors,
    sample_violation_rate,
    save_checkpoint,
    train_prior,
    weight_l2_term,
)


def _orthonormal(R: torch.Tensor, atol: float) -> None:
    eye = torch.eye(3, dtype=R.dtype).expand_as(R)
    assert_close(R @ R.transpose(-1, -2), eye, atol=atol, what="R R^T")
    assert_close(torch.linalg.det(R), torch.ones(R.shape[:-2], dtype=R.dtype), atol=atol, what="det R")


# ------------------------------------------------------------------------------------------
# networks
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make, J, L", [
    (lambda: PoseVAE(21, 33, width=64), 21, 33),   # SignBPoser layout
    (lambda: PoseVAE(15, 23, width=64), 15, 23),   # SignHPoser layout
    (lambda: VPoserLike(32, width=64), 21, 32),    # generic
])
def test_model_output_shapes(make, J, L):
    torch.manual_seed(0)
    model = make().eval()
    x = torch.randn(5, J, 3) * 0.3
    q = model.encode(x)
    assert isinstance(q, torch.distributions.Normal)
    assert q.mean.shape == (5, L) and q.stddev.shape == (5, L) and bool((q.stddev > 0).all())
    assert_close(model.encode(x.reshape(5, J * 3)).mean, q.mean, what="flat input")
    out = model(x)
    assert out["pose"].shape == (5, J, 3) and out["rotmat"].shape == (5, J, 3, 3)
    assert out["raw6d"].shape == (5, J, 3, 2) and out["z"].shape == (5, L) and out["q_z"].mean.shape == (5, L)
    dec = model.decode(torch.zeros(2, L))
    assert dec["pose"].shape == (2, J, 3)
    s1 = model.sample(7, generator=torch.Generator().manual_seed(3))
    s2 = model.sample(7, generator=torch.Generator().manual_seed(3))
    assert s1["pose"].shape == (7, J, 3) and torch.equal(s1["pose"], s2["pose"])
    with pytest.raises(ValueError, match=f"\\(B, {J}, 3\\)"):
        model.encode(torch.zeros(2, J + 1, 3))
    with pytest.raises(ValueError, match="latent"):
        model.decode(torch.zeros(2, L + 1))


def test_paper_architecture_sizes():
    body = PoseVAE(21, 33)
    lin = [m for m in body.encoder_net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(63, 512), (512, 512), (512, 66)]
    lin = [m for m in body.decoder_net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in lin] == [(33, 512), (512, 512), (512, 126)]
    assert any(isinstance(m, torch.nn.LeakyReLU) for m in body.modules())
    vp = VPoserLike()
    kinds = [type(m).__name__ for m in vp.encoder_net]
    assert kinds == ["BatchNorm1d", "Linear", "LeakyReLU", "BatchNorm1d", "Dropout", "Linear", "Linear"]
    assert [type(m).__name__ for m in vp.decoder_net] == ["Linear", "LeakyReLU", "Dropout", "Linear", "LeakyReLU", "Linear"]
    assert vp.decoder_net[-1].out_features == 126 and vp.mu.out_features == 32
    assert isinstance(build_prior(PriorConfig("generic", "u")), VPoserLike)
    hp = build_prior(PriorConfig("hand"))
    assert isinstance(hp, PoseVAE) and (hp.num_joints, hp.latent_dim) == (15, 23)


def test_decoded_rotations_are_orthonormal():
    torch.manual_seed(1)
    model = PoseVAE(21, 8, width=64).double()
    out = model.decode(torch.randn(50, 8, dtype=torch.float64) * 3.0)
    _orthonormal(out["rotmat"], atol=1e-10)
    assert_close(roma.rotvec_to_rotmat(out["pose"]), out["rotmat"], atol=1e-8, what="pose vs rotmat")
    untrained = PoseVAE(21, 8, width=64).decode(torch.zeros(1, 8))["pose"]
    assert float(untrained.detach().norm(dim=-1).max()) < 0.5  # the decoder starts near the rest pose


def test_one_hand_network_for_both_hands():
    torch.manual_seed(2)
    model = PoseVAE(15, 6, width=32).double()
    left = torch.randn(4, 15, 3, dtype=torch.float64) * 0.4
    assert_close(model.encode_hand(left, "left").mean, model.encode(mirror_hand_pose(left)).mean, what="left encode")
    assert_close(model.encode_hand(left, "right").mean, model.encode(left).mean, what="right encode")
    z = torch.randn(4, 6, dtype=torch.float64)
    right_out, left_out = model.decode_hand(z, "right"), model.decode_hand(z, "left")
    assert_close(left_out["pose"], mirror_hand_pose(right_out["pose"]), what="left decode = mirrored right")
    assert_close(left_out["rotmat"], roma.rotvec_to_rotmat(left_out["pose"]), atol=1e-8, what="left rotmat")
    assert_close(mirror_rotmat(mirror_rotmat(right_out["rotmat"])), right_out["rotmat"], what="mirror twice")
    both = model.decode_hands(z, z[:3])  # one pass of the network for both hands (the fit's)
    assert_close(both["left"], left_out["rotmat"], what="decode_hands left")
    assert_close(both["right"], right_out["rotmat"][:3], what="decode_hands right")
    assert "pose" not in model.decode(z, rotvec=False)
    with pytest.raises(ValueError, match="side"):
        model.encode_hand(left, "middle")
    with pytest.raises(ValueError, match="15-joint"):
        PoseVAE(21, 4, width=16).encode_hand(torch.zeros(1, 21, 3), "left")


def test_prior_config_defaults():
    body, hand = PriorConfig("body", "f"), PriorConfig("hand", "f+bio", c6=2.5)
    assert body.weights == DEFAULT_WEIGHTS["body"] == (0.001, 0.999, 0.999, 0.01, 0.0001, 1.5)
    assert hand.weights == (0.0001, 0.999, 0.999, 0.01, 0.0001, 2.5)
    assert (body.latent_dim, hand.latent_dim, PriorConfig("generic", "u").latent_dim) == (33, 23, 32)
    assert not body.use_biomech and hand.use_biomech and not PriorConfig("body", "u").use_biomech
    assert PriorConfig("body", "f+bio").use_biomech and hand.limits == "kit" and body.limits == "released"
    assert hand.name == "signhposer_f+bio_z23_b2.5" and body.name == "signbposer_f_z33"
    assert PriorConfig.from_dict(hand.to_dict()) == hand
    with pytest.raises(ValueError, match="variant"):
        PriorConfig("generic", "f")
    with pytest.raises(ValueError, match="kind"):
        PriorConfig("face")


# ------------------------------------------------------------------------------------------
# loss terms
# ------------------------------------------------------------------------------------------
def test_orth_term_zero_exactly_for_orthonormal_raw_output():
    R = roma.random_rotmat((6, 21), dtype=torch.float64)
    raw = R[..., :2]  # orthonormal a1, a2
    assert float(orth_term(raw)) < 1e-24
    assert float(orth_term(2.0 * raw)) > 1.0  # scaled: same Gram-Schmidt rotation, positive term
    sheared = raw.clone()
    sheared[..., 1] = sheared[..., 1] + 0.3 * sheared[..., 0]
    assert float(orth_term(sheared)) > 0.1
    assert_close(roma.special_gramschmidt(sheared), R, atol=1e-10, what="GS ignores what orth penalises")
    one = torch.zeros(1, 1, 3, 2, dtype=torch.float64)
    one[0, 0, :, 0] = torch.tensor([1.0, 0.0, 0.0])
    one[0, 0, :, 1] = torch.tensor([0.0, 2.0, 0.0])  # |a2| = 2: (4-1)^2 + (|a1 x a2|^2 - 1)^2 = 9 + 9
    assert math.isclose(float(orth_term(one)), 18.0)


def test_kl_term():
    z = torch.zeros(4, 7)
    assert float(kl_term(torch.distributions.Normal(z, torch.ones_like(z)))) == 0.0
    q = torch.distributions.Normal(torch.randn(4, 7), torch.rand(4, 7) + 0.2)
    ref = torch.distributions.kl_divergence(q, torch.distributions.Normal(0.0, 1.0)).sum(-1).mean()
    assert_close(kl_term(q), ref, atol=1e-5, what="KL")
    assert float(kl_term(q)) > 0


def test_recon_mesh_and_weight_terms():
    a = torch.randn(3, 21, 3)
    assert float(recon_term(a, a)) == 0.0
    assert math.isclose(float(recon_term(a + 0.1, a)), 63 * 0.01, rel_tol=1e-4)
    v = torch.randn(3, 10, 3)
    assert math.isclose(float(mesh_term(v + torch.tensor([0.01, 0.0, 0.0]), v)), 1.0, rel_tol=1e-4)  # 1 cm -> 1 cm^2
    lin = torch.nn.Linear(2, 2)
    with torch.no_grad():
        lin.weight.fill_(1.0)
        lin.bias.fill_(5.0)
    assert float(weight_l2_term(torch.nn.Sequential(lin, torch.nn.BatchNorm1d(2))).detach()) == 4.0


def test_biomech_term_zero_inside_positive_outside(body_model64):
    body_ctx = loss_context(PriorConfig("body", "f+bio"), body_model64)
    lim = load_body_limits()
    rng = np.random.default_rng(0)
    inside = lim.lo + (lim.hi - lim.lo) * rng.uniform(0.2, 0.8, (16, 6, 3))
    pose = body_angles_to_pose(torch.as_tensor(inside), body_frames(body_model64))
    assert float(biomech_term(pose, body_ctx)) == 0.0
    outside = inside.copy()
    outside[:, 0, 2] = lim.hi[0, 2] + 20.0  # left shoulder elevated 20 degrees past its bound
    pose_out = body_angles_to_pose(torch.as_tensor(outside), body_frames(body_model64)).requires_grad_(True)
    value = biomech_term(pose_out, body_ctx)
    # positive, and at most the 20-degree excess of this triple (the other Euler triple of the
    # same rotation may break its bounds by less; the penalty judges the closer one)
    assert 0.01 < float(value.detach()) <= math.radians(20.0) ** 2 + 1e-9
    value.backward()
    assert float(pose_out.grad.abs().sum()) > 0 and bool(torch.isfinite(pose_out.grad).all())

    hand_ctx = loss_context(PriorConfig("hand", "f+bio"), body_model64)
    hl = load_hand_limits()
    ang = hl.lo + (hl.hi - hl.lo) * rng.uniform(0.3, 0.7, (8, 15, 3))
    ang[..., 1] = 0.5 * (hl.lo[..., 1] + hl.hi[..., 1])  # splay mid-range (its bound may scale with bend)
    hpose = hand_angles_to_pose(torch.as_tensor(ang), "right", hand_frames(body_model64))
    assert float(biomech_term(hpose, hand_ctx)) == 0.0
    ang[:, 3, 2] = hl.lo[3, 2] - 30.0  # middle MCP hyperextended
    hpose = hand_angles_to_pose(torch.as_tensor(ang), "right", hand_frames(body_model64))
    assert float(biomech_term(hpose, hand_ctx)) > 0.2


def test_prior_loss_terms_and_gradients(body_model):
    torch.manual_seed(0)
    for kind, J in (("body", 21), ("hand", 15), ("generic", 21)):
        cfg = PriorConfig(kind, "f+bio" if kind != "generic" else "u", width=32, latent_dim=4, mesh_vertices=50)
        model = build_prior(cfg)
        batch = canonical_rotvec(torch.randn(6, J, 3) * 0.3)
        batch[0] = 0.0  # the rest pose: rotvec / Euler gradients must stay finite at identity
        total, terms = prior_loss(model, batch, cfg, body_model, sample=False)
        assert set(terms) == {*PRIOR_TERMS, "total"}
        weighted = sum(w * float(terms[k]) for k, w in zip(PRIOR_TERMS, cfg.weights) if k != "biomech" or cfg.use_biomech)
        assert math.isclose(float(total.detach()), weighted, rel_tol=1e-5)
        total.backward()
        grads = [p.grad for p in model.parameters() if p.grad is not None]
        assert grads and all(bool(torch.isfinite(g).all()) for g in grads), kind
    ids = mesh_vertex_ids(body_model, "hand", 0)
    assert len(ids) > 100 and len(mesh_vertex_ids(body_model, "hand", 60)) == 60
    assert torch.equal(mesh_vertex_ids(body_model, "body", 600, seed=0), mesh_vertex_ids(body_model, "body", 600, seed=0))


# ------------------------------------------------------------------------------------------
# training, determinism, checkpoints
# ------------------------------------------------------------------------------------------
def _toy_body_poses(n: int, seed: int = 0) -> torch.Tensor:
    """n body poses on one fixed 3-factor manifold of arm motion (shoulders, elbows, wrists),
    ~0.3-0.8 rad; ``seed`` picks the coefficients (the basis is always the same)."""
    basis = torch.randn(3, 6, 3, generator=torch.Generator().manual_seed(1234)) * 0.35
    coef = torch.rand(n, 3, generator=torch.Generator().manual_seed(seed)) * 2 - 1
    pose = torch.zeros(n, 21, 3)
    pose[:, 15:21] = torch.einsum("nk,kjc->njc", coef, basis) + torch.tensor([0.0, 0.0, 0.6]).expand(6, 3)
    return canonical_rotvec(pose)


TOY_PRIOR = dict(kind="body", variant="f", latent_dim=6, width=64, mesh_vertices=100)


def test_training_learns_the_toy_corpus(body_model):
    dev = _toy_body_poses(128, seed=1)  # unseen poses of the same manifold
    data = {"train": _toy_body_poses(384, seed=0), "dev": dev}
    cfg = PriorConfig(**TOY_PRIOR)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        untrained = build_prior(cfg)
    before = reconstruction_errors(untrained, dev, "body", body_model)["mpjpe_mm"]
    # predicting the mean pose for every frame: the error of a prior that ignores its input
    mean_pose = canonical_rotvec(data["train"].mean(0, keepdim=True)).expand_as(dev)
    out_mean = body_model(body_pose=mean_pose, vertices=False).joints[:, :22]
    out_dev = body_model(body_pose=dev, vertices=False).joints[:, :22]
    mean_baseline = 1000 * float((out_mean - out_dev).norm(dim=-1).mean())
    result = train_prior(cfg, TrainConfig(epochs=40, batch_size=32, max_train_frames=None, seed=0), data,
                         body_model, progress=False)  # 480 Adam steps at the paper's lr 1e-3
    after = reconstruction_errors(result.model, dev, "body", body_model)["mpjpe_mm"]
    h = result.history
    assert len(h) == 40 and {"train_total", "dev_total", "dev_mesh", "train_orth", "seconds"} <= set(h.columns)
    assert h["dev_total"].iloc[-1] < 0.2 * h["dev_total"].iloc[0]
    # Thresholds: a prior that ignores its input scores the mean-pose baseline (~21 mm here) and
    # the untrained network, which decodes near the rest pose, ~57 mm. One that has learned the
    # 3-factor manifold must reconstruct unseen poses of it far better than either: below 35 % of
    # the mean-pose error and 25 % of the untrained error, and below 10 mm (it reaches ~5 mm;
    # 3 mm with 50 % more steps, so the margin is convergence, not luck).
    assert after < 0.35 * mean_baseline, (after, mean_baseline)
    assert after < 0.25 * before, (after, before)
    assert after < 10.0, after
    assert result.samples_per_s > 0 and result.train_frames == 384 and result.best_epoch == 40


def test_training_is_deterministic(body_model):
    data = {"train": _toy_body_poses(192), "dev": _toy_body_poses(64, seed=1)}
    tc = TrainConfig(epochs=2, batch_size=64, max_train_frames=None, seed=3)
    for cfg in (PriorConfig(**TOY_PRIOR), PriorConfig("generic", "u", latent_dim=4, width=32, mesh_vertices=50)):
        state = torch.get_rng_state()
        a = train_prior(cfg, tc, data, body_model, progress=False)
        b = train_prior(cfg, tc, data, body_model, progress=False)
        assert torch.equal(torch.get_rng_state(), state)  # the caller's RNG is left alone
        sa, sb = a.model.state_dict(), b.model.state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa), cfg.kind
        cols = [c for c in a.history.columns if c != "seconds"]
        assert a.history[cols].equals(b.history[cols])
        c = train_prior(cfg, TrainConfig(epochs=2, batch_size=64, max_train_frames=None, seed=4), data, body_model,
                        progress=False)
        assert not torch.equal(c.model.state_dict()["decoder_net.0.weight"], sa["decoder_net.0.weight"])


def test_early_stopping_keeps_the_best_epoch(body_model):
    data = {"train": _toy_body_poses(128), "dev": _toy_body_poses(64, seed=1)}
    r = train_prior(PriorConfig(**TOY_PRIOR), TrainConfig(epochs=30, batch_size=64, max_train_frames=None,
                                                          patience=1, min_delta=1e9), data, body_model, progress=False)
    assert r.stopped_early and len(r.history) == 2 and r.best_epoch == 1


def test_checkpoint_round_trip_and_refusals(body_model, tmp_path):
    data = {"train": _toy_body_poses(128), "dev": _toy_body_poses(32, seed=1), "test": _toy_body_poses(32, seed=2)}
    cfg = PriorConfig(**TOY_PRIOR)
    tc = TrainConfig(epochs=1, batch_size=64, max_train_frames=None)
    r = train_prior(cfg, tc, data, body_model, progress=False)
    h = data_hash(data)
    path = save_checkpoint(tmp_path / "ckpt" / "prior.pt", r.model, cfg, tc, h, r.history, extra={"note": "toy"})
    model, cfg2, meta = load_checkpoint(path, expected_data_hash=h, expected_config=cfg)
    assert cfg2 == cfg and meta["train_config"] == tc and meta["data_hash"] == h and meta["extra"] == {"note": "toy"}
    assert list(meta["history"].columns) == list(r.history.columns)
    assert np.allclose(meta["history"].to_numpy(), r.history.to_numpy())
    x, z = data["dev"], torch.randn(5, cfg.latent_dim)
    assert torch.equal(model.encode(x).mean, r.model.encode(x).mean)
    assert torch.equal(model.decode(z)["pose"], r.model.decode(z)["pose"])

    other = dict(data, train=data["train"][1:])
    assert data_hash(other) != h and data_hash(data) == h
    with pytest.raises(ValueError, match=r"prior\.pt.*hash"):
        load_checkpoint(path, expected_data_hash=data_hash(other))
    with pytest.raises(ValueError, match=r"prior\.pt.*latent_dim: checkpoint 6, expected 7"):
        load_checkpoint(path, expected_config=PriorConfig(**{**TOY_PRIOR, "latent_dim": 7}))
    wrong = tmp_path / "wrong.pt"
    save_checkpoint(wrong, PoseVAE(21, 6, width=32), cfg, tc, h)  # weights of width 32, config says 64
    with pytest.raises(ValueError, match=r"wrong\.pt.*do not match.*shape mismatch"):
        load_checkpoint(wrong)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        load_checkpoint(tmp_path / "missing.pt")


# ------------------------------------------------------------------------------------------
# data variants and evaluation
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_corpora(body_model, tmp_path_factory):
    from dexavatar.synthetic.corpora import generate_corpus

    root = tmp_path_factory.mktemp("prior_corpora")
    generate_corpus("body", "tiny", root / "body", model=body_model, progress=False, num_signers=3, signs_per_sequence=2)
    generate_corpus("hand", "tiny", root / "hand", model=body_model, progress=False, num_words=1)
    return root


def test_body_data_variants(body_model, tiny_corpora):
    from dexavatar.synthetic.corpora import load_corpus

    path = str(tiny_corpora / "body")
    u = prior_dataset("body", "u", body_model, corpus_path=path)
    f = prior_dataset("body", "f", body_model, corpus_path=path)
    seqs = load_corpus(path)
    train = [s for s in seqs if s.meta["split"] == "train"]
    assert u["train"].shape == (sum(len(s) for s in train), 21, 3)
    keep = filter_body(torch.as_tensor(np.concatenate([s.body_pose for s in train])), body_frames(body_model),
                       load_body_limits()).keep
    assert 0 < len(f["train"]) == keep.sum() < len(u["train"])
    assert torch.equal(f["train"], u["train"][torch.as_tensor(keep)])  # f = the frames of u that pass
    dev = [s for s in seqs if s.meta["split"] == "dev"]
    clean = canonical_rotvec(torch.as_tensor(np.concatenate([s.frame_data["clean_body_pose"] for s in dev])))
    assert torch.equal(u["dev"], clean) and torch.equal(f["dev"], clean)  # DEV: clean poses for every variant
    assert u["info"]["eval_poses"] == "clean" and 0 < f["info"]["kept_share"] < 1
    assert float(u["train"].norm(dim=-1).max()) <= math.pi + 1e-5
    sub = prior_dataset("body", "u", body_model, corpus_path=path, max_train_frames=20, max_eval_frames=10)
    step = sub["info"]["frame_step"]
    assert len(sub["train"]) <= 20 and torch.equal(sub["train"], u["train"][::step]) and len(sub["dev"]) <= 10
    assert data_hash(u) == data_hash(prior_dataset("body", "u", body_model, corpus_path=path)) != data_hash(f)


def test_body_data_from_a_filtered_folder(body_model, tiny_corpora, tmp_path):
    from dexavatar.priors import cleaning
    from dexavatar.synthetic.corpora import load_corpus

    path = str(tiny_corpora / "body")
    seqs = load_corpus(path)
    frames = cleaning.stack_body_frames(seqs)
    keep = filter_body(frames.body_pose, body_frames(body_model), load_body_limits()).keep
    out = cleaning.write_filtered_corpus(seqs, keep, tmp_path / "filtered", source=path)  # what notebook 01 writes
    f = prior_dataset("body", "f", body_model, corpus_path=path)
    g = prior_dataset("body", "f", body_model, corpus_path=path, filtered_path=str(out))
    assert torch.equal(g["train"], f["train"]) and torch.equal(g["dev"], f["dev"])
    assert g["info"]["cleaning"].startswith("read from")


def test_hand_data_variants(body_model, tiny_corpora):
    from dexavatar.synthetic.corpora import load_corpus

    path = str(tiny_corpora / "hand")
    u = prior_dataset("hand", "u", body_model, corpus_path=path)
    f = prior_dataset("hand", "f+bio", body_model, corpus_path=path)
    seqs = [s for s in load_corpus(path) if s.meta["split"] == "train"]
    n = sum(len(s) for s in seqs)
    assert u["train"].shape == f["train"].shape == (2 * n, 15, 3)
    left = torch.as_tensor(np.concatenate([s.left_hand_pose for s in seqs]))
    assert_close(u["train"][:n], canonical_rotvec(mirror_hand_pose(left)), atol=1e-6, what="mirrored left hands")
    ex_u = violations(_hand_angles(u["train"], body_model), load_hand_limits(), tolerance=1e-2)
    ex_f = violations(_hand_angles(f["train"], body_model), load_hand_limits(), tolerance=1e-2)
    assert bool((ex_u != 0).any()) and not bool((ex_f != 0).any())  # rectified: inside the bounds
    assert u["info"]["eval_poses"] == "clean" and torch.equal(u["dev"], f["dev"])


def _hand_angles(pose, model):
    from dexavatar.anatomy import closest_euler, hand_pose_to_angles

    return closest_euler(hand_pose_to_angles(pose.double(), "right", hand_frames(model)), load_hand_limits())


def test_evaluation(body_model):
    torch.manual_seed(0)
    hand = PoseVAE(15, 5, width=32)
    poses = canonical_rotvec(torch.randn(20, 15, 3) * 0.2)
    r = reconstruction_errors(hand, poses, "hand", body_model)
    assert r["frames"] == 20 and 0 < r["mpjpe_mm"] < 200 and 0 < r["mpvpe_mm"] < 200
    rate = sample_violation_rate(hand, "hand", 64, hand_frames(body_model), load_hand_limits(),
                                 generator=torch.Generator().manual_seed(0))
    assert 0.0 <= rate <= 1.0
    body = PoseVAE(21, 5, width=32)
    data = {"dev": _toy_body_poses(12), "test": _toy_body_poses(10, seed=1)}
    ev = evaluate_prior(body, data, "body", body_model, n_samples=32)
    assert {"dev_mpjpe_mm", "dev_mpvpe_mm", "test_mpjpe_mm", "test_mpvpe_mm", "sample_violation_rate"} <= set(ev)
    assert ev["dev_frames"] == 12 and ev["test_frames"] == 10
    assert reconstruction_errors(body, torch.zeros(0, 21, 3), "body", body_model)["frames"] == 0


# ------------------------------------------------------------------------------------------
# latent calibration (what SMPLify-X's prior weights assume)
# ------------------------------------------------------------------------------------------
class _LinearGaussian(torch.nn.Module):
    """A stand-in prior with known posterior means: mu = pose.flatten() @ A, decode(z) = c."""

    def __init__(self, A, centre):
        super().__init__()
        self.A = torch.nn.Parameter(A, requires_grad=False)
        self.centre = centre
        self.latent_dim = A.shape[1]

    def encode(self, pose):
        mu = pose.flatten(1) @ self.A
        return torch.distributions.Normal(mu, torch.ones_like(mu))

    def decode(self, z):
        return {"pose": self.centre.expand(len(z), *self.centre.shape)}


def test_latent_sq_norm_and_decode_zero_distance():
    from dexavatar.priors.evaluation import decode_zero_distance, latent_calibration, latent_sq_norm, mean_pose

    torch.manual_seed(0)
    poses = canonical_rotvec(torch.randn(500, 21, 3) * 0.05 + torch.tensor([0.0, 0.0, 0.8]))
    A = torch.zeros(63, 4)
    A[:4] = 10.0 * torch.eye(4)  # mu = 10 x the first 4 components
    prior = _LinearGaussian(A, mean_pose(poses))
    expected = float((poses.flatten(1)[:, :4] * 10.0).square().sum(-1).mean())
    assert math.isclose(latent_sq_norm(prior, poses, batch_size=64), expected, rel_tol=1e-5)
    # the mean pose of poses scattered around 0.8 rad about z is 0.8 rad about z
    assert_close(mean_pose(poses)[:, 2], torch.full((21,), 0.8), atol=0.01, what="mean pose")
    assert decode_zero_distance(prior, poses) < 1e-3
    rest = _LinearGaussian(A, torch.zeros(21, 3))  # decodes the T-pose: 0.8 rad = 45.8 degrees off
    assert math.isclose(decode_zero_distance(rest, poses, joints=(15, 16)), math.degrees(0.8), abs_tol=0.7)
    cal = latent_calibration(prior, {"train": poses, "dev": poses[:50]})
    assert set(cal) == {"latent_dim", "mu_sq_train", "mu_sq_dev", "decode0_deg", "decode0_shoulders_deg"}
    with pytest.raises(ValueError, match="poses must be"):
        latent_sq_norm(prior, torch.zeros(5, 63))


def test_trained_checkpoint_records_its_latent_calibration(body_model, tmp_path, monkeypatch):
    """load_or_train_prior writes |mu|^2 (train, dev) and the decode(0) distance into the
    checkpoint's metadata (a tiny generic prior)."""
    from dexavatar import paths
    from dexavatar.priors.explore import load_or_train_prior

    monkeypatch.setattr(paths, "checkpoint_path", lambda name: tmp_path / f"{name}.pt")
    cfg = PriorConfig("generic", "u", latent_dim=8, width=32, mesh_vertices=50)
    _, info = load_or_train_prior(cfg, body_model, training="tiny")
    assert info["trained_here"]
    _, _, meta = load_checkpoint(tmp_path / f"{cfg.name}.pt")
    cal = meta["extra"]["latent_calibration"]
    assert cal["latent_dim"] == 8 and cal["mu_sq_train"] > 0 and cal["mu_sq_dev"] > 0 and 0 <= cal["decode0_deg"] < 180
    # a checkpoint of another configuration under the same name is retrained, not reused
    other = PriorConfig("generic", "u", latent_dim=8, width=32, mesh_vertices=50, c1=0.5)
    _, info = load_or_train_prior(other, body_model, training="tiny")
    assert info["trained_here"]
