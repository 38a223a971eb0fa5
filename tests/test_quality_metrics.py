"""The motion-quality metrics against hand-computed values on tiny inputs."""

from __future__ import annotations

import numpy as np
import pytest

from warp_physdiff.metrics import quality as q


def test_distance_matrix_hand_values():
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[3.0, 4.0], [1.0, 0.0], [0.0, -2.0]])
    expected = np.array([[5.0, 1.0, 2.0], [np.sqrt(4 + 16), 0.0, np.sqrt(1 + 4)]])
    np.testing.assert_allclose(q.euclidean_distance_matrix(a, b), expected, atol=1e-12)
    with pytest.raises(ValueError, match="b: expected 2 columns"):
        q.euclidean_distance_matrix(a, np.zeros((2, 3)))


def test_r_precision_hand_ranks():
    # batch of 3: text 0's own motion is its nearest (distances 1, 6, 7), text 1's the 2nd
    # nearest (10.05, 4, 3), text 2's the 3rd nearest (9, 11.66, 12.21).
    t = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    m = np.array([[0.0, 1.0], [6.0, 0.0], [7.0, 0.0]])
    np.testing.assert_allclose(q.r_precision(t, m, top_k=3, batch_size=3), [1 / 3, 2 / 3, 1.0])
    # two batches; the incomplete third is dropped
    t2 = np.concatenate([t, t + 100, [[500.0, 0.0]]])
    m2 = np.concatenate([m, t + 100, [[900.0, 0.0]]])
    np.testing.assert_allclose(q.r_precision(t2, m2, top_k=2, batch_size=3), [(1 + 3) / 6, (2 + 3) / 6])
    with pytest.raises(ValueError, match="at least batch_size"):
        q.r_precision(t, m, batch_size=32)
    with pytest.raises(ValueError, match="motion_emb: expected shape"):
        q.r_precision(t, m[:2], batch_size=2)


def test_r_precision_chance_level():
    rng = np.random.default_rng(0)
    t = rng.standard_normal((32 * 200, 4))
    m = rng.standard_normal((32 * 200, 4))  # unrelated to the texts
    top = q.r_precision(t, m, 3, 32)
    np.testing.assert_allclose(top, [1 / 32, 2 / 32, 3 / 32], atol=0.012)


def test_matching_score():
    t = np.array([[0.0, 0.0], [1.0, 1.0]])
    m = np.array([[3.0, 4.0], [1.0, 2.0]])
    assert q.matching_score(t, m) == pytest.approx((5.0 + 1.0) / 2)


def test_frechet_distance_closed_forms():
    # 1-D: (mu1 - mu2)^2 + (s1 - s2)^2 with s the standard deviations
    assert q.frechet_distance([1.0], [[4.0]], [3.0], [[9.0]]) == pytest.approx(4.0 + 1.0)
    # diagonal 2-D: sum over dimensions
    d = q.frechet_distance([0.0, 0.0], np.diag([1.0, 4.0]), [1.0, 2.0], np.diag([4.0, 16.0]))
    assert d == pytest.approx((1 + 4) + (1 + 4))
    with pytest.raises(ValueError, match="sigma2: expected shape"):
        q.frechet_distance([0.0, 0.0], np.eye(2), [0.0, 0.0], np.eye(3))


def test_fid_of_samples():
    x = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0], [2.0, 2.0]])
    assert q.fid(x, x) == pytest.approx(0.0, abs=1e-9)
    # a shift by (3, 4) moves only the mean: FID = 25
    assert q.fid(x, x + [3.0, 4.0]) == pytest.approx(25.0, abs=1e-9)
    # a scale by 2 about the mean: covariance 4/3 I -> 16/3 I, FID = 2 (sqrt(c1) - sqrt(c2))^2
    c1, c2 = 4.0 / 3.0, 16.0 / 3.0
    assert q.fid(x, 2 * (x - 1) + 1) == pytest.approx(2 * (np.sqrt(c1) - np.sqrt(c2)) ** 2, abs=1e-9)


def test_diversity_and_multimodality_follow_their_draws():
    emb = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0], [0.0, 1.0]])
    rng, ref = np.random.default_rng(5), np.random.default_rng(5)
    got = q.diversity(emb, 3, rng)
    i = ref.choice(4, 3, replace=False)
    j = ref.choice(4, 3, replace=False)
    expected = np.mean([np.hypot(*(emb[a] - emb[b])) for a, b in zip(i, j)])
    assert got == pytest.approx(expected)
    # every point equidistant from every other: diversity = 1 * P(pair distinct)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3) / 2]])
    assert 0.0 <= q.diversity(tri, 3, np.random.default_rng(0)) <= 1.0
    with pytest.raises(ValueError, match="times"):
        q.diversity(emb, 5, rng)

    # two classes, each a pair of points 2 apart (class 0) and 10 apart (class 1); class 2 has one
    # sample and is skipped. With times=1, each class contributes one pair: distance 0 or its gap.
    emb = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 0.0], [0.0, 10.0], [7.0, 7.0]])
    labels = np.array([0, 0, 1, 1, 2])
    rng, ref = np.random.default_rng(3), np.random.default_rng(3)
    got = q.multimodality(emb, labels, 1, rng)
    d = []
    for c, gap in ((0, 2.0), (1, 10.0)):
        idx = np.flatnonzero(labels == c)
        a, b = ref.choice(idx, 1, replace=False), ref.choice(idx, 1, replace=False)
        d.append(0.0 if a[0] == b[0] else gap)
    assert got == pytest.approx(np.mean(d))
    with pytest.raises(ValueError, match="at least one condition"):
        q.multimodality(emb[:1], labels[:1], 3, rng)


def test_accuracy_and_confusion():
    pred = np.array([0, 1, 1, 2, 2, 2])
    true = np.array([0, 1, 2, 2, 2, 0])
    assert q.accuracy(pred, true) == pytest.approx(4 / 6)
    cm = q.confusion_matrix(pred, true, 3)
    np.testing.assert_array_equal(cm, [[1, 0, 1], [0, 1, 0], [0, 1, 2]])
    with pytest.raises(ValueError, match="class indices"):
        q.confusion_matrix(pred, true, 2)


def test_confidence_interval_is_mdm_formula():
    mean, half = q.confidence_interval([1.0, 2.0, 3.0])
    assert mean == pytest.approx(2.0)
    assert half == pytest.approx(1.96 * np.sqrt(2.0 / 3.0) / np.sqrt(3.0))
    assert q.confidence_interval([0.5]) == (0.5, 0.0)
    with pytest.raises(ValueError, match="values"):
        q.confidence_interval([])
