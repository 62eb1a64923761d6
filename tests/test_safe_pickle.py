"""No data file runs code: every pickle the kit reads goes through the allow-list of
dexavatar.safe_pickle (motion .pkl, the region files, object arrays in .npz). Each malicious
file below would run ``touch MARKER`` if unpickled with the standard unpickler."""
from __future__ import annotations

import os
import pickle
from collections import OrderedDict

import numpy as np
import pytest

from dexavatar.io.motion import load_amass_npz, load_motion, load_signavatars_pkl
from dexavatar.safe_pickle import UnsafePickleError, load_pickle, loads_pickle


class _Touch:
    """Unpickles to ``os.system("touch PATH")``."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return os.system, (f"touch {self.path}",)


def _clip(T=4):
    return np.zeros((T, 182), np.float32)


def test_pickle_that_runs_a_command_is_refused(tmp_path):
    marker = tmp_path / "ran"
    f = tmp_path / "clip.pkl"
    f.write_bytes(pickle.dumps({"smplx": _Touch(marker), "fps": 30}))
    for loader in (load_motion, load_signavatars_pkl):
        with pytest.raises(ValueError, match=r"(posix|os)\.system") as err:
            loader(f)
        assert str(f) in str(err.value) and "refused" in str(err.value)
    assert not marker.exists()


def test_other_callables_are_refused(tmp_path):
    for payload in (pickle.dumps(eval), pickle.dumps(getattr), pickle.dumps(OrderedDict.fromkeys),
                    b"cbuiltins\nexec\n(S'x=1'\ntR.", b"csubprocess\nPopen\n."):
        with pytest.raises(UnsafePickleError, match="refused to unpickle"):
            loads_pickle(payload, source="probe")


def test_joblib_pickle_that_runs_a_command_is_refused(tmp_path):
    joblib = pytest.importorskip("joblib")
    marker = tmp_path / "ran"
    good, bad = tmp_path / "good.pkl", tmp_path / "bad.pkl"
    cols = np.arange(4 * 182, dtype=np.float32).reshape(4, 182)
    joblib.dump({"smplx": cols, "fps": 25}, good, compress=3)  # the way SignAvatars' files are written
    s = load_signavatars_pkl(good)
    assert s.fps == 25 and s.num_frames == 4
    joblib.dump({"smplx": cols, "extra": np.array([_Touch(marker)], dtype=object)}, bad)
    with pytest.raises(ValueError, match=r"(posix|os)\.system"):
        load_signavatars_pkl(bad)
    assert not marker.exists()


def test_npz_object_arrays_are_read_with_the_allow_list(tmp_path):
    marker = tmp_path / "ran"
    f = tmp_path / "motion.npz"
    z = dict(poses=np.zeros((3, 156)), trans=np.zeros((3, 3)), betas=np.zeros(16), mocap_framerate=np.array(60.0))
    np.savez(f, gender=np.array([_Touch(marker)], dtype=object), **z)
    with pytest.raises(ValueError, match=r"(posix|os)\.system"):
        load_amass_npz(f, allow_pickle=True)
    assert not marker.exists()
    np.savez(f, gender=np.array("female", dtype=object), **z)  # plain objects still load
    assert load_amass_npz(f, allow_pickle=True).gender == "female"


def test_region_file_that_runs_a_command_is_refused(body_model, tmp_path):
    from dexavatar.body_model.regions import vertex_regions

    marker = tmp_path / "ran"
    f = tmp_path / "MANO_SMPLX_vertex_ids.pkl"
    f.write_bytes(pickle.dumps({"left_hand": _Touch(marker), "right_hand": np.arange(3)}))
    with pytest.raises(ValueError, match=r"MANO_SMPLX_vertex_ids\.pkl: refused to unpickle (posix|os)\.system"):
        vertex_regions(body_model, hand_vertex_file=f)
    assert not marker.exists()


def test_what_the_formats_hold_still_loads(tmp_path):
    torch = pytest.importorskip("torch")
    sp = pytest.importorskip("scipy.sparse")
    obj = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "s": np.float64(2.5), "d": np.dtype("<i8"),
           "l": [1, 2.0, "x", b"y", None, True, (1, 2), {3}, frozenset({4}), complex(1, 2)],
           "o": OrderedDict(k=1), "t": torch.arange(3.0), "sparse": sp.csc_matrix(np.eye(3)),
           "rec": np.zeros(2, dtype=[("a", "<f4"), ("b", "<i2")]), "obj": np.array(["u", 1], dtype=object)}
    for protocol in (0, 2, 4, 5):
        f = tmp_path / f"p{protocol}.pkl"
        f.write_bytes(pickle.dumps(obj, protocol=protocol))
        back = load_pickle(f)
        np.testing.assert_array_equal(back["a"], obj["a"])
        assert back["s"] == 2.5 and back["d"] == obj["d"] and back["l"] == obj["l"] and back["o"] == obj["o"]
        assert torch.equal(back["t"], obj["t"]) and (back["sparse"] != obj["sparse"]).nnz == 0
        np.testing.assert_array_equal(back["rec"], obj["rec"])
        assert list(back["obj"]) == ["u", 1]


def test_chumpy_model_pickle_points_at_the_npz(tmp_path):
    f = tmp_path / "SMPLX_NEUTRAL.pkl"
    f.write_bytes(b"(dp0\nS'shapedirs'\np1\nccopy_reg\n_reconstructor\np2\n(cchumpy.ch\nCh\np3\n"
                  b"c__builtin__\nobject\np4\nNtp5\nRp6\ns.")
    with pytest.raises(UnsafePickleError, match=r"chumpy objects \(chumpy\.ch\.Ch\).*SMPLX_NEUTRAL\.npz"):
        load_pickle(f, encoding="latin1")
