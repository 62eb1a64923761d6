"""Running every notebook in order (:func:`reproduce`, behind ``dexavatar reproduce`` / ``make
reproduce``): one notebook after another (:func:`~dexavatar.experiments.runner.run_notebook`),
on one Dask scheduler shared by their kernels, then the summary, REPORT.md and the index page.
"""
from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from dexavatar import paths
from dexavatar.experiments.cluster import describe, shared_scheduler
from dexavatar.experiments.html import write_index
from dexavatar.experiments.provenance import fmt_duration, git_info, now_iso
from dexavatar.experiments.record import markdown_table, write_json
from dexavatar.experiments.report import build_report
from dexavatar.experiments.runner import (
    RunRecord,
    _default_params_file,
    _order_key,
    discover_notebooks,
    resolve_notebook,
    run_notebook,
)

__all__ = ["reproduce", "format_summary", "load_summary", "SUMMARY_STEM"]

SUMMARY_STEM = "reproduce_summary"


def format_summary(records: Sequence[RunRecord]) -> str:
    """The reproduce summary: a Markdown table (name, status, duration, first error line) and totals."""
    rows = [[r.name, r.status, fmt_duration(r.duration_s), r.error_line] for r in records]
    table = markdown_table(rows, ["notebook", "status", "duration", "error"]) if records else "(no notebooks)\n"
    counts = {s: sum(r.status == s for r in records) for s in ("ok", "failed", "skipped")}
    total = sum(r.duration_s for r in records)
    parts = [f"{counts['ok']} ok", f"{counts['failed']} failed"] + (
        [f"{counts['skipped']} skipped"] if counts["skipped"] else []
    )
    return f"{table}\n{len(records)} notebooks: {', '.join(parts)}; total {fmt_duration(total)}\n"


def _run_all(selected, root, profile, params_dir, kernel_name, cell_progress, notebooks_dir, timeout,
             continue_on_error, progress) -> tuple[list[RunRecord], bool]:
    records: list[RunRecord] = []
    failed = False
    bar = tqdm(selected, desc="reproduce", unit="notebook", disable=not progress, file=sys.stderr)
    for name in bar:
        bar.set_postfix_str(name)
        if failed and not continue_on_error:
            records.append(RunRecord(name, "skipped", 0.0, root / name, error="skipped after an earlier failure"))
            continue
        try:
            params_file = _default_params_file(name, params_dir)
            rec = run_notebook(
                name,
                params_file=params_file if params_file.is_file() else None,
                profile=profile,
                results_root=root,
                kernel_name=kernel_name,
                progress=cell_progress,
                notebooks_dir=notebooks_dir,
                timeout=timeout,
            )
        except (ValueError, FileNotFoundError) as exc:  # invalid parameters for this notebook
            rec = RunRecord(name, "failed", 0.0, root / name, error=f"invalid parameters: {exc}")
        records.append(rec)
        failed = failed or not rec.ok
        if not rec.ok:
            bar.write(f"{name}: FAILED: {rec.error_line}", file=sys.stderr)
    bar.close()

    return records, failed


def reproduce(
    names: Sequence[str] | None = None,
    profile: str | None = "quick",
    continue_on_error: bool = True,
    params_dir: str | Path | None = None,
    *,
    notebooks_dir: str | Path | None = None,
    results_root: str | Path | None = None,
    kernel_name: str | None = None,
    progress: bool = True,
    cell_progress: bool = False,
    timeout: float | None = None,
    stream: Any = None,
    scheduler: str | None = None,
) -> list[RunRecord]:
    """Run the notebooks (all, or ``names``) in order, each with ``params/NAME.yaml`` and ``profile``.

    A failing notebook (or one whose parameters are invalid) is recorded and the next one runs; with
    ``continue_on_error=False`` the rest are marked skipped. Prints the summary to ``stream``
    (stdout) and writes ``results/reproduce_summary.json`` and ``.md``. Unknown names raise
    :class:`UnknownNotebookError` before anything runs. ``scheduler``: where the notebooks' fit
    units and sweep runs go (:mod:`dexavatar.experiments.cluster`; default ``$DEXAVATAR_SCHEDULER``,
    else a LocalCluster started once here and shared by every kernel).
    """
    stream = stream if stream is not None else sys.stdout
    if names is None:
        selected = discover_notebooks(notebooks_dir)
    else:
        selected = []
        for n in names:
            resolved = resolve_notebook(n, notebooks_dir)[0]
            if resolved not in selected:
                selected.append(resolved)
        selected.sort(key=_order_key)
    root = (Path(results_root) if results_root is not None else paths.results_root()).expanduser().resolve()

    started, t0 = now_iso(), time.perf_counter()
    where = describe(scheduler)
    with shared_scheduler(scheduler):
        records, failed = _run_all(selected, root, profile, params_dir, kernel_name, cell_progress, notebooks_dir,
                                   timeout, continue_on_error, progress)
    rerun = [r.name for r in records]
    if names is not None:  # a partial run keeps the earlier rows of the notebooks it did not run
        records = _with_earlier_runs(records, root, started)
    summary = format_summary(records)
    n_failed = sum(r.status == "failed" for r in records)
    write_json(
        root / f"{SUMMARY_STEM}.json",
        {
            "profile": profile,
            "start_time": started,
            "duration_s": round(time.perf_counter() - t0, 3),
            "n_notebooks": len(records),
            "n_ok": sum(r.ok for r in records),
            "n_failed": n_failed,
            "n_skipped": sum(r.status == "skipped" for r in records),
            "scheduler": where,
            "git": git_info(),
            "rerun": rerun if names is not None else None,
            "runs": [_summary_row(r, root, started) for r in records],
        },
    )
    note = "" if names is None else f"; rerun here: {', '.join(rerun)} (the other rows are from earlier runs)"
    (root / f"{SUMMARY_STEM}.md").write_text(
        f"# Reproduce summary\n\nprofile: `{profile}`, started {started}{note}\n\n{summary}", encoding="utf-8"
    )
    print(f"\n{summary}", end="", file=stream)
    if names is None or len(records) > 1:
        try:
            report = build_report(root, profile)
            print(f"report: {report}", file=stream)
            print(f"index: {write_index(root)}", file=stream)
        except Exception as exc:  # the notebooks' outputs stay; only the report is missing
            print(f"report: not written ({type(exc).__name__}: {exc})", file=stream)
    stream.flush() if hasattr(stream, "flush") else None
    return records


def _summary_row(record: RunRecord, root: Path, started: str) -> dict:
    """A run's row of the summary (its metrics and parameters are in its own folder), its paths
    relative to the results folder (the summary is committed with the results), and the start of
    the run that made it."""
    row = {k: v for k, v in record.to_dict().items() if k not in ("metrics", "parameters")}  # in NAME/ already
    for key in ("results_dir", "executed_notebook", "html"):
        if row.get(key):
            try:
                row[key] = str(Path(row[key]).resolve().relative_to(root))
            except ValueError:
                pass
    row["run_started"] = getattr(record, "run_started", None) or started
    return row


def _with_earlier_runs(records: list[RunRecord], root: Path, started: str) -> list[RunRecord]:
    """``records`` with the earlier summary's rows of the notebooks not rerun whose results are
    still there, in notebook order (each row keeps the start of its own run)."""
    rerun = {r.name for r in records}
    kept = []
    for row in load_summary(root).get("runs", []):
        name = row.get("name")
        if not name or name in rerun or not ((root / name).is_dir() or (root / f"{name}.failed").is_dir()):
            continue
        rec = RunRecord(name=name, status=str(row.get("status", "unknown")), duration_s=float(row.get("duration_s") or 0.0),
                        results_dir=root / name, error=row.get("error"), failed_cell=row.get("failed_cell"))
        rec.run_started = row.get("run_started")  # type: ignore[attr-defined]  # for _summary_row
        kept.append(rec)
    return sorted(kept + list(records), key=lambda r: _order_key(r.name))


def load_summary(results_root: str | Path | None = None) -> dict:
    """The last ``reproduce_summary.json`` ({} if none)."""
    root = Path(results_root) if results_root is not None else paths.results_root()
    path = root / f"{SUMMARY_STEM}.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
