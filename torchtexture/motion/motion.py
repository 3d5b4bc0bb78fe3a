"""Motion: a skeleton plus per-frame channel values at a frame rate.

The channel table keeps BVH's own layout (one column per channel, in file order), with
positions in metres and rotations in degrees, so a take written back keeps each joint's
channel order. ``scale`` remembers the metres per unit of the source file so writing restores
the source units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from .skeleton import Skeleton


@dataclass(frozen=True)
class Motion:
    """A take: ``channels`` ``(T, C)`` for ``skeleton`` at ``fps`` frames per second.

    Attributes:
        skeleton: joint hierarchy (offsets in metres).
        channels: ``(T, C)`` float64; position channels in metres, rotation channels in degrees.
        fps: frames per second.
        scale: metres per unit of the source file (used when writing BVH).
        name: free label, e.g. the source file name.
    """

    skeleton: Skeleton
    channels: np.ndarray
    fps: float
    scale: float = 1.0
    name: str = ""

    def __post_init__(self) -> None:
        ch = np.array(self.channels, dtype=np.float64)  # own copy: never a view of another take
        if ch.ndim != 2 or ch.shape[1] != self.skeleton.num_channels:
            raise ValueError(
                f"motion {self.name or ''} has channels of shape {ch.shape}; the skeleton has "
                f"{self.skeleton.num_channels} channels, so (T, {self.skeleton.num_channels}) "
                "was expected"
            )
        if not np.isfinite(ch).all():
            t, c = np.argwhere(~np.isfinite(ch))[0]
            raise ValueError(f"motion {self.name or ''} has a non-finite value at frame {t}, "
                             f"channel {c}")
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        object.__setattr__(self, "channels", ch)

    # ------------------------------------------------------------------ basics
    @property
    def num_frames(self) -> int:
        return self.channels.shape[0]

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return self.num_frames / self.fps

    def __len__(self) -> int:
        return self.num_frames

    def __repr__(self) -> str:
        return (f"Motion({self.name!r}, frames={self.num_frames}, fps={self.fps:g}, "
                f"joints={self.skeleton.num_joints}, channels={self.skeleton.num_channels})")

    def with_channels(self, channels: np.ndarray, **kw) -> Motion:
        return replace(self, channels=channels, **kw)

    # -------------------------------------------------------------- kinematics
    def positions(self, dtype: torch.dtype = torch.float64) -> np.ndarray:
        """World joint positions ``(T, J, 3)`` in metres, End Sites included."""
        ch = torch.as_tensor(self.channels, dtype=dtype)
        with torch.no_grad():
            return self.skeleton.positions(ch).numpy().astype(np.float64)

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions ``(T, J, 3)`` (m) and rotations ``(T, J, 3, 3)``, float64."""
        skel = self.skeleton
        with torch.no_grad():
            pos, rot = skel.forward_kinematics(*skel.local_transforms(
                torch.as_tensor(self.channels)))
        return pos.numpy(), rot.numpy()

    def root_positions(self) -> np.ndarray:
        """World position of the root joint ``(T, 3)``."""
        return self.positions()[:, 0]

    # ------------------------------------------------------------ time editing
    def slice(self, start: int = 0, stop: int | None = None) -> Motion:
        """Frames ``start:stop`` (Python slice semantics)."""
        ch = self.channels[start:stop]
        if len(ch) == 0:
            raise ValueError(f"slice {start}:{stop} of a {self.num_frames}-frame motion is empty")
        return self.with_channels(ch)

    def drop_first_frame(self) -> Motion:
        """Without frame 0 (the reference / T-pose frame of some CMU takes)."""
        return self.slice(1)

    def without_reference_frame(self) -> Motion:
        """Frame 0 left out when it is a reference pose (:func:`has_reference_frame`)."""
        return self.drop_first_frame() if has_reference_frame(self) else self

    def resample(self, fps: float) -> Motion:
        """Resampled to ``fps``.

        An integer ratio (120 → 30 Hz) keeps every k-th frame exactly; the ratio may be off by
        1e-4 relative, as files store a rounded Frame Time (CMU: 0.0083333 s, 120.0005 Hz).
        Other ratios interpolate the unwrapped channels linearly.
        """
        if fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        ratio = self.fps / fps
        if abs(ratio - round(ratio)) < 1e-4 * ratio and round(ratio) >= 1:
            return self.with_channels(self.channels[:: int(round(ratio))], fps=float(fps))
        src_t = np.arange(self.num_frames) / self.fps
        n_out = int(np.floor(src_t[-1] * fps + 1e-9)) + 1
        dst_t = np.arange(n_out) / fps
        ch = unwrap_rotations(self.skeleton, self.channels)
        out = np.stack([np.interp(dst_t, src_t, ch[:, c]) for c in range(ch.shape[1])], axis=1)
        return self.with_channels(out, fps=float(fps))

    @staticmethod
    def concatenate(motions: Sequence[Motion]) -> Motion:
        """Takes of one skeleton and frame rate, one after the other (no blending)."""
        if not motions:
            raise ValueError("concatenate needs at least one motion")
        first = motions[0]
        for m in motions[1:]:
            if not first.skeleton.same_layout(m.skeleton):
                raise ValueError(f"cannot concatenate {m.name!r}: its skeleton differs from "
                                 f"{first.name!r}")
            if abs(m.fps - first.fps) > 1e-6:
                raise ValueError(f"cannot concatenate {m.name!r} at {m.fps} fps with "
                                 f"{first.name!r} at {first.fps} fps: resample first")
        return first.with_channels(np.concatenate([m.channels for m in motions], axis=0))


def has_reference_frame(motion: Motion, factor: float = 4.0) -> bool:
    """Whether frame 0 is a reference pose (a T-pose or round-number angles) and not motion.

    Frame 0 is a reference frame when the largest joint displacement from frame 0 to frame 1
    exceeds ``factor`` times the 99th percentile of the same frame-to-frame displacement over
    the rest of the take (CMU 35_*: about 0.7 m against 0.08 m; 131_*: 0.01 m against 0.08 m).
    Takes shorter than 3 frames never have one.
    """
    if motion.num_frames < 3:
        return False
    pos = motion.positions()  # (T, J, 3)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1).max(axis=-1)  # (T - 1,)
    typical = float(np.percentile(step[1:], 99))
    return bool(step[0] > factor * max(typical, 1e-9))


def unwrap_rotations(skeleton: Skeleton, channels: np.ndarray) -> np.ndarray:
    """Channels ``(T, C)`` with every rotation channel unwrapped (no ±180° jumps)."""
    out = np.array(channels, dtype=np.float64, copy=True)
    rot = [i for i, c in enumerate(skeleton.channels) if c.kind == "rotation"]
    if rot:
        out[:, rot] = np.unwrap(out[:, rot], period=360.0, axis=0)
    return out
