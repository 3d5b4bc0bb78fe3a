"""Where the characters of a crowd start: ``grid``, ``random`` or ``circle`` placements.

A :class:`Placement` is a start ``(x, z)`` in metres and a heading in radians (heading ``h``
walks along ``(sin h, cos h)``: 0 is +Z, as in :class:`~torchtexture.style.plan.FootPlan`).
Placements are ``pitch`` apart (the spacing, or more where a plan needs room, see
:func:`torchtexture.crowd.plans.plan_pitch`); everything random is drawn from ``seed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import TorchTextureError

LAYOUTS = ("grid", "random", "circle")
MIN_DISTANCE = 0.5  # metres: no two roots come closer than this
RANDOM_HEADING = math.radians(5.0)  # spread of the headings of a random layout


class CrowdError(TorchTextureError, ValueError):
    """A crowd cannot be laid out or exported as asked."""


@dataclass(frozen=True)
class Placement:
    """Start of one character: ``x``, ``z`` (m) and ``heading`` (rad, 0 = +Z)."""

    x: float
    z: float
    heading: float

    def to_dict(self) -> dict:
        return {"x": round(self.x, 6), "z": round(self.z, 6),
                "heading_deg": round(math.degrees(self.heading), 4)}


def check_layout(n: int, layout: str, spacing: float, pitch: float | None = None,
                 area: float | None = None) -> None:
    """Raise :class:`CrowdError` before any work when the layout cannot be made."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise CrowdError(f"the crowd needs at least 1 character, got n={n!r}")
    if layout not in LAYOUTS:
        raise CrowdError(f"unknown layout {layout!r}: expected {', '.join(LAYOUTS)}")
    if not spacing >= MIN_DISTANCE:
        raise CrowdError(f"spacing {spacing:g} m is too small: characters must stay at least "
                         f"{MIN_DISTANCE:g} m apart, give --spacing ≥ {MIN_DISTANCE:g}")
    if area is not None:
        if not area > 0:
            raise CrowdError(f"area must be a positive side length in metres, got {area}")
        pitch = pitch or spacing
        fits = _capacity(layout, pitch, area)
        if fits < n:
            raise CrowdError(f"spacing too small for {n} characters in {area:g} m × {area:g} m: "
                             f"a {layout} layout {pitch:g} m apart holds {fits}; lower -n, "
                             "--spacing, or widen --area")


def _capacity(layout: str, pitch: float, area: float) -> int:
    if layout == "circle":  # chord between neighbours on a ring of diameter ``area``
        return 1 if pitch >= area else max(1, int(math.pi / math.asin(pitch / area) + 1e-9))
    per_side = int(math.floor(area / pitch + 1e-9)) + 1
    return per_side ** 2 if layout == "grid" else int(0.5 * per_side ** 2)


def place(n: int, layout: str = "grid", spacing: float = 1.5, seed: int = 0,
          pitch: float | None = None, area: float | None = None) -> list[Placement]:
    """``n`` placements, centred on the origin.

    Args:
        layout: ``grid`` (rows of lanes along +Z, ``pitch`` apart both ways), ``random``
            (starts drawn at least ``pitch`` apart in a square, headings within ±5° of +Z) or
            ``circle`` (on a ring ``pitch`` apart, heading along the ring).
        spacing: least distance between two characters (m).
        pitch: distance between neighbouring starts (default ``spacing``).
        area: side of the square (m) the starts must fit in (default: as large as needed).
    """
    pitch = max(pitch or spacing, spacing)
    check_layout(n, layout, spacing, pitch, area)
    if layout == "grid":
        cols = math.ceil(math.sqrt(n))
        if area is not None:
            cols = max(cols, math.ceil(n / (int(area / pitch + 1e-9) + 1)))
        rows = math.ceil(n / cols)
        return [Placement((k % cols - (cols - 1) / 2) * pitch,
                          (k // cols - (rows - 1) / 2) * pitch, 0.0) for k in range(n)]
    if layout == "circle":
        radius = ring_chord_radius(n, pitch)
        out = []
        for k in range(n):
            phi = 2 * math.pi * k / n
            out.append(Placement(radius * math.sin(phi), radius * math.cos(phi),
                                 phi + math.pi / 2))
        return out
    return _random(n, pitch, seed, area)


def ring_chord_radius(n: int, pitch: float) -> float:
    """Radius of a ring on which ``n`` evenly spaced points are ``pitch`` apart (0 for one)."""
    return pitch / (2.0 * math.sin(math.pi / n)) if n > 1 else 0.0


def _random(n: int, pitch: float, seed: int, area: float | None) -> list[Placement]:
    """Dart throwing: starts at least ``pitch`` apart in a square of side ``area``."""
    rng = np.random.default_rng([int(seed) & (2**63 - 1), 7919])
    side = area if area is not None else pitch * math.sqrt(2.0 * n)
    pts = np.zeros((0, 2))
    tries = 0
    while len(pts) < n:
        cand = rng.uniform(-side / 2, side / 2, size=(256, 2))
        for c in cand:
            if len(pts) == n:
                break
            if not len(pts) or np.min(np.hypot(*(pts - c).T)) >= pitch:
                pts = np.vstack([pts, c])
        tries += 1
        if tries > 200:
            raise CrowdError(f"spacing too small for {n} characters in {side:g} m × {side:g} m: "
                             f"could place only {len(pts)} at least {pitch:g} m apart; lower -n "
                             "or --spacing, or widen --area")
    heads = rng.uniform(-RANDOM_HEADING, RANDOM_HEADING, size=n)
    return [Placement(float(x), float(z), float(h)) for (x, z), h in zip(pts, heads,
                                                                        strict=True)]
