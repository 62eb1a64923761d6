"""The experiment runner, parameter files and result recording (tiny notebooks built in tmp_path)."""
from __future__ import annotations

import io
import json
import math
import sys
from pathlib import Path

import nbformat
import pytest

from dexavatar import paths
from dexavatar.experiments.params import check_params, load_params, notebook_parameters, parse_value
from dexavatar.experiments.record import load_metrics, portable, record_metrics, save_figure, save_table, to_jsonable
from dexavatar.experiments.reproduction import reproduce
from dexavatar.experiments.runner import (
    RunRecord,
    UnknownNotebookError,
    discover_notebooks,
    resolve_notebook,
    run_notebook,
)

PARAMS_CELL = '''\
x: int = 1  # the input value
scale: float = 1.0  # multiplies x
opts: dict = {"mode": "a", "n": 2}  # a mapping parameter
results_dir: str = "results/tiny"  # where outputs go
'''

RECORD_CELL = '''\
import os, sys
from dexavatar.experiments.record import record_metrics
record_metrics(results_dir, value=x * 2, scaled=x * scale, mode=opts["mode"], n=opts["n"],
               exe=sys.executable, cwd=os.getcwd())
'''


def make_notebook(path: Path, body: list[str], params: str = PARAMS_CELL, kernelspec: bool = True) -> Path:
    nb = nbformat.v4.new_notebook()
    if kernelspec:
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nb.metadata["language_info"] = {"name": "python"}
    cell = nbformat.v4.new_code_cell(params)
    cell.metadata["tags"] = ["parameters"]
    nb.cells = [nbformat.v4.new_markdown_cell("# tiny"), cell] + [nbformat.v4.new_code_cell(src) for src in body]
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, str(path))
    return path


@pytest.fixture()
def nb_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "notebooks"
    make_notebook(folder / "00_bad.ipynb", ['raise ValueError("boom: x was %d" % x)', RECORD_CELL])
    make_notebook(folder / "01_good.ipynb", [RECORD_CELL])
    return folder


# -- parameter files (no execution) ------------------------------------------------------------


def test_load_params_profiles(tmp_path: Path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "x: 3\nscale: 1e-3\nopts: {mode: b, n: 5}\n"
        "profiles:\n  quick: {x: 1, opts: {n: 1}}\n  full: {x: 100}\n"
    )
    assert load_params(f) == {"x": 3, "scale": 0.001, "opts": {"mode": "b", "n": 5}}
    assert load_params(f, profile="quick") == {"x": 1, "scale": 0.001, "opts": {"mode": "b", "n": 1}}
    assert load_params(f, profile="full")["x"] == 100
    with pytest.raises(ValueError, match="no profile 'fast'.*quick, full"):
        load_params(f, profile="fast")

    plain = tmp_path / "plain.yaml"
    plain.write_text("x: 2\n")
    assert load_params(plain, profile="quick") == {"x": 2}  # no profiles section: base keys
    with pytest.raises(ValueError, match="unknown profile 'qiuck'"):
        load_params(plain, profile="qiuck")

    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_params(tmp_path / "missing.yaml")
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match=r"list\.yaml.*mapping"):
        load_params(bad)
    broken = tmp_path / "broken.yaml"
    broken.write_text("x: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_params(broken)
    bad_profiles = tmp_path / "bp.yaml"
    bad_profiles.write_text("x: 1\nprofiles: [quick]\n")
    with pytest.raises(ValueError, match="profiles"):
        load_params(bad_profiles, profile="quick")


def test_parse_value():
    assert parse_value("3") == 3 and isinstance(parse_value("3"), int)
    assert parse_value("0.5") == 0.5
    assert parse_value("1e-3") == 0.001
    assert parse_value("true") is True
    assert parse_value("[1, 2]") == [1, 2]
    assert parse_value("null") is None
    assert parse_value("hello") == "hello"
    assert parse_value("a: [") == "a: ["  # not YAML: kept as text


def test_notebook_parameters_and_check(tmp_path: Path):
    nb = make_notebook(tmp_path / "n.ipynb", ["pass"])
    params = notebook_parameters(nb)
    assert list(params) == ["x", "scale", "opts", "results_dir"]
    assert params["x"] == ("int", 1, "the input value")
    assert params["opts"].default == {"mode": "a", "n": 2}
    assert params["results_dir"].type == "str"

    check_params({"x": 2, "scale": 3.0}, nb)  # fine
    with pytest.raises(ValueError) as err:
        check_params({"x": 2, "sacle": 3.0}, nb)
    msg = str(err.value)
    assert "'sacle'" in msg and "x, scale, opts, results_dir" in msg

    # A notebook without kernelspec metadata can still be inspected.
    bare = make_notebook(tmp_path / "bare.ipynb", ["pass"], kernelspec=False)
    assert list(notebook_parameters(bare)) == ["x", "scale", "opts", "results_dir"]


def test_discover_and_resolve(tmp_path: Path):
    folder = tmp_path / "nbs"
    for name in ("10_last", "02_mid", "00_first"):
        make_notebook(folder / f"{name}.ipynb", ["pass"])
    assert discover_notebooks(folder) == ["00_first", "02_mid", "10_last"]
    assert resolve_notebook("02", folder)[0] == "02_mid"
    assert resolve_notebook("10_last.ipynb", folder)[1] == folder / "10_last.ipynb"
    with pytest.raises(UnknownNotebookError) as err:
        resolve_notebook("99_nope", folder)
    assert "00_first, 02_mid, 10_last" in str(err.value)


def test_unknown_parameter_raises_before_running(tmp_path: Path, nb_dir: Path):
    with pytest.raises(ValueError, match="'y'.*valid parameters: x, scale, opts, results_dir"):
        run_notebook("01_good", overrides={"y": 1}, results_root=tmp_path / "res", notebooks_dir=nb_dir)
    typo = tmp_path / "typo.yaml"
    typo.write_text("x: 1\nscael: 2.0\n")
    with pytest.raises(ValueError, match=r"'scael' \(from .*typo\.yaml\)"):
        run_notebook("01_good", params_file=typo, results_root=tmp_path / "res", notebooks_dir=nb_dir)
    with pytest.raises(FileNotFoundError, match="nothere.yaml"):
        run_notebook("01_good", params_file=tmp_path / "nothere.yaml", results_root=tmp_path / "res",
                     notebooks_dir=nb_dir)  # fmt: skip
    assert not (tmp_path / "res" / "01_good").exists()


# -- recording (no execution) ------------------------------------------------------------------


def test_record_metrics_json_safe(tmp_path: Path):
    np = pytest.importorskip("numpy")
    torch = pytest.importorskip("torch")
    out = record_metrics(tmp_path, a=np.float32(1.5), b=np.arange(3), c=torch.tensor(2.0), d=float("nan"))
    assert out == {"a": 1.5, "b": [0, 1, 2], "c": 2.0, "d": None}
    out = record_metrics(tmp_path, {"e": torch.ones(2, dtype=torch.int64), "a": np.int64(7)}, f=np.inf)
    assert out == {"a": 7, "b": [0, 1, 2], "c": 2.0, "d": None, "e": [1, 1], "f": None}
    text = (tmp_path / "metrics.json").read_text()
    assert "NaN" not in text and json.loads(text) == out == load_metrics(tmp_path)
    assert to_jsonable({"p": Path("/x"), "t": (1, np.bool_(True))}) == {"p": "/x", "t": [1, True]}


def test_save_figure_and_table(tmp_path: Path):
    pd = pytest.importorskip("pandas")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    png = save_figure(fig, tmp_path, "curve", close=True)
    assert png == tmp_path / "figures" / "curve.png" and png.read_bytes()[:4] == b"\x89PNG"

    df = pd.DataFrame({"method": ["ours", "base|line"], "mpjpe": [12.3456789, math.nan], "n": [1, 2]})
    csv, md = save_table(df, tmp_path, "errors")
    assert pd.read_csv(csv)["mpjpe"].iloc[0] == pytest.approx(12.3456789)
    lines = md.read_text().splitlines()
    assert lines[0].split("|")[1].strip() == "method" and len(lines) == 4
    assert "12.35" in lines[2] and "base\\|line" in lines[3]


# -- execution (3 notebook runs in all) --------------------------------------------------------


def test_run_notebook_ok(tmp_path: Path, nb_dir: Path, monkeypatch: pytest.MonkeyPatch):
    # A `python3` kernelspec that names another interpreter must not be used: the kernel has to
    # run on this interpreter (jupyter_client only rewrites a bare `python`).
    spec_dir = tmp_path / "jupyter" / "kernels" / "python3"
    spec_dir.mkdir(parents=True)
    bogus = str(tmp_path / "elsewhere" / "python3.11")
    (spec_dir / "kernel.json").write_text(json.dumps(
        {"argv": [bogus, "-m", "ipykernel_launcher", "-f", "{connection_file}"], "display_name": "x", "language": "python"}
    ))  # fmt: skip
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    from jupyter_client.kernelspec import KernelSpecManager

    assert KernelSpecManager().get_kernel_spec("python3").argv[0] == bogus  # the trap is set

    params = tmp_path / "01_good.yaml"
    params.write_text("x: 4\nscale: 0.5\nprofiles:\n  quick: {x: 10}\n")
    results = tmp_path / "res"
    stale = results / "01_good" / "metrics.json"
    stale.parent.mkdir(parents=True)
    stale.write_text('{"old": 1}')

    rec = run_notebook("01_good", params_file=params, overrides={"opts.n": 9}, profile="quick",
                       results_root=results, notebooks_dir=nb_dir, progress=False)  # fmt: skip
    assert isinstance(rec, RunRecord) and rec.status == "ok" and rec.error is None, rec.error
    out = results / "01_good"
    assert rec.results_dir == out
    # profile (x=10) over the file (x=4), dotted override merged into the notebook's default mapping
    assert rec.metrics == {"value": 20, "scaled": 5.0, "mode": "a", "n": 9,
                           "exe": portable(sys.executable), "cwd": portable(str(paths.REPO_ROOT))}  # fmt: skip
    assert json.loads((out / "metrics.json").read_text()) == rec.metrics  # stale metrics were dropped

    executed = nbformat.read(str(out / "01_good.ipynb"), as_version=4)
    injected = [c for c in executed.cells if "injected-parameters" in c.metadata.get("tags", [])]
    assert injected and f"results_dir = {str(out)!r}" in injected[0].source.replace('"', "'")
    html = (out / "01_good.html").read_text()
    assert "<html" in html and "record_metrics" in html

    prov = json.loads((out / "provenance.json").read_text())
    for key in ("git", "parameters", "params_file", "profile", "seed", "python_version", "platform",
                "packages", "start_time", "duration_s", "status", "error"):  # fmt: skip
        assert key in prov, key
    assert prov["status"] == "ok" and prov["error"] is None and prov["profile"] == "quick"
    assert prov["parameters"] == {"x": 10, "scale": 0.5, "opts": {"mode": "a", "n": 9}, "results_dir": str(out)}
    assert prov["params_file"] == str(params.resolve())
    assert {"commit", "dirty"} <= set(prov["git"])
    assert "papermill" in prov["packages"] and prov["duration_s"] > 0


def test_reproduce_continues_after_failure(tmp_path: Path, nb_dir: Path):
    params_dir = tmp_path / "params"
    params_dir.mkdir()
    (params_dir / "00_bad.yaml").write_text("x: 7\n")
    (params_dir / "01_good.yaml").write_text("x: 1\nprofiles:\n  quick: {x: 2}\n  full: {x: 50}\n")
    results = tmp_path / "res"
    stream = io.StringIO()
    records = reproduce(profile="quick", params_dir=params_dir, notebooks_dir=nb_dir, results_root=results,
                        progress=False, stream=stream)  # fmt: skip
    assert [(r.name, r.status) for r in records] == [("00_bad", "failed"), ("01_good", "ok")]
    bad, good = records
    assert bad.error == "ValueError: boom: x was 7" and bad.failed_cell == 3  # In [1] parameters, [2] injected, [3] the raise
    # a failed run's outputs go to NAME.failed/ (NAME/ keeps the last good run, here none)
    assert bad.executed_notebook == results / "00_bad.failed" / "00_bad.ipynb" and bad.executed_notebook.is_file()
    assert (results / "00_bad.failed" / "00_bad.html").is_file() and not (results / "00_bad").exists()
    prov = json.loads((results / "00_bad.failed" / "provenance.json").read_text())
    assert prov["status"] == "failed" and "boom" in prov["error"]
    assert good.metrics["value"] == 4

    printed = stream.getvalue()
    assert "2 notebooks: 1 ok, 1 failed" in printed and "ValueError: boom" in printed
    summary = json.loads((results / "reproduce_summary.json").read_text())
    assert (summary["n_ok"], summary["n_failed"]) == (1, 1)
    assert [r["status"] for r in summary["runs"]] == ["failed", "ok"]
    assert "1 ok, 1 failed" in (results / "reproduce_summary.md").read_text()

    # a partial rerun (--only) keeps the other notebook's row from the earlier run
    reproduce(["01_good"], profile="quick", params_dir=params_dir, notebooks_dir=nb_dir, results_root=results,
              progress=False, stream=io.StringIO())
    summary = json.loads((results / "reproduce_summary.json").read_text())
    assert [(r["name"], r["status"]) for r in summary["runs"]] == [("00_bad", "failed"), ("01_good", "ok")]
    assert summary["rerun"] == ["01_good"] and summary["runs"][1]["results_dir"] == "01_good"
    assert summary["runs"][0]["run_started"] != summary["runs"][1]["run_started"]
    assert "rerun here: 01_good" in (results / "reproduce_summary.md").read_text()


def test_kernel_threads_default_to_one_and_reject_nonsense(monkeypatch):
    from dexavatar.experiments.runner import kernel_threads

    monkeypatch.delenv("DEXAVATAR_THREADS", raising=False)
    assert kernel_threads() == 1
    monkeypatch.setenv("DEXAVATAR_THREADS", "3")
    assert kernel_threads() == 3
    monkeypatch.setenv("DEXAVATAR_THREADS", "many")
    with pytest.raises(ValueError, match="DEXAVATAR_THREADS"):
        kernel_threads()


def test_provenance_at_the_start_names_where_the_run_ends(tmp_path):
    """provenance.json as a run starts: running, its paths and results_dir where the folder ends
    (not the staging folder the notebook writes into), the kernel's threads recorded."""
    from dexavatar.experiments.runner import RESULTS_PARAM, _start_provenance

    stage, out, failed = tmp_path / ".stage", tmp_path / "05_fit", tmp_path / "05_fit.failed"
    prov = _start_provenance("05_fit", tmp_path / "05_fit.ipynb", stage, out, failed,
                             {"seed": 3, RESULTS_PARAM: str(stage)}, None, "tiny", {"n": 1}, "python3", 1)
    assert prov["status"] == "running" and prov["end_time"] is None and prov["torch_threads"] == 1
    assert prov["executed_notebook"] == str(out / "05_fit.ipynb") and prov["html"] == str(out / "05_fit.html")
    assert prov["results_dir"] == str(out) and prov["parameters"][RESULTS_PARAM] == str(out)
    assert prov["staged_in"] == str(stage) and prov["seed"] == 3 and prov["overrides"] == {"n": 1}
