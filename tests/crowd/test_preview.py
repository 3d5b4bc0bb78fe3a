"""Crowd preview: a PNG still and a GIF, written atomically, for a few copies of a real take;
nearer characters drawn over farther ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from torchtexture import Motion, read_bvh
from torchtexture.crowd.preview import _AZIM, _ELEV, _colour, _far_to_near, render_preview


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


def test_far_to_near_matches_the_mplot3d_view() -> None:
    """Painter's order agrees with mplot3d's own projected depth (the farthest first)."""
    from matplotlib.figure import Figure

    ax = Figure().add_subplot(projection="3d")
    ax.view_init(elev=_ELEV, azim=_AZIM)
    ax.set_xlim(0, 10)
    ax.set_ylim(0, 10)
    ax.set_zlim(0, 2)
    ax.set_box_aspect((10, 10, 2))  # equal scale, as in the preview
    pts = np.random.default_rng(0).uniform([0, 0, 0], [10, 10, 2], size=(50, 3))
    h = np.column_stack([pts, np.ones(len(pts))]) @ ax.get_proj().T
    depth = h[:, 2] / h[:, 3]  # mplot3d draws the largest first
    np.testing.assert_array_equal(_far_to_near(pts), np.argsort(-depth))
    # the camera is on the +x, -y side: that corner is drawn last; ties keep their order
    assert _far_to_near(np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 0.0]])).tolist() == [1, 0]
    assert _far_to_near(np.zeros((3, 3))).tolist() == [0, 1, 2]


def test_nearer_walker_drawn_over(tmp_path: Path, crowd: list[Motion]) -> None:
    """Two copies of a pose, one a little nearer the camera: it covers the other, whichever
    comes first in the list (so more of its colour shows)."""
    far = crowd[0]
    ch = far.channels.copy()
    a = np.radians(_AZIM)
    ch[:, 0] += 0.3 * np.cos(a)  # plot axes (x, -z): towards the camera over the floor
    ch[:, 2] -= 0.3 * np.sin(a)
    near = far.with_channels(ch)

    def counts(motions: list[Motion]) -> tuple[int, int]:
        png, _ = render_preview(motions, tmp_path / "pair.png", time=0.2)
        with Image.open(png) as im:
            rgb = np.asarray(im.convert("RGB"), dtype=np.int64)
        return tuple(int((np.abs(rgb - np.round(np.array(_colour(i)) * 255)).max(axis=2) <= 3)
                         .sum()) for i in range(2))

    n0, n1 = counts([near, far])
    assert n0 > 1.3 * n1
    n0, n1 = counts([far, near])
    assert n1 > 1.3 * n0
