"""Preview rendering of a :class:`Motion` with matplotlib: an animated GIF or one PNG frame.

The body is drawn on a ground grid (z = 0), in our Z-up frame. Style ``"capsules"`` draws every
bone as a thick line whose width follows its body's collision radius (an approximation of the
humanoid's capsules: the line ends are flat, not round) and the head as a disc; ``"skeleton"``
draws thin bones with joint dots. Foot bodies (ankles and toes) in ground contact, by the rule of
:mod:`warp_physdiff.metrics.physics` (lowest geometry point at most ``contact_height`` high),
are drawn in red with a mark on the ground below them. A grey shadow (the bones projected on the
ground) helps to read heights.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body import skeleton
from ..body.geometry import GeomType
from ..body.spec import BodySpec, default_body
from ..metrics.physics import FOOT_BODIES, body_lowest_points
from ..motion.motion import Motion

__all__ = ["RenderConfig", "render_frame", "render_gif"]

_STYLES = ("capsules", "skeleton")
_LEFT = {i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES) if n.startswith("L_")}
_RIGHT = {i for i, n in enumerate(skeleton.SMPL_JOINT_NAMES) if n.startswith("R_")}
_HEAD = skeleton.SMPL_JOINT_NAMES.index("Head")


@dataclass(frozen=True)
class RenderConfig:
    """How a motion is drawn.

    Attributes:
        style: "capsules" (thick bones sized by the collision radii) or "skeleton" (thin lines).
        fps: frame rate of the GIF [Hz]; frames are dropped to approach it; None keeps the
            motion's rate up to 15 Hz (a 30 fps motion: every 2nd frame).
        size: figure size in inches (width, height).
        dpi: dots per inch of the output.
        elev: camera elevation [deg].
        azim: camera azimuth [deg] about the up axis (-60 looks at the character's left front
            when it faces +X).
        view_radius: half width of the viewed box around the character [m].
        follow: keep the character's root in the middle of the view (else fit the whole path).
        grid_step: spacing of the ground grid lines [m].
        contact_height: foot bodies whose lowest geometry point is at most this high are in
            contact and drawn in red [m].
        title: text above the plot (the motion's name when None); frame time is added.
    """

    style: str = "capsules"
    fps: float | None = None
    size: tuple[float, float] = (4.0, 4.0)
    dpi: int = 80
    elev: float = 15.0
    azim: float = -60.0
    view_radius: float = 1.0
    follow: bool = True
    grid_step: float = 0.5
    contact_height: float = 0.02
    title: str | None = None

    def validate(self) -> None:
        if self.style not in _STYLES:
            raise ValueError(f"RenderConfig.style: expected one of {_STYLES}, got {self.style!r}")
        if self.fps is not None and not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"RenderConfig.fps: expected a positive number or None, got {self.fps!r}")
        if not (self.view_radius > 0 and self.grid_step > 0 and self.dpi > 0):
            raise ValueError("RenderConfig.view_radius, grid_step and dpi: expected positive numbers")


def _body_radii(body: BodySpec) -> np.ndarray:
    """A drawing radius per body [m]: sphere or capsule radius, a box's middle half extent."""
    r = np.zeros(body.num_bodies)
    for g in body.geoms:
        if g.type in (GeomType.SPHERE, GeomType.CAPSULE):
            v = g.size[0]
        else:
            v = float(np.sort(g.size)[1])
        r[g.body] = max(r[g.body], v)
    return r


class _Scene:
    """The matplotlib figure with one artist per bone, updated frame by frame."""

    def __init__(self, motion: Motion, body: BodySpec, cfg: RenderConfig):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.plt = plt
        self.m, self.cfg = motion, cfg
        self.joints = motion.joints
        self.contact = body_lowest_points(motion.joints, motion.global_quat, body)[..., list(FOOT_BODIES)] <= cfg.contact_height
        self.fig = plt.figure(figsize=cfg.size, dpi=cfg.dpi)
        self.ax = self.fig.add_subplot(projection="3d")
        ax = self.ax
        ax.view_init(elev=cfg.elev, azim=cfg.azim)
        ax.set_box_aspect((1, 1, 1), zoom=1.3)
        ax.set_axis_off()
        self.fig.subplots_adjust(0, 0, 1, 0.93)
        radii = _body_radii(body)
        pts_per_m = cfg.size[0] * 72.0 / (2.0 * cfg.view_radius) * 0.8
        self.bones = [(p, j) for j, p in enumerate(skeleton.SMPL_PARENTS) if p >= 0]
        self.lines, self.shadows = [], []
        for p, j in self.bones:
            color = "tab:blue" if j in _LEFT else ("tab:orange" if j in _RIGHT else "0.35")
            lw = max(1.5, 2 * radii[p] * pts_per_m) if cfg.style == "capsules" else 2.0
            (ln,) = ax.plot([], [], [], color=color, lw=lw, solid_capstyle="round", alpha=0.9)
            (sh,) = ax.plot([], [], [], color="0.6", lw=max(1.0, lw * 0.5), alpha=0.35)
            self.lines.append(ln)
            self.shadows.append(sh)
        head_pts = (2 * radii[_HEAD] * pts_per_m) ** 2 if cfg.style == "capsules" else 30.0
        self.head = ax.scatter([], [], [], s=head_pts, color="0.35", depthshade=False)
        self.dots = ax.scatter([], [], [], s=8 if cfg.style == "skeleton" else 0, color="k", depthshade=False)
        self.feet = ax.scatter([], [], [], s=60, color="red", marker="o", depthshade=False)
        self.grid = []
        self.title = self.fig.suptitle("", fontsize=9)
        if not cfg.follow:
            self._set_view(self.joints[..., :2].reshape(-1, 2).min(0), self.joints[..., :2].reshape(-1, 2).max(0))

    def _set_view(self, lo, hi):
        cfg, ax = self.cfg, self.ax
        centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
        half = max(cfg.view_radius, 0.5 * float(np.max(np.asarray(hi) - np.asarray(lo))) + 0.3)
        x0, x1, y0, y1 = centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_zlim(0.0, 2 * half)
        for g in self.grid:
            g.remove()
        self.grid = []
        s = cfg.grid_step
        for x in np.arange(np.ceil(x0 / s) * s, x1 + 1e-9, s):
            self.grid += ax.plot([x, x], [y0, y1], [0, 0], color="0.8", lw=0.6)
        for y in np.arange(np.ceil(y0 / s) * s, y1 + 1e-9, s):
            self.grid += ax.plot([x0, x1], [y, y], [0, 0], color="0.8", lw=0.6)

    def draw(self, t: int):
        J = self.joints[t]
        if self.cfg.follow:
            self._set_view(J[0, :2], J[0, :2])
        for (p, j), ln, sh in zip(self.bones, self.lines, self.shadows):
            ln.set_data_3d([J[p, 0], J[j, 0]], [J[p, 1], J[j, 1]], [J[p, 2], J[j, 2]])
            sh.set_data_3d([J[p, 0], J[j, 0]], [J[p, 1], J[j, 1]], [0.0, 0.0])
        h = J[_HEAD]
        self.head._offsets3d = ([h[0]], [h[1]], [h[2]])
        self.dots._offsets3d = (J[:, 0], J[:, 1], J[:, 2])
        c = self.contact[t]
        feet = J[list(FOOT_BODIES)][c]
        self.feet._offsets3d = (feet[:, 0], feet[:, 1], np.zeros(len(feet)))
        for k, b in enumerate(FOOT_BODIES):
            # the bone ending in a foot body's joint and the one leaving it turn red in contact
            for (p, j), ln in zip(self.bones, self.lines):
                if p == b and c[k]:
                    ln.set_color("red")
        name = self.cfg.title if self.cfg.title is not None else self.m.name
        self.title.set_text(f"{name}  t = {t / self.m.fps:.2f} s".strip())
        return self.lines + self.shadows + [self.head, self.dots, self.feet]

    def reset_colors(self):
        for (p, j), ln in zip(self.bones, self.lines):
            ln.set_color("tab:blue" if j in _LEFT else ("tab:orange" if j in _RIGHT else "0.35"))

    def close(self):
        self.plt.close(self.fig)


def _check_path(path, suffix: str) -> Path:
    from ..fileio import check_writable_file

    path = check_writable_file(path, (suffix,), "path")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def render_frame(motion: Motion, path: str | os.PathLike, frame: int = 0, config: RenderConfig = RenderConfig(),
                 body: BodySpec | None = None) -> Path:
    """Draw frame ``frame`` of ``motion`` into the PNG file ``path``; returns the path."""
    config.validate()
    if not -motion.num_frames <= frame < motion.num_frames:
        raise ValueError(f"frame: expected an index in [0, {motion.num_frames}), got {frame}")
    path = _check_path(path, ".png")
    scene = _Scene(motion, body or default_body(), config)
    try:
        scene.draw(frame % motion.num_frames)
        scene.fig.savefig(path, dpi=config.dpi)
    finally:
        scene.close()
    return path


def render_gif(motion: Motion, path: str | os.PathLike, config: RenderConfig = RenderConfig(),
               body: BodySpec | None = None) -> Path:
    """Animate ``motion`` into the GIF file ``path`` (Pillow writer); returns the path.

    Every ``k``-th frame is drawn, ``k = max(1, round(motion.fps / fps))``, with ``fps`` the
    config's rate (or the motion's, capped at 15 Hz).
    """
    from matplotlib.animation import FuncAnimation, PillowWriter

    config.validate()
    path = _check_path(path, ".gif")
    target = config.fps if config.fps is not None else min(motion.fps, 15.0)
    step = max(1, int(round(motion.fps / target)))
    frames = list(range(0, motion.num_frames, step))
    scene = _Scene(motion, body or default_body(), config)

    def update(t):
        scene.reset_colors()
        return scene.draw(t)

    try:
        anim = FuncAnimation(scene.fig, update, frames=frames, blit=False)
        anim.save(path, writer=PillowWriter(fps=motion.fps / step), dpi=config.dpi)
    finally:
        scene.close()
    return path
