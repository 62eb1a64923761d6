"""Figures of the anatomy notebooks: angle histograms with their bounds, per-rule bars,
per-joint violation and correction charts. Each function returns a matplotlib Figure."""

from __future__ import annotations

import numpy as np

from dexavatar.anatomy.limits import JointLimits

__all__ = ["angle_histograms", "rule_bars", "hand_violation_chart", "error_comparison"]


def angle_histograms(
    angles: np.ndarray, limits: JointLimits, groups: dict[str, np.ndarray] | None = None, bins: int = 60, joints=None
):
    """Histograms of angles ``(N, J, 3)`` (degrees) per joint and axis, bounds drawn as lines.

    ``groups``: optional boolean masks (N,) drawn as separate, stacked histograms (e.g. kept /
    rejected). ``joints``: subset of joint names to show (default: all of the table).
    """
    import matplotlib.pyplot as plt

    angles = np.asarray(angles)
    names = list(joints or limits.joints)
    fig, axes = plt.subplots(len(names), 3, figsize=(11, 1.9 * len(names) + 0.6), squeeze=False)
    groups = groups or {"all": np.ones(len(angles), dtype=bool)}
    colors = ["tab:blue", "tab:red", "tab:green", "tab:orange"]
    for r, name in enumerate(names):
        j = limits.joints.index(name)
        for a, axis in enumerate(limits.axes):
            ax = axes[r, a]
            lo, hi = limits.lo[j, a], limits.hi[j, a]
            data = [angles[mask, j, a] for mask in groups.values()]
            span = np.concatenate([d for d in data if d.size] + [np.array([lo, hi])])
            edges = np.linspace(span.min() - 5, span.max() + 5, bins)
            ax.hist(data, bins=edges, stacked=True, color=colors[: len(data)], label=list(groups), alpha=0.85)
            ax.axvline(lo, color="k", lw=1.2, ls="--")
            ax.axvline(hi, color="k", lw=1.2, ls="--")
            ax.set_title(f"{name} {axis}  [{lo:g}, {hi:g}]", fontsize=9)
            ax.tick_params(labelsize=7)
            ax.set_yticks([])
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.supxlabel("degrees (dashed: bounds)", fontsize=9)
    fig.tight_layout()
    return fig


def rule_bars(summary, labels: dict[str, int] | None = None, title: str = "frames rejected per rule"):
    """Horizontal bars of ``BodyFilterResult.summary()``; ``labels``: injected counts to compare."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 0.32 * max(len(summary), 3) + 1.2))
    ax.barh(summary.index[::-1], summary["frames"].to_numpy()[::-1], color="tab:red")
    ax.set_xlabel("frames")
    ax.set_title(title, fontsize=10)
    ax.tick_params(labelsize=8)
    fig.tight_layout()
    return fig


def hand_violation_chart(summary):
    """Per joint: share of frames violating before / after rectification and the mean correction."""
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.6))
    x = np.arange(len(summary))
    a1.bar(x - 0.2, summary["violating_before"], 0.4, label="before", color="tab:red")
    a1.bar(x + 0.2, summary["violating_after"], 0.4, label="after", color="tab:green")
    a1.set_xticks(x, summary.index, rotation=70, fontsize=7)
    a1.set_ylabel("share of frames out of bounds")
    a1.legend(fontsize=8)
    a2.bar(x, summary["mean_correction_deg"], color="tab:blue")
    a2.set_xticks(x, summary.index, rotation=70, fontsize=7)
    a2.set_ylabel("mean correction (deg)")
    fig.tight_layout()
    return fig


def error_comparison(errors: dict[str, np.ndarray], unit: str, title: str):
    """Box plots of error samples per label (e.g. raw vs rectified distance to the clean poses)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    ax.boxplot(list(errors.values()), showfliers=False)
    ax.set_xticks(range(1, len(errors) + 1), list(errors))
    for i, e in enumerate(errors.values(), start=1):
        ax.plot(i, np.mean(e), "k^", ms=6)
    ax.set_ylabel(unit)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig
