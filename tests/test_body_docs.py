"""docs/body.md agrees with the code; the default body is within bounds of PHC's reference."""

from pathlib import Path

import pytest

from warp_physdiff.body.report import (between_markers, compare_with_reference, comparison_markdown,
                                       joint_defaults_markdown, replace_between_markers)

DOC = Path(__file__).resolve().parents[1] / "docs" / "body.md"


def test_joint_defaults_table_matches_code():
    assert between_markers(DOC.read_text(), "joint-defaults") == joint_defaults_markdown().strip()


def test_marker_functions():
    text = "a\n<!-- t:start -->\nold\n<!-- t:end -->\nb\n"
    assert between_markers(replace_between_markers(text, "t", "new"), "t") == "new"
    with pytest.raises(ValueError, match="markers"):
        between_markers(text, "other")


def test_reference_table_and_mass_bounds(shared_dir):
    pytest.importorskip("mujoco")
    rows = compare_with_reference(shared_dir / "reference" / "phc_smpl_humanoid.xml")
    assert between_markers(DOC.read_text(), "body-table") == comparison_markdown(rows).strip()
    ref = sum(r.reference_mass for r in rows)
    ours = sum(r.mass for r in rows)
    assert abs(ours - ref) / ref < 0.10
    assert 70.0 < ref < 74.0  # the reference itself is the ~72 kg of PHYSDIFF.md
    for r in rows:
        assert abs(r.mass_error) < 0.30, r.name


def test_documented_height_is_measured():
    from warp_physdiff.body.spec import default_body

    assert f"{default_body().standing_height():.3f} m" in DOC.read_text()
