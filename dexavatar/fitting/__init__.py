"""Fitting (paper §3.4; docs/conventions.md, "Fitting"): the objective's terms, the CPU
interpenetration term and the Hand Decision Maker are exported here; the other modules are
imported from where they are (``from dexavatar.fitting.fit import fit_signs``), so that importing
the package stays light.

- :mod:`.objective`: Geman-McClure, joint weights, the 2D keypoint term, latent prior,
  temporal and biomech terms, projection of the model keypoints.
- :mod:`.collision`: L_pen (python-fcl BVH detection, differentiable intrusion penalty).
- :mod:`.hand_decision`: the released wrist-motion rule and a small SGNify-style classifier.
- :mod:`.observations`: :class:`~dexavatar.fitting.observations.SignObservations`, what a fit reads.
- :mod:`.methods`: the method presets (``params/methods/*.yaml``, :func:`~dexavatar.fitting.methods.load_method`).
- :mod:`.fit`: the staged LBFGS fit (:func:`~dexavatar.fitting.fit.fit_signs`), the priors it
  loads (:func:`~dexavatar.fitting.fit.load_priors`), fitted vertices and reprojection errors.
- :mod:`.lbfgs`: L-BFGS over a batch of independent problems.
- :mod:`.outputs`: a fit's files on disk (``params.npz``, ``fit.json``, ``losses.csv``, meshes).
- :mod:`.views`: the loss-curve and stage-trace figures.
"""
from dexavatar.fitting.collision import (
    ADJACENT_PARTS,
    BODY_PARTS,
    PenetrationTerm,
    face_parts,
    find_collisions,
    part_pairs,
    penetration_loss,
)
from dexavatar.fitting.hand_decision import (
    Decision,
    HandClassifier,
    decision_accuracy,
    hand_features,
    released_rule,
    resolve,
)
from dexavatar.fitting.objective import (
    body_biomech_loss,
    gmof,
    hand_biomech_loss,
    joint_loss,
    joint_weights,
    latent_prior_loss,
    model_keypoints_2d,
    previous_frames,
    temporal_loss,
)

__all__ = [
    "ADJACENT_PARTS", "BODY_PARTS", "PenetrationTerm", "face_parts", "find_collisions", "part_pairs",
    "penetration_loss", "Decision", "HandClassifier", "decision_accuracy", "hand_features",
    "released_rule", "resolve", "body_biomech_loss", "gmof", "hand_biomech_loss", "joint_loss",
    "joint_weights", "latent_prior_loss", "model_keypoints_2d", "previous_frames", "temporal_loss",
]
