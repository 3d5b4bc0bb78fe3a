"""Batched kernel densities: normalisation, gradients, exact conditional draws."""

from __future__ import annotations

import numpy as np
import torch
from scipy import stats

from torchtexture.style.kde import GaussianKDE, draw_categorical, kde_log_density


def _two_d(seed: int = 0, m: int = 200) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(m, generator=g, dtype=torch.float64)
    y = x + 0.5 * torch.randn(m, generator=g, dtype=torch.float64)
    return torch.stack([x, y], dim=-1)[None]  # (1, M, 2)


def test_log_prob_integrates_to_one():
    kde = GaussianKDE.from_data(_two_d(), sigma_scale=0.2)
    grid = torch.linspace(-8, 8, 4001, dtype=torch.float64)
    pts = torch.stack([grid, torch.zeros_like(grid)], -1)[None]
    dims = torch.tensor([True, False])
    dens = kde.log_prob(pts, dims).exp()[0]
    integral = torch.trapezoid(dens, grid)
    assert abs(float(integral) - 1.0) < 1e-6


def test_log_prob_gradient_matches_finite_difference():
    kde = GaussianKDE.from_data(_two_d(), sigma_scale=0.3)
    x = torch.tensor([[[0.3, -0.2]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda v: kde.log_prob(v), (x,))


def test_conditional_draws_follow_the_kde_conditional():
    data = _two_d()
    kde = GaussianKDE(data, torch.tensor([[0.3, 0.25]], dtype=torch.float64))
    x0, n = 0.7, 4000
    cond = torch.zeros(1, n, 2, dtype=torch.float64)
    cond[..., 0] = x0
    g = torch.Generator().manual_seed(123)
    draws = kde.sample_conditional(cond, torch.tensor([True, False]), g)
    assert torch.all(draws[..., 0] == x0)  # conditioning values are kept
    y = draws[0, :, 1].numpy()
    xi, yi = data[0, :, 0].numpy(), data[0, :, 1].numpy()
    w = np.exp(-0.5 * ((x0 - xi) / 0.3) ** 2)
    w /= w.sum()

    def mixture_cdf(v):
        return (w[None, :] * stats.norm.cdf((np.asarray(v)[:, None] - yi[None]) / 0.25)).sum(1)

    assert stats.kstest(y, mixture_cdf).pvalue > 0.01
    # the test has power: the unconditional marginal of y is clearly rejected
    def marginal_cdf(v):
        return stats.norm.cdf((np.asarray(v)[:, None] - yi[None]) / 0.25).mean(1)

    assert stats.kstest(y, marginal_cdf).pvalue < 1e-6


def test_point_mask_restricts_draws():
    data = torch.tensor([[[0.0], [10.0], [20.0]]], dtype=torch.float64)
    kde = GaussianKDE(data, torch.tensor([[1e-3]], dtype=torch.float64))
    mask = torch.tensor([[[False, True, False]]]).expand(1, 50, 3)
    out = kde.sample_conditional(torch.zeros(1, 50, 1, dtype=torch.float64),
                                 torch.tensor([False]), torch.Generator().manual_seed(0), mask)
    assert torch.allclose(out, torch.full_like(out, 10.0), atol=0.01)


def test_draw_categorical_frequencies():
    p = torch.tensor([0.1, 0.6, 0.3], dtype=torch.float64)
    log_w = p.log().expand(20000, 3)
    idx = draw_categorical(log_w, torch.Generator().manual_seed(1))
    freq = torch.bincount(idx, minlength=3).double() / len(idx)
    assert torch.allclose(freq, p, atol=0.015)
    excluded = torch.tensor([[True, False, False]]).expand(5000, 3)
    idx = draw_categorical(torch.zeros(5000, 3), torch.Generator().manual_seed(2), excluded)
    assert not torch.any(idx == 0) and torch.any(idx == 1) and torch.any(idx == 2)


def test_kde_log_density_prefers_the_data():
    rng = np.random.default_rng(0)
    data = rng.normal(size=(500, 2))
    near = kde_log_density(np.zeros((1, 2)), data)
    far = kde_log_density(np.full((1, 2), 4.0), data)
    assert near[0] > far[0] + 5
