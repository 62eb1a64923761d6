"""Figures of a fit's optimisation: the loss terms over the LBFGS evaluations and the per-stage
error trace. Figures that compare fits with the ground truth or with each other are in
:mod:`dexavatar.evaluation.views`."""
from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["plot_loss_curves", "plot_stage_trace"]

_SHOWN = ("data", "init", "body_prior", "hand_prior", "temporal", "collision", "body_biomech", "hand_biomech")


def plot_loss_curves(histories: dict, frame: int | None = None):
    """Per-term weighted losses over the LBFGS evaluations of one frame (default: the middle
    one), one panel per method; ``histories`` = {label: FitResult.history}. Stage boundaries dashed."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(histories), figsize=(4.6 * len(histories), 3.2), squeeze=False)
    for ax, (label, h) in zip(axes[0], histories.items()):
        if h is None or h.empty:
            ax.set_title(f"{label}: no optimisation")
            ax.axis("off")
            continue
        f = int(np.median(h["frame"].unique())) if frame is None else frame
        d = h[h["frame"] == f].reset_index(drop=True)
        for term in _SHOWN:
            if term in d and (d[term] > 0).any():
                ax.plot(d.index, d[term].clip(lower=1e-6), label=term, lw=1.2)
        ax.plot(d.index, d["total"], "k-", lw=2, label="total")
        for b in np.flatnonzero(np.diff(d["stage"].to_numpy())) + 0.5:
            ax.axvline(b, color="grey", ls="--", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("loss evaluation (stages dashed)")
        ax.set_title(f"{label}, frame {f}", fontsize=10)
    axes[0, -1].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def plot_stage_trace(trace: pd.DataFrame, regions=("UBody(-F)", "LHand", "RHand"),
                     orient: str = "orient_median_deg"):
    """TR-V2V per region and the global-orientation error after each stage, one line per method.

    ``trace``: one row per (method, stage), in stage order within a method (``stage`` names such
    as ``start``, ``camera``, ``stage 1`` ...), with the region columns (mm) and ``orient``
    (degrees), as :func:`dexavatar.experiments.fitting_runs.stage_trace` returns it. Methods
    without stages (init-only) appear as a dashed level line."""
    import matplotlib.pyplot as plt

    cols = [r for r in regions if r in trace] + ([orient] if orient in trace else [])
    order: list = []  # stage names in the order they occur, aligned across methods by name
    for _, d in trace.groupby("method", sort=False):
        if len(d) > 1:
            for i, name in enumerate(d["stage"]):
                if name not in order:
                    later = [n for n in d["stage"].iloc[i + 1:] if n in order]
                    order.insert(order.index(later[0]) if later else len(order), name)
    fig, axes = plt.subplots(1, len(cols), figsize=(3.9 * len(cols), 3.2), squeeze=False)
    for ax, c in zip(axes[0], cols):
        for m, d in trace.groupby("method", sort=False):
            if len(d) == 1:
                ax.axhline(float(d[c].iloc[0]), ls="--", lw=1, color="0.5", label=m)
            else:
                ax.plot([order.index(n) for n in d["stage"]], d[c], "o-", ms=4, label=m)
        ax.set_title("global orientation error (median, deg)" if c == orient else f"TR-V2V {c} (mm)", fontsize=10)
        ax.set_xticks(range(len(order)))
        ax.set_xticklabels([str(n) for n in order], rotation=45, ha="right", fontsize=8)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig
