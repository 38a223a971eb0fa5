"""A crude check that conditioning works: nearest class centroid of generated motions.

For every action label, generate --per-class motions conditioned on the label (and, with
--text, on one of the class's val captions instead), average each motion's normalised features
over time, and classify it by the nearest centroid of the real val clips' time-averaged features.
Reports the accuracy (chance = 1 / classes present) and the same classifier's accuracy on the real
val clips it was built from (an optimistic ceiling). This is no substitute for a trained evaluator (FID, R-Precision).

    python benchmarks/diffusion_quality.py --weights W.pt --corpus CORPUS_OR_PACK [--text]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from warp_physdiff.diffusion import MotionGenerator, load_corpus


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weights", required=True)
    p.add_argument("--corpus", required=True, help="corpus folder (with text_emb) or pack")
    p.add_argument("--per-class", type=int, default=2)
    p.add_argument("--frames", type=int, default=80)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--guidance", type=float, default=2.5)
    p.add_argument("--text", action="store_true", help="condition on a val caption of the class")
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0)
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    gen = MotionGenerator.from_checkpoint(args.weights, device=args.device)
    val = load_corpus(args.corpus, "val")
    mean, std = gen.bundle.mean, gen.bundle.std
    feats = [((f - mean) / std).mean(0) for f in val.features]
    classes = sorted(set(val.actions.tolist()))
    cent = np.stack([np.mean([f for f, a in zip(feats, val.actions) if a == c], 0) for c in classes])

    def classify(x):
        return classes[int(np.argmin(((cent - x) ** 2).sum(1)))]

    ceiling = float(np.mean([classify(f) == a for f, a in zip(feats, val.actions)]))
    names = [val.action_names[c] for c in classes for _ in range(args.per_class)]
    labels = [c for c in classes for _ in range(args.per_class)]
    if args.text:
        if str(args.corpus).endswith(".npz"):
            raise SystemExit("--text needs a corpus folder (a pack holds embeddings, not caption strings)")
        with open(f"{args.corpus}/text_emb.json") as f:
            captions = json.load(f)["captions"]
        texts = []
        for c in classes:
            rows = next(val.caption_rows[i] for i, a in enumerate(val.actions) if a == c)
            texts += [captions[rows[k % len(rows)]] for k in range(args.per_class)]
        out = gen.generate([args.frames] * len(labels), texts=texts, guidance_scale=args.guidance,
                           num_inference_steps=args.steps)
    else:
        out = gen.generate([args.frames] * len(labels), actions=names, guidance_scale=args.guidance,
                           num_inference_steps=args.steps)
    pred = [classify(((o - mean) / std).mean(0)) for o in out]
    acc = float(np.mean([p_ == a for p_, a in zip(pred, labels)]))
    print(json.dumps({"condition": "text" if args.text else "action", "classes": len(classes),
                      "samples": len(labels), "frames": args.frames, "steps": args.steps,
                      "guidance": args.guidance, "nearest_centroid_accuracy": acc,
                      "chance": 1 / len(classes), "real_val_clips_accuracy": ceiling}, indent=1))


if __name__ == "__main__":
    main()
