"""The same rollout on CPU and CUDA agrees (skipped without CUDA)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from conftest import REPO, cuda_available
from warp_physdiff.sim import SimConfig

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not cuda_available(), reason="needs a CUDA device")]

sys.path.insert(0, str(REPO / "benchmarks"))


def test_cpu_and_cuda_rollouts_agree():
    from gpu_check import cpu_cuda_difference

    first, last = cpu_cuda_difference(SimConfig(contact=False), steps=10)
    print(f"contacts off: max|dq| after 1 step {first:.3g}, after 10 steps {last:.3g}")
    assert first < 1e-4 and last < 1e-2
    first, _ = cpu_cuda_difference(SimConfig(), steps=1)
    assert first < 1e-4


def test_cuda_graph_step_matches_plain_launches():
    from gpu_check import rollout

    # the fused layout has no atomics: the graph replays exactly the plain launches
    a = rollout("cuda:0", SimConfig(cuda_graph=True, kernel_layout="fused"), 5)
    b = rollout("cuda:0", SimConfig(cuda_graph=False, kernel_layout="fused"), 5)
    np.testing.assert_array_equal(a[-1], b[-1])
    # the levels layout sums siblings into their parent with atomic adds (order varies between
    # runs): equal up to float32 rounding. Measured on one H100: 1.7e-6 after 5 steps.
    a = rollout("cuda:0", SimConfig(cuda_graph=True, kernel_layout="levels"), 5)
    b = rollout("cuda:0", SimConfig(cuda_graph=False, kernel_layout="levels"), 5)
    np.testing.assert_allclose(a[-1], b[-1], rtol=0, atol=1e-4)
