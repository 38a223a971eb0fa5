"""Training data for the denoiser: a corpus folder's HumanML3D features, labels and caption embeddings.

Reads the corpus folder (``index.json``, ``features/<id>.npy`` (T, 263) at 20 fps,
``features/mean.npy``, ``features/std.npy``, ``features/meta.json``) and the caption embeddings
written beside it by :func:`embed_captions` (``text_emb.npy`` (N, 384) float32 and
``text_emb.json``: ``{"version": 1, "model": str, "dim": int, "captions": [str] * N,
"clips": {clip_id: [row, ...]}}``).

:class:`WindowBatcher` keeps every frame of a split on one device as a single (F, D) tensor and
draws batches of random windows (MDM-style random crops, up to ``max_frames``) by index arithmetic,
so training needs no data loader and no host-device copies.

:func:`pack_corpus` writes everything training reads into one ``.npz`` (features of the train and
val splits, labels, caption embeddings, normalisation), optionally quantised to 8 bits per value,
so that a corpus travels to a training machine in a few tens of MB; :func:`load_corpus` reads a
pack wherever it reads a corpus folder.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..fileio import atomic_path
from ..motion.humanml3d import FEATURE_DIM, canonical_windows_unchecked
from .denoiser import Condition, PackedLayout, lengths_to_mask

__all__ = ["FeatureCorpus", "load_corpus", "embed_captions", "pack_corpus", "WindowBatcher", "synthetic_corpus",
           "TEXT_EMB_FILE", "TEXT_INDEX_FILE"]

TEXT_EMB_FILE = "text_emb.npy"
TEXT_INDEX_FILE = "text_emb.json"
STD_FLOOR = 1e-4
"""Feature standard deviations below this (constant features) are replaced by 1."""


@dataclass
class FeatureCorpus:
    """One split of a corpus folder, in memory.

    Attributes:
        clip_ids: ids of the clips, in index order.
        features: per clip (T_i, D) float32 raw (unnormalised) HumanML3D features.
        action_names: the corpus's content names (index.json ``contents``), index = label id.
        actions: (N,) int64 label id per clip.
        caption_rows: per clip, rows of ``text_emb`` holding its captions (may be empty).
        text_emb: (M, text_dim) float32 caption embeddings, or None when none were computed.
        text_model: name of the sentence encoder that made ``text_emb`` ("" when none).
        mean: (D,) float32 feature mean (train split).
        std: (D,) float32 feature standard deviation (train split, floored).
        fps: frame rate of the features (20).
    """

    clip_ids: list[str]
    features: list[np.ndarray]
    action_names: list[str]
    actions: np.ndarray
    caption_rows: list[list[int]]
    text_emb: np.ndarray | None
    text_model: str
    mean: np.ndarray
    std: np.ndarray
    fps: float

    @property
    def num_frames(self) -> int:
        return int(sum(len(f) for f in self.features))


def _read_index(root: Path) -> dict:
    path = root / "index.json"
    if not path.is_file():
        raise FileNotFoundError(f"corpus: {path} not found (expected a folder made by prepare-data)")
    index = json.loads(path.read_text())
    for key in ("contents", "clips"):
        if key not in index:
            raise ValueError(f"corpus: index.json lacks the {key!r} field")
    return index


def load_corpus(root: str | os.PathLike, split: str = "train", require_text: bool = False) -> FeatureCorpus:
    """Load one split (``"train"``, ``"val"`` or ``"test"``) of a corpus folder with features, or of
    a ``.npz`` pack made by :func:`pack_corpus`.

    Clips whose features are shorter than 2 frames are skipped. Raises ``ValueError`` when the
    split has no clip with features, and when ``require_text`` is set and the caption embeddings
    are missing.
    """
    if split not in ("train", "val", "test"):
        raise ValueError(f"split: expected 'train', 'val' or 'test', got {split!r}")
    root = Path(root)
    if root.suffix == ".npz":
        return _load_pack(root, split, require_text)
    index = _read_index(root)
    fdir = root / "features"
    for name in ("mean.npy", "std.npy"):
        if not (fdir / name).is_file():
            raise FileNotFoundError(f"corpus: {fdir / name} not found (run the HumanML3D feature stage first)")
    mean = np.load(fdir / "mean.npy").astype(np.float32)
    std = np.load(fdir / "std.npy").astype(np.float32)
    if mean.ndim != 1 or mean.shape != std.shape:
        raise ValueError(f"corpus: mean.npy and std.npy must be (D,), got {mean.shape} and {std.shape}")
    std = np.where(std < STD_FLOOR, 1.0, std).astype(np.float32)
    meta = json.loads((fdir / "meta.json").read_text()) if (fdir / "meta.json").is_file() else {}
    fps = float(meta.get("fps", 20))

    text_emb, text_model, text_clips = None, "", {}
    if (root / TEXT_EMB_FILE).is_file() and (root / TEXT_INDEX_FILE).is_file():
        text_emb = np.load(root / TEXT_EMB_FILE).astype(np.float32)
        tindex = json.loads((root / TEXT_INDEX_FILE).read_text())
        text_model, text_clips = str(tindex.get("model", "")), tindex.get("clips", {})
        text_captions = tindex.get("captions", [])
        if text_emb.ndim != 2 or text_emb.shape[0] != len(text_captions):
            raise ValueError(f"corpus: {TEXT_EMB_FILE} has shape {text_emb.shape}, expected one row per caption "
                             f"of {TEXT_INDEX_FILE} ({len(tindex.get('captions', []))})")
    elif require_text:
        raise FileNotFoundError(f"corpus: {root / TEXT_EMB_FILE} not found (run `warp-physdiff embed-captions "
                                f"--corpus {root}` first)")

    names = [str(c) for c in index["contents"]]
    label = {n: i for i, n in enumerate(names)}
    ids, feats, acts, rows = [], [], [], []
    for clip in index["clips"]:
        if clip.get("split") != split:
            continue
        path = fdir / f"{clip['id']}.npy"
        if not path.is_file():
            continue
        f = np.load(path).astype(np.float32)
        if f.ndim != 2 or f.shape[1] != mean.shape[0]:
            raise ValueError(f"corpus: {path.name} has shape {f.shape}, expected (T, {mean.shape[0]})")
        if len(f) < 2:
            continue
        if not np.isfinite(f).all():
            raise ValueError(f"corpus: {path.name} holds NaN or inf")
        if clip["content"] not in label:
            raise ValueError(f"corpus: clip {clip['id']} has content {clip['content']!r}, not in index contents")
        clip_rows = [int(r) for r in text_clips.get(clip["id"], [])]
        if text_emb is not None:
            want = [c for c in (" ".join(str(c).split()) for c in clip.get("captions", []) or []) if c]
            if [text_captions[r] for r in clip_rows] != want:
                raise ValueError(f"corpus: {TEXT_INDEX_FILE} does not hold the captions of clip {clip['id']} in "
                                 f"index.json (stale embeddings: run embed-captions again)")
        ids.append(clip["id"])
        feats.append(f)
        acts.append(label[clip["content"]])
        rows.append(clip_rows)
    if not ids:
        raise ValueError(f"corpus: no {split} clip with features under {fdir}")
    return FeatureCorpus(ids, feats, names, np.asarray(acts, dtype=np.int64), rows, text_emb, text_model,
                         mean, std, fps)


def embed_captions(root: str | os.PathLike, encoder) -> Path:
    """Embed every caption of the corpus once and write ``text_emb.npy`` + ``text_emb.json``.

    Args:
        root: the corpus folder (its ``index.json`` holds the captions).
        encoder: a :class:`~warp_physdiff.diffusion.text_encoder.TextEncoder` (or anything with
            ``encode(list[str]) -> (N, dim) float32`` and ``name``).

    Returns:
        the path of ``text_emb.npy``. Both files are written atomically.
    """
    root = Path(root)
    index = _read_index(root)
    captions: list[str] = []
    row_of: dict[str, int] = {}
    clips: dict[str, list[int]] = {}
    for clip in index["clips"]:
        rows = []
        for cap in clip.get("captions", []) or []:
            cap = " ".join(str(cap).split())
            if not cap:
                continue
            if cap not in row_of:
                row_of[cap] = len(captions)
                captions.append(cap)
            rows.append(row_of[cap])
        clips[clip["id"]] = rows
    if not captions:
        raise ValueError(f"corpus: no captions in {root / 'index.json'}")
    emb = np.asarray(encoder.encode(captions), dtype=np.float32)
    meta = {"version": 1, "model": encoder.name, "dim": int(emb.shape[1]), "captions": captions, "clips": clips}
    _atomic_write(root / TEXT_EMB_FILE, lambda f: np.save(f, emb))
    _atomic_write(root / TEXT_INDEX_FILE, lambda f: f.write(json.dumps(meta, indent=1).encode()))
    return root / TEXT_EMB_FILE



def _atomic_write(path: Path, write) -> None:
    """Write ``path`` atomically through ``write(binary_file)``."""
    with atomic_path(path, suffix=".tmp") as tmp, open(tmp, "wb") as f:
        write(f)


PACK_VERSION = 1


def pack_corpus(root: str | os.PathLike, out: str | os.PathLike, splits=("train", "val"),
                quantize: str = "uint8") -> Path:
    """Write the splits' features, labels, caption embeddings and normalisation to one ``.npz``.

    Args:
        root: corpus folder with features and caption embeddings.
        out: the ``.npz`` to write (atomically).
        splits: splits to include.
        quantize: ``"uint8"``: each clip's each feature dimension affinely mapped to 0..255 between its
            min and max over the clip (error at most half a step, step = range / 255; the min and max
            themselves, and so binary contact features, are exact); ``"float16"``; or ``"float32"``.

    Returns:
        the path written. Keys: ``version``, ``fps``, ``dim``, ``action_names``, ``text_model``,
        ``mean``, ``std``, ``text_emb``, and per split ``{split}_ids``, ``{split}_actions``,
        ``{split}_lengths``, ``{split}_caption_rows`` (N, C) with -1 padding, ``{split}_frames``
        (F, D) plus, for uint8, ``{split}_lo`` and ``{split}_step`` (N, D) float32.
    """
    if quantize not in ("uint8", "float16", "float32"):
        raise ValueError(f"quantize: expected 'uint8', 'float16' or 'float32', got {quantize!r}")
    arrays: dict[str, np.ndarray] = {}
    first = None
    for split in splits:
        c = load_corpus(root, split, require_text=True)
        first = first or c
        lens = np.array([len(f) for f in c.features], dtype=np.int64)
        width = max(1, max(len(r) for r in c.caption_rows))
        rows = np.full((len(lens), width), -1, dtype=np.int64)
        for i, r in enumerate(c.caption_rows):
            rows[i, : len(r)] = r
        arrays |= {f"{split}_ids": np.array(c.clip_ids), f"{split}_actions": c.actions,
                   f"{split}_lengths": lens, f"{split}_caption_rows": rows}
        if quantize == "uint8":
            lo = np.stack([f.min(0) for f in c.features]).astype(np.float32)
            step = ((np.stack([f.max(0) for f in c.features]) - lo) / 255.0).astype(np.float32)
            safe = np.where(step > 0, step, 1.0)
            codes = [np.rint((f - lo[i]) / safe[i]).clip(0, 255).astype(np.uint8) for i, f in enumerate(c.features)]
            arrays |= {f"{split}_frames": np.concatenate(codes), f"{split}_lo": lo, f"{split}_step": step}
        else:
            arrays[f"{split}_frames"] = np.concatenate(c.features).astype(quantize)
    arrays |= {"version": np.array(PACK_VERSION), "fps": np.array(first.fps), "dim": np.array(first.mean.shape[0]),
               "action_names": np.array(first.action_names), "text_model": np.array(first.text_model),
               "mean": first.mean, "std": first.std, "text_emb": first.text_emb,
               "splits": np.array(list(splits)), "quantize": np.array(quantize)}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write(out, lambda f: np.savez_compressed(f, **arrays))
    return out


def _load_pack(path: Path, split: str, require_text: bool) -> FeatureCorpus:
    if not path.is_file():
        raise FileNotFoundError(f"corpus: pack {path} not found")
    with np.load(path, allow_pickle=False) as z:
        if "version" not in z or int(z["version"]) != PACK_VERSION:
            raise ValueError(f"corpus: {path} is not a version-{PACK_VERSION} feature pack (made by pack_corpus)")
        if split not in [str(s) for s in z["splits"]]:
            raise ValueError(f"corpus: no {split} clip in pack {path} (it holds {[str(s) for s in z['splits']]})")
        lens = z[f"{split}_lengths"]
        ends = np.cumsum(lens)
        frames = z[f"{split}_frames"]
        feats = [frames[e - n: e] for e, n in zip(ends, lens)]
        if str(z["quantize"]) == "uint8":
            lo, step = z[f"{split}_lo"], z[f"{split}_step"]
            feats = [(f.astype(np.float32) * step[i] + lo[i]) for i, f in enumerate(feats)]
        feats = [np.ascontiguousarray(f, dtype=np.float32) for f in feats]
        rows = [[int(r) for r in row if r >= 0] for row in z[f"{split}_caption_rows"]]
        return FeatureCorpus([str(i) for i in z[f"{split}_ids"]], feats, [str(a) for a in z["action_names"]],
                             z[f"{split}_actions"].astype(np.int64), rows, z["text_emb"].astype(np.float32),
                             str(z["text_model"]), z["mean"].astype(np.float32), z["std"].astype(np.float32),
                             float(z["fps"]))


class WindowBatcher:
    """Random-window batches of one split, held on ``device``.

    Args:
        corpus: the split.
        max_frames: window length cap (the model's ``max_frames``).
        min_frames: shortest window drawn (clips shorter than this are used whole).
        device: where the frames live and batches are made.
        use_text: attach caption embeddings (clips without captions then have text masked off).
        use_actions: attach action labels.
        canonical: give each window its own features (:func:`~warp_physdiff.motion.humanml3d.
            canonical_windows`: its own floor, first facing and heading edges) instead of the
            rows cut from the clip's features, so that every window starts as a clip starts.
        facing_sigma: the corpus's heading smoothing [frames] (``features/meta.json``
            ``facing_sigma``), used by ``canonical``.
        clip_start_fraction: fraction of the windows that start at their clip's first frame (the
            rest start uniformly). MDM's HumanML3D loader trains on whole clips, which begin where
            the captured motion begins, and the evaluation's real motions are clip beginnings.

    Every batch draws clips uniformly, a window length uniformly in
    ``[min(min_frames, T_i), min(max_frames, T_i)]`` and a start uniformly; features are
    normalised with the corpus mean and std. Each sample's text is one of its captions at random.
    """

    def __init__(self, corpus: FeatureCorpus, max_frames: int, min_frames: int = 40, device="cpu",
                 use_text: bool = True, use_actions: bool = True, canonical: bool = False,
                 facing_sigma: float = 20.0, clip_start_fraction: float = 0.0) -> None:
        if min_frames < 1 or min_frames > max_frames:
            raise ValueError(f"min_frames: expected 1 to max_frames={max_frames}, got {min_frames}")
        if not (0.0 <= clip_start_fraction <= 1.0):
            raise ValueError(f"clip_start_fraction: expected a number in [0, 1], got {clip_start_fraction!r}")
        self.clip_start_fraction = float(clip_start_fraction)
        if not (np.isfinite(facing_sigma) and facing_sigma >= 0):
            raise ValueError(f"facing_sigma: expected a number >= 0 of frames, got {facing_sigma!r}")
        if canonical and corpus.mean.shape[0] != FEATURE_DIM:
            raise ValueError(f"canonical: needs HumanML3D features ({FEATURE_DIM} per frame), the corpus has "
                             f"{corpus.mean.shape[0]}")
        self.device = torch.device(device)
        self.max_frames, self.min_frames = int(max_frames), int(min_frames)
        self.canonical, self.facing_sigma = bool(canonical), float(facing_sigma)
        mean, std = torch.from_numpy(corpus.mean), torch.from_numpy(corpus.std)
        self.mean, self.std = mean.to(self.device), std.to(self.device)
        frames = torch.from_numpy(np.concatenate(corpus.features, 0))
        self.frames = ((frames - mean) / std).to(self.device)
        lens = np.array([len(f) for f in corpus.features], dtype=np.int64)
        self.clip_len = torch.from_numpy(lens).to(self.device)
        self.clip_start = torch.from_numpy(np.concatenate([[0], np.cumsum(lens)[:-1]])).to(self.device)
        self.num_clips = len(lens)
        self._host_len, self._host_start = lens, np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        self._host_actions = corpus.actions.astype(np.int64) if use_actions else None
        self.actions = torch.from_numpy(corpus.actions).to(self.device) if use_actions else None
        self.text_emb = None
        if use_text:
            if corpus.text_emb is None:
                raise ValueError("use_text: the corpus has no caption embeddings (run embed-captions)")
            ncap = np.array([len(r) for r in corpus.caption_rows], dtype=np.int64)
            table = np.zeros((self.num_clips, max(1, int(ncap.max()))), dtype=np.int64)
            for i, r in enumerate(corpus.caption_rows):
                table[i, : len(r)] = r
            self.text_emb = torch.from_numpy(corpus.text_emb).to(self.device)
            self.caption_table = torch.from_numpy(table).to(self.device)
            self.caption_count = torch.from_numpy(ncap).to(self.device)
            self._host_captions, self._host_ncap = table, ncap

    def sample(self, batch_size: int, generator: torch.Generator | None = None):
        """Draw a batch.

        Returns:
            ``(x0, mask, cond)``: x0 (B, max_frames, D) normalised features (zero past each
            length), mask (B, max_frames) bool, and the full :class:`Condition` (no dropout).
        """
        dev = self.device

        def rand(n):
            return torch.rand(n, generator=generator, device=dev)

        clip = (rand(batch_size) * self.num_clips).long().clamp_max(self.num_clips - 1)
        T = self.clip_len[clip]
        hi = T.clamp_max(self.max_frames)
        lo = T.clamp_max(self.min_frames)
        length = lo + (rand(batch_size) * (hi - lo + 1)).long().clamp_max(hi - lo)
        start = (rand(batch_size) * (T - length + 1)).long().clamp_max(T - length)
        if self.clip_start_fraction > 0:  # no extra draw otherwise: the batches of earlier runs stay the same
            start = torch.where(rand(batch_size) < self.clip_start_fraction, 0, start)
        ar = torch.arange(self.max_frames, device=dev)
        mask = lengths_to_mask(length, self.max_frames)
        idx = self.clip_start[clip, None] + start[:, None] + torch.minimum(ar[None, :], length[:, None] - 1)
        x0 = self._windows(idx, length) * mask[..., None]
        cond = Condition()
        if self.actions is not None:
            cond.action = self.actions[clip]
        if self.text_emb is not None:
            n = self.caption_count[clip]
            pick = (rand(batch_size) * n.clamp_min(1)).long().clamp_max((n - 1).clamp_min(0))
            cond.text_emb = self.text_emb[self.caption_table[clip, pick]]
            cond.text_mask = n > 0
        return x0, mask, cond

    def sample_packed(self, batch_size: int, row_tokens: int, rng: np.random.Generator, row_multiple: int = 8):
        """Draw a batch of windows (the distribution of :meth:`sample`) packed into rows of tokens.

        The draw and the packing (first fit, longest window first) run on the host with ``rng``;
        one copy of the slot indices goes to the device (asynchronously from pinned memory on CUDA),
        where the frames are gathered. Each window takes ``length + 1`` slots (its condition token
        and its frames).

        Args:
            batch_size: windows B.
            row_tokens: slots per row L (at least ``max_frames + 1``; 256 suits max_frames 196).
            rng: numpy generator of the draw.
            row_multiple: the number of rows R is rounded up to a multiple of this (fewer distinct
                shapes for torch.compile and CUDA graphs).

        Returns:
            ``(x0, layout, cond)``: x0 (R, L, D) normalised features on frame slots (zero elsewhere),
            the :class:`~warp_physdiff.diffusion.denoiser.PackedLayout`, and the windows' full
            :class:`Condition` (B, no dropout).
        """
        if row_tokens < self.max_frames + 1:
            raise ValueError(f"row_tokens: expected at least max_frames + 1 = {self.max_frames + 1}, got {row_tokens}")
        if batch_size < 1 or row_multiple < 1:
            raise ValueError(f"batch_size, row_multiple: expected positive integers, got {batch_size}, {row_multiple}")
        B, L = int(batch_size), int(row_tokens)
        clip = np.minimum((rng.random(B) * self.num_clips).astype(np.int64), self.num_clips - 1)
        T = self._host_len[clip]
        hi, lo = np.minimum(T, self.max_frames), np.minimum(T, self.min_frames)
        length = lo + np.minimum((rng.random(B) * (hi - lo + 1)).astype(np.int64), hi - lo)
        start = np.minimum((rng.random(B) * (T - length + 1)).astype(np.int64), T - length)
        if self.clip_start_fraction > 0:
            start = np.where(rng.random(B) < self.clip_start_fraction, 0, start)
        need = length + 1
        # First fit, longest window first (1 ms for 256 windows, 4 ms for 1024 on a slow shared core).
        row_of, off_of, free = np.empty(B, np.int64), np.empty(B, np.int64), np.empty(B, np.int64)
        rows = 0
        for i in np.argsort(-need, kind="stable"):
            fits = np.flatnonzero(free[:rows] >= need[i])
            r = int(fits[0]) if len(fits) else rows
            if r == rows:
                free[rows] = L
                rows += 1
            row_of[i], off_of[i] = r, L - free[r]
            free[r] -= need[i]
        R = -(-rows // row_multiple) * row_multiple
        first = np.cumsum(need) - need
        win = np.repeat(np.arange(B), need)
        local = np.arange(int(need.sum())) - first[win]
        slot_row, slot_col = row_of[win], off_of[win] + local
        host = np.zeros((3, R, L), np.int64)
        host[0].fill(-1)
        host[0, slot_row, slot_col] = win
        host[1, slot_row, slot_col] = local
        if self.canonical:  # slots index the (B, max_frames) canonical windows
            host[2, slot_row, slot_col] = np.where(local > 0, win * self.max_frames + local - 1, 0)
        else:
            host[2, slot_row, slot_col] = np.where(local > 0, self._host_start[clip][win] + start[win] + local - 1, 0)
        per_window = [clip, self._host_start[clip] + start, length]
        if self.text_emb is not None:
            n = self._host_ncap[clip]
            pick = np.minimum((rng.random(B) * np.maximum(n, 1)).astype(np.int64), np.maximum(n - 1, 0))
            per_window += [self._host_captions[clip, pick], (n > 0).astype(np.int64)]
        dev = self.device
        idx = torch.from_numpy(host)
        win_t = torch.from_numpy(np.stack(per_window))
        if dev.type == "cuda":
            idx, win_t = idx.pin_memory().to(dev, non_blocking=True), win_t.pin_memory().to(dev, non_blocking=True)
        layout = PackedLayout.from_segments(idx[0], idx[1])
        if self.canonical:
            ar = torch.arange(self.max_frames, device=dev)
            frame_idx = win_t[1, :, None] + torch.minimum(ar[None, :], win_t[2, :, None] - 1)
            windows = self._windows(frame_idx, win_t[2]).reshape(B * self.max_frames, -1)
            x0 = windows[idx[2]] * layout.is_frame[..., None]
        else:
            x0 = self.frames[idx[2]] * layout.is_frame[..., None]
        cond = Condition()
        if self.actions is not None:
            cond.action = self.actions[win_t[0]]
        if self.text_emb is not None:
            cond.text_emb = self.text_emb[win_t[3]]
            cond.text_mask = win_t[4].bool()
        return x0, layout, cond

    def _windows(self, idx: torch.Tensor, length: torch.Tensor) -> torch.Tensor:
        """Normalised windows (B, max_frames, D) of the frames ``idx`` (B, max_frames) of windows
        ``length`` (B,) long (repeated last row past the length): the rows themselves, or with
        ``canonical`` each window's own features (zero past the length)."""
        x = self.frames[idx]
        if not self.canonical:
            return x
        raw = canonical_windows_unchecked(x * self.std + self.mean, length, self.facing_sigma)
        return (raw - self.mean) / self.std


def synthetic_corpus(num_clips: int = 64, frames: tuple[int, int] = (40, 300), dim: int = 263,
                     text_dim: int = 384, num_actions: int = 40, seed: int = 0) -> FeatureCorpus:
    """A :class:`FeatureCorpus` of random (standard normal) features, for speed measurements and tests.

    Args:
        num_clips: clips in the split.
        frames: (shortest, longest) clip length in frames, drawn uniformly.
        dim: features per frame.
        text_dim: size of the random unit caption embeddings (one caption per clip).
        num_actions: number of action labels, drawn uniformly per clip.
        seed: numpy seed.

    The numbers carry no motion: use it where only shapes and lengths matter.
    """
    if num_clips < 1 or not (1 <= frames[0] <= frames[1]) or dim < 1 or text_dim < 1 or num_actions < 1:
        raise ValueError(f"synthetic_corpus: expected positive sizes and 1 <= frames[0] <= frames[1], got "
                         f"num_clips={num_clips}, frames={frames}, dim={dim}, text_dim={text_dim}, "
                         f"num_actions={num_actions}")
    rng = np.random.default_rng(seed)
    lens = rng.integers(frames[0], frames[1] + 1, num_clips)
    feats = [rng.standard_normal((int(n), dim)).astype(np.float32) for n in lens]
    emb = rng.standard_normal((num_clips, text_dim)).astype(np.float32)
    emb /= np.linalg.norm(emb, axis=1, keepdims=True)
    return FeatureCorpus([f"clip{i:04d}" for i in range(num_clips)], feats, [f"action{i}" for i in range(num_actions)],
                         rng.integers(0, num_actions, num_clips).astype(np.int64), [[i] for i in range(num_clips)],
                         emb, "random", np.zeros(dim, np.float32), np.ones(dim, np.float32), 20.0)
