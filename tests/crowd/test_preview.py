"""Crowd preview: a PNG still and a GIF, written atomically, for a few copies of a real take."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from torchtexture import Motion, read_bvh
from torchtexture.crowd.preview import render_preview


@pytest.fixture(scope="module")
def crowd(cmu_path) -> list[Motion]:
    """Four copies of 60 frames (0.5 s) of 35_01 in a 2 x 2 grid, plus a 131_01 excerpt."""
    take = read_bvh(cmu_path("35_01")).without_reference_frame().slice(0, 60)
    out = []
    for i in range(4):
        ch = take.channels.copy()
        ch[:, 0] += 1.5 * (i % 2)  # Xposition of the root
        ch[:, 2] += 1.5 * (i // 2)  # Zposition
        out.append(take.with_channels(ch))
    return [*out, read_bvh(cmu_path("131_01")).slice(0, 40)]


def test_png_and_gif(tmp_path: Path, crowd: list[Motion]) -> None:
    png, gif = render_preview(crowd, tmp_path / "crowd.png", tmp_path / "crowd.gif",
                              seconds=1.0, fps=8)
    assert (png, gif) == (tmp_path / "crowd.png", tmp_path / "crowd.gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["crowd.gif", "crowd.png"]
    with Image.open(png) as im:
        rgb = np.asarray(im.convert("RGB"), dtype=np.int64)
    assert rgb.shape[1] >= 800
    # coloured (saturated) limb pixels: every character drawn, not a blank or grey image
    sat = rgb.max(axis=2) - rgb.min(axis=2)
    assert (sat > 80).mean() > 0.002
    with Image.open(gif) as im:
        assert im.n_frames == 8
        assert im.size[0] == 480


def test_png_only_and_time(tmp_path: Path, crowd: list[Motion]) -> None:
    png, gif = render_preview(crowd[:2], tmp_path / "a.png", time=0.2)
    assert gif is None and png.stat().st_size > 0
    # past the end of a take it holds the last frame rather than failing
    render_preview(crowd[:1], tmp_path / "b.png", time=100.0)


def test_bad_input(tmp_path: Path, crowd: list[Motion]) -> None:
    with pytest.raises(ValueError, match="at least one"):
        render_preview([], tmp_path / "x.png")
    with pytest.raises(ValueError, match="positive"):
        render_preview(crowd, tmp_path / "x.png", tmp_path / "x.gif", fps=0)
    with pytest.raises(ValueError, match="time"):
        render_preview(crowd, tmp_path / "x.png", time=-1.0)
    assert not list(tmp_path.iterdir())
