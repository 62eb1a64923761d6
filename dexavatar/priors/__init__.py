"""Pose priors of paper §3.3: SignBPoser (body), SignHPoser (hands), a generic VPoser-like baseline.

>>> from dexavatar.priors import PriorConfig, TrainConfig, prior_dataset, train_prior, evaluate_prior
>>> data = prior_dataset("body", "f+bio", model, profile="quick", **profile_entry("quick", "prior_data"))
>>> result = train_prior(PriorConfig("body", "f+bio", c6=1.5), TrainConfig.quick(), data, model)
>>> evaluate_prior(result.model, data, "body", model)      # dev/test MPJPE, MPVPE (mm)
>>> save_checkpoint(checkpoint_path(result.prior_config.name), result.model, result.prior_config,
...                 result.train_config, data_hash(data), result.history)

Modules: :mod:`~dexavatar.priors.models` (networks, :class:`PriorConfig`),
:mod:`~dexavatar.priors.losses` (the six loss terms), :mod:`~dexavatar.priors.data`
(training sets per variant), :mod:`~dexavatar.priors.training` (loop, checkpoints),
:mod:`~dexavatar.priors.evaluation` (MPJPE / MPVPE, sample violation rate).
"""
from dexavatar.priors.data import data_hash, prior_dataset, subsample_step
from dexavatar.priors.evaluation import (
    eval_targets,
    eval_vertex_ids,
    evaluate_for_report,
    evaluate_prior,
    reconstruction_errors,
    sample_violation_rate,
    skin_targets,
)
from dexavatar.priors.losses import (
    MESH_UNIT,
    PRIOR_TERMS,
    LossContext,
    biomech_term,
    canonical_rotvec,
    kl_term,
    loss_context,
    mesh_term,
    mesh_vertex_ids,
    orth_term,
    prior_loss,
    recon_term,
    skin,
    weight_l2_term,
)
from dexavatar.priors.models import (
    DEFAULT_LATENT,
    DEFAULT_WEIGHTS,
    KINDS,
    PAPER_SWEEPS,
    VARIANTS,
    PoseVAE,
    PriorConfig,
    VPoserLike,
    build_prior,
    mirror_rotmat,
    sixd_to_rotmat,
)
from dexavatar.priors.training import (
    TrainConfig,
    TrainResult,
    load_checkpoint,
    save_checkpoint,
    train_config,
    train_prior,
)

__all__ = [
    "PoseVAE", "VPoserLike", "PriorConfig", "build_prior", "sixd_to_rotmat", "mirror_rotmat", "KINDS", "VARIANTS",
    "DEFAULT_LATENT", "DEFAULT_WEIGHTS", "PAPER_SWEEPS",
    "PRIOR_TERMS", "MESH_UNIT", "LossContext", "loss_context", "mesh_vertex_ids", "skin", "canonical_rotvec",
    "kl_term", "recon_term", "mesh_term", "orth_term", "weight_l2_term", "biomech_term", "prior_loss",
    "prior_dataset", "data_hash", "subsample_step",
    "TrainConfig", "TrainResult", "train_config", "train_prior", "save_checkpoint", "load_checkpoint",
    "reconstruction_errors", "sample_violation_rate", "evaluate_prior", "evaluate_for_report", "skin_targets", "eval_targets", "eval_vertex_ids",
]
