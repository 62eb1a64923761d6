"""Evaluation: TR-V2V, MPJPE, MPVPE, region tables and the paper's reference numbers.

The protocol (SGNify's; docs/conventions.md, "Evaluation protocol"): for each central frame of each sign (``segment.json``)
and each region (FBody, UBody, UBody(-H), UBody(-F), LHand, RHand), the prediction and the
ground truth each have their own region centroid subtracted; the per-vertex L2 distance (mm) is
averaged over all vertex-frame samples pooled across signs (longer signs weigh more). For a
one-handed sign the non-dominant hand's region is skipped and its vertices are removed from the
other regions.

- :mod:`.metrics`: :func:`tr_v2v_sums`, :func:`mpjpe`, :func:`mpvpe`, :func:`sign_regions`,
  :func:`evaluate_sequences` -> :class:`Evaluation` (arrays in memory).
- :mod:`.folders`: :func:`evaluate_folders` (prediction .obj folders vs an SGNify folder) and
  :func:`evaluate_command` (the ``dexavatar evaluate`` command).
- :mod:`.paper`: the published tables (Kundu et al., WACV 2026) and :func:`with_paper_rows`.
"""
from .folders import EvaluationInputError, evaluate_command, evaluate_folders, read_obj_vertices
from .metrics import (
                      REGIONS,
                      Evaluation,
                      evaluate_sequences,
                      mpjpe,
                      mpvpe,
                      sign_regions,
                      to_markdown,
                      tr_v2v,
                      tr_v2v_sums,
)
from .paper import PAPER_TABLES, paper_table, with_paper_rows

__all__ = [
    "REGIONS", "sign_regions", "tr_v2v_sums", "tr_v2v", "mpjpe", "mpvpe", "Evaluation", "evaluate_sequences",
    "to_markdown", "evaluate_folders", "evaluate_command", "read_obj_vertices", "EvaluationInputError",
    "PAPER_TABLES", "paper_table", "with_paper_rows",
]
