"""Optimise the PD targets of a short clip by gradient descent through the simulator.

A projection refinement beyond the paper: instead of (or after) a tracking policy, the PD
targets of every 30 Hz control step are optimised directly so that the simulated humanoid's
body positions follow the clip's. The simulator starts at the clip's first frame with the
clip's velocity; the targets start at the clip's own joint rotations of the next frame (what a
plain PD tracker would use); the loss is the mean squared body-origin position error over the
steps [m^2], and Adam updates the targets through :func:`warp_physdiff.sim.rollout` (a
``wp.Tape`` replay per iteration). Prints the mean per-body position error (mm) before and
after.

The clip: the first ``.npz`` of ``--motions`` (a folder of 30 fps ``Motion`` files) if it
exists, else a synthetic clip (the rest pose with the knees, hips and elbows swinging); the
``--test`` mode always uses the synthetic clip, a few steps and iterations, and checks that the
error fell.

Usage: ``python examples/optimize_pd_targets.py [--motions DIR] [--steps 15] [--iters 40] [--test]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import warp as wp

from warp_physdiff.body import skeleton
from warp_physdiff.body.spec import default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.motion.motion import Motion
from warp_physdiff.sim import Model, SimConfig, Simulator, q_from_pose, qd_from_q_pair
from warp_physdiff.sim.torch_bridge import rollout


def synthetic_clip(frames: int, fps: float = 30.0) -> Motion:
    """The rest pose, feet on the ground, knees, hips and elbows swinging at 1.5 Hz."""
    t = np.arange(frames) / fps
    quat = np.zeros((frames, skeleton.NUM_JOINTS, 4))
    quat[..., 0] = 1.0
    y = np.array([0.0, 1.0, 0.0])
    z = np.array([0.0, 0.0, 1.0])
    swing = 0.3 * np.sin(2 * np.pi * 1.5 * t)
    for name, axis, amp in (("L_Knee", y, 1.0), ("R_Knee", y, -1.0), ("L_Hip", y, -0.5), ("R_Hip", y, 0.5),
                            ("L_Elbow", z, 2.0), ("R_Elbow", z, -2.0)):
        j = skeleton.SMPL_JOINT_NAMES.index(name)
        quat[:, j] = rot.quat_from_axis_angle(np.tile(axis, (frames, 1)), amp * swing)
    model = Model.from_spec(default_body(), 1, "cpu")
    root = np.tile([0.0, 0.0, model.rest_height], (frames, 1))
    return Motion(fps=fps, root_pos=root, joint_quat=quat, name="synthetic swing")


class PDTargetOptimization:
    """Gradient descent on the PD targets of ``steps`` control steps of ``motion`` (30 fps)."""

    def __init__(self, motion: Motion, steps: int, device: str = "cpu", lr: float = 0.004,
                 config: SimConfig | None = None) -> None:
        if abs(motion.fps - 30.0) > 1e-6:
            raise ValueError(f"motion.fps: expected a 30 fps clip (one frame per control step), got {motion.fps}")
        if not 1 <= steps < motion.num_frames:
            raise ValueError(f"steps: expected 1 <= steps < {motion.num_frames} (the clip's frames), got {steps}")
        self.sim = Simulator(Model.from_spec(default_body(), 1, device=device, config=config or SimConfig()),
                             requires_grad=True)
        q = q_from_pose(motion.root_pos[: steps + 1], motion.joint_quat[: steps + 1])  # (steps + 1, 99)
        qd0 = qd_from_q_pair(q[0], q[1], 1.0 / motion.fps)
        self.q0 = torch.tensor(q[:1], dtype=torch.float32, device=device)
        self.qd0 = torch.tensor(qd0[None], dtype=torch.float32, device=device)
        self.ref_pos = self._body_positions(q[1:], device)  # (steps, 1, 24, 3)
        start = torch.tensor(q[1:, 7:].reshape(steps, 1, -1, 4), dtype=torch.float32, device=device)
        self.targets = start.clone().requires_grad_(True)
        self.wrench = torch.zeros(steps, 1, 6, device=device)
        self.optimizer = torch.optim.Adam([self.targets], lr=lr)
        self.history: list[float] = []

    def _body_positions(self, q: np.ndarray, device: str) -> torch.Tensor:
        """The simulator's body-origin positions at the poses ``q`` (k, 99), (k, 1, 24, 3)."""
        fk = Simulator(Model.from_spec(default_body(), len(q), device=device))
        s = fk.make_state()
        fk.reset(s, np.arange(len(q)), q)
        return torch.tensor(s.body_pos.numpy().copy()[:, None], device=device)

    def tracking_error(self) -> tuple[torch.Tensor, float]:
        """(loss: mean squared position error [m^2], mean per-body position error [mm])."""
        r = rollout(self.sim, self.q0, self.qd0, self.targets, self.wrench)
        diff = r.body_pos - self.ref_pos
        loss = (diff ** 2).sum(-1).mean()
        return loss, float(diff.detach().norm(dim=-1).mean()) * 1000.0

    def step(self) -> float:
        """One Adam step; returns the mean per-body error [mm] before it."""
        self.optimizer.zero_grad()
        loss, err = self.tracking_error()
        loss.backward()
        self.optimizer.step()
        self.history.append(err)
        return err

    def simulate(self, iters: int) -> dict:
        t0 = time.perf_counter()
        for _ in range(iters):
            self.step()
        with torch.no_grad():
            _, final = self.tracking_error()
        self.history.append(final)
        return {"initial_mm": self.history[0], "final_mm": final, "seconds": time.perf_counter() - t0}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--motions", default="data/corpus/motions", help="folder of 30 fps Motion .npz files (prepare-data --out data/corpus); a synthetic clip when absent")
    parser.add_argument("--steps", type=int, default=15, help="control steps (clip frames) to optimise")
    parser.add_argument("--iters", type=int, default=40, help="gradient steps")
    parser.add_argument("--lr", type=float, default=0.004, help="Adam learning rate (on quaternion components)")
    parser.add_argument("--device", default="cpu", help="Warp device")
    parser.add_argument("--test", action="store_true", help="synthetic clip, 6 steps, 12 iterations; check the error falls")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    steps, iters = (6, 12) if args.test else (args.steps, args.iters)
    files = sorted(Path(args.motions).glob("*.npz")) if Path(args.motions).is_dir() and not args.test else []
    motion = Motion.load(files[0]) if files else synthetic_clip(steps + 1)
    print(f"clip: {motion.name or (files[0].name if files else 'synthetic')} ({motion.num_frames} frames), "
          f"{steps} control steps, {iters} iterations")
    opt = PDTargetOptimization(motion, steps, device=args.device, lr=args.lr)
    out = opt.simulate(iters)
    print("mean body position error [mm] per iteration:", " ".join(f"{e:.1f}" for e in opt.history))
    print(f"tracking error: {out['initial_mm']:.2f} mm -> {out['final_mm']:.2f} mm in {out['seconds']:.1f} s")
    if args.test:
        ok = out["final_mm"] < 0.7 * out["initial_mm"]
        print("test: ok" if ok else "test: FAILED (the error did not fall by 30%)")
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
