"""Atomic, sharded checkpoints that load with ``torch.load(weights_only=True)``.

A checkpoint is a folder::

    epoch_000123/
        manifest.json      the structure of the saved state (JSON) with tensor references
        shard_00000.pt     flat dicts of tensors (``torch.save``), each file <= max_file_bytes
        shard_00001.pt     ...

The saved *state* is any nesting of dicts, lists and tuples whose leaves are tensors, ints,
floats, strings, bools or None (a model's and an optimiser's ``state_dict``, RNG states,
counters, the config). Tensors are stored on the CPU in their own dtype, so a reload is bitwise;
a tensor larger than one file is split into flat chunks. The folder is written under a
temporary name and renamed into place, and ``latest.json`` beside it (the pointer
:func:`latest_checkpoint` reads) is replaced atomically, so an interrupted save never leaves a
half-written checkpoint in use.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import torch

from ..fileio import atomic_path

__all__ = ["save_checkpoint", "load_checkpoint", "latest_checkpoint", "MAX_FILE_BYTES"]

MAX_FILE_BYTES = 15 * 2**20
"""Default bound on each checkpoint file's size [bytes] (under 16 MiB with room for pickle framing)."""

_FORMAT = 1


class _Packer:
    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.shards: list[dict[str, torch.Tensor]] = [{}]
        self.sizes = [0]
        self.n = 0

    def _put(self, t: torch.Tensor) -> list:
        nbytes = t.numel() * t.element_size()
        if self.sizes[-1] and self.sizes[-1] + nbytes > self.max_bytes:
            self.shards.append({})
            self.sizes.append(0)
        key = f"t{self.n}"
        self.n += 1
        self.shards[-1][key] = t
        self.sizes[-1] += nbytes
        return [len(self.shards) - 1, key]

    def tensor(self, t: torch.Tensor) -> dict:
        t = t.detach().to("cpu")
        flat = t.reshape(-1)
        per = max(1, self.max_bytes // max(1, t.element_size()))
        chunks = []
        for a in range(0, max(1, flat.numel()), per):
            chunks.append(self._put(flat[a:a + per].clone()))
        return {"__tensor__": chunks, "shape": list(t.shape), "dtype": str(t.dtype).removeprefix("torch.")}

    def encode(self, x: Any, where: str) -> Any:
        if isinstance(x, torch.Tensor):
            return self.tensor(x)
        if isinstance(x, dict):
            if all(isinstance(k, str) for k in x):
                return {"__dict__": {k: self.encode(v, f"{where}.{k}") for k, v in x.items()}}
            return {"__items__": [[self.encode(k, where), self.encode(v, f"{where}[{k!r}]")] for k, v in x.items()]}
        if isinstance(x, tuple):
            return {"__tuple__": [self.encode(v, f"{where}[{i}]") for i, v in enumerate(x)]}
        if isinstance(x, list):
            return [self.encode(v, f"{where}[{i}]") for i, v in enumerate(x)]
        if x is None or isinstance(x, (bool, int, float, str)):
            return x
        raise ValueError(f"state{where}: cannot save a {type(x).__name__}; expected tensors, dicts, "
                         "lists, tuples, numbers, strings or None")


def _decode(x: Any, shards: list[dict[str, torch.Tensor]], device) -> Any:
    if isinstance(x, list):
        return [_decode(v, shards, device) for v in x]
    if isinstance(x, dict):
        if "__tensor__" in x:
            parts = [shards[s][k] for s, k in x["__tensor__"]]
            flat = parts[0] if len(parts) == 1 else torch.cat(parts)
            t = flat.reshape(x["shape"])
            return t.to(device) if device is not None else t
        if "__dict__" in x:
            return {k: _decode(v, shards, device) for k, v in x["__dict__"].items()}
        if "__items__" in x:
            return {_decode(k, shards, device): _decode(v, shards, device) for k, v in x["__items__"]}
        if "__tuple__" in x:
            return tuple(_decode(v, shards, device) for v in x["__tuple__"])
        raise ValueError(f"manifest: unknown entry {sorted(x)}")
    return x


def _write_json_atomic(path: Path, obj: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1))


def save_checkpoint(folder: str | os.PathLike, state: dict, max_file_bytes: int = MAX_FILE_BYTES,
                    update_latest: bool = True) -> Path:
    """Write ``state`` to the checkpoint folder ``folder`` atomically; returns its path.

    Every file written is at most ``max_file_bytes`` of tensor data. With ``update_latest``,
    ``latest.json`` in the folder's parent is pointed at it.
    """
    if max_file_bytes < 1024:
        raise ValueError(f"max_file_bytes: expected at least 1024, got {max_file_bytes}")
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    packer = _Packer(int(max_file_bytes))
    tree = packer.encode(state, "")
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".tmp-{folder.name}-"))
    try:
        names = []
        for i, shard in enumerate(packer.shards):
            name = f"shard_{i:05d}.pt"
            torch.save(shard, tmp / name)
            names.append(name)
        with open(tmp / "manifest.json", "w") as f:
            json.dump({"format": _FORMAT, "shards": names, "state": tree}, f)
        if folder.exists():
            old = folder.with_name(f".old-{folder.name}-{os.getpid()}")
            os.replace(folder, old)
            os.replace(tmp, folder)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if update_latest:
        _write_json_atomic(folder.parent / "latest.json", {"checkpoint": folder.name})
    return folder


def load_checkpoint(folder: str | os.PathLike, map_location: str | torch.device | None = None) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint` (every file with ``weights_only=True``).

    Tensors go to ``map_location`` (left on the CPU when None).
    """
    folder = Path(folder)
    manifest = folder / "manifest.json"
    if not manifest.is_file():
        raise FileNotFoundError(f"folder: no checkpoint manifest at {str(manifest)!r}")
    with open(manifest) as f:
        m = json.load(f)
    if m.get("format") != _FORMAT:
        raise ValueError(f"{manifest}: expected checkpoint format {_FORMAT}, got {m.get('format')!r}")
    shards = [torch.load(folder / name, map_location="cpu", weights_only=True) for name in m["shards"]]
    return _decode(m["state"], shards, map_location)


def latest_checkpoint(checkpoints_dir: str | os.PathLike) -> Path | None:
    """The checkpoint folder ``latest.json`` in ``checkpoints_dir`` points at, or None."""
    p = Path(checkpoints_dir) / "latest.json"
    if not p.is_file():
        return None
    with open(p) as f:
        name = json.load(f)["checkpoint"]
    folder = Path(checkpoints_dir) / name
    return folder if (folder / "manifest.json").is_file() else None
