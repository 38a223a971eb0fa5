"""Learning curve of an imitation PPO run from its TensorBoard events.

Prints epochs against mean reward, mean joint position error and terminations per env step
(every ``--every`` epochs and the last), and writes a PNG of the three curves. Events of every
chunk of a resumed run are read together; when a step was logged twice (a chunk that was cut
before its checkpoint and redone) the value written last wins.

    python benchmarks/imitation_curve.py --tb training/imitation/tb --out imitation_curve.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

TAGS = {
    "mean reward": "charts/mean_reward",
    "joint error [mm]": "env/joint_error_m",
    "terminations / step": "charts/terminations_per_env_step",
}
SCALE = {"joint error [mm]": 1e3}


def read_curves(tb_dir: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{name: (epochs, values)}`` of :data:`TAGS` from every event file under ``tb_dir``."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(Path(tb_dir).rglob("events.out.tfevents.*"))
    if not files:
        raise ValueError(f"--tb: no TensorBoard event files under {str(tb_dir)!r}")
    merged: dict[str, dict[int, tuple[float, float]]] = {k: {} for k in TAGS}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        have = set(acc.Tags()["scalars"])
        for name, tag in TAGS.items():
            if tag not in have:
                continue
            for ev in acc.Scalars(tag):
                old = merged[name].get(ev.step)
                if old is None or ev.wall_time >= old[0]:
                    merged[name][ev.step] = (ev.wall_time, ev.value * SCALE.get(name, 1.0))
    out = {}
    for name, d in merged.items():
        steps = np.array(sorted(d), dtype=np.int64)
        out[name] = (steps, np.array([d[s][1] for s in steps]))
    if all(len(s) == 0 for s, _ in out.values()):
        raise ValueError(f"--tb: none of the tags {list(TAGS.values())} in {str(tb_dir)!r}")
    return out


def table(curves: dict[str, tuple[np.ndarray, np.ndarray]], every: int) -> str:
    """A Markdown table of every ``every``-th epoch (and the first and last)."""
    epochs = sorted(set().union(*(set(s.tolist()) for s, _ in curves.values())))
    keep = [e for e in epochs if e == epochs[0] or e == epochs[-1] or e % every == 0]
    lines = ["| epoch | " + " | ".join(curves) + " |", "|---|" + "---|" * len(curves)]
    for e in keep:
        cells = []
        for s, v in curves.values():
            i = np.searchsorted(s, e)
            cells.append(f"{v[i]:.4g}" if i < len(s) and s[i] == e else "")
        lines.append(f"| {e} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(curves: dict[str, tuple[np.ndarray, np.ndarray]], path: str | Path, title: str) -> None:
    """Write the curves, one panel each, to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.4))
    for ax, (name, (s, v)) in zip(axes, curves.items()):
        ax.plot(s, v, lw=1.2)
        ax.set_xlabel("epoch")
        ax.set_ylabel(name)
        if name.startswith("terminations") and (v > 0).all():
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tb", default="training/imitation/tb", help="TensorBoard folder of the run")
    p.add_argument("--out", default="imitation_curve.png", help="PNG to write")
    p.add_argument("--every", type=int, default=20, help="print every N-th epoch (default 20)")
    a = p.parse_args(argv)
    if a.every < 1:
        raise ValueError(f"--every: expected a positive integer, got {a.every}")
    curves = read_curves(a.tb)
    print(table(curves, a.every))
    plot(curves, a.out, f"imitation PPO ({Path(a.tb).parent.name or a.tb})")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
