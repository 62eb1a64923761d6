"""The ``dexavatar`` command line (tiny notebooks in tmp_path; the real notebooks/ and results/ are untouched)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import nbformat
import pytest

from dexavatar import cli, paths

PARAMS_CELL = 'x: int = 1  # the input value\nresults_dir: str = "results/tiny"  # where outputs go\n'
RECORD_CELL = "from dexavatar.experiments.record import record_metrics\nrecord_metrics(results_dir, value=x * 2)\n"


def make_notebook(path: Path, body: list[str]) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    cell = nbformat.v4.new_code_cell(PARAMS_CELL)
    cell.metadata["tags"] = ["parameters"]
    nb.cells = [cell] + [nbformat.v4.new_code_cell(src) for src in body]
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, str(path))
    return path


@pytest.fixture()
def kit(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point paths' notebooks/, params/ and results/ at tmp_path."""
    make_notebook(tmp_path / "notebooks" / "00_good.ipynb", [RECORD_CELL])
    make_notebook(tmp_path / "notebooks" / "01_bad.ipynb", ['raise RuntimeError("cell exploded")'])
    (tmp_path / "params").mkdir()
    monkeypatch.setattr(paths, "notebooks_dir", lambda: tmp_path / "notebooks")
    monkeypatch.setattr(paths, "params_dir", lambda: tmp_path / "params")
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_parse_set_types():
    got = cli.parse_set(["a=3", "b=0.5", "c=true", "d=[1, 2]", "e=hello", "f=1e-3", "g.h=x=y", "i="])
    assert got == {"a": 3, "b": 0.5, "c": True, "d": [1, 2], "e": "hello", "f": 0.001, "g.h": "x=y", "i": None}
    assert type(got["a"]) is int
    with pytest.raises(cli.UsageError, match="key=value"):
        cli.parse_set(["novalue"])


def _one_error_line(err: str) -> str:
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


def test_run_unknown_name_lists_available(kit: Path, capsys: pytest.CaptureFixture):
    assert cli.main(["run", "99_nope"]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "99_nope" in line and "00_good, 01_bad" in line


def test_run_input_errors_exit_2(kit: Path, capsys: pytest.CaptureFixture):
    assert cli.main(["run", "00_good", "--set", "y=3"]) == 2
    assert "'y'" in _one_error_line(capsys.readouterr().err)
    assert cli.main(["run", "00_good", "--set", "x"]) == 2
    assert "key=value" in _one_error_line(capsys.readouterr().err)
    assert cli.main(["run", "00_good", "--params", "missing.yaml"]) == 2
    assert "missing.yaml" in _one_error_line(capsys.readouterr().err)
    (kit / "list.yaml").write_text("- 1\n")
    assert cli.main(["run", "00_good", "--params", "list.yaml"]) == 2
    assert "mapping" in _one_error_line(capsys.readouterr().err)
    (kit / "params" / "00_good.yaml").write_text("x: 1\nxx: 2\n")  # typo in the default file
    assert cli.main(["run", "00_good"]) == 2
    assert "'xx'" in _one_error_line(capsys.readouterr().err)
    assert cli.main(["reproduce", "--only", "nope"]) == 2
    assert "00_good, 01_bad" in _one_error_line(capsys.readouterr().err)
    assert cli.main(["run", "00_good", "--profile", "fast"]) == 2  # argparse choices
    assert not (kit / "results" / "00_good").exists()


def test_run_ok_with_set(kit: Path, capsys: pytest.CaptureFixture):
    assert cli.main(["run", "00", "--set", "x=3", "--no-progress"]) == 0
    metrics = json.loads((kit / "results" / "00_good" / "metrics.json").read_text())
    assert metrics == {"value": 6}  # x arrived as the int 3
    out = capsys.readouterr().out
    assert "ok: 00_good" in out and "value=6" in out


def test_run_failing_notebook_exit_1(kit: Path, capsys: pytest.CaptureFixture):
    assert cli.main(["run", "01_bad", "--no-progress"]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "RuntimeError: cell exploded" in line and "at In [3]" in line  # [1] parameters, [2] injected, [3] raise
    # the failed run's notebook is kept beside results/01_bad (which keeps the last good run)
    assert str(Path("results") / "01_bad.failed" / "01_bad.ipynb") in line
    assert (kit / "results" / "01_bad.failed" / "01_bad.ipynb").is_file()


def test_build_model_prints_path_last(kit: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture):
    calls = []

    def build_open_model(force: bool = False) -> Path:
        calls.append(force)
        print("building ...")
        return kit / "cache" / "SMPLX_OPEN.npz"

    fake = types.ModuleType("dexavatar.body_model.open_model")
    fake.build_open_model = build_open_model
    monkeypatch.setitem(sys.modules, "dexavatar.body_model.open_model", fake)
    assert cli.main(["build-model", "--force"]) == 0
    assert calls == [True]
    assert capsys.readouterr().out.splitlines()[-1] == str(kit / "cache" / "SMPLX_OPEN.npz")


def test_info(kit: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture):
    monkeypatch.setenv("DEXAVATAR_CACHE", str(kit / "cache"))
    monkeypatch.setitem(sys.modules, "dexavatar.render", None)  # rendering module missing is tolerated
    assert cli.main(["info"]) == 0
    out = capsys.readouterr().out
    assert str(kit / "cache") in out and str(kit / "results") in out
    assert "rendering" in out and "00_good, 01_bad" in out and "body model" in out


def test_python_m_dexavatar():
    done = subprocess.run([sys.executable, "-m", "dexavatar", "--help"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "reproduce" in done.stdout and "build-model" in done.stdout
    done = subprocess.run([sys.executable, "-m", "dexavatar", "run"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "Traceback" not in done.stderr


def test_counts_and_declared_ranges_are_checked_before_anything_runs(kit: Path, capsys: pytest.CaptureFixture):
    """Issue 31: --chunk-signs 0 / -1 were taken silently, and --set turntable_views=-3 passed
    the type check and failed 29 s later inside a cell. A parameter's comment may declare its
    range ([>= 1], [lo, hi], ...), checked with the types before a kernel starts."""
    for bad in ("0", "-1", "two"):
        assert cli.main(["fit", "synthetic:tiny", "--out", str(kit / "fits"), "--chunk-signs", bad]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert "--chunk-signs" in line and ">= 1" in line
    assert not (kit / "fits").exists()
    make_notebook(kit / "notebooks" / "02_ranged.ipynb", [RECORD_CELL])
    nb = nbformat.read(str(kit / "notebooks" / "02_ranged.ipynb"), as_version=4)
    nb.cells[0].source = ('x: int = 1  # the input value [1, ...]\nr: float = 0.5  # a share [0, 1]\n'
                          'g: float = 1.0  # a gain [> 0]\n'
                          'results_dir: str = "results/tiny"  # where outputs go\n')
    nbformat.write(nb, str(kit / "notebooks" / "02_ranged.ipynb"))
    for item, words in (("x=-3", "'x' (from --set) must be >= 1"), ("x=0", "must be >= 1"),
                        ("r=1.5", "'r' (from --set) must be <= 1"), ("r=-0.1", "must be >= 0"),
                        ("g=0", "'g' (from --set) must be > 0")):
        assert cli.main(["run", "02_ranged", "--set", item, "--no-progress"]) == 2
        line = _one_error_line(capsys.readouterr().err)
        assert words in line, line
    (kit / "params" / "02_ranged.yaml").write_text("x: 0\n")
    assert cli.main(["run", "02_ranged", "--no-progress"]) == 2
    assert "02_ranged.yaml) must be >= 1" in _one_error_line(capsys.readouterr().err)
    assert not (kit / "results" / "02_ranged").exists()  # refused before a kernel started
    (kit / "params" / "02_ranged.yaml").write_text("x: 1\n")
    assert cli.main(["run", "02_ranged", "--set", "x=2", "r=1", "g=0.1", "--no-progress"]) == 0


def test_shipped_notebooks_declare_their_count_ranges():
    from dexavatar.experiments.params import declared_range, notebook_parameters

    for name, key in (("00_body_model", "turntable_views"), ("05_fit_sign", "turntable_views"),
                      ("11_fit_your_video", "stride")):
        spec = notebook_parameters(paths.notebooks_dir() / f"{name}.ipynb")[key]
        (op, limit, text), = declared_range(spec.help)
        assert text == ">= 1" and not op(-3, limit) and op(spec.default, limit)


# ---------------------------------------------------------------- one clear line for every failure
def _only_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in err, err
    return lines[0]


def test_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    """Issue 31: a full disk in fit printed an OSError traceback (errno 28)."""
    import errno

    import numpy as np

    import dexavatar.staging as staging

    out = tmp_path / "fits"
    argv = ["fit", "synthetic:tiny", "--out", str(out), "--method", "init_only", "--signs", "E000_base_K",
            "--no-progress"]

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    for where, name in ((np, "savez_compressed"), (staging, "atomic_write")):  # a sign's params, the run's marker
        with monkeypatch.context() as mp:
            mp.setattr(where, name, full)
            assert cli.main(argv) == 1
        line = _only_line(capsys.readouterr().err)
        assert "no space left on the device" in line and "fits" in line and "free some space" in line
        assert not out.exists() and [p.name for p in tmp_path.iterdir()] == [".fits.lock"]
    with monkeypatch.context() as mp:  # --debug: the traceback instead
        mp.setattr(np, "savez_compressed", full)
        with pytest.raises(OSError):
            cli.main(["--debug", *argv])


def test_file_as_folder_and_unexpected_errors_are_one_line(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    assert cli.main(["fit", "synthetic:tiny", "--out", str(blocker / "sub"), "--method", "init_only",
                     "--signs", "E000_base_K", "--no-progress"]) == 2
    assert "a file stands where a folder is expected" in _only_line(capsys.readouterr().err)
    # evaluate --out naming a file: refused before anything is scored (the inputs are not even read)
    assert cli.main(["evaluate", str(tmp_path / "pred"), str(tmp_path / "gt"), "--out", str(blocker)]) == 2
    assert "is a file" in _only_line(capsys.readouterr().err)
    assert cli.main(["evaluate", str(tmp_path / "pred"), str(tmp_path / "gt"), "--out", str(blocker / "x")]) == 2
    assert "is a file, not a folder" in _only_line(capsys.readouterr().err)
    import dexavatar.experiments.fitting_runs as fitting_runs

    def broken(*args, **kwargs):
        raise RuntimeError("something inside broke")

    monkeypatch.setattr(fitting_runs, "synthetic_source", broken)
    assert cli.main(["fit", "synthetic:tiny", "--out", str(tmp_path / "f2"), "--no-progress"]) == 1
    line = _only_line(capsys.readouterr().err)
    assert "unexpected RuntimeError: something inside broke" in line and "--debug" in line
    with pytest.raises(RuntimeError):
        cli.main(["fit", "synthetic:tiny", "--out", str(tmp_path / "f2"), "--no-progress", "--debug"])


def test_absurd_image_size_and_yaml_errors_are_one_line(kit: Path, capsys: pytest.CaptureFixture):
    assert cli.main(["fit-video", "kp.json", "--out", "o", "--image-size", "100000x100000"]) == 2
    assert "at most 16384 pixels a side" in _only_line(capsys.readouterr().err)
    (kit / "params" / "00_good.yaml").write_text("x: [1, 2\n")
    assert cli.main(["run", "00_good", "--no-progress"]) == 2
    assert "00_good.yaml" in _only_line(capsys.readouterr().err)
    bad = kit / "bad_cluster.yaml"
    bad.write_text("kind: slurm\njobs: [1\n")
    assert cli.main(["reproduce", "--only", "00_good", "--scheduler", str(bad), "--no-progress"]) == 2
    line = _only_line(capsys.readouterr().err)
    assert "bad_cluster.yaml: not valid YAML at line" in line


def test_a_broken_cluster_file_fails_a_fit_of_one_unit(tmp_path, monkeypatch, capsys):
    """A fit of one unit never starts the cluster, so a broken --scheduler file was ignored and
    surfaced only on a later, larger run; it is checked before anything is loaded."""
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    bad = tmp_path / "bad_cluster.yaml"
    bad.write_text("kind: slurm\njobs: [1\n")
    out = tmp_path / "fits"
    assert cli.main(["fit", "synthetic:tiny", "--out", str(out), "--method", "init_only", "--scheduler", str(bad),
                     "--no-progress"]) == 2
    assert "bad_cluster.yaml: not valid YAML at line" in _only_line(capsys.readouterr().err) and not out.exists()


def test_run_checks_its_cluster_file_even_for_a_notebook_that_fits_nothing(kit: Path, capsys):
    (kit / "params" / "00_good.yaml").write_text("x: 1\n")
    assert cli.main(["run", "00_good", "--scheduler", str(kit / "missing.yaml"), "--no-progress"]) == 2
    assert "no such cluster file" in _only_line(capsys.readouterr().err)
    assert not (kit / "results" / "00_good").exists()


def test_a_cluster_file_whose_submit_command_is_missing_fails_at_once(tmp_path):
    """Issue 31: a valid SLURM cluster file on a machine without sbatch printed tracebacks and
    never exited (the cluster's shutdown hung). Now: one line naming the command, within 30 s."""
    import importlib.util
    import shutil
    import time

    if importlib.util.find_spec("dask_jobqueue") is None:  # not imported here: it takes over Ctrl-C
        pytest.skip("dask_jobqueue is not installed")
    path = os.pathsep.join([str(Path(sys.executable).parent), "/usr/bin", "/bin"])
    if shutil.which("sbatch", path=path) or shutil.which("scancel", path=path):
        pytest.skip("this machine has SLURM's commands")
    cfg = tmp_path / "slurm.yaml"
    cfg.write_text("kind: slurm\njobs: 2\ncores: 1\nprocesses: 1\nmemory: 1GB\nwalltime: '00:10:00'\n")
    env = {**os.environ, "PATH": path, "DEXAVATAR_RESULTS": str(tmp_path / "results")}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "dexavatar", "reproduce", "--only", "00_body_model", "--scheduler",
                           str(cfg), "--no-progress"], capture_output=True, text=True, timeout=60, env=env,
                          cwd=Path(cli.__file__).parents[1])
    elapsed = time.perf_counter() - t0
    assert elapsed < 30, elapsed
    assert proc.returncode == 1, proc.stderr
    line = _only_line(proc.stderr)
    assert "`sbatch` is not on this machine's PATH" in line and "--scheduler local" in line
    assert not (tmp_path / "results" / "00_body_model").exists()


def test_a_cluster_that_cannot_start_is_one_line(tmp_path, monkeypatch, capsys):
    """Issue 31: a LocalCluster without a loopback network raised a RuntimeError traceback."""
    distributed = pytest.importorskip("distributed")

    def no_network(*args, **kwargs):
        raise RuntimeError("Cluster failed to start: no loopback interface")

    monkeypatch.setattr(distributed, "LocalCluster", no_network)
    monkeypatch.setenv("DEXAVATAR_WORKERS", "2")
    out = tmp_path / "fits"
    assert cli.main(["fit", "synthetic:tiny", "--out", str(out), "--method", "init_only", "--scheduler", "local",
                     "--chunk-signs", "1", "--no-progress"]) == 1
    line = _only_line(capsys.readouterr().err)
    assert "could not start a LocalCluster of 2 workers" in line and "--scheduler serial" in line
    assert not out.exists()


def test_ctrl_c_prints_only_the_kits_line(kit: Path, capfd: pytest.CaptureFixture):
    """Issue 31: Ctrl-C kept the results and exited 130, but the kernel's shutdown errors
    (ZMQError tracebacks) came before the kit's line. The kernel's own stderr is now relayed
    after a run, and dropped after an interrupt."""
    import _thread
    import threading

    make_notebook(kit / "notebooks" / "03_slow.ipynb", ["import time\nfor _ in range(120):\n    time.sleep(0.5)\n"])
    timer = threading.Timer(10.0, _thread.interrupt_main)
    timer.start()
    try:
        code = cli.main(["run", "03_slow", "--no-progress"])
    finally:
        timer.cancel()
    err = capfd.readouterr().err
    assert code == 130
    line = _only_line(err)
    assert "interrupted" in line and "ZMQError" not in err


def test_importing_dask_jobqueue_leaves_ctrl_c_alone():
    """dask_jobqueue replaces the SIGINT handler on import with one that calls sys.exit(): Ctrl-C
    in a run on a jobqueue cluster would then exit 0. The kit imports it keeping the handler."""
    import signal

    from dexavatar.experiments.cluster import jobqueue_spec

    pytest.importorskip("yaml")
    before = signal.getsignal(signal.SIGINT)
    cls, _, _ = jobqueue_spec(Path(cli.__file__).parents[1] / "params" / "cluster.example.yaml")
    assert cls.__name__ == "SLURMCluster" and signal.getsignal(signal.SIGINT) is before


def test_a_ctrl_c_that_a_library_swallows_still_ends_the_run(kit: Path, capfd: pytest.CaptureFixture, monkeypatch):
    """nbclient's event loop can catch the KeyboardInterrupt of a Ctrl-C and let the notebook
    finish; the run must still end as interrupted (exit 130, the kit's line), not as a success."""
    import _thread
    import threading
    import time

    import papermill

    real = papermill.execute_notebook

    def swallowing(*args, **kwargs):
        threading.Timer(0.2, _thread.interrupt_main).start()
        try:
            time.sleep(3.0)  # the interrupt arrives here ...
        except KeyboardInterrupt:
            pass  # ... and is caught, as a library on the way may
        return real(*args, **kwargs)

    monkeypatch.setattr(papermill, "execute_notebook", swallowing)
    code = cli.main(["run", "00_good", "--no-progress"])
    assert code == 130
    assert "interrupted" in _only_line(capfd.readouterr().err)
