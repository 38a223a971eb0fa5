"""The ``sample`` and ``export-policy`` commands: bad input is refused before any work, outputs
are written, and the exported policy acts like the checkpoint it came from."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import os
import re
import sys

import numpy as np
import pytest
import torch

from warp_physdiff.cli import main
from warp_physdiff.diffusion.checkpoint import save_checkpoint
from warp_physdiff.imitation.export import NETWORK_KEYS, SHIPPED_POLICY, export_networks, export_policy, load_policy
from warp_physdiff.imitation.projector import PhysicsProjector, ProjectorConfig

from conftest import REPO

RUN = REPO / "training" / "imitation"
RUN_EPOCH = int(json.loads((RUN / "checkpoints" / "latest.json").read_text())["checkpoint"].split("_")[1])
SHIPPED_NETWORKS = sorted((REPO / "training" / "imitation-skate-gpu4" / "networks").iterdir())[-1]
"""The networks of the shipped policy: the last foot-skate fine-tune of ``RUN``'s line (training/imitation-skate-gpu4)."""
"""The epoch of the run's latest checkpoint (the shipped policy is exported from it)."""


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A small untrained denoiser written as an exported weights file (see examples/demo.py)."""
    spec = importlib.util.spec_from_file_location("physdiff_demo_cli", REPO / "examples" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    sys.modules["physdiff_demo_cli"] = demo
    spec.loader.exec_module(demo)
    b = demo.untrained_generator().bundle
    path = tmp_path_factory.mktemp("w") / "denoiser.pt"
    save_checkpoint(path, {"denoiser": b.model.config.to_dict(), "scheduler": dataclasses.asdict(b.scheduler_config),
                           "actions": b.actions, "text_model": b.text_model, "mean": b.mean, "std": b.std,
                           "fps": b.fps, "model": b.model.state_dict()})
    return path


def _err(capsys):
    return capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--text", "   "], "--text: empty prompt"),
    (["--action", ""], "--action: empty action name"),
    (["--action", "stand", "--length", "0"], "--length: expected a length > 0"),
    (["--action", "stand", "--length", "-1"], "--length: expected a length > 0"),
    (["--action", "stand", "--num-samples", "0"], "--num-samples: expected a positive integer"),
    (["--action", "stand", "--schedule", "sometimes"], "schedule: expected"),
    (["--action", "stand", "--schedule", "end60"], "needs steps"),
    (["--action", "stand", "--out", "motion.txt"], "--out: expected a file name ending in .usda"),
    (["--action", "stand", "--gif", "a.png"], "--gif: expected a file name ending in .gif"),
    (["--action", "stand", "--wrench-down-force-limit", "-1"], "--wrench-down-force-limit: expected a force >= 0"),
    (["--action", "stand", "--wrench-down-force-limit", "nan"], "--wrench-down-force-limit: expected a force >= 0"),
])
def test_sample_refuses_bad_input_before_loading(argv, message, capsys, tmp_path):
    # a denoiser path that does not exist: the argument errors come before any loading
    rc = main(["sample", "--weights", str(tmp_path / "missing.pt"), *argv])
    assert rc == 2
    assert message in _err(capsys)


def test_sample_refuses_unwritable_output(weights, capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = main(["sample", "--weights", str(weights), "--action", "stand", "--npz", str(blocker / "out.npz")])
    assert rc == 2 and "--npz: cannot create" in _err(capsys)
    rc = main(["sample", "--weights", str(weights), "--action", "stand", "--gif", str(tmp_path)])
    assert rc == 2 and "--gif: expected a file name ending in .gif" in _err(capsys)


def test_sample_refuses_a_folder_that_takes_no_files_before_sampling(weights, capsys):
    """/proc passes the permission check for root yet takes no new files: refused up front (the
    sampling would otherwise run and fail at writing)."""
    if not os.path.isdir("/proc/self"):
        pytest.skip("needs Linux's /proc")
    rc = main(["sample", "--weights", str(weights), "--action", "stand", "--out", "/proc/no-such-folder/a.usda"])
    err = _err(capsys)
    assert rc == 2 and "--out: cannot write" in err and "does not take new files" in err


def test_sample_refuses_read_only_folder(weights, capsys, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        if os.access(ro, os.W_OK):  # running as a user who can write anyway (root)
            pytest.skip("directory permissions are not enforced for this user")
        rc = main(["sample", "--weights", str(weights), "--action", "stand", "--out", str(ro / "a.usda")])
        assert rc == 2 and "--out: cannot write" in _err(capsys)
    finally:
        os.chmod(ro, 0o700)


@pytest.mark.parametrize("argv, message", [
    (["--action", "dance"], "actions: unknown action name(s) ['dance']; known: stand"),
    (["--action", "stand", "--length", "3.5"], "seconds[0]: expected at most 3 s"),
    (["--text", "a person walks"], "texts: this denoiser was trained without text conditioning"),
])
def test_sample_refuses_what_the_model_cannot_do(weights, argv, message, capsys, tmp_path):
    out = tmp_path / "x.npz"
    rc = main(["sample", "--weights", str(weights), "--npz", str(out), "--no-progress", *argv])
    assert rc == 2
    assert message in _err(capsys)
    assert not out.exists()


def test_sample_writes_outputs(weights, capsys, tmp_path):
    rc = main(["sample", "--weights", str(weights), "--action", "stand", "--length", "1", "--num-samples", "2",
               "--steps", "4", "--schedule", "end1", "--npz", str(tmp_path / "s.npz"), "--out", str(tmp_path / "s.usda"),
               "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "| 0 | stand |" in out and "| 1 | stand |" in out and "projections at steps [3]" in out
    with np.load(tmp_path / "s.npz") as z:
        assert z["joints"].shape == (2, 20, 24, 3)
    assert (tmp_path / "s.usda").is_file()


def test_sample_passes_the_down_force_limit_to_the_projector(weights, capsys, monkeypatch):
    import warp_physdiff.physdiff as physdiff_mod

    seen = []

    class Spy(physdiff_mod.PhysicsProjector):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            seen.append(self.env_config.wrench_down_force_limit)

    monkeypatch.setattr(physdiff_mod, "PhysicsProjector", Spy)
    for extra in (["--wrench-down-force-limit", "0"], []):
        rc = main(["sample", "--weights", str(weights), "--action", "stand", "--length", "1", "--steps", "2",
                   "--schedule", "end1", "--no-progress", *extra])
        assert rc == 0 and "projections at steps [1]" in capsys.readouterr().out
    assert seen == [0.0, None]


def test_export_policy_matches_the_checkpoint(tmp_path, capsys):
    assert main(["export-policy", "--run", str(RUN), "--out", str(tmp_path / "pol")]) == 0
    files = {p.name: p.stat().st_size for p in (tmp_path / "pol").iterdir()}
    assert set(files) == {"policy.pt", "config.json", "NOTICE.md"}
    assert sum(files.values()) < 20e6
    data = torch.load(tmp_path / "pol" / "policy.pt", weights_only=True)
    assert data["epoch"] == RUN_EPOCH and not any(k.startswith("critic.") for k in data["weights"])
    notice = (tmp_path / "pol" / "NOTICE.md").read_text()
    assert "non-commercial" in notice and f"epoch {RUN_EPOCH}," in notice
    exported, cfg_e, info = load_policy(tmp_path / "pol")
    full, cfg_c, _ = load_policy(RUN)
    assert cfg_e == cfg_c and info["epoch"] == RUN_EPOCH
    obs = torch.randn(16, full.obs_dim, generator=torch.Generator().manual_seed(0)) * 2
    torch.testing.assert_close(exported.act(obs), full.act(obs), rtol=0, atol=0)
    # the projector takes the exported folder (its env config included; the observation in one
    # launch, ProjectorConfig.observation_kernel) and ships it by default
    proj = PhysicsProjector(tmp_path / "pol")
    assert proj.env_config == dataclasses.replace(cfg_c, observation_kernel=True) and proj.policy_info["epoch"] == RUN_EPOCH
    assert PhysicsProjector(tmp_path / "pol", config=ProjectorConfig(observation_kernel=False)).env_config == cfg_c
    shipped = PhysicsProjector()
    assert shipped.policy_info["source"] == str(SHIPPED_POLICY)
    tuned, cfg_t, info_t = load_policy(SHIPPED_NETWORKS)
    assert shipped.env_config == dataclasses.replace(cfg_t, observation_kernel=True)
    assert shipped.policy_info["epoch"] == info_t["epoch"] and cfg_t.reward.foot_slip_penalty > 0
    assert cfg_t.reward.foot_skate_penalty > 0
    torch.testing.assert_close(shipped.policy.act(obs), tuned.act(obs), rtol=0, atol=0)


def test_export_networks_keeps_the_networks_alone(tmp_path, capsys):
    out = tmp_path / "nets" / "epoch_x"
    assert main(["export-policy", "--networks", "--run", str(RUN), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    manifest = json.loads((out / "manifest.json").read_text())
    assert tuple(manifest["state"]["__dict__"]) == NETWORK_KEYS
    assert not (out.parent / "latest.json").exists()
    ck = RUN / "checkpoints" / json.loads((RUN / "checkpoints" / "latest.json").read_text())["checkpoint"]
    full_size = sum(f.stat().st_size for f in ck.iterdir())
    assert sum(f.stat().st_size for f in out.iterdir()) < 0.6 * full_size
    nets, cfg_n, info_n = load_policy(out)
    full, cfg_c, _ = load_policy(RUN)
    assert cfg_n == cfg_c and info_n["epoch"] == RUN_EPOCH
    obs = torch.randn(16, full.obs_dim, generator=torch.Generator().manual_seed(2)) * 2
    torch.testing.assert_close(nets.act(obs), full.act(obs), rtol=0, atol=0)
    from warp_physdiff.policy import load_actor_critic

    a, _ = load_actor_critic(out)
    b, _ = load_actor_critic(ck)
    for (ka, va), (kb, vb) in zip(a.state_dict().items(), b.state_dict().items()):  # critic included
        assert ka == kb and torch.equal(va, vb)
    # nothing is overwritten; bad input is named
    with pytest.raises(ValueError, match="out: .* exists already"):
        export_networks(RUN, out)
    with pytest.raises(ValueError, match="run: expected a PPO checkpoint folder"):
        export_networks(tmp_path / "nowhere", tmp_path / "z")
    assert main(["export-policy", "--networks", "--dtype", "float16", "--run", str(RUN), "--out", str(tmp_path / "h")]) == 2
    assert "dtype" in capsys.readouterr().err and not (tmp_path / "h").exists()


def test_export_policy_float16_and_bad_input(tmp_path):
    out = export_policy(RUN, tmp_path / "half", dtype="float16")
    assert (out / "policy.pt").stat().st_size < 6e6
    half, _, _ = load_policy(out)
    full, _, _ = load_policy(RUN)
    obs = torch.randn(8, full.obs_dim, generator=torch.Generator().manual_seed(1))
    assert (half.act(obs) - full.act(obs)).abs().max() < 5e-2
    with pytest.raises(ValueError, match="dtype"):
        export_policy(RUN, tmp_path / "x", dtype="int8")
    with pytest.raises(ValueError, match="run: expected a PPO checkpoint folder"):
        export_policy(tmp_path, tmp_path / "y")
    with pytest.raises(ValueError, match="does not exist"):
        load_policy(tmp_path / "nowhere")
