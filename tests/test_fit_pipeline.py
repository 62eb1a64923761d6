"""Fit outputs on disk, the method-run pipeline and the `dexavatar fit` / `evaluate` commands."""
from __future__ import annotations

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def preset(no_prior_preset):
    return no_prior_preset


@pytest.fixture(scope="module")
def tiny_source(body_model):
    from dexavatar.experiments.fitting_runs import synthetic_source

    return synthetic_source("tiny", body_model)


def test_save_and_load_round_trip(tmp_path, body_model, tiny_source, preset):
    from dexavatar.fitting.fit import fit_signs
    from dexavatar.fitting.outputs import load_fit, save_fit

    obs = tiny_source.observations[0]
    res = fit_signs([obs], str(preset), body_model, progress=False)[0]
    folder = save_fit(res, tmp_path, body_model, meshes=True, overlays=True, observations=obs)
    assert (folder / "params.npz").exists() and (folder / "losses.csv").exists()
    objs = sorted((folder / "meshes").glob("*.obj"))
    assert len(objs) == obs.num_frames
    assert len(sorted((folder / "overlays").glob("*.png"))) == obs.num_frames
    back = load_fit(folder)
    for k, v in res.params.items():
        np.testing.assert_allclose(back.params[k], v, err_msg=k)
    assert back.flags == res.flags and back.method == res.method
    assert back.camera.fx == pytest.approx(obs.camera.fx) and back.camera.width == obs.camera.width
    assert len(back.history) == len(res.history)
    from dexavatar.evaluation.folders import read_obj_vertices
    from dexavatar.fitting.fit import fit_vertices

    np.testing.assert_allclose(read_obj_vertices(objs[1]), fit_vertices(res, body_model)[1], atol=2e-6)
    with pytest.raises(FileNotFoundError, match="params.npz"):
        load_fit(tmp_path / "nothing")


def test_run_method_scores_caches_and_reuses(tmp_path, monkeypatch, body_model, tiny_source, preset):
    from dexavatar.experiments.fitting_runs import compare_methods, decision_report, run_method

    monkeypatch.setenv("DEXAVATAR_RESULTS", str(tmp_path))
    first = run_method(str(preset), tiny_source, body_model, progress=False)
    assert not first.reused and (first.folder / "run.json").exists()
    t = first.evaluation.table.iloc[0]
    assert np.isfinite([t["UBody(-F)"], t["LHand"], t["RHand"]]).all()
    again = run_method(str(preset), tiny_source, body_model, progress=False)
    assert again.reused and again.evaluation.table.equals(first.evaluation.table)
    table, runs = compare_methods(["init_only", str(preset)], tiny_source, body_model, progress=False)
    assert list(table.index) == ["init-only", "test preset"]
    assert (table["UBody(-F)"] > 0).all()
    rep = decision_report(tiny_source)
    assert rep["one_handed_signs"] == 1 and rep["released_rule"]["n"] == 1


def test_subset_keeps_ground_truth_aligned(body_model, tiny_source):
    sub = tiny_source.subset([2])
    assert [s["name"] for s in sub.signs] == [tiny_source.signs[2]["name"]]
    np.testing.assert_array_equal(sub.gt(0), tiny_source.gt(2))
    assert sub.key != tiny_source.key


def test_cli_fit_and_evaluate(tmp_path, body_model, preset, capsys):
    from dexavatar.cli import main
    from dexavatar.synthetic.eval_export import export_eval_set
    from dexavatar.synthetic.eval_set import EvalSetConfig, generate_eval_set

    es = generate_eval_set(EvalSetConfig.tiny(num_signs=2, frames_per_sign=3), body_model)
    root = tmp_path / "sgnify"
    export_eval_set(es, root, body_model, meshes=True, progress=False)
    out = tmp_path / "fits"
    assert main(["fit", str(root), "--out", str(out), "--method", str(preset), "--meshes", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "reprojection" in printed and "s/frame" in printed
    for s in es.signs:
        assert len(list((out / s["name"] / "meshes").glob("*.obj"))) == 3
    ev_out = tmp_path / "eval"
    assert main(["evaluate", str(out), str(root), "--out", str(ev_out)]) == 0
    metrics = json.loads((ev_out / "metrics.json").read_text())
    assert "UBody(-F)" in json.dumps(metrics)
    # a missing input: one error line, exit code 2
    assert main(["fit", str(tmp_path / "nope"), "--out", str(out)]) == 2
    assert "error:" in capsys.readouterr().err
    assert main(["fit", str(root), "--out", str(out), "--method", "no_such_preset"]) == 2
    assert "no method preset" in capsys.readouterr().err


def _shift_frames(root, sign, offset):
    """Renumber sign ``sign`` of an SGNify-layout folder: every frame ``f`` becomes ``f + offset``
    (keypoints, SMPLer-X, HaMeR, ground truth, segment.json), as a clip cut from a longer video."""
    import re

    sdir = root / sign
    kp = sdir / "keypoints" / f"{sign}.json"
    entries = json.loads(kp.read_text())
    for e in entries:
        e["frame_id"] += offset
    kp.write_text(json.dumps(entries))
    for sub, width in (("gt_meshes", 6), ("hamer", 6), ("smplerx/smplx", 5), ("smplerx/meta", 5)):
        files = sorted((sdir / sub).iterdir(), key=lambda p: -int(re.match(r"\d+", p.name).group()) * offset)
        for p in files:  # farthest first: a renamed file never lands on one not yet renamed
            m = re.match(r"(\d+)(.*)", p.name)
            p.rename(p.with_name(f"{int(m.group(1)) + offset:0{width}d}{m.group(2)}"))
    seg = json.loads((root / "segment.json").read_text())
    seg[sign] = [seg[sign][0] + offset, seg[sign][1] + offset]
    (root / "segment.json").write_text(json.dumps(seg))


def test_fit_meshes_then_evaluate_on_any_frame_numbers(tmp_path, body_model, preset, capsys):
    """Issue 31: fit --meshes named the meshes 0, 1, 2 by position, so fit then evaluate failed
    on a segment starting at frame 1 ('missing frame' / 'extra frame') and with --allow-missing
    scored the fit of frame 2 against the ground truth of frame 1; a frame id 10^7 was written as
    000003.obj. Now the meshes carry the segment's frame numbers and the scores equal those of
    the same data numbered from 0."""
    import shutil

    import pandas as pd

    from dexavatar.cli import main
    from dexavatar.synthetic.eval_export import export_eval_set
    from dexavatar.synthetic.eval_set import EvalSetConfig, generate_eval_set

    es = generate_eval_set(EvalSetConfig.tiny(num_signs=2, frames_per_sign=3), body_model)
    plain, shifted = tmp_path / "plain", tmp_path / "shifted"
    export_eval_set(es, plain, body_model, meshes=True, progress=False)
    shutil.copytree(plain, shifted)
    a = next(s["name"] for s in es.signs if not s["one_handed"])  # its keypoints: the segment's frames
    b = next(s["name"] for s in es.signs if s["one_handed"])      # the whole track around the segment
    start = {s: json.loads((plain / "segment.json").read_text())[s][0] for s in (a, b)}
    assert start[a] > 1 and start[b] > 1  # the export numbers the frames as in the sign's sequence
    _shift_frames(shifted, a, 1 - start[a])            # the segment starts at frame 1
    _shift_frames(shifted, b, 10 ** 7 - start[b])      # frame numbers past 6 digits
    tables = {}
    for root in (plain, shifted):
        out, ev = tmp_path / f"fits_{root.name}", tmp_path / f"eval_{root.name}"
        assert main(["fit", str(root), "--out", str(out), "--method", str(preset), "--meshes", "--no-progress"]) == 0
        assert main(["evaluate", str(out), str(root), "--out", str(ev)]) == 0, capsys.readouterr().err
        tables[root.name] = pd.read_csv(ev / "evaluation_per_sign.csv", index_col=0)
        meta = json.loads((out / a / "fit.json").read_text())
        with np.load(out / a / "params.npz") as z:
            assert meta["frame_ids"] == z["frame_ids"].tolist()
    names = {s: sorted(p.name for p in (tmp_path / "fits_shifted" / s / "meshes").glob("*.obj")) for s in (a, b)}
    assert names[a] == ["000001.obj", "000002.obj", "000003.obj"]
    assert names[b] == ["10000000.obj", "10000001.obj", "10000002.obj"]
    pd.testing.assert_frame_equal(tables["plain"], tables["shifted"])
