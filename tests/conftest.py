"""Shared fixtures. Tests build their own data; none reads ../shared."""
from __future__ import annotations

import os

import numpy as np
import pytest
import torch

# the suite runs fit units in-process (a LocalCluster per test process and per notebook kernel
# would only add start-up time); tests/test_cluster.py starts its own clusters
os.environ.setdefault("DEXAVATAR_SCHEDULER", "serial")


def assert_close(actual, expected, atol=1e-6, rtol=0.0, what="value"):
    """Like numpy's allclose, but the failure names the largest difference and where it is."""
    a = actual.detach().cpu().numpy() if isinstance(actual, torch.Tensor) else np.asarray(actual)
    e = expected.detach().cpu().numpy() if isinstance(expected, torch.Tensor) else np.asarray(expected)
    assert a.shape == e.shape, f"{what}: shape {a.shape} != {e.shape}"
    diff = np.abs(a.astype(np.float64) - e.astype(np.float64))
    tol = atol + rtol * np.abs(e)
    if np.any(diff > tol):
        where = np.unravel_index(np.argmax(diff - tol), diff.shape)
        raise AssertionError(f"{what}: max |diff| {diff.max():.3g} at {where} (actual {a[where]}, expected {e[where]}), atol {atol}")


@pytest.fixture(scope="session")
def open_model_path():
    """The open model, built once (cached in the user cache; ~10 s after anny's first build)."""
    from dexavatar.body_model.open_model import build_open_model

    return build_open_model(progress=False)


@pytest.fixture(scope="session")
def body_model(open_model_path):
    from dexavatar.body_model import load_body_model

    return load_body_model(open_model_path)


@pytest.fixture(scope="session")
def body_model64(open_model_path):
    from dexavatar.body_model import load_body_model

    return load_body_model(open_model_path, dtype=torch.float64)


#: a prior-free preset (direct axis-angle poses), cheap enough for tests
NO_PRIORS_PRESET = """
label: test preset
body_prior: ""
hand_prior: ""
temporal: true
latent_init: encode
one_handed: decision
hand_target: hamer
lbfgs: {iterations: 8}
weights:
  data: 1
  init_body_core: 1200
  init_body_rest: 1200
  init_lhand: 1200
  init_rhand: 1200
  body_joints: 1
  hand_joints: 1
  temporal: 2000
  body_biomech: 100
"""


@pytest.fixture(scope="session")
def no_prior_preset(tmp_path_factory):
    """Path of :data:`NO_PRIORS_PRESET` written as a method preset YAML."""
    path = tmp_path_factory.mktemp("methods") / "noprior.yaml"
    path.write_text(NO_PRIORS_PRESET)
    return path


@pytest.fixture(scope="module")
def tiny_prior_env(tmp_path_factory, body_model):
    """A results folder of the module's own (``$DEXAVATAR_RESULTS``) with DexAvatar's priors
    trained at the tiny budget: ``{"root": folder, "priors": {...}}``."""
    from dexavatar.fitting.fit import load_priors
    from dexavatar.fitting.methods import load_method

    root = tmp_path_factory.mktemp("results")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DEXAVATAR_RESULTS", str(root))
        priors = load_priors(load_method("dexavatar"), body_model, train_if_missing="tiny")
        yield {"root": root, "priors": priors}
