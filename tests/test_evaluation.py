"""Evaluation protocol (docs/conventions.md): TR-V2V, the one-handed rule, pooling, folder evaluation,
and the paper's numbers (§4.8). Fixtures are built here (tiny arrays, or a few .obj files of the
open model in tmp_path)."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from dexavatar.evaluation import (
    REGIONS,
    EvaluationInputError,
    evaluate_command,
    evaluate_folders,
    evaluate_sequences,
    mpjpe,
    mpvpe,
    paper_table,
    read_obj_vertices,
    sign_regions,
    tr_v2v,
    tr_v2v_sums,
    with_paper_rows,
)
from dexavatar.evaluation.paper import PAPER_TABLES


# --------------------------------------------------------------------------- TR-V2V by hand
def test_tr_v2v_matches_hand_computation():
    # 5 vertices, 2 frames; region A = {0, 1}, region B = {2, 3, 4}. Metres in, mm out.
    gt = np.zeros((2, 5, 3))
    pred = np.zeros((2, 5, 3))
    # frame 0, A: gt (0,0,0),(2mm,0,0) -> centred (-1,0,0),(1,0,0) mm;
    #             pred shifted by (1,1,1) m and spread to 4 mm -> centred (-2,0,0),(2,0,0) mm.
    gt[0, 1] = [0.002, 0, 0]
    pred[0, 0] = [1.0, 1.0, 1.0]
    pred[0, 1] = [1.004, 1.0, 1.0]
    # frame 0, B: identical -> 0.  frame 1, A: identical -> 0.
    gt[0, 2:5] = pred[0, 2:5] = [[0, 0, 0], [0, 0.003, 0], [0, 0, 0.003]]
    # frame 1, B: gt all at the origin; pred (3mm,0,0),(0,0,0),(0,0,0): centroid (1mm,0,0)
    #             -> centred (2,0,0),(-1,0,0),(-1,0,0) mm -> errors 2, 1, 1 mm.
    pred[1, 2] = [0.003, 0, 0]
    regions = {"A": np.array([0, 1]), "B": np.array([2, 3, 4])}

    sums = tr_v2v_sums(pred, gt, regions)
    assert sums["A"][0] == pytest.approx(1.0 + 1.0) and sums["A"][1] == 2 * 2
    assert sums["B"][0] == pytest.approx(2.0 + 1.0 + 1.0) and sums["B"][1] == 2 * 3
    means = tr_v2v(pred, gt, regions)
    assert means["A"] == pytest.approx(0.5) and means["B"] == pytest.approx(4.0 / 6.0)
    # boolean masks give the same
    masks = {k: np.isin(np.arange(5), v) for k, v in regions.items()}
    assert tr_v2v_sums(pred, gt, masks)["B"] == pytest.approx(sums["B"])


def test_tr_v2v_translation_invariant_deformation_not():
    rng = np.random.default_rng(0)
    T, V = 4, 30
    gt = rng.normal(size=(T, V, 3)) * 0.1
    pred = gt + rng.normal(size=(T, V, 3)) * 0.005
    regions = {"all": np.arange(V), "a": np.arange(0, 10), "b": np.arange(10, 30, 2)}
    base = tr_v2v(pred, gt, regions)
    moved = pred + rng.normal(size=(T, 1, 3)) * 3.0  # any translation, per frame, whole mesh
    for k, v in tr_v2v(moved, gt, regions).items():
        assert v == pytest.approx(base[k], rel=1e-9, abs=1e-9), k
    deformed = pred.copy()
    deformed[:, 0:10] *= 1.2  # scale region a about the origin: not a translation
    deformed[:, 10:30] += rng.normal(size=(T, 20, 3)) * 0.01
    for k, v in tr_v2v(deformed, gt, regions).items():
        assert abs(v - base[k]) > 0.1, k


def test_non_finite_prediction_names_frames():
    gt = np.zeros((5, 4, 3))
    pred = gt.copy()
    pred[3, 1, 0] = np.nan
    pred[4, 2, 2] = np.inf
    with pytest.raises(ValueError, match=r"frame index 3, 4"):
        tr_v2v_sums(pred, gt, {"x": np.arange(4)})


def test_mpjpe_mpvpe():
    gt = np.zeros((2, 3, 3))
    gt[:, 1] = [0.01, 0, 0]
    pred = gt + np.array([5.0, 0, 0])          # pure translation
    pred[:, 2] += [0, 0.003, 0]                # one joint 3 mm off
    assert mpjpe(pred, gt) == pytest.approx(1.0)            # (0 + 0 + 3) / 3 mm, pelvis-aligned
    assert mpjpe(pred, gt, align="none") > 4000
    # centroid alignment: offset (0,1,0) mm is removed -> errors |(0,-1,0)|,|(0,-1,0)|,|(0,2,0)|
    assert mpvpe(pred, gt) == pytest.approx((1 + 1 + 2) / 3)
    with pytest.raises(ValueError, match="align"):
        mpvpe(pred, gt, align="procrustes")


# --------------------------------------------------------------------------- one-handed rule
def test_one_handed_rule_on_the_open_model(body_model):
    from dexavatar.body_model.regions import vertex_regions

    masks = vertex_regions(body_model)
    left, right = set(np.flatnonzero(masks["LHand"])), set(np.flatnonzero(masks["RHand"]))
    two = sign_regions(masks, one_handed=False)
    assert list(two) == list(REGIONS)
    for r in REGIONS:
        assert set(two[r]) == set(np.flatnonzero(masks[r])), r

    for dominant, gone, kept, gone_ids in (("right", "LHand", "RHand", left), ("left", "RHand", "LHand", right)):
        one = sign_regions(masks, one_handed=True, dominant=dominant)
        assert gone not in one and kept in one
        for r, idx in one.items():
            s = set(idx)
            assert not (s & gone_ids), (dominant, r)
            assert s == set(np.flatnonzero(masks[r])) - gone_ids, (dominant, r)
        assert len(one["FBody"]) == body_model.num_vertices - len(gone_ids)
        assert set(one[kept]) == set(np.flatnonzero(masks[kept]))
    with pytest.raises(ValueError, match="dominant"):
        sign_regions(masks, True, dominant="both")


# --------------------------------------------------------------------------- pooling
def _tiny_regions():
    # 4 vertices: 0,1 left hand, 2,3 right hand; everything is upper body.
    def m(*ids):
        return np.isin(np.arange(4), ids)

    return {"FBody": m(0, 1, 2, 3), "UBody": m(0, 1, 2, 3), "UBody(-H)": m(0, 1, 2, 3),
            "UBody(-F)": m(0, 1, 2, 3), "LHand": m(0, 1), "RHand": m(2, 3)}


def _spread(T, d_mm):
    """gt / pred (T, 4, 3): each hand pair at +-5 cm; the prediction spreads every vertex d_mm
    further from its hand's centre along x, so each hand vertex has error d_mm."""
    gt = np.zeros((T, 4, 3))
    gt[:, [0, 2], 0], gt[:, [1, 3], 0] = -0.05, 0.05
    gt[:, 2:, 1] = 1.0
    pred = gt.copy()
    d = d_mm / 1000.0
    pred[:, [0, 2], 0] -= d
    pred[:, [1, 3], 0] += d
    return pred, gt


def test_pooling_weights_by_vertex_frame_samples():
    regions = _tiny_regions()
    pa, ga = _spread(1, 1.0)   # 1 frame, 1 mm
    pb, gb = _spread(3, 3.0)   # 3 frames, 3 mm
    signs = [dict(name="A", one_handed=False, dominant="right", regions=regions),
             dict(name="B", one_handed=False, dominant="right", regions=regions)]
    ev = evaluate_sequences({"A": pa, "B": pb}, {"A": ga, "B": gb}, signs)
    assert ev.per_sign.loc["A", "LHand"] == pytest.approx(1.0)
    assert ev.per_sign.loc["B", "LHand"] == pytest.approx(3.0)
    # pooled: (1 frame * 2 vertices * 1 mm + 3 * 2 * 3) / (2 + 6) = 2.5, not the sign mean 2.0
    assert ev.table.loc["all", "LHand"] == pytest.approx(2.5)
    assert ev.table.loc["all", "RHand"] == pytest.approx(2.5)
    assert ev.samples["LHand"] == 8 and ev.table.loc["all", "frames"] == 4
    assert list(ev.per_sign["frames"]) == [1, 3]
    assert "MPJPE" not in ev.table.columns
    d = ev.to_dict()
    json.dumps(d)
    assert d["metrics"]["LHand"] == pytest.approx(2.5) and d["per_sign"]["B"]["frames"] == 3

    # a one-handed (right-dominant) sign contributes no LHand samples
    signs[1]["one_handed"] = True
    ev1 = evaluate_sequences({"A": pa, "B": pb}, {"A": ga, "B": gb}, signs)
    assert ev1.table.loc["all", "LHand"] == pytest.approx(1.0) and ev1.samples["LHand"] == 2
    assert np.isnan(ev1.per_sign.loc["B", "LHand"])
    assert ev1.samples["FBody"] == 4 * 1 + 2 * 3


def test_evaluate_sequences_errors_and_joints():
    regions = _tiny_regions()
    p, g = _spread(2, 1.0)
    sign = dict(name="A", one_handed=False, regions=regions)
    with pytest.raises(ValueError, match=r"'A'.*\(2, 4, 3\).*\(3, 4, 3\)"):
        evaluate_sequences({"A": p}, {"A": np.concatenate([g, g[:1]])}, [sign])
    with pytest.raises(ValueError, match=r"missing sign\(s\) \['A'\]"):
        evaluate_sequences({"B": p}, {"A": g}, [sign])
    with pytest.raises(ValueError, match=r"extra sign\(s\) \['C'\]"):
        evaluate_sequences({"A": p, "C": p}, {"A": g}, [sign])
    bad = p.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"'A'.*frame index 1"):
        evaluate_sequences({"A": bad}, {"A": g}, [sign])
    joints = dict(sign, pred_joints=np.zeros((2, 3, 3)), gt_joints=np.full((2, 3, 3), 0.001))
    ev = evaluate_sequences({"A": p}, {"A": g}, [joints])
    assert ev.table.loc["all", "MPJPE"] == pytest.approx(0.0)  # pelvis alignment removes the offset


# --------------------------------------------------------------------------- folders
SIGNS = {"Hallo": (False, 3, 5), "Danke": (True, 0, 1)}  # name: (one_handed, start, end)


def _write_obj(path, vertices, faces):
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(vertices, faces, process=False).export(path)


@pytest.fixture(scope="module")
def sgnify_gt(tmp_path_factory, body_model):
    """A 2-sign SGNify folder with open-model meshes: Hallo (two-handed, frames 3-4), Danke (one-handed, frame 0)."""
    import torch

    root = tmp_path_factory.mktemp("sgnify")
    (root / "signs.txt").write_text("".join(f"{s} {'0' if one else '~0'}\r\n" for s, (one, _, _) in SIGNS.items()))
    (root / "segment.json").write_text(json.dumps({s: [a, b] for s, (_, a, b) in SIGNS.items()}))
    gen = torch.Generator().manual_seed(0)
    faces = body_model.faces_np
    for s, (_, a, b) in SIGNS.items():
        n = b - a
        with torch.no_grad():
            out = body_model(body_pose=0.2 * torch.randn(n, 21, 3, generator=gen),
                             right_hand_pose=0.3 * torch.randn(n, 15, 3, generator=gen),
                             transl=torch.randn(n, 3, generator=gen))
        for i, f in enumerate(range(a, b)):
            _write_obj(root / s / "gt_meshes" / f"{f:06d}.obj", out.vertices[i].numpy(), faces)
    return root


def _copy_predictions(gt_root, dest):
    """Predictions = ground truth; Hallo in the flat layout, Danke in the meshes/ layout."""
    shutil.copytree(gt_root / "Hallo" / "gt_meshes", dest / "Hallo")
    shutil.copytree(gt_root / "Danke" / "gt_meshes", dest / "Danke" / "meshes")
    return dest


def test_obj_reader_keeps_trimesh_vertex_order(sgnify_gt):
    import trimesh

    p = sgnify_gt / "Hallo" / "gt_meshes" / "000003.obj"
    ours = read_obj_vertices(p)
    theirs = np.asarray(trimesh.load(p, process=False, force="mesh").vertices)
    assert ours.shape == (13718, 3)
    np.testing.assert_allclose(ours, theirs, atol=1e-7)


def test_evaluate_folders_zero_and_perturbed(sgnify_gt, tmp_path, body_model):
    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    ev = evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    assert ev.table.loc["all", "frames"] == 3 and list(ev.per_sign.index) == ["Hallo", "Danke"]
    for r in REGIONS + ("MPVPE",):
        assert ev.table.loc["all", r] == pytest.approx(0.0, abs=1e-3), r
    assert bool(ev.per_sign.loc["Danke", "one_handed"]) and np.isnan(ev.per_sign.loc["Danke", "LHand"])

    # perturb the right hand of one predicted frame
    from dexavatar.body_model.regions import vertex_regions

    rhand = vertex_regions(body_model)["RHand"]
    f = pred / "Hallo" / "000004.obj"
    v = read_obj_vertices(f)
    v[rhand] += np.random.default_rng(1).normal(size=(int(rhand.sum()), 3)) * 0.01
    _write_obj(f, v, body_model.faces_np)
    ev2 = evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    assert ev2.per_sign.loc["Hallo", "RHand"] > 1.0 and ev2.table.loc["all", "RHand"] > 1.0
    assert ev2.per_sign.loc["Hallo", "LHand"] == pytest.approx(0.0, abs=1e-3)
    assert ev2.per_sign.loc["Danke", "RHand"] == pytest.approx(0.0, abs=1e-3)


def test_evaluate_folders_missing_and_extra_frames(sgnify_gt, tmp_path, body_model):
    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    (pred / "Hallo" / "000004.obj").unlink()
    with pytest.raises(EvaluationInputError, match=r"missing frame: Hallo/000004\.obj"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    ev = evaluate_folders(pred, sgnify_gt, model=body_model, allow_missing=True, progress=False)
    assert ev.missing == {"Hallo": [4]} and ev.table.loc["all", "frames"] == 2

    pred2 = _copy_predictions(sgnify_gt, tmp_path / "pred2")
    shutil.copy(pred2 / "Danke" / "meshes" / "000000.obj", pred2 / "Danke" / "meshes" / "000007.obj")
    with pytest.raises(EvaluationInputError, match=r"extra frame.*Danke/meshes/000007\.obj"):
        evaluate_folders(pred2, sgnify_gt, model=body_model, progress=False)

    pred3 = tmp_path / "pred3"
    shutil.copytree(sgnify_gt / "Hallo" / "gt_meshes", pred3 / "Hallo")
    with pytest.raises(EvaluationInputError) as e:
        evaluate_folders(pred3, sgnify_gt, model=body_model, progress=False)
    assert "missing sign folder: Danke/" in str(e.value) and "1 problem" in str(e.value)


def test_evaluate_folders_wrong_vertex_count(sgnify_gt, tmp_path, body_model):
    import trimesh

    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    box = trimesh.creation.box()
    _write_obj(pred / "Hallo" / "000003.obj", box.vertices, box.faces)
    with pytest.raises(EvaluationInputError, match=r"000003\.obj: 8 vertices.*has 13718.*model the meshes came from"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)


def test_evaluate_command(sgnify_gt, tmp_path, body_model, monkeypatch, capsys):
    import dexavatar.evaluation.folders as folders

    monkeypatch.setattr(folders, "_resolve_model", lambda m: body_model)
    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    out = tmp_path / "out"
    assert evaluate_command(pred, sgnify_gt, out=out) == 0
    text = capsys.readouterr().out
    assert "| set |" in text and "UBody(-F)" in text
    for name in ("evaluation.csv", "evaluation_per_sign.csv", "metrics.json"):
        assert (out / name).is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["metrics"]["frames"] == 3 and metrics["per_sign"]["Danke"]["LHand"] is None

    (pred / "Hallo" / "000003.obj").unlink()
    assert evaluate_command(pred, sgnify_gt) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Hallo/000003.obj" in err[0]


# --------------------------------------------------------------------------- paper numbers
def test_paper_tables_and_side_by_side():
    t1 = paper_table("table1")
    assert list(t1.columns) == ["UBody(-F)", "LHand", "RHand"] and len(t1) == 9
    assert t1.loc["DexAvatar", "UBody(-F)"] == 30.13 and t1.loc["FrankMoCap", "LHand"] == 20.47
    assert paper_table("table2").loc["BP_f", "UBody(-H)"] == 41.35
    assert paper_table("table3").loc["HP_f+bio", "RHand"] == 13.08
    assert paper_table("tableS3").loc["HP_u", "RHand"] == 14.53
    assert set(PAPER_TABLES) == {"table1", "table2", "table3", "tableS3"}
    with pytest.raises(KeyError):
        paper_table("table9")

    import pandas as pd

    kit = pd.DataFrame({"UBody(-F)": [1.0], "LHand": [2.0], "RHand": [3.0], "MPVPE": [4.0]}, index=["DexAvatar"])
    both = with_paper_rows(kit, "table1")
    assert list(both.columns) == ["source", "UBody(-F)", "LHand", "RHand"]
    assert (both["source"] == "paper").sum() == 9
    mine = both[both["source"] == "kit (embedded synthetic data)"]
    assert list(mine.index) == ["DexAvatar"] and mine.iloc[0]["LHand"] == 2.0


def test_problem_listing_is_capped(tmp_path):
    # existence checks run before any mesh is read, so empty files suffice here
    gt = tmp_path / "gt"
    (gt / "Long" / "gt_meshes").mkdir(parents=True)
    (gt / "signs.txt").write_text("Long ~0\n")
    (gt / "segment.json").write_text(json.dumps({"Long": [0, 12]}))
    for f in range(12):
        (gt / "Long" / "gt_meshes" / f"{f:06d}.obj").touch()
    (tmp_path / "pred" / "Long").mkdir(parents=True)
    with pytest.raises(EvaluationInputError) as e:
        evaluate_folders(tmp_path / "pred", gt, model=object(), progress=False)
    msg = str(e.value)
    assert "12 problem(s)" in msg and "Long/000009.obj" in msg and "Long/000010.obj" not in msg
    assert "... and 2 more" in msg


def test_evaluate_refuses_meshes_of_another_run(sgnify_gt, tmp_path, body_model):
    """Issue 16, defect 1: a fit without --meshes into a folder that held another run's meshes
    was scored on those stale meshes. fit.json lists its run's files with SHA-256 and the run id."""
    from dexavatar.staging import file_hashes

    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    shutil.move(str(pred / "Hallo"), str(tmp_path / "hallo_meshes"))
    (pred / "Hallo").mkdir()
    shutil.move(str(tmp_path / "hallo_meshes"), str(pred / "Hallo" / "meshes"))
    for sign in ("Hallo", "Danke"):  # what `dexavatar fit --meshes` records
        (pred / sign / "fit.json").write_text(json.dumps({"run_id": "run1", "files": file_hashes(pred / sign)}))
    (pred / "run.json").write_text(json.dumps({"run_id": "run1"}))
    assert evaluate_folders(pred, sgnify_gt, model=body_model, progress=False).table.loc["all", "frames"] == 3

    # a later fit of Hallo without meshes (fit.json lists no meshes) beside the old run's meshes
    (pred / "Hallo" / "fit.json").write_text(json.dumps({"run_id": "run1", "files": {"params.npz": "0" * 64}}))
    with pytest.raises(EvaluationInputError, match=r"Hallo/meshes/000003.obj: not written by the fit"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    # a mesh changed after the fit, and a sign from another run
    (pred / "Hallo" / "fit.json").write_text(json.dumps({"run_id": "run1", "files": file_hashes(pred / "Hallo")}))
    with open(pred / "Danke" / "meshes" / "000000.obj", "a") as fh:
        fh.write("# edited\n")
    with pytest.raises(EvaluationInputError, match=r"Danke/meshes/000000.obj: changed since"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    (pred / "Danke" / "fit.json").write_text(json.dumps({"run_id": "run2", "files": file_hashes(pred / "Danke")}))
    with pytest.raises(EvaluationInputError, match=r"run run1 \(named by run.json\): Hallo; run run2: Danke"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)


def test_evaluate_never_mixes_runs(sgnify_gt, tmp_path, body_model, capsys):
    """Issue 31: sign folders copied from different runs and methods were pooled into one table
    without a word when the prediction folder had no run.json. Each sign's fit.json run must
    agree with the others' and with run.json's; --allow-mixed scores them knowingly."""
    from dexavatar.cli import main
    from dexavatar.staging import file_hashes

    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    for sign, run, method in (("Hallo", "runA", "DexAvatar"), ("Danke", "runB", "SMPLify-X")):
        (pred / sign / "fit.json").write_text(json.dumps({"run_id": run, "method": method,
                                                          "files": file_hashes(pred / sign)}))
    with pytest.raises(EvaluationInputError) as err:  # no run.json: refused all the same
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    msg = str(err.value)
    assert "2 different runs" in msg and "run runA (method DexAvatar): Hallo" in msg
    assert "run runB (method SMPLify-X): Danke" in msg and "--allow-mixed" in msg
    ev = evaluate_folders(pred, sgnify_gt, model=body_model, progress=False, allow_mixed=True)
    assert ev.table.loc["all", "frames"] == 3 and ev.info["runs"] == {"runA": ["Hallo"], "runB": ["Danke"]}
    assert ev.info["mixed_runs"] is True
    out = tmp_path / "ev"
    assert main(["evaluate", str(pred), str(sgnify_gt), "--out", str(out)]) == 2
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert len(err_lines) == 1 and "runA" in err_lines[0] and "runB" in err_lines[0] and not out.exists()
    assert main(["evaluate", str(pred), str(sgnify_gt), "--allow-mixed", "--out", str(out)]) == 0
    assert "--allow-mixed: the signs come from 2 runs" in capsys.readouterr().out
    assert json.loads((out / "metrics.json").read_text())["info"]["runs"] == {"runA": ["Hallo"], "runB": ["Danke"]}
    # a sign of unknown origin beside a fit's sign, and one run with run.json: fine
    (pred / "Danke" / "fit.json").unlink()
    with pytest.raises(EvaluationInputError, match=r"run none \(no fit.json\): Danke"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)
    (pred / "Danke" / "fit.json").write_text(json.dumps({"run_id": "runA", "files": file_hashes(pred / "Danke")}))
    (pred / "run.json").write_text(json.dumps({"run_id": "runA"}))
    assert evaluate_folders(pred, sgnify_gt, model=body_model, progress=False).info["mixed_runs"] is False
    (pred / "run.json").write_text(json.dumps({"run_id": "runC"}))  # signs agree, run.json does not
    with pytest.raises(EvaluationInputError, match=r"run runA \(method DexAvatar\): Hallo, Danke; run runC \(named by run.json\): no sign"):
        evaluate_folders(pred, sgnify_gt, model=body_model, progress=False)


def test_evaluate_out_never_replaces_what_evaluate_did_not_write(sgnify_gt, tmp_path, body_model, monkeypatch, capsys):
    """--out naming a notebook's results folder (its own metrics.json) is refused, untouched; an
    earlier evaluation is replaced whole only with --overwrite."""
    import dexavatar.evaluation.folders as folders
    from dexavatar.cli import main

    monkeypatch.setattr(folders, "_resolve_model", lambda m: body_model)
    pred = _copy_predictions(sgnify_gt, tmp_path / "pred")
    notebook = tmp_path / "results" / "06_main_table"
    notebook.mkdir(parents=True)
    (notebook / "metrics.json").write_text('{"kept": 1}')
    assert main(["evaluate", str(pred), str(sgnify_gt), "--out", str(notebook), "--overwrite"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(notebook) in err[0] and "never" in err[0]
    assert (notebook / "metrics.json").read_text() == '{"kept": 1}' and not (notebook / "evaluation.csv").exists()

    out = tmp_path / "scores"
    assert main(["evaluate", str(pred), str(sgnify_gt), "--out", str(out)]) == 0
    (out / "evaluation_per_sign.csv").write_text("an earlier evaluation")
    (out / "notes.txt").write_text("left by hand")
    assert main(["evaluate", str(pred), str(sgnify_gt), "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err and (out / "notes.txt").exists()
    assert main(["evaluate", str(pred), str(sgnify_gt), "--out", str(out), "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["evaluation.csv", "evaluation_per_sign.csv", "metrics.json",
                                                     "run.json"]
    assert "Hallo" in (out / "evaluation_per_sign.csv").read_text()
