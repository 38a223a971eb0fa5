"""Tables about the humanoid for the documentation: ours vs PHC's reference, and the actuation table.

``docs/body.md`` holds both tables between marker comments; ``benchmarks/body_table.py`` rewrites
them and the tests check that the file and these functions agree.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from . import skeleton
from .mjcf import PHC_BODY_ALIASES
from .spec import DEFAULT_ARMATURE, JOINT_DEFAULTS, BodySpec, default_body

__all__ = ["BodyComparison", "compare_with_reference", "comparison_markdown", "joint_defaults_markdown",
           "replace_between_markers"]


@dataclass(frozen=True)
class BodyComparison:
    """One body of ours against the same body of the reference model.

    Attributes:
        name: SMPL joint name.
        reference_name: the body's name in the reference file.
        reference_mass: the reference's body mass as compiled by MuJoCo [kg].
        mass: our body mass [kg].
        reference_length: length of the reference's offset from the parent [m] (0 for the root).
        length: length of our offset from the parent [m].
    """

    name: str
    reference_name: str
    reference_mass: float
    mass: float
    reference_length: float
    length: float

    @property
    def mass_error(self) -> float:
        """Relative mass difference (ours - reference) / reference."""
        return (self.mass - self.reference_mass) / self.reference_mass


def compare_with_reference(reference_xml: str | os.PathLike, spec: BodySpec | None = None) -> list[BodyComparison]:
    """Compile the reference MJCF (PHC's SMPL humanoid) with MuJoCo and compare it body by body.

    Args:
        reference_xml: path of the reference file.
        spec: our body; default :func:`~warp_physdiff.body.spec.default_body`.

    Returns:
        One :class:`BodyComparison` per body, SMPL order.
    """
    import mujoco

    spec = spec or default_body()
    m = mujoco.MjModel.from_xml_path(os.fspath(reference_xml))
    inv = {v: k for k, v in PHC_BODY_ALIASES.items()}
    rows = []
    for i, name in enumerate(skeleton.SMPL_JOINT_NAMES):
        ref_name = inv.get(name, name)
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ref_name)
        if b < 0:
            raise ValueError(f"reference_xml: no body named {ref_name!r}")
        root = skeleton.SMPL_PARENTS[i] < 0
        rows.append(BodyComparison(
            name=name,
            reference_name=ref_name,
            reference_mass=float(m.body_mass[b]),
            mass=float(spec.mass[i]),
            reference_length=0.0 if root else float(np.linalg.norm(m.body_pos[b])),
            length=0.0 if root else float(np.linalg.norm(spec.offsets[i])),
        ))
    return rows


def comparison_markdown(rows: list[BodyComparison]) -> str:
    """Markdown table of :func:`compare_with_reference`'s rows plus a total line."""
    out = [
        "| body | PHC name | PHC mass [kg] | ours [kg] | mass diff | PHC segment [mm] | ours [mm] |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        seg = ("-", "-") if r.reference_length == 0 else (f"{1000 * r.reference_length:.1f}", f"{1000 * r.length:.1f}")
        out.append(f"| {r.name} | {r.reference_name} | {r.reference_mass:.3f} | {r.mass:.3f} | "
                   f"{100 * r.mass_error:+.1f}% | {seg[0]} | {seg[1]} |")
    ref = sum(r.reference_mass for r in rows)
    ours = sum(r.mass for r in rows)
    out.append(f"| **total** | | **{ref:.3f}** | **{ours:.3f}** | **{100 * (ours - ref) / ref:+.2f}%** | | |")
    return "\n".join(out)


def _range(r) -> str:
    return ", ".join(f"{lo:g}..{hi:g}" for lo, hi in r)


def joint_defaults_markdown() -> str:
    """Markdown table of :data:`~warp_physdiff.body.spec.JOINT_DEFAULTS` (and the armature)."""
    out = [
        "| joint | kp [N m/rad] | kd [N m s/rad] | torque limit [N m] | armature [kg m^2] | range X, Y, Z [deg] |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for name in skeleton.SMPL_JOINT_NAMES:
        kp, kd, tl, rng = JOINT_DEFAULTS[name]
        root = skeleton.SMPL_PARENTS[skeleton.SMPL_JOINT_NAMES.index(name)] < 0
        arm = "0 (free root)" if root else f"{DEFAULT_ARMATURE:g}"
        out.append(f"| {name} | {kp:g} | {kd:g} | {tl:g} | {arm} | {_range(rng)} |")
    return "\n".join(out)


def replace_between_markers(text: str, marker: str, body: str) -> str:
    """``text`` with the lines between ``<!-- marker:start -->`` and ``<!-- marker:end -->`` replaced."""
    start, end = f"<!-- {marker}:start -->", f"<!-- {marker}:end -->"
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"text: markers {start!r} ... {end!r} not found")
    return text[: i + len(start)] + "\n" + body.rstrip("\n") + "\n" + text[j:]


def between_markers(text: str, marker: str) -> str:
    """The lines between ``<!-- marker:start -->`` and ``<!-- marker:end -->`` (stripped)."""
    start, end = f"<!-- {marker}:start -->", f"<!-- {marker}:end -->"
    i, j = text.find(start), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"text: markers {start!r} ... {end!r} not found")
    return text[i + len(start): j].strip()
