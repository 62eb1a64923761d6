"""Evaluate a folder of predicted meshes against an SGNify-layout ground-truth folder.

Ground truth (``gt_dir``, read with :class:`dexavatar.io.sgnify.SgnifyEvalSet`)::

    gt_dir/signs.txt                         <Name> 0 (one-handed) | <Name> ~0 (two-handed)
    gt_dir/segment.json                      {sign: [start, end]}: central frames range(start, end)
    gt_dir/<sign>/gt_meshes/<frame:06d>.obj

Predictions (``pred_dir``), one folder per sign, either layout (per sign, ``meshes/`` wins when
it holds any ``.obj``)::

    pred_dir/<sign>/<frame:06d>.obj          flat
    pred_dir/<sign>/meshes/<frame:06d>.obj   as written by the kit's fitting runs

Frame numbers are the video frame numbers of ``segment.json`` (not 0-based per clip). Every
mesh must have the vertex order and count of the body model whose regions are used.

A sign folder written by ``dexavatar fit`` has a ``fit.json`` that lists every file of its run
with a SHA-256 (and the run id, which ``pred_dir/run.json`` shares): every mesh scored must be
one of those files, unchanged, and every sign's fit must come from the same run, so meshes left
over from another run are never credited to this one (:func:`check_run_files`). Sign folders of
different runs (copied together from several fits, or several methods) are refused, whether or
not ``pred_dir/run.json`` exists, naming the runs and their signs; ``allow_mixed`` (``--allow-mixed``)
scores them together knowingly (:func:`run_groups`; the runs are in ``Evaluation.info["runs"]``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from dexavatar.body_model.layer import load_body_model
from dexavatar.body_model.regions import vertex_regions
from dexavatar.io.jsonio import write_json
from dexavatar.io.sgnify import SgnifyEvalSet, SgnifyFormatError
from dexavatar.staging import OutputExistsError, check_target, sha256_file, staged_output

from .metrics import Evaluation, evaluate_sequences

__all__ = ["evaluate_folders", "evaluate_command", "main", "read_obj_vertices", "prediction_folder",
           "EvaluationInputError", "check_run_files", "run_groups"]

_SHOW = 10


class EvaluationInputError(ValueError):
    """Missing / extra / malformed input files; the message names them."""


def read_obj_vertices(path) -> np.ndarray:
    """The ``v`` lines of a Wavefront .obj, in file order -> ``(V, 3)`` float64 (no reordering,
    no merging; colours after x y z are ignored)."""
    path = Path(path)
    rows = [line.split()[1:4] for line in path.read_text(encoding="utf-8", errors="replace").splitlines()
            if line.startswith("v ") or line.startswith("v\t")]
    try:
        v = np.asarray(rows, dtype=np.float64)
    except ValueError as e:
        raise EvaluationInputError(f"{path}: malformed vertex line ({e})") from None
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise EvaluationInputError(f"{path}: no vertices (expected 'v x y z' lines)")
    return v


def prediction_folder(pred_dir, sign: str) -> Path | None:
    """The folder holding a sign's predicted meshes (``<sign>/meshes/`` or ``<sign>/``), or None."""
    base = Path(pred_dir) / sign
    if not base.is_dir():
        return None
    sub = base / "meshes"
    if sub.is_dir() and any(sub.glob("*.obj")):
        return sub
    return base


#: the run of a sign folder without fit.json (meshes from elsewhere), in :func:`run_groups`
NO_FIT_JSON = "none (no fit.json)"


def _read_run(path: Path):
    """``(run_id or None, method or None)`` of a run.json / fit.json; a file that is not JSON
    gives ``(None, None)`` (reported by :func:`check_run_files`)."""
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, OSError, UnicodeDecodeError):
        return None, None
    if not isinstance(meta, dict):
        return None, None
    return meta.get("run_id"), meta.get("method")


def run_groups(pred_dir, signs) -> tuple[dict, str | None]:
    """Which run each of ``signs`` comes from: ``({run: {"signs": [...], "methods": [...],
    "run_json": bool}}, problem)``. A sign's run is its ``fit.json`` ``run_id``
    (:data:`NO_FIT_JSON` without one); ``pred_dir/run.json``'s run joins the groups. ``problem``
    (a message naming every run with its signs) when more than one run appears and at least one
    sign names its run; None otherwise (one run, or meshes of unknown origin only)."""
    pred_dir = Path(pred_dir)
    groups: dict = {}
    for sign in signs:
        fit_json = pred_dir / sign / "fit.json"
        run, method = _read_run(fit_json) if fit_json.is_file() else (None, None)
        g = groups.setdefault(run if run is not None else NO_FIT_JSON, {"signs": [], "methods": [], "run_json": False})
        g["signs"].append(sign)
        if method and method not in g["methods"]:
            g["methods"].append(method)
    if (pred_dir / "run.json").is_file():
        run, _ = _read_run(pred_dir / "run.json")
        if run is not None:
            groups.setdefault(run, {"signs": [], "methods": [], "run_json": False})["run_json"] = True
    named = [r for r, g in groups.items() if r != NO_FIT_JSON and g["signs"]]
    if len(groups) < 2 or not named:
        return groups, None

    def _line(run, g):
        what = [f"method {', '.join(g['methods'])}"] if g["methods"] else []
        what += ["named by run.json"] if g["run_json"] else []
        signs_ = ", ".join(g["signs"][:_SHOW]) + (f" and {len(g['signs']) - _SHOW} more" if len(g["signs"]) > _SHOW else "")
        return f"run {run}" + (f" ({'; '.join(what)})" if what else "") + f": {signs_ or 'no sign'}"

    return groups, (f"predictions {pred_dir}: the sign folders come from {len(groups)} different runs (fits copied "
                    "together from several runs or methods): " + "; ".join(_line(r, g) for r, g in groups.items())
                    + ". Evaluate each run's folder on its own, or pass --allow-mixed (allow_mixed=True) to score "
                    "them together knowingly")


def check_run_files(pred_dir, plan: dict) -> list[str]:
    """Problems with the provenance of the meshes in ``plan`` (``{sign: [(frame, mesh, gt), ...]}``):
    a mesh not listed in its sign's ``fit.json`` ``files``, or changed since (SHA-256), and a
    ``fit.json`` / ``run.json`` that is not JSON. Folders without ``fit.json`` (meshes from
    elsewhere) and ``fit.json`` files without a ``files`` list are not checked. Whether the signs
    come from one run is :func:`run_groups`'s question."""
    pred_dir = Path(pred_dir)
    problems = []
    if (pred_dir / "run.json").is_file():
        try:
            json.loads((pred_dir / "run.json").read_text(encoding="utf-8")).get("run_id")
        except (json.JSONDecodeError, AttributeError):
            problems.append("run.json: not valid JSON")
    for sign, rows in plan.items():
        fit_json = pred_dir / sign / "fit.json"
        if not fit_json.is_file():
            continue
        try:
            meta = json.loads(fit_json.read_text(encoding="utf-8"))
        except json.JSONDecodeError as e:
            problems.append(f"{sign}/fit.json: not valid JSON ({e})")
            continue
        listed = meta.get("files") if isinstance(meta, dict) else None
        if not isinstance(listed, dict):
            continue
        for _f, mesh, _g in rows:
            rel = Path(mesh).relative_to(pred_dir / sign).as_posix()
            if rel not in listed:
                problems.append(f"{sign}/{rel}: not written by the fit that {sign}/fit.json records (run "
                                f"{meta.get('run_id')}); a stale mesh of another run")
            elif sha256_file(mesh) != listed[rel]:
                problems.append(f"{sign}/{rel}: changed since the fit recorded in {sign}/fit.json wrote it")
    return problems


def _listing(problems: list[str]) -> str:
    shown = problems[:_SHOW]
    more = f"\n  ... and {len(problems) - _SHOW} more" if len(problems) > _SHOW else ""
    return "\n".join("  " + p for p in shown) + more


class _MeshSequences(Mapping):
    """``{sign: (T, V, 3)}`` read from .obj files on access (nothing cached)."""

    def __init__(self, files: dict, n_vertices: int, model_name: str):
        self.files, self.n_vertices, self.model_name = files, n_vertices, model_name

    def __getitem__(self, sign):
        out = []
        for path in self.files[sign]:
            v = read_obj_vertices(path)
            if len(v) != self.n_vertices:
                raise EvaluationInputError(
                    f"{path}: {len(v)} vertices, but the body model ({self.model_name}) has {self.n_vertices}; "
                    "pass the model the meshes came from (model=... / --model PATH, e.g. the licensed "
                    "SMPL-X file for SMPL-X meshes)")
            out.append(v)
        return np.stack(out)

    def __iter__(self):
        return iter(self.files)

    def __len__(self):
        return len(self.files)


def _resolve_model(model):
    if model is None:
        return load_body_model()
    if isinstance(model, (str, Path)):
        return load_body_model(model)
    return model


def evaluate_folders(pred_dir, gt_dir, model=None, dominant: str = "right", allow_missing: bool = False,
                     progress: bool = True, allow_mixed: bool = False) -> Evaluation:
    """TR-V2V / MPVPE of ``pred_dir`` against the SGNify folder ``gt_dir`` (layouts: module doc).

    ``model``: a body model or a model file path (None: ``load_body_model()``, the open model);
    used only for the vertex regions, so it must be the model the meshes came from.
    ``dominant``: the signer's dominant hand (``"right"``/``"left"``) for one-handed signs.
    ``allow_missing``: skip missing prediction frames / sign folders (listed in
    ``Evaluation.missing``) and ignore extra frames (``Evaluation.extra``) instead of failing.
    ``allow_mixed``: score sign folders of different runs together (module doc) instead of
    failing; ``Evaluation.info["runs"]`` names each run's signs either way.

    Every sign and frame is checked before any mesh is read; problems raise ONE
    :class:`EvaluationInputError` naming the sign folders / frame files (the first ten, then a
    count); missing ground-truth meshes always raise. A mesh whose vertex count differs from the
    model's raises naming the file, both counts and the fix. Only meshes are compared (no
    joints), so the result has the region TR-V2V columns and MPVPE, not MPJPE.
    """
    pred_dir, gt_dir = Path(pred_dir), Path(gt_dir)
    if not pred_dir.is_dir():
        raise EvaluationInputError(f"prediction folder {pred_dir} does not exist")
    ev = SgnifyEvalSet(gt_dir)
    names = ev.sign_names
    no_seg = [s for s in names if s not in ev.segments]
    if no_seg:
        raise EvaluationInputError(f"{gt_dir / ev.layout.segments_file}: no segment for sign(s) {no_seg}")
    if not names:
        raise EvaluationInputError(f"{gt_dir / ev.layout.signs_file}: no signs listed")

    # ---- check everything first (cheap: file existence only)
    problems, missing, extra, plan = [], {}, {}, {}
    gt_problems = []
    for s in names:
        frames = list(ev.central_frames(s))
        gt_paths = {f: ev.mesh_path(s, f) for f in frames}
        for f, p in gt_paths.items():
            if p is None:
                gt_problems.append(ev.layout.mesh.format(sign=s, frame=f))
        folder = prediction_folder(pred_dir, s)
        if folder is None:
            problems.append(f"missing sign folder: {s}/")
            missing[s] = frames
            continue
        rel = folder.relative_to(pred_dir)
        wanted = {f"{f:06d}.obj": f for f in frames}
        have = {p.name for p in folder.glob("*.obj")}
        lack = [f for name, f in wanted.items() if name not in have]
        more = sorted(have - set(wanted))
        for f in lack:
            problems.append(f"missing frame: {rel.as_posix()}/{f:06d}.obj")
        for name in more:
            problems.append(f"extra frame (not a central frame {frames[0]}..{frames[-1]}): {rel.as_posix()}/{name}")
        if lack:
            missing[s] = lack
        if more:
            extra[s] = more
        ok = [f for f in frames if f not in set(lack)]
        if ok:
            plan[s] = [(f, folder / f"{f:06d}.obj", gt_paths[f]) for f in ok]
    if gt_problems:
        raise EvaluationInputError(
            f"ground truth {gt_dir}: {len(gt_problems)} central-frame mesh(es) missing:\n" + _listing(gt_problems))
    if problems and not allow_missing:
        raise EvaluationInputError(
            f"predictions {pred_dir}: {len(problems)} problem(s) against the central frames of {gt_dir} "
            "(allow_missing=True / --allow-missing skips missing frames and ignores extra ones):\n" + _listing(problems))
    if not plan:
        raise EvaluationInputError(f"predictions {pred_dir}: no predicted frame to evaluate for any sign")
    runs, mixed = run_groups(pred_dir, list(plan))
    if mixed and not allow_mixed:
        raise EvaluationInputError(mixed)
    foreign = check_run_files(pred_dir, plan)
    if foreign:
        raise EvaluationInputError(
            f"predictions {pred_dir}: {len(foreign)} mesh(es) do not belong to the run the folder's fit.json "
            "names; refit into a new folder (dexavatar fit --meshes --out NEW, or --overwrite):\n" + _listing(foreign))

    # ---- read and evaluate, one sign at a time (meshes are not kept)
    model = _resolve_model(model)
    regions = vertex_regions(model)
    n_model = int(len(regions["FBody"]))
    model_name = str(getattr(model, "path", None) or "the given model")
    preds = _MeshSequences({s: [pp for _f, pp, _g in plan[s]] for s in plan}, n_model, model_name)
    gts = _MeshSequences({s: [gp for _f, _p, gp in plan[s]] for s in plan}, n_model, model_name)
    signs = [dict(name=s, one_handed=ev.one_handed(s), dominant=dominant, regions=regions) for s in plan]
    result = evaluate_sequences(preds, gts, signs, missing=missing if allow_missing else None,
                                progress=progress)
    result.extra = {k: list(v) for k, v in extra.items()}
    result.info = {"pred_dir": str(pred_dir), "gt_dir": str(gt_dir), "model": str(getattr(model, "path", "")),
                   "vertices": n_model, "dominant": dominant,
                   "missing_frames": int(sum(len(v) for v in missing.values())) if allow_missing else 0,
                   "runs": {str(r): g["signs"] for r, g in runs.items() if g["signs"]}, "mixed_runs": bool(mixed)}
    return result


#: what marks a folder as an earlier ``dexavatar evaluate --out``: only such a folder is replaced
#: (whole, with ``--overwrite``); any other non-empty folder (a notebook's results with its own
#: metrics.json, a fit) is refused
_EVALUATION_OUTPUT = ("evaluation.csv",)


def evaluate_command(pred_dir, gt_dir, out=None, model_path=None, dominant: str = "right",
                     allow_missing: bool = False, allow_mixed: bool = False, overwrite: bool = False) -> int:
    """``dexavatar evaluate PRED_DIR GT_DIR``: print the pooled table as Markdown; with ``out``
    write ``evaluation.csv``, ``evaluation_per_sign.csv`` and ``metrics.json`` there.

    ``out`` must be new, empty, or an earlier evaluation's folder, which ``overwrite`` replaces
    whole; the files are written in a staging folder and swapped in when all are written.
    Returns 0, or 2 after printing one ``error: ...`` line (stderr) for invalid input (an ``out``
    that is a file, or below one, or that may not be replaced, is refused before anything is scored).
    """
    if out is not None:
        problem = _not_a_folder(Path(out))
        if problem:
            print(f"error: --out {out}: {problem}; pass a folder for evaluation.csv, evaluation_per_sign.csv and "
                  "metrics.json", file=sys.stderr)
            return 2
        try:
            check_target(Path(out).expanduser(), overwrite, "--out", recognise=_EVALUATION_OUTPUT)
        except OutputExistsError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    try:
        result = evaluate_folders(pred_dir, gt_dir, model=model_path, dominant=dominant,
                                  allow_missing=allow_missing, allow_mixed=allow_mixed)
    except (EvaluationInputError, SgnifyFormatError, ValueError, FileNotFoundError, KeyError) as e:
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"error: {' '.join(str(msg).split())}", file=sys.stderr)
        return 2
    print(result.markdown())
    if result.info.get("mixed_runs"):
        print(f"\n(--allow-mixed: the signs come from {len(result.info['runs'])} runs: "
              + "; ".join(f"{r}: {', '.join(s)}" for r, s in result.info["runs"].items()) + ")")
    if result.missing:
        n = sum(len(v) for v in result.missing.values())
        print(f"\n(skipped {n} missing frame(s) in {len(result.missing)} sign(s))")
    if out is not None:
        out = Path(out).expanduser()
        out.parent.mkdir(parents=True, exist_ok=True)
        with staged_output(out, overwrite=overwrite, what="--out", kind="evaluate",
                           recognise=_EVALUATION_OUTPUT) as stage:
            result.table.to_csv(stage / "evaluation.csv")
            result.per_sign.to_csv(stage / "evaluation_per_sign.csv")
            write_json(stage / "metrics.json", result.to_dict())
    return 0


def _not_a_folder(path: Path) -> str | None:
    """Why ``path`` cannot be (or become) a folder: it, or the nearest existing folder above it,
    is a file; None when it can."""
    for p in (path, *path.parents):
        if p.exists():
            if p.is_dir():
                return None
            return "is a file" if p == path else f"{p} is a file, not a folder"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dexavatar.evaluation.folders PRED_DIR GT_DIR [--out DIR] [--model PATH]
    [--dominant right|left] [--allow-missing] [--allow-mixed] [--overwrite]``."""
    ap = argparse.ArgumentParser(prog="dexavatar evaluate", description=(
        "TR-V2V / MPVPE of predicted .obj meshes against an SGNify-layout ground-truth folder."))
    ap.add_argument("pred_dir")
    ap.add_argument("gt_dir")
    ap.add_argument("--out", default=None, help="folder for evaluation.csv, evaluation_per_sign.csv, metrics.json")
    ap.add_argument("--model", default=None, help="body model file the meshes came from (default: the open model)")
    ap.add_argument("--dominant", default="right", choices=("right", "left"))
    ap.add_argument("--allow-missing", action="store_true", help="skip missing frames instead of failing")
    ap.add_argument("--allow-mixed", action="store_true", help="score sign folders of different runs together")
    ap.add_argument("--overwrite", action="store_true", help="replace an earlier evaluation in --out whole")
    a = ap.parse_args(argv)
    return evaluate_command(a.pred_dir, a.gt_dir, out=a.out, model_path=a.model, dominant=a.dominant,
                            allow_missing=a.allow_missing, allow_mixed=a.allow_mixed, overwrite=a.overwrite)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
