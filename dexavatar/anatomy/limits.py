"""Joint limits as data (``params/limits/*.yaml``) and the bio-mechanical penalty (paper eq. 8).

Tables: ``body_released`` (default), ``body_clinical``; ``hand_kit`` (default), ``hand_manotorch``,
``hand_known``, ``hand_clinical``. Each row names its source in the file. A table is loaded by
name (``load_body_limits("released")``) or by path (a user's own table in the same layout).

Penalty (docs/conventions.md, "The bio-mechanical penalty"): ``L = sum_j || max(theta - hi, lo - theta, 0) ||^2`` in radians,
zero inside the bounds and quadratic outside; the released code's variant (mean of the linear
hinge) is ``mode="linear_mean"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import yaml

from dexavatar import paths
from dexavatar.anatomy.frames import ARM_JOINT_NAMES, BODY_AXES, HAND_AXES, HAND_JOINTS

__all__ = [
    "JointLimits",
    "load_body_limits",
    "load_hand_limits",
    "limit_tables",
    "violations",
    "biomech_penalty",
    "effective_bounds",
    "alternative_euler",
    "closest_euler",
]

MCP_SPLAY_SCALE_LIMIT = 70.0  # KNOWN-Hand: splay range * (1 - min(bend, 70) / 70)


@dataclass(frozen=True)
class JointLimits:
    """Bounds ``lo, hi (J, 3)`` in degrees for ``joints`` along ``axes``."""

    name: str
    joints: tuple[str, ...]
    axes: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    source: str
    path: Path
    scale_mcp_splay_with_bend: bool = False

    def as_frame(self):
        """The table as a pandas DataFrame (one row per joint, min/max per axis)."""
        import pandas as pd

        cols = {f"{a}_min": self.lo[:, i] for i, a in enumerate(self.axes)}
        cols |= {f"{a}_max": self.hi[:, i] for i, a in enumerate(self.axes)}
        return pd.DataFrame(cols, index=list(self.joints))


def limit_tables() -> dict[str, list[str]]:
    """Names of the limit tables shipped in ``params/limits`` by kind."""
    names = sorted(p.stem for p in (paths.params_dir() / "limits").glob("*.yaml"))
    return {kind: [n[len(kind) + 1 :] for n in names if n.startswith(kind + "_")] for kind in ("body", "hand")}


def _load(kind: str, name_or_path: str | Path, joints: tuple[str, ...], axes: tuple[str, ...]) -> JointLimits:
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = paths.params_dir() / "limits" / f"{kind}_{name_or_path}.yaml"
    if not path.exists():
        raise FileNotFoundError(
            f"{kind} limit table {name_or_path!r} not found ({path}); available: {limit_tables()[kind]} "
            "or a path to a .yaml table in the same layout"
        )
    data = yaml.safe_load(path.read_text())
    rows = (data or {}).get("joints")
    if not isinstance(rows, dict):
        raise ValueError(f"{path}: expected a 'joints' mapping of joint -> {{min: [..], max: [..]}}")
    missing = [j for j in joints if j not in rows]
    unknown = [j for j in rows if j not in joints]
    if missing or unknown:
        raise ValueError(f"{path}: joints missing {missing}, unknown {unknown}; expected exactly {list(joints)}")
    lo = np.array([rows[j]["min"] for j in joints], dtype=np.float64)
    hi = np.array([rows[j]["max"] for j in joints], dtype=np.float64)
    if lo.shape != (len(joints), 3) or hi.shape != lo.shape:
        raise ValueError(f"{path}: every min/max must list 3 angles ({', '.join(axes)})")
    bad = [joints[i] for i in np.flatnonzero(np.any(lo > hi, axis=1))]
    if bad:
        raise ValueError(f"{path}: min > max for {bad}")
    return JointLimits(
        name=str(data.get("name", path.stem)),
        joints=joints,
        axes=axes,
        lo=lo,
        hi=hi,
        source=str(data.get("source", "")),
        path=path,
        scale_mcp_splay_with_bend=bool(data.get("scale_mcp_splay_with_bend", False)),
    )


def load_body_limits(name_or_path: str | Path = "released") -> JointLimits:
    """Bounds of :data:`~dexavatar.anatomy.frames.ARM_JOINT_NAMES` (intrinsic XYZ Euler, degrees)."""
    return _load("body", name_or_path, ARM_JOINT_NAMES, BODY_AXES)


def load_hand_limits(name_or_path: str | Path = "kit") -> JointLimits:
    """Bounds of the 15 hand joints as (twist, splay, bend) degrees, right-hand convention."""
    return _load("hand", name_or_path, HAND_JOINTS, HAND_AXES)


_MCP = [HAND_JOINTS.index(f"{f}1") for f in ("index", "middle", "ring", "pinky")]


def effective_bounds(angles: torch.Tensor, limits: JointLimits) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample bounds (..., J, 3), degrees: the table, with KNOWN-Hand's MCP splay scaling
    by the (clamped) bend when the table asks for it."""
    lo = torch.as_tensor(limits.lo, dtype=angles.dtype, device=angles.device)
    hi = torch.as_tensor(limits.hi, dtype=angles.dtype, device=angles.device)
    lo, hi = lo.expand_as(angles).clone(), hi.expand_as(angles).clone()
    if limits.scale_mcp_splay_with_bend:
        bend = torch.minimum(torch.maximum(angles[..., _MCP, 2], lo[..., _MCP, 2]), hi[..., _MCP, 2])
        factor = 1.0 - bend.clamp(min=0.0, max=MCP_SPLAY_SCALE_LIMIT) / MCP_SPLAY_SCALE_LIMIT
        lo[..., _MCP, 1] = lo[..., _MCP, 1] * factor
        hi[..., _MCP, 1] = hi[..., _MCP, 1] * factor
    return lo, hi


def _wrap(deg: torch.Tensor) -> torch.Tensor:
    return torch.remainder(deg + 180.0, 360.0) - 180.0


def alternative_euler(angles: torch.Tensor) -> torch.Tensor:
    """The other intrinsic XYZ Euler triple of the same rotation, (..., 3) degrees.

    Every rotation has two: (a, b, c) with |b| <= 90 (the canonical one) and
    (a + 180, +-180 - b, c + 180), whose middle angle lies beyond +-90.
    """
    a, b, c = angles.unbind(-1)
    b2 = torch.where(b >= 0, 180.0 - b, -180.0 - b)
    return torch.stack([_wrap(a + 180.0), b2, _wrap(c + 180.0)], dim=-1)


def closest_euler(angles: torch.Tensor, limits: JointLimits) -> torch.Tensor:
    """Per joint, the Euler triple (canonical or alternative) that violates ``limits`` least.

    A rotation lies inside a range of motion if either of its XYZ triples does. The released
    DexAvatar code only evaluates the canonical triple (middle angle from asin, so |y| <= 90):
    its elbow bound y in [-160, 0] can then never be reached past 90 degrees, and every elbow
    flexed beyond 90 degrees breaks the x / z bounds instead. Choosing the closer triple makes
    the published bounds mean what they say; ties keep the canonical triple.
    """
    alt = alternative_euler(angles)
    cost = violations(angles, limits).abs().sum(-1)
    cost_alt = violations(alt, limits).abs().sum(-1)
    return torch.where((cost_alt < cost)[..., None], alt, angles)


def violations(angles, limits: JointLimits, tolerance: float = 0.0) -> torch.Tensor:
    """Signed excess (..., J, 3) in degrees: > 0 above ``hi``, < 0 below ``lo``, 0 inside.

    ``tolerance`` (degrees) widens every bound (for "zero within tolerance" checks).
    """
    angles = torch.as_tensor(angles)
    lo, hi = effective_bounds(angles, limits)
    above = (angles - hi - tolerance).clamp(min=0.0)
    below = (lo - tolerance - angles).clamp(min=0.0)
    return above - below


def biomech_penalty(
    angles: torch.Tensor, limits: JointLimits, mode: str = "squared", reduce: str = "sum"
) -> torch.Tensor:
    """Bio-mechanical penalty of angles ``(..., J, 3)`` in degrees -> ``(...)`` (or a scalar).

    ``mode="squared"`` (paper eq. 8): sum over joints and axes of the squared hinge, radians.
    ``mode="linear_mean"`` (released code): mean over joints and axes of the linear hinge, radians.
    ``reduce``: "sum" / "mean" over the leading dims, or "none" for per-sample values.
    Differentiable; zero exactly inside the bounds. Of the two XYZ Euler triples of each joint
    rotation the one closer to the bounds is penalised (:func:`closest_euler`).
    """
    excess = torch.deg2rad(violations(closest_euler(angles, limits), limits).abs())
    if mode == "squared":
        per = excess.square().sum(dim=(-1, -2))
    elif mode == "linear_mean":
        per = excess.mean(dim=(-1, -2))
    else:
        raise ValueError(f"mode must be 'squared' or 'linear_mean', got {mode!r}")
    if reduce == "none":
        return per
    if reduce == "sum":
        return per.sum()
    if reduce == "mean":
        return per.mean()
    raise ValueError(f"reduce must be 'sum', 'mean' or 'none', got {reduce!r}")
