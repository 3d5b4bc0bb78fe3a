"""A still (PNG) and a short animation (GIF) of a crowd of takes, drawn with matplotlib.

Every character is drawn as limbs (a line per bone between joint positions from
:meth:`Motion.positions`), with a dot for the head and a faint shadow on the floor, one colour per
character, on a 1 m floor grid, seen from above and in front (elevation 25°) with equal aspect,
like the crowd of Pullen & Bregler 2002, Figure 6. Rendering uses the Agg backend, so no screen
is needed. Both files are written atomically (temporary name, then rename).

Takes are sampled by time (frame ``round(t * fps)`` of each take, held at its last frame past
its end), so takes of different lengths and even different frame rates can be shown together.
"""

from __future__ import annotations

import colorsys
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from .._files import atomic_write
from ..motion.motion import Motion
from .transform import as_motions

__all__ = ["render_preview"]

_ELEV, _AZIM = 25.0, -62.0


def render_preview(
    motions: Sequence[Motion],
    path_png: str | os.PathLike,
    path_gif: str | os.PathLike | None = None,
    time: float | None = None,
    seconds: float = 3.0,
    fps: float = 10.0,
    gif_width: int = 480,
) -> tuple[Path, Path | None]:
    """Draw every take at one instant (PNG) and, optionally, over a few seconds (GIF).

    Args:
        motions: the crowd, ``N`` takes (each drawn from ``positions()``, ``(T, J, 3)``).
        path_png: where the still goes (about 1100 x 700 px).
        path_gif: where the animation goes, or ``None`` for no animation.
        time: the still's instant in seconds, and the animation's start (default: the still at
            the middle of the shortest take, the animation from 0 s).
        seconds: length of the animation.
        fps: frame rate of the animation.
        gif_width: width of the animation in pixels.

    Returns:
        ``(png_path, gif_path or None)``.

    Raises:
        ValueError: no motions, or a non-positive ``seconds`` / ``fps`` / negative ``time``.
    """
    motions = as_motions(motions, "render_preview")
    if time is not None and time < 0:
        raise ValueError(f"time must be >= 0 seconds, got {time}")
    if not seconds > 0 or not fps > 0:
        raise ValueError(f"seconds and fps must be positive, got seconds={seconds}, fps={fps}")
    still_t = time if time is not None else 0.5 * min(m.duration for m in motions)
    gif_times = None
    if path_gif is not None:
        start = time if time is not None else 0.0
        gif_times = start + np.arange(max(1, round(seconds * fps))) / fps

    times = np.array([still_t] if gif_times is None else [still_t, *gif_times])
    poses = [_sample(m, times) for m in motions]  # each (K, J, 3), plot axes (x, -z, y)
    bones = [_bones(m) for m in motions]
    heads = [_head(m) for m in motions]
    lo = np.min([p.reshape(-1, 3).min(axis=0) for p in poses], axis=0)
    hi = np.max([p.reshape(-1, 3).max(axis=0) for p in poses], axis=0)

    png = Path(path_png)
    scene = _Scene(len(motions), lo, hi, (11.0, 7.0), lw=_linewidth(len(motions), 2.2))
    scene.draw([p[0] for p in poses], bones, heads, f"{len(motions)} walkers   t = {still_t:.2f} s")
    atomic_write(png, lambda tmp: scene.fig.savefig(tmp, format="png", dpi=100))

    gif = None
    if gif_times is not None:
        gif = Path(path_gif)
        w_in = gif_width / 80.0
        anim = _Scene(len(motions), lo, hi, (w_in, w_in * 0.62),
                      lw=_linewidth(len(motions), 1.4) * w_in / 11.0 * 2.2)

        def write(tmp: Path) -> None:
            writer = PillowWriter(fps=fps)
            with writer.saving(anim.fig, str(tmp), dpi=80):
                for k, t in enumerate(gif_times, start=1):
                    anim.draw([p[k] for p in poses], bones, heads, f"t = {t:.1f} s")
                    writer.grab_frame()

        atomic_write(gif, write, suffix=".tmp.gif")
    return png, gif


# --------------------------------------------------------------------------- helpers
def _sample(m: Motion, times: np.ndarray) -> np.ndarray:
    """Joint positions at ``times`` (K,) as ``(K, J, 3)`` in plot axes (x, -z, y): z up."""
    idx = np.clip(np.round(times * m.fps).astype(np.int64), 0, m.num_frames - 1)
    pos = m.with_channels(m.channels[idx]).positions()  # (K, J, 3), Y up
    return np.stack([pos[..., 0], -pos[..., 2], pos[..., 1]], axis=-1)


def _bones(m: Motion) -> np.ndarray:
    """``(B, 2)`` parent/child joint pairs of the bones with a length."""
    sk = m.skeleton
    return np.array([(p, j) for j, p in enumerate(sk.parents)
                     if p >= 0 and np.linalg.norm(sk.offsets[j]) > 1e-4],
                    dtype=np.int64).reshape(-1, 2)


def _head(m: Motion) -> tuple[int, int]:
    """The highest joint of the rest pose (head top) and its parent: the head is between."""
    top = int(np.argmax(m.skeleton.rest_positions()[:, 1]))
    return max(m.skeleton.parents[top], 0), top


def _colour(i: int) -> tuple[float, float, float]:
    """The character colours of the glTF export: golden-ratio hue steps."""
    return colorsys.hsv_to_rgb((0.07 + 0.618034 * i) % 1.0, 0.65, 0.9)


def _linewidth(n: int, base: float) -> float:
    return float(np.clip(base * (12.0 / max(n, 1)) ** 0.25, 0.8 * base / 2.2, base))


class _Scene:
    """A figure with the floor grid and one limb, shadow and head artist per character."""

    def __init__(self, n: int, lo: np.ndarray, hi: np.ndarray, size: tuple[float, float],
                 lw: float) -> None:
        self.fig = Figure(figsize=size, facecolor="white")
        FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0, 0, 1, 1), projection="3d")
        ax.set_axis_off()
        ax.view_init(elev=_ELEV, azim=_AZIM)
        pad = np.array([0.6, 0.6, 0.0])
        lo = np.array([lo[0], lo[1], 0.0]) - pad
        hi = np.array([hi[0], hi[1], max(hi[2], 1.0)]) + pad
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(0.0, hi[2])
        ax.set_box_aspect(hi - np.array([lo[0], lo[1], 0.0]), zoom=1.1)
        self._grid(ax, lo, hi)
        self.ax = ax
        self.limbs, self.shadows, self.heads = [], [], []
        for i in range(n):
            c = _colour(i)
            sh = Line3DCollection([], colors=[(0.0, 0.0, 0.0, 0.12)], linewidths=lw * 1.6)
            li = Line3DCollection([], colors=[c], linewidths=lw, capstyle="round")
            ax.add_collection3d(sh, autolim=False)
            ax.add_collection3d(li, autolim=False)
            hd = ax.scatter([0], [0], [0], s=(lw * 4.5) ** 2, color=[c], depthshade=False)
            self.shadows.append(sh)
            self.limbs.append(li)
            self.heads.append(hd)
        self.title = self.fig.text(0.02, 0.96, "", fontsize=max(7.0, size[0] * 1.1),
                                   color="0.3", va="top")

    @staticmethod
    def _grid(ax, lo: np.ndarray, hi: np.ndarray) -> None:
        span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
        step = 1.0 if span <= 30 else float(np.ceil(span / 30))
        xs = np.arange(np.floor(lo[0] / step), np.ceil(hi[0] / step) + 1) * step
        ys = np.arange(np.floor(lo[1] / step), np.ceil(hi[1] / step) + 1) * step
        xs, ys = xs[(xs >= lo[0]) & (xs <= hi[0])], ys[(ys >= lo[1]) & (ys <= hi[1])]
        segs = [[(x, lo[1], 0), (x, hi[1], 0)] for x in xs]
        segs += [[(lo[0], y, 0), (hi[0], y, 0)] for y in ys]
        floor = Line3DCollection(segs, colors=[(0.55, 0.55, 0.6, 0.5)], linewidths=0.6)
        floor.set_zorder(-10)
        ax.add_collection3d(floor, autolim=False)

    def draw(self, poses: list[np.ndarray], bones: list[np.ndarray], heads: list[tuple[int, int]],
             title: str) -> None:
        """Pose every character: ``poses[i]`` is ``(J, 3)`` in plot axes."""
        for pos, b, h, li, sh, hd in zip(poses, bones, heads, self.limbs, self.shadows,
                                         self.heads, strict=True):
            segs = pos[b]  # (B, 2, 3)
            li.set_segments(segs)
            flat = segs.copy()
            flat[..., 2] = 0.0
            sh.set_segments(flat)
            c = 0.35 * pos[h[0]] + 0.65 * pos[h[1]]
            hd._offsets3d = ([c[0]], [c[1]], [c[2]])
        self.title.set_text(title)
