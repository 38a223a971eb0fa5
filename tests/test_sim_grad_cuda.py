"""Gradients on CUDA agree with the CPU's (skipped without CUDA)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from conftest import cuda_available
from warp_physdiff.body.spec import default_body
from warp_physdiff.sim import Model, SimConfig, Simulator
from warp_physdiff.sim.torch_bridge import rollout

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not cuda_available(), reason="needs a CUDA device")]

SMOOTH_CONTACT = SimConfig(contact_stiffness=2.0e4, contact_damping=200.0, friction_vel_eps=1.0)


def _grads(device: str, config: SimConfig, num_envs: int = 4, steps: int = 3):
    sim = Simulator(Model.from_spec(default_body(), num_envs, device=device, config=config), requires_grad=True)
    rng = np.random.default_rng(0)
    q0 = np.tile(sim.model.rest_q(), (num_envs, 1))
    q0[:, 2] -= 0.004
    q0 = torch.tensor(q0, dtype=torch.float32, device=device, requires_grad=True)
    qd0 = torch.tensor(rng.normal(size=(num_envs, 75)) * 0.05, dtype=torch.float32, device=device, requires_grad=True)
    tgt = torch.zeros(steps, num_envs, 23, 4, device=device)
    tgt[..., 0] = 1.0
    tgt[..., 3] = 0.1
    tgt.requires_grad_(True)
    wrench = torch.tensor(rng.normal(size=(steps, num_envs, 6)) * 10.0, dtype=torch.float32, device=device,
                          requires_grad=True)
    r = rollout(sim, q0, qd0, tgt, wrench)
    w = torch.linspace(0.5, 1.5, 24, device=device)[None, None, :, None]
    loss = (w * r.body_pos).sum() + 0.1 * (r.qd ** 2).sum()
    loss.backward()
    return [x.grad.detach().cpu().numpy() for x in (q0, qd0, tgt, wrench)]


@pytest.mark.parametrize("config", [SimConfig(contact=False), SMOOTH_CONTACT], ids=["no_contact", "smooth_contact"])
def test_cuda_gradients_match_cpu(config):
    cpu = _grads("cpu", config)
    gpu = _grads("cuda:0", config)
    for name, c, g in zip(("q0", "qd0", "joint_target", "root_wrench"), cpu, gpu):
        scale = np.abs(c).max()
        print(name, "max |cpu - cuda| / max |cpu|:", np.abs(c - g).max() / scale)
        np.testing.assert_allclose(g, c, atol=1e-3 * scale, err_msg=name)


def test_levels_layout_with_cuda_graph_matches_cpu():
    import sys

    from conftest import REPO

    sys.path.insert(0, str(REPO / "benchmarks"))
    from gpu_check import rollout as gpu_rollout

    cpu = gpu_rollout("cpu", SimConfig(), 1)
    gpu = gpu_rollout("cuda:0", SimConfig(kernel_layout="levels", cuda_graph=True), 1)
    print("levels layout, CUDA graph vs CPU fused: max|dq| after 1 control step", np.abs(cpu[0] - gpu[0]).max())
    assert np.abs(cpu[0] - gpu[0]).max() < 1e-4
