"""A lesson in JupyterLab: the save hook keeps the committed notebook sources, the kit's
Jupyter settings, the classroom notebooks' prior lookup (a tiny checkpoint a lesson leaves never
replaces a shipped one, and each notebook records the checkpoints it used)."""
from __future__ import annotations

import json
import re
import shutil
import subprocess

import nbformat
import pytest

from dexavatar import paths
from dexavatar.experiments import lab


def _with_outputs(name: str) -> dict:
    """The committed notebook as JupyterLab saves it after a run: outputs, counts, widget state,
    Lab's language_info and cell execution metadata."""
    nb = json.loads(paths.notebook_path(name).read_text(encoding="utf-8"))
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            cell["execution_count"] = i
            cell["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["ran\n"]}]
            cell["metadata"]["execution"] = {"iopub.status.busy": "2026-12-22T10:00:00.000Z"}
            cell["metadata"]["scrolled"] = True
    nb["metadata"]["language_info"] = {"name": "python", "version": "3.11.9", "mimetype": "text/x-python",
                                       "codemirror_mode": {"name": "ipython", "version": 3}, "file_extension": ".py",
                                       "nbconvert_exporter": "python", "pygments_lexer": "ipython3"}
    nb["metadata"]["widgets"] = {"application/vnd.jupyter.widget-state+json": {"state": {}, "version_major": 2}}
    return nb


def test_strip_keys_are_the_git_filters():
    """The save hook strips what the Makefile's nbstripout filter strips."""
    make = (paths.REPO_ROOT / "Makefile").read_text(encoding="utf-8")
    block = re.search(r"^NBSTRIP_KEYS := (.*?)(?<!\\)\n", make, flags=re.M | re.S).group(1)
    assert block.replace("\\\n", " ").split() == list(lab.STRIP_KEYS)


@pytest.mark.parametrize("name", ["00_body_model", "05_fit_sign", "10_explore_priors", "11_fit_your_video"])
def test_a_save_from_lab_writes_the_committed_bytes(name, tmp_path, monkeypatch):
    """What Lab sends on save goes through the hook and is written by jupyter_server's own
    contents manager: the file's bytes are the committed ones (so `git status` has nothing to list
    even by size), and the outputs land in results/lab/NAME/NAME.ipynb."""
    from jupyter_server.services.contents.filemanager import FileContentsManager

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    root = tmp_path / "repo"
    (root / "notebooks").mkdir(parents=True)
    committed, ran = paths.notebook_path(name).read_bytes(), _with_outputs(name)
    monkeypatch.setattr(paths, "notebooks_dir", lambda: root / "notebooks")
    cm = FileContentsManager(root_dir=str(root))
    cm.register_pre_save_hook(lab.pre_save_hook)
    cm.save({"type": "notebook", "format": "json", "content": ran}, f"notebooks/{name}.ipynb")
    assert (root / "notebooks" / f"{name}.ipynb").read_bytes() == committed
    kept = json.loads((tmp_path / "results" / "lab" / name / f"{name}.ipynb").read_text(encoding="utf-8"))
    assert any(c.get("outputs") for c in kept["cells"])
    # a notebook elsewhere (yours) is saved as it is
    cm.save({"type": "notebook", "format": "json", "content": ran}, "mine.ipynb")
    assert any(c.get("outputs") for c in json.loads((root / "mine.ipynb").read_text())["cells"])


@pytest.mark.skipif(not (paths.REPO_ROOT / ".git").exists(), reason="needs the git checkout")
def test_the_hook_and_the_git_filter_agree(tmp_path):
    """The git clean filter (nbstripout, as `make setup` configures it) gives the hook's bytes."""
    clean = subprocess.run(["git", "config", "--get", "filter.nbstripout.clean"], cwd=paths.REPO_ROOT,
                           capture_output=True, text=True)
    if clean.returncode != 0:
        pytest.skip("the nbstripout filter is not configured (make setup)")
    nb = nbformat.from_dict(_with_outputs("05_fit_sign"))
    saved = nbformat.writes(nb) + "\n"
    filtered = subprocess.run(clean.stdout.strip(), shell=True, input=saved, capture_output=True, text=True,
                              cwd=paths.REPO_ROOT, check=True).stdout
    hooked = tmp_path / "y.ipynb"
    nbformat.write(lab.strip_notebook(nb), str(hooked))
    assert hooked.read_text(encoding="utf-8") == filtered == paths.notebook_path("05_fit_sign").read_text(encoding="utf-8")


def test_install_lab_settings_keeps_other_entries(tmp_path):
    prefix = tmp_path / "env"
    overrides = prefix / "share" / "jupyter" / "lab" / "settings" / "overrides.json"
    overrides.parent.mkdir(parents=True)
    overrides.write_text(json.dumps({"@jupyterlab/apputils-extension:themes": {"theme": "JupyterLab Dark"}}))
    written = lab.install_lab_settings(prefix)
    assert set(written) == set(lab.lab_settings_files(prefix))
    settings = json.loads(overrides.read_text())
    assert settings["@jupyterlab/apputils-extension:themes"] == {"theme": "JupyterLab Dark"}
    assert settings["@jupyterlab/docmanager-extension:plugin"]["defaultViewers"]["markdown"] == "Markdown Preview"
    server = json.loads((prefix / "etc" / "jupyter" / "jupyter_server_config.json").read_text())
    assert server["ContentsManager"]["pre_save_hook"] == "dexavatar.experiments.lab.pre_save_hook"


def test_seeded_cache_copies_what_is_missing_and_never_writes_the_reference(tmp_path):
    ref, mine = tmp_path / "committed", tmp_path / "lab"
    ref.mkdir()
    (ref / "a.npz").write_bytes(b"a")
    (ref / "b.npz").write_bytes(b"b")
    mine.mkdir()
    (mine / "b.npz").write_bytes(b"mine")
    assert lab.seeded_cache(mine, ref) == mine
    assert (mine / "a.npz").read_bytes() == b"a" and (mine / "b.npz").read_bytes() == b"mine"
    assert sorted(p.name for p in ref.iterdir()) == ["a.npz", "b.npz"]
    assert lab.seeded_cache(ref, ref) == ref and sorted(p.name for p in ref.iterdir()) == ["a.npz", "b.npz"]


@pytest.mark.slow
def test_after_10_trained_tiny_priors_11_fits_with_the_shipped_ones(tmp_path, monkeypatch, open_model_path):
    """Notebook 10 asked for tiny priors (what a quick lesson did before the priors shipped) leaves
    tiny checkpoints of the DexAvatar hand prior in results/checkpoints; notebook 11 and notebook 10
    with their classroom defaults then use the shipped priors, and each records which."""
    from dexavatar.experiments.runner import run_notebook
    from dexavatar.priors.ready import shipped_dir

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    small = {"n_samples": 2, "traverse_dims": [0]}
    rec = run_notebook("10_explore_priors", results_root=tmp_path, progress=False, profile="classroom",
                       overrides={**small, "prior_budget": "tiny", "shipped_priors": False})
    assert rec.ok, rec.error
    tiny = json.loads((tmp_path / "10_explore_priors" / "metrics.json").read_text())
    assert tiny["hand_prior"]["name"] == "signhposer_f+bio_z23_b1.5"
    assert tiny["hand_prior"]["trained_here"] and tiny["hand_prior"]["train_profile"] == "tiny"
    assert (tmp_path / "checkpoints" / "signhposer_f+bio_z23_b1.5.pt").is_file()

    rec = run_notebook("11_fit_your_video", results_root=tmp_path, progress=False, profile="classroom",
                       overrides={"demo_frames": 2, "max_frames": 2, "iterations": 2, "n_strip": 2,
                                  "footage_framings": ["webcam"], "footage_frames": 2})
    assert rec.ok, rec.error
    used = json.loads((tmp_path / "11_fit_your_video" / "metrics.json").read_text())["priors"]
    assert {part: u["source"] for part, u in used.items()} == {"body": "shipped", "hand": "shipped"}, used
    assert used["hand"]["train_profile"] == "fit" and used["hand"]["checkpoint"].startswith(
        paths.portable_path(shipped_dir()))

    rec = run_notebook("10_explore_priors", results_root=tmp_path, progress=False, profile="classroom", overrides=small)
    assert rec.ok, rec.error
    again = json.loads((tmp_path / "10_explore_priors" / "metrics.json").read_text())
    assert again["hand_prior"]["source"] == again["body_prior"]["source"] == "shipped", again
    assert not again["hand_prior"]["trained_here"]
    shutil.rmtree(tmp_path / "checkpoints")


def test_training_priors_shows_a_bar_for_each(tmp_path, monkeypatch, body_model):
    """A notebook that trains priors anyway (its parameters ask for it) shows one bar per prior,
    counting its optimiser steps (the training units report them; serial here, Dask events on a
    cluster), and saves the checkpoints."""
    import tqdm.auto

    from dexavatar.experiments.fitting_runs import train_missing_priors

    bars = []

    class Recorder:
        def __init__(self, iterable=None, total=None, desc="", **kw):
            self.iterable, self.total, self.desc, self.n, self.seen = iterable, total, desc, 0, []
            if iterable is None:
                bars.append(self)

        def __iter__(self):
            return iter(self.iterable)

        def reset(self, total=None):
            self.total, self.n = total, 0

        def set_description(self, desc):
            self.desc = desc

        def refresh(self):
            self.seen.append((self.n, self.total))

        def close(self):
            pass

    monkeypatch.setattr(tqdm.auto, "tqdm", Recorder)
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    names = train_missing_priors(["dexavatar"], body_model, "tiny", scheduler="serial", progress=True)
    assert names == ["signbposer_f+bio_z33_b1.5", "signhposer_f+bio_z23_b1.5"]
    assert [b.desc for b in bars] == [f"train {n}" for n in names]
    for bar in bars:
        assert bar.total and bar.seen[-1] == (bar.total, bar.total), bar.seen
    assert all((tmp_path / "checkpoints" / f"{n}.pt").is_file() for n in names)
    # the shipped ones count as found: nothing to train
    assert train_missing_priors(["dexavatar"], body_model, "fit", scheduler="serial", shipped=True) == []
