"""Device names checked before any work (CPU: no CUDA device is needed to refuse one)."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("device, message", [("gpu", "expected 'cpu', 'cuda' or 'cuda:N', got 'gpu'"),
                                             ("cpu:0", "expected 'cpu', 'cuda' or 'cuda:N'"),
                                             ("cuda:99", "asked for, but this machine has")])
def test_check_torch_device(device, message):
    from warp_physdiff.devices import check_torch_device

    assert check_torch_device("cpu") == "cpu"
    with pytest.raises(ValueError, match="^--device: ") as e:
        check_torch_device(device)
    assert message in str(e.value)


@pytest.mark.parametrize("argv", [
    ["sample", "--text", "a person walks", "--weights", "missing-input.pt", "--device", "gpu"],
    ["sample-diffusion", "--text", "a person walks", "--weights", "missing-input.pt", "--out", "x", "--device", "gpu"],
])
def test_commands_refuse_unknown_devices_before_loading(argv, capsys, tmp_path, monkeypatch):
    from warp_physdiff.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--device: expected 'cpu', 'cuda' or 'cuda:N', got 'gpu'" in err and "missing-input" not in err
    assert list(tmp_path.iterdir()) == []


def test_warp_device_names_the_problem():
    import warp as wp

    from warp_physdiff.devices import warp_device

    assert str(warp_device("cpu")) == "cpu"
    with pytest.raises(ValueError, match="^device: expected a Warp device such as 'cpu' or 'cuda:0', got 'gpu'"):
        warp_device("gpu")
    if not wp.is_cuda_available():
        with pytest.raises(ValueError, match="^device: 'cuda:0' asked for, but Warp finds no CUDA device"):
            warp_device("cuda:0")
