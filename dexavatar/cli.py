"""The ``dexavatar`` command line (also ``python -m dexavatar``).

::

    dexavatar run NAME [--params FILE] [--profile classroom|quick|full] [--set key=value ...]
    dexavatar reproduce [--profile quick|full] [--only NAME ...]
    dexavatar build-model [--force]
    dexavatar fit INPUT --out DIR [--method dexavatar] [--meshes] [--overlays] [--overwrite] [--prior-budget B]
    dexavatar evaluate PRED_DIR GT_DIR [--out DIR]
    dexavatar fit-video VIDEO --out DIR
    dexavatar train-priors [--out DIR | --check] [--budget B] [--names NAME ...]
    dexavatar info

Exit codes: 0 success, 1 a notebook (or the model build) failed, 2 invalid input (unknown
notebook, bad parameter file, unknown parameter), 130 interrupted.

Every failure is one ``error: ...`` line naming the cause and what to do (a full disk, an
unwritable or file-as-folder output, a YAML error, a scheduler that cannot start, too little
memory, an unexpected error); ``--debug`` (or ``$DEXAVATAR_DEBUG=1``) shows the traceback instead.
"""
from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path
from typing import Any, Sequence

from . import paths

# Each command imports the modules it needs when it runs (the only first-party imports inside
# functions in the library, tests/test_layers.py): `dexavatar --help` and a mistyped command
# answer at once instead of after importing torch, smplx and papermill.

__all__ = ["main", "build_parser", "parse_set"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    """Invalid user input: reported as one ``error: ...`` line, exit code 2."""


def _error(message: str) -> None:
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr)


def _show(path: Path | str | None) -> str:
    """A path relative to the current folder when below it, else absolute."""
    if path is None:
        return "-"
    path = Path(path)
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return str(path)


def parse_set(items: Sequence[str] | None) -> dict[str, Any]:
    """``["a=3", "b=[1, 2]", "opt.lr=1e-3", "name=x"]`` → ``{"a": 3, "b": [1, 2], "opt.lr": 0.001, "name": "x"}``.

    Values are read like YAML (numbers, booleans, null, lists, mappings; anything else is a string).
    Raises UsageError for an item without ``=`` or with an empty key.
    """
    from .experiments.params import parse_value

    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set expects key=value, got {item!r}")
        out[key] = parse_value(text)
    return out


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit code 2 (argparse's own convention)
        self.print_usage(sys.stderr)
        _error(message)
        raise SystemExit(EXIT_USAGE)


def _positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1 (a count)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expects a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expects a whole number >= 1, got {value}")
    return value


def _scheduler_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", metavar="WHERE", default=None,
                   help="where the fit units and sweep runs go: local (a LocalCluster, one worker per core; the "
                        "default), serial, a scheduler address tcp://HOST:PORT, or a dask-jobqueue file like "
                        "params/cluster.example.yaml (default: $DEXAVATAR_SCHEDULER, else local)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="dexavatar",
        description="DexAvatar reproducibility kit: run the experiment notebooks and manage the body model.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    run = sub.add_parser("run", help="execute one notebook into results/NAME/")
    run.add_argument("name", metavar="NAME", help="notebook name, e.g. 00_body_model (or a unique prefix: 00)")
    run.add_argument("--params", metavar="FILE", help="YAML parameter file (default: params/NAME.yaml if present)")
    run.add_argument("--profile", choices=["classroom", "quick", "full"],
                     help="profile of the parameter file to apply (classroom: what JupyterLab runs, notebooks 00, 05, 10, 11)")
    run.add_argument(
        "--set", dest="overrides", metavar="KEY=VALUE", nargs="+", action="extend", default=[],
        help="override a parameter (YAML value: 3, 0.5, true, [1, 2]); a dotted key sets one entry of a mapping",
    )  # fmt: skip
    run.add_argument("--no-progress", action="store_true", help="hide the per-cell progress bar")
    _scheduler_arg(run)
    run.add_argument("--timeout", type=float, metavar="SECONDS", help="per-cell time limit")

    rep = sub.add_parser("reproduce", help="run every notebook in order and summarise")
    rep.add_argument("--profile", choices=["quick", "full"], default="quick", help="profile to apply (default: quick)")
    rep.add_argument("--only", metavar="NAME", nargs="+", action="extend", help="run only these notebooks")
    rep.add_argument("--stop-on-error", action="store_true", help="skip the remaining notebooks after a failure")
    rep.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    rep.add_argument("--timeout", type=float, metavar="SECONDS", help="per-cell time limit")
    _scheduler_arg(rep)
    rep.add_argument("--check", action="store_true",
                     help="compare the fresh tables and metrics with the committed ones and print every cell "
                          "that differs (timing columns aside); exit code 1 if any does")

    build = sub.add_parser("build-model", help="build the open SMPL-X-format body model into the cache")
    build.add_argument("--force", action="store_true", help="rebuild even if a built model exists")

    fit = sub.add_parser("fit", help="fit a method preset to a folder of detector outputs (or the synthetic set)")
    fit.add_argument("input", metavar="INPUT",
                     help="an SGNify-layout folder (signs.txt, <sign>/keypoints, <sign>/smplerx, optional "
                          "<sign>/hamer), one sign folder, or synthetic:PROFILE (tiny, quick, full)")
    fit.add_argument("--out", required=True, metavar="DIR", help="output folder (one sub-folder per sign)")
    fit.add_argument("--method", default="dexavatar", help="preset name in params/methods or a YAML path (default: dexavatar)")
    fit.add_argument("--model", metavar="NPZ", help="SMPL-X model file (default: $DEXAVATAR_SMPLX_MODEL, else the open model)")
    fit.add_argument("--meshes", action="store_true", help="write one .obj per frame")
    fit.add_argument("--overlays", action="store_true", help="render the fit over each frame (PNG)")
    fit.add_argument("--signs", nargs="+", metavar="SIGN", help="fit only these signs")
    fit.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    fit.add_argument("--overwrite", action="store_true",
                     help="replace an earlier fit in --out whole (without it a used --out is refused)")
    fit.add_argument("--prior-budget", default="fit", choices=["tiny", "quick", "fit", "full"],
                     help="training budget of a prior checkpoint that is missing or was trained with a smaller "
                          "budget (default: fit, minutes per prior on a CPU)")
    _scheduler_arg(fit)
    fit.add_argument("--chunk-signs", type=_positive_int, default=None, metavar="N",
                     help="signs per fit unit, fitted as one batch (default: the kit's FIT_CHUNK_SIGNS, 16); "
                          "the units run in parallel on --scheduler")
    fit.add_argument("--no-shipped-priors", action="store_true",
                     help="train a missing prior instead of using the one shipped with the kit")
    fit.add_argument("--offimage-keypoints", default="error", choices=["error", "drop"],
                     help="keypoints far outside the image: fail naming the frame (default), or give them "
                          "confidence 0 and flag the frame 'offimage_keypoints'")

    tp = sub.add_parser("train-priors", help="rebuild the prior checkpoints shipped with the kit and say whether "
                                              "the shipped ones differ from what the current code trains")
    tp.add_argument("--out", metavar="DIR", help="write the new checkpoints + manifest.json here (default: the "
                                                 "package folder dexavatar/priors/shipped)")
    tp.add_argument("--check", action="store_true", help="train into a temporary folder and only compare (writes nothing)")
    tp.add_argument("--budget", choices=["tiny", "quick", "fit", "full"],
                    help="training budget (default: each shipped prior's own, fit)")
    tp.add_argument("--names", nargs="+", metavar="NAME", help="only these priors (default: every shipped one)")
    tp.add_argument("--model", metavar="NPZ", help="SMPL-X model file (default: $DEXAVATAR_SMPLX_MODEL, else the open model)")
    tp.add_argument("--no-progress", action="store_true", help="hide the progress bars")

    ev = sub.add_parser("evaluate", help="TR-V2V of predicted meshes against SGNify-layout ground truth")
    ev.add_argument("pred_dir", metavar="PRED_DIR", help="<sign>/<frame:06d>.obj or <sign>/meshes/<frame:06d>.obj")
    ev.add_argument("gt_dir", metavar="GT_DIR", help="SGNify layout: signs.txt, segment.json, <sign>/gt_meshes/")
    ev.add_argument("--out", metavar="DIR", help="write evaluation.csv, evaluation_per_sign.csv, metrics.json here")
    ev.add_argument("--model", metavar="NPZ", help="the body model the meshes come from (for the regions)")
    ev.add_argument("--dominant", choices=["left", "right"], default="right", help="dominant hand of one-handed signs")
    ev.add_argument("--allow-missing", action="store_true", help="skip missing frames (listed) instead of failing")
    ev.add_argument("--allow-mixed", action="store_true",
                    help="score sign folders that come from different runs (their fit.json) together, knowingly "
                         "(without it such a folder is refused, naming the runs and their signs)")
    ev.add_argument("--overwrite", action="store_true",
                    help="replace an earlier evaluation in --out whole (without it a used --out is refused; a "
                         "folder that is not an evaluation's output never is)")

    try:
        from .video.cli import add_parser as _add_video
    except ImportError:  # the video package is part of the kit; keep the CLI usable if it breaks
        _add_video = None
    if _add_video is not None:
        _add_video(sub)

    sub.add_parser("info", help="show paths, the body model that would be used, and rendering support")
    debug_help = "show the traceback of a failure instead of the one-line error (also $DEXAVATAR_DEBUG=1)"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    for p in sub.choices.values():  # also after the command; SUPPRESS keeps the main parser's value
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    return parser


def _announce_prior_training(method, budget: str | None, shipped: bool = False) -> None:
    """Say, before it starts, which priors ``fit`` must train (missing, or trained with a smaller
    budget than ``budget``), with what budget, and how to avoid it."""
    from .priors.explore import checkpoint_budget
    from .priors.ready import find_prior

    if not budget:
        return
    for part in ("body", "hand"):
        name = getattr(method, f"{part}_prior", None)
        if not name or find_prior(name, budget, shipped) is not None:
            continue  # load_priors takes that one (and says so when it is the shipped one)
        path = paths.checkpoint_path(name)
        if path.exists():
            have = checkpoint_budget(path) or "tiny"
            why = f"{_show(path)} was trained with the {have!r} budget"
        else:
            why = f"{_show(path)} does not exist"
        print(f"training the {part} prior {name} with the {budget!r} budget first ({why}); this takes minutes "
              f"on a CPU (the fitting budget 'fit' the longest). To skip it, copy a trained checkpoint to "
              f"{_show(path)} or pass a smaller --prior-budget (tiny, quick)", file=sys.stderr, flush=True)


def _cmd_fit(args: argparse.Namespace) -> int:
    from .body_model import load_body_model
    from .experiments.cluster import check_scheduler
    from .fitting.fit import fit_signs, load_priors, reprojection_error
    from .fitting.methods import load_method
    from .fitting.outputs import save_fit
    from .io.detections import check_keypoint_range
    from .staging import check_target, new_run_id, staged_output

    method = load_method(args.method)
    model = load_body_model(args.model)
    frames = {}
    src = str(args.input)
    if src.startswith("synthetic:"):
        from .experiments.fitting_runs import synthetic_source

        obs = synthetic_source(src.split(":", 1)[1], model).observations
    else:
        from .fitting.observations import load_observations, load_sign_folder

        root = Path(src).expanduser()
        if not root.exists():
            raise UsageError(f"input {src} not found")
        obs = load_observations(root) if (root / "signs.txt").exists() else [load_sign_folder(root)]
        if args.overlays:
            frames = {o.name: _read_sign_frames(root if not (root / "signs.txt").exists() else root / o.name, o)
                      for o in obs}
    if args.signs:
        missing = sorted(set(args.signs) - {o.name for o in obs})
        if missing:
            raise UsageError(f"unknown sign(s) {missing}; the input has {[o.name for o in obs][:10]}")
        obs = [o for o in obs if o.name in args.signs]
    out = Path(args.out).expanduser()
    check_target(out, args.overwrite, "--out", recognise=_FIT_OUTPUT)  # before minutes of fitting
    check_scheduler(args.scheduler)  # a broken cluster file fails here, even when the signs make one unit
    dropped = {}
    for o in obs:  # keypoints far outside the image: an error, or confidence 0 with --offimage-keypoints drop
        o.conf, dropped[o.name] = check_keypoint_range(o.kp2d, o.conf, o.image_size, frame_ids=o.frame_ids,
                                                       source=f"sign {o.name!r}", drop=args.offimage_keypoints == "drop")
    shipped = not getattr(args, "no_shipped_priors", False)
    _announce_prior_training(method, args.prior_budget, shipped)
    priors = load_priors(method, model, train_if_missing=args.prior_budget, progress=not args.no_progress,
                         shipped=shipped)
    run_id = new_run_id()
    with staged_output(out, overwrite=args.overwrite, what="--out", kind="fit", run_id=run_id,
                       recognise=_FIT_OUTPUT) as stage:
        if len(obs) > 1:  # chunks of signs, on the scheduler (--scheduler; serial, LocalCluster, address)
            from .experiments.fitting_runs import FIT_CHUNK_SIGNS, fit_chunks

            results = fit_chunks(obs, method, model, priors=priors, scheduler=args.scheduler,
                                 chunk_signs=args.chunk_signs or FIT_CHUNK_SIGNS, progress=not args.no_progress)
        else:
            results = fit_signs(obs, method, model, priors=priors, progress=not args.no_progress)
        lines = []
        for r, o in zip(results, obs):
            for t in dropped[o.name]:
                r.flags[t] = sorted(set(r.flags[t]) | {"offimage_keypoints"})
            save_fit(r, stage, model, meshes=args.meshes, overlays=args.overlays, frames=frames.get(o.name),
                     observations=o, run_id=run_id)
            rep = reprojection_error(r, o, model)
            flagged = r.flagged_frames()
            lines.append(f"{r.name}: {r.num_frames} frames, {r.seconds / max(r.num_frames, 1):.2f} s/frame, "
                         f"reprojection {rep['all']:.1f} px" + (f", {len(flagged)} flagged frames" if flagged else "")
                         + (f", dominant hand {r.decision['used']}" if r.decision.get("used") else ""))
    print("\n".join(lines))
    print(f"fits: {_show(out)}")
    return EXIT_OK


#: what marks a folder as an earlier ``dexavatar fit`` output: sign folders with fit.json. Not
#: run.json alone: a fit-video output and a notebook's results folder hold one too, and fit
#: never deletes what it did not write.
_FIT_OUTPUT = ("*/fit.json",)


def _read_sign_frames(sign_dir: Path, obs):
    """The sign's frames (images/<frame:06d>.png) for overlays, or None when absent."""
    import imageio.v3 as iio
    import numpy as np

    from .io.sgnify import IMAGE_EXTS

    imgs = []
    for f in obs.frame_ids:
        path = next((sign_dir / "images" / f"{int(f):06d}{e}" for e in IMAGE_EXTS
                     if (sign_dir / "images" / f"{int(f):06d}{e}").exists()), None)
        if path is None:
            return None
        imgs.append(np.asarray(iio.imread(path))[..., :3])
    return np.stack(imgs)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .evaluation.folders import evaluate_command

    return evaluate_command(args.pred_dir, args.gt_dir, out=args.out, model_path=args.model, dominant=args.dominant,
                            allow_missing=args.allow_missing, allow_mixed=args.allow_mixed,
                            overwrite=args.overwrite)


# -- commands ----------------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from .experiments.runner import run_notebook

    overrides = parse_set(args.overrides)
    params_file = None
    if args.params:
        params_file = Path(args.params).expanduser()
        if not params_file.is_file():
            raise UsageError(f"parameter file {args.params} not found")
    if args.scheduler:  # the kernel reads it (dexavatar.experiments.cluster)
        from .experiments.cluster import SCHEDULER_ENV, check_scheduler

        check_scheduler(args.scheduler)
        os.environ[SCHEDULER_ENV] = args.scheduler
    try:
        rec = run_notebook(
            args.name,
            params_file=params_file,
            overrides=overrides,
            profile=args.profile,
            progress=not args.no_progress,
            timeout=args.timeout,
        )
    except KeyboardInterrupt:
        from .experiments.runner import resolve_notebook

        try:
            name = resolve_notebook(args.name)[0]
        except ValueError:
            name = args.name
        where = paths.results_dir(name)
        _error(f"interrupted: {_show(where)} is kept as it was; this run's partial outputs are in "
               f"{_show(where.with_name(where.name + '.failed'))}")
        return EXIT_INTERRUPTED
    target = rec.executed_notebook or rec.results_dir
    if not rec.ok:
        where = f" at In [{rec.failed_cell}]" if rec.failed_cell is not None else ""
        _error(f"notebook {rec.name} failed{where}: {rec.error_line or 'unknown error'} -- open {_show(target)}")
        return EXIT_FAILED
    shown = ", ".join(f"{k}={v}" for k, v in list(rec.metrics.items())[:6] if not isinstance(v, (dict, list)))
    print(f"ok: {rec.name} in {rec.duration_s:.1f} s" + (f" ({shown})" if shown else ""))
    print(f"results: {_show(rec.results_dir)}  (notebook {_show(rec.executed_notebook)}, html {_show(rec.html)})")
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .experiments.check import compare_results, format_differences, reference_results
    from .experiments.reproduction import reproduce
    from .experiments.runner import resolve_notebook

    reference = None
    if args.check:  # read the committed numbers before the run overwrites them
        only = [resolve_notebook(n)[0] for n in args.only] if args.only else None
        reference = reference_results(paths.results_root(), only)
        if not reference:
            _error(f"--check: no committed tables or metrics under {_show(paths.results_root())} to compare with")
            return EXIT_USAGE
    records = reproduce(
        names=args.only,
        profile=args.profile,
        continue_on_error=not args.stop_on_error,
        progress=not args.no_progress,
        timeout=args.timeout,
        scheduler=args.scheduler,
    )
    print(f"summary: {_show(paths.results_root() / 'reproduce_summary.md')}")
    ok = all(r.ok for r in records)
    if reference is not None:
        diffs = compare_results(reference, paths.results_root())
        text = format_differences(diffs, len(reference))
        (paths.results_root() / "reproduce_check.txt").write_text(text, encoding="utf-8")
        print(text, end="")
        ok = ok and not diffs
    return EXIT_OK if ok else EXIT_FAILED


def _cmd_build_model(args: argparse.Namespace) -> int:
    try:
        from .body_model.open_model import build_open_model
    except ImportError as exc:
        _error(f"the open-model builder is not available ({exc})")
        return EXIT_FAILED
    path = build_open_model(force=args.force)
    print(Path(path))  # the last line: scripts read the model path from it
    return EXIT_OK


def _rendering_status() -> str:
    try:
        from .render import rendering_available
    except ImportError as exc:
        return f"unknown (dexavatar.render not importable: {exc})"
    try:
        ok = rendering_available()
    except Exception as exc:  # a broken OSMesa / EGL setup must not break `info`
        return f"no ({type(exc).__name__}: {exc})"
    if isinstance(ok, tuple):  # (available, reason)
        ok, reason = ok[0], (ok[1] if len(ok) > 1 else "")
        return ("yes" if ok else "no") + (f" ({reason})" if reason else "")
    return "yes" if ok else "no (install the render extra and OSMesa for figures with meshes)"


def _model_status() -> tuple[str, str]:
    """(open model location, which body model would be used)."""
    model_dir = paths.open_model_dir()
    open_path: Any = model_dir
    try:  # the builder module may name its output file; tolerate it missing or different
        from .body_model import open_model as _om

        for attr in ("open_model_path", "model_path", "default_model_path"):
            fn = getattr(_om, attr, None)
            if callable(fn):
                open_path = fn()
                break
    except Exception:
        pass
    open_path = Path(open_path)
    built = open_path.is_file() or (open_path.is_dir() and any(open_path.glob("*.npz")))
    env = paths.smplx_model_from_env()
    if env is not None:
        state = "found" if env.is_file() else "MISSING"
        return str(open_path), f"licensed SMPL-X from $DEXAVATAR_SMPLX_MODEL: {env} ({state})"
    if built:
        return str(open_path), f"open model (built): {open_path}"
    return str(open_path), "open model (not built yet: run `dexavatar build-model`)"


def _cmd_info(args: argparse.Namespace) -> int:
    from . import __version__
    from .experiments.runner import discover_notebooks

    open_path, model = _model_status()
    notebooks = discover_notebooks()
    params = sorted(p.stem for p in paths.params_dir().glob("*.yaml")) if paths.params_dir().is_dir() else []
    rows = [
        ("dexavatar", __version__),
        ("python", sys.executable),
        ("repository", paths.REPO_ROOT),
        ("cache", paths.cache_dir()),
        ("anny cache", paths.anny_cache_dir()),
        ("results", paths.results_root()),
        ("open model", open_path),
        ("body model", model),
        ("rendering", _rendering_status()),
        ("notebooks", ", ".join(notebooks) or f"none in {paths.notebooks_dir()}"),
        ("parameter files", ", ".join(params) or f"none in {paths.params_dir()}"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key.ljust(width)}  {value}")
    env = {k: v for k, v in sorted(os.environ.items()) if k.startswith(("DEXAVATAR_", "ANNY_"))}
    for key, value in env.items():
        print(f"{('$' + key).ljust(width)}  {value}")
    return EXIT_OK


def _cmd_train_priors(args: argparse.Namespace) -> int:
    """``train-priors``: rebuild the shipped priors, one line per prior: same / differs (what)."""
    from .priors.ready import SHIPPED_PRIORS, train_priors

    if args.out and args.check:
        raise UsageError("--check writes nothing; leave out --out (or drop --check to write there)")
    unknown = sorted(set(args.names or ()) - set(SHIPPED_PRIORS))
    if unknown:
        raise UsageError(f"--names {unknown}: not shipped priors; the kit ships {list(SHIPPED_PRIORS)}")
    model = None
    if args.model:
        from .body_model import load_body_model

        model = load_body_model(args.model)
    reports = train_priors(out=args.out, names=args.names, budget=args.budget, body_model=model, check=args.check,
                           progress=not args.no_progress)
    for r in reports:
        if r["verdict"] == "new":
            what = "no shipped checkpoint to compare with"
        elif r["verdict"] == "same":
            what = f"same as the shipped one (configs, data hash, weights max |diff| {r['max_abs_weight_diff']:.3g})"
        else:
            what = (f"differs from the shipped one in {', '.join(r['differences'])} "
                    f"(weights max |diff| {r['max_abs_weight_diff']:.3g})")
        print(f"{r['name']} ({r['budget']} budget): {what}" + (f"; written to {_show(r['path'])}" if r["path"] else ""))
    return EXIT_OK


COMMANDS = {"run": _cmd_run, "reproduce": _cmd_reproduce, "build-model": _cmd_build_model, "info": _cmd_info,
            "fit": _cmd_fit, "evaluate": _cmd_evaluate, "train-priors": _cmd_train_priors}


def _video_command(args):
    from .video.cli import run

    return run(args)


COMMANDS["fit-video"] = _video_command


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code.
    Ctrl-C at any point (even while the libraries load) ends with one line and exit code 130."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        _error("interrupted")
        return EXIT_INTERRUPTED


#: commands that fit or score in this process; they follow the notebook kernels' thread rule
_FIT_COMMANDS = ("fit", "fit-video", "evaluate")


def _limit_threads() -> None:
    """Torch / BLAS on ``$DEXAVATAR_THREADS`` threads (default 1), as the notebook kernels: on a
    shared machine one thread beats all cores fighting another job (docs/decisions.md)."""
    import torch

    n = paths.positive_int_env("DEXAVATAR_THREADS", 1, "torch threads of the fitting commands")
    torch.set_num_threads(n)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # for the libraries that read them later
        os.environ.setdefault(var, str(n))


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_USAGE)

    debug = bool(getattr(args, "debug", False)) or os.environ.get("DEXAVATAR_DEBUG", "") not in ("", "0")
    try:
        if args.command in _FIT_COMMANDS:
            _limit_threads()
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        if debug:
            raise
        _error("interrupted")
        return EXIT_INTERRUPTED
    except ConnectionError as exc:  # --scheduler: nobody answers at the address, or it cannot start
        if debug:
            raise
        _error(str(exc))
        return EXIT_FAILED
    except (UsageError, ValueError, FileNotFoundError) as exc:
        # For run / reproduce these are raised before anything runs: unknown notebook (the runner's
        # ExperimentError is a ValueError), bad parameter file, unknown parameter. Failures inside a
        # notebook come back as a failed RunRecord, not as exceptions.
        if debug:
            raise
        if args.command in ("run", "reproduce", "fit", "evaluate", "fit-video", "train-priors") or isinstance(exc, UsageError):
            _error(str(exc))
            return EXIT_USAGE
        message, code = describe_failure(exc, getattr(args, "out", None))
        _error(message)
        return code
    except Exception as exc:  # noqa: BLE001 - one line for whatever else; the traceback with --debug
        if debug:
            raise
        message, code = describe_failure(exc, getattr(args, "out", None))
        _error(message)
        return code


def describe_failure(exc: BaseException, out=None) -> tuple[str, int]:
    """``(one-line message, exit code)`` for an exception a command did not handle: what went
    wrong and what to do. ``out``: the command's output folder, named for write errors."""
    where = f" {exc.filename}" if isinstance(exc, OSError) and getattr(exc, "filename", None) else ""
    target = f" (writing {_show(out)})" if out and not where else ""
    if isinstance(exc, OSError):
        code = exc.errno
        if code in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
            what = "no space left on the device" if code == errno.ENOSPC else "disk quota exceeded"
            return (f"{what}{where}{target}: free some space there, or write to another disk (--out, "
                    f"$DEXAVATAR_RESULTS); the output folder keeps what it held before this run", EXIT_FAILED)
        if code in (errno.EACCES, errno.EPERM):
            return (f"permission denied:{where or ' a file'}{target}; choose a folder you can write (--out, "
                    "$DEXAVATAR_RESULTS) or fix its permissions", EXIT_FAILED)
        if code == errno.EROFS:
            return f"read-only file system:{where}{target}; write to another folder (--out, $DEXAVATAR_RESULTS)", EXIT_FAILED
        if code in (errno.ENOTDIR, errno.EEXIST, errno.EISDIR):
            return (f"{exc.strerror or exc}:{where}{target}; a file stands where a folder is expected (or a folder "
                    "where a file is): choose another output path", EXIT_USAGE)
        return f"{exc.strerror or exc}{':' + where if where else ''}{target}", EXIT_FAILED
    if type(exc).__module__.split(".")[0] == "yaml":
        mark = getattr(exc, "problem_mark", None)
        at = f" in {mark.name}, line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        return f"invalid YAML{at}: {problem}; fix the file", EXIT_USAGE
    if isinstance(exc, MemoryError):
        return (f"out of memory{' (' + str(exc) + ')' if str(exc) else ''}: the input or a size is too large for "
                "this machine (e.g. --image-size, --max-frames); try smaller values", EXIT_FAILED)
    return (f"unexpected {type(exc).__name__}: {exc} (rerun with --debug for the traceback, and report it if it "
            "is not about your input or environment)", EXIT_FAILED)


if __name__ == "__main__":
    sys.exit(main())
