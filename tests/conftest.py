"""Shared fixtures: where ``../shared`` is, and skips for what a machine lacks."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TEST_DATA = REPO / "tests" / "data"


def _shared_dir() -> Path | None:
    env = os.environ.get("WARP_PHYSDIFF_SHARED")
    cand = Path(env) if env else REPO.parent / "shared"
    return cand if (cand / "data").is_dir() else None


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The ``../shared`` folder beside the checkout; skips the test when it is absent."""
    d = _shared_dir()
    if d is None:
        pytest.skip("../shared is not beside this checkout")
    return d


@pytest.fixture(scope="session")
def test_data() -> Path:
    """``tests/data``: small fixtures with their licence files."""
    return TEST_DATA


def cuda_available() -> bool:
    try:
        import warp as wp

        wp.init()
        return wp.is_cuda_available()
    except Exception:  # pragma: no cover
        return False


@pytest.fixture(scope="module")
def one_torch_thread():
    """Small tensors: one torch thread is much faster than several on a shared machine.

    Use with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``.
    """
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
