"""Fit methods on an evaluation set and score them: what notebooks 05-09 call.

An *evaluation source* is either the synthetic evaluation set (the embedded default, a profile
name or an :class:`~dexavatar.synthetic.eval_set.EvalSetConfig`, optionally corrupted) or a real
SGNify-layout folder with detector outputs (:func:`~dexavatar.fitting.observations.load_observations`
and ``<sign>/gt_meshes``). :func:`run_method` fits one preset on it, caches the fits under
``results/fits/<method>__<key>/`` (``key`` hashes the preset, the source and the prior
checkpoints, so a later notebook reuses an earlier one's fits instead of recomputing them) and
returns the scores; :func:`compare_methods` does several and builds the table.
"""
from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from dexavatar import paths
from dexavatar.io.jsonio import write_json

__all__ = ["EvalSource", "synthetic_source", "real_source", "run_method", "run_methods", "compare_methods", "MethodRun",
           "fit_unit", "fit_chunks", "FIT_CHUNK_SIGNS", "train_missing_priors",
           "decision_report", "hand_decision_metrics", "sign_frames", "sign_overlays", "sign_errors",
           "evaluate_results", "stage_trace", "orientation_errors", "seeded_checkpoint_path", "train_seeded_priors",
           "seed_run_name", "SEEDED_PARTS", "hand_decision_by_dominant"]

from dexavatar.body_model.regions import vertex_regions
from dexavatar.config import profile_entry
from dexavatar.evaluation import evaluate_sequences
from dexavatar.evaluation.folders import read_obj_vertices
from dexavatar.evaluation.views import per_frame_errors
from dexavatar.experiments.cluster import get_client, run_units
from dexavatar.fitting.fit import FitResult, fit_signs, fit_vertices, load_priors
from dexavatar.fitting.hand_decision import (
    HandClassifier,
    decide_hand,
    decision_accuracy,
    hand_features,
    released_rule,
    resolve,
    track_rule,
)
from dexavatar.fitting.methods import Method, load_method
from dexavatar.fitting.observations import eval_set_observations, load_observations
from dexavatar.fitting.outputs import load_fit, render_overlays, save_fit
from dexavatar.io.sgnify import SgnifyEvalSet
from dexavatar.priors import data_hash, load_checkpoint, prior_dataset, save_checkpoint, train_config, train_prior
from dexavatar.priors.evaluation import latent_calibration
from dexavatar.priors.explore import BUDGET_RANK, load_or_train_prior
from dexavatar.priors.models import prior_config_from_name
from dexavatar.priors.ready import find_prior, shipped_manifest
from dexavatar.synthetic.eval_export import render_sign_frames
from dexavatar.synthetic.eval_set import EvalSetConfig, corrupted_config, generate_eval_set


@dataclass
class EvalSource:
    """Observations to fit and the ground truth to score against."""

    name: str
    label: str
    observations: list
    signs: list                      # dicts: name, one_handed, dominant
    key: str
    gt: object = None                # callable sign index -> (T, V, 3) ground-truth vertices
    eval_set: object = None
    info: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(sum(o.num_frames for o in self.observations))

    def subset(self, indices) -> EvalSource:
        """The signs ``indices`` (positions in this source) as a source of their own."""
        idx = [int(i) % len(self.observations) for i in indices]
        gt = self.gt
        names = [self.signs[i]["name"] for i in idx]
        return EvalSource(f"{self.name}_{'-'.join(names)}" if len(idx) < 4 else f"{self.name}_sub{_hash(names)}",
                          self.label, [self.observations[i] for i in idx], [self.signs[i] for i in idx],
                          _hash([self.key, idx]), (lambda j: gt(idx[j])) if gt is not None else None, self.eval_set,
                          {**self.info, "indices": idx, "parent": self.name})


def _hash(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:10]


def synthetic_source(profile="quick", model=None, corruption: tuple | None = None, progress: bool = False,
                     **overrides) -> EvalSource:
    """The embedded evaluation set of ``profile`` (``eval_set`` of :data:`dexavatar.config.PROFILES`) with ``overrides`` of
    :class:`~dexavatar.synthetic.eval_set.EvalSetConfig` fields, optionally ``corruption = (kind, level)``
    (``progress``: a bar over its signs while it is generated)."""
    if model is None:
        raise ValueError("synthetic_source needs the body model")
    cfg = EvalSetConfig.from_profile(profile, **overrides)
    if corruption is not None and corruption[1]:
        cfg = corrupted_config(cfg, corruption[0], corruption[1])
    es = generate_eval_set(cfg, model, progress=progress)
    obs = eval_set_observations(es)
    signs = [{"name": s["name"], "one_handed": bool(s["one_handed"]), "dominant": s["dominant"]} for s in es.signs]

    def gt(i):
        return fit_vertices(FitResult(obs[i].name, "gt", dict(obs[i].gt)), model)

    what = f"{cfg.num_signs} signs x {cfg.frames_per_sign} frames"
    corr = f", {corruption[0]} level {corruption[1]}" if corruption and corruption[1] else ""
    label = f"embedded synthetic evaluation set ({what}, profile {profile}{corr}); not the SGNify set"
    key = _hash({"eval": asdict(cfg), "v": 1})
    return EvalSource(f"synthetic_{profile}" + (f"_{corruption[0]}{corruption[1]}" if corr else ""), label, obs, signs,
                      key, gt, es, {"config": asdict(cfg)})


def real_source(root, model=None) -> EvalSource:
    """A real SGNify-layout folder with detector outputs (``keypoints/``, ``smplerx/``,
    optional ``hamer/`` per sign) and ``gt_meshes/``."""
    root = Path(root)
    obs = load_observations(root)
    sg = SgnifyEvalSet(root)
    signs = [{"name": o.name, "one_handed": bool(sg.one_handed(o.name)), "dominant": o.dominant or "right"} for o in obs]

    def gt(i):
        name = obs[i].name
        return np.stack([read_obj_vertices(sg.mesh_path(name, int(f))) for f in obs[i].frame_ids])

    key = _hash({"real": str(root.resolve()), "signs": [o.name for o in obs], "frames": [len(o.frame_ids) for o in obs]})
    return EvalSource("real", f"real data: {root}", obs, signs, key, gt)


@dataclass
class MethodRun:
    method: str
    label: str
    results: list
    evaluation: object
    seconds: float
    seconds_per_frame: float
    folder: Path | None
    reused: bool = False
    seed: int = 0           # training seed of the seeded prior (0: the unseeded checkpoint, trained with seed 0)
    priors: dict = field(default_factory=dict)  # part -> the checkpoint used (load_priors' checkpoint_info)

    def row(self) -> dict:
        t = self.evaluation.table.iloc[0].to_dict()
        return {"method": self.label, **t, "s_per_frame": self.seconds_per_frame}


def _prior_files(method, priors: dict | None = None) -> list:
    """What the fit cache key knows of the priors: per prior, its name and the mtime of
    ``results/checkpoints/NAME.pt`` (None when missing), or the sha256 of the shipped checkpoint
    when ``priors`` (as :func:`~dexavatar.fitting.fit.load_priors` returns them) took that one."""
    out = []
    for part, name in (("body", method.body_prior), ("hand", method.hand_prior)):
        if name:
            if _prior_infos(priors).get(part, {}).get("source") == "shipped":
                out.append([name, "shipped " + shipped_manifest()["priors"][name]["sha256"]])
                continue
            p = paths.checkpoint_path(name)
            out.append([name, p.stat().st_mtime if p.exists() else None])
    return out


def _prior_infos(priors: dict | None) -> dict:
    """``{part: checkpoint_info}`` of loaded priors (the checkpoint each came from)."""
    return {part: dict(info) for part, prior in (priors or {}).items()
            if (info := getattr(prior, "checkpoint_info", None))}


def evaluate_results(results, source: EvalSource, model):
    regions = vertex_regions(model)
    preds = {r.name: fit_vertices(r, model) for r in results}
    gts = {o.name: source.gt(i) for i, o in enumerate(source.observations)}
    signs = [{**s, "regions": regions} for s in source.signs]
    return evaluate_sequences(preds, gts, signs)


#: signs per fit unit (one unit: one chunk of a source's signs under one preset). The fits of a
#: chunk run as one batch; the chunks are independent, so they run in parallel on a Dask cluster
#: (:mod:`dexavatar.experiments.cluster`). The split is fixed by this number, never by the number
#: of workers, so every scheduler fits the same batches and gives the same numbers. A batch's
#: LBFGS runs the same iterations whatever its size, so a bigger batch costs little more per
#: evaluation, and every preset is still one unit for the workers. Because torch's LBFGS steps on
#: the batch's summed loss, the chunk size moves the numbers a little (docs/decisions.md, "Fit
#: units of 16 signs").
FIT_CHUNK_SIGNS = 16


def _chunks(n: int, size: int) -> list[list[int]]:
    size = max(1, int(size))
    return [list(range(i, min(n, i + size))) for i in range(0, n, size)]


@dataclass
class _Plan:
    """One preset on one source: where its fits are cached and which chunks are still to fit."""

    method: object
    key: str
    folder: Path
    priors: dict | None
    chunks: list
    done: dict = field(default_factory=dict)     # chunk index -> list of FitResult
    reused: MethodRun | None = None
    seed: int = 0                                # training seed of the seeded prior (0: unseeded)

    @property
    def todo(self) -> list[int]:
        return [i for i in range(len(self.chunks)) if i not in self.done]


def _plan(method, source: EvalSource, model, reuse: bool, priors, train_if_missing, chunk_signs: int,
          overrides: dict, seed: int = 0, part: str = "body", shipped: bool = False) -> _Plan:
    m = method if isinstance(method, Method) else load_method(method, **overrides)
    spec = {k: v for k, v in m.to_dict().items() if k not in ("name", "source", "label", "description")}
    if priors is None and m.kind != "init_only" and (train_if_missing or _prior_files(m)):
        # loads them, or trains missing / weaker ones and saves them first: the key sees the result
        priors = load_priors(m, model, train_if_missing, shipped=shipped)
    chunks = _chunks(len(source.observations), chunk_signs) if m.kind != "init_only" else [
        list(range(len(source.observations)))]
    what = {"method": spec, "source": source.key, "priors": _prior_files(m, priors), "chunk_signs": int(chunk_signs)}
    tag = ""
    if seed:  # the ``part`` prior of training seed ``seed`` replaces the unseeded one (train_seeded_priors)
        name = getattr(m, f"{part}_prior")
        path = seeded_checkpoint_path(name, seed)
        prior, _, _ = load_checkpoint(path, expected_config=prior_config_from_name(name))
        prior.eval()
        for q in prior.parameters():
            q.requires_grad_(False)
        priors = {**(priors or {}), part: prior}
        what["seeded_prior"] = [part, name, int(seed), path.stat().st_mtime]
        tag = f"seed{int(seed)}__"
    key = _hash(what)
    fits = paths.results_root() / "fits"
    folder = fits / f"{m.name}__{tag}{source.name}__{key}"
    plan = _Plan(m, key, folder, priors, chunks, seed=int(seed))
    done = folder / "run.json"
    if reuse and not done.exists():  # the same fits under another preset's name
        same = sorted(fits.glob(f"*__{source.name}__{key}/run.json")) if fits.is_dir() else []
        if same:
            plan.folder, done = same[0].parent, same[0]
    if reuse and done.exists():
        meta = json.loads(done.read_text())
        results = [load_fit(plan.folder / o.name) for o in source.observations]
        ev = evaluate_results(results, source, model)
        plan.reused = MethodRun(m.name, m.label, results, ev, meta["seconds"], meta["seconds_per_frame"], plan.folder,
                                True, int(seed), priors=_prior_infos(priors))
        return plan
    if reuse:  # chunks an interrupted run finished (each marked after its fits were written)
        for i, idx in enumerate(chunks):
            if (plan.folder / f"chunk_{i:03d}.done").exists():
                try:
                    plan.done[i] = [load_fit(plan.folder / source.observations[j].name) for j in idx]
                except (FileNotFoundError, ValueError, KeyError):
                    pass
    return plan


def fit_unit(observations, method, threads: int, model=None, priors=None, progress: bool = False) -> list:
    """One fit unit: :func:`~dexavatar.fitting.fit.fit_signs` of ``observations`` (one chunk of
    signs) with ``method`` and loaded ``priors``, with ``threads`` torch threads (the caller's,
    so a worker computes exactly what the caller would). Runs on Dask workers (``progress``: the
    fit's own bar, for a unit run in the caller's process)."""
    import torch


    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return fit_signs(observations, method, model, priors=priors, progress=progress, train_if_missing=None)


def train_prior_unit(name: str, budget: str, threads: int, progress_topic: str | None = None, model=None) -> bytes:
    """Train the prior checkpoint ``name`` with ``budget`` (what
    :func:`~dexavatar.fitting.fit.load_priors` would train) in a scratch results folder, with
    ``threads`` torch threads; the checkpoint file's bytes (the caller saves them, so workers
    need no shared disk). Runs on Dask workers; ``progress_topic``: where its steps are reported
    (:func:`train_missing_priors` shows a bar per prior)."""
    import tempfile

    import torch


    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    report = _step_reporter(progress_topic, name)
    report(0, 0)  # preparing the training data (the corpus: minutes the first time)
    with tempfile.TemporaryDirectory(prefix="dexavatar-prior-") as tmp, paths.scoped_env({"DEXAVATAR_RESULTS": tmp}):
        load_or_train_prior(prior_config_from_name(name), model, training=budget, at_least=budget, on_step=report)
        return paths.checkpoint_path(name).read_bytes()


#: the bars of the priors trained in this process, by progress topic (serial runs)
_LOCAL_PROGRESS: dict = {}


def _step_reporter(topic: str | None, name: str):
    """``report(done, total)`` for one prior: a Dask event on ``topic`` from a worker (at most about
    one a second), a direct call of the bar's handler in this process, nothing without a topic."""
    if topic is None:
        return lambda done, total: None
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        worker = None
    last = [0.0]

    def report(done: int, total: int) -> None:
        now = time.perf_counter()
        if total and done < total and now - last[0] < 1.0:
            return
        last[0] = now
        msg = {"name": name, "done": int(done), "total": int(total)}
        if worker is not None:
            worker.log_event(topic, msg)
        elif topic in _LOCAL_PROGRESS:
            _LOCAL_PROGRESS[topic](msg)

    return report


def _prior_bars(names: list, progress: bool, scheduler):
    """One progress bar per prior being trained: ``(topic, close)``; the units report to ``topic``."""
    import uuid

    from tqdm.auto import tqdm

    topic = f"dexavatar-prior-steps-{uuid.uuid4().hex[:8]}"
    bars = {n: tqdm(total=None, desc=f"{n}: preparing its training data", unit="step", disable=not progress,
                    leave=True) for n in names}

    def handle(msg: dict) -> None:
        bar = bars.get(msg.get("name"))
        if bar is None or not msg.get("total"):
            return
        if bar.total != msg["total"]:
            bar.reset(total=msg["total"])
            bar.set_description(f"train {msg['name']}")
        bar.n = msg["done"]
        bar.refresh()

    _LOCAL_PROGRESS[topic] = handle
    client = get_client(scheduler) if progress and len(names) > 1 else None
    if client is not None:
        client.subscribe_topic(topic, lambda event: handle(event[1]))

    def close() -> None:
        _LOCAL_PROGRESS.pop(topic, None)
        if client is not None:
            client.unsubscribe_topic(topic)
        for bar in bars.values():
            bar.close()

    return topic, close


def train_missing_priors(methods, model, budget: str | None, scheduler: str | None = None,
                         progress: bool = True, overrides: dict | None = None, shipped: bool = False) -> list[str]:
    """Train, as parallel units, every prior checkpoint the presets ``methods`` need that the
    lookup by budget does not find (:func:`~dexavatar.priors.ready.find_prior`: missing or weaker
    than ``budget`` in ``results/checkpoints``, and, with ``shipped``, not shipped at that budget
    either), and save them under ``results/checkpoints``; the names trained."""
    import torch


    if not budget:
        return []
    names = []
    for method in methods:
        m = method if isinstance(method, Method) else load_method(method, **(overrides or {}))
        if m.kind == "init_only":
            continue
        for name in (m.body_prior, m.hand_prior):
            if name and name not in names and find_prior(name, budget, shipped, prior_config_from_name(name)) is None:
                names.append(name)
    if not names:
        return []

    def save(i, data):
        path = paths.checkpoint_path(names[i])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)

    topic, close = _prior_bars(names, progress, scheduler)
    try:
        run_units(train_prior_unit, [(n, budget, torch.get_num_threads(), topic) for n in names],
                  shared={"model": model}, scheduler=scheduler, on_result=save, progress=False,
                  desc=f"train {len(names)} priors")
    finally:
        close()
    return names


#: which prior of a preset a seed replaces: the body prior (Table 2) or the hand prior (Tables 3, S3)
SEEDED_PARTS = ("body", "hand")


def seeded_checkpoint_path(name: str, seed: int) -> Path:
    """Where the prior ``name`` trained with seed ``seed`` lives: seed 0 is the unseeded checkpoint
    (``results/checkpoints/NAME.pt``, trained with seed 0), every other seed
    ``results/checkpoints/seeds/NAME__seed<k>.pt`` (a name no lookup by configuration ever reaches,
    so it never shadows or replaces the unseeded or shipped priors)."""
    if int(seed) == 0:
        return paths.checkpoint_path(name)
    return paths.checkpoint_path(f"seeds/{name}__seed{int(seed)}")


def _seeded_is_current(name: str, seed: int, budget: str) -> bool:
    path = seeded_checkpoint_path(name, seed)
    if not path.exists():
        return False
    _, cfg, meta = load_checkpoint(path)
    tc = meta.get("train_config")
    return (cfg == prior_config_from_name(name) and tc is not None and int(tc.seed) == int(seed)
            and BUDGET_RANK.get(tc.profile or "tiny", 0) >= BUDGET_RANK[budget])


def train_seeded_prior_unit(name: str, budget: str, seed: int, threads: int, model=None) -> bytes:
    """Train the prior ``name`` with the ``budget`` profile and training seed ``seed`` (weight init,
    data order, noise: :class:`~dexavatar.priors.training.TrainConfig`) on the embedded corpus, as
    :func:`~dexavatar.priors.explore.load_or_train_prior` does for seed 0; the checkpoint's bytes.
    Runs on Dask workers."""
    import tempfile

    import torch

    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    cfg = prior_config_from_name(name)
    corpus = "tiny" if budget == "tiny" else "quick"
    data = prior_dataset(cfg.kind, cfg.variant, model, profile=corpus, **profile_entry(budget, "prior_data"))
    result = train_prior(cfg, train_config(budget, seed=int(seed)), data, model, progress=False)
    with tempfile.TemporaryDirectory(prefix="dexavatar-seed-") as tmp:
        path = Path(tmp) / "prior.pt"
        save_checkpoint(path, result.model, result.prior_config, result.train_config, data_hash(data), result.history,
                        extra={"latent_calibration": latent_calibration(result.model, data), "seed": int(seed)})
        return path.read_bytes()


def _seeded_names(methods, part: str, overrides: dict | None) -> list[str]:
    names = []
    for method in methods:
        m = method if isinstance(method, Method) else load_method(method, **(overrides or {}))
        name = getattr(m, f"{part}_prior", "") if m.kind != "init_only" else ""
        if name and name not in names:
            names.append(name)
    return names


def train_seeded_priors(methods, model, budget: str, seeds, part: str = "body", scheduler: str | None = None,
                        progress: bool = True, overrides: dict | None = None) -> list[tuple[str, int]]:
    """Train, as parallel units, the ``part`` prior of every preset of ``methods`` with every
    training seed of ``seeds`` other than 0 whose checkpoint (:func:`seeded_checkpoint_path`) is
    missing, weaker than ``budget`` or of another seed; the (name, seed) pairs trained."""
    import torch

    if part not in SEEDED_PARTS:
        raise ValueError(f"seeded prior part must be one of {SEEDED_PARTS}, not {part!r}")
    if not budget:
        raise ValueError("seeded priors need a training budget (prior_training: tiny, quick, fit or full)")
    todo = [(n, int(k)) for n in _seeded_names(methods, part, overrides) for k in seeds
            if int(k) != 0 and not _seeded_is_current(n, int(k), budget)]

    def save(i, data):
        path = seeded_checkpoint_path(*todo[i])
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)

    if todo:
        run_units(train_seeded_prior_unit, [(n, budget, k, torch.get_num_threads()) for n, k in todo],
                  shared={"model": model}, scheduler=scheduler, on_result=save, progress=progress,
                  desc=f"train {len(todo)} seeded priors")
    return todo


def seed_run_name(name: str, seed: int) -> str:
    """The key of a seeded run in :func:`run_methods`' result: the preset name, ``@seed<k>`` after it for k > 0."""
    return name if int(seed) == 0 else f"{name}@seed{int(seed)}"


def fit_chunks(observations, method, model, priors: dict | None = None, scheduler: str | None = None,
               chunk_signs: int = FIT_CHUNK_SIGNS, progress: bool = True) -> list:
    """:func:`~dexavatar.fitting.fit.fit_signs` of ``observations`` in chunks of ``chunk_signs``
    signs, the chunks run where ``scheduler`` says (:mod:`dexavatar.experiments.cluster`); one
    FitResult per sign, in order (what ``dexavatar fit`` runs over a large folder)."""
    import torch


    obs = list(observations)
    chunks = _chunks(len(obs), chunk_signs)
    units = [([obs[j] for j in idx], method, torch.get_num_threads()) for idx in chunks]
    out = run_units(fit_unit, units, shared={"model": model, "priors": priors}, scheduler=scheduler,
                    progress=progress, desc=f"fit {getattr(method, 'label', method)}")
    return [r for chunk in out for r in chunk]


def _fit_plans(plans: list[_Plan], source: EvalSource, model, progress: bool, scheduler) -> None:
    """Fit every unfinished chunk of ``plans`` (all presets' chunks together, so a cluster works on
    them at once), writing each chunk's fits as it finishes."""
    import torch


    units, where = [], []
    for pi, p in enumerate(plans):
        if p.method.kind == "init_only":  # nothing to optimise: in place
            p.done[0] = fit_signs(source.observations, p.method, model, progress=False)
            p.folder.mkdir(parents=True, exist_ok=True)
            for r in p.done[0]:
                save_fit(r, p.folder)
            continue
        for ci in p.todo:
            units.append(([source.observations[j] for j in p.chunks[ci]], p.method, torch.get_num_threads(), pi))
            where.append((pi, ci))

    def written(u, results):
        pi, ci = where[u]
        p = plans[pi]
        p.folder.mkdir(parents=True, exist_ok=True)
        for r in results:
            save_fit(r, p.folder)
        write_json(p.folder / f"chunk_{ci:03d}.done", {"signs": [r.name for r in results]}, indent=None)
        p.done[ci] = results

    priors_by = {pi: p.priors for pi, p in enumerate(plans)}
    names = ", ".join(dict.fromkeys(p.method.label for p in plans if p.todo))
    # one unit runs in this process (run_units): its own bar shows the frames instead
    run_units(_fit_unit_of_plan, units, shared={"model": model, "priors_by": priors_by, "progress": progress and len(units) == 1},
              scheduler=scheduler, on_result=written, progress=progress, desc=f"fit {names}" if names else "fit")


def _fit_unit_of_plan(observations, method, threads, plan_index, model=None, priors_by=None, progress=False):
    return fit_unit(observations, method, threads, model=model, priors=(priors_by or {}).get(plan_index),
                    progress=progress)


def _finish(p: _Plan, source: EvalSource, model, seconds: float) -> MethodRun:
    results = [r for ci in range(len(p.chunks)) for r in p.done[ci]]
    ev = evaluate_results(results, source, model)
    compute = float(sum(r.seconds for r in results))
    spf = compute / max(source.num_frames, 1)
    p.folder.mkdir(parents=True, exist_ok=True)
    write_json(p.folder / "run.json",
               {"method": p.method.name, "label": p.method.label, "source": source.label, "seconds": compute,
                "seconds_per_frame": spf, "wall_seconds": seconds, "chunks": p.chunks,
                "evaluation": ev.to_dict()}, indent=1)
    return MethodRun(p.method.name, p.method.label, results, ev, compute, spf, p.folder, False, p.seed,
                     priors=_prior_infos(p.priors))


def run_methods(methods, source: EvalSource, model, reuse: bool = True, progress: bool = True, priors=None,
                train_if_missing: str | None = "fit", scheduler: str | None = None,
                chunk_signs: int = FIT_CHUNK_SIGNS, prior_seeds=(0,), seeded_part: str = "body",
                seeded_methods=None, shipped: bool = False, **overrides) -> dict:
    """Fit every preset of ``methods`` (names or Methods) on ``source``, score them, cache the fits:
    ``{name: MethodRun}`` in the order given.

    The signs are split into chunks of ``chunk_signs``; every (preset, chunk) unit not in the
    cache runs where ``scheduler`` says (:mod:`dexavatar.experiments.cluster`: serial, a
    LocalCluster (default on a multi-core machine), a scheduler address or a dask-jobqueue file),
    all presets' units at once. The numbers do not depend on the scheduler. Each chunk's fits are
    written as it finishes (``results/fits/<method>__<source>__<key>/``), so an interrupted run
    resumes from the chunks it finished. The cache key ignores the preset's name, label and
    description: two presets with the same settings (``dexavatar_bp_f_bio`` and ``dexavatar``)
    share one set of fits. Missing prior checkpoints are trained with the ``train_if_missing``
    budget (:func:`~dexavatar.fitting.fit.load_priors`) before any unit starts; ``shipped``: the
    priors shipped with the kit count as found (the classroom notebooks run by hand; the reproduce
    run trains its own). Each run's ``priors`` names the checkpoints it used.

    ``prior_seeds``: the training seeds of the ``seeded_part`` prior ("body" or "hand") of the presets
    ``seeded_methods`` (names; None: all of ``methods``). Seed 0 is the unseeded checkpoint; every
    other seed's prior is trained as a unit first (:func:`train_seeded_priors`) and fitted with, its
    run keyed :func:`seed_run_name` (``NAME@seed<k>``) with :attr:`MethodRun.seed` set."""
    t0 = time.perf_counter()

    def _name(x):
        return x if isinstance(x, str) else x.name

    seeds = [int(k) for k in dict.fromkeys(prior_seeds or (0,))]
    seeded = [x for x in methods if seeded_methods is None or _name(x) in set(seeded_methods)]
    seeded_names = {_name(x) for x in seeded}
    if priors is None:  # the missing priors of all presets at once (each then loads in _plan)
        train_missing_priors(methods, model, train_if_missing, scheduler, progress, overrides, shipped)
        if any(seeds):
            train_seeded_priors(seeded, model, train_if_missing, seeds, seeded_part, scheduler, progress, overrides)
    plans = {}
    for name in methods:
        label = _name(name)
        for k in (seeds if label in seeded_names else [0]):
            plans[seed_run_name(label, k)] = _plan(name, source, model, reuse, priors, train_if_missing, chunk_signs,
                                                   overrides, seed=k, part=seeded_part, shipped=shipped)
    first: dict = {}  # presets with the same settings (same key) share one set of fits
    for name, p in plans.items():
        if p.reused is None:
            first.setdefault(p.key, name)
    todo = [plans[n] for n in first.values()]
    if todo:
        _fit_plans(todo, source, model, progress, scheduler)
    seconds = time.perf_counter() - t0
    done = {n: _finish(plans[n], source, model, seconds) for n in first.values()}
    out = {}
    for name, p in plans.items():
        if p.reused is not None:
            out[name] = p.reused
        elif first[p.key] == name:
            out[name] = done[name]
        else:
            r = done[first[p.key]]
            out[name] = MethodRun(p.method.name, p.method.label, r.results, r.evaluation, r.seconds,
                                  r.seconds_per_frame, r.folder, True, p.seed, priors=_prior_infos(p.priors))
    return out


def run_method(method, source: EvalSource, model, reuse: bool = True, progress: bool = True, priors=None,
               train_if_missing: str | None = "fit", scheduler: str | None = None, shipped: bool = False,
               **overrides) -> MethodRun:
    """Fit ``method`` (a preset name or Method) on ``source``, score it, cache the fits
    (:func:`run_methods` with one preset)."""
    return next(iter(run_methods([method], source, model, reuse=reuse, progress=progress, priors=priors,
                                 train_if_missing=train_if_missing, scheduler=scheduler, shipped=shipped,
                                 **overrides).values()))


def compare_methods(methods, source: EvalSource, model, reuse: bool = True, progress: bool = True,
                    train_if_missing: str | None = "fit", scheduler: str | None = None, shipped: bool = False,
                    **overrides) -> tuple[pd.DataFrame, dict]:
    """Run each preset of ``methods`` (``overrides`` passed to every preset, e.g.
    ``lbfgs={"iterations": 5}``) with :func:`run_methods`; the table (one row per method, TR-V2V
    per region in mm, MPVPE, seconds per frame) and the runs by preset name."""
    runs = run_methods(methods, source, model, reuse=reuse, progress=progress, train_if_missing=train_if_missing,
                       scheduler=scheduler, shipped=shipped, **overrides)
    table = pd.DataFrame([r.row() for r in runs.values()]).set_index("method")
    return table, runs


def decision_report(source: EvalSource) -> dict:
    """The Hand Decision Maker on ``source``: dominant-hand accuracy on the one-handed signs of
    the released rule (on the fitted frames, as the released code; ``released_rule``) and of the
    kit's track rule (on each sign's whole detected track where the source has one;
    ``track_rule``, with ``track_rule_by``: which step decided each sign, and ``track_frames``),
    and the SGNify-style classifier's one- vs two-handed accuracy over all signs (leave-one-out,
    when there are at least 4 signs of which some of each class)."""
    pairs = list(zip(source.observations, source.signs))
    one = [(o, s) for o, s in pairs if s["one_handed"]]
    truth = [s["dominant"] for _, s in one]
    labels = [released_rule(o.kp2d, o.conf).label for o, _ in one]
    tracks = [track_rule(*o.decision_input()) for o, _ in one]
    out = {"one_handed_signs": len(one), "signs": len(pairs),
           "released_rule": decision_accuracy([resolve(lab) for lab in labels], truth) if one else None,
           "released_rule_labels": {s["name"]: lab for (_, s), lab in zip(one, labels)},
           "track_rule": decision_accuracy([resolve(d) for d in tracks], truth) if one else None,
           "track_rule_labels": {s["name"]: d.label for (_, s), d in zip(one, tracks)},
           "track_rule_by": {s["name"]: d.scores["by"] for (_, s), d in zip(one, tracks)},
           "track_frames": {s["name"]: int(len(o.decision_input()[0])) for o, s in one},
           "truth": {s["name"]: d for (_, s), d in zip(one, truth)}}
    classes = ["one" if s["one_handed"] else "two" for _, s in pairs]
    if len(pairs) >= 4 and len(set(classes)) == 2:
        feats = [hand_features(o.kp2d, o.conf) for o, _ in pairs]
        preds = []
        for i in range(len(pairs)):
            clf = HandClassifier().fit(feats[:i] + feats[i + 1:], classes[:i] + classes[i + 1:])
            preds.append(clf.predict(feats[i]))
        out["classifier_one_vs_two_loo"] = decision_accuracy(preds, classes)
    return out


def hand_decision_metrics(source: EvalSource, method="dexavatar") -> dict:
    """What a table notebook records about the Hand Decision Maker on ``source``'s one-handed
    signs, for the decider the preset ``method`` (name or Method) uses (its ``decision`` key):
    ``hand_decision_accuracy`` (fraction right; NaN without one-handed signs or ground truth),
    ``hand_decision_correct`` / ``hand_decision_n`` (counts), ``hand_decision_rule`` (the rule),
    ``hand_decision_wrong`` (names of the signs it got wrong) and, for comparison,
    ``hand_decision_released_accuracy`` (the released rule on the fitted frames).
    :func:`~dexavatar.experiments.report.build_report` fails a check below 90 %."""
    m = method if isinstance(method, Method) else load_method(method)
    rule = m.decision
    one = [(o, s) for o, s in zip(source.observations, source.signs) if s["one_handed"] and s.get("dominant")]
    picks = [resolve(decide_hand(*((o.kp2d, o.conf) if rule == "released" else o.decision_input()), rule))
             for o, _ in one]
    released = [resolve(released_rule(o.kp2d, o.conf)) for o, _ in one]
    right = [p == s["dominant"] for p, (_, s) in zip(picks, one)]
    n = len(one)
    return {"hand_decision_accuracy": float(np.mean(right)) if n else float("nan"),
            "hand_decision_correct": int(sum(right)), "hand_decision_n": n, "hand_decision_rule": rule,
            "hand_decision_method": m.name,
            "hand_decision_wrong": [s["name"] for ok, (_, s) in zip(right, one) if not ok],
            "hand_decision_released_accuracy": (float(np.mean([p == s["dominant"] for p, (_, s) in
                                                               zip(released, one)])) if n else float("nan"))}


def hand_decision_by_dominant(source: EvalSource, model, method="dexavatar") -> pd.DataFrame:
    """The Hand Decision Maker's accuracy per dominant hand on one-handed signs: the right-dominant
    ones of the synthetic ``source`` and the left-dominant ones of the same set drawn with every
    signer left-handed (its config with ``left_handed_share=1``: the same signs, mirrored
    dominance), so both hands are tested on as many signs. One row per (dominant hand, rule):
    ``signs``, ``correct``, ``accuracy`` for the preset's rule and the released one, and which set.
    A rule that always answers "right" scores 0 on the left. Empty for a real source (no generator)."""
    import dataclasses

    cols = ["dominant", "rule", "signs", "correct", "accuracy", "set", "sign names"]
    if source.eval_set is None:
        return pd.DataFrame(columns=cols)
    m = method if isinstance(method, Method) else load_method(method)
    left = generate_eval_set(dataclasses.replace(source.eval_set.config, left_handed_share=1.0), model)
    sets = [("right", source.observations, source.signs, source.name),
            ("left", eval_set_observations(left), left.signs, f"{source.name} with every signer left-handed")]
    rows = []
    for hand, observations, signs, where in sets:
        one = [(o, s) for o, s in zip(observations, signs) if s["one_handed"] and s.get("dominant") == hand]
        for rule in dict.fromkeys([m.decision, "released"]):
            picks = [resolve(decide_hand(*((o.kp2d, o.conf) if rule == "released" else o.decision_input()), rule))
                     for o, _ in one]
            right = [p == s["dominant"] for p, (_, s) in zip(picks, one)]
            rows.append({"dominant": hand, "rule": rule, "signs": len(one), "correct": int(sum(right)),
                         "accuracy": float(np.mean(right)) if one else float("nan"), "set": where,
                         "sign names": ", ".join(s["name"] for _, s in one)})
    return pd.DataFrame(rows, columns=cols)


def sign_frames(source: EvalSource, i: int, model, corruption=None):
    """Frames ``(T, H, W, 3)`` of sign ``i``: the synthetic set's ground truth rendered with its
    camera (what a video of the signer would show), or None for a real source without images."""
    if source.eval_set is None:
        return None

    j = source.info.get("indices", list(range(len(source.observations))))[i]
    return render_sign_frames(source.eval_set, j, model, corruption=corruption)


def sign_overlays(runs: dict, source: EvalSource, i: int, model, frames=None) -> dict:
    """{method label: (T, H, W, 3)} the fits of sign ``i`` over its frames, detections drawn."""
    obs = source.observations[i]
    return {r.label: render_overlays(fit_vertices(r.results[i], model), model.faces_np, obs.camera, frames, obs.kp2d,
                                     obs.conf) for r in runs.values()}


def sign_errors(runs: dict, source: EvalSource, i: int, model) -> pd.DataFrame:
    """Per-frame TR-V2V (mm) of sign ``i`` for every run (:func:`~dexavatar.evaluation.views.per_frame_errors`)."""
    s = source.signs[i]
    verts = {r.label: fit_vertices(r.results[i], model) for r in runs.values()}
    return per_frame_errors(verts, source.gt(i), vertex_regions(model), s["one_handed"], s["dominant"])


def orientation_errors(pred_orient, gt_orient) -> np.ndarray:
    """Angle (degrees) between predicted and true global orientations: ``(T, 3)`` axis-angle
    each -> ``(T,)``, the geodesic distance of the two rotations (roma)."""
    import roma
    import torch

    a = torch.as_tensor(np.asarray(pred_orient, np.float64)).reshape(-1, 3)
    b = torch.as_tensor(np.asarray(gt_orient, np.float64)).reshape(-1, 3)
    if a.shape != b.shape:
        raise ValueError(f"orientation_errors: predicted {tuple(a.shape)} and true {tuple(b.shape)} orientations differ "
                         f"in shape; pass one (T, 3) axis-angle row per frame for both")
    d = roma.rotmat_geodesic_distance(roma.rotvec_to_rotmat(a), roma.rotvec_to_rotmat(b))
    return np.degrees(d.numpy())


def stage_trace(results, source: EvalSource, model=None, within_deg: float = 30.0) -> pd.DataFrame:
    """Stage-by-stage trace of fits: one row per (method, stage).

    ``results``: a :class:`MethodRun`, a list of :class:`~dexavatar.fitting.fit.FitResult` (one per
    sign of ``source``, in order), or a dict / list of either (several methods). For every stage
    the fits recorded (``FitResult.stage_params``: ``start``, ``camera``, ``stage 1``, ...; fits
    without them, e.g. init-only or read from an older cache, give one row ``final``), the
    columns are ``method``, ``stage``, TR-V2V ``UBody(-F)``, ``LHand``, ``RHand`` (mm, the
    evaluation protocol's one-handed rule, :func:`evaluate_results`) and the global-orientation
    error to the ground truth: ``orient_median_deg`` and ``orient_within_<within_deg>``
    (share of frames; NaN for a source without true parameters). ``model``: the body model."""
    if model is None:
        raise ValueError("stage_trace needs the body model (pass model=...)")
    if isinstance(results, MethodRun) or (isinstance(results, list) and results and isinstance(results[0], FitResult)):
        results = [results]
    groups = list(results.values()) if isinstance(results, dict) else list(results)
    rows = []
    for g in groups:
        label = g.label if isinstance(g, MethodRun) else (g[0].method if g else "")
        fits = g.results if isinstance(g, MethodRun) else list(g)
        if len(fits) != len(source.observations):
            raise ValueError(f"stage_trace: {label}: {len(fits)} fits for {len(source.observations)} signs of "
                             f"{source.name}; pass one fit per sign, in the source's order")
        names = fits[0].stage_names if all(f.stage_params and f.stage_names == fits[0].stage_names for f in fits) else []
        stages = [(n, [f.stage_params[j] for f in fits]) for j, n in enumerate(names)] or [("final", [f.params for f in fits])]
        for stage, params in stages:
            sub = [FitResult(f.name, f.method, p, camera=f.camera) for f, p in zip(fits, params)]
            table = evaluate_results(sub, source, model).table.iloc[0]
            err = np.concatenate([orientation_errors(p["global_orient"], o.gt["global_orient"])
                                  if o.gt is not None and "global_orient" in o.gt else np.full(o.num_frames, np.nan)
                                  for p, o in zip(params, source.observations)])  # real data: no true orientation
            rows.append({"method": label, "stage": stage, "UBody(-F)": float(table["UBody(-F)"]),
                         "LHand": float(table["LHand"]), "RHand": float(table["RHand"]),
                         "orient_median_deg": float(np.nanmedian(err)) if np.isfinite(err).any() else float("nan"),
                         f"orient_within_{within_deg:g}": (float(np.mean(err[np.isfinite(err)] <= within_deg))
                                                           if np.isfinite(err).any() else float("nan"))})
    return pd.DataFrame(rows)
