"""Figures that compare fits with the ground truth and with each other: per-frame errors, overlay
strips, turntables, the tables' bar plots, the robustness curves and the detection quality."""
from __future__ import annotations

import numpy as np
import pandas as pd

from dexavatar.evaluation.bootstrap import bootstrap_pooled, bootstrap_seeds_signs, seed_sign_arrays
from dexavatar.evaluation.metrics import REGIONS, sign_regions, tr_v2v_sums
from dexavatar.render import side_by_side, turntable, turntable_camera

__all__ = ["per_frame_errors", "plot_per_frame_errors", "method_overlay_strip", "result_turntable",
           "plot_method_bars", "plot_robustness", "plot_detection_quality", "plot_seed_spread"]


def per_frame_errors(vertices: dict, gt: np.ndarray, regions: dict, one_handed: bool = False,
                     dominant: str = "right") -> pd.DataFrame:
    """TR-V2V per frame (mm): ``vertices`` = {label: (T, V, 3)}, ``gt`` (T, V, 3); one row per
    (method, frame), a column per region."""
    idx = sign_regions(regions, one_handed, dominant)
    rows = []
    for label, v in vertices.items():
        for t in range(len(gt)):
            sums = tr_v2v_sums(v[t:t + 1], gt[t:t + 1], idx)
            rows.append({"method": label, "frame": t, **{r: s / n for r, (s, n) in sums.items() if n}})
    cols = ["method", "frame", *[r for r in REGIONS if r in idx]]
    return pd.DataFrame(rows)[cols]


def plot_per_frame_errors(df: pd.DataFrame, regions=("UBody(-F)", "LHand", "RHand")):
    import matplotlib.pyplot as plt

    regions = [r for r in regions if r in df]
    fig, axes = plt.subplots(1, len(regions), figsize=(4.2 * len(regions), 3.0), squeeze=False)
    for ax, r in zip(axes[0], regions):
        for m, d in df.groupby("method", sort=False):
            ax.plot(d["frame"], d[r], "o-", ms=3, label=m)
        ax.set_title(f"TR-V2V {r} (mm)", fontsize=10)
        ax.set_xlabel("frame")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def method_overlay_strip(images: dict, frames=(0, -1), pad: int = 4):
    """A grid: one row per label of ``images`` ({label: (T, H, W, 3)}), the chosen frames as columns."""
    rows = []
    for label, imgs in images.items():
        idx = [f % len(imgs) for f in frames]
        rows.append(side_by_side([imgs[i] for i in idx], titles=[f"{label} · frame {i}" for i in idx], pad=pad))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, pad), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    return np.concatenate(rows, axis=0)


def result_turntable(vertices: np.ndarray, faces, n_views: int = 12, width: int = 320, height: int = 480):
    """Turntable views of one fitted frame ``vertices (V, 3)``: the whole body in every view
    (:func:`~dexavatar.render.views.turntable_camera`), portrait."""
    camera, target = turntable_camera(vertices, n_views, width, height)
    return turntable(vertices, faces, n_views=n_views, camera=camera, target=target)


def plot_method_bars(table: pd.DataFrame, regions=("UBody(-F)", "LHand", "RHand"), paper: pd.DataFrame | None = None,
                     title: str = ""):
    """Grouped bars of TR-V2V per region and method (kit rows; the best paper value of each region
    dotted when ``paper`` is given). Where ``table`` has a region's interval columns
    (``<region> lo`` / ``<region> hi``, as :func:`~dexavatar.experiments.tables.method_table`
    writes them) the bars carry them as error bars (95 % bootstrap over signs)."""
    import matplotlib.pyplot as plt

    regions = [r for r in regions if r in table]
    with_ci = [r for r in regions if f"{r} lo" in table and f"{r} hi" in table]
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(table) * len(regions) / 2, 3.4))
    n = len(table)
    w = 0.8 / max(n, 1)
    x = np.arange(len(regions))
    for i, (name, row) in enumerate(table.iterrows()):
        means = np.array([float(row[r]) for r in regions])
        yerr = None
        if with_ci:
            lo = np.array([float(row[f"{r} lo"]) if r in with_ci else np.nan for r in regions])
            hi = np.array([float(row[f"{r} hi"]) if r in with_ci else np.nan for r in regions])
            yerr = np.nan_to_num(np.stack([means - lo, hi - means]).clip(min=0))
        ax.bar(x + i * w - 0.4 + w / 2, means, w, label=str(name), yerr=yerr, capsize=3 if yerr is not None else 0,
               error_kw={"lw": 1, "ecolor": "k"})
    if paper is not None:
        for j, r in enumerate(regions):
            if r in paper:
                ax.hlines(paper[r].min(), j - 0.4, j + 0.4, colors="k", linestyles=":", lw=1)
    ax.set_xticks(x, regions)
    ax.set_ylabel("TR-V2V (mm)" + (", 95 % CI over signs" if with_ci else ""))
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def plot_robustness(df: pd.DataFrame, region: str = "UBody(-F)"):
    """Error against severity: ``df`` rows (kind, level, method, <region>...); one panel per
    kind, a line per method with its 95 % interval as a band (columns ``<region> lo`` /
    ``<region> hi``, or ``lo`` / ``hi``, when the table has them)."""
    import matplotlib.pyplot as plt

    lo_col, hi_col = (f"{region} lo", f"{region} hi") if f"{region} lo" in df else ("lo", "hi")
    bands = lo_col in df and hi_col in df
    kinds = list(dict.fromkeys(df["kind"]))
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.0 * len(kinds), 3.0), squeeze=False, sharey=True)
    for ax, k in zip(axes[0], kinds):
        d = df[df["kind"] == k]
        for m, dm in d.groupby("method", sort=False):
            dm = dm.sort_values("level")
            (line,) = ax.plot(dm["level"], dm[region], "o-", label=m)
            if bands:
                ax.fill_between(dm["level"].to_numpy(float), dm[lo_col].to_numpy(float), dm[hi_col].to_numpy(float),
                                color=line.get_color(), alpha=0.18, lw=0)
        ax.set_title(f"{k}", fontsize=10)
        ax.set_xlabel("severity level")
        ax.set_xticks(sorted({int(v) for v in d["level"]}))
    axes[0, 0].set_ylabel(f"TR-V2V {region} (mm)" + (", 95 % interval" if bands else ""))
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_detection_quality(det: pd.DataFrame):
    """2D keypoint error (px; on the points detected at every level, ``kp_error_common_px``,
    where the table has it, dashed: over each level's own detections) and each hand's detection
    rate against severity, a line per kind: ``det`` rows (kind, level, kp_error_px, left_rate,
    right_rate), as :func:`dexavatar.experiments.robustness.detection_table` returns them."""
    import matplotlib.pyplot as plt

    err = "kp_error_common_px" if "kp_error_common_px" in det else "kp_error_px"
    cols = [(err, "2D keypoint error (px)" + (", common points" if err != "kp_error_px" else "")),
            ("left_rate", "left hand detection rate"), ("right_rate", "right hand detection rate")]
    fig, axes = plt.subplots(1, len(cols), figsize=(3.9 * len(cols), 3.0), squeeze=False)
    for ax, (c, title) in zip(axes[0], cols):
        for k, d in det.groupby("kind", sort=False):
            d = d.sort_values("level")
            line, = ax.plot(d["level"], d[c], "o-", label=k)
            if c == err and err != "kp_error_px":
                ax.plot(d["level"], d["kp_error_px"], "--", color=line.get_color(), alpha=0.5, lw=1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("severity level")
        ax.set_xticks(sorted({int(v) for v in det["level"]}))
        if c not in ("kp_error_px", "kp_error_common_px"):
            ax.set_ylim(-0.03, 1.03)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_seed_spread(per_sign: pd.DataFrame, regions=("UBody(-F)",), title: str = ""):
    """The prior-seed spread of a long per-sign table with a ``seed`` column: per method (x) and
    region (panel) the pooled TR-V2V of each training seed (dots, numbered) and the two-level
    95 % interval over seeds and signs (bar) around the value pooled over the seeds."""
    import matplotlib.pyplot as plt

    regions = [r for r in regions if r in per_sign]
    methods = list(dict.fromkeys(per_sign["method"]))
    fig, axes = plt.subplots(1, len(regions), figsize=((2.0 + 1.2 * len(methods)) * len(regions), 3.6), squeeze=False)
    for ax, r in zip(axes[0], regions):
        shown = set()
        for x, m in enumerate(methods):
            means, counts, seeds = seed_sign_arrays(per_sign[per_sign["method"] == m], r)
            p, lo, hi = bootstrap_seeds_signs(means, counts)
            ax.errorbar([x], [p], yerr=[[p - lo], [hi - p]], fmt="s", color="0.3", capsize=4, ms=5,
                        label=None if shown else "pooled, 95 % over seeds and signs")
            shown.add("bar")
            for j, (k, mk, nk) in enumerate(zip(seeds, means, counts)):
                ax.scatter([x + 0.15 + 0.07 * j], [bootstrap_pooled(mk, nk)[0]], s=20, color=f"C{k % 10}", zorder=3,
                           label=None if k in shown else f"seed {k}")
                shown.add(k)
        ax.set_xticks(range(len(methods)))
        ax.set_xticklabels(methods, rotation=20, ha="right", fontsize=8)
        ax.set_title(f"TR-V2V {r} (mm) per prior training seed", fontsize=9)
        ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig
