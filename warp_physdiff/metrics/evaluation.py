"""The text-to-motion and action-to-motion tables: the evaluation protocol over repeated runs.

Text-to-motion (Guo et al. 2022 / MDM): R-Precision top-1/2/3 in batches of 32, FID against the
real test motions, MM-Dist, Diversity (300 pairs) and MultiModality (10 pairs per caption, only
where a caption was generated more than once). Action-to-motion (ACTOR / MDM): Accuracy of the
content classifier, FID on its features, Diversity (200 pairs) and Multimodality (20 pairs per
label). Every metric is computed once per repetition and reported as mean and 95% confidence
half-width (``1.96 std / sqrt(R)``).

A set of motions to score is a :class:`~warp_physdiff.metrics.data.FeatureSet` whose
``captions[i]`` is ``[the caption it was generated for]`` and ``contents[i]`` its content label;
:func:`load_generated` reads one from a ``.npz`` file (a Motion batch written by
``save_motions`` with ``meta`` holding ``caption``/``content``, or a feature batch written by
:func:`save_feature_batch`). A sampler passes one such set per repetition.

Without generated motions the tables hold the real test motions (fresh random windows and a
random caption of each clip per repetition) and two controls that must score worse: the real
motions with Gaussian noise added to the features, and the real motions paired with shuffled
captions and labels.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import quality
from .data import FEATURE_DIM, FeatureSet, distinct_group_order
from .evaluator import Evaluator

__all__ = [
    "ProtocolConfig",
    "MetricRow",
    "EvaluationTable",
    "TEXT_METRICS",
    "ACTION_METRICS",
    "text_to_motion_scores",
    "action_to_motion_scores",
    "real_conditions",
    "noised_control",
    "shuffled_control",
    "evaluate_tables",
    "save_feature_batch",
    "load_generated",
]

TEXT_METRICS = ("R-Prec top-1", "R-Prec top-2", "R-Prec top-3", "FID", "MM-Dist", "Diversity", "MultiModality")
"""Columns of the text-to-motion table."""
ACTION_METRICS = ("Accuracy", "FID", "Diversity", "Multimodality")
"""Columns of the action-to-motion table."""


@dataclass
class ProtocolConfig:
    """How the evaluation tables are computed."""

    repeats: int = 5
    """Repetitions per row (MDM uses 20; the confidence interval is over these)."""
    batch_size: int = 32
    """R-Precision batch size (32 in the protocol)."""
    diversity_times: int = 300
    """Text table: Diversity pairs (capped at the number of motions)."""
    action_diversity_times: int = 200
    """Action table: Diversity pairs (capped at the number of motions)."""
    multimodality_times: int = 10
    """Text table: MultiModality pairs per caption generated several times."""
    action_multimodality_times: int = 20
    """Action table: Multimodality pairs per content label."""
    noise_std: float = 0.5
    """Noised control: Gaussian noise added to every feature, in units of the corpus std."""
    seed: int = 0
    """Seed of windows, caption choice, batches, pair draws and controls."""


@dataclass
class MetricRow:
    """One row of a table: every metric's value in each repetition (NaN where not computable)."""

    name: str
    values: dict[str, list[float]] = field(default_factory=dict)

    def add(self, scores: dict[str, float]) -> None:
        for k, v in scores.items():
            self.values.setdefault(k, []).append(float(v))

    def summary(self, metric: str) -> tuple[float, float] | None:
        """Mean and 95% half-width of ``metric`` over repetitions, None when not computed."""
        v = [x for x in self.values.get(metric, []) if math.isfinite(x)]
        return quality.confidence_interval(v) if v else None

    @property
    def repeats(self) -> int:
        return max((len(v) for v in self.values.values()), default=0)


@dataclass
class EvaluationTable:
    """A results table: rows of :class:`MetricRow` over the columns ``metrics``."""

    title: str
    metrics: tuple[str, ...]
    rows: list[MetricRow] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def row(self, name: str) -> MetricRow:
        for r in self.rows:
            if r.name == name:
                return r
        raise ValueError(f"name: no row {name!r} in table {self.title!r}; rows are {[r.name for r in self.rows]}")

    def to_markdown(self, digits: int = 3) -> str:
        head = "| | " + " | ".join(self.metrics) + " |"
        lines = [f"### {self.title}", "", head, "|---" * (len(self.metrics) + 1) + "|"]
        for r in self.rows:
            cells = []
            for m in self.metrics:
                s = r.summary(m)
                cells.append("-" if s is None else f"{_fmt(s[0], digits)} ± {_fmt(s[1], digits)}")
            lines.append(f"| {r.name} (R={r.repeats}) | " + " | ".join(cells) + " |")
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        return {"title": self.title, "notes": self.notes,
                "rows": {r.name: {m: r.summary(m) for m in self.metrics} for r in self.rows}}


def _fmt(x: float, digits: int) -> str:
    """Fixed point, or two significant digits for small non-zero values (FID of real motions)."""
    if abs(x) < 1e-9:
        x = 0.0
    return f"{x:.1e}" if x != 0 and abs(x) < 10.0 ** -(digits - 1) else f"{x:.{digits}f}"


# ------------------------------------------------------------------------------------ one repetition
def _caption_groups(reference: FeatureSet) -> dict[str, int]:
    table: dict[str, int] = {}
    for caps, g in zip(reference.captions, reference.groups):
        for c in caps:
            table.setdefault(c, int(g))
    return table


def _condition_groups(captions: list[str], reference: FeatureSet) -> np.ndarray:
    """Caption group of each caption: the reference's group, a new one for unseen captions."""
    table = _caption_groups(reference)
    nxt = int(reference.groups.max()) + 1 if len(reference) else 0
    out = []
    for c in captions:
        if c not in table:
            table[c] = nxt
            nxt += 1
        out.append(table[c])
    return np.asarray(out, dtype=np.int64)


def _single(caps: list[list[str]], name: str) -> list[str]:
    out = []
    for i, c in enumerate(caps):
        if len(c) != 1:
            raise ValueError(f"{name}.captions[{i}]: expected exactly one caption (the condition), got {len(c)}")
        out.append(c[0])
    return out


def text_to_motion_scores(evaluator: Evaluator, reference: FeatureSet, motions: FeatureSet,
                          rng: np.random.Generator, config: ProtocolConfig,
                          with_multimodality: bool = True) -> dict[str, float]:
    """The text-to-motion metrics of one repetition.

    Args:
        evaluator: trained evaluator.
        reference: the real motions FID compares against (the test split).
        motions: the motions to score, ``captions[i] = [caption it was made for]``.
        rng: draws the windows, the R-Precision batches and the Diversity pairs.
        config: batch size and pair counts.
        with_multimodality: compute MultiModality (for generated motions; real rows leave it out).

    Returns:
        ``{metric: value}`` for :data:`TEXT_METRICS` (NaN where not computable: R-Precision with
        fewer distinct caption groups than a batch, MultiModality without repeated captions).
    """
    captions = _single(motions.captions, "motions")
    groups = _condition_groups(captions, reference)
    m_emb = evaluator.embed_motions(motions.features, rng)
    t_emb = evaluator.embed_texts(captions)
    ref_emb = evaluator.embed_motions(reference.features, rng)
    out = {k: math.nan for k in TEXT_METRICS}
    if np.unique(groups).size >= config.batch_size:
        order = distinct_group_order(groups, config.batch_size, rng)
        rp = quality.r_precision(t_emb[order], m_emb[order], 3, config.batch_size)
        out.update({"R-Prec top-1": rp[0], "R-Prec top-2": rp[1], "R-Prec top-3": rp[2]})
    out["FID"] = quality.fid(ref_emb, m_emb)
    out["MM-Dist"] = quality.matching_score(t_emb, m_emb)
    out["Diversity"] = quality.diversity(m_emb, min(config.diversity_times, len(motions)), rng)
    _, counts = np.unique(captions, return_counts=True)
    if with_multimodality and np.any(counts >= 2):
        out["MultiModality"] = quality.multimodality(m_emb, np.asarray(captions), config.multimodality_times, rng)
    return out


def action_to_motion_scores(evaluator: Evaluator, reference: FeatureSet, motions: FeatureSet,
                            rng: np.random.Generator, config: ProtocolConfig) -> dict[str, float]:
    """The action-to-motion metrics of one repetition.

    Motions whose content label the classifier does not know are left out (and so are reference
    motions). Returns ``{metric: value}`` for :data:`ACTION_METRICS`.
    """
    y = evaluator.class_index(motions.contents)
    keep = np.flatnonzero(y >= 0)
    ref_keep = np.flatnonzero(evaluator.class_index(reference.contents) >= 0)
    if keep.size < 2 or ref_keep.size < 2:
        raise ValueError("motions: expected at least 2 motions (and 2 reference motions) with content labels "
                         f"the classifier knows ({evaluator.classes})")
    logits, feats = evaluator.classify([motions.features[i] for i in keep], rng)
    _, ref_feats = evaluator.classify([reference.features[i] for i in ref_keep], rng)
    return {
        "Accuracy": quality.accuracy(logits.argmax(1), y[keep]),
        "FID": quality.fid(ref_feats, feats),
        "Diversity": quality.diversity(feats, min(config.action_diversity_times, keep.size), rng),
        "Multimodality": quality.multimodality(feats, y[keep], config.action_multimodality_times, rng),
    }


# ------------------------------------------------------------------------------------ real rows
def real_conditions(reference: FeatureSet, rng: np.random.Generator) -> FeatureSet:
    """The real motions, each with one of its captions drawn at random as the condition."""
    caps = [[c[int(rng.integers(len(c)))]] if c else [] for c in reference.captions]
    return FeatureSet(reference.features, caps, reference.contents, reference.ids, reference.groups)


def noised_control(motions: FeatureSet, std: np.ndarray, noise_std: float, rng: np.random.Generator) -> FeatureSet:
    """``motions`` with N(0, (noise_std * std)^2) added to every feature value."""
    std = np.asarray(std, dtype=np.float32)
    feats = [f + (noise_std * std * rng.standard_normal(f.shape)).astype(np.float32) for f in motions.features]
    return FeatureSet(feats, motions.captions, motions.contents, motions.ids, motions.groups)


def shuffled_control(motions: FeatureSet, rng: np.random.Generator) -> FeatureSet:
    """``motions`` with their conditions (caption and content together) randomly permuted."""
    perm = rng.permutation(len(motions))
    return FeatureSet(motions.features, [motions.captions[i] for i in perm], [motions.contents[i] for i in perm],
                      motions.ids, motions.groups[perm])


def evaluate_tables(evaluator: Evaluator, reference: FeatureSet,
                    generated: dict[str, list[FeatureSet]] | None = None,
                    config: ProtocolConfig | None = None, controls: bool = True,
                    ) -> tuple[EvaluationTable, EvaluationTable]:
    """The text-to-motion and action-to-motion tables.

    Args:
        evaluator: trained evaluator.
        reference: the real test motions (captions and contents from the corpus).
        generated: row name -> one motion set per repetition (a single set is scored
            ``config.repeats`` times with fresh windows, batches and pairs).
        config: repetitions, batch size, pair counts, seed.
        controls: add the real row and its noised and shuffled controls.

    Returns:
        ``(text table, action table)``; the action table is empty when the evaluator has no
        classifier.
    """
    config = config or ProtocolConfig()
    if config.repeats < 1:
        raise ValueError(f"config.repeats: expected a positive integer, got {config.repeats}")
    rng = np.random.default_rng(config.seed)
    runs: dict[str, list] = {}
    if controls:
        reals = [real_conditions(reference, rng) for _ in range(config.repeats)]
        runs["real"] = reals
        runs[f"real + noise ({config.noise_std:g} std)"] = [noised_control(r, evaluator.std, config.noise_std, rng)
                                                            for r in reals]
        runs["real, shuffled conditions"] = [shuffled_control(r, rng) for r in reals]
    control_names = set(runs)
    single: list[str] = []
    for name, sets in (generated or {}).items():
        if name in control_names:
            raise ValueError(f"generated: row name {name!r} is taken by a control row")
        if not sets:
            raise ValueError(f"generated[{name!r}]: expected at least one motion set")
        runs[name] = list(sets) if len(sets) > 1 else list(sets) * config.repeats
        if len(sets) == 1:
            single.append(name)
    n_groups = np.unique(reference.groups).size
    text = EvaluationTable("Text-to-motion", TEXT_METRICS, notes=[
        f"R-Precision in batches of {config.batch_size} motions of distinct caption groups: chance is "
        f"1/{config.batch_size} = {1 / config.batch_size:.3f} (top-1), {2 / config.batch_size:.3f} (top-2), "
        f"{3 / config.batch_size:.3f} (top-3).",
        f"FID against the {len(reference)} real test motions ({n_groups} caption groups); Diversity over "
        f"min({config.diversity_times}, N) pairs; MultiModality only where a caption was generated twice or more.",
        f"95% confidence half-width over R repetitions; seed {config.seed}."])
    if single:
        text.notes.append(f"{', '.join(single)}: one motion set scored R times (the interval covers the "
                          "evaluation's windows, batches and pairs, not repeated generation).")
    action = EvaluationTable("Action-to-motion", ACTION_METRICS)
    if evaluator.classifier is not None:
        action.notes = [
            f"Content classifier over {len(evaluator.classes)} labels: chance accuracy "
            f"1/{len(evaluator.classes)} = {1 / len(evaluator.classes):.3f} (uniform guess).",
            f"FID on classifier features against the real test motions; Diversity over min("
            f"{config.action_diversity_times}, N) pairs; Multimodality over {config.action_multimodality_times} "
            "pairs per label.",
            f"95% confidence half-width over R repetitions; seed {config.seed}."]
    for name, sets in runs.items():
        trow, arow = MetricRow(name), MetricRow(name)
        is_control = controls and name in control_names
        for s in sets:
            if all(len(c) == 1 for c in s.captions):
                trow.add(text_to_motion_scores(evaluator, reference, s, rng, config, not is_control))
            if evaluator.classifier is not None and any(s.contents):
                arow.add(action_to_motion_scores(evaluator, reference, s, rng, config))
        if trow.values:
            text.rows.append(trow)
        if arow.values:
            action.rows.append(arow)
    return text, action


# ------------------------------------------------------------------------------------ files
def save_feature_batch(path, features: list[np.ndarray], captions: list[str], contents: list[str]) -> Path:
    """Write generated feature sequences with their conditions to one ``.npz``.

    Keys: ``features`` (N, T_max, 263) float32 zero-padded, ``lengths`` (N,) int64, ``meta_json``
    (N,) JSON text ``{"caption": ..., "content": ...}`` per motion (the keys a Motion batch's
    ``meta`` carries).

    Args:
        path: output file ending in ``.npz``.
        features: N raw (not normalised) sequences (T_i, 263) at 20 fps.
        captions, contents: N conditions each ("" where unknown).
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"path: expected a file name ending in .npz, got {str(path)!r}")
    if not features or len(captions) != len(features) or len(contents) != len(features):
        raise ValueError(f"features, captions, contents: expected N >= 1 entries each, got {len(features)}, "
                         f"{len(captions)}, {len(contents)}")
    lengths = np.array([np.shape(f)[0] for f in features], dtype=np.int64)
    x = np.zeros((len(features), int(lengths.max()), FEATURE_DIM), dtype=np.float32)
    for i, f in enumerate(features):
        f = np.asarray(f, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != FEATURE_DIM:
            raise ValueError(f"features[{i}]: expected shape (T, {FEATURE_DIM}), got {f.shape}")
        x[i, :f.shape[0]] = f
    meta = np.asarray([json.dumps({"caption": c, "content": a}) for c, a in zip(captions, contents)])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, features=x, lengths=lengths, meta_json=meta)
    return path


def _from_meta(metas: list[dict], feats: list[np.ndarray], names: list[str]) -> FeatureSet:
    caps = [[str(m["caption"])] if m.get("caption") else [] for m in metas]
    contents = [str(m.get("content") or "") for m in metas]
    return FeatureSet(feats, caps, contents, names)


def load_generated(path) -> FeatureSet:
    """Read generated motions with their conditions as a :class:`FeatureSet`.

    Accepts a feature batch (:func:`save_feature_batch`: key ``features``) or a Motion batch
    (``save_motions``: key ``root_pos``; its motions are turned into HumanML3D features at 20 fps
    by :func:`warp_physdiff.motion.humanml3d.motion_to_features`). Conditions come from each
    sample's meta: ``caption`` and ``content``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: no file at {str(path)!r}")
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        if "features" in keys:
            x = np.asarray(z["features"], dtype=np.float32)
            if x.ndim == 2:
                x = x[None]
            if x.ndim != 3 or x.shape[2] != FEATURE_DIM:
                raise ValueError(f"{path}: 'features' expected shape (N, T, {FEATURE_DIM}), got {x.shape}")
            lengths = np.asarray(z["lengths"]) if "lengths" in keys else np.full(x.shape[0], x.shape[1])
            metas = np.broadcast_to(z["meta_json"], (x.shape[0],)) if "meta_json" in keys else ["{}"] * x.shape[0]
            feats = [x[i, :int(lengths[i])] for i in range(x.shape[0])]
            return _from_meta([json.loads(str(m)) for m in metas], feats, [f"{path.stem}[{i}]" for i in range(len(feats))])
        if "root_pos" not in keys:
            raise ValueError(f"{path}: expected a feature batch (key 'features') or a Motion batch (key 'root_pos'), "
                             f"got keys {sorted(keys)}")
    from ..motion.motion import load_motions

    motions = load_motions(path)
    feats = _motion_features(motions)
    return _from_meta([m.meta for m in motions], feats, [m.name or f"{path.stem}[{i}]" for i, m in enumerate(motions)])


def _motion_features(motions) -> list[np.ndarray]:
    """HumanML3D features (T20 - 1, 263) of motions, through the features module."""
    try:
        from ..motion import humanml3d
    except ImportError as exc:
        raise ValueError("motions: scoring Motion files needs warp_physdiff.motion.humanml3d (HumanML3D "
                         "features); pass a feature batch (save_feature_batch) instead") from exc
    return [np.asarray(humanml3d.motion_to_features(m)[0], dtype=np.float32) for m in motions]
