"""Figures and renders of the prior notebooks: loss curves, reconstructions beside their inputs,
samples, latent traversals and interpolations.

Poses follow the priors' conventions: body priors work on ``body_pose (N, 21, 3)``; the hand
prior on one hand in the right-hand convention ``(N, 15, 3)`` (rendered as a right hand).
"""
from __future__ import annotations

import numpy as np
import torch

from dexavatar import camera as camera_views
from dexavatar import render

__all__ = ["plot_history", "render_reconstructions", "render_samples", "render_traversal",
           "render_interpolation", "pick_poses"]

_TERMS_SHOWN = ("total", "kl", "recon", "mesh", "orth", "biomech")


def plot_history(history):
    """Per-term training / DEV loss curves of a :class:`~dexavatar.priors.training.TrainResult`."""
    import matplotlib.pyplot as plt

    terms = [t for t in _TERMS_SHOWN if f"train_{t}" in history]
    fig, axes = plt.subplots(1, len(terms), figsize=(3.0 * len(terms), 2.8), squeeze=False)
    for ax, t in zip(axes[0], terms):
        ax.plot(history["epoch"], history[f"train_{t}"], "o-", label="train", ms=3)
        if f"dev_{t}" in history:
            ax.plot(history["epoch"], history[f"dev_{t}"], "s--", label="DEV", ms=3)
        ax.set_title(t, fontsize=9)
        ax.set_xlabel("epoch", fontsize=8)
        ax.tick_params(labelsize=7)
        if history[f"train_{t}"].min() > 0:
            ax.set_yscale("log")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _params(kind: str, pose: torch.Tensor) -> dict:
    pose = pose.reshape(-1, *pose.shape[-2:]).to(torch.float32)
    return {"right_hand_pose": pose} if kind == "hand" else {"body_pose": pose}


def _render_poses(body_model, kind: str, poses: torch.Tensor, titles=None):
    images = []
    for i in range(len(poses)):
        params = _params(kind, poses[i:i + 1])
        out = body_model(**params)
        v = out.vertices[0].detach().numpy()
        camera = camera_views.hand_camera(body_model, "right", None, 220, 190) if kind == "hand" else camera_views.upper_body_camera(240, 260)
        images.append(render.render_mesh(v, body_model.faces_np, camera, supersample=2))
    return render.side_by_side(images, titles=titles, title_size=10)


def pick_poses(poses: torch.Tensor, n: int, seed: int = 0) -> torch.Tensor:
    """``n`` poses drawn (seeded) from a set ``(N, J, 3)``."""
    g = torch.Generator().manual_seed(seed)
    idx = torch.randperm(len(poses), generator=g)[:n]
    return poses[idx]


@torch.no_grad()
def render_reconstructions(prior, poses: torch.Tensor, kind: str, body_model) -> np.ndarray:
    """Two rows: the input poses and their reconstructions (posterior mean, decoded)."""
    prior.eval()
    recon = prior.decode(prior.encode(poses).mean)["pose"]
    top = _render_poses(body_model, kind, poses, [f"input {i}" for i in range(len(poses))])
    bottom = _render_poses(body_model, kind, recon, [f"reconstruction {i}" for i in range(len(poses))])
    return _stack([top, bottom])


@torch.no_grad()
def render_samples(prior, kind: str, body_model, n: int = 6, seed: int = 0) -> np.ndarray:
    """Poses decoded from latents drawn from the prior N(0, I)."""
    prior.eval()
    g = torch.Generator().manual_seed(seed)
    poses = prior.sample(n, generator=g)["pose"]
    return _render_poses(body_model, kind, poses, [f"sample {i}" for i in range(n)])


@torch.no_grad()
def render_traversal(prior, kind: str, body_model, dims=(0, 1), values=(-2.0, -1.0, 0.0, 1.0, 2.0)) -> np.ndarray:
    """One row per latent dimension: the decoded pose as that coordinate sweeps ``values``."""
    prior.eval()
    rows = []
    for d in dims:
        z = torch.zeros(len(values), prior.latent_dim)
        z[:, d] = torch.as_tensor(values)
        poses = prior.decode(z)["pose"]
        rows.append(_render_poses(body_model, kind, poses, [f"z[{d}] = {v:+g}" for v in values]))
    return _stack(rows)


@torch.no_grad()
def render_interpolation(prior, kind: str, body_model, pose_a: torch.Tensor, pose_b: torch.Tensor,
                         steps: int = 5) -> np.ndarray:
    """Decoded poses along the straight line between the latent means of two poses."""
    prior.eval()
    za = prior.encode(pose_a.reshape(1, *pose_a.shape[-2:])).mean
    zb = prior.encode(pose_b.reshape(1, *pose_b.shape[-2:])).mean
    t = torch.linspace(0, 1, steps)[:, None]
    poses = prior.decode((1 - t) * za + t * zb)["pose"]
    return _render_poses(body_model, kind, poses, [f"t = {float(x):.2f}" for x in t[:, 0]])


def _stack(rows) -> np.ndarray:
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    return np.concatenate(rows, axis=0)
