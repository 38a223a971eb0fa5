"""Motion-quality metrics on evaluator embeddings: pure numpy functions.

These are the numbers of the text-to-motion protocol of Guo et al. (CVPR 2022), as used by MDM
and PhysDiff (FID, R-Precision, MM-Dist, Diversity, MultiModality), and of the action-to-motion
protocol of ACTOR / MDM (Accuracy, FID, Diversity, Multimodality). Every function takes embeddings
that a trained evaluator produced (see :mod:`warp_physdiff.metrics.evaluator`); none of them
knows about networks or motions. Distances are Euclidean in the embedding space (unitless).

Shapes: ``N`` samples, ``D`` embedding size, ``C`` classes.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

__all__ = [
    "euclidean_distance_matrix",
    "r_precision",
    "matching_score",
    "activation_statistics",
    "frechet_distance",
    "fid",
    "diversity",
    "multimodality",
    "accuracy",
    "confusion_matrix",
    "confidence_interval",
]


def _as_2d(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 1:
        raise ValueError(f"{name}: expected an array of shape (N, D) with N >= 1, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: non-finite value (NaN or inf) at row {int(np.argmax(~np.isfinite(a).all(1)))}")
    return a


def euclidean_distance_matrix(a, b) -> np.ndarray:
    """Pairwise Euclidean distances.

    Args:
        a: (N, D) embeddings.
        b: (M, D) embeddings.

    Returns:
        (N, M) distances ``|a_i - b_j|``.
    """
    a = _as_2d("a", a)
    b = _as_2d("b", b)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"b: expected {a.shape[1]} columns like a, got {b.shape[1]}")
    d2 = (a * a).sum(1)[:, None] - 2.0 * a @ b.T + (b * b).sum(1)[None, :]
    return np.sqrt(np.maximum(d2, 0.0))


def r_precision(text_emb, motion_emb, top_k: int = 3, batch_size: int = 32) -> np.ndarray:
    """R-Precision: how often a text's own motion is among its ``k`` nearest motions in its batch.

    Row ``i`` of ``text_emb`` and of ``motion_emb`` form a pair. The rows are cut into consecutive
    batches of ``batch_size`` (an incomplete last batch is dropped, as in the protocol's loader);
    in each batch every text ranks the batch's motions by distance, and top-k counts the texts whose
    own motion ranks within the first ``k`` (ties are broken by row order, as a stable argsort does).
    Chance level for top-k is ``k / batch_size`` (3/32 = 0.094 for top-3).

    Args:
        text_emb: (N, D) text embeddings, N >= batch_size.
        motion_emb: (N, D) motion embeddings of the paired motions.
        top_k: largest k.
        batch_size: texts and motions ranked together (32 in the protocol).

    Returns:
        (top_k,) fraction of texts retrieved within top-1, top-2, ..., top-k.
    """
    t = _as_2d("text_emb", text_emb)
    m = _as_2d("motion_emb", motion_emb)
    if t.shape != m.shape:
        raise ValueError(f"motion_emb: expected shape {t.shape} like text_emb, got {m.shape}")
    if batch_size < 1 or not (1 <= top_k <= batch_size):
        raise ValueError(f"top_k, batch_size: expected 1 <= top_k <= batch_size, got {top_k}, {batch_size}")
    n_batches = t.shape[0] // batch_size
    if n_batches < 1:
        raise ValueError(f"text_emb: expected at least batch_size={batch_size} rows, got {t.shape[0]}")
    hits = np.zeros(top_k)
    for b in range(n_batches):
        sl = slice(b * batch_size, (b + 1) * batch_size)
        dist = euclidean_distance_matrix(t[sl], m[sl])
        order = np.argsort(dist, axis=1, kind="stable")
        rank = np.argmax(order == np.arange(batch_size)[:, None], axis=1)  # 0 = nearest
        for k in range(top_k):
            hits[k] += np.count_nonzero(rank <= k)
    return hits / (n_batches * batch_size)


def matching_score(text_emb, motion_emb) -> float:
    """MM-Dist (the protocol's "matching score"): mean distance between paired text and motion.

    Args:
        text_emb: (N, D) text embeddings.
        motion_emb: (N, D) embeddings of the paired motions.
    """
    t = _as_2d("text_emb", text_emb)
    m = _as_2d("motion_emb", motion_emb)
    if t.shape != m.shape:
        raise ValueError(f"motion_emb: expected shape {t.shape} like text_emb, got {m.shape}")
    return float(np.linalg.norm(t - m, axis=1).mean())


def activation_statistics(emb) -> tuple[np.ndarray, np.ndarray]:
    """Mean (D,) and covariance (D, D) of embeddings (N, D), N >= 2 (unbiased covariance)."""
    e = _as_2d("emb", emb)
    if e.shape[0] < 2:
        raise ValueError(f"emb: expected at least 2 rows for a covariance, got {e.shape[0]}")
    return e.mean(0), np.cov(e, rowvar=False)


def frechet_distance(mu1, sigma1, mu2, sigma2, eps: float = 1e-6) -> float:
    """Fréchet distance between Gaussians N(mu1, sigma1) and N(mu2, sigma2).

    ``|mu1 - mu2|^2 + tr(sigma1 + sigma2 - 2 (sigma1 sigma2)^(1/2))``. When the product is near
    singular, ``eps`` is added to both diagonals (as in the FID reference code).

    Args:
        mu1, mu2: (D,) means.
        sigma1, sigma2: (D, D) covariances.
    """
    mu1 = np.atleast_1d(np.asarray(mu1, dtype=np.float64))
    mu2 = np.atleast_1d(np.asarray(mu2, dtype=np.float64))
    s1 = np.atleast_2d(np.asarray(sigma1, dtype=np.float64))
    s2 = np.atleast_2d(np.asarray(sigma2, dtype=np.float64))
    D = mu1.shape[0]
    for name, a, shape in (("mu2", mu2, (D,)), ("sigma1", s1, (D, D)), ("sigma2", s2, (D, D))):
        if a.shape != shape:
            raise ValueError(f"{name}: expected shape {shape} to match mu1, got {a.shape}")
    diff = mu1 - mu2
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.all(np.isfinite(covmean)):
        offset = np.eye(D) * eps
        covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    if np.iscomplexobj(covmean):
        covmean = covmean.real
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))


def fid(real_emb, gen_emb) -> float:
    """FID: Fréchet distance between Gaussian fits of real (N, D) and generated (M, D) embeddings."""
    mu1, s1 = activation_statistics(real_emb)
    mu2, s2 = activation_statistics(gen_emb)
    return frechet_distance(mu1, s1, mu2, s2)


def diversity(emb, times: int, rng: np.random.Generator) -> float:
    """Diversity: mean distance between two random subsets of ``times`` samples each.

    Two index sets of size ``times`` are drawn without replacement (independently of each other)
    and the distance of the i-th pair is averaged (the protocol draws 300 pairs for text, 200 for
    action).

    Args:
        emb: (N, D) embeddings, N >= times.
        times: number of pairs.
        rng: random generator (the draw is reproducible for a seeded generator).
    """
    e = _as_2d("emb", emb)
    if not (1 <= times <= e.shape[0]):
        raise ValueError(f"times: expected 1 <= times <= N={e.shape[0]}, got {times}")
    i = rng.choice(e.shape[0], times, replace=False)
    j = rng.choice(e.shape[0], times, replace=False)
    return float(np.linalg.norm(e[i] - e[j], axis=1).mean())


def multimodality(emb, labels, times: int, rng: np.random.Generator) -> float:
    """Multimodality: mean distance between pairs of samples generated for the same condition.

    For every condition (a class label, or the index of a text generated several times) that has
    at least ``2`` samples, ``times`` pairs are drawn (indices without replacement within each of
    the two draws, so ``times`` is capped at the class size) and their distances averaged; the
    result is the mean over all such pairs of all conditions.

    Args:
        emb: (N, D) embeddings.
        labels: (N,) condition of each sample (any hashable values).
        times: pairs per condition (20 in ACTOR's action protocol, 10 in the text protocol).
        rng: random generator.
    """
    e = _as_2d("emb", emb)
    lab = np.asarray(labels)
    if lab.shape != (e.shape[0],):
        raise ValueError(f"labels: expected shape ({e.shape[0]},), got {lab.shape}")
    if times < 1:
        raise ValueError(f"times: expected a positive integer, got {times}")
    dists = []
    for c in np.unique(lab):
        idx = np.flatnonzero(lab == c)
        if idx.size < 2:
            continue
        n = min(times, idx.size)
        a = rng.choice(idx, n, replace=False)
        b = rng.choice(idx, n, replace=False)
        dists.append(np.linalg.norm(e[a] - e[b], axis=1))
    if not dists:
        raise ValueError("labels: expected at least one condition with 2 or more samples")
    return float(np.concatenate(dists).mean())


def accuracy(predicted, labels) -> float:
    """Fraction of predicted class indices (N,) equal to the true ones (N,)."""
    p = np.asarray(predicted)
    y = np.asarray(labels)
    if p.ndim != 1 or p.shape != y.shape or p.size == 0:
        raise ValueError(f"predicted, labels: expected two non-empty (N,) arrays, got {p.shape}, {y.shape}")
    return float(np.mean(p == y))


def confusion_matrix(predicted, labels, num_classes: int) -> np.ndarray:
    """(C, C) counts: row = true class, column = predicted class."""
    p = np.asarray(predicted, dtype=np.int64)
    y = np.asarray(labels, dtype=np.int64)
    if p.ndim != 1 or p.shape != y.shape:
        raise ValueError(f"predicted, labels: expected two (N,) arrays, got {p.shape}, {y.shape}")
    if p.size and (min(p.min(), y.min()) < 0 or max(p.max(), y.max()) >= num_classes):
        raise ValueError(f"predicted, labels: expected class indices in [0, {num_classes})")
    cm = np.zeros((num_classes, num_classes), dtype=np.int64)
    np.add.at(cm, (y, p), 1)
    return cm


def confidence_interval(values) -> tuple[float, float]:
    """Mean and 95% confidence half-width over repetitions, as MDM reports them.

    ``half = 1.96 * std / sqrt(R)`` with the population standard deviation (``ddof=0``) of the R
    values, which is what MDM's evaluation script computes. One value gives a half-width of 0.

    Args:
        values: (R,) one metric over R repeated generations.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"values: expected a non-empty array of finite numbers, got {v!r}")
    return float(v.mean()), float(1.96 * v.std() / np.sqrt(v.size))
