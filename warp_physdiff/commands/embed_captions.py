"""``warp-physdiff embed-captions``: store the corpus captions' sentence embeddings beside it."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("embed-captions", help="embed a corpus's captions with the text encoder",
                       description="Encode every caption of CORPUS/index.json with all-MiniLM-L6-v2 and write "
                                   "CORPUS/text_emb.npy and CORPUS/text_emb.json (needed to train with text).")
    p.add_argument("--corpus", required=True, help="corpus folder (index.json)")
    p.add_argument("--device", default="cpu", help="torch device of the encoder")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..diffusion.data import embed_captions
    from ..diffusion.text_encoder import TextEncoder

    path = embed_captions(args.corpus, TextEncoder(device=args.device))
    print(f"wrote {path}")
    return 0
