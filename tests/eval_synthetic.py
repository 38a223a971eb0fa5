"""Synthetic HumanML3D-shaped data for the evaluator tests: clips whose features depend on a
content (which feature dimensions oscillate, at which frequency) and a style (offset and speed),
with captions written from the two, as the corpus's templated captions are."""

from __future__ import annotations

import numpy as np

from warp_physdiff.metrics.data import FEATURE_DIM, FeatureSet

CONTENTS = ["walks forward", "runs", "waves", "kicks", "jumps", "bows", "turns left", "crouches"]
STYLES = ["happily", "sadly", "slowly", "quickly", "proudly"]
TEMPLATES = ["a person {c} {s}", "someone {c} {s}"]


def synthetic_split(clips_per_group: int, seed: int, noise: float = 0.3,
                    contents=CONTENTS, styles=STYLES) -> FeatureSet:
    """``clips_per_group`` clips of every (content, style) pair; the class signatures are fixed
    (seed 1234), the clips' lengths, phases and noise come from ``seed``."""
    sig = np.random.default_rng(1234)
    dims = [sig.choice(FEATURE_DIM, 40, replace=False) for _ in contents]
    freqs = [sig.uniform(0.3, 2.0, 40) for _ in contents]
    content_offsets = [sig.normal(0.0, 1.0, FEATURE_DIM) for _ in contents]
    offsets = [sig.normal(0.0, 0.6, FEATURE_DIM) for _ in styles]
    speeds = sig.uniform(0.6, 1.6, len(styles))
    rng = np.random.default_rng(seed)
    feats, caps, labels, ids = [], [], [], []
    for ci, c in enumerate(contents):
        for si, s in enumerate(styles):
            for k in range(clips_per_group):
                T = int(rng.integers(24, 120))
                t = np.arange(T) / 20.0
                f = content_offsets[ci][None, :] + offsets[si][None, :] + noise * rng.standard_normal((T, FEATURE_DIM))
                phase = rng.uniform(0, 2 * np.pi, 40)
                f[:, dims[ci]] += 2.0 * np.sin(2 * np.pi * freqs[ci] * speeds[si] * t[:, None] + phase)
                feats.append(f.astype(np.float32))
                caps.append([tpl.format(c=c, s=s) for tpl in TEMPLATES])
                labels.append(c.split()[0])
                ids.append(f"{c.split()[0]}_{s}_{k:03d}")
    return FeatureSet(feats, caps, labels, ids)
