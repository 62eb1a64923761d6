"""Helpers of the classroom notebook 10_explore_priors: find (or quickly train) a prior, and
pairs of poses to interpolate between."""
from __future__ import annotations

import torch

from dexavatar import paths
from dexavatar.anatomy import hand_angles_to_pose, hand_frames
from dexavatar.anatomy.poses import demo_handshape_angles, demo_pose
from dexavatar.config import profile_entry
from dexavatar.priors import (
    data_hash,
    load_checkpoint,
    prior_dataset,
    save_checkpoint,
    train_config,
    train_prior,
)
from dexavatar.priors.evaluation import latent_calibration
from dexavatar.priors.models import PriorConfig

__all__ = ["BUDGET_RANK", "checkpoint_budget", "needs_training", "load_or_train_prior", "arm_pose_pair", "handshape_pair"]


#: training budgets from weakest to strongest (a checkpoint of a weaker budget is retrained on demand)
BUDGET_RANK = {"tiny": 0, "quick": 1, "fit": 2, "full": 3}


def checkpoint_budget(path) -> str | None:
    """The training profile a checkpoint was trained with (None if unknown)."""
    _, _, meta = load_checkpoint(path)
    tc = meta.get("train_config")
    return getattr(tc, "profile", None) if tc is not None else None


def needs_training(config: PriorConfig, at_least: str) -> bool:
    """Whether :func:`load_or_train_prior` with ``at_least`` would train ``config`` now: its
    checkpoint is missing, was trained with a weaker budget, or holds another configuration."""
    path = paths.checkpoint_path(config.name)
    if not path.exists() or BUDGET_RANK.get(checkpoint_budget(path) or "tiny", 0) < BUDGET_RANK[at_least]:
        return True
    return load_checkpoint(path)[1] != config


def load_or_train_prior(config: PriorConfig, body_model, training: str = "tiny", progress: bool = False,
                        at_least: str | None = None, on_step=None):
    """The prior of ``config`` from ``results/checkpoints`` (written by notebook 03 and the
    fitting notebooks; without ``at_least`` also ``results/checkpoints/sweeps``, notebook 04), or,
    when that checkpoint does not exist yet (or, with ``at_least``, was trained with a weaker
    budget than ``at_least``), one trained now with the ``training`` budget on the embedded corpus
    (tiny for the tiny budget, else quick) and saved. A checkpoint whose stored configuration differs
    from ``config`` is retrained too. The metadata's ``extra["latent_calibration"]`` records
    :func:`~dexavatar.priors.evaluation.latent_calibration` (``E|mu|²`` on TRAIN / DEV, the
    ``decode(0)`` distance to the TRAIN mean pose). ``on_step``: :func:`train_prior`'s. Returns
    ``(prior, info)``."""
    path = paths.checkpoint_path(config.name)
    sweep = paths.checkpoint_path(f"sweeps/{config.name}")
    if at_least is None and not path.exists() and sweep.exists():
        path = sweep  # the sweeps' checkpoint of the same configuration (notebook 04)
    weaker = (at_least is not None and path.exists()
              and BUDGET_RANK.get(checkpoint_budget(path) or "tiny", 0) < BUDGET_RANK[at_least])
    if path.exists() and not weaker:
        prior, cfg, meta = load_checkpoint(path)
        if cfg == config:
            return prior, {"name": cfg.name, "checkpoint": str(path), "trained_here": False,
                           "train_profile": (meta.get("train_config").profile if meta.get("train_config") else None)}
        # same name, other configuration (e.g. a generic prior trained with an older KL weight): retrain
        path = paths.checkpoint_path(config.name)
    corpus = "tiny" if training == "tiny" else "quick"
    data = prior_dataset(config.kind, config.variant, body_model, profile=corpus, **profile_entry(training, "prior_data"))
    result = train_prior(config, train_config(training), data, body_model, progress=progress, on_step=on_step)
    extra = {"latent_calibration": latent_calibration(result.model, data)}
    save_checkpoint(path, result.model, result.prior_config, result.train_config, data_hash(data), result.history,
                    extra=extra)
    return result.model, {"name": config.name, "checkpoint": str(path), "trained_here": True, "train_profile": training}


def arm_pose_pair(body_model) -> tuple[torch.Tensor, torch.Tensor]:
    """Two body poses ``(21, 3)``: arms down, and hands up in signer space."""
    return (demo_pose("arms_down", body_model)["body_pose"][0],
            demo_pose("signer_space", body_model)["body_pose"][0])


def handshape_pair(body_model) -> tuple[torch.Tensor, torch.Tensor]:
    """Two right-hand poses ``(15, 3)``: a flat hand and a fist (anatomical handshapes)."""
    frames = hand_frames(body_model)
    flat, fist = (hand_angles_to_pose(torch.as_tensor(demo_handshape_angles(n)), "right", frames).float()
                  for n in ("flat", "fist"))
    return flat, fist
