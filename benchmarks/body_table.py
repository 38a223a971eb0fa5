"""Print (or write into docs/body.md) the humanoid's tables: ours vs PHC's reference, actuation defaults.

    python benchmarks/body_table.py                      # print both tables
    python benchmarks/body_table.py --write docs/body.md # rewrite them between the doc's markers

The reference is PHC's SMPL humanoid MJCF (default ``../shared/reference/phc_smpl_humanoid.xml``
beside the checkout), compiled by MuJoCo.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from warp_physdiff.body.report import (compare_with_reference, comparison_markdown, joint_defaults_markdown,
                                       replace_between_markers)

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, default=REPO.parent / "shared" / "reference" / "phc_smpl_humanoid.xml",
                    help="PHC's SMPL humanoid MJCF")
    ap.add_argument("--write", type=Path, default=None, help="markdown file whose marked tables to rewrite")
    args = ap.parse_args()
    rows = compare_with_reference(args.reference)
    tables = {"body-table": comparison_markdown(rows), "joint-defaults": joint_defaults_markdown()}
    if args.write is None:
        for body in tables.values():
            print(body, end="\n\n")
        return 0
    text = args.write.read_text()
    for marker, body in tables.items():
        text = replace_between_markers(text, marker, body)
    args.write.write_text(text)
    print(f"rewrote {len(tables)} tables in {args.write}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
