"""Placements, plans placed in the scene, rigid moves and the distance check (no synthesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from torchtexture.crowd.layout import CrowdError, check_layout, place
from torchtexture.crowd.plans import circle_centre, on_ring, plan_pitch
from torchtexture.crowd.spacing import free_lane_shift, offenders, pair_min_distances
from torchtexture.crowd.transform import moved


def _min_gap(pl) -> float:
    pts = np.array([[p.x, p.z] for p in pl])
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    d[np.eye(len(pts), dtype=bool)] = np.inf
    return float(d.min())


@pytest.mark.parametrize("layout", ["grid", "random", "circle"])
@pytest.mark.parametrize("n", [2, 7, 50])
def test_layouts_keep_spacing(layout: str, n: int) -> None:
    pl = place(n, layout, spacing=1.5, seed=3)
    assert len(pl) == n
    assert _min_gap(pl) >= 1.5 - 1e-9
    assert place(n, layout, spacing=1.5, seed=3) == pl  # seeded
    if layout == "circle":
        r = np.hypot([p.x for p in pl], [p.z for p in pl])
        np.testing.assert_allclose(r, r[0])


def test_random_layout_depends_on_seed() -> None:
    assert place(10, "random", seed=0) != place(10, "random", seed=1)


def test_layout_errors() -> None:
    with pytest.raises(CrowdError, match="at least 1"):
        check_layout(0, "grid", 1.5)
    with pytest.raises(CrowdError, match="unknown layout"):
        check_layout(3, "hex", 1.5)
    with pytest.raises(CrowdError, match="too small"):
        check_layout(3, "grid", 0.2)
    with pytest.raises(CrowdError, match="spacing too small for 50"):
        check_layout(50, "grid", 1.5, area=5.0)
    check_layout(9, "grid", 1.5, area=3.0)  # 3 × 3 at 0, 1.5, 3 m
    assert plan_pitch("circle", "grid", 1.5, 3.0) == 7.5
    assert plan_pitch("straight", "grid", 1.5, 3.0) == 1.5


def test_moved_is_a_rigid_transform(walk_35_01) -> None:
    m = walk_35_01.slice(1, 40)
    turn = 2.4
    q = moved(m, 3.0, -2.0, turn).positions()
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    np.testing.assert_allclose(q, m.positions() @ rot.T + [3.0, 0.0, -2.0], atol=1e-9)
    assert moved(m).channels.tolist() == m.channels.tolist()


def test_pair_distances_match_brute_force() -> None:
    rng = np.random.default_rng(0)
    tracks = rng.normal(size=(6, 50, 2)).cumsum(axis=1) * 0.1
    got = pair_min_distances(tracks, chunk_elems=40)  # several time chunks
    want = np.linalg.norm(tracks[:, None] - tracks[None], axis=-1).min(axis=-1)
    np.fill_diagonal(want, np.inf)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_offenders_and_free_lane() -> None:
    T = 20
    z = np.linspace(0, 10, T)
    lanes = [np.stack([np.full(T, x), z], axis=1) for x in (0.0, 1.5, 1.6, 3.0)]
    tracks = np.stack(lanes)
    dist = pair_min_distances(tracks)
    assert offenders(dist, 0.5) == [2]
    keep = np.array([True, True, False, True])
    dx = free_lane_shift(tracks, keep, 2, 1.5)
    tracks[2, :, 0] += dx
    assert pair_min_distances(tracks).min() >= 1.5 - 1e-9


def test_ring_plan_is_centred() -> None:
    from torchtexture.style.plan import Footfall, FootPlan

    # a plan whose footfalls lie on a circle of radius 4 centred on (4, 0)
    ffs = []
    for k in range(8):
        a = math.pi - k * 0.3
        pos = np.array([4 + 4 * math.cos(a), 4 * math.sin(a)])
        ffs.append(Footfall("left" if k % 2 else "right", 10 * k, 10 * k + 8, 10 * k + 12,
                            pos, 0.0))
    plan = FootPlan(tuple(ffs), 100, 30.0)
    np.testing.assert_allclose(circle_centre(plan), (4.0, 0.0), atol=1e-9)
    np.testing.assert_allclose(circle_centre(on_ring(plan, 1.0)), (0.0, 0.0), atol=1e-9)
