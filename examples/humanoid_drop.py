"""Drop the SMPL humanoid from a T-pose and let it come to rest on the ground.

The humanoid starts in its rest pose (SMPL's T-pose) ``--height`` metres above standing height,
tilted by ``--tilt`` radians about the world Y axis, with stable PD holding the T-pose; it falls,
lands and (tilted) topples onto the ground. Prints the fall time (first ground contact), the
time it came to rest, the final pelvis height, the largest ground penetration during the impacts,
the penetration at rest and the number of envs that went non-finite.

Usage: ``python examples/humanoid_drop.py [--envs 16] [--seconds 3] [--device cpu] [--test]``.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

from warp_physdiff.body.spec import default_body
from warp_physdiff.motion import rotations as rot
from warp_physdiff.sim import Model, SimConfig, Simulator


class HumanoidDrop:
    """``num_envs`` humanoids dropped at once (each with a slightly different tilt)."""

    def __init__(self, num_envs: int = 16, device: str = "cpu", height: float = 0.3, tilt: float = 0.5,
                 config: SimConfig | None = None) -> None:
        self.sim = Simulator(Model.from_spec(default_body(), num_envs, device=device, config=config or SimConfig()))
        self.state = self.sim.make_state()
        self.next_state = self.sim.make_state()
        self.control = self.sim.make_control()
        model = self.sim.model
        q = np.tile(model.rest_q(), (num_envs, 1))
        q[:, 2] += height
        tilts = tilt * np.linspace(0.8, 1.2, num_envs) if num_envs > 1 else np.array([tilt])
        q[:, 3:7] = rot.quat_from_axis_angle(np.tile([0.0, 1.0, 0.0], (num_envs, 1)), tilts)
        self.sim.reset(self.state, np.arange(num_envs), q)
        self.time = 0.0
        self.fall_time = np.full(num_envs, np.nan)
        self.rest_time = np.full(num_envs, np.nan)
        self.max_penetration = np.zeros(num_envs)

    def step(self) -> None:
        """One 30 Hz control step, then the bookkeeping (a host sync, fine for an example)."""
        self.sim.step(self.state, self.next_state, self.control)
        self.state, self.next_state = self.next_state, self.state
        self.time += self.sim.config.control_dt
        pen = self.sim.ground_penetration(self.state)
        touched = pen > 0
        self.fall_time[np.isnan(self.fall_time) & touched] = self.time
        landed = ~np.isnan(self.fall_time)
        self.max_penetration[landed] = np.maximum(self.max_penetration[landed], pen[landed])
        speed = np.linalg.norm(self.state.body_lin_vel.numpy(), axis=-1).max(axis=1)
        at_rest = landed & (speed < 1e-2)
        self.rest_time[np.isnan(self.rest_time) & at_rest] = self.time
        self.rest_time[~at_rest] = np.nan

    def simulate(self, seconds: float) -> dict:
        """Run for ``seconds`` and return the summary (per-env arrays reduced over envs)."""
        for _ in range(int(round(seconds / self.sim.config.control_dt))):
            self.step()
        s = self.state.numpy()
        return {
            "envs": self.state.num_envs,
            "seconds": self.time,
            "fall_time_s": float(np.nanmax(self.fall_time)) if np.any(~np.isnan(self.fall_time)) else float("nan"),
            "rest_time_s": float(np.nanmax(self.rest_time)) if np.all(~np.isnan(self.rest_time)) else float("nan"),
            "final_pelvis_height_m": float(s["q"][:, 2].max()),
            "max_penetration_m": float(self.max_penetration.max()),
            "final_penetration_m": float(self.sim.ground_penetration(self.state).max()),
            "max_final_speed_m_s": float(np.linalg.norm(s["body_lin_vel"], axis=-1).max()),
            "nonfinite_envs": int(s["nonfinite"].sum()),
        }


def format_summary(r: dict) -> str:
    return (
        f"humanoid drop: {r['envs']} envs, {r['seconds']:.2f} s simulated\n"
        f"  fall time (first contact)   {r['fall_time_s']:.3f} s\n"
        f"  at rest (all bodies <1 cm/s) {r['rest_time_s']:.3f} s\n"
        f"  final pelvis height         {r['final_pelvis_height_m']:.3f} m\n"
        f"  max penetration (impacts)   {1000 * r['max_penetration_m']:.2f} mm\n"
        f"  final penetration (at rest) {1000 * r['final_penetration_m']:.2f} mm\n"
        f"  max final body speed        {r['max_final_speed_m_s']:.4f} m/s\n"
        f"  NaN envs                    {r['nonfinite_envs']}"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16, help="number of humanoids")
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated time [s]")
    parser.add_argument("--device", default="cpu", help="Warp device")
    parser.add_argument("--height", type=float, default=0.3, help="drop height above standing [m]")
    parser.add_argument("--tilt", type=float, default=0.5, help="initial tilt about Y [rad]")
    parser.add_argument("--test", action="store_true", help="short run with checks (used by the test suite)")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    if args.test:
        args.envs, args.seconds = 4, 3.0
    example = HumanoidDrop(args.envs, args.device, args.height, args.tilt)
    result = example.simulate(args.seconds)
    print(format_summary(result))
    if args.test:
        ok = (result["nonfinite_envs"] == 0 and result["max_final_speed_m_s"] < 1e-2
              and result["final_penetration_m"] < 5e-3 and result["max_penetration_m"] < 5e-2
              and result["final_pelvis_height_m"] < 0.3)
        print("test:", "ok" if ok else "FAILED")
        return 0 if ok else 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
