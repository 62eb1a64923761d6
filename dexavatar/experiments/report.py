"""``results/REPORT.md``: one readable page from what the notebooks wrote.

:func:`build_report` reads, for every notebook ``00``-``11`` that has a results folder, its
``metrics.json`` (the ``data`` label: embedded synthetic or real), ``provenance.json`` (status,
wall time, parameters), ``tables/*.md`` (inlined) and ``figures/*.png`` (linked, small ones), plus
``reproduce_summary.json`` when there is one, and writes the report. Nothing is recomputed.

The section "Which of the paper's orderings hold here" is computed from the kit's rows of the
tables notebooks 06 and 08 wrote (:data:`ORDERING_CLAIMS`, :func:`check_orderings`).
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import re
from pathlib import Path

import pandas as pd

from .. import paths
from .record import portable
from .scan import git_ignored

__all__ = ["build_report", "check_orderings", "check_hand_decision", "HAND_DECISION_MIN_ACCURACY", "read_kit_table", "ORDERING_CLAIMS", "REPORT_FILE", "notebook_entries"]

REPORT_FILE = "REPORT.md"
MAX_FIGURE_BYTES = 1_500_000  # larger images are listed, not shown
MAX_FIGURES = 8              # per notebook

#: (id, text, which tables it reads) - the paper's orderings the report checks
ORDERING_CLAIMS = [
    ("table1_dexavatar_best", "Table 1: DexAvatar has the lowest UBody(-F) TR-V2V of the methods", ["table1"]),
    ("table2_bpf_better", "Table 2: BP_f is better (lower) than BP_u on every region", ["table2"]),
    ("table3_hpfbio_best", "Table 3: HP_f+bio has the lowest UBody(-F) and LHand of the hand-prior variants",
     ["table3"]),
    ("signbposer_better_than_vposer", "Table 3 vs S3: with SignBPoser each HP row has a lower UBody(-F) than "
     "with VPoser", ["table3", "tableS3"]),
]

#: where the tables of the claims live (notebook, file stem)
TABLE_FILES = {"table1": ("06_main_table", "table1"), "table2": ("07_ablation_body_prior", "table2"),
               "table3": ("08_ablation_hand_prior", "table3"), "tableS3": ("08_ablation_hand_prior", "tableS3")}


# --------------------------------------------------------------------------------- orderings
def read_kit_table(path) -> pd.DataFrame | None:
    """The kit's rows of a table CSV (rows whose ``source`` is not ``paper``), indexed by method."""
    path = Path(path)
    if not path.is_file():
        return None
    df = pd.read_csv(path)
    if "source" in df:
        df = df[df["source"].astype(str) != "paper"]
    if "method" in df:
        df = df.set_index("method")
    return df


def _fmt(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{float(v):.2f}"


def _value(df, row, col):
    try:
        v = float(df.loc[row, col])
    except (KeyError, TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _lowest(df: pd.DataFrame, row: str, col: str) -> tuple[bool | None, str]:
    if df is None or row not in df.index or col not in df:
        return None, f"no {row} row or {col} column"
    vals = {str(i): _value(df, i, col) for i in df.index}
    mine = vals[row]
    others = {k: v for k, v in vals.items() if k != row and v is not None}
    if mine is None or not others:
        return None, f"{col}: not enough values"
    best_other = min(others, key=others.get)
    holds = mine < others[best_other]
    return holds, f"{col}: {row} {_fmt(mine)} vs best other {best_other} {_fmt(others[best_other])} mm"


def check_orderings(tables: dict) -> list[dict]:
    """Each of :data:`ORDERING_CLAIMS` against the kit tables ``{"table1": df, "table2": df,
    "table3": df, "tableS3": df}`` (index = method, region columns in mm; a missing table leaves
    that claim undecided). Returns ``[{"id", "claim", "holds": True / False / None, "detail"}]``."""
    out = []

    def add(cid, text, holds, details):
        out.append({"id": cid, "claim": text, "holds": holds, "detail": "; ".join(details)})

    for cid, text, needs in ORDERING_CLAIMS:
        if any(tables.get(n) is None for n in needs):
            add(cid, text, None, [f"not run: needs {', '.join(needs)}"])
            continue
        if cid == "table1_dexavatar_best":
            h, d = _lowest(tables["table1"], "DexAvatar", "UBody(-F)")
            add(cid, text, h, [d])
        elif cid == "table2_bpf_better":
            t = tables["table2"]
            cols = [c for c in ("FBody", "UBody", "UBody(-H)", "UBody(-F)") if c in t]
            results, details = [], []
            for c in cols:
                u, f = _value(t, "BP_u", c), _value(t, "BP_f", c)
                if u is None or f is None:
                    details.append(f"{c}: n/a")
                    continue
                results.append(f < u)
                details.append(f"{c}: BP_f {_fmt(f)} vs BP_u {_fmt(u)}")
            add(cid, text, all(results) if results else None, details or ["no BP_u / BP_f values"])
        elif cid == "table3_hpfbio_best":
            t = tables["table3"]
            t = t.loc[[i for i in t.index if str(i) in ("HP_u", "HP_f", "HP_f+bio")]]
            hs, ds = zip(*[_lowest(t, "HP_f+bio", c) for c in ("UBody(-F)", "LHand")])
            add(cid, text, None if None in hs else all(hs), list(ds))
        elif cid == "signbposer_better_than_vposer":
            a, b = tables["table3"], tables["tableS3"]
            results, details = [], []
            for row in ("HP_u", "HP_f", "HP_f+bio"):
                x, y = _value(a, row, "UBody(-F)"), _value(b, row, "UBody(-F)")
                if x is None or y is None:
                    continue
                results.append(x < y)
                details.append(f"{row}: SignBPoser {_fmt(x)} vs VPoser {_fmt(y)}")
            add(cid, text, all(results) if results else None, details or ["no matching rows"])
    return out


#: the Hand Decision Maker must pick the right hand on at least this share of one-handed signs
HAND_DECISION_MIN_ACCURACY = 0.90


def check_hand_decision(metrics_by_notebook: dict, minimum: float = HAND_DECISION_MIN_ACCURACY) -> list[dict]:
    """The Hand Decision Maker's accuracy on the evaluation set, per notebook whose metrics carry
    ``hand_decision_accuracy`` (:func:`~dexavatar.experiments.fitting_runs.hand_decision_metrics`).
    Returns ``[{"notebook", "passed": True / False / None, "line"}]``: ``passed`` is False below
    ``minimum`` (the report prints a **FAIL** line), None when the notebook's set has no one-handed
    sign with a known dominant hand."""
    out = []
    for name, m in metrics_by_notebook.items():
        if not isinstance(m, dict) or "hand_decision_accuracy" not in m:
            continue
        acc, n = m.get("hand_decision_accuracy"), int(m.get("hand_decision_n") or 0)
        correct, rule = m.get("hand_decision_correct"), m.get("hand_decision_rule", "?")
        rel = m.get("hand_decision_released_accuracy")
        try:
            acc = float(acc)
        except (TypeError, ValueError):
            acc = float("nan")
        if n == 0 or not math.isfinite(acc):
            out.append({"notebook": name, "passed": None,
                        "line": f"- n/a: {name}: Hand Decision Maker not scored (no one-handed sign with a known "
                                f"dominant hand)"})
            continue
        passed = acc >= minimum
        wrong = m.get("hand_decision_wrong") or []
        detail = (f"{name}: Hand Decision Maker ({rule} rule) right on {correct}/{n} one-handed signs "
                  f"({100 * acc:.0f} %, needs {100 * minimum:.0f} %)"
                  + (f"; the released rule: {100 * float(rel):.0f} %" if rel is not None and math.isfinite(float(rel))
                     else "")
                  + (f"; wrong: {', '.join(map(str, wrong))}" if wrong else ""))
        out.append({"notebook": name, "passed": passed, "line": ("- PASS: " if passed else "- **FAIL**: ") + detail})
    return out


# --------------------------------------------------------------------------------- reading
def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _notebook_number(name: str) -> int | None:
    m = re.match(r"^(\d\d)_", name)
    return int(m.group(1)) if m else None


def notebook_entries(root: Path) -> list[tuple[str, bool]]:
    """``[(name, has_results)]`` for notebooks 00-11: those in ``notebooks/`` and those with a
    results folder, in order."""
    from .runner import discover_notebooks

    names = {n for n in discover_notebooks() if _notebook_number(n) is not None}
    if root.is_dir():
        names |= {p.name for p in root.iterdir() if p.is_dir() and _notebook_number(p.name) is not None}
    names = sorted((n for n in names if _notebook_number(n) <= 11), key=lambda n: (_notebook_number(n), n))
    return [(n, (root / n).is_dir() and any((root / n / f).is_file() for f in ("metrics.json", "provenance.json")))
            for n in names]


def _duration(s: float | None) -> str:
    if s is None:
        return "n/a"
    from .runner import _fmt_duration

    return _fmt_duration(float(s))


def _data_kind(data) -> str:
    if data is None:
        return "not recorded"
    text = json.dumps(data) if not isinstance(data, str) else data
    return "embedded synthetic" if "synthetic" in text.lower() or "embedded" in text.lower() else "real"


_MODEL_NAMES = {"open": "the open model (the kit's SMPL-X-topology stand-in; no licensed SMPL-X given)",
                "smplx": "SMPL-X (licensed model file)"}


def _body_model(metrics: dict, prov: dict) -> str | None:
    for key in ("body_model", "model_kind"):
        if metrics.get(key):
            kind = str(metrics[key])
            return _MODEL_NAMES.get(kind, kind)
    params = prov.get("parameters") or {}
    if params.get("body_model_path"):
        return str(params["body_model_path"])
    env = (prov.get("environment") or {}).get("DEXAVATAR_SMPLX_MODEL")
    if env:
        return f"SMPL-X from $DEXAVATAR_SMPLX_MODEL ({env})"
    return None


def _md_cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


# --------------------------------------------------------------------------------- report
def build_report(results_root=None, profile: str | None = "quick") -> Path:
    """Write ``results_root/REPORT.md`` (default ``results/``) from the notebooks' outputs; returns its path."""
    from .runner import git_info

    root = Path(results_root) if results_root is not None else paths.results_root()
    root = root.expanduser().resolve()
    root.mkdir(parents=True, exist_ok=True)
    summary = _read_json(root / "reproduce_summary.json")
    summary_runs = {r.get("name"): r for r in summary.get("runs", []) if isinstance(r, dict)}
    git = git_info()
    entries = notebook_entries(root)

    info = {}
    for name, has in entries:
        if not has:
            continue
        folder = root / name
        metrics, prov = _read_json(folder / "metrics.json"), _read_json(folder / "provenance.json")
        run = summary_runs.get(name, {})
        dur = prov.get("duration_s", run.get("duration_s"))
        info[name] = {"metrics": metrics, "prov": prov, "status": prov.get("status", run.get("status", "unknown")),
                      "duration": dur, "data": metrics.get("data"), "model": _body_model(metrics, prov),
                      "profile": prov.get("profile")}

    lines = ["# DexAvatar reproducibility kit: report", ""]
    commit = git.get("commit", "unknown")
    dirty = git.get("dirty")
    lines += [f"- date: {_dt.datetime.now().astimezone().isoformat(timespec='seconds')}",
              f"- commit: `{commit}`" + (" (code, parameters or notebooks changed after this commit: dirty)" if dirty is True else
                                          " (clean: no change to code, parameters or notebooks)" if dirty is False else " (dirty: unknown)"),
              f"- branch: {git.get('branch', 'unknown')}",
              f"- profile: `{profile}`" + (f" (the last reproduce ran profile `{summary['profile']}`)"
                                            if summary.get("profile") and summary.get("profile") != profile else "")]
    profiles = {v["profile"] for v in info.values() if v["profile"]}
    if profiles and profiles != {profile}:
        lines.append(f"- profiles the notebooks ran with (provenance): {', '.join(sorted(map(str, profiles)))}")
    models = sorted({v["model"] for v in info.values() if v["model"]})
    lines.append(f"- body model: {', '.join(models) if models else 'the open model (default; no SMPL-X path given)'}")
    lines.append(f"- results: `{portable(root)}`")
    lines.append("")
    kinds = {n: _data_kind(v["data"]) for n, v in info.items()}
    if any(k == "embedded synthetic" for k in kinds.values()):
        lines += ["> Tables marked *embedded synthetic* ran on the kit's synthetic stand-in data, not on the "
                  "paper's data: their numbers show the pipeline works and how methods order; they are **not** "
                  "comparable to the paper's values printed beside them.", ""]

    # overview
    lines += ["## Notebooks", "", "| notebook | status | wall time | data |", "|---|---|---:|---|"]
    total = 0.0
    for name, has in entries:
        if not has:
            lines.append(f"| {name} | no results | n/a | |")
            continue
        v = info[name]
        total += float(v["duration"] or 0)
        data = kinds[name] + (f": {_md_cell(v['data'])}" if isinstance(v["data"], str) else "")
        lines.append(f"| {name} | {v['status']} | {_duration(v['duration'])} | {data} |")
    lines += ["", f"Total wall time of the notebooks: {_duration(total)}"
              + (f" (whole reproduce run: {_duration(summary.get('duration_s'))})" if summary.get("duration_s") else ""),
              ""]

    # orderings
    tables = {}
    for key, (nb, stem) in TABLE_FILES.items():
        tables[key] = read_kit_table(root / nb / "tables" / f"{stem}.csv")
    lines += ["## Which of the paper's orderings hold here", ""]
    data_note = {k: kinds.get(TABLE_FILES[k][0]) for k in tables if tables[k] is not None}
    if data_note:
        lines += ["Computed from the kit's rows of the tables below (" +
                  ", ".join(f"{k}: {d}" for k, d in data_note.items()) + ").", ""]
    for c in check_orderings(tables):
        verdict = {True: "**holds**", False: "**does not hold**", None: "undecided"}[c["holds"]]
        lines.append(f"- {c['claim']}: {verdict} ({c['detail']})")
    lines.append("")

    # checks that must pass for the tables to be trusted
    decision = check_hand_decision({n: v["metrics"] for n, v in info.items()})
    if decision:
        lines += ["## Checks", ""] + [c["line"] for c in decision] + [""]

    # per notebook
    for name, has in entries:
        lines.append(f"## {name}")
        lines.append("")
        if not has:
            lines += [f"_No results: `{name}` has not been run (no `{name}/metrics.json`)._", ""]
            continue
        v = info[name]
        lines.append(f"- status: {v['status']}, wall time {_duration(v['duration'])}")
        if v["prov"].get("error"):
            lines.append(f"- error: `{_md_cell(v['prov']['error'])}`")
        lines.append(f"- data: {kinds[name]}" + (f" ({_md_cell(v['data'])})" if isinstance(v["data"], str) else ""))
        lines.append("")
        folder = root / name
        for md in sorted((folder / "tables").glob("*.md")):
            lines += [f"**{md.stem}**", "", md.read_text(encoding="utf-8").rstrip(), ""]
        figs = sorted((folder / "figures").glob("*.png"))
        shown = [f for f in figs if f.stat().st_size <= MAX_FIGURE_BYTES][:MAX_FIGURES]
        for f in shown:
            rel = f.relative_to(root).as_posix()
            lines += [f"![{name}: {f.stem}]({rel})", ""]
        rest = [f for f in figs if f not in shown]
        uncommitted = git_ignored(rest)  # e.g. the multi-MB noise panels: named, not linked
        kept = [f for f in rest if f.resolve() not in uncommitted]
        if kept:
            lines += ["Other figures: " + ", ".join(f"[{f.stem}]({f.relative_to(root).as_posix()})" for f in kept), ""]
        if uncommitted:
            lines += ["Not committed (too large; written by the run): "
                      + ", ".join(f"`{f.relative_to(root).as_posix()}`" for f in rest if f not in kept), ""]
    path = root / REPORT_FILE
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path
