"""``fit_video`` / ``dexavatar fit-video`` / notebook 11 on a clip rendered from the open model.

The priors are tiny ones trained once here into a temporary results folder (``DEXAVATAR_RESULTS``
points there for the whole module, so the CLI and the notebook's kernel find them too); the fits
use few LBFGS iterations to stay fast. Nothing from ../shared is read.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from dexavatar.render import rendering_available

pytestmark = [
    pytest.mark.skipif(not rendering_available(), reason="off-screen rendering (OSMesa) unavailable"),
    pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None,
                       reason="mediapipe not installed (in environment.txt: `make setup`)"),
]
T = 6
#: a fast fit: 3 LBFGS iterations a stage, latents started at the encoder's mean of the targets
ITER = {"lbfgs": {"iterations": 3}, "latent_init": "encode"}
#: Bounds for the fits with the priors shipped with the kit (as a fresh clone's fit-video uses
#: them) at 3 iterations: measured all 23.0 / body 11.0 / hands 26.1 px and the wrists at most
#: 42 px from the rendered ones on the 6-frame demo clip (10 iterations: all 6.0). The tiny priors
#: trained here cannot raise the forearms of an upright body (hands 190 px): the bounds were loose
#: for them, and a fit that moved the body away from the camera to hide that passed them.
MAX_REPROJ = {"all": 40.0, "body": 20.0, "hands": 45.0}
#: fitted vs rendered wrists (px)
MAX_WRIST_PX = 70.0


@pytest.fixture(scope="module")
def env(tiny_prior_env):
    return tiny_prior_env


@pytest.fixture(scope="module")
def shipped(env, body_model):
    """The DexAvatar preset's priors as fit-video finds them here: the tiny checkpoints of ``env``
    are weaker than the fit budget, so the shipped ones."""
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    return load_priors(load_method("dexavatar"), body_model, train_if_missing="fit", shipped=True)


@pytest.fixture(scope="module")
def clip(env, body_model, tmp_path_factory):
    from dexavatar.video.demo import demo_clip

    return demo_clip(tmp_path_factory.mktemp("clip") / "signer.mp4", body_model, frames=T, return_truth=True)


@pytest.fixture(scope="module")
def fitted(env, shipped, clip, body_model, tmp_path_factory):
    from dexavatar.video.fit_video import fit_video

    out = tmp_path_factory.mktemp("fit") / "out"
    return fit_video(clip[0], out=out, body_model=body_model, priors=shipped, progress=False,
                     method_overrides=ITER)


def test_fit_video_on_rendered_clip(fitted, clip, body_model):
    fit, (_, truth) = fitted, clip
    kp = fit.keypoints
    assert kp.num_frames == T and fit.vertices.shape[0] == T
    assert (kp.conf[:, [5, 6, 7, 8, 9, 10]] > 0.5).all(), "body (shoulders, elbows, wrists) not found"
    assert (kp.conf[:, 91] > 0).sum() >= T - 1 and (kp.conf[:, 112] > 0).sum() >= T - 1, "hands not found"
    rep = fit.report["reprojection_px"]
    for part, bound in MAX_REPROJ.items():
        assert rep[part] < bound, f"reprojection {part}: {rep[part]:.2f} px (bound {bound})"
    # the fitted wrists land where the rendered model's wrists are
    from dexavatar.camera import project
    from dexavatar.fitting.fit import fit_vertices

    _, k3 = fit_vertices(fit.result, body_model, keypoints=True)
    uv = project(k3.astype(np.float64), fit.observations.camera)
    err = np.linalg.norm(uv[:, [20, 21]] - truth["uv"][:, [20, 21]], axis=-1)
    assert err.max() < MAX_WRIST_PX, f"fitted wrists vs rendered wrists: {err.round(1)} px"
    assert not fit.report["frames_without_person"]
    assert fit.report["decision"]["used"] is None  # two-handed by default
    files = {p.name for p in fit.out.iterdir()}
    assert {"params.npz", "fit.json", "losses.csv", "meshes", "avatar.glb", "overlay.mp4", "side_by_side.mp4",
            "report.json", "keypoints.npz"} <= files
    assert len(list((fit.out / "meshes").glob("*.obj"))) == T
    report = json.loads((fit.out / "report.json").read_text())
    assert report["frames"] == T and report["seconds_per_frame"]["fit"] > 0
    assert report["seconds_per_frame"]["detection"] > 0
    assert len(report["per_frame_reprojection_px"]["all"]) == T
    from dexavatar.video.io import read_frames

    frames, _ = read_frames(fit.out / "overlay.mp4", progress=False)
    assert frames.shape[0] == T and frames.shape[1:3] == fit.frames.shape[1:3]


def test_demo_clip_fit_stays_upright(fitted, clip):
    """The rendered signer is upright and faces the camera (orientation 0): so must the fit be,
    in every frame (the old initialisation, orientation free, pitched it over by ~80 degrees)."""
    from dexavatar.video.upright import body_tilt

    truth = body_tilt(clip[1]["params"]["global_orient"], clip[1]["params"]["body_pose"])
    assert np.allclose(truth["tilt_deg"], 0.0, atol=1e-4)
    o = fitted.report["orientation"]
    assert len(o["tilt_deg"]) == T and len(o["yaw_deg"]) == T and len(o["hips_used"]) == T
    assert max(o["tilt_deg"]) < 20.0, f"tilt from upright per frame: {o['tilt_deg']}"
    assert max(abs(y) for y in o["yaw_deg"]) < 20.0, f"turn away from the camera per frame: {o['yaw_deg']}"
    assert o["tilt_max_deg"] == max(o["tilt_deg"]) and o["held"] is True
    report = json.loads((fitted.out / "report.json").read_text())
    assert report["orientation"]["tilt_deg"] == o["tilt_deg"] and "tilt_median_deg" in report["orientation"]
    assert fitted.metrics()["tilt_max_deg"] == o["tilt_max_deg"]


@pytest.fixture(scope="module")
def tilted(env, shipped, body_model, tmp_path_factory):
    """A 4-frame clip of the signer leaning 15 degrees sideways (to the image left), fitted."""
    from dexavatar.video.demo import demo_clip
    from dexavatar.video.fit_video import VideoFitOptions, fit_video

    path, truth = demo_clip(tmp_path_factory.mktemp("tilted") / "tilted.mp4", body_model, frames=4,
                            tilt_deg=15.0, return_truth=True)
    options = VideoFitOptions(body_model=body_model, priors=shipped, progress=False, videos=True,
                              method_overrides=ITER)
    fit = fit_video(path, options=options, videos=False)  # a keyword replaces the option's field
    return fit, truth


#: report.json's keys (in order) and value types on the demo clip, dicts whose keys are frames,
#: flags or files only as "dict"; made from the report.json of the fit of ``fitted`` before the
#: report became a dataclass, so that the typed report writes the same file
REPORT_STRUCTURE = Path(__file__).parent / "fixtures" / "video_report_structure.json"
_VARIABLE_KEYS = {"flagged_frames", "flag_counts", "file_hashes"}


def _structure(d: dict) -> dict:
    return {k: _structure(v) if isinstance(v, dict) and k not in _VARIABLE_KEYS else type(v).__name__
            for k, v in d.items()}


def test_report_json_keeps_its_keys_and_types(fitted):
    """VideoReport.to_dict() is report.json, key for key in the same order and types as the
    dict the report was before; dict-style reads of the report give the same values."""
    from dexavatar.video.report import StepSeconds, VideoReport

    report = fitted.report
    assert isinstance(report, VideoReport) and isinstance(report.seconds, StepSeconds)
    on_disk = json.loads((fitted.out / "report.json").read_text())
    expected = json.loads(REPORT_STRUCTURE.read_text())
    assert _structure(on_disk) == expected
    assert list(_structure(on_disk)) == list(expected) and list(on_disk["seconds"]) == list(expected["seconds"])
    assert json.loads(json.dumps(report.to_dict())) == on_disk
    assert report["reprojection_px"] == on_disk["reprojection_px"] == {
        "all": report.reprojection_px.all, "body": report.reprojection_px.body, "hands": report.reprojection_px.hands}
    assert report.get("nothing") is None and "files" in report and "nothing" not in report
    with pytest.raises(KeyError):
        report["nothing"]


def test_report_without_out_has_no_file_keys(tilted):
    report = tilted[0].report
    assert "files" not in report and report.get("files", []) == [] and report.files is None
    assert list(report["seconds"]) == ["read", "detect", "init", "fit", "total"]


def test_fit_video_refuses_unknown_keywords():
    """A misspelt keyword fails at once, naming it and the valid ones; options are frozen."""
    import dataclasses

    from dexavatar.video.fit_video import VideoFitOptions, fit_video

    with pytest.raises(TypeError, match="'max_frame'.*valid: .*max_frames"):
        fit_video("nowhere.mp4", max_frame=3)
    with pytest.raises(TypeError, match="expects a VideoFitOptions"):
        fit_video("nowhere.mp4", options={"max_frames": 3})
    with pytest.raises(dataclasses.FrozenInstanceError):
        VideoFitOptions().stride = 2  # type: ignore[misc]
    with pytest.raises(TypeError):
        VideoFitOptions("dexavatar")  # type: ignore[misc]  # keyword-only


def test_tilted_clip_tilt_recovered(tilted):
    """The 15-degree lean is recovered (within 10 degrees, in the right direction), not forced to 0."""
    from dexavatar.video.upright import body_tilt, trunk_rotation

    fit, truth = tilted
    p = fit.result.params
    true_tilt = body_tilt(truth["params"]["global_orient"], truth["params"]["body_pose"])
    assert np.allclose(true_tilt["tilt_deg"], 15.0, atol=1e-3) and np.allclose(true_tilt["roll_deg"], 15.0, atol=1e-3)
    o = fit.report["orientation"]
    err = np.abs(np.asarray(o["tilt_deg"]) - 15.0)
    assert err.max() < 10.0, f"fitted tilt per frame {o['tilt_deg']} (true 15)"
    up_fit = trunk_rotation(p["global_orient"], p["body_pose"])[:, :, 1]
    up_true = trunk_rotation(truth["params"]["global_orient"], truth["params"]["body_pose"])[:, :, 1]
    angle = np.degrees(np.arccos(np.clip((up_fit * up_true).sum(-1), -1, 1)))
    assert angle.max() < 10.0, f"fitted vs true up axis: {angle.round(1)} degrees"
    assert min(o["roll_deg"]) > 5.0, f"the lean's direction: roll {o['roll_deg']} (true +15)"
    rep = fit.report["reprojection_px"]
    for part, bound in MAX_REPROJ.items():
        assert rep[part] < bound, f"reprojection {part}: {rep[part]:.2f} px (bound {bound})"


def test_no_person_and_corrupt_video(env, body_model, tmp_path):
    from dexavatar.video.fit_video import fit_video
    from dexavatar.video.io import write_video

    empty = tmp_path / "empty.mp4"
    write_video(np.full((4, 120, 160, 3), 128, np.uint8), empty, fps=10)
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="no person found in any of the 4 frames"):
        fit_video(empty, out=out, body_model=body_model, priors=env["priors"], progress=False)
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "staging folder left behind"
    existing = tmp_path / "existing"
    existing.mkdir()
    with pytest.raises(ValueError, match="no person"):
        fit_video(empty, out=existing, body_model=body_model, priors=env["priors"], progress=False)
    assert not list(existing.iterdir())
    bad = tmp_path / "corrupt.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42 this is not a video" * 10)
    with pytest.raises(ValueError, match="corrupt.mp4"):
        fit_video(bad, out=out, body_model=body_model, priors=env["priors"], progress=False)
    assert not out.exists()
    with pytest.raises(FileNotFoundError, match="no such file"):
        fit_video(tmp_path / "missing.mp4", out=out, body_model=body_model, progress=False)


def test_cli_fit_video(env, clip, tmp_path, capsys):
    from dexavatar.cli import main

    out = tmp_path / "cli_out"
    code = main(["fit-video", str(clip[0]), "--out", str(out), "--max-frames", "2", "--iterations", "2",
                 "--no-videos", "--no-progress", "--prior-budget", "tiny"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "2 frames" in captured.out and "reprojection" in captured.out and str(out) in captured.out
    assert (out / "params.npz").is_file() and (out / "avatar.glb").is_file() and not (out / "overlay.mp4").exists()
    code = main(["fit-video", str(tmp_path / "nope.mp4"), "--out", str(tmp_path / "o2")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error:") and "nope.mp4" in err[0]
    assert not (tmp_path / "o2").exists()


def test_notebook_runs(env, tmp_path):
    from dexavatar.experiments.runner import run_notebook

    rec = run_notebook("11_fit_your_video", results_root=tmp_path, progress=False,
                       overrides={"demo_frames": 3, "max_frames": 3, "iterations": 2, "n_strip": 3,
                                  "footage_framings": ["webcam"], "footage_frames": 4})
    assert rec.ok, rec.error_line
    metrics = json.loads((rec.results_dir / "metrics.json").read_text())
    assert metrics["frames"] == 3 and metrics["reprojection_px"]["all"] is not None
    assert metrics["reprojection_px"]["all"] < MAX_REPROJ["all"]
    assert metrics["tilt_max_deg"] < 20.0, metrics["tilt_max_deg"]
    assert (rec.results_dir / "figures" / "overlay_strip.png").is_file()
    # the footage benchmark's section: one framing, scored against its ground truth
    assert set(metrics["footage"]) == {"webcam"} and metrics["footage"]["webcam"]["frames"] == 4
    assert 0 < metrics["footage"]["webcam"]["UBody(-F) mm"] < 300
    assert (rec.results_dir / "tables" / "footage_table.csv").is_file()
    assert (rec.results_dir / "figures" / "footage_panel.png").is_file()
    # the frame slider over the fit (widgets.fit_viewer) ran under papermill: a widget output, saved in its first state
    executed = json.loads((rec.results_dir / "11_fit_your_video.ipynb").read_text(encoding="utf-8"))
    viewer = next(c for c in executed["cells"] if "widgets.fit_viewer(" in "".join(c["source"]))
    assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {}) for o in viewer["outputs"])


def test_two_runs_into_one_folder_leave_only_the_second(env, clip, body_model, tmp_path):
    """Issue 16, defect 2: a 1-frame run after a 4-frame run into the same --out left the first
    run's meshes/, avatar.glb and videos beside the new params.npz."""
    from dexavatar.staging import sha256_file
    from dexavatar.video.fit_video import fit_video

    out = tmp_path / "out"
    kw = dict(body_model=body_model, priors=env["priors"], progress=False, method_overrides={"lbfgs": {"iterations": 1}})
    fit_video(clip[0], out=out, max_frames=4, videos=False, **kw)
    assert len(list((out / "meshes").glob("*.obj"))) == 4 and (out / "avatar.glb").is_file()
    with pytest.raises(ValueError, match="earlier run; pass --overwrite"):  # its own output: only with overwrite
        fit_video(clip[0], out=out, max_frames=1, export=False, videos=False, **kw)
    assert len(list((out / "meshes").glob("*.obj"))) == 4
    second = fit_video(clip[0], out=out, max_frames=1, export=False, videos=False, overwrite=True, **kw)
    assert not (out / "meshes").exists() and not (out / "avatar.glb").exists()
    with np.load(out / "params.npz") as z:
        assert z["body_pose"].shape[0] == 1
    report = json.loads((out / "report.json").read_text())
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {"report.json", "run.json"}
    assert set(report["file_hashes"]) == on_disk
    assert all(sha256_file(out / f) == h for f, h in report["file_hashes"].items())
    assert second.files["report"] == out / "report.json"
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(ValueError, match="not a DexAvatar run"):  # a folder of other files: refused, untouched
        fit_video(clip[0], out=mine, max_frames=1, export=False, videos=False, **kw)
    assert (mine / "notes.txt").read_text() == "keep"


def test_fit_video_never_replaces_other_kit_outputs(tmp_path, capsys):
    """Issue 31: fit-video replaced any folder holding a run.json, so fitting a video into a
    `fit` output deleted its sign folders, and into a notebook's results folder its notebook.
    Refused (before anything is read) with the message `fit` gives, with or without --overwrite."""
    from dexavatar.cli import main
    from dexavatar.video.fit_video import fit_video

    fit_out = tmp_path / "fits"
    (fit_out / "A01").mkdir(parents=True)
    (fit_out / "run.json").write_text('{"run_id": "x", "kind": "fit", "files": {}}')
    (fit_out / "A01" / "fit.json").write_text("{}")
    results = tmp_path / "results" / "05_table1"
    results.mkdir(parents=True)
    (results / "run.json").write_text('{"run_id": "y", "kind": "run", "files": {}}')
    (results / "05_table1.ipynb").write_text("{}")
    for folder in (fit_out, results):
        before = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))
        for overwrite in (False, True):
            with pytest.raises(ValueError, match="not a DexAvatar run's outputs of this kind .no report.json."):
                fit_video(tmp_path / "clip.mp4", out=folder, overwrite=overwrite, progress=False)
            argv = ["fit-video", str(tmp_path / "clip.mp4"), "--out", str(folder)] + (["--overwrite"] if overwrite else [])
            assert main(argv) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and "never merged into or deleted" in err[0]
        assert sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")) == before
    # and the other way round: fit never replaces a fit-video output (run.json, report.json, fit.json)
    video_out = tmp_path / "video_fit"
    video_out.mkdir()
    for name in ("run.json", "report.json", "fit.json", "params.npz"):
        (video_out / name).write_text("{}")
    assert main(["fit", "synthetic:tiny", "--out", str(video_out), "--overwrite", "--method", "init_only",
                 "--no-progress"]) == 2
    assert "no */fit.json" in capsys.readouterr().err and len(list(video_out.iterdir())) == 4


def _mmpose_file(path, frames=3, far=None):
    """An MMPose --save-predictions file of a plausible upper body in a 640x480 image; ``far``:
    indices of points put at (10^6, 10^6) px in every frame."""
    rng = np.random.default_rng(0)
    entries = []
    for t in range(frames):
        xy = np.column_stack([rng.uniform(200, 440, 133), rng.uniform(100, 400, 133)])
        if far is not None:
            xy[far] = 1e6
        entries.append({"frame_id": t, "instances": [{"keypoints": xy.tolist(), "keypoint_scores": [0.9] * 133,
                                                      "bbox": [[0, 0, 640, 480]], "bbox_score": 1.0}]})
    path.write_text(json.dumps(entries))
    return path


def test_fit_video_checks_keypoint_ranges_as_fit_does(tmp_path, capsys):
    """Issue 31: fit-video fitted keypoints at 10^6 px (two points, or all of them), wrote every
    output and exited 0; fit refuses the same input. The same check (check_keypoint_range) and
    the same --offimage-keypoints choice now apply to fit-video's inputs."""
    from dexavatar.cli import main
    from dexavatar.video.inputs import load_video_input

    for far in ([9, 10], slice(None)):
        f = _mmpose_file(tmp_path / "kp.json", far=far)
        out = tmp_path / "out"
        assert main(["fit-video", str(f), "--out", str(out), "--image-size", "640x480", "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "far outside the 640x480 image in 3 frame(s)" in err[0], err
        assert "--offimage-keypoints drop" in err[0] and not out.exists()
    f = _mmpose_file(tmp_path / "kp.json", far=[9, 10])
    inp = load_video_input(f, image_size=(640, 480), offimage_keypoints="drop")
    assert inp["offimage_frames"] == inp.offimage_frames == [0, 1, 2] and inp.kind == "keypoints"
    assert (inp["keypoints"].conf[:, [9, 10]] == 0).all() and (inp["keypoints"].conf[:, :9] > 0).all()
    assert load_video_input(_mmpose_file(tmp_path / "ok.json"), image_size=(640, 480))["offimage_frames"] == []


def test_fit_video_reads_a_coco_wholebody_annotation_file(tmp_path):
    """A COCO-WholeBody annotation file (images + annotations) was taken for a Sapiens file ("expected
    a dict with 'instance_info'"); it is a clip, its images the frames in image-id order."""
    from dexavatar.io.detections import COCO_WHOLEBODY_PARTS
    from dexavatar.video.inputs import load_video_input

    mmpose = json.loads(_mmpose_file(tmp_path / "kp.json").read_text())
    images, annotations = [], []
    for entry in reversed(mmpose):  # listed last frame first: the image ids order the frames
        xy = np.asarray(entry["instances"][0]["keypoints"])
        triples = np.column_stack([xy, np.full(133, 2.0)])
        ann, start = {"id": 100 + entry["frame_id"], "image_id": 7 + entry["frame_id"], "category_id": 1}, 0
        for key, n in COCO_WHOLEBODY_PARTS:
            ann[key] = triples[start:start + n].ravel().tolist()
            start += n
        images.append({"id": 7 + entry["frame_id"], "width": 640, "height": 480})
        annotations.append(ann)
    coco = tmp_path / "person_keypoints_wholebody.json"
    coco.write_text(json.dumps({"images": images, "annotations": annotations}))
    got = load_video_input(coco)["keypoints"]
    want = load_video_input(tmp_path / "kp.json", image_size=(640, 480))["keypoints"]
    assert got.layout == "coco_wholebody" and got.image_size == (640, 480) and got.frame_ids == [7, 8, 9]
    np.testing.assert_array_equal(got.xy, want.xy)
    annotations.append(dict(annotations[0], id=999))  # a second person in image 9
    coco.write_text(json.dumps({"images": images, "annotations": annotations}))
    with pytest.raises(ValueError, match="image 9 has 2 person annotations; fit-video fits one signer a frame"):
        load_video_input(coco)
