"""A synthetic corpus folder of the real layout (index.json, features/, caption embeddings) for tests.

Features are smooth per-class signals of the HumanML3D shape (T, 263) at 20 fps, not motions;
caption embeddings are random unit vectors (one per class), so no sentence encoder is needed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

DIM = 263


def clip_features(content: int, num_frames: int, phase: float) -> np.ndarray:
    """(num_frames, 263) float32: sinusoids whose frequencies and offsets depend on the class."""
    t = np.arange(num_frames)[:, None] / 20.0
    k = np.arange(DIM)[None, :]
    freq = 0.3 + 0.4 * content + 0.01 * (k % 7)
    return (np.sin(2 * np.pi * freq * t + phase + 0.1 * k) + 0.5 * content * np.cos(0.05 * k)).astype(np.float32)


def write_corpus(root: Path, contents=("walk", "jump", "dance"), clips_per_content: int = 2,
                 frames=(60, 250), text_dim: int = 384, seed: int = 0, with_text: bool = True) -> Path:
    """Write a corpus with ``clips_per_content`` train clips and one val clip per content."""
    rng = np.random.default_rng(seed)
    root = Path(root)
    (root / "features").mkdir(parents=True, exist_ok=True)
    clips, train_feats = [], []
    for ci, name in enumerate(contents):
        for j in range(clips_per_content + 1):
            split = "train" if j < clips_per_content else "val"
            n = int(rng.integers(frames[0], frames[1] + 1))
            f = clip_features(ci, n, phase=float(rng.uniform(0, 6.28)))
            cid = f"{name}_{j:02d}"
            np.save(root / "features" / f"{cid}.npy", f)
            if split == "train":
                train_feats.append(f)
            clips.append({"id": cid, "source": "deepmimic", "split": split, "content": name, "style": None,
                          "mirrored": False, "mirror_of": None, "num_frames": int(n * 1.5),
                          "captions": [f"a person does a {name}", f"someone {name}s"], "motion": f"motions/{cid}.npz"})
    allf = np.concatenate(train_feats)
    np.save(root / "features" / "mean.npy", allf.mean(0).astype(np.float32))
    np.save(root / "features" / "std.npy", allf.std(0).astype(np.float32))
    (root / "features" / "meta.json").write_text(json.dumps({"fps": 20, "sole_offset": 0.02, "dim": DIM}))
    index = {"version": 1, "fps": 30, "contents": list(contents), "styles": [], "clips": clips}
    (root / "index.json").write_text(json.dumps(index))
    if with_text:
        caps, rows = [], {}
        for c in clips:
            rows[c["id"]] = []
            for cap in c["captions"]:
                if cap not in caps:
                    caps.append(cap)
                rows[c["id"]].append(caps.index(cap))
        emb = rng.standard_normal((len(caps), text_dim)).astype(np.float32)
        emb /= np.linalg.norm(emb, axis=1, keepdims=True)
        np.save(root / "text_emb.npy", emb)
        (root / "text_emb.json").write_text(json.dumps({"version": 1, "model": "synthetic", "dim": text_dim,
                                                        "captions": caps, "clips": rows}))
    return root
