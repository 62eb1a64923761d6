"""Training loop and checkpoints of the priors (paper §3.3: Adam, lr 1e-3).

Profiles (:meth:`TrainConfig.quick`, :meth:`TrainConfig.full`):

- **quick** (notebooks' default, classroom laptops): at most 8,000 train poses (every k-th
  frame), 4 epochs of batch 128 (~250 Adam steps), a fixed budget (no early stopping), DEV loss
  on at most 1,024 poses per epoch: seconds per prior, so notebook 04's sweep runs fit in a few
  minutes. Batch 128 rather than 256: a step's cost is mostly the body-model skinning, which
  scales with the batch, so halving the batch doubles the steps for a little more time and a
  clearly better quick prior (docs/decisions.md, "Prior training batch").
- **full**: every train pose, up to 100 epochs, early stopping with patience 10 on the DEV loss
  (the best epoch's weights are kept), DEV loss on at most 8,192 poses.

Determinism: the run happens inside ``torch.random.fork_rng`` seeded with ``seed`` (weight
init, reparameterisation noise, dropout) and shuffles with its own seeded generator, so the same
configs and data give bit-identical weights on the same machine and thread count (the global RNG
state of the caller is left untouched). ``num_threads`` pins torch's intra-op threads during the
run (restored afterwards).

Checkpoints (:func:`save_checkpoint` / :func:`load_checkpoint`) hold the weights, both configs,
the data hash and the history; loading rebuilds the network from the stored config and refuses
(with the file and what differs) weights that do not fit it, a config other than the expected
one, or data other than the expected hash.
"""
from __future__ import annotations

import copy
import io
import json
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import pandas as pd
import torch
from tqdm.auto import tqdm

from dexavatar.config import ProfiledConfig
from dexavatar.io.jsonio import dumps_json
from dexavatar.priors.data import subsample_step
from dexavatar.priors.losses import PRIOR_TERMS, loss_context, prior_loss, skin
from dexavatar.priors.models import PriorConfig, build_prior

__all__ = ["TrainConfig", "TrainResult", "train_config", "train_prior", "save_checkpoint", "load_checkpoint",
           "CHECKPOINT_FORMAT", "CHECKPOINT_VERSION"]

CHECKPOINT_FORMAT = "dexavatar-prior"
CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class TrainConfig(ProfiledConfig):
    """Optimiser and budget of one training run (see the module doc for the profiles).

    ``patience``: None = a fixed budget of ``epochs``; otherwise stop after ``patience`` epochs
    without a DEV-loss improvement larger than ``min_delta`` and keep the best epoch's weights.
    ``max_train_frames`` / ``max_dev_frames``: every k-th pose beyond these (None = all).
    """

    PROFILE_ENTRY = "prior_training"

    epochs: int = 4
    batch_size: int = 128
    lr: float = 1e-3
    seed: int = 0
    max_train_frames: int | None = 8000
    max_dev_frames: int | None = 1024
    patience: int | None = None
    min_delta: float = 0.0
    num_threads: int | None = None
    profile: str = "quick"

    def __post_init__(self):
        if self.epochs < 1 or self.batch_size < 2 or not self.lr > 0:
            raise ValueError(f"TrainConfig: epochs >= 1, batch_size >= 2 and lr > 0 needed ({self})")
        if self.patience is not None and self.patience < 1:
            raise ValueError(f"TrainConfig.patience must be None or >= 1, got {self.patience}")

    @classmethod
    def from_profile(cls, name: str, **overrides) -> TrainConfig:
        """The budget of ``name`` (tiny / quick / fit / full), recorded in ``profile``. ``fit``: the
        priors the fitting uses in the quick reproduce run, ~10x the quick budget (the quick priors'
        reconstruction error limits what a latent-space fit can reach)."""
        return super().from_profile(name, **{"profile": name, **overrides})

    @classmethod
    def fit(cls, **overrides) -> TrainConfig:
        return cls.from_profile("fit", **overrides)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})


def train_config(profile: str = "quick", **overrides) -> TrainConfig:
    """The :class:`TrainConfig` of a profile name (tiny / quick / fit / full) with overrides."""
    return TrainConfig.from_profile(profile, **overrides)


@dataclass
class TrainResult:
    """A trained prior (``model``, in eval mode) and how it got there.

    ``history``: one row per epoch, columns ``epoch``, ``train_<term>`` / ``dev_<term>`` for
    every term of :data:`~dexavatar.priors.losses.PRIOR_TERMS` and ``total`` (unweighted terms,
    weighted total), ``seconds`` (cumulative). ``seconds``: wall time of the whole call;
    ``samples_per_s``: training poses per second of the optimisation steps alone.
    """

    model: torch.nn.Module
    history: pd.DataFrame
    seconds: float
    samples_per_s: float
    prior_config: PriorConfig
    train_config: TrainConfig
    best_epoch: int
    stopped_early: bool
    train_frames: int
    dev_frames: int


def _poses(x, num_joints: int, what: str) -> torch.Tensor:
    t = torch.as_tensor(x, dtype=torch.float32)
    if t.ndim != 3 or t.shape[1:] != (num_joints, 3):
        raise ValueError(f"{what} poses must have shape (N, {num_joints}, 3), got {tuple(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError(f"{what} poses contain NaN or infinite values")
    return t


def _chunks(n: int, size: int):
    for a in range(0, n, size):
        yield a, min(a + size, n)


def _evaluate_loss(model, poses, targets, cfg, body_model, ctx, batch_size) -> dict:
    sums = {k: 0.0 for k in (*PRIOR_TERMS, "total")}
    model.eval()
    with torch.no_grad():
        for a, b in _chunks(len(poses), batch_size):
            _, terms = prior_loss(model, poses[a:b], cfg, body_model, ctx, target_vertices=targets[a:b], sample=False)
            for k, v in terms.items():
                sums[k] += float(v) * (b - a)
    return {k: v / max(len(poses), 1) for k, v in sums.items()}


def _skin_all(body_model, poses, ctx, batch_size) -> torch.Tensor:
    with torch.no_grad():
        parts = [skin(body_model, poses[a:b], ctx) for a, b in _chunks(len(poses), 4 * batch_size)]
    return torch.cat(parts) if parts else torch.zeros(0, len(ctx.vertex_ids), 3)


def train_prior(prior_config: PriorConfig, train_config: TrainConfig, data: dict, body_model,
                progress: bool = True, on_step=None) -> TrainResult:
    """Train the prior of ``prior_config`` on ``data["train"]`` (``(N, J, 3)`` canonical axis-angle,
    e.g. :func:`~dexavatar.priors.data.prior_dataset`), scoring ``data["dev"]`` every epoch.
    ``on_step(done, total)``: called after every optimiser step (a progress bar elsewhere)."""
    t_start = time.perf_counter()
    cfg, tc = prior_config, train_config
    J = cfg.num_joints
    train = _poses(data["train"], J, "train")
    train = train[::subsample_step(len(train), tc.max_train_frames)]
    if len(train) < 2:
        raise ValueError(f"need at least 2 train poses, got {len(train)}")
    dev = data.get("dev")
    dev = _poses(dev, J, "dev") if dev is not None and len(dev) else None
    if dev is not None:
        dev = dev[::subsample_step(len(dev), tc.max_dev_frames)]

    old_threads = torch.get_num_threads()
    if tc.num_threads:
        torch.set_num_threads(int(tc.num_threads))
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(tc.seed)
            model = build_prior(cfg)
            ctx = loss_context(cfg, body_model)
            train_targets = _skin_all(body_model, train, ctx, tc.batch_size)
            dev_targets = _skin_all(body_model, dev, ctx, tc.batch_size) if dev is not None else None
            opt = torch.optim.Adam(model.parameters(), lr=tc.lr)
            gen = torch.Generator().manual_seed(tc.seed)
            n = len(train)
            steps = sum(1 for a, b in _chunks(n, tc.batch_size) if b - a >= 2)
            rows, best, best_state, best_epoch, bad, stopped = [], math.inf, None, 0, 0, False
            step_seconds, seen = 0.0, 0
            bar = tqdm(total=tc.epochs * steps, desc=cfg.name, disable=not progress, leave=False)
            done_steps = 0
            for epoch in range(1, tc.epochs + 1):
                model.train()
                perm = torch.randperm(n, generator=gen)
                sums = {k: 0.0 for k in (*PRIOR_TERMS, "total")}
                epoch_seen = 0
                t0 = time.perf_counter()
                for a, b in _chunks(n, tc.batch_size):
                    if b - a < 2:  # batch norm needs 2 samples; drop a last batch of one
                        continue
                    idx = perm[a:b]
                    total, terms = prior_loss(model, train[idx], cfg, body_model, ctx, target_vertices=train_targets[idx])
                    if not torch.isfinite(total):
                        raise FloatingPointError(f"{cfg.name}: the loss became {float(total)} at epoch {epoch} "
                                                 f"(terms {({k: float(v) for k, v in terms.items()})}); lower lr")
                    opt.zero_grad(set_to_none=True)
                    total.backward()
                    opt.step()
                    for k, v in terms.items():
                        sums[k] += float(v) * (b - a)
                    epoch_seen += b - a
                    bar.update(1)
                    bar.set_postfix(loss=f"{float(terms['total']):.4f}", refresh=False)
                    done_steps += 1
                    if on_step is not None:
                        on_step(done_steps, tc.epochs * steps)
                step_seconds += time.perf_counter() - t0
                seen += epoch_seen
                row = {"epoch": epoch, **{f"train_{k}": v / epoch_seen for k, v in sums.items()}}
                if dev is not None:
                    d = _evaluate_loss(model, dev, dev_targets, cfg, body_model, ctx, tc.batch_size)
                    row |= {f"dev_{k}": v for k, v in d.items()}
                row["seconds"] = time.perf_counter() - t_start
                rows.append(row)
                score = row.get("dev_total", row["train_total"])
                if score < best - tc.min_delta:
                    best, best_epoch, bad = score, epoch, 0
                    if tc.patience is not None:
                        best_state = copy.deepcopy(model.state_dict())
                else:
                    bad += 1
                if tc.patience is not None and bad >= tc.patience:
                    stopped = epoch < tc.epochs
                    break
            bar.close()
            if tc.patience is not None and best_state is not None:
                model.load_state_dict(best_state)
            elif tc.patience is None:
                best_epoch = len(rows)
    finally:
        torch.set_num_threads(old_threads)
    model.eval()
    history = pd.DataFrame(rows)
    return TrainResult(model=model, history=history, seconds=time.perf_counter() - t_start,
                       samples_per_s=seen / step_seconds if step_seconds > 0 else float("nan"),
                       prior_config=cfg, train_config=tc, best_epoch=int(best_epoch), stopped_early=bool(stopped),
                       train_frames=int(n), dev_frames=int(len(dev)) if dev is not None else 0)


# ------------------------------------------------------------------------------------------
# checkpoints
# ------------------------------------------------------------------------------------------
def save_checkpoint(path, model, prior_config: PriorConfig, train_config: TrainConfig | None, data_hash: str,
                    history: pd.DataFrame | None = None, extra: dict | None = None) -> Path:
    """Write ``model``'s weights with its configs, data hash and history to ``path`` (``.pt``).

    ``extra``: JSON-serialisable notes (e.g. the data ``info`` or evaluation figures).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "prior_config": prior_config.to_dict(),
        "train_config": train_config.to_dict() if train_config is not None else None,
        "data_hash": str(data_hash),
        "history": history.to_json(orient="split") if history is not None else None,
        "architecture": {k: list(v.shape) for k, v in model.state_dict().items()},
        "model_class": type(model).__name__,
        "torch_version": torch.__version__,
        "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "extra": extra or {},
    }
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
               "meta_json": dumps_json(meta),
               "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()}}
    # a unique temporary name per save (two trainings of one prior never write the same file),
    # then an atomic rename: a reader sees the old checkpoint or the new one, never a torn file
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(payload, fh)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path




def load_checkpoint(path, expected_data_hash: str | None = None, expected_config: PriorConfig | dict | None = None,
                    map_location: str | torch.device = "cpu") -> tuple[torch.nn.Module, PriorConfig, dict]:
    """The prior stored at ``path`` (eval mode), its :class:`PriorConfig` and the rest of the metadata.

    ``meta``: ``train_config`` (:class:`TrainConfig` or None), ``data_hash``, ``history``
    (DataFrame or None), ``architecture``, ``model_class``, ``torch_version``, ``saved_at``,
    ``extra``. Raises FileNotFoundError for a missing file and ValueError naming the file and
    the difference when the weights do not fit the stored config's network, when
    ``expected_config`` differs from the stored config, or when ``expected_data_hash`` differs.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"prior checkpoint {path} does not exist (train it first, e.g. notebook 03_train_prior)")
    payload = torch.load(path, map_location=map_location, weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a DexAvatar prior checkpoint (format {payload.get('format') if isinstance(payload, dict) else type(payload).__name__!r})")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"{path}: checkpoint version {payload.get('version')}, this kit reads {CHECKPOINT_VERSION}")
    meta = json.loads(payload["meta_json"])
    cfg = PriorConfig.from_dict(meta["prior_config"])
    state = payload["state_dict"]

    if expected_config is not None:
        want = expected_config.to_dict() if isinstance(expected_config, PriorConfig) else \
            PriorConfig.from_dict(dict(expected_config)).to_dict()
        diff = [f"{k}: checkpoint {v!r}, expected {want[k]!r}" for k, v in cfg.to_dict().items() if want.get(k) != v]
        if diff:
            raise ValueError(f"{path}: prior config differs from the expected one: " + "; ".join(diff))
    if expected_data_hash is not None and meta.get("data_hash") != expected_data_hash:
        raise ValueError(f"{path}: trained on data with hash {str(meta.get('data_hash'))[:16]}..., expected "
                         f"{str(expected_data_hash)[:16]}...; the training data changed (retrain, or load "
                         "without expected_data_hash to use it anyway)")

    model = build_prior(cfg)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: file {tuple(state[k].shape)}, config {tuple(own[k].shape)}"
              for k in sorted(set(own) & set(state)) if tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing {missing[:6]}{' ...' if len(missing) > 6 else ''}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:6]}{' ...' if len(unexpected) > 6 else ''}")
        if shapes:
            parts.append("shape mismatch " + "; ".join(shapes[:6]))
        raise ValueError(f"{path}: the weights do not match the network of its config "
                         f"({cfg.name}, {type(model).__name__} latent {cfg.latent_dim}, width {cfg.width}, "
                         f"depth {cfg.depth}): " + ", ".join(parts))
    model.load_state_dict(state)
    model.eval()
    history = meta.get("history")
    meta["history"] = pd.read_json(io.StringIO(history), orient="split") if history else None
    meta["train_config"] = TrainConfig.from_dict(meta["train_config"]) if meta.get("train_config") else None
    meta["prior_config"] = cfg
    return model, cfg, meta
