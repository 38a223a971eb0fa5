"""The gradient example runs in its --test mode (synthetic clip, a few seconds)."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO


def test_optimize_pd_targets_example():
    out = subprocess.run([sys.executable, str(REPO / "examples" / "optimize_pd_targets.py"), "--test"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "test: ok" in out.stdout and "tracking error" in out.stdout
