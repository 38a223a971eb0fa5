"""The motion corpus: SMPL motions at 30 fps from Bandai-Namco BVH and DeepMimic clips.

:func:`prepare_corpus` writes a corpus folder ``DIR``:

* ``DIR/index.json``: ``{"version": 1, "fps": 30, "contents": [...], "styles": [...],
  "clips": [CLIP, ...]}``, each CLIP ``{"id", "source" ("bandai-namco-1" | "bandai-namco-2" |
  "deepmimic"), "split" ("train" | "val" | "test"), "content", "style" (or null), "mirrored",
  "mirror_of" (id or null), "num_frames", "captions" [...], "motion": "motions/<id>.npz"}``;
* ``DIR/motions/<id>.npz``: a :class:`~warp_physdiff.motion.motion.Motion` at 30 fps on the
  default skeleton, lowest body point on the ground z = 0 (10th percentile over frames), frame 0
  facing +X with the pelvis above the origin;
* ``DIR/stats.md``: clips, frames and hours per split, source and content, and the retargeting
  error per joint.

Splits (deterministic, seeded): Bandai-Namco dataset-2 is split by take within each (content,
style) pair (8/1/1 of 10 takes); dataset-1 (mostly one clip per pair) is split per content over
its styles; a few DeepMimic clips are held out; a mirrored copy is always in its source's split.
The corpus is built in a temporary folder beside ``DIR`` and moved into place at the end, so a
failure leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import re
import shutil
import tarfile
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import ops

__all__ = [
    "CorpusConfig",
    "ClipSource",
    "prepare_corpus",
    "load_index",
    "captions_for",
    "swap_left_right",
    "find_sources",
    "split_clips",
]

SPLITS = ("train", "val", "test")

CONTENT_PHRASES: dict[str, list[str]] = {
    # Bandai-Namco dataset-1
    "walk": ["walks forward", "walks ahead", "takes a walk forward"],
    "run": ["runs forward", "runs ahead", "jogs quickly forward"],
    "dash": ["dashes forward", "sprints ahead", "makes a quick dash forward"],
    "walk-back": ["walks backward", "steps backwards", "walks back"],
    # Bandai-Namco's walk-left / walk-right clips walk forward towards the stage's left / right;
    # with the first frame turned to face +X they are forward walks
    "walk-left": ["walks forward", "walks straight ahead", "walks forward at a steady pace"],
    "walk-right": ["walks forward", "walks straight ahead", "walks forward at a steady pace"],
    "bow": ["bows", "takes a bow", "bends forward in a bow"],
    "bye": ["waves goodbye", "says goodbye with a wave", "waves a hand to say bye"],
    "guide": ["gestures to guide someone the way", "points the way", "shows someone the direction"],
    "byebye": ["waves goodbye with both arms", "waves bye-bye", "waves farewell"],
    "respond": ["responds to someone with a gesture", "answers with a gesture", "reacts with a nod and a gesture"],
    "call": ["calls someone over", "beckons someone to come", "calls out and waves someone over"],
    "punch": ["throws a punch", "punches", "strikes with a fist"],
    "kick": ["kicks", "kicks with the leg", "does a kick"],
    "slash": ["slashes with a sword", "swings a sword", "makes a slashing attack"],
    "dance-short": ["does a short dance", "dances briefly", "dances a few moves"],
    "dance-long": ["dances", "performs a dance", "dances for a while"],
    # Bandai-Namco dataset-2
    "walk-turn-left": ["walks and turns left", "walks forward then turns to the left", "walks in a left turn"],
    "walk-turn-right": ["walks and turns right", "walks forward then turns to the right", "walks in a right turn"],
    "wave-both-hands": ["waves with both hands", "waves both hands", "waves both arms in greeting"],
    "wave-left-hand": ["waves with the left hand", "waves the left hand", "raises the left hand and waves"],
    "wave-right-hand": ["waves with the right hand", "waves the right hand", "raises the right hand and waves"],
    "raise-up-both-hands": ["raises both hands", "lifts both hands up", "puts both hands up"],
    "raise-up-left-hand": ["raises the left hand", "lifts the left hand up", "puts the left hand up"],
    "raise-up-right-hand": ["raises the right hand", "lifts the right hand up", "puts the right hand up"],
    # DeepMimic
    "jog": ["jogs", "jogs forward", "runs at an easy pace"],
    "jump": ["jumps", "jumps forward", "leaps forward"],
    "spinkick": ["does a spinning kick", "spins and kicks", "performs a spin kick"],
    "spin": ["spins around", "turns around in place", "spins on the spot"],
    "backflip": ["does a backflip", "flips backwards", "performs a back somersault"],
    "sideflip": ["does a side flip", "flips sideways", "performs a side somersault"],
    "cartwheel": ["does a cartwheel", "cartwheels", "performs a cartwheel"],
    "roll": ["does a forward roll", "rolls on the ground", "tucks and rolls forward"],
    "crawl": ["crawls on hands and knees", "crawls forward", "crawls on the floor"],
    "dance-a": ["dances", "does a dance", "dances in place"],
    "dance-b": ["dances", "dances energetically", "performs a dance"],
    "dance-spin": ["dances and spins", "does a spinning dance move", "spins while dancing"],
    "getup-facedown": ["gets up from lying face down", "stands up from the floor, face down at first",
                       "pushes up from lying on the stomach and stands"],
    "getup-faceup": ["gets up from lying on the back", "stands up from lying face up",
                     "rises from lying on the back"],
    "stealthy-walk": ["sneaks forward", "walks stealthily", "tiptoes forward quietly"],
    "zombie-walk": ["walks like a zombie", "shambles forward like a zombie", "staggers like a zombie"],
}
"""Verb phrases per content label (every content needs an entry)."""

STYLE_PHRASES: dict[str, list[str]] = {
    "normal": ["", "normally", "in a neutral way"],
    "happy": ["happily", "in a happy mood", "cheerfully"],
    "sad": ["sadly", "in a sad mood", "with sadness"],
    "angry": ["angrily", "in an angry way", "furiously"],
    "proud": ["proudly", "with pride", "in a proud manner"],
    "not-confident": ["timidly", "without confidence", "hesitantly"],
    "masculinity": ["in a masculine way", "in a manly style", "with a masculine manner"],
    "masculine": ["in a masculine way", "in a manly style", "with a masculine manner"],
    "feminine": ["in a feminine way", "gracefully, in a feminine style", "with a feminine manner"],
    "childish": ["like a child", "childishly", "in a childish way"],
    "old": ["like an old person", "like an elderly person", "slowly, like someone old"],
    "elderly": ["like an elderly person", "like an old person", "slowly, like someone elderly"],
    "tired": ["tiredly", "as if tired", "wearily"],
    "exhausted": ["as if exhausted", "in an exhausted way", "wearily, worn out"],
    "active": ["energetically", "actively", "with lots of energy"],
    "youthful": ["in a youthful way", "energetically, like a young person", "with youthful energy"],
    "musical": ["rhythmically, like in a musical", "in a musical style", "theatrically, like on stage"],
    "giant": ["like a giant", "with heavy giant steps", "in a big, heavy way"],
    "chimpira": ["like a thug", "like a street punk", "in a swaggering, thuggish way"],
}
"""Adverbial phrases per style label."""

SUBJECTS = ("a person", "someone", "the person", "a man", "a woman", "a human")
"""Subjects of the caption templates."""


def swap_left_right(text: str) -> str:
    """Swap the words left and right (any case, also inside hyphenated labels)."""
    def rep(m):
        w = m.group(0)
        new = {"left": "right", "right": "left"}[w.lower()]
        return new.capitalize() if w[0].isupper() else new
    return re.sub(r"(?i)left|right", rep, text)


def _stable_int(*parts) -> int:
    return int(hashlib.sha1("/".join(map(str, parts)).encode()).hexdigest()[:12], 16)


def captions_for(content: str, style: str | None, key: str, count: int = 4) -> list[str]:
    """``count`` distinct captions for a (content, style) pair, chosen deterministically by ``key``.

    Labels without phrases in :data:`CONTENT_PHRASES` / :data:`STYLE_PHRASES` (a user's own BVH
    folder) get plain fallbacks ("a person performs a jump-twist motion", "in a calm style").
    """
    if not content:
        raise ValueError("content: expected a non-empty label")
    plain = content.replace("_", " ")
    verbs = CONTENT_PHRASES.get(content, [f"performs a {plain} motion", f"does a {plain} movement"])
    if style is None:
        styles = [""]
    else:
        styles = STYLE_PHRASES.get(style, [f"in a {style.replace('_', ' ')} style"])
    combos = [(s, v, a) for s in SUBJECTS for v in verbs for a in styles]
    order = sorted(range(len(combos)), key=lambda i: _stable_int(key, i))
    out: list[str] = []
    for i in order:
        s, v, a = combos[i]
        text = f"{s} {v}" + (f" {a}" if a else "")
        if text not in out:
            out.append(text)
        if len(out) == count:
            break
    return out


@dataclass
class ClipSource:
    """One source clip to convert.

    Attributes:
        id: corpus id (file stem).
        kind: ``"bvh"`` or ``"deepmimic"``.
        path: the clip file.
        source: ``bandai-namco-1``, ``bandai-namco-2``, ``bvh`` or ``deepmimic``.
        content: content label.
        style: style label or None.
        take: take number or name (for the split).
        character: DeepMimic character file (DeepMimic only).
    """

    id: str
    kind: str
    path: str
    source: str
    content: str
    style: str | None
    take: str
    character: str | None = None


@dataclass
class CorpusConfig:
    """Settings of :func:`prepare_corpus`."""

    out: str = "corpus"
    """Output folder (must not exist unless ``overwrite``)."""
    bandai: str | None = None
    """Bandai-Namco archive (``bandai-namco-mocap.tar.xz``); None to skip."""
    deepmimic: str | None = None
    """DeepMimic archive (``deepmimic-mocap.tar.xz``); None to skip."""
    bvh_dir: str | None = None
    """A folder of BVH files (searched recursively) on the Bandai-Namco skeleton; labels from
    ``content_style_take`` file names when they have that shape."""
    fps: float = 30.0
    """Frame rate of the corpus motions."""
    bvh_scale: float = 0.01
    """Metres per BVH unit (Bandai-Namco: centimetres)."""
    bvh_up: str = "y"
    """Up axis of the BVH files."""
    mirror: bool = True
    """Add a left/right mirrored copy of every clip."""
    deepmimic_min_seconds: float = 6.0
    """Cyclic DeepMimic clips are looped to at least this long [s]."""
    deepmimic_held_out: int = 2
    """DeepMimic clips in each of val and test."""
    captions_per_clip: int = 4
    """Captions written per clip."""
    ik_iterations: int = 0
    """Optimiser iterations of the retargeting after the analytic IK."""
    ground: str = "clip"
    """Vertical placement of each clip (:attr:`warp_physdiff.motion.retarget.RetargetConfig.ground`):
    "clip" (one shift by the lowest body point, the shipped corpus's build) or "feet" (the
    standing feet on the ground, the hands and back lifted clear where they rest lower)."""
    deepmimic_ground: str | None = None
    """The same for the DeepMimic clips alone (None: ``ground``); e.g. "feet" for them and "clip"
    for the BVH clips."""
    seed: int = 0
    """Seed of the deterministic splits."""
    workers: int = 0
    """Worker processes (0 = one per CPU core)."""
    limit: int = 0
    """Convert only the first N clips of each source (0 = all; for quick trials)."""
    overwrite: bool = False
    """Replace an existing output folder."""
    progress: bool = True
    """Show a tqdm progress bar."""
    features: bool = True
    """Also write the 20 fps HumanML3D features (``features/``, see ``docs/humanml3d.md``)."""


def _parse_bandai_name(stem: str) -> tuple[str, str, str, str] | None:
    parts = stem.split("_")
    if len(parts) == 4 and parts[0].startswith("dataset-"):
        return parts[0], parts[1], parts[2], parts[3]
    if len(parts) == 3:
        return "", parts[0], parts[1], parts[2]
    return None


def find_sources(root_bandai: Path | None, root_deepmimic: Path | None, bvh_dir: Path | None) -> list[ClipSource]:
    """The clips under extracted archive folders / a BVH folder, sorted by id."""
    items: list[ClipSource] = []
    for root in [r for r in (root_bandai, bvh_dir) if r is not None]:
        for p in sorted(Path(root).rglob("*.bvh")):
            parsed = _parse_bandai_name(p.stem)
            if parsed and parsed[0] in ("dataset-1", "dataset-2"):
                ds, content, style, take = parsed
                source = "bandai-namco-" + ds[-1]
            elif parsed:
                _, content, style, take = parsed
                source = "bvh"
            else:
                content, style, take, source = p.stem, None, p.stem, "bvh"
            items.append(ClipSource(p.stem, "bvh", str(p), source, content, style, take))
    if root_deepmimic is not None:
        chars = sorted(Path(root_deepmimic).rglob("humanoid3d_character.txt"))
        if not chars:
            raise ValueError(f"deepmimic: no humanoid3d_character.txt in {str(root_deepmimic)!r}")
        for p in sorted(chars[0].parent.glob("humanoid3d_*.txt")):
            if p.name == chars[0].name:
                continue
            skill = p.stem[len("humanoid3d_"):].replace("_", "-")
            items.append(ClipSource("deepmimic_" + skill, "deepmimic", str(p), "deepmimic", skill, None, skill,
                                    str(chars[0])))
    ids = [it.id for it in items]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})
        raise ValueError(f"clips: duplicate clip names {dup[:5]}; every file stem must be unique")
    return sorted(items, key=lambda it: it.id)


def _assign(keys: list, n_val: int, n_test: int, seed: int, group: str) -> dict:
    order = sorted(keys, key=lambda k: _stable_int(seed, group, k))
    out = {}
    for i, k in enumerate(order):
        out[k] = "test" if i < n_test else ("val" if i < n_test + n_val else "train")
    return out


def _n_held(n: int) -> int:
    return int(np.floor(0.1 * n + 0.5)) if n >= 3 else 0


def split_clips(items: list[ClipSource], seed: int = 0, deepmimic_held_out: int = 2) -> dict[str, str]:
    """Deterministic train/val/test split of source clips (ids -> split), about 80/10/10.

    Bandai-Namco dataset-2 (and other multi-take BVH): by take within each (content, style) pair;
    dataset-1: per content over its (style, take) clips; DeepMimic: ``deepmimic_held_out`` clips
    each in val and test.
    """
    split: dict[str, str] = {}
    groups: dict[tuple, list[ClipSource]] = {}
    for it in items:
        if it.source == "bandai-namco-1":
            groups.setdefault(("per-content", it.source, it.content), []).append(it)
        elif it.source == "deepmimic":
            groups.setdefault(("deepmimic",), []).append(it)
        else:
            groups.setdefault(("per-pair", it.source, it.content, it.style), []).append(it)
    for key, members in sorted(groups.items(), key=lambda kv: str(kv[0])):
        ids = [m.id for m in members]
        if key[0] == "deepmimic":
            k = min(deepmimic_held_out, max(0, (len(ids) - 1) // 2))
            split.update(_assign(ids, k, k, seed, str(key)))
        else:
            n = _n_held(len(ids))
            split.update(_assign(ids, n, n, seed, str(key)))
    return split


# ------------------------------------------------------------------------------------ workers
def _convert(args) -> tuple[list[dict], dict]:
    """Worker: convert one source clip (and its mirror) into ``tmp/motions``; returns index rows."""
    item, cfg_d, tmp, split = args
    import torch

    torch.set_num_threads(1)
    from . import retarget as rt

    cfg = CorpusConfig(**cfg_d)
    ground = cfg.deepmimic_ground if item.kind != "bvh" and cfg.deepmimic_ground is not None else cfg.ground
    rcfg = rt.RetargetConfig(iterations=cfg.ik_iterations, ground=ground)
    try:
        if item.kind == "bvh":
            res = rt.retarget_bvh_file(item.path, rt.BANDAI_MAP, cfg.bvh_scale, cfg.bvh_up, cfg.fps, rcfg)
        else:
            res = rt.retarget_deepmimic_file(item.path, item.character, cfg.fps, cfg.deepmimic_min_seconds, rcfg)
        motion = res.motion
    except ValueError as exc:
        raise ValueError(f"{item.path}: {exc}") from None
    rows = []
    meta = {"content": item.content, "style": item.style, "source": item.source}
    captions = captions_for(item.content, item.style, item.id, cfg.captions_per_clip)
    motion.meta = dict(meta, mirrored=False)
    motion.name = item.id
    motion.save(Path(tmp) / "motions" / f"{item.id}.npz")
    rows.append({"id": item.id, "source": item.source, "split": split, "content": item.content,
                 "style": item.style, "mirrored": False, "mirror_of": None, "num_frames": motion.num_frames,
                 "captions": captions, "motion": f"motions/{item.id}.npz"})
    if cfg.mirror:
        mid = item.id + "_mirror"
        mm = ops.mirror(motion)
        mcontent = swap_left_right(item.content)
        mm.meta = {"content": mcontent, "style": item.style, "source": item.source, "mirrored": True,
                   "mirror_of": item.id}
        mm.name = mid
        mm.save(Path(tmp) / "motions" / f"{mid}.npz")
        rows.append({"id": mid, "source": item.source, "split": split, "content": mcontent,
                     "style": item.style, "mirrored": True, "mirror_of": item.id,
                     "num_frames": mm.num_frames, "captions": [swap_left_right(c) for c in captions],
                     "motion": f"motions/{mid}.npz"})
    err = {"source": rt.BANDAI_MAP.name if item.kind == "bvh" else rt.DEEPMIMIC_MAP.name,
           "joints": res.mapped, "sum": res.joint_error.sum(0).tolist(), "frames": int(res.joint_error.shape[0]),
           "max": res.joint_error.max(0).tolist(), "bones": res.bones,
           "bone_sum": res.bone_angle_error.sum(0).tolist(), "bone_max": res.bone_angle_error.max(0).tolist()}
    return rows, err


def _extract(archive: str, dest: Path, what: str) -> Path:
    p = Path(archive)
    if not p.is_file():
        raise FileNotFoundError(f"{what}: no archive at {str(p)!r}")
    try:
        with tarfile.open(p) as tf:
            tf.extractall(dest, filter="data")
    except tarfile.TarError as exc:
        raise ValueError(f"{what}: {str(p)!r} is not a readable tar archive ({exc})") from None
    return dest


def _stats_table(clips: list[dict], fps: float, errors: list[dict]) -> str:
    lines = ["# Corpus statistics", "", f"Motions at {fps:g} fps. Hours count every clip, mirrored copies included.", ""]

    def table(title, keyf):
        rows: dict[tuple, list[int]] = {}
        for c in clips:
            rows.setdefault(keyf(c), [0, 0])
            rows[keyf(c)][0] += 1
            rows[keyf(c)][1] += c["num_frames"]
        out = [f"## {title}", "", "| " + " | ".join(title.split(" x ")) + " | clips | frames | hours |",
               "|" + "---|" * (len(title.split(" x ")) + 3)]
        for k in sorted(rows, key=lambda k: tuple(str(x) for x in k)):
            n, f = rows[k]
            out.append("| " + " | ".join(str(x) for x in k) + f" | {n} | {f} | {f / fps / 3600:.3f} |")
        n = sum(r[0] for r in rows.values())
        f = sum(r[1] for r in rows.values())
        out.append("| **all**" + " |" * (len(title.split(" x ")) - 1) + f" | {n} | {f} | {f / fps / 3600:.3f} |")
        return out + [""]

    lines += table("split", lambda c: (c["split"],))
    lines += table("split x source", lambda c: (c["split"], c["source"]))
    lines += table("content x split", lambda c: (c["content"], c["split"]))
    lines += table("style x split", lambda c: (str(c["style"]), c["split"]))
    # retargeting error
    by_src: dict[str, dict] = {}
    for e in errors:
        d = by_src.setdefault(e["source"], {"joints": e["joints"], "sum": np.zeros(len(e["joints"])), "frames": 0,
                                             "max": np.zeros(len(e["joints"])), "bones": e["bones"],
                                             "bone_sum": np.zeros(len(e["bones"])),
                                             "bone_max": np.zeros(len(e["bones"]))})
        d["sum"] += np.asarray(e["sum"])
        d["bone_sum"] += np.asarray(e["bone_sum"])
        d["bone_max"] = np.maximum(d["bone_max"], e["bone_max"])
        d["frames"] += e["frames"]
        d["max"] = np.maximum(d["max"], e["max"])
    lines += ["## Retargeting error", "",
              "Distance between each mapped SMPL joint and its source joint after scaling by leg length "
              "(before the ground and heading placement), mean (max) over all frames, mm.", ""]
    for src, d in sorted(by_src.items()):
        mean = d["sum"] / max(d["frames"], 1) * 1e3
        lines.append(f"### {src} ({d['frames']} frames)")
        lines.append("")
        lines.append("| joint | mean | max |")
        lines.append("|---|---|---|")
        for j, m, x in zip(d["joints"], mean, d["max"] * 1e3):
            lines.append(f"| {j} | {m:.1f} | {x:.1f} |")
        lines.append(f"| **all mapped** | {float(d['sum'].sum() / max(d['frames'], 1) / len(d['joints']) * 1e3):.1f} | "
                     f"{float(d['max'].max() * 1e3):.1f} |")
        lines.append("")
        lines.append("Angle between each SMPL bone and its source bone (independent of proportions), degrees:")
        lines.append("")
        lines.append("| bone | mean | max |")
        lines.append("|---|---|---|")
        bmean = np.degrees(d["bone_sum"] / max(d["frames"], 1))
        for bname, m, x in zip(d["bones"], bmean, np.degrees(d["bone_max"])):
            lines.append(f"| {bname} | {m:.2f} | {x:.2f} |")
        lines.append("")
    return "\n".join(lines)


def prepare_corpus(config: CorpusConfig) -> Path:
    """Build the corpus folder ``config.out`` (see the module docstring); returns its path."""
    from tqdm import tqdm

    cfg = config
    out = Path(cfg.out).resolve()
    if out.exists() and not cfg.overwrite:
        raise ValueError(f"out: {str(out)!r} exists; pass overwrite (--overwrite) to replace it")
    if not (cfg.bandai or cfg.deepmimic or cfg.bvh_dir):
        raise ValueError("bandai, deepmimic, bvh_dir: expected at least one motion source")
    if cfg.bvh_dir and not Path(cfg.bvh_dir).is_dir():
        raise FileNotFoundError(f"bvh_dir: no folder at {cfg.bvh_dir!r}")
    if cfg.ground not in ("clip", "feet"):
        raise ValueError(f"ground: expected 'clip' or 'feet', got {cfg.ground!r}")
    if cfg.deepmimic_ground not in (None, "clip", "feet"):
        raise ValueError(f"deepmimic_ground: expected None, 'clip' or 'feet', got {cfg.deepmimic_ground!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    os.chmod(tmp, 0o755)  # mkdtemp makes it private; the corpus is for every user of the machine
    try:
        src_dir = tmp / "_sources"
        bandai_root = _extract(cfg.bandai, src_dir / "bandai", "bandai") if cfg.bandai else None
        dm_root = _extract(cfg.deepmimic, src_dir / "deepmimic", "deepmimic") if cfg.deepmimic else None
        items = find_sources(bandai_root, dm_root, Path(cfg.bvh_dir) if cfg.bvh_dir else None)
        if cfg.limit > 0:
            keep, count = [], {}
            for it in items:
                count[it.source] = count.get(it.source, 0) + 1
                if count[it.source] <= cfg.limit:
                    keep.append(it)
            items = keep
        if not items:
            raise ValueError("sources: no BVH files or DeepMimic clips found")
        split = split_clips(items, cfg.seed, cfg.deepmimic_held_out)
        (tmp / "motions").mkdir()
        cfg_d = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
        jobs = [(it, cfg_d, str(tmp), split[it.id]) for it in items]
        workers = cfg.workers or os.cpu_count() or 1
        rows: list[dict] = []
        errors: list[dict] = []
        bar = tqdm(total=len(jobs), desc="prepare-data", unit="clip", disable=not cfg.progress)
        if workers > 1:
            # a worker that dies (killed, out of memory) raises BrokenProcessPool here instead of
            # leaving the build waiting forever
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx) as pool:
                futures = [pool.submit(_convert, job) for job in jobs]
                try:
                    for fut in as_completed(futures):
                        r, e = fut.result()
                        rows += r
                        errors.append(e)
                        bar.update(1)
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
        else:
            for job in jobs:
                r, e = _convert(job)
                rows += r
                errors.append(e)
                bar.update(1)
        bar.close()
        shutil.rmtree(src_dir, ignore_errors=True)
        rows.sort(key=lambda r: r["id"])
        fps_json = int(cfg.fps) if float(cfg.fps).is_integer() else float(cfg.fps)
        index = {"version": 1, "fps": fps_json,
                 "contents": sorted({r["content"] for r in rows}),
                 "styles": sorted({r["style"] for r in rows if r["style"] is not None}),
                 "clips": rows}
        (tmp / "index.json").write_text(json.dumps(index, indent=1))
        stats = _stats_table(rows, cfg.fps, errors)
        stats += f"\nBuilt in {time.time() - t0:.0f} s with {workers} worker(s).\n"
        (tmp / "stats.md").write_text(stats)
        if cfg.features:
            # inside the temporary folder, so a failed feature stage leaves nothing behind either
            from .humanml3d import build_corpus_features

            build_corpus_features(tmp, progress=cfg.progress)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
            os.replace(out, old / "x")
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def load_index(corpus_dir: str | os.PathLike) -> dict:
    """Read ``corpus_dir/index.json`` (checking its version)."""
    p = Path(corpus_dir) / "index.json"
    if not p.is_file():
        raise FileNotFoundError(f"corpus_dir: no index.json in {str(corpus_dir)!r}")
    index = json.loads(p.read_text())
    if index.get("version") != 1:
        raise ValueError(f"{p}: expected version 1, got {index.get('version')!r}")
    return index
