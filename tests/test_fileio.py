"""Output files (CPU, no data): the up-front writability check and atomic writes."""

from __future__ import annotations

import os

import pytest

from warp_physdiff.fileio import atomic_path, check_writable_file


def test_check_writable_file_accepts_new_and_existing_files_and_leaves_nothing(tmp_path):
    assert check_writable_file(tmp_path / "a" / "b" / "x.npz", (".npz",), "--npz") == tmp_path / "a" / "b" / "x.npz"
    (tmp_path / "y.npz").write_text("")
    assert check_writable_file(tmp_path / "y.npz", (".npz",), "--npz") == tmp_path / "y.npz"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["y.npz"]  # no folder made, no probe left


@pytest.mark.parametrize("make, rel, message", [
    (None, "x.txt", "--out: expected a file name ending in .usda or .usd"),
    ("dir", "d.usda", "is a directory; expected a file name"),
    ("file", "f/x.usda", "cannot create"),
])
def test_check_writable_file_names_the_argument(tmp_path, make, rel, message):
    if make == "dir":
        (tmp_path / rel).mkdir()
    elif make == "file":
        (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="^--out: ") as e:
        check_writable_file(tmp_path / rel, (".usda", ".usd"), "--out")
    assert message in str(e.value)


def test_check_writable_file_probes_what_permission_bits_do_not_tell():
    if not os.path.isdir("/proc/self"):
        pytest.skip("needs Linux's /proc")
    with pytest.raises(ValueError, match="does not take new files"):
        check_writable_file("/proc/no-such-folder/x.gif", (".gif",), "--gif")


def test_atomic_path_keeps_the_old_file_when_the_block_fails(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    with atomic_path(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_check_writable_folder(tmp_path):
    from warp_physdiff.fileio import check_writable_folder

    assert check_writable_folder(tmp_path / "new" / "sub", "--out") == tmp_path / "new" / "sub"
    assert check_writable_folder(tmp_path, "--out") == tmp_path
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="--out: .* exists and is not a folder"):
        check_writable_folder(tmp_path / "f", "--out")
    with pytest.raises(ValueError, match="--out: cannot create"):
        check_writable_folder(tmp_path / "f" / "sub", "--out")


X = "/proc/no-such-folder"


@pytest.mark.parametrize("argv", [
    ["imitate", "--motion", "missing-input.npz", "--out", f"{X}/sim.npz"],
    ["imitate", "--motion", "missing-input.npz", "--out", "sim.txt"],
    ["sample-diffusion", "--text", "a person walks", "--out", X],
    ["eval-imitation", "--corpus", "missing-input", "--json", f"{X}/rows.json"],
    ["evaluate", "--corpus", "missing-input", "--json", f"{X}/tables.json"],
    ["export-mjcf", "--out", f"{X}/humanoid.xml"],
    ["export-policy", "--run", "missing-input", "--out", f"{X}/policy"],
    ["export-usd", "missing-input.npz", "--out", f"{X}/m.usda"],
    ["pack-diffusion-data", "--corpus", "missing-input", "--out", f"{X}/d.npz"],
    ["pack-motions", "--corpus", "missing-input", "--split", "test", "--out", f"{X}/m.npz"],
    ["prepare-data", "--out", f"{X}/corpus", "--bandai", "missing-input.tar.xz"],
    ["render", "missing-input.npz", "--out", f"{X}/m.gif"],
    ["train-diffusion", "--corpus", "missing-input", "--out", f"{X}/run"],
    ["train-evaluator", "--corpus", "missing-input", "--out", f"{X}/evaluator"],
    ["train-imitation", "--corpus", "missing-input", "--out", f"{X}/run", "--device", "cpu"],
])
def test_commands_refuse_unwritable_outputs_before_any_work(argv, capsys):
    """Every command checks where it will write before it reads its inputs or loads a model (the
    inputs named here do not exist: a later check would report those instead)."""
    from warp_physdiff.cli import main

    if X in " ".join(argv) and not os.path.isdir("/proc/self"):
        pytest.skip("needs Linux's /proc")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert ("--out: " in err or "--json: " in err) and "missing-input" not in err

