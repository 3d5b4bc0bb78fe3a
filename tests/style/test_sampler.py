"""Sampler internals: kernel conditionals, conditioning order, the full-kernel variant."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchtexture import StyleModel, StyleModelError
from torchtexture.analysis.phases import label_segments, mask_runs, phase_progress
from torchtexture.motion.features import ROOT_DERIVED
from torchtexture.style.sampler import kernel_conditionals


def test_kernel_conditional_matches_gaussian_regression():
    sigma = torch.tensor([[2.0, 1.0]], dtype=torch.float64)
    corr = torch.tensor([[[1.0, 0.8], [0.8, 1.0]]], dtype=torch.float64)
    w, beta, sd = kernel_conditionals(sigma, corr, torch.tensor([[True]]))
    assert beta.item() == pytest.approx(1.6)  # Σ_tc / Σ_cc = 2·1·0.8 / 1
    assert sd.item() == pytest.approx(1.2)  # sqrt(4 − 1.6²)
    assert w.item() == pytest.approx(1.0)  # 1 / σ_c


def test_inactive_features_do_not_condition():
    sigma = torch.tensor([[2.0, 1.0, 3.0]], dtype=torch.float64)
    corr = torch.tensor([[[1.0, 0.8, 0.5], [0.8, 1.0, 0.2], [0.5, 0.2, 1.0]]],
                        dtype=torch.float64)
    w, beta, sd = kernel_conditionals(sigma, corr, torch.tensor([[True, False]]))
    assert beta[0, 1] == 0 and torch.all(w[0, 1] == 0) and torch.all(w[0, :, 1] == 0)
    assert beta[0, 0].item() == pytest.approx(1.6)
    _, beta0, sd0 = kernel_conditionals(sigma, corr, torch.tensor([[False, False]]))
    assert torch.all(beta0 == 0) and sd0.item() == pytest.approx(2.0)


def test_phase_progress_runs_from_zero_to_one_in_each_phase():
    p = phase_progress(np.array([0, 0, 0, 0, 1, 1]))
    assert np.allclose(p, [0.125, 0.375, 0.625, 0.875, 0.25, 0.75])


@pytest.fixture(scope="module")
def model(walk_35_01):
    return StyleModel(bands=3).fit(walk_35_01)


def test_conditioning_goes_from_the_root_outwards(model):
    names = model.spec_.dof_names
    joints = model.spec_.dof_joints
    level_of = {}
    for lv, level in enumerate(model.levels_):
        for d in level.dofs.tolist():
            level_of[d] = lv
    # level 0: the root's own rotation; root height/velocities next, conditioned on it
    assert all(joints[d] == 0 and names[d] not in ROOT_DERIVED for d in model.levels_[0].dofs)
    skel = model.spec_.skeleton
    for level in model.levels_:
        for d, parents in zip(level.dofs.tolist(), level.parents.tolist(), strict=True):
            for p in parents:
                if p < 0:
                    continue
                assert level_of[p] < level_of[d]  # parents are drawn first
                if joints[d] != 0:  # and belong to an ancestor joint
                    assert int(joints[p]) in skel.chain(int(joints[d]))[:-1]
    # at most 8 dimensions per density: target + N past + parents + phase progress
    assert 1 + model.order + model.levels_[0].parents.shape[1] + 1 <= model.max_dims


def test_full_kernel_variant_samples_deterministically(walk_35_01):
    m = StyleModel(bands=3, kernel="full", shrinkage=1e-2).fit(walk_35_01)
    a = m.sample(2, frames=60, seed=4)
    b = m.sample(2, frames=60, seed=4)
    for x, y in zip(a, b, strict=True):
        assert np.isfinite(x.channels).all() and np.array_equal(x.channels, y.channels)
    root = a[0].root_positions()
    assert 0.8 < root[:, 1].mean() < 1.1


def test_paper_variant_without_progress(walk_35_01):
    m = StyleModel(bands=3, progress_bandwidth=None, band_reach=None).fit(walk_35_01)
    assert m.levels_[0].parents.shape[1] == 8 - 1 - m.order
    bands, _ = m.sample_tables(2, frames=40, seed=0)
    assert torch.isfinite(bands).all()


def test_sampler_replays_the_data_with_tiny_kernels():
    """Past values line up with the data's: with σ → 0 the draw continues the data exactly."""
    from torchtexture.style.sampler import Level, build_tables, sample_bands

    x = (torch.arange(200, dtype=torch.float64) ** 2 / 100).view(1, 200, 1)  # (K, T, D)
    labels = np.array([0] * 10 + [1] * 190)
    tables = build_tables([x], [labels], [Level(torch.tensor([0]), torch.tensor([[-1]]))],
                          order=2, sigma=torch.tensor([[1e-4]]), phase_labels=[0, 1],
                          dtype=torch.float64)
    out = sample_bands(tables, torch.ones(1, 30, dtype=torch.int64),
                       torch.Generator().manual_seed(0))
    # the only start frame of phase 1 is frame 10; from there the data is replayed
    assert torch.allclose(out[0, 0, :, 0], x[0, 10:40, 0], atol=1e-3)


def test_timeline_progress_and_no_repeated_phase():
    from torchtexture.style.phase_model import PhaseModel

    pm = PhaseModel.fit([np.array([0] * 5 + [1] * 10 + [0] * 7 + [1] * 9 + [0] * 3)])
    labels, prog = pm.timeline(3, 100, torch.Generator().manual_seed(0))
    for row, pr in zip(labels.numpy(), prog.numpy(), strict=True):
        segs = label_segments(row)
        for (a, _, _), (b, _, _) in zip(segs[:-1], segs[1:], strict=True):
            assert a != b
        for a, s, e in segs[:-1]:  # complete runs: observed lengths, progress spans (0, 1)
            assert e - s in pm.durations[pm.labels.index(a)]
            assert np.isclose(pr[s], 0.5 / (e - s)) and np.isclose(pr[e - 1], 1 - 0.5 / (e - s))
    # a phase never followed by another does not follow itself
    lone = PhaseModel.fit([np.array([0] * 4 + [1] * 6)])
    lab, _ = lone.timeline(2, 60, torch.Generator().manual_seed(1))
    assert all(len(set(r.tolist())) == 2 for r in lab)


def test_timeline_keeps_no_foot_down_longer_than_the_takes():
    """A Markov chain over phases lets the left foot stand through left flat ↔ both flat for
    ever; once it has stood the takes' longest left stance (10 frames here), it lifts: a
    sampled stance passes that by at most the segment that takes it there (4 frames)."""
    import dataclasses

    from torchtexture.analysis.phases import BOTH_FLAT, LEFT_FLAT, RIGHT_FLAT
    from torchtexture.style.phase_model import PhaseModel

    take = np.array([LEFT_FLAT] * 4 + [BOTH_FLAT] * 2 + [LEFT_FLAT] * 4 + [RIGHT_FLAT] * 5
                    + [LEFT_FLAT] * 4 + [RIGHT_FLAT] * 5 + [LEFT_FLAT] * 3)
    pm = PhaseModel.fit([take])
    assert pm.max_down == {"left": 10, "right": 5}

    def longest_left(model: PhaseModel) -> int:
        lab = model.timeline(20, 300, torch.Generator().manual_seed(3))[0].numpy()
        return max(b - a for row in lab for a, b in mask_runs(np.isin(row, (LEFT_FLAT,
                                                                             BOTH_FLAT))))

    assert 10 <= longest_left(pm) <= 14
    assert longest_left(dataclasses.replace(pm, max_down=None)) > 14
    assert PhaseModel.from_dict(pm.to_dict()).max_down == pm.max_down


def test_progress_of_runs_cut_by_the_take():
    p = phase_progress(np.array([0, 0, 1, 1, 1, 1, 0, 0]), typical={0: 4.0, 1: 4.0})
    assert np.allclose(p[:2], [0.625, 0.875])  # counted back from its end
    assert np.allclose(p[2:6], [0.125, 0.375, 0.625, 0.875])
    assert np.allclose(p[6:], [0.125, 0.375])  # counted forward from its start


def test_band_reach_takes_the_draws_jitter_out_of_the_low_bands(walk_131_01):
    """The same draws with and without ``band_reach``: the lowest bands lose the jitter the
    draws put above them (the funky walk's top band and its pelvis steps), the highest two
    are the draws as drawn, and the sample stays close to the unfiltered one."""
    from torchtexture.analysis.bands import band_energy, decompose

    drawn = StyleModel(band_reach=None).fit(walk_131_01)
    limited = StyleModel().fit(walk_131_01)
    assert limited.band_reach == 1
    a, _ = drawn.sample_tables(4, seconds=4, seed=1)
    b, _ = limited.sample_tables(4, seconds=4, seed=1)
    K = a.shape[1]
    assert torch.equal(a[:, K - 2:], b[:, K - 2:])
    top_a = np.mean([band_energy(decompose(t, K))[K - 1].sum() for t in a.sum(1).numpy()])
    top_b = np.mean([band_energy(decompose(t, K))[K - 1].sum() for t in b.sum(1).numpy()])
    assert top_b < 0.5 * top_a, (top_b, top_a)
    # root y: the largest change in a frame over the four characters
    step = [max(float(np.abs(np.diff(t[:, :, 0].sum(0))).max()) for t in x) for x in (a, b)]
    assert step[1] < 0.5 * step[0], step
    for bad in (0, -1, 1.5, True):
        with pytest.raises(StyleModelError, match="band_reach"):
            StyleModel(band_reach=bad).fit(walk_131_01)
