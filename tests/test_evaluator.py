"""The evaluator networks, their training and the evaluation tables, on synthetic data of the
corpus's shapes (and, where a corpus is given, on it)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from eval_synthetic import synthetic_split
from warp_physdiff.metrics.data import FeatureSet, crop_windows, distinct_group_order, load_corpus_features
from warp_physdiff.metrics.evaluation import (ProtocolConfig, evaluate_tables, load_generated, noised_control,
                                              real_conditions, save_feature_batch, shuffled_control,
                                              text_to_motion_scores)
from warp_physdiff.metrics.evaluator import (Evaluator, EvaluatorConfig, MotionEncoder, TrainEvaluatorConfig,
                                             contrastive_loss, train_evaluator)

SMALL = EvaluatorConfig(conv_hidden=32, gru_hidden=32, embed_dim=32, text_hidden=64)
FAST = TrainEvaluatorConfig(epochs=20, batch_size=32, lr=2e-3, class_min_train=2, progress=False)


@pytest.fixture(scope="module")
def splits():
    train = synthetic_split(3, seed=0)
    val = synthetic_split(1, seed=1)
    test = synthetic_split(2, seed=2)
    allf = np.concatenate(train.features)
    return train, val, test, allf.mean(0), allf.std(0)


@pytest.fixture(scope="module")
def trained(splits):
    train, val, _, mean, std = splits
    torch.set_num_threads(1)
    return train_evaluator(train, val, mean, std, SMALL, FAST)


# ------------------------------------------------------------------------------------ data
def test_crop_windows_lengths_and_determinism():
    rng = np.random.default_rng(0)
    feats = [np.arange(n * 2, dtype=np.float32).reshape(n, 2) for n in (7, 30, 300)]
    x, lengths = crop_windows(feats, 196, 4, None)
    np.testing.assert_array_equal(lengths, [4, 28, 196])
    assert x.shape == (3, 196, 2)
    np.testing.assert_array_equal(x[2, :196], feats[2][:196])  # no rng: from the first frame
    assert np.all(x[0, 4:] == 0)
    x2, _ = crop_windows(feats, 196, 4, rng)
    start = int(x2[2, 0, 0]) // 2
    np.testing.assert_array_equal(x2[2], feats[2][start:start + 196])
    with pytest.raises(ValueError, match=r"features\[0\]: expected at least 4 frames"):
        crop_windows([np.zeros((3, 2))], 196, 4, None)


def test_distinct_group_order_never_repeats_a_group_in_a_batch():
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(40), rng.integers(1, 6, 40))
    order = distinct_group_order(groups, 32, rng)
    assert order.size % 32 == 0 and order.size >= 64
    assert len(set(order.tolist())) == order.size
    for b in order.reshape(-1, 32):
        assert np.unique(groups[b]).size == 32
    with pytest.raises(ValueError, match="distinct caption groups"):
        distinct_group_order(np.zeros(50, dtype=int), 32, rng)


def test_feature_set_checks_and_groups():
    f = np.zeros((10, 263), np.float32)
    s = FeatureSet([f, f, f], [["a b"], ["c"], ["a b"]], ["x", "y", "x"])
    np.testing.assert_array_equal(s.groups, [0, 1, 0])
    with pytest.raises(ValueError, match=r"features\[1\] \(1\): expected shape \(T, 263\)"):
        FeatureSet([f, np.zeros((10, 262))], [[], []], ["", ""])
    bad = f.copy()
    bad[4, 7] = np.nan
    with pytest.raises(ValueError, match="non-finite value .* at frame 4"):
        FeatureSet([bad], [[]], [""])


# ------------------------------------------------------------------------------------ networks
def test_motion_embedding_does_not_depend_on_padding():
    torch.manual_seed(0)
    enc = MotionEncoder(SMALL, 16).eval()
    rng = np.random.default_rng(0)
    short = torch.from_numpy(rng.standard_normal((1, 24, 263)).astype(np.float32))
    long = torch.from_numpy(rng.standard_normal((1, 96, 263)).astype(np.float32))
    padded = torch.zeros(2, 96, 263)
    padded[0, :24] = short[0]
    padded[1] = long[0]
    with torch.no_grad():
        alone = enc(short, torch.tensor([24]))
        batch = enc(padded, torch.tensor([24, 96]))
    torch.testing.assert_close(batch[0:1], alone, atol=1e-5, rtol=1e-5)


def test_contrastive_loss_hand_value():
    t = torch.tensor([[0.0, 0.0], [0.0, 3.0]])
    m = torch.tensor([[1.0, 0.0], [0.0, 4.0]])
    same = torch.eye(2, dtype=torch.bool)
    # positives: d = 1, 1 -> mean d^2 = 1; negatives: d(t0, m1) = 4, d(t1, m0) = sqrt(10)
    expected = 1.0 + ((5.0 - 4.0) ** 2 + (5.0 - np.sqrt(10.0)) ** 2) / 2
    assert float(contrastive_loss(t, m, same, 5.0)) == pytest.approx(expected, rel=1e-6)


def test_training_is_deterministic_and_weights_round_trip(splits, trained, tmp_path):
    train, val, test, mean, std = splits
    small = FeatureSet(train.features[:64], train.captions[:64], train.contents[:64])
    cfg = TrainEvaluatorConfig(epochs=2, batch_size=16, class_min_train=2, progress=False, seed=3)
    a = train_evaluator(small, val, mean, std, SMALL, cfg)
    b = train_evaluator(small, val, mean, std, SMALL, cfg)
    np.testing.assert_array_equal(a.embed_motions(test.features[:8]), b.embed_motions(test.features[:8]))
    c = train_evaluator(small, val, mean, std, SMALL, TrainEvaluatorConfig(epochs=2, batch_size=16, seed=4,
                                                                           class_min_train=2, progress=False))
    assert not np.allclose(a.embed_motions(test.features[:8]), c.embed_motions(test.features[:8]))

    trained.save(tmp_path / "ev")
    assert (tmp_path / "ev" / "NOTICE.md").read_text().count("non-commercial") == 1
    back = Evaluator.load(tmp_path / "ev")
    assert back.classes == trained.classes
    np.testing.assert_array_equal(back.embed_motions(test.features[:8]), trained.embed_motions(test.features[:8]))
    np.testing.assert_array_equal(back.embed_texts(test.captions[0]), trained.embed_texts(test.captions[0]))
    np.testing.assert_array_equal(back.classify(test.features[:8])[0], trained.classify(test.features[:8])[0])
    with pytest.raises(FileNotFoundError, match="config.json and weights.npz"):
        Evaluator.load(tmp_path / "nothing")


# ------------------------------------------------------------------------------------ protocol
def test_real_motions_score_better_than_controls(splits, trained):
    _, _, test, _, _ = splits
    # the synthetic clips carry per-frame noise already: the noised control needs a strong noise
    text, action = evaluate_tables(trained, test, config=ProtocolConfig(repeats=2, seed=0, noise_std=3.0))
    real, noised, shuffled = (text.row(n) for n in ("real", "real + noise (3 std)", "real, shuffled conditions"))
    top1 = {r.name: r.summary("R-Prec top-1")[0] for r in (real, noised, shuffled)}
    top3 = {r.name: r.summary("R-Prec top-3")[0] for r in (real, noised, shuffled)}
    assert top3["real"] > 0.5 and top3["real"] > top3["real, shuffled conditions"] + 0.3
    assert top1["real"] > top1["real + noise (3 std)"]
    assert real.summary("FID")[0] < noised.summary("FID")[0]
    assert real.summary("MM-Dist")[0] < shuffled.summary("MM-Dist")[0]
    assert real.summary("MultiModality") is None  # only generated rows have it
    acc = {r.name: r.summary("Accuracy")[0] for r in action.rows}
    assert acc["real"] >= 0.9 and acc["real, shuffled conditions"] < 0.5
    assert action.row("real").summary("FID")[0] < action.row("real + noise (3 std)").summary("FID")[0]
    md = text.to_markdown()
    assert "| real (R=2) |" in md and "0.094 (top-3)" in md


def test_generated_sets_from_files(splits, trained, tmp_path):
    _, _, test, _, _ = splits
    rng = np.random.default_rng(0)
    # "generated" = the real test motions with each caption used twice (MultiModality defined)
    feats = test.features + test.features
    caps = [c[0] for c in test.captions] * 2
    contents = test.contents * 2
    p = save_feature_batch(tmp_path / "gen.npz", feats, caps, contents)
    gen = load_generated(p)
    assert len(gen) == len(feats) and gen.captions[0] == [caps[0]] and gen.contents[5] == contents[5]
    np.testing.assert_array_equal(gen.features[3], feats[3])
    scores = text_to_motion_scores(trained, test, gen, rng, ProtocolConfig())
    # pairs of the same motions (windows differ by at most 3 frames): far below the diversity
    assert scores["MultiModality"] < 0.1 * scores["Diversity"]
    text, action = evaluate_tables(trained, test, {"gen": [gen, load_generated(p)]}, ProtocolConfig(repeats=3),
                                   controls=False)
    assert [r.name for r in text.rows] == ["gen"] and text.row("gen").repeats == 2
    assert action.row("gen").summary("Accuracy")[0] >= 0.9
    with pytest.raises(ValueError, match="expected a feature batch"):
        np.savez(tmp_path / "bad.npz", x=np.zeros(3))
        load_generated(tmp_path / "bad.npz")


def test_controls_change_what_they_should(splits):
    _, _, test, _, std = splits
    rng = np.random.default_rng(0)
    real = real_conditions(test, rng)
    assert all(len(c) == 1 and c[0] in test.captions[i] for i, c in enumerate(real.captions))
    noised = noised_control(real, std, 0.5, rng)
    diff = np.concatenate([n - f for n, f in zip(noised.features, real.features)])
    np.testing.assert_allclose(diff.std(0) / std, 0.5, rtol=0.1)
    shuf = shuffled_control(real, rng)
    assert sorted(map(tuple, shuf.captions)) == sorted(map(tuple, real.captions))
    assert shuf.captions != real.captions


# ------------------------------------------------------------------------------------ corpus + CLI
def _write_corpus(root: Path, splits) -> Path:
    train, val, test, mean, std = splits
    (root / "features").mkdir(parents=True)
    clips = []
    for split, s in (("train", train), ("val", val), ("test", test)):
        for i in range(len(s)):
            cid = f"{split}_{s.ids[i]}"
            np.save(root / "features" / f"{cid}.npy", s.features[i])
            clips.append({"id": cid, "source": "bandai-namco-2", "split": split, "content": s.contents[i],
                          "style": None, "mirrored": False, "mirror_of": None, "num_frames": 0,
                          "captions": s.captions[i], "motion": f"motions/{cid}.npz"})
    np.save(root / "features" / "mean.npy", mean.astype(np.float32))
    np.save(root / "features" / "std.npy", std.astype(np.float32))
    (root / "index.json").write_text(json.dumps({"version": 1, "fps": 30, "contents": [], "styles": [],
                                                 "clips": clips}))
    return root


def test_cli_train_and_evaluate(splits, tmp_path, capsys):
    from warp_physdiff.cli import main

    corpus = _write_corpus(tmp_path / "corpus", splits)
    test = load_corpus_features(corpus, "test")
    assert len(test) == len(splits[2]) and test.captions[0] == splits[2].captions[0]
    assert main(["train-evaluator", "--corpus", str(corpus), "--out", str(tmp_path / "ev"), "--epochs", "1",
                 "--threads", "1"]) == 0
    assert (tmp_path / "ev" / "weights.npz").is_file()
    assert main(["evaluate", "--corpus", str(corpus), "--evaluator", str(tmp_path / "ev"), "--repeats", "1",
                 "--json", str(tmp_path / "t.json")]) == 0
    out = capsys.readouterr().out
    assert "### Text-to-motion" in out and "| real (R=1) |" in out and "### Action-to-motion" in out
    tables = json.loads((tmp_path / "t.json").read_text())
    assert set(tables["text_to_motion"]["rows"]) == {"real", "real + noise (0.5 std)", "real, shuffled conditions"}
    assert main(["evaluate", "--corpus", str(tmp_path / "none"), "--evaluator", str(tmp_path / "ev")]) == 2
    # generated motions: one feature batch per repetition, no controls
    test = splits[2]
    gens = []
    for r in range(2):
        gens.append(str(save_feature_batch(tmp_path / f"gen{r}.npz", test.features, [c[r % 2] for c in test.captions],
                                           test.contents)))
    assert main(["evaluate", "--corpus", str(corpus), "--evaluator", str(tmp_path / "ev"), "--motions", *gens,
                 "--name", "mine", "--no-controls"]) == 0
    out = capsys.readouterr().out
    assert "| mine (R=2) |" in out and "| real" not in out
    assert main(["evaluate", "--corpus", str(corpus), "--evaluator", str(tmp_path / "ev"), "--no-controls"]) == 2


# ------------------------------------------------------------------------------------ the corpus
@pytest.mark.shared_data
def test_shipped_evaluator_on_the_corpus():
    """With WARP_PHYSDIFF_CORPUS naming a built corpus (HumanML3D stage done): the shipped weights
    rank real test motions far above chance and classify them at >= 90%."""
    corpus = os.environ.get("WARP_PHYSDIFF_CORPUS")
    if not corpus or not (Path(corpus) / "features").is_dir():
        pytest.skip("WARP_PHYSDIFF_CORPUS does not name a corpus with features")
    from warp_physdiff.metrics.data import load_normalization

    ev = Evaluator.load()
    ev.check_normalization(*load_normalization(corpus))  # the shipped weights match these features
    test = load_corpus_features(corpus, "test")
    text, action = evaluate_tables(ev, test, config=ProtocolConfig(repeats=2))
    assert text.row("real").summary("R-Prec top-3")[0] > 3 * 3 / 32
    assert text.row("real").summary("R-Prec top-3")[0] > text.row("real, shuffled conditions").summary("R-Prec top-3")[0]
    assert text.row("real").summary("FID")[0] < text.row("real + noise (0.5 std)").summary("FID")[0]
    assert action.row("real").summary("Accuracy")[0] >= 0.9


def test_caption_groups_join_clips_that_share_a_caption():
    from warp_physdiff.metrics.data import caption_groups

    caps = [["a", "b"], ["c"], ["b", "d"], [], ["d"], ["e"], []]
    np.testing.assert_array_equal(caption_groups(caps), [0, 1, 0, 2, 0, 3, 4])


def test_motion_batches_are_scored_through_humanml3d_features(tmp_path):
    humanml3d = pytest.importorskip("warp_physdiff.motion.humanml3d")
    from warp_physdiff.motion.motion import Motion, save_motions

    T = 31
    t = np.arange(T) / 30.0
    root = np.stack([0.8 * t, np.zeros(T), np.full(T, 0.93)], 1)
    quat = np.zeros((T, 24, 4))
    quat[..., 0] = 1.0
    motions = [Motion(30.0, root, quat, meta={"caption": "a person walks forward", "content": "walk"}),
               Motion(30.0, root * [0.5, 1, 1], quat, meta={"caption": "someone walks slowly", "content": "walk"})]
    p = save_motions(motions, tmp_path / "gen.npz")
    gen = load_generated(p)
    assert gen.captions == [["a person walks forward"], ["someone walks slowly"]] and gen.contents == ["walk", "walk"]
    np.testing.assert_allclose(gen.features[0], humanml3d.motion_to_features(motions[0])[0], atol=1e-5)


def test_sentence_embeddings_are_frozen_unit_vectors():
    from warp_physdiff.metrics.text_embedding import SENTENCE_DIM, sentence_embeddings

    e = sentence_embeddings(["a person walks forward", "someone waves the left hand", "a person walks forward"])
    assert e.shape == (3, SENTENCE_DIM) and e.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(e[0], e[2])
    assert e[0] @ e[1] < 0.9
    with pytest.raises(ValueError, match="texts: expected a list of non-empty strings"):
        sentence_embeddings(["ok", ""])


def test_training_without_validation_clips_and_bad_configs(splits):
    train, _, _, mean, std = splits
    empty = FeatureSet([], [], [])
    small = train.subset(range(0, len(train), 4))
    ev = train_evaluator(small, empty, mean, std, SMALL, TrainEvaluatorConfig(epochs=1, batch_size=16, progress=False,
                                                                             class_min_train=2))
    assert ev.info["text_motion"]["best_epoch"] == 0 and ev.info["action"]["best_val_accuracy"] is None
    with pytest.raises(ValueError, match="train_config: expected epochs >= 1"):
        train_evaluator(small, empty, mean, std, SMALL, TrainEvaluatorConfig(epochs=0))
    with pytest.raises(ValueError, match="mean, std: expected shape"):
        Evaluator(SMALL, mean[:10], std, [])


def test_evaluator_refuses_features_it_was_not_trained_on(trained, tmp_path, splits, capsys):
    trained.check_normalization(trained.mean, trained.std)
    shifted = trained.mean.copy()
    shifted[7] += 0.01 * trained.std[7]
    with pytest.raises(ValueError, match="feature 7, ric: mean off by 0.01 std.*retrain"):
        trained.check_normalization(shifted, trained.std)
    from warp_physdiff.cli import main

    corpus = _write_corpus(tmp_path / "corpus", splits)  # the splits' mean/std: the trained evaluator's
    trained.save(tmp_path / "ev")
    np.save(corpus / "features" / "std.npy", (trained.std * 1.1).astype(np.float32))
    args = ["evaluate", "--corpus", str(corpus), "--evaluator", str(tmp_path / "ev"), "--repeats", "1"]
    assert main(args) == 2
    assert "retrain" in capsys.readouterr().err
    assert main(args + ["--skip-feature-check"]) == 0


def test_feature_set_from_a_sampler_batch(splits, trained):
    _, _, test, _, _ = splits
    n = 40
    lengths = test.lengths[:n]
    x = torch.zeros(n, int(lengths.max()), 263)
    for i in range(n):
        x[i, :lengths[i]] = torch.from_numpy(test.features[i])
    gen = FeatureSet.from_generated(x, torch.as_tensor(lengths), [c[0] for c in test.captions[:n]], test.contents[:n])
    np.testing.assert_array_equal(gen.features[5], test.features[5])
    assert gen.captions[3] == [test.captions[3][0]] and gen.contents[3] == test.contents[3]
    np.testing.assert_allclose(trained.embed_motions(gen.features), trained.embed_motions(test.features[:n]))
    with pytest.raises(ValueError, match="lengths: expected 40 integers"):
        FeatureSet.from_generated(x, np.zeros(n, int))
    with pytest.raises(ValueError, match="captions: expected 40 entries"):
        FeatureSet.from_generated(x, None, ["a"])


def test_normalization_difference_names_the_entry_and_its_group():
    from warp_physdiff.metrics.data import normalization_difference
    from warp_physdiff.motion.humanml3d import FEATURE_SLICES

    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=263), rng.uniform(0.5, 2.0, 263)
    assert normalization_difference(mean, std, mean, std)[1:3] == (0.0, 0.0)
    m2, s2 = mean.copy(), std.copy()
    i_rot = FEATURE_SLICES["rot6d"].start + 5
    m2[i_rot] += 0.3 * std[i_rot]
    s2[3] *= 1.1  # root height std 10% larger
    assert normalization_difference(m2, s2, mean, std) == (i_rot, pytest.approx(0.3), 0.0, "rot6d")
    i, dm, ds, g = normalization_difference(mean, s2, mean, std)
    assert (i, g) == (3, "root_height") and dm == 0.0 and ds == pytest.approx(0.1)
    with pytest.raises(ValueError, match=r"ref_std: expected shape \(263,\)"):
        normalization_difference(mean, std, mean, std[:5])
    with pytest.raises(ValueError, match="ref_std: expected positive"):
        normalization_difference(mean, std, mean, np.zeros(263))
