"""Device names given by users, checked before any work."""

from __future__ import annotations

__all__ = ["check_torch_device", "warp_device"]


def check_torch_device(device: str, name: str = "--device") -> str:
    """``device`` after checking that it names a torch device this machine has: 'cpu', 'cuda' or
    'cuda:N'. ``name`` (the argument, e.g. '--device') is named in the ``ValueError``."""
    import torch

    try:
        d = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"{name}: expected 'cpu', 'cuda' or 'cuda:N', got {device!r}") from None
    if d.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{name}: {device!r} asked for, but this machine has no usable CUDA device; "
                             "use --device cpu")
        if d.index is not None and d.index >= torch.cuda.device_count():
            raise ValueError(f"{name}: {device!r} asked for, but this machine has {torch.cuda.device_count()} "
                             f"CUDA device(s) (cuda:0 .. cuda:{torch.cuda.device_count() - 1})")
    elif d.type != "cpu" or d.index is not None:
        raise ValueError(f"{name}: expected 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    return device


def warp_device(device, name: str = "device"):
    """The Warp device ``device`` names ('cpu', 'cuda', 'cuda:N' or a ``wp.Device``), Warp
    initialised; a ``ValueError`` naming ``name`` says what is wrong (an unknown name, or no
    CUDA device on this machine)."""
    import warp as wp

    wp.init()
    try:
        return wp.get_device(device)
    except Exception as exc:
        if str(device).startswith("cuda") and not wp.is_cuda_available():
            raise ValueError(f"{name}: {device!r} asked for, but Warp finds no CUDA device on this machine; "
                             "use 'cpu'") from None
        raise ValueError(f"{name}: expected a Warp device such as 'cpu' or 'cuda:0', got {device!r} ({exc})") from None
