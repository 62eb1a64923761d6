"""Scale-out on Dask (dexavatar.experiments.cluster): the same numbers whatever runs the units, a
lost worker costs only its unit, and a scheduler nobody runs fails at once with a clear message."""
from __future__ import annotations

import os
import time

import numpy as np
import pandas as pd
import pytest

distributed = pytest.importorskip("distributed")

from dexavatar.experiments import cluster  # noqa: E402


@pytest.fixture(scope="module")
def tiny_source(body_model):
    from dexavatar.experiments.fitting_runs import synthetic_source

    return synthetic_source("tiny", body_model)


@pytest.fixture(scope="module")
def two_presets(tmp_path_factory):
    """A temporal and an independent prior-free preset (``t_preset``, ``i_preset``)."""
    from conftest import NO_PRIORS_PRESET
    from dexavatar.fitting.methods import load_method

    folder = tmp_path_factory.mktemp("presets")
    (folder / "t_preset.yaml").write_text(NO_PRIORS_PRESET.replace("label: test preset", "label: temporal"))
    (folder / "i_preset.yaml").write_text(NO_PRIORS_PRESET.replace("label: test preset", "label: independent")
                                          .replace("temporal: true", "temporal: false"))
    return [load_method(folder / f"{n}.yaml", lbfgs={"iterations": 4}) for n in ("t_preset", "i_preset")]


@pytest.fixture
def local_cluster(monkeypatch):
    """A 2-worker LocalCluster for this test (closed after it)."""
    monkeypatch.setenv("DEXAVATAR_WORKERS", "2")
    client = cluster.get_client("local")
    yield client
    cluster.close_client()


def _tables(runs):
    return pd.DataFrame([r.row() for r in runs.values()]).set_index("method").drop(columns="s_per_frame")


def test_local_cluster_gives_the_serial_numbers(tmp_path, monkeypatch, tiny_source, two_presets, body_model,
                                                local_cluster):
    from dexavatar.experiments.fitting_runs import run_methods

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "serial"))
    serial = run_methods(two_presets, tiny_source, body_model, scheduler="serial", chunk_signs=1, progress=False,
                         train_if_missing=None)
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "dask"))
    dask_runs = run_methods(two_presets, tiny_source, body_model, scheduler="local", chunk_signs=1, progress=False,
                            train_if_missing=None)
    assert not any(r.reused for r in dask_runs.values())
    pd.testing.assert_frame_equal(_tables(serial), _tables(dask_runs), check_exact=True)
    for name in serial:
        for a, b in zip(serial[name].results, dask_runs[name].results):
            for k in a.params:
                np.testing.assert_array_equal(a.params[k], b.params[k], err_msg=f"{name} {a.name} {k}")
    # every chunk of every preset was written, and a second call reuses them
    again = run_methods(two_presets, tiny_source, body_model, scheduler="serial", chunk_signs=1, progress=False,
                        train_if_missing=None)
    assert all(r.reused for r in again.values())


def _slow_unit(i, seconds=0.0, marker=None):
    """A unit that, once, kills its own worker process (the first time it runs)."""
    if marker is not None and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)  # the worker process dies mid-task
    time.sleep(seconds)
    return i * i


def test_a_killed_worker_costs_only_its_unit(tmp_path, local_cluster):
    written = {}
    out = cluster.run_units(_slow_unit, [(i,) for i in range(6)], shared={"seconds": 0.05,
                                                                           "marker": str(tmp_path / "died")},
                            scheduler="local", on_result=lambda i, r: written.setdefault(i, r), progress=False)
    assert (tmp_path / "died").exists(), "no worker was killed: the test did not test anything"
    assert out == [i * i for i in range(6)]
    assert written == {i: i * i for i in range(6)}


def test_chunks_an_interrupted_run_finished_are_not_fitted_again(tmp_path, monkeypatch, tiny_source, two_presets,
                                                                  body_model):
    from dexavatar.experiments import fitting_runs

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    first = fitting_runs.run_methods(two_presets[:1], tiny_source, body_model, scheduler="serial", chunk_signs=1,
                                     progress=False, train_if_missing=None)["t_preset"]
    (first.folder / "run.json").unlink()          # as if the run died after its last chunk
    (first.folder / "chunk_001.done").unlink()     # ... and before chunk 1 was marked
    calls = []
    real = fitting_runs.fit_unit
    monkeypatch.setattr(fitting_runs, "fit_unit", lambda obs, *a, **k: calls.append([o.name for o in obs]) or real(obs, *a, **k))
    again = fitting_runs.run_methods(two_presets[:1], tiny_source, body_model, scheduler="serial", chunk_signs=1,
                                     progress=False, train_if_missing=None)["t_preset"]
    assert calls == [[tiny_source.observations[1].name]]
    pd.testing.assert_frame_equal(first.evaluation.table, again.evaluation.table)


def test_a_scheduler_nobody_runs_fails_fast_and_says_what_to_do():
    t0 = time.perf_counter()
    with pytest.raises(ConnectionError, match=r"no Dask scheduler answers at tcp://127\.0\.0\.1:9.*--scheduler local"):
        cluster.get_client("tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < cluster.CONNECT_TIMEOUT + 10


def test_scheduler_setting_reads_the_environment(monkeypatch):
    monkeypatch.setenv(cluster.SCHEDULER_ENV, "tcp://example:8786")
    assert cluster.scheduler_setting() == "tcp://example:8786"
    assert cluster.scheduler_setting("serial") == "serial"
    monkeypatch.setenv("DEXAVATAR_WORKERS", "1")
    assert cluster.scheduler_setting("local") == "serial"
    monkeypatch.setenv("DEXAVATAR_WORKERS", "zero")
    with pytest.raises(ValueError, match="DEXAVATAR_WORKERS"):
        cluster.local_workers()


def test_a_missing_cluster_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such cluster file"):
        cluster.get_client(str(tmp_path / "nope.yaml"))


def test_a_sweep_on_the_cluster_gives_the_serial_rows(tmp_path, monkeypatch, open_model_path, local_cluster):
    """Each sweep configuration (notebook 03 in its own kernel) is a unit: two workers run two at
    once, with the rows one-after-another gives."""
    from dexavatar.experiments.sweeps import SweepRun, run_sweep

    runs = [SweepRun("hand", "u", 6, 1.5), SweepRun("hand", "f", 6, 1.5)]
    base = {"corpus_profile": "tiny", "training": "tiny"}
    rows = {}
    for where in ("serial", "local"):
        monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / where))
        rows[where] = run_sweep(runs, tmp_path / where / "04", base, progress=False, scheduler=where)
    assert list(rows["local"]["status"]) == ["ok", "ok"], rows["local"][["run", "error"]]
    keep = [c for c in rows["serial"] if c.endswith("_mm")]
    assert keep, "the sweep rows carry no MPJPE / MPVPE columns"
    pd.testing.assert_frame_equal(rows["serial"][["run", *keep]], rows["local"][["run", *keep]], check_exact=True)
    assert (tmp_path / "local" / "checkpoints" / "sweeps").is_dir()


def test_the_example_cluster_file_gives_a_one_thread_worker_job():
    from pathlib import Path

    cls, kwargs, jobs = cluster.jobqueue_spec(Path(__file__).parents[1] / "params" / "cluster.example.yaml")
    assert cls.__name__ == "SLURMCluster" and jobs >= 1
    with cls(**kwargs) as c:  # builds the job script; submits nothing
        script = c.job_script()
    assert "#SBATCH" in script and "--nthreads 1" in script and "OMP_NUM_THREADS=1" in script


def test_the_cli_names_a_dead_scheduler_in_one_line(capsys):
    from dexavatar.cli import main

    t0 = time.perf_counter()
    code = main(["reproduce", "--only", "00_body_model", "--scheduler", "tcp://127.0.0.1:9", "--no-progress"])
    err = capsys.readouterr().err
    assert code != 0 and "no Dask scheduler answers at tcp://127.0.0.1:9" in err and "Traceback" not in err
    assert time.perf_counter() - t0 < cluster.CONNECT_TIMEOUT + 10
