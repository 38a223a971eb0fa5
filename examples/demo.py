"""``make demo``: for now, the humanoid drop (examples/humanoid_drop.py) on 16 envs.

(To be replaced by the PhysDiff sampler demo once the sampler lands.)
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from humanoid_drop import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
