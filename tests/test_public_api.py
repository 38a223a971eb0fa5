"""The public facade: every exported name resolves, and importing the package stays light."""

import subprocess
import sys

import warp_physdiff


def test_every_exported_name_resolves():
    for name in warp_physdiff.__all__:
        assert getattr(warp_physdiff, name) is not None, name


def test_import_is_lazy():
    code = "import sys, warp_physdiff; print(int('warp' in sys.modules), int('torch' in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["0", "0"]
