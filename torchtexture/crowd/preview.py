"""A still (PNG) and a short animation (GIF) of a crowd of takes, drawn with matplotlib.

Every character is drawn as limbs (a line per bone between joint positions from
:meth:`Motion.positions`), with a dot for the head and a faint shadow on the floor, one colour per
character, on a 1 m floor grid, seen from above and in front (elevation 25°) with equal aspect,
like the crowd of Pullen & Bregler 2002, Figure 6. Rendering uses the Agg backend, so no screen
is needed. Both files are written atomically (temporary name, then rename).

The whole crowd is three artists, whatever its size: the floor grid, one collection of every
shadow and one of every limb, where each character's head is one more limb, a very short,
thick, round-capped segment (so it shows as a dot). mplot3d does not sort the segments of a
collection, so each frame the characters' segments are put in painter's order, farthest from
the camera first (:func:`_far_to_near`), and nearer characters are drawn over farther ones.
The floor goes under the shadows, the shadows under the limbs. A character's limbs, and its
shadow, are one path (NaN-broken), so where two bones of one shadow overlap it is not darker;
the shadows of two characters still add up.

Takes are sampled by time (frame ``round(t * fps)`` of each take, held at its last frame past
its end), so takes of different lengths and even different frame rates can be shown together.
"""

from __future__ import annotations

import colorsys
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection
from mpl_toolkits.mplot3d.axes3d import Axes3D

from .._files import atomic_write
from ..motion.motion import Motion
from .transform import as_motions

__all__ = ["frame_index", "preview_times", "render_preview"]

_ELEV, _AZIM = 25.0, -62.0
_FK_FRAMES = 2048  # frames per forward-kinematics call in _sample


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
    times = preview_times([m.duration for m in motions], path_gif is not None, time, seconds,
                          fps)
    still_t, gif_times = float(times[0]), (times[1:] if path_gif is not None else None)
    crowd = _Crowd(_sample(motions, times), [_bones(m) for m in motions],
                   [_head(m) for m in motions])

    png = Path(path_png)
    scene = _Scene(crowd, (11.0, 7.0), lw=_linewidth(len(motions), 2.2))
    scene.draw(0, f"{len(motions)} walkers   t = {still_t:.2f} s")
    atomic_write(png, lambda tmp: scene.fig.savefig(tmp, format="png", dpi=100))

    gif = None
    if gif_times is not None:
        gif = Path(path_gif)
        w_in = gif_width / 80.0
        anim = _Scene(crowd, (w_in, w_in * 0.62),
                      lw=_linewidth(len(motions), 1.4) * w_in / 11.0 * 2.2)

        def write(tmp: Path) -> None:
            writer = PillowWriter(fps=fps)
            with writer.saving(anim.fig, str(tmp), dpi=80):
                for k, t in enumerate(gif_times, start=1):
                    anim.draw(k, f"t = {t:.1f} s")
                    writer.grab_frame()

        atomic_write(gif, write, suffix=".tmp.gif")
    return png, gif


# --------------------------------------------------------------------------- helpers
def _sample(motions: Sequence[Motion], times: np.ndarray) -> list[np.ndarray]:
    """Each take's joint positions at ``times`` (K,): ``(K, J_i, 3)`` in plot axes (x, -z, y),
    z up; frame ``round(t * fps)``, held at the last frame past the end.

    Takes of one skeleton (the same object, as in a synthesized crowd) go through forward
    kinematics together, about ``_FK_FRAMES`` frames a call, since a call costs about a
    millisecond more than its frames; in float32, twice as fast and a micrometre off.
    """
    groups: dict[int, list[int]] = {}
    for i, m in enumerate(motions):
        groups.setdefault(id(m.skeleton), []).append(i)
    out: list[np.ndarray] = [np.empty((0, 0, 3))] * len(motions)
    per_call = max(1, _FK_FRAMES // len(times))
    for members in groups.values():
        for start in range(0, len(members), per_call):
            chunk = members[start:start + per_call]
            ch = np.concatenate([motions[i].channels[frame_index(motions[i].num_frames,
                                                                 motions[i].fps, times)]
                                 for i in chunk])  # (len(chunk) * K, C)
            pos = motions[chunk[0]].with_channels(ch).positions(torch.float32)  # Y up
            pos = np.stack([pos[..., 0], -pos[..., 2], pos[..., 1]], axis=-1)
            for i, p in zip(chunk, np.split(pos, len(chunk)), strict=True):
                out[i] = p
    return out


def preview_times(durations: Sequence[float], gif: bool, time: float | None = None,
                  seconds: float = 3.0, fps: float = 10.0) -> np.ndarray:
    """The instants (s) :func:`render_preview` draws, ``(1 + K,)``: the still's (``time``,
    default half the shortest of ``durations``), then, with ``gif``, the animation's ``K``
    frames from ``time`` (default 0) at ``fps`` for ``seconds``."""
    still = time if time is not None else 0.5 * min(durations)
    if not gif:
        return np.array([still])
    start = time if time is not None else 0.0
    return np.array([still, *(start + np.arange(max(1, round(seconds * fps))) / fps)])


def frame_index(num_frames: int, fps: float, times: np.ndarray) -> np.ndarray:
    """The frame of a take of ``num_frames`` at ``fps`` shown at each of ``times`` (K,):
    ``(K,)`` int, clipped to the take."""
    return np.clip(np.round(times * fps).astype(np.int64), 0, num_frames - 1)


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
    """The limb width in points for a crowd of ``n``: ``base`` for a dozen, thinner for more."""
    return float(np.clip(base * (12.0 / max(n, 1)) ** 0.25, 0.8 * base / 2.2, base))


def _far_to_near(centres: np.ndarray, elev: float = _ELEV, azim: float = _AZIM) -> np.ndarray:
    """Painter's order: indices of ``centres`` ``(N, 3)`` (plot axes, equal aspect), farthest
    from a camera at ``elev`` / ``azim`` degrees (mplot3d's view angles) first; ``(N,)`` int.

    The depth is along the viewing direction; ties keep their index order.
    """
    e, a = np.radians(elev), np.radians(azim)
    towards_eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return np.argsort(np.asarray(centres, dtype=np.float64) @ towards_eye, kind="stable")


class _Crowd:
    """The sampled poses of every character, and its limbs and head at an instant to draw.

    Characters of one skeleton layout are kept together, ``(K, n, J, 3)`` float32 (the
    precision of :func:`_sample`), so an instant's limbs are one gather per layout.

    Attributes:
        width: the points ``L`` of a limb polyline: ``3 * B`` for the most bones ``B``.
        centres: ``(K, N, 3)`` each character's mean joint position, for the draw order.
        colours: ``(N, 4)`` RGBA of each character (:func:`_colour`).
        lo, hi: ``(3,)`` the bounds of every joint at every instant.
    """

    def __init__(self, poses: Sequence[np.ndarray], bones: Sequence[np.ndarray],
                 heads: Sequence[tuple[int, int]]) -> None:
        """``poses[i]`` is ``(K, J_i, 3)``, ``bones[i]`` ``(B_i, 2)``, ``heads[i]`` a joint pair."""
        layouts: dict[tuple[int, bytes, tuple[int, int]], list[int]] = {}
        for i, (pos, b, h) in enumerate(zip(poses, bones, heads, strict=True)):
            layouts.setdefault((pos.shape[1], b.tobytes(), h), []).append(i)
        self._groups = [(np.array(members), bones[members[0]], heads[members[0]],
                         np.stack([poses[i] for i in members], axis=1).astype(np.float32))
                        for members in layouts.values()]  # members (n,), (K, n, J, 3)
        n = len(poses)
        self.width = 3 * max(len(b) for b in bones)
        self.centres = np.stack([p.mean(axis=1) for p in poses], axis=1)
        self.colours = np.array([(*_colour(i), 1.0) for i in range(n)])
        self.lo = np.min([p.reshape(-1, 3).min(axis=0) for p in poses], axis=0)
        self.hi = np.max([p.reshape(-1, 3).max(axis=0) for p in poses], axis=0)

    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Limbs ``(N, L, 3)`` and heads ``(N, 2, 3)`` of every character at instant ``k``.

        A character's limbs are one polyline: parent, child, NaN for each bone (matplotlib
        breaks a line at a NaN), NaN-padded to ``L`` points, so a whole character is one
        path for Agg rather than one per bone. Its head is a 2 mm segment along the head bone
        about its centre ``0.35 * parent + 0.65 * top``, which a thick round cap turns into a
        dot.
        """
        n = len(self.colours)
        limbs = np.full((n, self.width, 3), np.nan)
        heads = np.empty((n, 2, 3))
        for members, b, (parent, top), poses in self._groups:
            pos = poses[k].astype(np.float64)  # (n, J, 3)
            segs = np.full((len(members), len(b), 3, 3), np.nan)
            segs[:, :, :2] = pos[:, b]
            limbs[members, :3 * len(b)] = segs.reshape(len(members), -1, 3)
            centre = 0.35 * pos[:, parent] + 0.65 * pos[:, top]  # (n, 3)
            axis = pos[:, top] - pos[:, parent]
            norm = np.linalg.norm(axis, axis=-1, keepdims=True)
            axis = np.where(norm > 1e-9, axis / np.maximum(norm, 1e-9), [0.0, 0.0, 1.0]) * 1e-3
            heads[members] = np.stack([centre - axis, centre + axis], axis=1)
        return limbs, heads


class _Polylines(Line3DCollection):
    """A :class:`Line3DCollection` of polylines broken by NaN rows, projected in one product.

    mplot3d's own projection treats NaN points as off the axis scale and masks them, which
    turns every path into a masked array and costs more than the drawing; these axes are
    linear, so the projection is just the axes' matrix ``M``.
    """

    def __init__(self, **kwargs: object) -> None:
        """``kwargs`` go to :class:`Line3DCollection` (colours, widths, ...)."""
        super().__init__([], **kwargs)
        self._points = np.empty((0, 3))
        self._ends = np.empty(0, dtype=np.int64)

    def set_polylines(self, points: np.ndarray, lengths: np.ndarray) -> None:
        """``points`` ``(P, 3)`` in data coordinates, ``lengths`` ``(M,)`` (summing to ``P``)
        the points of each polyline, in drawing order."""
        self._points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self._ends = np.cumsum(lengths)[:-1]
        self.stale = True

    def do_3d_projection(self) -> float:
        """Project onto the axes' 2D view (mplot3d calls this before drawing); the nearest
        projected depth."""
        if not len(self._points):
            LineCollection.set_segments(self, [])
            return np.nan
        m = self.axes.M
        h = self._points @ m[:, :3].T + m[:, 3]  # (P, 4) homogeneous
        LineCollection.set_segments(self, np.split(h[:, :2] / h[:, 3:], self._ends))
        with np.errstate(invalid="ignore"):
            return float(np.nanmin(h[:, 2] / h[:, 3]))


class _Scene:
    """A figure with the floor grid, one shadow collection and one limb collection (with heads)."""

    def __init__(self, crowd: _Crowd, size: tuple[float, float], lw: float) -> None:
        """``size`` in inches, ``lw`` the limb width in points."""
        self.crowd = crowd
        self.fig = Figure(figsize=size, facecolor="white")
        FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0, 0, 1, 1), projection="3d")
        ax.set_axis_off()
        ax.view_init(elev=_ELEV, azim=_AZIM)
        ax.computed_zorder = False  # floor, then shadows, then limbs; limbs sorted in draw()
        pad = np.array([0.6, 0.6, 0.0])
        lo = np.array([crowd.lo[0], crowd.lo[1], 0.0]) - pad
        hi = np.array([crowd.hi[0], crowd.hi[1], max(crowd.hi[2], 1.0)]) + pad
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(0.0, hi[2])
        ax.set_box_aspect(hi - np.array([lo[0], lo[1], 0.0]), zoom=1.1)
        self._grid(ax, lo, hi)
        self.ax = ax
        self.shadows = _Polylines(colors=[(0.0, 0.0, 0.0, 0.12)], linewidths=lw * 1.6, zorder=1)
        # limbs and heads alternate, character by character; a head is as wide as a scatter
        # dot of (lw * 4.5) pt with its 1 pt edge
        self.widths = np.tile([lw, lw * 4.5 + 1.0], len(crowd.colours))  # (2N,)
        self.limbs = _Polylines(linewidths=lw, capstyle="round", zorder=2)
        self.limbs.set_snap(False)  # a head segment is shorter than a pixel: never snap it away
        ax.add_collection3d(self.shadows, autolim=False)
        ax.add_collection3d(self.limbs, autolim=False)
        self.title = self.fig.text(0.02, 0.96, "", fontsize=max(7.0, size[0] * 1.1),
                                   color="0.3", va="top")

    @staticmethod
    def _grid(ax: Axes3D, lo: np.ndarray, hi: np.ndarray) -> None:
        span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
        step = 1.0 if span <= 30 else float(np.ceil(span / 30))
        xs = np.arange(np.floor(lo[0] / step), np.ceil(hi[0] / step) + 1) * step
        ys = np.arange(np.floor(lo[1] / step), np.ceil(hi[1] / step) + 1) * step
        xs, ys = xs[(xs >= lo[0]) & (xs <= hi[0])], ys[(ys >= lo[1]) & (ys <= hi[1])]
        segs = [[(x, lo[1], 0), (x, hi[1], 0)] for x in xs]
        segs += [[(lo[0], y, 0), (hi[0], y, 0)] for y in ys]
        floor = Line3DCollection(segs, colors=[(0.55, 0.55, 0.6, 0.5)], linewidths=0.6,
                                 zorder=0)
        ax.add_collection3d(floor, autolim=False)

    def draw(self, k: int, title: str) -> None:
        """Pose every character at the crowd's instant ``k``, nearer ones over farther ones."""
        c = self.crowd
        limbs, heads = c.frame(k)  # (N, L, 3), (N, 2, 3)
        n, width = limbs.shape[:2]
        flat = limbs.copy()
        flat[..., 2] = 0.0
        self.shadows.set_polylines(flat, np.full(n, width))
        order = _far_to_near(c.centres[k])
        both = np.concatenate([limbs[order], heads[order]], axis=1)  # (N, L + 2, 3)
        self.limbs.set_polylines(both.reshape(-1, 3), np.tile([width, 2], n))
        self.limbs.set_color(np.repeat(c.colours[order], 2, axis=0))
        self.limbs.set_linewidths(self.widths)
        self.title.set_text(title)
