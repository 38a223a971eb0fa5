"""The simulator's examples run in their --test mode."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO


def test_humanoid_drop_example():
    out = subprocess.run([sys.executable, str(REPO / "examples" / "humanoid_drop.py"), "--test"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "test: ok" in out.stdout
    for key in ("fall time", "final pelvis height", "penetration", "NaN envs"):
        assert key in out.stdout


def test_sim_throughput_benchmark_quick():
    out = subprocess.run([sys.executable, str(REPO / "benchmarks" / "sim_throughput.py"), "--seconds", "0.2",
                          "--envs", "1", "4", "--device", "cpu"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "mujoco" in out.stdout and "ours (cpu)" in out.stdout
