"""The matplotlib preview: GIF and PNG files, contact highlighting, CLI and bad input."""

import numpy as np
import pytest
from PIL import Image

from _features_synth import gait, standing
from warp_physdiff.export.render import RenderConfig, render_frame, render_gif


def _red_pixels(path):
    a = np.asarray(Image.open(path).convert("RGB")).astype(int)
    return int(((a[..., 0] > 200) & (a[..., 1] < 60) & (a[..., 2] < 60)).sum())


def test_png_frame_shows_body_and_contact(tmp_path):
    p = render_frame(standing(T=3), tmp_path / "stand.png", frame=1, config=RenderConfig(dpi=50))
    img = np.asarray(Image.open(p).convert("RGB"))
    assert img.shape == (200, 200, 3)
    assert (img.min(-1) < 128).mean() > 0.02  # something dark is drawn (the body)
    assert _red_pixels(p) > 0  # feet on the ground are red
    up = render_frame(standing(T=3, lift=0.3), tmp_path / "up.png", config=RenderConfig(dpi=50))
    assert _red_pixels(up) == 0  # no contact, no red


def test_gif_short_clip(tmp_path):
    m = gait(T=12, fps=30.0)
    p = render_gif(m, tmp_path / "walk.gif", RenderConfig(fps=15, dpi=40, style="skeleton"))
    im = Image.open(p)
    assert im.n_frames == 6  # every 2nd of 12 frames
    assert im.size == (160, 160)


def test_cli_render(tmp_path):
    from warp_physdiff.cli import main

    f = gait(T=6).save(tmp_path / "m.npz")
    assert main(["render", str(f), "--out", str(tmp_path / "m.gif"), "--dpi", "30"]) == 0
    assert (tmp_path / "m.gif").is_file()
    assert main(["render", str(f), "--out", str(tmp_path / "m.png"), "--frame", "3", "--dpi", "30"]) == 0
    assert main(["render", str(f), "--out", str(tmp_path / "m.mp4")]) == 2
    assert main(["render", str(f), "--out", str(tmp_path / "m.png"), "--frame", "99"]) == 2


def test_bad_config_raises(tmp_path):
    with pytest.raises(ValueError, match="RenderConfig.style"):
        render_frame(standing(T=2), tmp_path / "x.png", config=RenderConfig(style="mesh"))
    with pytest.raises(ValueError, match="path"):
        render_gif(standing(T=2), tmp_path / "x.png")
