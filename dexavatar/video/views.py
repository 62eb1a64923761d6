"""Figures of a video fit (notebook 11): an overlay strip, the reprojection error per frame, the
hand detection per frame, the loss terms."""
from __future__ import annotations

import numpy as np

from dexavatar.render import side_by_side
from dexavatar.video.fit_video import VideoFit
from dexavatar.video.overlay import overlay_frames

__all__ = ['overlay_strip', 'plot_reprojection', 'plot_hand_detection', 'plot_losses', 'footage_panel']


def overlay_strip(fit: VideoFit, n: int = 6, height: int | None = None) -> np.ndarray:
    """``n`` evenly spaced overlay frames side by side (titled with the frame number), uint8."""
    images = fit.overlay_frames
    if images is None:
        images = fit.overlay_frames = overlay_frames(fit.background(), fit.vertices, fit.faces,
                                                     fit.observations.camera, keypoints=fit.keypoints,
                                                     progress=False)
    idx = np.unique(np.linspace(0, len(images) - 1, max(1, min(n, len(images)))).round().astype(int))
    picks = [images[i] for i in idx]
    if height is not None and picks[0].shape[0] != height:
        from PIL import Image

        w = int(round(picks[0].shape[1] * height / picks[0].shape[0]))
        picks = [np.asarray(Image.fromarray(p).resize((w, height))) for p in picks]
    return side_by_side(picks, titles=[f"frame {i}" for i in idx])


def plot_reprojection(fit: VideoFit):
    """Per-frame mean reprojection error (px; body, hands, all) with the flagged frames marked."""
    import matplotlib.pyplot as plt

    rep = fit.report["per_frame_reprojection_px"]
    fig, ax = plt.subplots(figsize=(7, 3))
    t = np.arange(fit.num_frames)
    for key, style in (("all", "-k"), ("body", "-r"), ("hands", "-b")):
        ax.plot(t, [np.nan if v is None else v for v in rep[key]], style, marker=".", label=key)
    for f in fit.report["frames_without_person"]:
        ax.axvspan(f - 0.5, f + 0.5, color="0.85", lw=0)
    ax.set_xlabel("frame")
    ax.set_ylabel("reprojection error (px)")
    ax.set_title("mean distance to the detected keypoints (conf > 0.3); grey: no person")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_hand_detection(fit: VideoFit):
    """Per hand, which step found it in each frame (Holistic, MediaPipe Hands on the frame or on
    the wrist crop, bridged, missing), with the detection rates before / after the fallback."""
    import matplotlib.pyplot as plt

    hands = fit.report.get("hands")
    fig, ax = plt.subplots(figsize=(7, 1.9))
    if not hands:
        ax.text(0.5, 0.5, "no hand fallback in this fit (keypoint input, or hand_fallback=False)", ha="center")
        ax.set_axis_off()
        return fig
    colours = {"holistic": "tab:green", "hands_full": "tab:blue", "hands_crop": "tab:purple", "bridged": "tab:orange",
               None: "0.85"}
    for row, side in enumerate(("left", "right")):
        for t, by in enumerate(hands["found_by"][side]):
            ax.barh(row, 1, left=t - 0.5, color=colours[by], edgecolor="none")
    rate = hands["detection_rate"]
    ax.set_yticks([0, 1], [f"{s} hand: {100 * rate['holistic'][s]:.0f} % -> {100 * rate['after_bridging'][s]:.0f} %"
                           for s in ("left", "right")])
    ax.set_xlabel("frame")
    ax.set_xlim(-0.5, hands["frames"] - 0.5)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours.values()]
    ax.legend(handles, ["Holistic", "Hands (frame)", "Hands (wrist crop)", "bridged", "missing"], fontsize=7,
              ncol=5, loc="upper center", bbox_to_anchor=(0.5, 1.45), frameon=False)
    fig.tight_layout()
    return fig


def plot_losses(fit: VideoFit, terms=("total", "data", "init", "body_prior", "hand_prior", "temporal", "collision")):
    """Loss curves of the fit: each term over the LBFGS evaluations, summed over frames per
    (stage, step), log scale."""
    import matplotlib.pyplot as plt

    h = fit.result.history
    fig, ax = plt.subplots(figsize=(7, 3.2))
    if h is None or h.empty:
        ax.text(0.5, 0.5, "no loss history", ha="center")
        return fig
    g = h.groupby(["stage", "step"], sort=True)[[c for c in terms if c in h.columns]].mean().reset_index()
    x = np.arange(len(g))
    for term in terms:
        if term in g and (g[term] > 0).any():
            ax.plot(x, g[term].clip(lower=1e-6), label=term)
    for s in g["stage"].unique()[1:]:
        ax.axvline(int(np.flatnonzero(g["stage"].to_numpy() == s)[0]), color="0.7", ls="--", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("LBFGS evaluation (stages split by dashes; mean over frames)")
    ax.set_ylabel("weighted loss")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def footage_panel(kept: dict, locations=("chin", "forehead", "chest"), height: int = 240, per_row: int = 4) -> np.ndarray:
    """The footage benchmark's fits to look at (``kept`` as
    :func:`~dexavatar.video.benchmark.run_footage_benchmark` fills it): for each clip, the overlay
    of the middle frame of its first hold at each of ``locations`` (its middle frame when it holds
    none of them; frames framed red: a hand far from its detection), each scaled to ``height`` px, ``per_row`` images a row; uint8."""
    from PIL import Image

    images, titles = [], []
    for name, (clip, fit) in kept.items():
        picks = []
        for loc in locations:
            t = np.flatnonzero(clip.locations == loc)
            if len(t):
                picks.append(int(t[len(t) // 2]))
                titles.append(f"{name}: {loc} ({picks[-1]})")
        if not picks:  # a clip too short to reach a location: its middle frame
            picks.append(clip.num_frames // 2)
            titles.append(f"{name} ({picks[-1]})")
        over = overlay_frames(fit.background()[picks], fit.vertices[picks], fit.faces, fit.observations.camera,
                              keypoints=None, progress=False, marked=fit.far_frames()[picks])
        w = int(round(over.shape[2] * height / over.shape[1]))
        images += [np.asarray(Image.fromarray(im).resize((w, height))) for im in over]
    if not images:
        raise ValueError("footage_panel: no clip was kept (run_footage_benchmark(..., keep=dict) fills it)")
    rows = [side_by_side(images[i:i + per_row], titles=titles[i:i + per_row]) for i in range(0, len(images), per_row)]
    width = max(r.shape[1] for r in rows)
    return np.concatenate([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows])
