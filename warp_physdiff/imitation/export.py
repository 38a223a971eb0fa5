"""Export of the trained imitation policy for shipping, and its loader.

A PPO checkpoint (``train-imitation``) holds the policy, the value network, the optimiser state,
RNG and env state (~44 MB). Projection needs only the actor's mean network, the observation
normaliser and the env/sim settings the policy was trained with. :func:`export_policy` writes
those to a folder:

- ``policy.pt``: a dict of tensors and plain values, readable with
  ``torch.load(path, weights_only=True)``: ``format`` ("warp_physdiff.imitation.policy"),
  ``version`` (1), ``model_config`` (obs_dim, act_dim, hidden, action_std, obs_clip), ``weights``
  (the ``actor.*`` and ``normalizer.*`` tensors of :class:`~warp_physdiff.policy.ActorCritic`,
  float32 or float16), ``epoch``, ``global_step``;
- ``config.json``: the :class:`~warp_physdiff.imitation.env.ImitationEnvConfig` (reward and sim
  included) as ``dataclasses.asdict``, with the training epoch and source split;
- ``NOTICE.md``: provenance and licence (the weights inherit CC BY-NC 4.0 from the motion data).

:func:`load_policy` reads either such a folder or a training checkpoint folder (or a training run
folder, whose ``checkpoints/latest.json`` names the checkpoint).

:func:`export_networks` writes the other kind of folder kept in ``training/*/networks``: the
checkpoint without its optimiser, RNG and env state (policy, value network, normaliser and the
env config, ~19 MB), a ``--policy`` folder and the ``--init-from`` folder of a fine-tune.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from ..policy import ActorCritic, latest_checkpoint, load_checkpoint, save_checkpoint
from .env import ImitationEnvConfig

__all__ = ["POLICY_FORMAT", "SHIPPED_POLICY", "NETWORK_KEYS", "export_policy", "export_networks", "load_policy", "is_exported_policy",
           "resolve_checkpoint"]

POLICY_FORMAT = "warp_physdiff.imitation.policy"
_VERSION = 1
SHIPPED_POLICY = Path(__file__).resolve().parents[1] / "assets" / "imitation"
"""The folder of the policy shipped with the package."""

_NOTICE = """# Imitation policy (physics projection)

Exported with `warp-physdiff export-policy` from the PPO checkpoint `{checkpoint}` of the training
run (epoch {epoch}, {global_step} environment steps). Only what projection needs is kept: the
policy's mean network and the observation normaliser ({dtype}), and the env/sim settings it was
trained with (`config.json`).

**How it was trained.** PPO (PhysDiff's settings: MLP 1024-1024-512, fixed action std 0.173,
32-frame episodes), on the train split of the project's motion corpus without mirrored copies
({num_clips} clips, {num_frames} frames at 30 fps); see `training/imitation/README.md` in the
source tree for the exact command and `docs/imitation.md` for the env and reward. This is an early
policy: training was planned for 4000 epochs.

**Licence.** The weights were trained on motions retargeted from the
Bandai-Namco-Research-Motiondataset (Bandai Namco Research Inc., CC BY-NC 4.0) and DeepMimic clips
(MIT). They inherit **CC BY-NC 4.0**: attribution required, **non-commercial use only**.
"""


def resolve_checkpoint(path: str | os.PathLike) -> Path:
    """The PPO checkpoint folder of ``path``: a checkpoint folder itself (has ``manifest.json``),
    a run's ``checkpoints`` folder, or a run folder (``checkpoints/latest.json``)."""
    p = Path(path)
    if (p / "manifest.json").is_file():
        return p
    for d in (p, p / "checkpoints"):
        ck = latest_checkpoint(d)
        if ck is not None:
            return ck
    raise ValueError(f"run: expected a PPO checkpoint folder or a training run folder with "
                     f"checkpoints/latest.json, got {str(p)!r}")


NETWORK_KEYS = ("kind", "model_config", "model", "extra", "epoch", "global_step")
"""What :func:`export_networks` keeps of a PPO checkpoint."""


def export_networks(run: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Write the networks of a PPO checkpoint (see the module docstring) as a checkpoint folder.

    Args:
        run: a training run folder, its ``checkpoints`` folder, or one checkpoint folder.
        out: the folder to write; it must not exist yet (nothing is overwritten). Its parent's
            ``latest.json`` is left alone.

    Returns:
        ``out`` as a Path: a folder that ``load_policy``, ``--policy`` and
        ``train-imitation --init-from`` read.
    """
    out = Path(out)
    if out.exists():
        raise ValueError(f"out: {str(out)!r} exists already; name a new folder")
    ck = resolve_checkpoint(run)
    state = load_checkpoint(ck, map_location="cpu")
    if state.get("kind") != "warp_physdiff.policy.ppo":
        raise ValueError(f"run: {ck} is not a PPO checkpoint (kind {state.get('kind')!r})")
    if "env" not in state.get("extra", {}):
        raise ValueError(f"run: {ck} has no env config (not saved by train-imitation)")
    return save_checkpoint(out, {k: state[k] for k in NETWORK_KEYS}, update_latest=False)


def is_exported_policy(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder written by :func:`export_policy`."""
    return (Path(path) / "policy.pt").is_file()


def export_policy(run: str | os.PathLike, out: str | os.PathLike, dtype: str = "float32") -> Path:
    """Write the shipping folder of a trained policy (see the module docstring).

    Args:
        run: a training run folder, its ``checkpoints`` folder, or one checkpoint folder.
        out: the folder to write (created; ``policy.pt``, ``config.json``, ``NOTICE.md``).
        dtype: storage of the weights, "float32" or "float16" (loading casts to float32).

    Returns:
        ``out`` as a Path.
    """
    if dtype not in ("float32", "float16"):
        raise ValueError(f"dtype: expected 'float32' or 'float16', got {dtype!r}")
    ck = resolve_checkpoint(run)
    state = load_checkpoint(ck, map_location="cpu")
    if state.get("kind") != "warp_physdiff.policy.ppo":
        raise ValueError(f"run: {ck} is not a PPO checkpoint (kind {state.get('kind')!r})")
    extra = state.get("extra", {})
    if "env" not in extra or "config" not in extra["env"]:
        raise ValueError(f"run: {ck} has no env config (not saved by train-imitation)")
    env_cfg = ImitationEnvConfig.from_dict(extra["env"]["config"])  # validates it
    mc = dict(state["model_config"])
    mc["hidden"] = [int(h) for h in mc["hidden"]]
    keep = {k: v for k, v in state["model"].items() if k.startswith(("actor.", "normalizer."))}
    tdt = getattr(torch, dtype)
    weights = {k: (v.to(tdt) if v.is_floating_point() and v.dtype == torch.float32 else v).contiguous()
               for k, v in keep.items()}
    epoch = int(state.get("epoch", -1))
    payload = {"format": POLICY_FORMAT, "version": _VERSION, "model_config": mc, "weights": weights,
               "epoch": epoch, "global_step": int(state.get("global_step", 0))}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "policy.pt.tmp"
    torch.save(payload, tmp)
    os.replace(tmp, out / "policy.pt")
    import dataclasses

    cfg = {"env": dataclasses.asdict(env_cfg), "epoch": epoch, "global_step": payload["global_step"],
           "split": extra.get("split"), "num_clips": extra.get("num_clips"), "num_frames": extra.get("num_frames"),
           "checkpoint": ck.name}
    (out / "config.json").write_text(json.dumps(cfg, indent=1) + "\n")
    (out / "NOTICE.md").write_text(_NOTICE.format(checkpoint=ck.name, epoch=epoch, global_step=payload["global_step"],
                                                  dtype=dtype, num_clips=extra.get("num_clips", "?"),
                                                  num_frames=extra.get("num_frames", "?")))
    return out


def load_policy(path: str | os.PathLike, device: str | torch.device = "cpu") -> tuple[ActorCritic, ImitationEnvConfig, dict]:
    """The policy, its env config and a small info dict (``epoch``, ``source``) from an exported
    folder or a PPO checkpoint / run folder.

    The value network of an exported policy is not stored (projection does not use it); the
    returned :class:`ActorCritic` has an untrained critic.
    """
    p = Path(path)
    if is_exported_policy(p):
        data = torch.load(p / "policy.pt", map_location="cpu", weights_only=True)
        if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
            raise ValueError(f"path: {p / 'policy.pt'} is not an exported imitation policy")
        if data.get("version") != _VERSION:
            raise ValueError(f"path: {p / 'policy.pt'} has version {data.get('version')!r}, expected {_VERSION}")
        mc = data["model_config"]
        model = ActorCritic(mc["obs_dim"], mc["act_dim"], tuple(mc["hidden"]), mc["action_std"], mc["obs_clip"])
        own = model.state_dict()
        w = data["weights"]
        missing = [k for k in own if k not in w and not k.startswith("critic.")]
        if missing:
            raise ValueError(f"path: {p / 'policy.pt'} lacks weights {missing[:3]}")
        model.load_state_dict({**own, **{k: v.to(own[k].dtype) for k, v in w.items()}})
        cfg_path = p / "config.json"
        if not cfg_path.is_file():
            raise ValueError(f"path: {cfg_path} is missing (the env config of the policy)")
        cfg = json.loads(cfg_path.read_text())
        return model.to(device).eval(), ImitationEnvConfig.from_dict(cfg["env"]), {"epoch": int(data["epoch"]), "source": str(p)}
    if not p.exists():
        raise ValueError(f"path: {str(p)!r} does not exist (expected an exported policy folder or a PPO checkpoint)")
    ck = resolve_checkpoint(p)
    state = load_checkpoint(ck, map_location="cpu")
    if state.get("kind") != "warp_physdiff.policy.ppo":
        raise ValueError(f"path: {ck} is not a PPO checkpoint (kind {state.get('kind')!r})")
    mc = state["model_config"]
    model = ActorCritic(mc["obs_dim"], mc["act_dim"], tuple(mc["hidden"]), mc["action_std"], mc["obs_clip"])
    model.load_state_dict(state["model"])
    extra = state.get("extra", {})
    env_cfg = ImitationEnvConfig.from_dict(extra["env"]["config"]) if "env" in extra else ImitationEnvConfig()
    return model.to(device).eval(), env_cfg, {"epoch": int(state.get("epoch", -1)), "source": str(ck)}
