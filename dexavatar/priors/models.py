"""The pose priors of paper §3.3: SignBPoser, SignHPoser and the generic VPoser-like baseline.

All three are variational auto-encoders over axis-angle poses ``(B, J, 3)`` whose decoder emits
the continuous 6D rotation representation (Zhou et al. 2019): two 3-vectors per joint, turned
into a rotation matrix by Gram-Schmidt (``roma.special_gramschmidt``) and into axis-angle by
``roma.rotmat_to_rotvec``.

=============  ===========  ======  ===================================================
prior          class        J       latent (paper)
=============  ===========  ======  ===================================================
SignBPoser     PoseVAE      21      33 (body_pose, joints 1-21)
SignHPoser     PoseVAE      15      23, ONE network for both hands (see below)
generic        VPoserLike   21      32 (VPoser V02_05 layout)
=============  ===========  ======  ===================================================

Choices the paper leaves open (it gives only "3 linear layers, Neuron 512"; docs/conventions.md,
"Priors"):

- **Activation: LeakyReLU (slope 0.01, PyTorch's default).** VPoser, which the sign priors
  follow, uses LeakyReLU; unlike ReLU it has no dead units, which matters for the kit's short
  CPU runs (a unit that dies in the first few hundred steps never recovers).
- **Layers.** ``depth`` linear layers in each half: encoder ``J*3 -> width -> ... -> 2*latent``
  (the last layer is the Gaussian head: mean and a softplus-ed scale, as VPoser); decoder
  ``latent -> width -> ... -> J*6``. No batch norm or dropout in the sign priors (the paper
  lists neither; it also keeps training bit-for-bit deterministic).
- **One hand network.** SignHPoser has one set of weights shared by both hands: a left-hand
  pose is mirrored into the right-hand convention (:func:`~dexavatar.anatomy.mirror_hand_pose`,
  axis (x, y, z) -> (x, -y, -z)) before encoding and mirrored back after decoding
  (:meth:`PoseVAE.encode_hand`, :meth:`PoseVAE.decode_hand`). Each hand still gets its own
  latent (ε_l, ε_r of paper eq. 11). The model is mirror-symmetric to numerical precision, so
  a left hand seen through the mirror *is* a right hand, and sharing the weights doubles the
  training data and guarantees both hands obey the same prior.
- **Initialisation.** The decoder's last layer starts at the rest pose (:func:`init_identity_output`:
  bias = the identity's 6D, weights x 0.1), in all three priors. With PyTorch's default init an
  untrained decoder emits random rotations, and Adam at lr 1e-3 moves a bias by ~1e-3 a step, so
  the kit's short CPU budgets (~250 steps) would spend themselves getting back to near-rest
  poses; joint rotations of signing (and of everyday poses) are centred near the rest pose.

Outputs of :meth:`decode`: ``pose (B, J, 3)`` axis-angle, ``rotmat (B, J, 3, 3)`` and the raw
decoder output ``raw6d (B, J, 3, 2)`` (columns a1, a2 before Gram-Schmidt; the orthogonality
loss reads it). :meth:`encode` returns a ``torch.distributions.Normal`` over ``(B, latent)``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import roma
import torch
from torch import nn

from dexavatar.anatomy.frames import SIDES, mirror_hand_pose

__all__ = ["prior_config_from_name", "PoseVAE", "VPoserLike", "PriorConfig", "build_prior", "sixd_to_rotmat", "mirror_rotmat",
           "KINDS", "VARIANTS", "DEFAULT_LATENT", "DEFAULT_WEIGHTS", "PAPER_SWEEPS", "NEGATIVE_SLOPE", "MIN_SCALE"]

NEGATIVE_SLOPE = 0.01  # LeakyReLU slope (PyTorch's default, VPoser's choice)
MIN_SCALE = 1e-6  # floor on the posterior's standard deviation (softplus(s) + MIN_SCALE)


def sixd_to_rotmat(raw6d: torch.Tensor) -> torch.Tensor:
    """``(..., 3, 2)`` 6D representation -> ``(..., 3, 3)`` rotation matrices (Gram-Schmidt)."""
    return roma.special_gramschmidt(raw6d)


_S = torch.tensor([-1.0, 1.0, 1.0])


def mirror_rotmat(rotmat: torch.Tensor) -> torch.Tensor:
    """The rotation matrices of :func:`~dexavatar.anatomy.mirror_hand_pose`: ``S R S``, S = diag(-1, 1, 1)."""
    s = _S.to(rotmat)
    return rotmat * s[:, None] * s[None, :]


def init_identity_output(linear: nn.Linear, num_joints: int) -> None:
    """Start the decoder's last layer at the rest pose: bias = the identity's 6D (a1 = e_x,
    a2 = e_y per joint), weights scaled by 0.1, so an untrained prior decodes near-identity
    rotations with a raw output close to orthonormal."""
    with torch.no_grad():
        linear.weight.mul_(0.1)
        eye = torch.zeros(num_joints, 3, 2, dtype=linear.bias.dtype)
        eye[:, 0, 0] = 1.0
        eye[:, 1, 1] = 1.0
        linear.bias.copy_(eye.reshape(-1))


class _Prior(nn.Module):
    """The shared interface: encode / decode / forward / sample (subclasses build the layers)."""

    num_joints: int
    latent_dim: int

    def _encoder_params(self, flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def _decoder_raw(self, z: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _flat(self, pose: torch.Tensor) -> torch.Tensor:
        pose = torch.as_tensor(pose, dtype=self._dtype())
        J = self.num_joints
        if pose.shape[-2:] == (J, 3):
            return pose.reshape(*pose.shape[:-2], J * 3)
        if pose.shape[-1] == J * 3:
            return pose
        raise ValueError(f"{type(self).__name__}: pose must have shape (B, {J}, 3) or (B, {J * 3}), "
                         f"got {tuple(pose.shape)}")

    def _dtype(self) -> torch.dtype:
        return next(self.parameters()).dtype

    def encode(self, pose: torch.Tensor) -> torch.distributions.Normal:
        """``pose (B, J, 3)`` axis-angle -> the posterior ``Normal(mean (B, L), scale (B, L))``."""
        mean, scale = self._encoder_params(self._flat(pose))
        return torch.distributions.Normal(mean, scale)

    def decode(self, z: torch.Tensor, rotvec: bool = True) -> dict:
        """``z (B, L)`` -> ``dict(pose (B, J, 3), rotmat (B, J, 3, 3), raw6d (B, J, 3, 2))``;
        without ``pose`` when ``rotvec=False`` (for callers that convert several decodings at once)."""
        z = torch.as_tensor(z, dtype=self._dtype())
        if z.shape[-1] != self.latent_dim:
            raise ValueError(f"{type(self).__name__}: z must have {self.latent_dim} latent dims, got {tuple(z.shape)}")
        raw = self._decoder_raw(z).reshape(*z.shape[:-1], self.num_joints, 3, 2)
        rotmat = sixd_to_rotmat(raw)
        out = {"rotmat": rotmat, "raw6d": raw}
        if rotvec:
            out["pose"] = roma.rotmat_to_rotvec(rotmat)
        return out

    def forward(self, pose: torch.Tensor, sample: bool = True) -> dict:
        """Encode, draw ``z`` (reparameterised; the posterior mean when ``sample=False``), decode.

        Returns the :meth:`decode` dict plus ``q_z`` (the posterior), ``z (B, L)``.
        """
        q_z = self.encode(pose)
        z = q_z.rsample() if sample else q_z.mean
        return {**self.decode(z), "q_z": q_z, "z": z}

    @torch.no_grad()
    def reconstruct(self, pose: torch.Tensor) -> torch.Tensor:
        """``pose (B, J, 3)`` -> its reconstruction through the posterior mean (no gradient)."""
        return self.decode(self.encode(pose).mean)["pose"]

    def sample(self, n: int, generator: torch.Generator | None = None) -> dict:
        """``n`` poses from the prior: z ~ N(0, I), decoded (the :meth:`decode` dict plus ``z``)."""
        z = torch.randn(n, self.latent_dim, generator=generator, dtype=self._dtype())
        return {**self.decode(z), "z": z}

    # -- hands: one network, both sides --------------------------------------------------
    def _check_hand(self, side: str) -> None:
        if self.num_joints != 15:
            raise ValueError(f"{type(self).__name__} has {self.num_joints} joints; the hand helpers need a 15-joint prior")
        if side not in SIDES:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")

    def encode_hand(self, pose: torch.Tensor, side: str) -> torch.distributions.Normal:
        """One hand's ``pose (B, 15, 3)`` -> posterior; a left hand is mirrored into the right-hand
        convention first."""
        self._check_hand(side)
        pose = torch.as_tensor(pose, dtype=self._dtype())
        return self.encode(mirror_hand_pose(pose) if side == "left" else pose)

    def decode_hand(self, z: torch.Tensor, side: str) -> dict:
        """``z (B, L)`` -> that hand's pose (the :meth:`decode` dict); mirrored back for the left hand
        (``raw6d`` stays in the right-hand convention the network works in)."""
        self._check_hand(side)
        out = self.decode(z)
        if side == "left":
            out = {**out, "pose": mirror_hand_pose(out["pose"]), "rotmat": mirror_rotmat(out["rotmat"])}
        return out

    def decode_hands(self, z_left: torch.Tensor, z_right: torch.Tensor) -> dict:
        """Both hands in one pass of the network: ``z_left (B, L)``, ``z_right (B', L)`` ->
        ``{"left": rotmat (B, 15, 3, 3), "right": rotmat (B', 15, 3, 3)}`` (the left mirrored back,
        as :meth:`decode_hand`; no axis-angle: a fit converts all its matrices in one call)."""
        self._check_hand("left")
        R = self.decode(torch.cat([z_left, z_right]), rotvec=False)["rotmat"]
        return {"left": mirror_rotmat(R[:len(z_left)]), "right": R[len(z_left):]}


class PoseVAE(_Prior):
    """SignBPoser (``num_joints=21, latent_dim=33``) / SignHPoser (``15, 23``): see the module doc.

    >>> vae = PoseVAE(21, 33)
    >>> out = vae(torch.zeros(8, 21, 3))        # out["pose"] (8, 21, 3), out["q_z"].mean (8, 33)
    """

    def __init__(self, num_joints: int, latent_dim: int, width: int = 512, depth: int = 3):
        super().__init__()
        if depth < 1:
            raise ValueError(f"depth must be >= 1 linear layer, got {depth}")
        self.num_joints, self.latent_dim, self.width, self.depth = int(num_joints), int(latent_dim), int(width), int(depth)
        self.encoder_net = _mlp(self.num_joints * 3, width, 2 * self.latent_dim, depth)
        self.decoder_net = _mlp(self.latent_dim, width, self.num_joints * 6, depth)
        init_identity_output(self.decoder_net[-1], self.num_joints)

    def _encoder_params(self, flat):
        h = self.encoder_net(flat)
        mean, s = h[..., :self.latent_dim], h[..., self.latent_dim:]
        return mean, nn.functional.softplus(s) + MIN_SCALE

    def _decoder_raw(self, z):
        return self.decoder_net(z)

    def extra_repr(self) -> str:
        return f"num_joints={self.num_joints}, latent_dim={self.latent_dim}, width={self.width}, depth={self.depth}"


def _mlp(d_in: int, width: int, d_out: int, depth: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = d_in
    for _ in range(depth - 1):
        layers += [nn.Linear(d, width), nn.LeakyReLU(NEGATIVE_SLOPE)]
        d = width
    layers.append(nn.Linear(d, d_out))
    return nn.Sequential(*layers)


class VPoserLike(_Prior):
    """The generic baseline in VPoser V02_05's layout, 21 body joints.

    Encoder: BatchNorm1d(63) -> Linear(63, 512) -> LeakyReLU -> BatchNorm1d(512) -> Dropout(0.1)
    -> Linear(512, 512) -> Linear(512, 512) -> Normal(μ = Linear(512, L), σ = softplus(Linear(512, L))).
    Decoder: Linear(L, 512) -> LeakyReLU -> Dropout(0.1) -> Linear(512, 512) -> LeakyReLU ->
    Linear(512, 126) -> 6D Gram-Schmidt -> rotation matrices. (The two heads are VPoser's
    ``NormalDistDecoder``; "Linear(512, 512)" followed by the heads is its third encoder layer.)
    Batch norm and dropout make ``train()`` / ``eval()`` matter: evaluate in ``eval()`` mode.
    """

    def __init__(self, latent_dim: int = 32, width: int = 512, num_joints: int = 21, dropout: float = 0.1):
        super().__init__()
        self.num_joints, self.latent_dim, self.width = int(num_joints), int(latent_dim), int(width)
        self.depth = 3
        d = self.num_joints * 3
        self.encoder_net = nn.Sequential(
            nn.BatchNorm1d(d), nn.Linear(d, width), nn.LeakyReLU(NEGATIVE_SLOPE), nn.BatchNorm1d(width),
            nn.Dropout(dropout), nn.Linear(width, width), nn.Linear(width, width),
        )
        self.mu = nn.Linear(width, self.latent_dim)
        self.logvar = nn.Linear(width, self.latent_dim)  # VPoser's name; it is a pre-softplus scale
        self.decoder_net = nn.Sequential(
            nn.Linear(self.latent_dim, width), nn.LeakyReLU(NEGATIVE_SLOPE), nn.Dropout(dropout),
            nn.Linear(width, width), nn.LeakyReLU(NEGATIVE_SLOPE), nn.Linear(width, self.num_joints * 6),
        )
        init_identity_output(self.decoder_net[-1], self.num_joints)

    def _encoder_params(self, flat):
        lead = flat.shape[:-1]
        h = self.encoder_net(flat.reshape(-1, flat.shape[-1]))  # BatchNorm1d wants (N, C)
        mean = self.mu(h).reshape(*lead, self.latent_dim)
        scale = (nn.functional.softplus(self.logvar(h)) + MIN_SCALE).reshape(*lead, self.latent_dim)
        return mean, scale

    def _decoder_raw(self, z):
        return self.decoder_net(z)

    def extra_repr(self) -> str:
        return f"num_joints={self.num_joints}, latent_dim={self.latent_dim}, width={self.width} (VPoser V02_05 layout)"


# ------------------------------------------------------------------------------------------
# configuration
# ------------------------------------------------------------------------------------------
KINDS = ("body", "hand", "generic")
VARIANTS = ("u", "f", "f+bio")
#: Paper defaults (docs/conventions.md, "Priors"): latent size and loss weights (c1 KL, c2 recon, c3 mesh, c4 orth,
#: c5 weight L2, c6 biomech). The generic prior is trained with the body weights and no biomech
#: term (the paper trains no generic prior), except the KL weight c1 = 1.0: SMPLify-X's prior
#: weights (404² in its first stage) assume a latent ~N(0, I), i.e. posterior means with E|μ|² at
#: most about the latent size, which only c1 = 1 gives (docs/decisions.md, "KL weight of the
#: generic prior").
DEFAULT_LATENT = {"body": 33, "hand": 23, "generic": 32}
DEFAULT_WEIGHTS = {
    "body": (0.001, 0.999, 0.999, 0.01, 0.0001, 1.5),
    "hand": (0.0001, 0.999, 0.999, 0.01, 0.0001, 1.5),
    "generic": (1.0, 0.999, 0.999, 0.01, 0.0001, 0.0),
}
PAPER_SWEEPS = {"body": {"latent_dim": (31, 32, 33)}, "hand": {"latent_dim": (22, 23, 24)},
                "biomech_constant": (0.5, 1.5, 2.5), "variant": VARIANTS}
DEFAULT_LIMITS = {"body": "released", "hand": "kit", "generic": "released"}
POSE_JOINTS = {"body": 21, "hand": 15, "generic": 21}
PRIOR_NAMES = {"body": "signbposer", "hand": "signhposer", "generic": "vposer_like"}


@dataclass(frozen=True)
class PriorConfig:
    """Everything that defines a prior and its training loss (not the optimiser: :class:`TrainConfig`).

    ``kind``: "body" (SignBPoser), "hand" (SignHPoser) or "generic" (VPoser-like, variant "u"
    only). ``variant``: "u" unfiltered data, "f" filtered / rectified, "f+bio" filtered + the
    biomech loss. ``None`` fields take the paper's default for the kind (:data:`DEFAULT_LATENT`,
    :data:`DEFAULT_WEIGHTS`); ``c6`` is the biomech constant of the sweeps {0.5, 1.5, 2.5};
    ``use_biomech`` defaults to ``variant == "f+bio"``. ``mesh_vertices`` / ``mesh_seed``: the
    mesh-loss vertex subset (see :mod:`dexavatar.priors.losses`); ``limits``: the limit table
    of the biomech term (default: body "released", hand "kit"); ``biomech_mode``: "squared"
    (paper eq. 8) or "linear_mean" (released code).

    >>> PriorConfig("hand", variant="f+bio", c6=2.5).weights     # (0.0001, 0.999, 0.999, 0.01, 0.0001, 2.5)
    """

    kind: str = "body"
    variant: str = "f"
    latent_dim: int | None = None
    width: int = 512
    depth: int = 3
    c1: float | None = None
    c2: float | None = None
    c3: float | None = None
    c4: float | None = None
    c5: float | None = None
    c6: float | None = None
    use_biomech: bool | None = None
    mesh_vertices: int = 600
    mesh_seed: int = 0
    limits: str = ""
    biomech_mode: str = "squared"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"PriorConfig.kind must be one of {KINDS}, got {self.kind!r}")
        if self.variant not in VARIANTS:
            raise ValueError(f"PriorConfig.variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.kind == "generic" and self.variant != "u":
            raise ValueError(f"the generic (VPoser-like) prior has no filtered data; variant must be 'u', "
                             f"got {self.variant!r}")
        if self.biomech_mode not in ("squared", "linear_mean"):
            raise ValueError(f"biomech_mode must be 'squared' or 'linear_mean', got {self.biomech_mode!r}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if self.latent_dim is None:
            set_("latent_dim", DEFAULT_LATENT[self.kind])
        for i, v in enumerate(DEFAULT_WEIGHTS[self.kind]):
            key = f"c{i + 1}"
            set_(key, float(v if getattr(self, key) is None else getattr(self, key)))
        if self.use_biomech is None:
            set_("use_biomech", self.variant == "f+bio")
        if self.use_biomech and self.kind == "generic":
            raise ValueError("the generic prior has no biomech term (use_biomech must be False)")
        if not self.limits:
            set_("limits", DEFAULT_LIMITS[self.kind])
        for key in ("latent_dim", "width", "depth", "mesh_vertices", "mesh_seed"):
            set_(key, int(getattr(self, key)))
        set_("use_biomech", bool(self.use_biomech))
        if self.latent_dim < 1 or self.width < 1 or self.depth < 1 or self.mesh_vertices < 0:
            raise ValueError(f"PriorConfig: latent_dim, width, depth must be >= 1 and mesh_vertices >= 0 ({self})")

    @property
    def num_joints(self) -> int:
        return POSE_JOINTS[self.kind]

    @property
    def weights(self) -> tuple[float, ...]:
        """(c1, ..., c6)."""
        return (self.c1, self.c2, self.c3, self.c4, self.c5, self.c6)

    @property
    def biomech_constant(self) -> float:
        return self.c6

    @property
    def name(self) -> str:
        """A file-friendly name, e.g. ``signbposer_f+bio_z33_b1.5`` (checkpoint names)."""
        base = f"{PRIOR_NAMES[self.kind]}_{self.variant}_z{self.latent_dim}"
        return base + (f"_b{self.c6:g}" if self.use_biomech else "")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PriorConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"PriorConfig: unknown fields {unknown}")
        return cls(**d)


def build_prior(config: PriorConfig) -> _Prior:
    """The network of ``config``: :class:`PoseVAE` for body / hand, :class:`VPoserLike` for generic."""
    if config.kind == "generic":
        return VPoserLike(config.latent_dim, width=config.width)
    return PoseVAE(config.num_joints, config.latent_dim, width=config.width, depth=config.depth)


def prior_config_from_name(name: str) -> PriorConfig:
    """``signbposer_f+bio_z33_b1.5`` -> its PriorConfig (the inverse of :attr:`PriorConfig.name`)."""
    kinds = {v: k for k, v in PRIOR_NAMES.items()}
    for stem, kind in kinds.items():
        if name.startswith(stem + "_"):
            rest = name[len(stem) + 1:].split("_")
            variant, latent = rest[0], int(rest[1][1:])
            kw = {"c6": float(rest[2][1:])} if len(rest) > 2 else {}
            return PriorConfig(kind, variant=variant, latent_dim=latent, **kw)
    raise ValueError(f"cannot read a prior configuration from the checkpoint name {name!r}")
