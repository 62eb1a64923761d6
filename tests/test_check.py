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
    from dexavatar.experiments import runner

    _write(tmp_path)
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))

    def fake_reproduce(names=None, **kw):  # the "fresh run": one cell moves
        _write(tmp_path, TABLE.replace("12.5", "12.6"))
        return [runner.RunRecord("06_main_table", "ok", 1.0, tmp_path / "06_main_table")]

    monkeypatch.setattr(runner, "reproduce", fake_reproduce)
    assert cli.main(["reproduce", "--check", "--no-progress"]) == 1
    out = capsys.readouterr().out
    assert "row 1 (init-only), column LHand: committed '12.5', fresh '12.6'" in out
    assert "check: 1 differing cells" in out
    assert (tmp_path / "reproduce_check.txt").is_file()

    monkeypatch.setattr(runner, "reproduce", lambda names=None, **kw: [
        runner.RunRecord("06_main_table", "ok", 1.0, tmp_path / "06_main_table")])
    _write(tmp_path)
    assert cli.main(["reproduce", "--check", "--no-progress"]) == 0
    assert "check: 0 differing cells" in capsys.readouterr().out
