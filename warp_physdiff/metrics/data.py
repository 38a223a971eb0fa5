"""Motions as HumanML3D features with their conditions: what the evaluator trains and scores on.

:class:`FeatureSet` holds variable-length 263-d feature sequences (20 fps, *not* normalised) and,
per motion, its captions, content label and a caption group; :func:`load_corpus_features` reads
one split of a corpus folder (``index.json`` + ``features/<id>.npy``, the data interface of
``prepare-data`` and ``prepare-features``); :func:`crop_windows` cuts the fixed-length padded
windows the networks see.

Caption groups: clips that share any caption describe the same thing (the corpus's captions are
templates per content and style), so they share a group (:func:`caption_groups`). Contrastive training does
not push apart motions of one group, and R-Precision batches never hold two motions of one group
(otherwise a text would have two correct motions in its batch and the chance level would not be
``k / 32``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["FEATURE_DIM", "FeatureSet", "caption_groups", "load_corpus_features", "load_normalization",
           "normalization_difference", "crop_windows", "distinct_group_order"]

FEATURE_DIM = 263
"""Size of one HumanML3D feature frame."""


@dataclass
class FeatureSet:
    """Motions as HumanML3D feature sequences with their conditions.

    Attributes:
        features: N arrays (T_i, 263) float32, 20 fps, raw (not normalised).
        captions: N lists of captions (at least one each for text metrics; may be empty lists
            for action-only sets).
        contents: N content (action) labels; empty strings where unknown.
        ids: N names (clip ids), for messages.
        groups: (N,) int caption group of each motion (default: :func:`caption_groups`).
    """

    features: list[np.ndarray]
    captions: list[list[str]]
    contents: list[str]
    ids: list[str] = field(default_factory=list)
    groups: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.features)
        if not self.ids:
            self.ids = [str(i) for i in range(n)]
        for name, seq in (("captions", self.captions), ("contents", self.contents), ("ids", self.ids)):
            if len(seq) != n:
                raise ValueError(f"{name}: expected {n} entries like features, got {len(seq)}")
        feats = []
        for i, f in enumerate(self.features):
            a = np.asarray(f, dtype=np.float32)
            if a.ndim != 2 or a.shape[1] != FEATURE_DIM or a.shape[0] < 1:
                raise ValueError(f"features[{i}] ({self.ids[i]}): expected shape (T, {FEATURE_DIM}), got {a.shape}")
            if not np.all(np.isfinite(a)):
                bad = int(np.argmax(~np.isfinite(a).all(1)))
                raise ValueError(f"features[{i}] ({self.ids[i]}): non-finite value (NaN or inf) at frame {bad}")
            feats.append(a)
        self.features = feats
        self.captions = [list(c) for c in self.captions]
        if self.groups is None:
            self.groups = caption_groups(self.captions)
        else:
            self.groups = np.asarray(self.groups, dtype=np.int64)
            if self.groups.shape != (n,):
                raise ValueError(f"groups: expected shape ({n},), got {self.groups.shape}")

    def __len__(self) -> int:
        return len(self.features)

    @property
    def lengths(self) -> np.ndarray:
        """(N,) frames of each motion."""
        return np.array([f.shape[0] for f in self.features], dtype=np.int64)

    @classmethod
    def from_generated(cls, features, lengths=None, captions: list[str] | None = None,
                       contents: list[str] | None = None) -> "FeatureSet":
        """A set of generated motions, as a sampler holds them.

        Args:
            features: (N, T, 263) raw (not normalised) features at 20 fps, numpy or torch,
                zero-padded past each motion's length.
            lengths: (N,) frames of each motion (None: all T).
            captions: N captions the motions were generated for (None: no text condition).
            contents: N content labels (None: no label).
        """
        x = features.detach().cpu().numpy() if hasattr(features, "detach") else np.asarray(features)
        if x.ndim != 3 or x.shape[2] != FEATURE_DIM:
            raise ValueError(f"features: expected shape (N, T, {FEATURE_DIM}), got {x.shape}")
        n = x.shape[0]
        lens = np.full(n, x.shape[1]) if lengths is None else np.asarray(
            lengths.detach().cpu().numpy() if hasattr(lengths, "detach") else lengths).reshape(-1)
        if lens.shape != (n,) or np.any(lens < 1) or np.any(lens > x.shape[1]):
            raise ValueError(f"lengths: expected {n} integers in [1, {x.shape[1]}], got {lens!r}")
        for name, seq in (("captions", captions), ("contents", contents)):
            if seq is not None and len(seq) != n:
                raise ValueError(f"{name}: expected {n} entries like features, got {len(seq)}")
        caps = [[c] if c else [] for c in captions] if captions is not None else [[] for _ in range(n)]
        return cls([x[i, :int(lens[i])] for i in range(n)], caps, list(contents) if contents is not None else [""] * n)

    def subset(self, index) -> "FeatureSet":
        """The motions at ``index`` (a sequence of ints), keeping their groups."""
        idx = [int(i) for i in index]
        return FeatureSet([self.features[i] for i in idx], [self.captions[i] for i in idx],
                          [self.contents[i] for i in idx], [self.ids[i] for i in idx], self.groups[idx])


def caption_groups(captions: list[list[str]]) -> np.ndarray:
    """(N,) group of each motion: motions linked by a shared caption (transitively) share a group.

    Motions without captions get a group each. Groups are numbered 0, 1, ... in order of first
    appearance.
    """
    parent = list(range(len(captions)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[str, int] = {}
    for i, caps in enumerate(captions):
        for c in caps:
            j = owner.setdefault(c, i)
            ri, rj = find(i), find(j)
            if ri != rj:
                parent[max(ri, rj)] = min(ri, rj)
    numbers: dict[int, int] = {}
    return np.array([numbers.setdefault(find(i), len(numbers)) for i in range(len(captions))], dtype=np.int64)


def _read_index(corpus_dir: Path) -> dict:
    path = corpus_dir / "index.json"
    if not path.is_file():
        raise FileNotFoundError(f"corpus_dir: no index.json in {str(corpus_dir)!r}; expected a folder "
                                "written by `warp-physdiff prepare-data`")
    index = json.loads(path.read_text())
    if not isinstance(index, dict) or not isinstance(index.get("clips"), list):
        raise ValueError(f"{path}: expected a JSON object with a 'clips' list")
    return index


def load_corpus_features(corpus_dir, split: str, min_frames: int = 16) -> FeatureSet:
    """One split of a corpus folder as a :class:`FeatureSet`.

    Args:
        corpus_dir: folder with ``index.json`` and ``features/<id>.npy`` (T, 263) float32.
        split: "train", "val" or "test".
        min_frames: clips with fewer feature frames (20 fps) are left out (the networks downsample
            time by 4), and so are the clips ``features/meta.json`` lists as ``skipped``.

    Returns:
        The split's clips in index order (captions, content label, caption groups).
    """
    if split not in ("train", "val", "test"):
        raise ValueError(f"split: expected 'train', 'val' or 'test', got {split!r}")
    corpus_dir = Path(corpus_dir)
    index = _read_index(corpus_dir)
    meta_path = corpus_dir / "features" / "meta.json"
    skipped = set(json.loads(meta_path.read_text()).get("skipped", [])) if meta_path.is_file() else set()
    feats, caps, contents, ids = [], [], [], []
    for clip in index["clips"]:
        if clip.get("split") != split or clip["id"] in skipped:
            continue
        path = corpus_dir / "features" / f"{clip['id']}.npy"
        if not path.is_file():
            raise FileNotFoundError(f"corpus_dir: no features for clip {clip['id']!r} ({path}); run "
                                    "`warp-physdiff prepare-features --corpus DIR` first")
        f = np.load(path)
        if f.shape[0] < min_frames:
            continue
        feats.append(f)
        caps.append(list(clip.get("captions") or []))
        contents.append(str(clip.get("content") or ""))
        ids.append(str(clip["id"]))
    if not feats:
        raise ValueError(f"split: no clips of split {split!r} with >= {min_frames} feature frames in {corpus_dir}")
    return FeatureSet(feats, caps, contents, ids)


def load_normalization(corpus_dir) -> tuple[np.ndarray, np.ndarray]:
    """The corpus's feature mean and std, each (263,) float32 (``features/mean.npy``, ``std.npy``)."""
    d = Path(corpus_dir) / "features"
    out = []
    for name in ("mean", "std"):
        p = d / f"{name}.npy"
        if not p.is_file():
            raise FileNotFoundError(f"corpus_dir: no features/{name}.npy in {str(corpus_dir)!r}")
        a = np.asarray(np.load(p), dtype=np.float32)
        if a.shape != (FEATURE_DIM,):
            raise ValueError(f"{p}: expected shape ({FEATURE_DIM},), got {a.shape}")
        out.append(a)
    if np.any(out[1] <= 0):
        raise ValueError(f"{d / 'std.npy'}: expected positive entries")
    return out[0], out[1]


def normalization_difference(mean, std, ref_mean, ref_std) -> tuple[int, float, float, str]:
    """Where the feature statistics ``mean``/``std`` differ most from ``ref_mean``/``ref_std``.

    All four are (263,). Differences are in units of ``ref_std``: the mean shift
    ``|mean - ref_mean| / ref_std`` and the std change ``|std - ref_std| / ref_std``.

    Returns:
        ``(index, mean shift, std change, group)`` of the entry with the largest of the two;
        ``group`` names its part of the feature frame (``humanml3d.FEATURE_SLICES``: ``ric``,
        ``rot6d``, ...). Features of one definition made from the same clips give ~0 (float32
        rounding); a network trained on features with other statistics sees shifted inputs.
    """
    from ..motion.humanml3d import FEATURE_SLICES

    arrs = [np.asarray(a, dtype=np.float64).reshape(-1) for a in (mean, std, ref_mean, ref_std)]
    for name, a in zip(("mean", "std", "ref_mean", "ref_std"), arrs):
        if a.shape != (FEATURE_DIM,):
            raise ValueError(f"{name}: expected shape ({FEATURE_DIM},), got {a.shape}")
    if np.any(arrs[3] <= 0):
        raise ValueError("ref_std: expected positive entries")
    d_mean = np.abs(arrs[0] - arrs[2]) / arrs[3]
    d_std = np.abs(arrs[1] - arrs[3]) / arrs[3]
    worst = int(np.argmax(np.maximum(d_mean, d_std)))
    group = next(k for k, sl in FEATURE_SLICES.items() if sl.start <= worst < sl.stop)
    return worst, float(d_mean[worst]), float(d_std[worst]), group


def crop_windows(features: list[np.ndarray], max_frames: int, unit: int,
                 rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
    """Cut each sequence to a window of at most ``max_frames``, a multiple of ``unit`` frames.

    The window length is ``min(T, max_frames)`` rounded down to a multiple of ``unit``; its start
    is uniform over the valid starts when ``rng`` is given, 0 otherwise (deterministic).

    Args:
        features: N arrays (T_i, D), T_i >= unit.
        max_frames: longest window (196 frames = 9.8 s at 20 fps in the protocol).
        unit: the networks' time downsampling (4).
        rng: random generator, or None for windows from the first frame.

    Returns:
        ``(windows (N, L, D) zero-padded float32, lengths (N,) int64)`` with L the longest window.
    """
    if not features:
        raise ValueError("features: expected at least one sequence")
    if max_frames < unit or unit < 1:
        raise ValueError(f"max_frames, unit: expected max_frames >= unit >= 1, got {max_frames}, {unit}")
    lengths = []
    for i, f in enumerate(features):
        L = (min(f.shape[0], max_frames) // unit) * unit
        if L < unit:
            raise ValueError(f"features[{i}]: expected at least {unit} frames, got {f.shape[0]}")
        lengths.append(L)
    lengths = np.asarray(lengths, dtype=np.int64)
    D = features[0].shape[1]
    out = np.zeros((len(features), int(lengths.max()), D), dtype=np.float32)
    for i, (f, L) in enumerate(zip(features, lengths)):
        start = int(rng.integers(0, f.shape[0] - L + 1)) if rng is not None else 0
        out[i, :L] = f[start:start + L]
    return out, lengths


def distinct_group_order(groups, batch_size: int, rng: np.random.Generator) -> np.ndarray:
    """An order of sample indices whose consecutive batches never repeat a group.

    Batches are filled from the groups with the most samples left (ties broken at random), which
    keeps as many samples as possible; samples that cannot fill a last batch of distinct groups
    are left out.

    Args:
        groups: (N,) group of each sample.
        batch_size: samples per batch.
        rng: random generator.

    Returns:
        (B * batch_size,) indices; ``B`` full batches.
    """
    g = np.asarray(groups)
    uniq = np.unique(g)
    if uniq.size < batch_size:
        raise ValueError(f"groups: expected at least batch_size={batch_size} distinct caption groups, "
                         f"got {uniq.size}")
    pools = {u: list(rng.permutation(np.flatnonzero(g == u))) for u in uniq}
    order = []
    while True:
        alive = [u for u in uniq if pools[u]]
        if len(alive) < batch_size:
            break
        sizes = np.array([len(pools[u]) for u in alive], dtype=np.float64)
        key = sizes + rng.random(sizes.size) * 0.5  # largest pools first, random among equals
        chosen = [alive[i] for i in np.argsort(-key)[:batch_size]]
        batch = [pools[u].pop() for u in chosen]
        order.extend(rng.permutation(batch))
    return np.asarray(order, dtype=np.int64)
