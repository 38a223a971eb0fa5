"""``warp-physdiff pack-diffusion-data``: one compact file with everything the denoiser trains on."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("pack-diffusion-data", help="pack a corpus's features and caption embeddings into one .npz",
                       description="Write the train and val features, action labels, caption embeddings and "
                                   "normalisation of a corpus folder (after embed-captions) into one .npz that "
                                   "train-diffusion --corpus reads (for a training machine without the corpus).")
    p.add_argument("--corpus", required=True, help="corpus folder (index.json, features/, text_emb.npy)")
    p.add_argument("--out", required=True, help="the .npz to write")
    p.add_argument("--quantize", default="uint8", choices=["uint8", "float16", "float32"],
                   help="storage of the features (uint8: per clip and dimension between its min and max)")
    p.add_argument("--splits", default="train,val", help="comma-separated splits to include")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..diffusion.data import load_corpus, pack_corpus
    from ..fileio import check_writable_file

    check_writable_file(args.out, (".npz",), "--out")
    splits = tuple(s.strip() for s in args.splits.split(",") if s.strip())
    path = pack_corpus(args.corpus, args.out, splits, args.quantize)
    for split in splits:
        a, b = load_corpus(args.corpus, split), load_corpus(path, split)
        err = np.concatenate([(x - y) / a.std for x, y in zip(a.features, b.features)])
        print(f"{split}: {len(a.clip_ids)} clips, {a.num_frames} frames; packing error in feature stds: "
              f"rms {np.sqrt(np.mean(err ** 2)):.2e}, max {np.abs(err).max():.2e}")
    print(f"wrote {path} ({path.stat().st_size / 2 ** 20:.1f} MiB)")
    return 0
