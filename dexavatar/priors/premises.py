"""The paper's premises about its data, measured on the embedded world (notebooks 01-03, REPORT.md).

The ablation of §3.2-3.3 assumes that (1) real signers' poses lie inside the released body
bounds and the hand table, (2) the filter removes the impossible poses of the pseudo-ground truth
and keeps what signers do, and (3) a prior trained on the cleaned data decodes to plausible poses
where one trained on the raw data does not. The embedded world stands in for that data, so each
premise is measured on it:

- :func:`eval_set_premise`: the share of the evaluation set's ground-truth frames the body
  filter (every rule of the released table and the signer-space rules) and the hand table reject;
- :func:`filter_premise`: per filter rule, the share of the corpus's clean frames and of its
  corrupted frames it rejects, against the corrupted share of the corpus;
- :func:`prior_premise`: the violation rate of samples of priors trained on unfiltered and on
  filtered data, and of their reconstructions of the evaluation set's true poses.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import torch

from dexavatar.anatomy import (
    body_frames,
    body_pose_to_angles,
    closest_euler,
    filter_body,
    hand_frames,
    hand_pose_to_angles,
    load_body_limits,
    load_hand_limits,
    violations,
)
from dexavatar.config import profile_entry
from dexavatar.priors.data import prior_dataset
from dexavatar.priors.evaluation import sample_violation_rate
from dexavatar.priors.models import PriorConfig
from dexavatar.priors.training import train_config, train_prior
from dexavatar.synthetic.eval_set import EvalSetConfig, generate_eval_set

__all__ = ["eval_set_premise", "filter_premise", "prior_premise", "PREMISES", "ROUNDING_TOLERANCE_DEG", "premise_rows"]

#: a pose stored in float32 on its bound reads up to ~1e-4 degrees past it: excesses below this are rounding
ROUNDING_TOLERANCE_DEG = 0.01

#: what the paper assumes, per premise (printed beside the measured figure)
PREMISES = {
    "eval_set": "real signers' poses lie inside the released body bounds and the hand table",
    "filter": "the filter removes the anatomically impossible poses and keeps what signers do",
    "prior": "a prior trained on filtered data decodes to plausible poses where one trained on unfiltered data does not",
}


def _eval_arrays(model, profile: str, eval_set=None):
    es = eval_set if eval_set is not None else generate_eval_set(EvalSetConfig.from_profile(profile), model)
    return es


def eval_set_premise(model, profile: str = "quick", body_limits: str = "released", hand_limits: str = "kit",
                     eval_set=None) -> dict:
    """Premise (1) on the evaluation set of ``profile`` (or ``eval_set``): ``frames``; for the body
    ``body_rejected_share`` (frames any filter rule rejects), ``body_rules`` ({rule: share of
    frames}), ``body_signs`` ({sign: share of its frames} of the signs with a rejection); for the
    hands ``hand_flagged_share`` ({side: share of joint-frames outside the table}),
    ``hand_frames_share`` ({side: share of frames with any}) and ``hand_joints`` ({side: {joint:
    share of frames}} of the flagged joints); hand excesses below :data:`ROUNDING_TOLERANCE_DEG` are
    rounding, not violations."""
    es = _eval_arrays(model, profile, eval_set)
    bf, hf = body_frames(model), hand_frames(model)
    bl, hl = load_body_limits(body_limits), load_hand_limits(hand_limits)
    body = np.concatenate([np.asarray(a["body_pose"], np.float64).reshape(-1, 21, 3) for a in es.arrays])
    names = np.concatenate([[s["name"]] * len(a["body_pose"]) for s, a in zip(es.signs, es.arrays)])
    res = filter_body(torch.as_tensor(body), bf, bl)
    rejected = ~res.keep
    rules = {r: float(res.rules[r].mean()) for r in res.rules.columns if res.rules[r].any()}
    signs = {str(n): float(rejected[names == n].mean()) for n in dict.fromkeys(names) if rejected[names == n].any()}
    out = {"frames": int(len(body)), "body_rejected_share": float(rejected.mean()), "body_rules": rules,
           "body_signs": signs, "body_limits": bl.name, "hand_limits": hl.name, "hand_flagged_share": {},
           "hand_frames_share": {}, "hand_joints": {}}
    for side in ("left", "right"):
        pose = np.concatenate([np.asarray(a[f"{side}_hand_pose"], np.float64).reshape(-1, 15, 3) for a in es.arrays])
        angles = closest_euler(hand_pose_to_angles(torch.as_tensor(pose), side, hf).double(), hl)
        bad = (violations(angles, hl, tolerance=ROUNDING_TOLERANCE_DEG).numpy() != 0.0).any(axis=-1)  # (N, 15)
        out["hand_flagged_share"][side] = float(bad.mean())
        out["hand_frames_share"][side] = float(bad.any(axis=1).mean())
        out["hand_joints"][side] = {j: float(bad[:, k].mean()) for k, j in enumerate(hl.joints) if bad[:, k].any()}
    return out


def filter_premise(result, frames) -> pd.DataFrame:
    """Premise (2): per rule of a body filter run (:func:`~dexavatar.anatomy.filter_body` on a
    labelled corpus, :class:`~dexavatar.priors.cleaning.BodyFrameTable`), ``clean_rejected`` (share
    of the clean frames the rule rejects), ``corrupted_rejected`` (share of the corrupted frames),
    and a first row ``any rule`` (the filter as a whole) with ``corrupted_share`` (of the corpus)
    beside the ``rejected_share``. An unlabelled (real) corpus gives an empty table."""
    if frames.corruption is None:  # a real corpus: nothing says which frames are corrupted
        return pd.DataFrame(columns=["rule", "clean_rejected", "corrupted_rejected", "rejected_share", "corrupted_share"])
    corrupted = np.asarray(frames.corruption) != ""
    clean = ~corrupted
    rejected = ~np.asarray(result.keep)
    rows = [{"rule": "any rule", "clean_rejected": float(rejected[clean].mean()) if clean.any() else np.nan,
             "corrupted_rejected": float(rejected[corrupted].mean()) if corrupted.any() else np.nan,
             "rejected_share": float(rejected.mean()), "corrupted_share": float(corrupted.mean())}]
    for r in result.rules.columns:
        hit = result.rules[r].to_numpy(bool)
        if hit.any():
            rows.append({"rule": r, "clean_rejected": float(hit[clean].mean()) if clean.any() else np.nan,
                         "corrupted_rejected": float(hit[corrupted].mean()) if corrupted.any() else np.nan,
                         "rejected_share": float(hit.mean()), "corrupted_share": np.nan})
    return pd.DataFrame(rows)


def _violating(pose: torch.Tensor, kind: str, frames, limits) -> np.ndarray:
    angles = hand_pose_to_angles(pose, "right", frames) if kind == "hand" else body_pose_to_angles(pose, frames)
    ex = violations(closest_euler(angles.double(), limits), limits, tolerance=ROUNDING_TOLERANCE_DEG)
    return (ex.numpy() != 0.0).any(axis=(-1, -2))


def prior_premise(model, kind: str = "body", variants=("u", "f"), budget: str = "quick", corpus_profile: str = "quick",
                  eval_profile: str = "quick", n_samples: int = 1000, seed: int = 0, latent_dim: int | None = None,
                  progress: bool = False) -> pd.DataFrame:
    """Premise (3): one row per prior variant of ``kind`` (trained here with ``budget`` on the
    embedded corpus, not saved): ``sample_violation`` (share of ``n_samples`` samples with a joint
    out of the limits), ``recon_violation`` (share of its reconstructions
    ``decode(encode(x).mean)`` of the evaluation set's true poses that are out of them) and
    ``eval_violation`` (of those true poses themselves), ``train_violation`` (of its own training
    poses). Hands: right hands and the hand table; body: the six arm joints and the released table."""
    bf, hf = body_frames(model), hand_frames(model)
    frames, limits = (hf, load_hand_limits("kit")) if kind == "hand" else (bf, load_body_limits("released"))
    es = generate_eval_set(EvalSetConfig.from_profile(eval_profile), model)
    key = "right_hand_pose" if kind == "hand" else "body_pose"
    J = 15 if kind == "hand" else 21
    truth = torch.as_tensor(np.concatenate([np.asarray(a[key], np.float64).reshape(-1, J, 3) for a in es.arrays]))
    rows = []
    for variant in variants:
        cfg = PriorConfig(kind, variant, **({"latent_dim": latent_dim} if latent_dim else {}))
        data = prior_dataset(kind, variant, model, profile=corpus_profile, **profile_entry(budget, "prior_data"))
        prior = train_prior(cfg, train_config(budget, seed=seed), data, model, progress=progress).model
        prior.eval()
        with torch.no_grad():
            z = prior.encode(truth.float()).mean
            recon = prior.decode(z)["pose"].double()
        rows.append({"prior": cfg.name, "variant": variant,
                     "sample_violation": sample_violation_rate(prior, kind, n_samples, frames, limits,
                                                               generator=torch.Generator().manual_seed(seed),
                                                               tolerance=ROUNDING_TOLERANCE_DEG),
                     "recon_violation": float(_violating(recon, kind, frames, limits).mean()),
                     "eval_violation": float(_violating(truth, kind, frames, limits).mean()),
                     "train_violation": float(_violating(torch.as_tensor(np.asarray(data["train"], np.float64)),
                                                         kind, frames, limits).mean()),
                     "train_poses": int(len(data["train"]))})
    return pd.DataFrame(rows)


def _pct(x) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * float(x):.1f} %"


def premise_rows(eval_set: dict | None = None, filter_table: pd.DataFrame | None = None,
                 prior_table: pd.DataFrame | None = None, parts=("body", "hand")) -> pd.DataFrame:
    """The premise checks as one table: ``check``, ``paper assumes`` (:data:`PREMISES`) and
    ``measured``, from :func:`eval_set_premise` (its ``parts``), :func:`filter_premise` and
    :func:`prior_premise` results (any may be None)."""
    rows = []
    if eval_set is not None and "body" in parts:
        where = ", ".join(f"{k} {_pct(v)}" for k, v in eval_set["body_signs"].items()) or "none"
        rules = ", ".join(f"{k} {_pct(v)}" for k, v in eval_set["body_rules"].items()) or "none"
        rows.append({"check": f"evaluation set's true frames rejected by the {eval_set['body_limits']} body bounds",
                     "paper assumes": "0 % (" + PREMISES["eval_set"] + ")",
                     "measured": f"{_pct(eval_set['body_rejected_share'])} of {eval_set['frames']} frames "
                                 f"(rules: {rules}; signs: {where})"})
    if eval_set is not None and "hand" in parts:
        for side in ("left", "right"):
            joints = ", ".join(f"{k} {_pct(v)}" for k, v in eval_set["hand_joints"][side].items()) or "none"
            rows.append({"check": f"evaluation set's true {side} hands outside the {eval_set['hand_limits']} hand table",
                         "paper assumes": "0 % (" + PREMISES["eval_set"] + ")",
                         "measured": f"{_pct(eval_set['hand_flagged_share'][side])} of joint-frames, "
                                     f"{_pct(eval_set['hand_frames_share'][side])} of frames (joints: {joints})"})
    if filter_table is not None and len(filter_table):
        top = filter_table.iloc[0]
        worst = filter_table.iloc[1:].sort_values("clean_rejected", ascending=False).head(3)
        rows.append({"check": "body filter on the labelled corpus",
                     "paper assumes": PREMISES["filter"],
                     "measured": f"rejects {_pct(top['corrupted_rejected'])} of the corrupted frames and "
                                 f"{_pct(top['clean_rejected'])} of the clean ones; rejects {_pct(top['rejected_share'])} "
                                 f"of the corpus, whose corrupted share is {_pct(top['corrupted_share'])}; most clean "
                                 "frames lost to " + ", ".join(f"{r.rule} {_pct(r.clean_rejected)}"
                                                               for r in worst.itertuples())})
    if prior_table is not None and len(prior_table):
        for r in prior_table.itertuples():
            rows.append({"check": f"prior {r.prior} (trained on {r.variant} data)", "paper assumes": PREMISES["prior"],
                         "measured": f"samples out of the limits {_pct(r.sample_violation)}, reconstructions of the "
                                     f"evaluation poses {_pct(r.recon_violation)} (the poses themselves "
                                     f"{_pct(r.eval_violation)}), its training poses {_pct(r.train_violation)}"})
    return pd.DataFrame(rows, columns=["check", "paper assumes", "measured"])
