"""Ready priors: the prior checkpoints the default ``dexavatar fit`` / ``fit-video`` use, shipped
with the kit as package data (``dexavatar/priors/shipped/NAME.pt`` + ``manifest.json``).

Each shipped checkpoint was trained by the kit's own code (:func:`train_checkpoint`, the same
steps as :func:`~dexavatar.priors.explore.load_or_train_prior`) on the embedded corpus at the
``fit`` budget, one torch thread, and holds its prior and training configurations and the
sha256 of its training data (:func:`~dexavatar.priors.data.data_hash`). ``manifest.json``
records, per prior: ``file``, ``budget``, ``prior_config``, ``train_config``, ``data_hash``,
``sha256`` and ``bytes`` of the file, ``torch`` version and ``threads`` of the training.

Who uses them: :func:`find_prior` looks every prior up by budget, and with ``shipped=True``
(the ``fit`` and ``fit-video`` commands, :func:`~dexavatar.video.fit_video.fit_video`, and the
classroom notebooks 05, 10 and 11 run by hand) takes the shipped checkpoint when
``results/checkpoints/NAME.pt`` is missing or was trained with a weaker budget, instead of
training one (minutes on a CPU), and says so once. The reproduce run (the notebooks' ``quick`` /
``full`` profiles) never does: it trains its own (``shipped=False``, the default of
:func:`~dexavatar.fitting.fit.load_priors`).

Shipped: the two priors of the ``dexavatar`` preset, the generic VPoser-like prior of the
SMPLify-X / EVA*-like presets (notebook 05, and 11's whole-body framing) and the SignBPoser on
``f`` data that notebook 10 explores, all at the ``fit`` budget.

:func:`train_priors` (``dexavatar train-priors``) rebuilds them with the current code and
reports, per prior, whether the shipped one differs from what the code trains now
(:func:`compare_checkpoints`: configurations, data hash, weights).
"""
from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

from dexavatar import paths
from dexavatar.body_model import load_body_model
from dexavatar.config import profile_entry
from dexavatar.io.jsonio import write_json
from dexavatar.paths import portable_path
from dexavatar.priors import (
    data_hash,
    load_checkpoint,
    prior_dataset,
    save_checkpoint,
    train_config,
    train_prior,
)
from dexavatar.priors.evaluation import latent_calibration
from dexavatar.priors.explore import BUDGET_RANK, checkpoint_budget, load_or_train_prior
from dexavatar.priors.models import prior_config_from_name

__all__ = ["SHIPPED_PRIORS", "shipped_dir", "shipped_manifest", "shipped_checkpoint", "find_prior", "load_ready_prior",
           "train_checkpoint", "compare_checkpoints", "train_priors", "write_shipped_manifest"]

#: the priors shipped with the kit: the ``dexavatar`` preset's two (the default of ``fit`` and
#: ``fit-video``) first, then what the classroom notebooks need besides (05's SMPLify-X / EVA*-like
#: generic prior, 10's SignBPoser on f data)
SHIPPED_PRIORS = ("signbposer_f+bio_z33_b1.5", "signhposer_f+bio_z23_b1.5", "vposer_like_u_z32", "signbposer_f_z33")
_MANIFEST = "manifest.json"
_announced: set = set()


def shipped_dir() -> Path:
    """The package folder of the shipped checkpoints (``dexavatar/priors/shipped``)."""
    return Path(__file__).resolve().parent / "shipped"


def shipped_manifest(folder=None) -> dict:
    """``{"priors": {name: entry}}`` of ``folder`` (default :func:`shipped_dir`); empty when absent."""
    path = Path(folder or shipped_dir()) / _MANIFEST
    if not path.is_file():
        return {"priors": {}}
    return json.loads(path.read_text(encoding="utf-8"))


def shipped_checkpoint(name: str, at_least: str | None = None, config=None, folder=None) -> Path | None:
    """The shipped checkpoint of prior ``name``, or None when the kit ships none, it was trained
    with a weaker budget than ``at_least`` (tiny < quick < fit < full), or its configuration
    differs from ``config`` (a :class:`~dexavatar.priors.models.PriorConfig`)."""
    folder = Path(folder or shipped_dir())
    entry = shipped_manifest(folder)["priors"].get(name)
    if entry is None or not (folder / entry["file"]).is_file():
        return None
    if at_least is not None and BUDGET_RANK.get(entry.get("budget") or "tiny", 0) < BUDGET_RANK[at_least]:
        return None
    if config is not None and entry.get("prior_config") != config.to_dict():
        return None
    return folder / entry["file"]


def _rank(budget: str | None) -> int:
    return BUDGET_RANK.get(budget or "tiny", 0)


def find_prior(name: str, at_least: str | None = None, shipped: bool = True, config=None) -> dict | None:
    """Look prior ``name`` up by budget: the checkpoint a fit or a notebook should load, or None
    when none will do (then it is trained).

    The candidates are ``results/checkpoints/NAME.pt`` and, with ``shipped``, the kit's own
    (:func:`shipped_checkpoint`), each only when it holds the configuration of ``name`` (or
    ``config``) and was trained with a budget of at least ``at_least`` (tiny < quick < fit < full;
    None: any). The strongest budget wins and a tie goes to ``results/checkpoints`` (the reproduce
    run's training, or yours), so a weaker checkpoint, such as the tiny ones a quick lesson
    trains, never takes over a shipped one. Returns ``{"name", "checkpoint" (path), "source"
    ("results" or "shipped"), "train_profile"}``."""
    config = config if config is not None else prior_config_from_name(name)
    found = []
    path = paths.checkpoint_path(name)
    if path.is_file():
        budget = checkpoint_budget(path)
        if (at_least is None or _rank(budget) >= _rank(at_least)) and load_checkpoint(path)[1] == config:
            found.append({"name": name, "checkpoint": str(path), "source": "results", "train_profile": budget})
    ready = shipped_checkpoint(name, at_least=at_least, config=config) if shipped else None
    if ready is not None:
        budget = shipped_manifest()["priors"][name].get("budget")
        found.append({"name": name, "checkpoint": str(ready), "source": "shipped", "train_profile": budget})
    return max(found, key=lambda f: _rank(f["train_profile"]), default=None)  # max keeps the first of a tie


def load_ready_prior(config, body_model, at_least: str | None = "fit", shipped: bool = True,
                     training: str | None = None, progress: bool = False):
    """``(prior, info)``: the checkpoint :func:`find_prior` picks, else one trained now with
    ``training`` (default ``at_least``, else tiny) by
    :func:`~dexavatar.priors.explore.load_or_train_prior` (which, without ``at_least``, also
    takes notebook 04's sweep checkpoint of the configuration). ``info`` as :func:`find_prior`'s,
    with ``trained_here``."""
    info = find_prior(config.name, at_least, shipped, config)
    if info is None:
        prior, info = load_or_train_prior(config, body_model, training=training or at_least or "tiny",
                                          progress=progress, at_least=at_least)
        return prior, {"source": "results", **info}
    if info["source"] == "shipped":
        path = paths.checkpoint_path(config.name)
        announce(config.name, Path(info["checkpoint"]),
                 f"{portable_path(path)} {'holds a weaker or another prior' if path.exists() else 'does not exist'}")
    prior, _, _ = load_checkpoint(info["checkpoint"], expected_config=config)
    return prior, {**info, "trained_here": False}


def _in_kernel() -> bool:
    return type(sys.stderr).__module__.startswith("ipykernel")


def announce(name: str, path: Path, why: str) -> None:
    """Say once per process that the shipped prior ``name`` is used (stderr; nothing in a notebook
    kernel, where the classroom notebooks show and record the priors they used themselves)."""
    if name in _announced:
        return
    _announced.add(name)
    if _in_kernel():
        return
    print(f"using the prior {name} shipped with the kit ({portable_path(path)}; {why}); `dexavatar train-priors` "
          f"rebuilds it, notebook 03_train_prior trains your own", file=sys.stderr, flush=True)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def train_checkpoint(config, budget: str, body_model, path, progress: bool = False, threads: int | None = 1) -> Path:
    """Train the prior of ``config`` (PriorConfig) with the ``budget`` profile on the embedded
    corpus (tiny corpus for ``tiny``, else quick; ``prior_data`` of :data:`dexavatar.config.PROFILES`)
    and save it to ``path`` with its configs, data hash, history and latent calibration.
    ``threads``: torch intra-op threads during training (1: the notebooks' setting, so the
    weights can be compared bit for bit on one machine; None: leave as is)."""
    corpus = "tiny" if budget == "tiny" else "quick"
    data = prior_dataset(config.kind, config.variant, body_model, profile=corpus, **profile_entry(budget, "prior_data"))
    tc = train_config(budget, num_threads=threads) if threads else train_config(budget)
    result = train_prior(config, tc, data, body_model, progress=progress)
    # the stored train config is the profile's own (num_threads is how, not what, it trained)
    stored = train_config(budget)
    extra = {"latent_calibration": latent_calibration(result.model, data)}
    return save_checkpoint(path, result.model, result.prior_config, stored, data_hash(data), result.history,
                           extra=extra)


def compare_checkpoints(reference, candidate, atol: float = 0.0) -> dict:
    """Compare two prior checkpoints (paths): ``prior_config``, ``train_config``, ``data_hash``
    and the weights. Returns ``{"verdict": "same" | "differs", "differences": [what differs],
    "max_abs_weight_diff": float, "prior_config", "train_config", "data_hash", "weights"}`` (each
    of the last four ``"same"`` or ``"differs"``; weights are the same when every tensor has the
    same shape and ``max |a - b| <= atol``)."""
    ma, ca, meta_a = load_checkpoint(reference)
    mb, cb, meta_b = load_checkpoint(candidate)
    tca = meta_a["train_config"].to_dict() if meta_a.get("train_config") else None
    tcb = meta_b["train_config"].to_dict() if meta_b.get("train_config") else None
    for d in (tca, tcb):
        if d is not None:
            d.pop("num_threads", None)
    out = {"prior_config": "same" if ca.to_dict() == cb.to_dict() else "differs",
           "train_config": "same" if tca == tcb else "differs",
           "data_hash": "same" if meta_a.get("data_hash") == meta_b.get("data_hash") else "differs"}
    sa, sb = ma.state_dict(), mb.state_dict()
    diff = float("inf")
    if set(sa) == set(sb) and all(sa[k].shape == sb[k].shape for k in sa):
        diff = max((float((sa[k].double() - sb[k].double()).abs().max()) if sa[k].numel() else 0.0) for k in sa)
    out["weights"] = "same" if diff <= atol else "differs"
    out["max_abs_weight_diff"] = diff
    out["differences"] = [k for k in ("prior_config", "train_config", "data_hash", "weights") if out[k] != "same"]
    out["verdict"] = "same" if not out["differences"] else "differs"
    return out


def write_shipped_manifest(folder, names, threads: int | None = 1) -> Path:
    """(Re)write ``folder/manifest.json`` for the checkpoints ``folder/NAME.pt`` of ``names``."""
    folder = Path(folder)
    manifest = shipped_manifest(folder)
    manifest.setdefault("priors", {})
    for name in names:
        path = folder / f"{name}.pt"
        _, cfg, meta = load_checkpoint(path)
        tc = meta["train_config"]
        manifest["priors"][name] = {
            "file": path.name, "budget": tc.profile if tc is not None else None,
            "prior_config": cfg.to_dict(), "train_config": tc.to_dict() if tc is not None else None,
            "data_hash": meta.get("data_hash"), "sha256": _sha256(path), "bytes": path.stat().st_size,
            "torch": meta.get("torch_version"), "threads": threads, "saved_at": meta.get("saved_at"),
        }
    manifest["note"] = ("Prior checkpoints shipped with the kit, trained by `dexavatar train-priors` on the "
                        "embedded corpora; see dexavatar/priors/ready.py.")
    path = folder / _MANIFEST
    write_json(path, manifest, indent=1, sort_keys=True)
    return path


def train_priors(out=None, names=None, budget: str | None = None, body_model=None, check: bool = False,
                 reference=None, progress: bool = True, threads: int | None = 1, atol: float = 0.0) -> list[dict]:
    """Rebuild the shipped priors with the current code and compare each with the shipped one.

    ``out``: where the new checkpoints (and their manifest) go, default the package folder
    (:func:`shipped_dir`); ``check=True`` writes nothing (trains into a temporary folder and
    only compares). ``names``: default :data:`SHIPPED_PRIORS`. ``budget``: default the shipped
    one's (``fit``). ``reference``: the folder of the checkpoints to compare with (default the
    package folder). Returns one dict per prior: ``name``, ``budget``, ``path`` (the new
    checkpoint, None with ``check``), ``shipped`` (the reference path or None when none was
    shipped) and, when there is a reference, :func:`compare_checkpoints`'s fields."""
    import shutil


    names = list(names or SHIPPED_PRIORS)
    ref_dir = Path(reference or shipped_dir())
    ref_manifest = shipped_manifest(ref_dir)["priors"]
    if body_model is None:
        body_model = load_body_model()
    out_dir = None if check else Path(out or shipped_dir())
    reports = []
    with tempfile.TemporaryDirectory(prefix="dexavatar-train-priors-") as tmp:
        # reference checkpoints are copied first: training may write over them (out = reference)
        refs = {}
        for name in names:
            entry = ref_manifest.get(name)
            src = ref_dir / (entry["file"] if entry else f"{name}.pt")
            if src.is_file():
                refs[name] = Path(tmp) / f"reference_{name}.pt"
                shutil.copy2(src, refs[name])
        for name in names:
            config = prior_config_from_name(name)
            b = budget or (ref_manifest.get(name) or {}).get("budget") or "fit"
            target = Path(tmp) / f"{name}.pt"
            train_checkpoint(config, b, body_model, target, progress=progress, threads=threads)
            rep = {"name": name, "budget": b, "shipped": str(ref_dir / f"{name}.pt") if name in refs else None,
                   "path": None}
            if name in refs:
                rep.update(compare_checkpoints(refs[name], target, atol=atol))
            else:
                rep.update(verdict="new", differences=[])
            if out_dir is not None:
                out_dir.mkdir(parents=True, exist_ok=True)
                shutil.copy2(target, out_dir / f"{name}.pt")
                rep["path"] = str(out_dir / f"{name}.pt")
            reports.append(rep)
        if out_dir is not None:
            write_shipped_manifest(out_dir, names, threads=threads)
    return reports
