"""``results/REPORT.md``: one readable page from what the notebooks wrote.

:func:`build_report` reads, for every notebook ``00``-``11`` that has a results folder, its
``metrics.json`` (the ``data`` label: embedded synthetic or real), ``provenance.json`` (status,
wall time, parameters), ``tables/*.md`` (inlined) and ``figures/*.png`` (linked, small ones), plus
``reproduce_summary.json`` when there is one, and writes the report. Nothing is recomputed.

The section "Which of the paper's orderings hold here" is computed from the kit's rows of the
tables notebooks 06-08 wrote (:data:`ORDERING_CLAIMS`, :func:`check_orderings`): from the paired
bootstrap over signs of their per-sign tables (``tables/<table>_per_sign.csv``), or from the means
alone, said so, where an older run wrote none.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import re
from pathlib import Path

import pandas as pd

from dexavatar.evaluation.bootstrap import (
    INTERVAL_METHOD,
    SEED_INTERVAL_METHOD,
    paired_region_difference,
    paired_seed_region_difference,
    verdict,
)

from .. import paths
from .provenance import fmt_duration, git_info
from .record import portable
from .runner import discover_notebooks
from .scan import git_ignored

__all__ = ["build_report", "check_orderings", "check_hand_decision", "HAND_DECISION_MIN_ACCURACY", "read_kit_table",
           "read_per_sign", "parse_interval", "ORDERING_CLAIMS", "TABLE_FILES", "VERDICT_WORDS", "REPORT_FILE",
           "notebook_entries"]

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

#: where the tables of the claims live (notebook, file stem); the per-sign table is ``<stem>_per_sign.csv``
TABLE_FILES = {"table1": ("06_main_table", "table1"), "table2": ("07_ablation_body_prior", "table2"),
               "table3": ("08_ablation_hand_prior", "table3"), "tableS3": ("08_ablation_hand_prior", "tableS3")}
PER_SIGN_SUFFIX = "_per_sign"

#: the report's words for the verdicts (None: the claim could not be checked)
VERDICT_WORDS = {"holds": "**holds**", "does not hold": "**does not hold**", "within noise": "**within noise**",
                 None: "undecided"}

_INTERVAL_CELL = re.compile(r"^\s*(-?[0-9.]+(?:e-?\d+)?)\s*\[\s*(-?[0-9.]+(?:e-?\d+)?)\s*,\s*(-?[0-9.]+(?:e-?\d+)?)\s*\]\s*$")


# --------------------------------------------------------------------------------- orderings
def parse_interval(text) -> tuple[float, float, float] | None:
    """``"mean [lo, hi]"`` (a kit cell of :func:`~dexavatar.experiments.tables.beside_paper`) ->
    ``(mean, lo, hi)``; None for anything else."""
    m = _INTERVAL_CELL.match(str(text))
    return tuple(float(g) for g in m.groups()) if m else None


def _cell_mean(v):
    if isinstance(v, str):
        got = parse_interval(v)
        if got is not None:
            return got[0]
        try:
            return float(v)
        except ValueError:
            return math.nan if v.strip() in ("", "-", "nan") else v
    return v


def read_kit_table(path) -> pd.DataFrame | None:
    """The kit's rows of a table CSV (rows whose ``source`` is not ``paper``), indexed by method;
    cells ``"mean [lo, hi]"`` are read as their mean (the intervals come from the per-sign table)."""
    path = Path(path)
    if not path.is_file():
        return None
    df = pd.read_csv(path)
    if "source" in df:
        df = df[df["source"].astype(str) != "paper"]
    if "method" in df:
        df = df.set_index("method")
    for c in df.columns:
        if c != "source" and not pd.api.types.is_numeric_dtype(df[c]):
            df[c] = pd.to_numeric(df[c].map(_cell_mean), errors="coerce")
    return df


def read_per_sign(path) -> pd.DataFrame | None:
    """A per-sign table (:func:`~dexavatar.experiments.tables.per_sign_table`) from its CSV, or
    None when there is none (results written before the intervals)."""
    path = Path(path)
    if not path.is_file():
        return None
    df = pd.read_csv(path, dtype={"sign": str, "method": str})
    return df if {"method", "sign"} <= set(df.columns) else None


def _fmt(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{float(v):.2f}"


def _value(df, row, col):
    try:
        v = float(df.loc[row, col])
    except (KeyError, TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _method_signs(per_sign: pd.DataFrame, method: str) -> pd.DataFrame | None:
    d = per_sign[per_sign["method"].astype(str) == str(method)]
    return d.set_index(d["sign"].astype(str)) if len(d) else None


def _pooled(d: pd.DataFrame, region: str) -> float | None:
    if region not in d or f"n_{region}" not in d:
        return None
    m, n = d[region].to_numpy(float), d[f"n_{region}"].to_numpy(float)
    ok = (n > 0) & pd.notna(m)
    return float((m[ok] * n[ok]).sum() / n[ok].sum()) if n[ok].sum() > 0 else None


def _combine(verdicts) -> str | None:
    """One verdict from several (``a`` lowest of several methods, on every region...): **holds**
    when all hold, **does not hold** when any does not, else **within noise**; None when none was decided."""
    got = [v for v in verdicts if v is not None]
    if not got:
        return None
    if all(v == "holds" for v in got):
        return "holds"
    if any(v == "does not hold" for v in got):
        return "does not hold"
    return "within noise"


def _comparisons(cid: str, tables: dict) -> list[tuple]:
    """The pairwise comparisons of a claim: ``(region, table a, row a, name a, table b, row b,
    name b)``, each claiming that ``a`` is lower than ``b``."""
    def rows(key):
        return [str(i) for i in tables[key].index]

    if cid == "table1_dexavatar_best":
        me = "DexAvatar"
        return [("UBody(-F)", "table1", me, me, "table1", o, o) for o in rows("table1") if o != me]
    if cid == "table2_bpf_better":
        t = tables["table2"]
        return [(c, "table2", "BP_f", "BP_f", "table2", "BP_u", "BP_u")
                for c in ("FBody", "UBody", "UBody(-H)", "UBody(-F)") if c in t]
    if cid == "table3_hpfbio_best":
        me, others = "HP_f+bio", [o for o in rows("table3") if o in ("HP_u", "HP_f")]
        return [(c, "table3", me, me, "table3", o, o) for c in ("UBody(-F)", "LHand") for o in others]
    if cid == "signbposer_better_than_vposer":
        both = [r for r in ("HP_u", "HP_f", "HP_f+bio") if r in rows("table3") and r in rows("tableS3")]
        return [("UBody(-F)", "table3", r, f"{r} SignBPoser", "tableS3", r, "VPoser") for r in both]
    raise KeyError(cid)


def _means_only(comps, tables) -> tuple[list, list]:
    verdicts, details = [], []
    for region, ta, ra, na, tb, rb, nb in comps:
        x, y = _value(tables[ta], ra, region), _value(tables[tb], rb, region)
        if x is None or y is None:
            verdicts.append(None)
            details.append(f"{region}: {na} {_fmt(x)} vs {nb} {_fmt(y)}")
            continue
        verdicts.append("holds" if x < y else "does not hold")
        details.append(f"{region}: {na} {_fmt(x)} vs {nb} {_fmt(y)}")
    return verdicts, details


def _seeds_of(d: pd.DataFrame) -> int:
    return int(d["seed"].nunique()) if "seed" in d else 1


def _paired(comps, per_sign) -> tuple[list, list, int]:
    verdicts, details, signs = [], [], 0
    for region, ta, ra, na, tb, rb, nb in comps:
        a, b = _method_signs(per_sign[ta], ra), _method_signs(per_sign[tb], rb)
        if a is None or b is None:
            verdicts.append(None)
            details.append(f"{region}: {na} vs {nb}: no per-sign rows")
            continue
        ka, kb = _seeds_of(a), _seeds_of(b)
        if max(ka, kb) > 1:  # seeds, then signs: the same seeds and signs for both (raises on different signs)
            d, lo, hi = paired_seed_region_difference(a.reset_index(drop=True), b.reset_index(drop=True), region)
            seeds = f" over {max(ka, kb)} seeds and the signs"
        else:
            d, lo, hi = paired_region_difference(a, b, region)  # raises on different signs
            seeds = ""
        signs = max(signs, a["sign"].nunique() if "sign" in a else len(a))
        v = verdict(lo, hi, "lower")
        verdicts.append(v)
        details.append(f"{region}: {na} {_fmt(_pooled(a, region))} vs {nb} {_fmt(_pooled(b, region))}, "
                       f"difference {d:+.2f} [{lo:+.2f}, {hi:+.2f}] mm{seeds} ({v or 'n/a'})")
    return verdicts, details, signs


def check_orderings(tables: dict, per_sign: dict | None = None) -> list[dict]:
    """Each of :data:`ORDERING_CLAIMS` against the kit tables ``{"table1": df, "table2": df,
    "table3": df, "tableS3": df}`` (index = method, region columns in mm; a missing table leaves
    that claim undecided).

    Every claim is a set of comparisons "``a`` is lower than ``b``" (``X`` lowest of the methods:
    ``X`` against each other method; "on every region": one per region). With the per-sign tables
    of the claim's tables in ``per_sign`` (``{"table1": long df, ...}``,
    :func:`~dexavatar.experiments.tables.per_sign_table`) each comparison is decided from the
    paired bootstrap of the difference ``a - b`` over the signs (the same signs under both
    methods; :func:`~dexavatar.evaluation.bootstrap.paired_region_difference`): **holds** when
    its 95 % interval lies below 0, **does not hold** when above, **within noise** when it
    contains 0. The claim holds when all its comparisons hold, does not hold when any does not,
    and is within noise otherwise. Without per-sign tables (older results) the means alone
    decide (holds / does not hold) and the detail says "means only, no interval".

    Returns ``[{"id", "claim", "verdict": "holds" / "does not hold" / "within noise" / None,
    "holds": True / False / None (None also for within noise), "intervals": bool, "detail"}]``."""
    per_sign = per_sign or {}
    out = []

    def add(cid, text, v, details, intervals):
        out.append({"id": cid, "claim": text, "verdict": v, "holds": {"holds": True, "does not hold": False}.get(v),
                    "intervals": intervals, "detail": "; ".join(details)})

    for cid, text, needs in ORDERING_CLAIMS:
        if any(tables.get(n) is None for n in needs):
            add(cid, text, None, [f"not run: needs {', '.join(needs)}"], False)
            continue
        comps = _comparisons(cid, tables)
        if not comps:
            add(cid, text, None, ["no matching rows or columns"], False)
            continue
        lacking = [n for n in needs if per_sign.get(n) is None]
        why = f"no per-sign table for {', '.join(lacking)}" if lacking else ""
        if not lacking:
            try:
                verdicts, details, n = _paired(comps, per_sign)
            except ValueError as exc:
                why = str(exc)
            else:
                add(cid, text, _combine(verdicts), [f"paired over {n} signs, 95 % intervals"] + details, True)
                continue
        verdicts, details = _means_only(comps, tables)
        add(cid, text, _combine(verdicts), [f"means only, no interval ({why})"] + details, False)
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


    names = {n for n in discover_notebooks() if _notebook_number(n) is not None}
    if root.is_dir():
        names |= {p.name for p in root.iterdir() if p.is_dir() and _notebook_number(p.name) is not None}
    names = sorted((n for n in names if _notebook_number(n) <= 11), key=lambda n: (_notebook_number(n), n))
    return [(n, (root / n).is_dir() and any((root / n / f).is_file() for f in ("metrics.json", "provenance.json")))
            for n in names]


def _duration(s: float | None) -> str:
    if s is None:
        return "n/a"

    return fmt_duration(float(s))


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

    root = Path(results_root) if results_root is not None else paths.results_root()
    root = root.expanduser().resolve()
    root.mkdir(parents=True, exist_ok=True)
    summary = _read_json(root / "reproduce_summary.json")
    entries = notebook_entries(root)
    info = _notebook_info(root, entries, summary)
    kinds = {n: _data_kind(v["data"]) for n, v in info.items()}
    lines = _report_header(root, profile, summary, info, kinds)
    lines += _overview_lines(entries, info, kinds, summary)
    lines += _ordering_lines(root, kinds)
    # checks that must pass for the tables to be trusted
    decision = check_hand_decision({n: v["metrics"] for n, v in info.items()})
    if decision:
        lines += ["## Checks", ""] + [c["line"] for c in decision] + [""]
    for name, has in entries:
        lines += _notebook_lines(root, name, info.get(name) if has else None, kinds.get(name))
    path = root / REPORT_FILE
    path.write_text("\n".join(lines).rstrip() + "\n", encoding="utf-8")
    return path


def _notebook_info(root: Path, entries: list, summary: dict) -> dict:
    """Per notebook with results: its ``metrics``, ``prov`` (provenance), ``status``,
    ``duration``, ``data``, body ``model`` and ``profile``, from its folder and the reproduce summary."""
    summary_runs = {r.get("name"): r for r in summary.get("runs", []) if isinstance(r, dict)}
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
    return info


def _report_header(root: Path, profile: str | None, summary: dict, info: dict, kinds: dict) -> list[str]:
    """The title and the run's facts (date, commit, branch, profile, body model, results folder),
    and the note on embedded synthetic data where a table ran on it."""
    git = git_info()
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
    where = portable(root)  # outside the repository and the home folder: no machine path in the report
    lines.append(f"- results: `{where}`" if not Path(where).is_absolute() else
                 f"- results: the folder of this report (`{root.name}`)")
    lines.append("")
    if any(k == "embedded synthetic" for k in kinds.values()):
        lines += ["> Tables marked *embedded synthetic* ran on the kit's synthetic stand-in data, not on the "
                  "paper's data: their numbers show the pipeline works and how methods order; they are **not** "
                  "comparable to the paper's values printed beside them.", ""]
    return lines


def _overview_lines(entries: list, info: dict, kinds: dict, summary: dict) -> list[str]:
    """The table of notebooks (status, wall time, data) and the total wall time."""
    lines = ["## Notebooks", "", "| notebook | status | wall time | data |", "|---|---|---:|---|"]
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
    return lines


def _ordering_lines(root: Path, kinds: dict) -> list[str]:
    """The section on which of the paper's orderings hold: how verdicts are reached, one line a claim."""
    tables, per_sign = {}, {}
    for key, (nb, stem) in TABLE_FILES.items():
        tables[key] = read_kit_table(root / nb / "tables" / f"{stem}.csv")
        per_sign[key] = read_per_sign(root / nb / "tables" / f"{stem}{PER_SIGN_SUFFIX}.csv")
    lines = ["## Which of the paper's orderings hold here", ""]
    data_note = {k: kinds.get(TABLE_FILES[k][0]) for k in tables if tables[k] is not None}
    if data_note:
        lines += ["Computed from the kit's rows of the tables below (" +
                  ", ".join(f"{k}: {d}" for k, d in data_note.items()) + ").", ""]
    lines += [f"Intervals (every kit cell `mean [lo, hi]`, the error bars of the figures): {INTERVAL_METHOD}; "
              "signs are the unit, frames within a sign are not independent. A verdict comes from the interval of "
              "the paired difference (the same signs under both methods): **holds** when it lies on the claimed "
              "side of 0, **does not hold** when on the other side, **within noise** when it contains 0; a claim "
              "over several methods or regions holds when every comparison holds, does not hold when any does not.",
              ""]
    seeded = [k for k, d in per_sign.items() if d is not None and "seed" in d and d["seed"].nunique() > 1]
    if seeded:
        lines += [f"Rows whose prior was trained with several seeds ({', '.join(seeded)}; the seed spread tables "
                  f"below): {SEED_INTERVAL_METHOD}; their verdicts pair the same seeds and signs.", ""]
    for c in check_orderings(tables, per_sign):
        lines.append(f"- {c['claim']}: {VERDICT_WORDS[c['verdict']]} ({c['detail']})")
    lines.append("")
    return lines


def _notebook_lines(root: Path, name: str, v: dict | None, kind: str | None) -> list[str]:
    """A notebook's section: status, error, data, its tables inlined, its figures (``v`` its
    :func:`_notebook_info` entry, None without results)."""
    lines = [f"## {name}", ""]
    if v is None:
        return lines + [f"_No results: `{name}` has not been run (no `{name}/metrics.json`)._", ""]
    lines.append(f"- status: {v['status']}, wall time {_duration(v['duration'])}")
    if v["prov"].get("error"):
        lines.append(f"- error: `{_md_cell(v['prov']['error'])}`")
    lines.append(f"- data: {kind}" + (f" ({_md_cell(v['data'])})" if isinstance(v["data"], str) else ""))
    lines.append("")
    folder = root / name
    for md in sorted((folder / "tables").glob("*.md")):
        if not md.stem.endswith(PER_SIGN_SUFFIX):
            lines += [f"**{md.stem}**", "", md.read_text(encoding="utf-8").rstrip(), ""]
    per_sign_files = sorted((folder / "tables").glob(f"*{PER_SIGN_SUFFIX}.csv"))
    if per_sign_files:  # long (a row per method and sign): linked, not inlined
        lines += ["Per-sign errors (what the intervals resample): "
                  + ", ".join(f"[{f.stem}]({f.relative_to(root).as_posix()})" for f in per_sign_files), ""]
    return lines + _figure_lines(root, name, sorted((folder / "figures").glob("*.png")))


def _figure_lines(root: Path, name: str, figs: list[Path]) -> list[str]:
    """A notebook's figures: the first :data:`MAX_FIGURES` small enough shown, the other committed
    ones linked, the ones git ignores named (never linked)."""
    lines: list[str] = []
    uncommitted = git_ignored(figs)
    linkable = [f for f in figs if f.resolve() not in uncommitted]
    shown = [f for f in linkable if f.stat().st_size <= MAX_FIGURE_BYTES][:MAX_FIGURES]
    for f in shown:
        rel = f.relative_to(root).as_posix()
        lines += [f"![{name}: {f.stem}]({rel})", ""]
    rest = [f for f in figs if f not in shown]
    kept = [f for f in rest if f.resolve() not in uncommitted]
    if kept:
        lines += ["Other figures: " + ", ".join(f"[{f.stem}]({f.relative_to(root).as_posix()})" for f in kept), ""]
    if uncommitted:
        lines += ["Not committed (git ignores them: too large to keep; written by the run): "
                  + ", ".join(f"`{f.relative_to(root).as_posix()}`" for f in rest if f not in kept), ""]
    return lines
