"""Issue 16, "nothing lost, nothing mixed": outputs that belong to one run, results kept until a
new run succeeds, and inputs that used to slip through. Each test names the defect it covers;
all build their own data in tmp_path (nothing from ../shared)."""
from __future__ import annotations

import json
import os
import stat
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from dexavatar.io.detections import DetectionFormatError, load_mmpose_wholebody, load_openpose_folder, load_sapiens_json
from dexavatar.staging import MARKER, FolderBusyError, OutputExistsError, atomic_write, folder_lock, staged_output


# ------------------------------------------------------------------- the staging mechanism
def test_staged_output_swaps_whole_and_keeps_previous_on_failure(tmp_path):
    target = tmp_path / "out"
    with staged_output(target) as stage:
        (stage / "a.txt").write_text("first")
        (stage / "sub").mkdir()
        (stage / "sub" / "b.txt").write_text("first")
    marker = json.loads((target / MARKER).read_text())
    assert set(marker["files"]) == {"a.txt", "sub/b.txt"} and len(marker["files"]["a.txt"]) == 64
    with pytest.raises(OutputExistsError, match="--overwrite"):  # a used folder is refused ...
        with staged_output(target):
            pass
    with pytest.raises(RuntimeError):  # ... and a failing run leaves the previous one intact
        with staged_output(target, overwrite=True) as stage:
            (stage / "a.txt").write_text("half")
            raise RuntimeError("boom")
    assert (target / "a.txt").read_text() == "first" and (target / "sub" / "b.txt").is_file()
    with staged_output(target, overwrite=True) as stage:  # replaced whole, never merged
        (stage / "c.txt").write_text("second")
    assert sorted(p.name for p in target.iterdir()) == ["c.txt", MARKER]
    assert not list(tmp_path.glob(".out.staging-*")) and not (tmp_path / "out.previous").exists()


def test_foreign_folder_is_never_replaced(tmp_path):
    mine = tmp_path / "docs"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    with pytest.raises(OutputExistsError, match="not a DexAvatar run"):
        with staged_output(mine, overwrite=True):
            pass
    assert (mine / "thesis.tex").read_text() == "precious"


def test_interrupted_swap_is_restored(tmp_path):
    target = tmp_path / "out"
    prev = tmp_path / "out.previous"  # a swap killed between its two renames
    prev.mkdir()
    (prev / MARKER).write_text("{}")
    (prev / "keep.txt").write_text("good")
    (tmp_path / ".out.staging-dead").mkdir()  # and a run killed before its swap
    with pytest.raises(RuntimeError):
        with staged_output(target, overwrite=True):
            raise RuntimeError("x")
    assert (target / "keep.txt").read_text() == "good" and not prev.exists()
    assert not (tmp_path / ".out.staging-dead").exists()


def test_defect9_lock_and_one_file_mode(tmp_path):
    """Defect 9: no lock per folder (both runs 'ok'); metrics/provenance 0600, others 0644."""
    target = tmp_path / "res" / "00_x"
    with folder_lock(target):
        with pytest.raises(FolderBusyError, match="another run"):
            with staged_output(target):
                pass
    with staged_output(target) as stage:
        from dexavatar.experiments.record import write_json

        write_json(stage / "metrics.json", {"a": 1})  # mkstemp: 0600 before the swap
        (stage / "figure.png").write_bytes(b"png")
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in target.iterdir()}
    assert len(set(modes.values())) == 1, modes
    assert stat.S_IMODE(atomic_write(tmp_path / "x.json", "{}").stat().st_mode) == modes["figure.png"]


def test_defect9_checkpoint_saves_use_unique_temporary_names(tmp_path, monkeypatch):
    """Defect 9: save_checkpoint always wrote PATH.tmp, so two trainings of one prior collided."""
    import torch

    from dexavatar.priors import training

    seen = []
    real_replace = os.replace

    def spy(src, dst, *a, **k):  # every rename into place: its source is the temporary file
        seen.append(os.fspath(src))
        return real_replace(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", spy)
    from dexavatar.priors.models import PriorConfig

    cfg = PriorConfig("body")
    model = torch.nn.Linear(2, 2)
    path = tmp_path / "ck.pt"
    training.save_checkpoint(path, model, cfg, None, "h")
    training.save_checkpoint(path, model, cfg, None, "h")
    names = [str(n) for n in seen]
    assert len(names) == 2 and names[0] != names[1], names
    assert all(n != str(path) + ".tmp" for n in names)
    assert path.is_file() and not list(tmp_path.glob("*.tmp"))


# ------------------------------------------------------------------- defect 3: frame order
def _op_file(folder, name, x):
    person = {"pose_keypoints_2d": [float(x), 10.0, 0.9] * 25, "hand_left_keypoints_2d": [],
              "hand_right_keypoints_2d": []}
    (folder / name).write_text(json.dumps({"people": [person]}))


def test_defect3_unpadded_openpose_names_in_frame_order(tmp_path):
    """Defect 3: frame_0 ... frame_11 were read as [0, 10, 11, 1, ...]."""
    for i in range(12):
        _op_file(tmp_path, f"frame_{i}_keypoints.json", x=i)
    kp = load_openpose_folder(tmp_path)
    assert kp.frame_ids == list(range(12))
    np.testing.assert_allclose(kp.xy[:, 0, 0], np.arange(12))
    _op_file(tmp_path, "extra_keypoints.json", x=0)
    with pytest.raises(DetectionFormatError, match="without a frame number.*extra_keypoints.json"):
        load_openpose_folder(tmp_path)


def test_defect3_sapiens_and_image_folders_in_frame_order(tmp_path):
    sap = tmp_path / "sap"
    sap.mkdir()
    for i in (0, 1, 2, 10, 11):
        inst = {"keypoints": [[float(i), 1.0]] * 133, "keypoint_scores": [0.9] * 133}
        (sap / f"img{i}.json").write_text(json.dumps({"instance_info": [inst]}))
    kp = load_sapiens_json(sap)
    assert kp.frame_ids == [0, 1, 2, 10, 11]
    np.testing.assert_allclose(kp.xy[:, 0, 0], [0, 1, 2, 10, 11])
    (sap / "img_a1.json").write_text(json.dumps({"instance_info": []}))  # a second file for frame 1
    with pytest.raises(DetectionFormatError, match="same frame number"):
        load_sapiens_json(sap)

    from PIL import Image

    from dexavatar.video.io import VideoInputError, read_frames

    imgs = tmp_path / "imgs"
    imgs.mkdir()
    for i, prefix in ((2, "b"), (10, "a")):  # the prefix must not decide the order
        Image.fromarray(np.full((4, 4, 3), i, np.uint8)).save(imgs / f"{prefix}_{i}.png")
    frames, _ = read_frames(imgs, progress=False)
    assert frames[:, 0, 0, 0].tolist() == [2, 10]
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(imgs / "cover.png")
    with pytest.raises(VideoInputError, match="without a frame number.*cover.png"):
        read_frames(imgs, progress=False)


# ------------------------------------------------------------------- defect 6 / 7: keypoints
def test_defect6_keypoints_far_outside_the_image(tmp_path):
    """Defect 6: coordinates x10^6 were fitted and published with exit 0."""
    from dexavatar.io.detections import check_keypoint_range

    xy = np.full((3, 133, 2), 100.0)
    conf = np.full((3, 133), 0.9)
    xy[1] *= 1e6
    with pytest.raises(DetectionFormatError, match=r"sign 'S'.*frame 7"):
        check_keypoint_range(xy, conf, (514, 300), frame_ids=[6, 7, 8], source="sign 'S'")
    new_conf, rows = check_keypoint_range(xy, conf, (514, 300), drop=True)
    assert rows == [1] and not new_conf[1].any() and new_conf[0].all()
    ok, none = check_keypoint_range(np.full((2, 133, 2), -300.0), np.ones((2, 133)), (514, 300))
    assert none == []  # a point a little outside the frame is fine


def test_defect7_sparse_mmpose_loads_within_100_mb(tmp_path):
    """Defect 7: a row was allocated for every id between the smallest and the largest."""
    inst = {"keypoints": [[1.0, 2.0]] * 133, "keypoint_scores": [0.5] * 133}
    p = tmp_path / "pred.json"
    p.write_text(json.dumps([{"frame_id": 0, "instances": [inst]}, {"frame_id": 10**7, "instances": [inst]}]))
    tracemalloc.start()
    try:
        kp = load_mmpose_wholebody(p)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 100 * 2**20, peak
    assert kp.frame_ids == [0, 10**7] and kp.num_frames == 2 and kp.conf.all()


# ------------------------------------------------------------------- defect 5: model files
def _model_file(path, **changes):
    from dexavatar.body_model.skeleton import PARENTS

    rng = np.random.default_rng(0)
    n = 10475
    W = np.zeros((n, 55))
    W[np.arange(n), rng.integers(0, 55, n)] = 1.0
    arrays = dict(v_template=rng.normal(size=(n, 3)) * 0.3, f=rng.integers(0, n, size=(50, 3)).astype(np.uint32),
                  shapedirs=rng.normal(size=(n, 3, 20)) * 1e-3, posedirs=rng.normal(size=(n, 3, 486)) * 1e-4,
                  J_regressor=np.full((55, n), 1.0 / n),
                  kintree_table=np.stack([np.array([2**32 - 1] + PARENTS[1:], np.uint32), np.arange(55, dtype=np.uint32)]),
                  weights=W, hands_meanl=np.zeros(45))
    arrays.update(changes)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


def _nan_posedirs():
    a = np.zeros((10475, 3, 486))
    a[5, 1, 7] = np.nan
    return a


@pytest.mark.parametrize("changes, message", [
    (dict(posedirs=_nan_posedirs()), r"posedirs contains NaN"),
    (dict(hands_meanl=np.full(45, np.inf)), r"hands_meanl contains NaN or infinite"),
    (dict(kintree_table=np.arange(55)), r"kintree_table has shape \(55,\), expected \(2, 55\)"),
    (dict(posedirs=np.zeros((10475, 3, 10))), r"posedirs has shape \(10475, 3, 10\), expected \(10475, 3, 486\)"),
    (dict(f=np.zeros((50, 3))), r"f has dtype float64, expected integers"),
    (dict(v_template=np.zeros(30)), r"v_template has shape \(30,\)"),
    (dict(hands_meanl=np.zeros(44)), r"hands_meanl has shape \(44,\)"),
])
def test_defect5_every_model_array_checked(tmp_path, changes, message):
    """Defect 5: NaN posedirs passed (OBJ of 'v nan nan nan'); a 1-D kintree_table gave an
    IndexError traceback; a wrong-sized posedirs a reshape error without the file's name."""
    from dexavatar.body_model.model_file import read_model_file

    path = _model_file(tmp_path / "bad.npz", **changes)
    with pytest.raises(ValueError, match=message) as err:
        read_model_file(path)
    assert str(path) in str(err.value)


# ------------------------------------------------------------------- defect 4: dexavatar run
def _notebook(path: Path, body: list[str]) -> Path:
    import nbformat

    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    cell = nbformat.v4.new_code_cell('fail: bool = False  # raise after writing\nn: int = 1  # a count\n'
                                     'results_dir: str = "results/x"  # where outputs go\n')
    cell.metadata["tags"] = ["parameters"]
    nb.cells = [cell] + [nbformat.v4.new_code_cell(s) for s in body]
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, str(path))
    return path


BODY = ['from pathlib import Path\nfrom dexavatar.experiments.record import record_metrics\n'
        '(Path(results_dir) / "figures").mkdir(exist_ok=True)\n'
        '(Path(results_dir) / "figures" / ("fig%d.png" % n)).write_text("fig")\n'
        'record_metrics(results_dir, n=n)',
        'if fail:\n    raise RuntimeError("boom")']


def test_defect4_failing_run_keeps_good_results(tmp_path):
    """Defect 4: a failing run deleted metrics.json, notebook, HTML, provenance and kept stale
    figures; a wrong-typed --set was caught only inside the kernel."""
    from dexavatar.experiments.runner import run_notebook

    nbs, res = tmp_path / "notebooks", tmp_path / "res"
    _notebook(nbs / "00_t.ipynb", BODY)
    good = run_notebook("00_t", overrides={"n": 1}, results_root=res, notebooks_dir=nbs, progress=False)
    assert good.ok, good.error
    out = res / "00_t"
    before = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert {"00_t.ipynb", "00_t.html", "provenance.json", "metrics.json", "figures/fig1.png", MARKER} <= set(before)
    bad = run_notebook("00_t", overrides={"n": 2, "fail": True}, results_root=res, notebooks_dir=nbs, progress=False)
    assert not bad.ok and "boom" in bad.error
    after = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before  # the good run, untouched: no fig2.png beside it, metrics kept
    failed = res / "00_t.failed"
    assert bad.executed_notebook == failed / "00_t.ipynb" and (failed / "figures" / "fig2.png").is_file()
    assert json.loads((failed / "provenance.json").read_text())["status"] == "failed"
    assert str(failed) in (failed / "00_t.ipynb").read_text() and ".staging-" not in (failed / "00_t.ipynb").read_text()
    with pytest.raises(ValueError, match=r"'n' \(from --set\) must be an integer.*got 'abc'"):
        run_notebook("00_t", overrides={"n": "abc"}, results_root=res, notebooks_dir=nbs, progress=False)
    with pytest.raises(ValueError, match=r"'fail' .* must be true or false"):
        run_notebook("00_t", overrides={"fail": 3}, results_root=res, notebooks_dir=nbs, progress=False)


def test_defect9_interrupted_run_leaves_results_and_one_line(tmp_path, monkeypatch, capsys):
    """Defect 9: Ctrl-C during run printed a kernel traceback; results must stay intact."""
    import papermill

    from dexavatar import cli
    from dexavatar.experiments import runner

    nbs, res = tmp_path / "notebooks", tmp_path / "res"
    _notebook(nbs / "00_t.ipynb", BODY)
    assert runner.run_notebook("00_t", results_root=res, notebooks_dir=nbs, progress=False).ok
    before = sorted(p.name for p in (res / "00_t").rglob("*"))

    def interrupted(nb, out, parameters=None, **kw):
        Path(parameters["results_dir"], "metrics.json").write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(papermill, "execute_notebook", interrupted)
    monkeypatch.setenv("DEXAVATAR_RESULTS", str(res))
    monkeypatch.setattr(runner, "resolve_notebook", lambda name, d=None: ("00_t", nbs / "00_t.ipynb"))
    code = cli.main(["run", "00_t", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 130 and len(err) == 1 and err[0].startswith("error: interrupted") and "kept" in err[0], err
    assert sorted(p.name for p in (res / "00_t").rglob("*")) == before


# ------------------------------------------------------------------- defects 1 and 8: dexavatar fit
def test_defect1_fit_into_used_out_is_refused_or_replaced_whole(tmp_path, capsys):
    """Defect 1: fit never cleared <sign>/meshes/, and evaluate credited the next fit with them."""
    from dexavatar.cli import main

    out = tmp_path / "fits"
    assert main(["fit", "synthetic:tiny", "--out", str(out), "--method", "init_only", "--meshes",
                 "--signs", "E000_base_K", "--no-progress"]) == 0
    first = json.loads((out / MARKER).read_text())
    assert "E000_base_K/meshes/000000.obj" in first["files"] or any("meshes/" in f for f in first["files"])
    meta = json.loads((out / "E000_base_K" / "fit.json").read_text())
    assert meta["run_id"] == first["run_id"] and any(f.startswith("meshes/") for f in meta["files"])
    capsys.readouterr()
    code = main(["fit", "synthetic:tiny", "--out", str(out), "--method", "init_only", "--signs", "E000_base_K",
                 "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--overwrite" in err[0] and str(out) in err[0], err
    assert (out / "E000_base_K" / "meshes").is_dir()  # refused: the first run is intact
    assert main(["fit", "synthetic:tiny", "--out", str(out), "--method", "init_only", "--signs", "E000_base_K",
                 "--no-progress", "--overwrite"]) == 0
    assert not (out / "E000_base_K" / "meshes").exists()  # replaced whole: no stale meshes
    assert json.loads((out / MARKER).read_text())["run_id"] != first["run_id"]


def test_defect8_fit_announces_prior_training_and_takes_a_budget(tmp_path, monkeypatch, capsys):
    """Defect 8: fit on a fresh results folder trained two priors silently, with no --prior-budget."""
    from dexavatar.cli import main

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path / "results"))
    method = tmp_path / "fast.yaml"
    method.write_text("base: dexavatar\nlbfgs: {iterations: 2}\n")
    # the priors shipped with the kit would be used (announced); --no-shipped-priors trains them
    code = main(["fit", "synthetic:tiny", "--out", str(tmp_path / "fits"), "--method", str(method),
                 "--signs", "E001_symmetric_L", "--prior-budget", "tiny", "--no-progress", "--no-shipped-priors"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "training the body prior signbposer_f+bio_z33_b1.5 with the 'tiny' budget" in cap.err
    assert "training the hand prior" in cap.err and "--prior-budget" in cap.err and "does not exist" in cap.err
    assert (tmp_path / "results" / "checkpoints" / "signbposer_f+bio_z33_b1.5.pt").is_file()
