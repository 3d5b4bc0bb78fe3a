"""Refinement: the soft term's densities, the limb FK it pins through, and the loop itself."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from torchtexture import StyleModel
from torchtexture.analysis.floor import sole_tracks
from torchtexture.analysis.phases import find_feet, phase_progress
from torchtexture.motion.features import RootStart
from torchtexture.motion.limbs import Limbs, limb_kinematics, limb_points
from torchtexture.motion.soles import SoleError, SoleParams, flat_foot, sole
from torchtexture.physics import build_humanoid, check, mujoco_to_bvh, replay
from torchtexture.physics.replay import box_corners
from torchtexture.style.refine import RefineParams, _roughness, _slots
from torchtexture.style.window_density import _MIN_ROWS, WindowDensity

FAST = RefineParams()


@pytest.fixture(scope="module")
def model(cmu_path):
    from torchtexture import read_bvh

    return StyleModel().fit([read_bvh(cmu_path("35_01")), read_bvh(cmu_path("35_02"))])


@pytest.fixture(scope="module")
def refined(model):
    """Two characters × 3 s, refined on their own timelines."""
    return model.synthesize(2, seconds=3, seed=5, refine=True, refine_params=FAST)


def test_window_density_matches_a_brute_force_kde():
    """One DOF, one band, one phase: the log density of a window is the KDE's."""
    g = torch.Generator().manual_seed(1)
    band = torch.randn(1, 40, 2, dtype=torch.float64, generator=g)  # (K, T, D)
    lab = np.zeros(40, dtype=np.int64)
    sigma = torch.full((1, 2), 0.3, dtype=torch.float64)
    dens = WindowDensity.build([band], [lab], torch.tensor([1]), torch.tensor([[0]]), 2, sigma,
                               [0], None, dtype=torch.float64)
    query = torch.randn(1, 1, 12, 2, dtype=torch.float64, generator=g)
    lp = dens.log_prob(query, torch.zeros(1, 12, dtype=torch.int64))
    data = torch.stack([torch.cat([band[0, t - 2:t + 3, 1], band[0, t, :1]])
                        for t in range(2, 38)])  # (M, 6): window of DOF 1, parent DOF 0
    qs = torch.stack([torch.cat([query[0, 0, t - 2:t + 3, 1], query[0, 0, t, :1]])
                      for t in range(2, 10)])
    z = (qs.unsqueeze(1) - data.unsqueeze(0)) / 0.3
    ref = torch.logsumexp(-0.5 * (z**2).sum(-1), -1) - math.log(len(data)) \
        - 6 * math.log(0.3) - 3 * math.log(2 * math.pi)
    torch.testing.assert_close(lp[0], ref.mean())


def test_window_density_gradient_is_analytic_with_parents_progress_and_chunks():
    """The soft term's gradient, put back onto the table chunk by chunk in the forward pass,
    is the true one: two bands, a DOF conditioned on another, the phase progress, two phases,
    chunks of fewer rows than a phase has, some frames not scored."""
    g = torch.Generator().manual_seed(3)
    bands = torch.randn(2, 50, 3, dtype=torch.float64, generator=g)  # (K, T, D)
    labels = np.repeat([0, 1], 25)
    sigma = torch.full((2, 3), 0.4, dtype=torch.float64)
    dens = WindowDensity.build([bands], [labels], torch.tensor([1, 2]),
                               torch.tensor([[0, -1], [1, 0]]), 2, sigma, [0, 1], 0.3,
                               typical_durations={0: 25.0, 1: 25.0}, dtype=torch.float64)
    x = torch.randn(2, 2, 30, 3, dtype=torch.float64, generator=g, requires_grad=True)
    slot = torch.as_tensor(np.repeat([[0, 1], [1, 0]], 15, axis=1))
    progress = torch.rand(2, 30, dtype=torch.float64, generator=g)
    frames = torch.rand(2, 30, generator=g) < 0.7
    weight = torch.tensor([0.3, 1.7], dtype=torch.float64)

    def f(v):
        return dens.log_prob(v, slot, progress, frames, chunk_elements=64) * weight

    assert torch.autograd.gradcheck(f, (x,))


def test_window_density_of_a_character_does_not_depend_on_its_batch(model):
    """The soft term's value and gradient for one character are bit for bit the same alone
    and among others (a phase with a single scored frame included), and reading a table of
    only some columns gives what the full table gives."""
    prob = model.refine_problem()
    bands, phases = model.sample_tables(5, seconds=2, seed=2)
    progress = torch.as_tensor(np.stack([phase_progress(r) for r in phases.numpy()]))
    slot = _slots(phases, prob.phase_labels)
    frames = torch.rand(5, bands.shape[2], generator=torch.Generator().manual_seed(0)) < 0.3
    frames[3] = False
    frames[3, 20] = True  # one frame of character 3 is scored: a one-row product
    dens = prob.density_lower

    def grad(x, rows):
        x = x.float().clone().requires_grad_(True)
        lp = dens.log_prob(x, slot[rows], progress[rows].float(), frames[rows])
        lp.sum().backward()
        return lp.detach(), x.grad

    lp_all, g_all = grad(bands, slice(None))
    for b in (0, 3):
        lp_one, g_one = grad(bands[b:b + 1], slice(b, b + 1))
        assert torch.equal(lp_one[0], lp_all[b]) and torch.equal(g_one[0], g_all[b])
    # a batch whose phases fill several chunks of more than _MIN_ROWS rows each, against a
    # character alone in padded ones (40 characters put some rows past column 32 of a chunk,
    # where a sum over the first dimension had rounded them otherwise)
    big, big_ph = model.sample_tables(40, seconds=2, seed=7)
    big_prog = torch.as_tensor(np.stack([phase_progress(r) for r in big_ph.numpy()])).float()
    big_slot = _slots(big_ph, prob.phase_labels)

    def grad_big(rows):
        x = big[rows].float().clone().requires_grad_(True)
        lp = dens.log_prob(x, big_slot[rows], big_prog[rows])
        lp.sum().backward()
        return lp.detach(), x.grad

    counts = torch.bincount(big_slot[:, dens.window:-dens.window].flatten())
    assert int(counts.min()) > 2 * _MIN_ROWS  # every phase fills chunks of real rows
    lp_big, g_big = grad_big(slice(None))
    for b in range(len(big)):
        lp_one, g_one = grad_big(slice(b, b + 1))
        assert torch.equal(lp_one[0], lp_big[b]) and torch.equal(g_one[0], g_big[b])
    cols = torch.cat([prob.lower, torch.arange(1, 4)])
    sub = dens.on_columns(cols).log_prob(bands.float()[..., cols], slot, progress.float(), frames)
    assert torch.equal(sub, lp_all)
    with pytest.raises(ValueError, match="not in the table"):
        dens.on_columns(prob.lower)


def test_roughness_gradient_is_analytic():
    x = torch.randn(3, 9, 2, 4, dtype=torch.float64, requires_grad=True)
    ref = (x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]).pow(2).mean((1, 2, 3))
    torch.testing.assert_close(_roughness(x), ref)
    assert torch.autograd.gradcheck(_roughness, (x,))
    # column weights: the squares of column d weigh w[d], summed over columns
    w = torch.tensor([0.5, 0.0, 2.0, 1.0], dtype=torch.float64)
    d2 = (x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]).pow(2)
    torch.testing.assert_close(_roughness(x, w), (d2.mean((1, 2)) * w).sum(-1))
    assert torch.autograd.gradcheck(lambda x: _roughness(x, w), (x,))
    y = torch.randn(2, 7, 3, dtype=torch.float64, requires_grad=True)  # no inner dimension
    assert torch.autograd.gradcheck(lambda y: _roughness(y, w[:3]), (y,))


def test_limb_fk_matches_full_fk_with_start_and_root_correction(model):
    spec = model.spec_
    fd = find_feet(spec.skeleton)
    limbs = Limbs.of(spec, [fd["left"].tip, fd["right"].tip])
    table = model.sample_tables(1, seconds=1, seed=0)[0].sum(1)[0].double()  # (T, D)
    T = table.shape[0]
    off = np.stack([np.linspace(0, 0.1, T), np.linspace(0, -0.2, T), np.linspace(0, 0.3, T)], 1)
    start = (0.5, -1.0, 0.7)
    motion = spec.decode(table, 30.0, RootStart(start[0], start[1], math.degrees(start[2])),
                         root_offset=off)
    want = motion.positions()[:, list(limbs.joints)]
    got, _ = limb_kinematics(spec, limbs, table, 30.0, root_offset=torch.as_tensor(off),
                             start_pose=torch.tensor(start, dtype=torch.float64))
    np.testing.assert_allclose(got.numpy(), want, atol=1e-9)


def test_feet_pull_on_the_root_height_through_a_detached_path(model):
    """Refinement reads the root's path from a detached table (the path moves through the root
    offset only); the root's height must still answer to the feet. (It did not: the height was
    read from the detached table too, so the pelvis could not sink to reach a footfall, and
    the funky walk missed footfalls by up to 10 cm with its legs straight.)"""
    spec = model.spec_
    prob = model.refine_problem(FAST.window)
    joints, local = prob.geom.points()
    table = model.sample_tables(1, seconds=1, seed=0)[0].sum(1)[0].double()  # (T, D)
    x = table.clone().requires_grad_(True)
    pts = limb_points(spec, prob.geom.limbs, x, 30.0, joints, torch.as_tensor(local),
                      path_table=x.detach())  # (T, Q, 3)
    pts[..., 1].sum().backward()
    # in the order points() gives: the root, then the left and the right soles
    pos, rot = model.spec_.decode(table, 30.0).world()
    P = len(prob.geom.soles["left"].local)
    assert pts.shape[-2] == 1 + 2 * P
    for k, s in enumerate(("left", "right")):
        got = pts.detach()[:, 1 + P * k:1 + P * (k + 1)]
        np.testing.assert_allclose(got.numpy(), prob.geom.soles[s].world(pos, rot), atol=1e-6)
    h = spec.column("root.height")
    # every point (the root and each sole point) moves one for one with the root's height
    np.testing.assert_allclose(x.grad[:, h].numpy(), float(pts.shape[-2]), rtol=1e-9)
    path_cols = [spec.column(n) for n in ("root.forward_velocity", "root.side_velocity",
                                          "root.yaw_rate")]
    assert float(x.grad[:, path_cols].abs().max()) == 0.0  # the path stays detached


def test_top_corner_heights_are_read_off_the_sole_points(model):
    """Refinement runs no kinematics for the boxes' top corners: it reads their heights off
    the bottom corners (a rigid box turns its top offset as it turns the corners'
    differences). They and their gradients are those of the top corners' own kinematics, a
    foot turned over included; points that are not whole boxes are refused by name."""
    from dataclasses import replace as dc_replace

    from torchtexture.style.refine import FootGeometry, _boxes, _top_heights

    spec, geom = model.spec_, model.refine_problem(FAST.window).geom
    joints, local = geom.points()
    where = {j: k for k, j in enumerate(geom.limbs.joints)}
    tj = [where[int(j)] for s in ("left", "right") for j in geom.soles[s].joints]
    tl = torch.as_tensor(np.concatenate([geom.soles[s].top_local for s in ("left", "right")]))
    coef = torch.as_tensor(geom.top_coefficients())
    table = model.sample_tables(2, seconds=1, seed=0)[0].sum(1).double()  # (2, T, D)
    turned = table + 60.0 * torch.randn(table.shape, generator=torch.Generator().manual_seed(0),
                                        dtype=torch.float64)  # joints turned anywhere
    for tb in (table, turned):
        x1, x2 = tb.clone().requires_grad_(True), tb.clone().requires_grad_(True)
        pts = limb_points(spec, geom.limbs, x1, 30.0, joints, torch.as_tensor(local),
                          path_table=x1.detach())[..., 1:, :].unflatten(-2, (2, -1))
        got = _top_heights(pts, coef)  # (2, T, 2, P)
        want = limb_points(spec, geom.limbs, x2, 30.0, tj, tl,
                           path_table=x2.detach())[..., 1].unflatten(-1, (2, -1))
        np.testing.assert_allclose(got.detach().numpy(), want.detach().numpy(), atol=1e-12)
        w = torch.linspace(-1, 1, got.numel(), dtype=torch.float64).view(got.shape)
        (got * w).sum().backward()
        (want * w).sum().backward()
        np.testing.assert_allclose(x1.grad.numpy(), x2.grad.numpy(), atol=1e-12)
    assert bool((want < pts[..., 1]).any())  # some boxes turned over: tops under their soles
    # any box whose top corners are one offset above its bottom ones, turned anywhere: the
    # offset's parts along the corners' differences count too (a real foot's are ~0)
    gen = np.random.default_rng(0)
    bottom = gen.normal(size=(2, 4, 3)) * 0.05  # two skewed boxes of one foot
    top = bottom + gen.normal(size=(2, 1, 3)) * 0.03
    so = dc_replace(geom.soles["left"], joints=np.zeros(8, int),
                    local=bottom.reshape(8, 3), top_local=top.reshape(8, 3))
    coef = torch.as_tensor(np.stack([_boxes(so)] * 2))
    assert float(np.abs(_boxes(so)[:, :2]).min()) > 1e-3
    rot = torch.linalg.qr(torch.as_tensor(gen.normal(size=(50, 3, 3))))[0]
    rot = rot * torch.linalg.det(rot).sign().view(-1, 1, 1)  # rotations, no mirror
    world = lambda q: (rot @ torch.as_tensor(q).reshape(8, 3).T).transpose(1, 2)  # noqa: E731
    got = _top_heights(torch.stack([world(bottom)] * 2, 1), coef)  # (50, 2, 8)
    np.testing.assert_allclose(got[:, 0].numpy(), world(top)[..., 1].numpy(), atol=1e-12)
    left = geom.soles["left"]
    bent = left.top_local.copy()
    bent[0, 1] += 0.01  # one top corner off its box
    with pytest.raises(SoleError, match="left foot.*not boxes"):
        FootGeometry(geom.limbs, {**geom.soles, "left": dc_replace(left, top_local=bent)},
                     geom.flat)


def test_the_root_height_takes_short_steps(model):
    """``height_step`` scales the root height's steps in the main loop: 0 keeps it as sampled
    (the last pass never moves it), the default moves it less than full steps do."""
    h = model.spec_.column("root.height")

    def moved(step: float) -> float:
        syn = model.synthesize(1, seconds=2, seed=2, refine=True,
                               refine_params=replace(FAST, height_step=step))
        return float((syn.bands - syn.raw_bands)[..., h].abs().mean())

    full = moved(1.0)
    assert full > 0 and moved(0.0) < 1e-4 * full  # float32 refinement: raw to ~1e-7
    assert 0.05 * full < moved(FAST.height_step) < 0.8 * full


def test_sole_points_are_the_humanoids_foot_box_corners(walk_35_01):
    """The sole points are the bottom corners of the humanoid's foot boxes, and with the top
    corners they are all eight corners of every box: what refinement keeps above the floor
    is what the check's contacts measure."""
    take = walk_35_01.slice(1, 40)
    skel = take.skeleton
    hum = build_humanoid(skel)
    rep = replay(hum, take)
    rot, trans = skel.local_transforms(torch.as_tensor(take.channels))
    pos, wrot = skel.forward_kinematics(rot, trans)

    def world(joints, local):
        return (pos[:, joints] + (wrot[:, joints] @ torch.as_tensor(local)[..., None])
                [..., 0]).numpy()

    for side, foot in find_feet(skel).items():
        so = sole(skel, foot)
        pts = world(so.joints, so.local)
        top = world(so.joints, so.top_local)
        g = hum.foot_geoms[side]
        corners = mujoco_to_bvh(box_corners(rep.geom_xpos[:, g], rep.geom_xmat[:, g],
                                            hum.model.geom_size[g]))
        d = np.linalg.norm(pts[:, :, None] - corners[:, None], axis=-1).min(-1)
        assert d.max() < 1e-9
        both = np.concatenate([pts, top], axis=1)  # (T, 2P, 3)
        assert both.shape[1] == corners.shape[1]
        d = np.linalg.norm(corners[:, :, None] - both[:, None], axis=-1).min(-1)
        assert d.max() < 1e-9  # every corner of every box is one of them
        # in a real walk no foot turns over: every top corner is above the sole's
        assert (top[..., 1] > pts[..., 1]).all()


def test_feet_with_a_toe_box_on_one_side_only_are_refused_by_name():
    from synthetic import walker

    from torchtexture.motion.feet import Foot
    from torchtexture.motion.soles import SoleError
    from torchtexture.style.refine import check_soles

    skel = walker()
    j = {n: i for i, n in enumerate(skel.names)}
    left = Foot(j["LeftFoot"], j["LeftToeBase"], j["LeftToeBase_End"])
    right = Foot(j["RightFoot"], j["RightToeBase"], j["RightToeBase_End"])
    check_soles({"left": sole(skel, left), "right": sole(skel, right)})  # 8 and 8
    flat = Foot(right.ankle, right.ankle, right.toe)  # no toe joint: a heel box only
    assert len(sole(skel, flat).local) == 4
    with pytest.raises(SoleError, match="left foot has 8 sole points and the right 4"):
        check_soles({"left": sole(skel, left), "right": sole(skel, flat)})
    from torchtexture.style.refine import FootGeometry
    with pytest.raises(SoleError, match="the right 4"):  # refinement's feet are built so
        FootGeometry(None, {"left": sole(skel, left), "right": sole(skel, flat)}, {})


def test_floor_violations_guard_every_corner_and_weigh_the_heel_rise_as_a_pin():
    """A top corner under the floor (a foot turned over) is a floor violation as a sole point
    under it is; a heel short of the style's rise is a missed target (``heel_v``, weighed as
    a pin), a floor violation only where it is under the floor itself."""
    from torchtexture.style.refine import _floor_violations

    y = torch.zeros(1, 2, 2, 2, dtype=torch.float64)  # (b, T, feet, P): on the floor
    top = torch.full_like(y, 0.03)
    low, heel = torch.zeros_like(y), torch.zeros_like(y, dtype=torch.bool)
    floor = torch.zeros(1, dtype=torch.float64)
    fv, hv, below = _floor_violations(y, top, low, heel, floor)
    assert float(fv.abs().max()) == 0 and float(hv.abs().max()) == 0
    assert float(below.max()) == 0
    top[0, 1, 0, 1] = -0.012  # a top corner 12 mm under the floor
    y[0, 0, 1, 0] = -0.002  # a sole point 2 mm under
    low[0, 1, 1], heel[0, 1, 1] = 0.05, True  # a heel to rise 5 cm
    y[0, 1, 1, 0], y[0, 1, 1, 1] = 0.01, -0.003  # 4 cm short; 5.3 cm short and under
    fv, hv, below = _floor_violations(y, top, low, heel, floor)
    assert float(fv[0, 1, 0, 1, 1]) == pytest.approx(0.012)
    assert float(fv[0, 0, 1, 0, 0]) == pytest.approx(0.002)
    assert float(fv[0, 1, 1, 0, 0]) == 0.0  # short of the rise, not of the floor
    assert float(fv[0, 1, 1, 1, 0]) == pytest.approx(0.003)
    assert hv[0, 1, 1].tolist() == pytest.approx([0.04, 0.053])
    assert float(hv.sum()) == pytest.approx(0.093)  # nothing else is a heel
    assert float(below.max()) == pytest.approx(0.012)
    # a heel rise is no floor violation at all where the bound is not a heel's
    fv2, _, _ = _floor_violations(y, top, low, torch.zeros_like(heel), floor)
    assert float(fv2[0, 1, 1, 0, 0]) == pytest.approx(0.04)


def test_the_ball_is_the_toe_box_s_and_carries_a_foot_on_its_toes(model, refined):
    """The heel box ends ``arch`` above the ball, so a flat foot stands on its toe box (the
    heel box just clear of the floor) and while a refined foot is on its toes its lowest point
    is one of the pinned toe-box corners, not a heel-box corner sweeping forward as the heel
    turns about the toe joint."""
    skel = model.spec_.skeleton
    for foot in find_feet(skel, model.feet).values():
        part = np.asarray(sole(skel, foot).part)
        h = flat_foot(skel, foot).heights
        h0 = flat_foot(skel, foot, SoleParams(arch=0.0)).heights
        assert h[part == "toe"].max() < 1e-9 and 0.001 < h[part == "heel"].min() < 0.004
        assert h0[part == "heel"].max() < 1e-9  # without the arch the heel box is lowest
    on_toe, by_toe_box = 0, 0
    for m, plan in zip(refined.motions, refined.plans, strict=True):
        tracks = sole_tracks(m, model.feet)
        for f in plan.footfalls:
            lowest = np.argmin(tracks[f.foot][f.heel_off:f.end, :, 2], axis=1)
            part = np.asarray(sole(skel, find_feet(skel, model.feet)[f.foot]).part)
            on_toe += len(lowest)
            by_toe_box += int((part[lowest] == "toe").sum())
    assert on_toe > 20 and by_toe_box >= 0.95 * on_toe, (by_toe_box, on_toe)


def test_refinement_plants_the_feet(model, refined):
    res = refined.refinement
    for fits in res.footfalls:
        assert fits and max(f.max_mm for f in fits) < 10.0
        assert np.mean([f.mean_mm for f in fits]) < 2.0
    hum = build_humanoid(model.spec_.skeleton)
    for raw, ref, plan in zip(refined.raw, refined.motions, refined.plans, strict=True):
        a = check(raw, plan=plan.check_steps(), humanoid=hum)
        b = check(ref, plan=plan.check_steps(), humanoid=hum)
        assert b["skate_mm"] < 2.0 < a["skate_mm"] / 4
        assert b["penetrate_mm"] < 0.5 and b["max_penetration_mm"] < 5.0
        assert b["plan_error_mm"] < 3.0
    rows = [h for h in res.history if h["stage"] == "main"]
    assert rows[-1]["pin_max_mm"] < rows[0]["pin_max_mm"] / 10  # the loop did the work


def _root_accel(m) -> np.ndarray:
    p = m.positions()[:, 0, [0, 2]]
    return np.linalg.norm(np.diff(p, 2, axis=0), axis=-1) * m.fps ** 2


def test_refinement_keeps_the_pelvis_smooth(model, refined):
    """Feet are not reached by jerking the root: its horizontal acceleration stays near the
    bound the hard terms hold it to (raw samples and real takes: 5–14 m/s² at most) — and
    without the bound the same walker's root does jerk."""
    bound = FAST.root_accel
    for m in refined.motions:
        acc = _root_accel(m)
        assert np.percentile(acc, 99) < bound * 1.25 and acc.max() < bound * 2.0
    loose = model.synthesize(1, seconds=3, seed=5, refine=True,
                             refine_params=RefineParams(root_accel=1e9))
    assert _root_accel(loose.motions[0]).max() > bound * 2.0


def test_refinement_refuses_bad_offset_levels_and_steps(model):
    for levels in ((), (0, 4)):
        with pytest.raises(ValueError, match="offset_levels"):
            model.synthesize(1, seconds=1, refine=True,
                             refine_params=RefineParams(offset_levels=levels))
    for step in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="upper_step"):
            model.synthesize(1, seconds=1, refine=True,
                             refine_params=RefineParams(upper_step=step))
    for step in (-0.1, float("inf")):
        with pytest.raises(ValueError, match="height_step"):
            model.synthesize(1, seconds=1, refine=True,
                             refine_params=RefineParams(height_step=step))
    for lm in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="landing_min"):
            model.synthesize(1, seconds=1, refine=True,
                             refine_params=RefineParams(landing_min=lm))


def test_refinement_keeps_the_texture(model, refined):
    """The highest band of the free DOFs keeps its energy (not smoothed away, not noise)."""
    prob = model.refine_problem(FAST.window)
    up = prob.upper
    e_raw = refined.raw_bands[:, -1][..., up].var(dim=1).sum()
    e_ref = refined.bands[:, -1][..., up].var(dim=1).sum()
    assert 0.5 < float(e_ref / e_raw) < 1.5
    low = prob.lower
    e_raw = refined.raw_bands[:, -1][..., low].var(dim=1).sum()
    e_ref = refined.bands[:, -1][..., low].var(dim=1).sum()
    assert 0.3 < float(e_ref / e_raw) < 2.0


def test_the_last_pass_moves_the_upper_body_in_short_steps(model, refined):
    """``upper_step`` scales the upper body's steps in the last pass: 0 keeps it exactly as
    sampled (to float32 rounding), the default moves it less than full steps do."""
    up = model.refine_problem(FAST.window).upper

    def moved(step: float) -> float:
        syn = model.synthesize(1, seconds=2, seed=2, refine=True,
                               refine_params=replace(FAST, upper_step=step))
        return float((syn.bands - syn.raw_bands)[..., up].abs().mean())

    full = moved(1.0)
    assert moved(0.0) < 1e-4 * full  # float32 refinement: the raw values to ~1e-7
    assert 0.05 * full < moved(FAST.upper_step) < 0.7 * full


def test_a_converged_character_keeps_the_values_it_was_checked_on(model):
    """A character stops with the values whose feet were found within ``tolerance``, not
    those of the step after the check; the last pass then leaves its planted legs and root
    as they are, so every footfall of a converged character is within ``tolerance``."""
    syn = model.synthesize(6, seconds=4, seed=1, refine=True, refine_params=FAST)
    res = syn.refinement
    assert res.converged.all()
    worst = max(f.max_mm for ff in res.footfalls for f in ff)
    assert worst < 1e3 * FAST.tolerance + 1e-3, worst


def test_refinement_is_deterministic_and_per_character(model, refined):
    again = model.synthesize(2, seconds=3, seed=5, refine=True, refine_params=FAST)
    assert torch.equal(again.bands, refined.bands)
    alone = model.synthesize(1, seconds=3, seed=5, refine=True, refine_params=FAST,
                             first_index=1)
    assert torch.equal(alone.bands[0], refined.bands[1])  # bit for bit
    assert torch.equal(alone.root_offset[0], refined.root_offset[1])


def _unreachable_plan(model):
    plan = model.plan("straight", steps=6, seed=0)
    ff = list(plan.footfalls)
    f = ff[3]
    ff[3] = type(f)(f.foot, f.start, f.heel_off, f.end, f.position + np.array([0.0, 0.9]),
                    f.heading)  # 90 cm further than the step before allows
    return type(plan)(tuple(ff), plan.frames, plan.fps, plan.floor, plan.path, "bad")


def test_a_walker_short_of_its_feet_takes_the_extra_steps_and_no_more(model):
    """The main loop's schedule, then up to ``extra_iterations`` more for a character not yet
    within tolerance; ``capped`` (``--iterations``) cuts both."""
    bad = _unreachable_plan(model)
    p = RefineParams(iterations=40, extra_iterations=25, min_iterations=10, final_iterations=2)
    res = model.synthesize(1, plan=bad, refine=True, refine_params=p).refinement
    assert int(res.iterations[0]) == 65 and not res.converged[0]
    main = [h for h in res.history if h["stage"] == "main"]
    assert len(main) == 65 and main[-1]["hard_weight"] == main[39]["hard_weight"]
    # the extra steps stay at the schedule's last step size, which decayed to it
    assert [h["lr"] for h in main[39:]] == pytest.approx([p.lr_end] * 26)
    assert main[0]["lr"] == pytest.approx(p.lr) and main[20]["lr"] > p.lr_end * 1.1
    cut = model.synthesize(1, plan=bad, refine=True, refine_params=p.capped(30)).refinement
    assert int(cut.iterations[0]) == 30
    # at or above the schedule's length, --iterations keeps the schedule and cuts the extras
    assert p.capped(50) == replace(p, extra_iterations=10) and p.capped(None) is p
    for name, v in (("extra_iterations", -1), ("extra_iterations", 1.5),
                    ("extra_iterations", True), ("iterations", 0)):
        with pytest.raises(ValueError, match=name):
            model.synthesize(1, seconds=1, refine=True,
                             refine_params=RefineParams(**{name: v}))


def test_refinement_reports_what_it_cannot_reach(model):
    bad = _unreachable_plan(model)
    short = FAST.capped(500)  # out of reach: the extra steps would all run, to no avail
    with pytest.warns(UserWarning, match="missed their targets"):
        model.sample(1, plan=bad, refine=True, refine_params=short)
    syn = model.synthesize(1, plan=bad, refine=True, refine_params=short)
    missed = syn.refinement.missed()[0]
    assert any(m.index == 3 for m in missed) and "missed" in syn.refinement.summary()


def test_phase_slots_map_labels():
    labels = torch.tensor([0, 2, 3])
    np.testing.assert_array_equal(_slots(torch.tensor([[3, 0, 2]]), labels).numpy(), [[2, 0, 1]])


def test_the_heel_rises_in_the_toe_part_as_in_the_style(model):
    """On the last frames of a footfall's toe part the back of the heel stands at least as
    high as the style's does that long before toe off, so the contact detector reads the foot
    on its toe where the plan has it (straight plans: 72 % / 55 % of the planned toe frames
    read as toe without this; flat-footed in place: 8 % / 1 %)."""
    from torchtexture.analysis.phases import LEFT_TOE, RIGHT_TOE, detect_contacts
    from torchtexture.style.refine import plan_targets

    g = model.gait_
    assert len(g.heel_rise) >= 3 and min(g.heel_rise) > 0.03  # CMU 35: 5-10 cm
    plan = model.plan("in-place", steps=8, seed=2)
    prob = model.refine_problem(FAST.window)
    tg = plan_targets([plan], prob.geom, FAST, torch.float64, g)
    f = next(f for f in plan.footfalls if f.heel_off < f.end - 1)
    i = ("left", "right").index(f.foot)
    back = prob.geom.soles[f.foot].heel_back
    low = tg.low[0, f.end - 1, i].numpy()
    want = g.heel_floor(np.array([1.0]) / plan.fps, np.array([f.end - f.heel_off]) / plan.fps)
    assert low[back] == pytest.approx(plan.floor + float(want[0]))
    assert 0.03 < float(want[0]) <= g.heel_rise[0]
    assert (low[~back] == plan.floor).all()
    # that least height is the heel rise's (weighed as a pin), and only on toe frames
    assert tg.heel[0, f.end - 1, i].numpy().tolist() == back.tolist()
    toe_frames = np.zeros(plan.frames, bool)
    for ff in plan.footfalls:
        if ff.foot == f.foot:
            toe_frames[ff.heel_off:ff.end] = True
    assert not tg.heel[0, ~toe_frames, i].any()
    assert tg.heel[0, toe_frames, i].any(-1).sum() > 0
    syn = model.synthesize(2, plan=[plan, plan], refine=True, seed=3, refine_params=FAST)
    toe = np.isin(plan.labels(), (LEFT_TOE, RIGHT_TOE))
    assert toe.sum() == 24  # so one frame read otherwise is 4 % of them
    for m in syn.motions:
        lab = detect_contacts(m).labels
        # at most 3 frames otherwise: a walker reads 21–24 of 24 (seeds 3–6 at 42ba8ed:
        # 0.875–1.0), one frame either way with any change of rounding
        assert (lab[toe] == plan.labels()[toe]).mean() > 0.85


def test_a_timeline_walk_reads_back_in_its_plans_phases(refined):
    """The contact detector reads a walk refined on its own timeline in the phases its plan
    implies: the plan rolls each foot onto its toe where the back of the sample's heel has
    risen 5 cm (``plan.HEEL_LIFT``), about as far as the detector's heel point, the ankle, must
    rise to read as lifted (with a 1-cm lift, 2 of 3 frames agreed)."""
    from torchtexture.analysis.phases import detect_contacts

    for m, plan in zip(refined.motions, refined.plans, strict=True):
        assert (detect_contacts(m).labels == plan.labels()).mean() > 0.9


def test_landing_tethers_follow_the_styles_own_approach(model):
    """The gait measures how far the style's feet are from where they land (lift off) k frames
    before (after) — growing with k, walking speed in between — and the refinement's landing
    tethers use exactly those distances (the fixed speed only without them)."""
    from torchtexture.style.refine import LANDING_SPEED, _reach, plan_targets

    g = model.gait_
    assert len(g.landing_reach) == len(g.liftoff_reach) == 5 and g.fps == model.fps
    assert np.all(np.diff(g.landing_reach) > 0) and np.all(np.diff(g.liftoff_reach) > 0)
    assert 0.1 < g.landing_reach[-1] * model.fps / 5 < 2 * g.speed
    assert g.reach(2 / model.fps) == pytest.approx(g.landing_reach[1])
    assert g.reach(2.5 / model.fps, lift=True) == pytest.approx(
        0.5 * (g.liftoff_reach[1] + g.liftoff_reach[2]))
    assert g.reach(6 / model.fps) is None
    beyond = g.reach(7 / model.fps, beyond_speed=0.4)
    assert beyond == pytest.approx(g.landing_reach[-1] + 0.4 * 2 / model.fps)
    prm = RefineParams()
    assert _reach(g, prm, 7 / model.fps, False) == pytest.approx(beyond)
    assert _reach(None, prm, 0.1, False) == pytest.approx(LANDING_SPEED * 0.1)
    fixed = RefineParams(landing_speed=0.3)
    assert _reach(g, fixed, 0.1, False) == pytest.approx(0.03)
    plan = model.plan("straight", steps=6, seed=0)
    tg = plan_targets([plan], model.refine_problem().geom, prm, swing=g)
    f = plan.footfalls[2]
    side = ("left", "right").index(f.foot)
    for k in range(1, prm.landing_frames + 1):
        assert float(tg.tether_radius[0, f.start - k, side]) == pytest.approx(
            g.landing_reach[k - 1], rel=1e-6)
        assert float(tg.tether_inner[0, f.start - k, side]) == pytest.approx(
            prm.landing_min * g.landing_reach[k - 1], rel=1e-6)
    # on the spot, a foot need not keep further from its footfall than half its swing
    spot = model.plan("in-place", steps=6, seed=0)
    tg = plan_targets([spot], model.refine_problem().geom, prm, swing=g)
    own = [f for f in spot.footfalls if f.foot == spot.footfalls[2].foot]
    f, nxt = own[1], own[2]
    side = ("left", "right").index(f.foot)
    half = 0.5 * float(np.linalg.norm(np.subtract(nxt.position, f.position)))
    after = tg.tether_inner[0, f.end:f.end + prm.landing_frames, side]
    assert 0 < float(after.max()) <= half + 1e-6
    assert float(after.max()) < prm.landing_min * g.liftoff_reach[prm.landing_frames - 1]


def test_refined_feet_come_in_to_land_as_the_styles_do(model, refined):
    """Three and four frames before a planned strike a refined foot is no further from where
    it lands than the takes' feet are, and not much nearer: at least ``landing_min`` of that
    (held only as an upper bound, it crept in at 0.36–0.5 of it)."""
    g, prm = model.gait_, FAST
    ratios = []
    for m, plan in zip(refined.motions, refined.plans, strict=True):
        tracks = sole_tracks(m, model.feet)
        for f in plan.footfalls:
            if f.start < 5:
                continue
            pts = tracks[f.foot]
            first = int(np.argmin(pts[f.start, :, 2]))
            for k in (3, 4):
                gap = np.linalg.norm(pts[f.start - k, first, :2] - pts[f.start, first, :2])
                ratios.append(gap / g.landing_reach[k - 1])
    assert len(ratios) >= 8
    assert np.median(ratios) > prm.landing_min - 0.05, np.round(ratios, 2)
    assert np.median(ratios) < 1.1, np.round(ratios, 2)


def test_root_accel_y_holds_a_jumping_pelvis(walk_131_01):
    """The feet alone let a funky walker's pelvis jump up or down to reach them; by default
    (``root_accel_y`` 40 m/s²) its vertical acceleration stays under 40 m/s², or under the
    raw sample's own where that is higher."""
    model = StyleModel().fit(walk_131_01)
    assert RefineParams().root_accel_y == 40.0

    def excess(params: RefineParams) -> float:
        syn = model.synthesize(3, seconds=4, seed=1, refine=True, refine_params=params)

        def acc(m):
            return np.abs(np.diff(m.root_positions()[:, 1], 2)) * m.fps ** 2

        return max(float(np.max(acc(r) - np.maximum(40.0, acc(w))))
                   for w, r in zip(syn.raw, syn.motions, strict=True))

    free = excess(RefineParams(root_accel_y=None).capped(80))
    held = excess(RefineParams().capped(80))
    assert free > 10 and held < 2, (held, free)
    # a bound below the sample's own peaks keeps them (the allowance), and adds none
    syn = model.synthesize(3, seconds=4, seed=1, refine=True,
                           refine_params=RefineParams(root_accel_y=5.0).capped(80))
    for w, r in zip(syn.raw, syn.motions, strict=True):
        a_w = np.abs(np.diff(w.root_positions()[:, 1], 2)) * w.fps ** 2
        a_r = np.abs(np.diff(r.root_positions()[:, 1], 2)) * r.fps ** 2
        assert a_w.max() > 10 and a_r.max() > 0.6 * a_w.max(), (a_r.max(), a_w.max())
        assert np.all(a_r < np.maximum(5.0, a_w) + 2.0)
    with pytest.raises(ValueError, match="root_accel_y"):
        model.synthesize(1, seconds=1, refine=True, refine_params=RefineParams(root_accel_y=-1))
