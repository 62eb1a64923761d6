"""The ``dexavatar`` command line (also ``python -m dexavatar``).

::

    dexavatar run NAME [--params FILE] [--profile quick|full] [--set key=value ...]
    dexavatar reproduce [--profile quick|full] [--only NAME ...]
    dexavatar build-model [--force]
    dexavatar info

Exit codes: 0 success, 1 a notebook (or the model build) failed, 2 invalid input (unknown
notebook, bad parameter file, unknown parameter), 130 interrupted.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, Sequence

from . import paths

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
    run.add_argument("--profile", choices=["quick", "full"], help="profile of the parameter file to apply")
    run.add_argument(
        "--set", dest="overrides", metavar="KEY=VALUE", nargs="+", action="extend", default=[],
        help="override a parameter (YAML value: 3, 0.5, true, [1, 2]); a dotted key sets one entry of a mapping",
    )  # fmt: skip
    run.add_argument("--no-progress", action="store_true", help="hide the per-cell progress bar")
    run.add_argument("--timeout", type=float, metavar="SECONDS", help="per-cell time limit")

    rep = sub.add_parser("reproduce", help="run every notebook in order and summarise")
    rep.add_argument("--profile", choices=["quick", "full"], default="quick", help="profile to apply (default: quick)")
    rep.add_argument("--only", metavar="NAME", nargs="+", action="extend", help="run only these notebooks")
    rep.add_argument("--stop-on-error", action="store_true", help="skip the remaining notebooks after a failure")
    rep.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    rep.add_argument("--timeout", type=float, metavar="SECONDS", help="per-cell time limit")

    build = sub.add_parser("build-model", help="build the open SMPL-X-format body model into the cache")
    build.add_argument("--force", action="store_true", help="rebuild even if a built model exists")

    sub.add_parser("info", help="show paths, the body model that would be used, and rendering support")
    return parser


# -- commands ----------------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from .experiments.runner import run_notebook

    overrides = parse_set(args.overrides)
    params_file = None
    if args.params:
        params_file = Path(args.params).expanduser()
        if not params_file.is_file():
            raise UsageError(f"parameter file {args.params} not found")
    rec = run_notebook(
        args.name,
        params_file=params_file,
        overrides=overrides,
        profile=args.profile,
        progress=not args.no_progress,
        timeout=args.timeout,
    )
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
    from .experiments.runner import reproduce

    records = reproduce(
        names=args.only,
        profile=args.profile,
        continue_on_error=not args.stop_on_error,
        progress=not args.no_progress,
        timeout=args.timeout,
    )
    print(f"summary: {_show(paths.results_root() / 'reproduce_summary.md')}")
    return EXIT_OK if all(r.ok for r in records) else EXIT_FAILED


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


COMMANDS = {"run": _cmd_run, "reproduce": _cmd_reproduce, "build-model": _cmd_build_model, "info": _cmd_info}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_USAGE)

    try:
        return COMMANDS[args.command](args)
    except (UsageError, ValueError, FileNotFoundError) as exc:
        # For run / reproduce these are raised before anything runs: unknown notebook (the runner's
        # ExperimentError is a ValueError), bad parameter file, unknown parameter. Failures inside a
        # notebook come back as a failed RunRecord, not as exceptions.
        if args.command not in ("run", "reproduce") and not isinstance(exc, UsageError):
            raise
        _error(str(exc))
        return EXIT_USAGE
    except KeyboardInterrupt:
        _error("interrupted")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
