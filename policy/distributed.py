"""PPO over several processes with ``torch.distributed`` (one process per GPU; gloo on CPU).

Each rank steps its own env batch (``B`` envs, the same ``B`` on every rank; its own random
streams: give rank ``r`` the global env ids ``r * B ... (r + 1) * B - 1``, for the imitation env
``ImitationEnvConfig.env_id_offset = r * B``). The trainer then makes the update of ``W`` ranks
with ``B`` envs each the update one process would make with ``W * B`` envs:

* **one trainer stream.** Every rank seeds the trainer's generator alike and draws what one
  process would draw for all ``W * B`` envs: the action noise ``[W * B, A]`` (each rank keeps its
  rows) and the mini-batch permutation of all ``T * W * B`` samples. The generators stay equal on
  every rank, so the checkpoint holds one.
* **mini-batches.** A global mini-batch is a slice of that permutation; each rank trains on the
  samples of it that it holds (:func:`local_share`, a varying count ``n_r``) and weights its loss
  by ``n_r / M``; gradients are summed over ranks (``all_reduce``), which gives the gradient of the
  global mini-batch's mean loss. Gradient-norm clipping then sees the global gradient.
* **advantages** are normalised with the global mini-batch's mean and (population) standard
  deviation, from all-reduced sums (two passes).
* **observation statistics**: each rank accumulates its epoch's observations; after the rollout
  the ranks' (count, mean, M2) are gathered and merged in rank order with the parallel (Chan
  et al.) formula (:meth:`~.normalizer.ObsNormalizer.merge`), identically on every rank.
* **metrics** are reduced over ranks (sums and counts), so every rank sees the global ones.

Equal to float rounding, not bitwise: the networks see batches of another size (matrix products
may round differently) and sums are grouped differently.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Any, NoReturn

import torch
import torch.distributed as dist

__all__ = ["Distributed", "init_distributed", "shutdown_distributed", "exit_process", "local_share"]


@dataclass(frozen=True)
class Distributed:
    """This process's place in a ``torch.distributed`` job (the default process group)."""

    rank: int
    """global rank of this process, 0 .. world_size - 1"""
    world_size: int
    """number of processes (ranks)"""
    local_rank: int = 0
    """rank on this host: the CUDA device index of this process"""

    def __post_init__(self) -> None:
        if self.world_size < 1:
            raise ValueError(f"Distributed.world_size: expected a positive integer, got {self.world_size!r}")
        if not 0 <= self.rank < self.world_size:
            raise ValueError(f"Distributed.rank: expected 0 <= rank < {self.world_size}, got {self.rank!r}")

    @property
    def is_main(self) -> bool:
        """True on rank 0 (the rank that writes checkpoints and logs)."""
        return self.rank == 0

    # ----------------------------------------------------------------------- collectives
    def all_reduce_sum(self, x: torch.Tensor) -> torch.Tensor:
        """Sum of ``x`` over ranks (in place; also returned)."""
        dist.all_reduce(x, op=dist.ReduceOp.SUM)
        return x

    def all_reduce_max(self, x: torch.Tensor) -> torch.Tensor:
        """Maximum of ``x`` over ranks (in place; also returned)."""
        dist.all_reduce(x, op=dist.ReduceOp.MAX)
        return x

    def all_gather(self, x: torch.Tensor) -> list[torch.Tensor]:
        """``x`` of every rank, in rank order (same shape and dtype on every rank)."""
        out = [torch.empty_like(x) for _ in range(self.world_size)]
        dist.all_gather(out, x.contiguous())
        return out

    def broadcast(self, x: torch.Tensor, src: int = 0) -> torch.Tensor:
        """``x`` of rank ``src`` on every rank (in place; also returned)."""
        dist.broadcast(x, src)
        return x

    def gather_object(self, obj: Any) -> list[Any] | None:
        """Picklable ``obj`` of every rank, in rank order, on rank 0 (None elsewhere)."""
        out = [None] * self.world_size if self.is_main else None
        dist.gather_object(obj, out, dst=0)
        return out

    def barrier(self) -> None:
        """Wait until every rank is here."""
        dist.barrier()


def init_distributed(backend: str | None = None) -> Distributed:
    """Join the job that ``torchrun`` started (environment ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK``).

    Args:
        backend: "nccl" (GPUs) or "gloo" (CPU); None picks nccl when CUDA is available.

    Sets ``NCCL_NVLS_ENABLE=0`` unless it is already set (NVLink multicast stays off), sets the
    CUDA device to ``cuda:LOCAL_RANK`` for nccl, and initialises the default process group
    (unless one exists already).
    """
    if backend is None:
        backend = "nccl" if torch.cuda.is_available() else "gloo"
    if backend not in ("nccl", "gloo"):
        raise ValueError(f"backend: expected 'nccl' or 'gloo', got {backend!r}")
    missing = [k for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT") if k not in os.environ]
    if missing and not dist.is_initialized():
        raise ValueError(f"environment: expected the variables torchrun sets, missing {missing} "
                         "(start with `torchrun --nproc_per_node N ...`)")
    os.environ.setdefault("NCCL_NVLS_ENABLE", "0")
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if backend == "nccl":
        torch.cuda.set_device(local_rank)
    if not dist.is_initialized():
        dist.init_process_group(backend)
    return Distributed(dist.get_rank(), dist.get_world_size(), local_rank)


def shutdown_distributed() -> None:
    """Leave the job (destroy the default process group) if one was joined."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def exit_process(code: int = 0) -> NoReturn:
    """End this rank of a finished job now: leave the job, flush stdout and stderr, exit with ``code``.

    The interpreter's teardown is skipped (``os._exit``; ``atexit`` handlers do not run), so call it
    last, with every file written and closed. With torch 2.13 on CPU a gloo rank that ends
    normally now and then aborts in that teardown, after ``destroy_process_group`` and with no
    Python frame left ("terminate called without an active exception"; about 1 run in 10 to 30 of
    a two-rank job on two cores), and torchrun then reports the finished job as failed.
    """
    shutdown_distributed()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(int(code))


def local_share(idx: torch.Tensor, rank: int, local_envs: int, world_size: int) -> torch.Tensor:
    """The samples of a global mini-batch that ``rank`` holds, as indices into its own flat batch.

    Args:
        idx: ``[M]`` int64 indices into the global flat batch ``[T * W * B]`` (sample ``t * W * B + e``
            is step ``t`` of global env ``e``; rank ``r`` holds envs ``r * B ... (r + 1) * B - 1``).
        rank: this rank.
        local_envs: B, envs per rank.
        world_size: W.

    Returns:
        ``[n_r]`` int64 indices into the rank's flat batch ``[T * B]`` (``t * B + e - r * B``), in
        the order they come in ``idx``.
    """
    global_envs = local_envs * world_size
    t = torch.div(idx, global_envs, rounding_mode="floor")
    e = idx - t * global_envs
    mine = torch.div(e, local_envs, rounding_mode="floor") == rank
    return (t * local_envs + e - rank * local_envs)[mine]
