"""Shared fixtures. Tests build their own data; none reads ../shared."""
from __future__ import annotations

import numpy as np
import pytest
import torch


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
