"""One foot plan per character, placed in the scene.

A plan of the style (``straight``, ``circle``, ``in-place``) starts near the origin heading +Z;
each character's is drawn with its own seed and moved to its :class:`Placement` with
:meth:`FootPlan.shifted`. A ``circle`` plan in a ``circle`` layout is a procession: every
character walks the same ring (its radius grown to hold the crowd), a share of it apart.
``timeline`` has no plan before synthesis: each take keeps its own footfalls and the finished
take is placed rigidly (:func:`torchtexture.crowd.transform.moved`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..style.plan import FootPlan
from .layout import CrowdError, Placement, ring_chord_radius

PLAN_KINDS = ("straight", "circle", "in-place", "timeline")


def check_plan_kind(kind: str) -> None:
    if kind not in PLAN_KINDS:
        raise CrowdError(f"unknown plan {kind!r}: expected {', '.join(PLAN_KINDS)}")


def plan_pitch(kind: str, layout: str, spacing: float, radius: float) -> float:
    """Distance between neighbouring starts: the spacing, plus a circle's diameter when every
    character walks a circle of its own."""
    if kind == "circle" and layout != "circle":
        return spacing + 2.0 * radius
    return spacing


def ring_radius(n: int, spacing: float, radius: float) -> float:
    """Radius of a procession ring holding ``n`` characters ``spacing`` apart."""
    return max(radius, ring_chord_radius(n, spacing))


def step_seed(seed: int, index: int) -> int:
    """Seed of character ``index``'s step draws (as ``torchtexture sample`` uses)."""
    return int(seed) + int(index)


def character_plans(model, kind: str, placements: Sequence[Placement], seconds: float,
                    seed: int, layout: str = "grid", spacing: float = 1.5,
                    radius: float = 3.0, first_index: int = 0, **options
                    ) -> tuple[list[FootPlan], list[Placement]] | tuple[None, list[Placement]]:
    """Plans of characters ``first_index …`` and where they actually start.

    Returns:
        ``(plans, placements)``; ``plans`` is ``None`` for ``timeline``.
    """
    check_plan_kind(kind)
    if kind == "timeline":
        return None, list(placements)
    n_all = len(placements)
    procession = kind == "circle" and layout == "circle"
    if kind == "circle":
        options["radius"] = ring_radius(n_all, spacing, radius) if procession else radius
    plans, starts = [], []
    for k, pl in enumerate(placements):
        index = first_index + k
        base = model.plan(kind, seed=step_seed(seed, index), seconds=seconds, **options)
        if procession:
            plan = on_ring(base, 2.0 * math.pi * index / max(n_all, 1))
            x, z, h = plan.path[0] if plan.path is not None else (pl.x, pl.z, pl.heading)
            starts.append(Placement(float(x), float(z), float(h)))
        else:
            plan = base.shifted(pl.x, pl.z, pl.heading)
            starts.append(pl)
        plans.append(plan)
    return plans, starts


def on_ring(plan: FootPlan, angle: float) -> FootPlan:
    """A circle plan moved so that its circle is centred on the origin, turned by ``angle``."""
    cx, cz = circle_centre(plan)
    c, s = math.cos(angle), math.sin(angle)
    centre = np.array([c * cx + s * cz, -s * cx + c * cz])
    return plan.shifted(-float(centre[0]), -float(centre[1]), angle)


def circle_centre(plan: FootPlan) -> tuple[float, float]:
    """Least-squares centre of a plan's path (or its footfalls) ``(x, z)``."""
    pts = plan.path[:, :2] if plan.path is not None else np.array(
        [f.position for f in plan.footfalls])
    a = np.column_stack([2 * pts, np.ones(len(pts))])
    sol, *_ = np.linalg.lstsq(a, (pts ** 2).sum(axis=1), rcond=None)
    return float(sol[0]), float(sol[1])
