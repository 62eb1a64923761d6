"""`dexavatar reproduce --check`: committed tables vs a fresh run, cell by cell, timing aside."""
from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from dexavatar import cli
from dexavatar.experiments import check
from dexavatar.experiments.check import compare_results, is_timing, reference_results

TABLE = "method,UBody(-F),LHand,s_per_frame\ninit-only,48.8,12.5,0.01\nDexAvatar,39.8,7.0,0.5\n"
METRICS = {"table1": {"DexAvatar": {"UBody(-F)": 39.8}}, "train_seconds": 12.0, "frames_per_sign": [8, 8]}


def _write(root, table=TABLE, metrics=METRICS):
    (root / "06_main_table" / "tables").mkdir(parents=True, exist_ok=True)
    (root / "06_main_table" / "tables" / "table1.csv").write_text(table)
    (root / "06_main_table" / "metrics.json").write_text(json.dumps(metrics))


@pytest.mark.parametrize("name,timing", [
    ("seconds", True), ("train_seconds", True), ("samples_per_s", True), ("s_per_frame", True),
    ("duration_s", True), ("start_time", True), ("UBody(-F)", False), ("frames_per_sign", False),
    ("per_frame_error", False), ("signs", False), ("validated", False),
])
def test_is_timing(name, timing):
    assert is_timing(name) is timing


def test_identical_results_have_no_difference(tmp_path):
    _write(tmp_path)
    ref = reference_results(tmp_path)  # not a git work tree: read from disk
    assert set(ref) == {"06_main_table/tables/table1.csv", "06_main_table/metrics.json"}
    assert compare_results(ref, tmp_path) == []


def test_a_changed_cell_is_named_and_timing_is_ignored(tmp_path):
    _write(tmp_path)
    ref = reference_results(tmp_path)
    _write(tmp_path, TABLE.replace("39.8,7.0,0.5", "39.9,7.0,0.9"),
           {**METRICS, "train_seconds": 99.0, "frames_per_sign": [8, 7]})
    diffs = compare_results(ref, tmp_path)
    where = sorted(d.where for d in diffs)
    assert where == ["frames_per_sign[1]", "row 2 (DexAvatar), column UBody(-F)"], where
    cell = next(d for d in diffs if "column" in d.where)
    assert (cell.committed, cell.fresh) == ("39.8", "39.9")


def test_missing_rows_files_and_keys_are_differences(tmp_path):
    _write(tmp_path)
    ref = reference_results(tmp_path)
    _write(tmp_path, "method,UBody(-F),LHand,s_per_frame\ninit-only,48.8,12.5,0.01\n", {"table1": {}})
    (tmp_path / "07_x" / "tables").mkdir(parents=True)
    ref["07_x/tables/t.csv"] = "a\n1\n"
    diffs = compare_results(ref, tmp_path)
    files = {(d.file, d.where) for d in diffs}
    assert ("07_x/tables/t.csv", "file") in files
    assert any(d.where.startswith("row 2") and d.fresh is None for d in diffs)
    assert any(d.where == "table1.DexAvatar.UBody(-F)" and d.fresh is None for d in diffs)
    text = check.format_differences(diffs, len(ref))
    assert text.strip().endswith("(timing columns aside)") and f"check: {len(diffs)} differing" in text


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_reference_comes_from_the_commit_not_the_disk(tmp_path):
    def git(*a):
        subprocess.run(["git", *a], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    git("config", "user.email", "t@example.org")
    git("config", "user.name", "t")
    _write(tmp_path)
    git("add", ".")
    git("commit", "-q", "-m", "results")
    _write(tmp_path, TABLE.replace("48.8", "50.0"))  # an earlier, uncommitted run
    ref = reference_results(tmp_path)
    assert "48.8" in ref["06_main_table/tables/table1.csv"]
    assert len(compare_results(ref, tmp_path)) == 1


def test_cli_check_reports_and_fails_on_a_difference(tmp_path, monkeypatch, capsys):
    from dexavatar.experiments import reproduction as reproduce_mod
    from dexavatar.experiments import runner

    _write(tmp_path)
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))

    def fake_reproduce(names=None, **kw):  # the "fresh run": one cell moves
        _write(tmp_path, TABLE.replace("12.5", "12.6"))
        return [runner.RunRecord("06_main_table", "ok", 1.0, tmp_path / "06_main_table")]

    monkeypatch.setattr(reproduce_mod, "reproduce", fake_reproduce)
    assert cli.main(["reproduce", "--check", "--no-progress"]) == 1
    out = capsys.readouterr().out
    assert "row 1 (init-only), column LHand: committed '12.5', fresh '12.6'" in out
    assert "check: 1 differing cells" in out
    assert (tmp_path / "reproduce_check.txt").is_file()

    monkeypatch.setattr(reproduce_mod, "reproduce", lambda names=None, **kw: [
        runner.RunRecord("06_main_table", "ok", 1.0, tmp_path / "06_main_table")])
    _write(tmp_path)
    assert cli.main(["reproduce", "--check", "--no-progress"]) == 0
    assert "check: 0 differing cells" in capsys.readouterr().out


def test_interval_cells_compare_as_one_cell_and_timing_stays_aside(tmp_path):
    """The kit's ``mean [lo, hi]`` cells (quoted in the CSV: they hold a comma), the numeric
    interval columns of the all-regions table and the interval metrics are compared like any
    other cell; the time per frame is not."""
    import pandas as pd

    from dexavatar.experiments.record import save_table
    from dexavatar.experiments.tables import beside_paper, interval_metrics

    kit = pd.DataFrame({"UBody(-F)": [48.8, 39.8], "UBody(-F) lo": [45.0, 36.1], "UBody(-F) hi": [52.5, 43.2],
                        "s_per_frame": [0.01, 0.5]}, index=["init-only", "DexAvatar"])
    out = tmp_path / "06_main_table"

    def write(k):
        save_table(beside_paper(k, "table1"), out, "table1")
        save_table(k, out, "table1_kit_all_regions", index=True)
        (out / "metrics.json").write_text(json.dumps({"table1_intervals": interval_metrics(k)}))

    write(kit)
    assert '"39.80 [36.10, 43.20]"' in (out / "tables" / "table1.csv").read_text()
    ref = reference_results(tmp_path)
    assert len(ref) == 3 and compare_results(ref, tmp_path) == []
    write(kit.assign(s_per_frame=[0.02, 0.9]))                       # only the timing moved
    assert compare_results(ref, tmp_path) == []
    moved = kit.copy()
    moved.loc["DexAvatar", "UBody(-F) hi"] = 43.4                      # one interval bound moved
    write(moved)
    where = sorted((d.file, d.where) for d in compare_results(ref, tmp_path))
    assert where == [("06_main_table/metrics.json", "table1_intervals.rows.DexAvatar.UBody(-F).hi"),
                     ("06_main_table/tables/table1.csv", "row 11 (DexAvatar), column UBody(-F)"),
                     ("06_main_table/tables/table1_kit_all_regions.csv", "row 2 (DexAvatar), column UBody(-F) hi")], where
    cell = next(d for d in compare_results(ref, tmp_path) if d.file.endswith("table1.csv"))
    assert (cell.committed, cell.fresh) == ("39.80 [36.10, 43.20]", "39.80 [36.10, 43.40]")


def test_paths_inside_a_staging_folder_name_the_final_folder():
    """A metric recorded during a run points into the run's random staging folder; what is
    committed (and compared by --check) names the folder the run is swapped into."""
    from dexavatar import paths
    from dexavatar.experiments.record import portable

    staged = paths.REPO_ROOT / "results" / ".01_body_filtering.staging-4amm7pa7" / "filtered_corpus"
    assert portable(str(staged)) == "results/01_body_filtering/filtered_corpus"
    assert portable({"a": [str(staged)]}) == {"a": ["results/01_body_filtering/filtered_corpus"]}
    assert portable("/data/.hidden/x") == "/data/.hidden/x"  # other dot-folders are left alone


def test_fit_cache_bookkeeping_is_not_a_result(tmp_path):
    # whether a fit came from the cache depends on which notebooks ran first (``--only``), not on the code
    ref, new = tmp_path / "ref", tmp_path / "new"
    _write(ref, metrics={**METRICS, "reused": {"DexAvatar": True}})
    _write(new, metrics={**METRICS, "reused": {"DexAvatar": False}})
    assert compare_results(reference_results(ref), new) == []
