"""Batched Gaussian kernel densities (paper §3.1.2, eq. 1).

A density is a sum of axis-aligned Gaussian kernels, one per data point, with one bandwidth
per feature. Everything is batched over ``G`` independent densities (bands × DOFs) and ``B``
query points (characters), in the style of ``torch.distributions``:

* :func:`kernel_log_weights` — log kernel weight of every data point for every query,
  computed as a batched matrix product on bandwidth-scaled features (no ``(G, B, M, F)``
  intermediate);
* :func:`draw_categorical` — one data point per query, with probability ∝ weight, by inverse
  CDF with a caller's generator;
* :class:`GaussianKDE` — joint log-density (and, through autograd, its gradient) and exact
  conditional sampling: weight every point by its kernel on the conditioning features, draw
  one, add its kernel noise on the target features. No binning.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch


def kernel_log_weights(query: torch.Tensor, data_t: torch.Tensor, bias: torch.Tensor
                       ) -> torch.Tensor:
    """``-½‖q − y‖²`` up to a per-query constant, for bandwidth-scaled features.

    One fused ``bias + query @ data_t`` (``torch.baddbmm``).

    Args:
        query: ``(G, B, F)`` query features divided by the bandwidth, zero where masked.
        data_t: ``(G, F, M)`` data features divided by the bandwidth, transposed.
        bias: ``(G, M)`` ``-½ Σ_f mask_f · data_f²`` for the same feature mask as ``query``.

    Returns:
        ``(G, B, M)`` log weights (the ``‖q‖²`` term, constant over ``M``, is left out).
    """
    return torch.baddbmm(bias.unsqueeze(-2), query, data_t)


def draw_categorical(log_w: torch.Tensor, generator: torch.Generator | None = None,
                     exclude: torch.Tensor | None = None, u: torch.Tensor | None = None
                     ) -> torch.Tensor:
    """One index per row with probability ∝ ``exp(log_w)``, by inverse CDF.

    Args:
        log_w: ``(..., M)`` finite log weights.
        generator: source of randomness.
        exclude: optional ``(..., M)`` bool, points that must never be drawn (every row needs
            one point that is not excluded).
        u: optional ``(...)`` uniform numbers in ``[0, 1)`` to use instead of drawing them.

    Returns:
        ``(...)`` int64 indices into ``M``.

    Weights below ``e^-80`` of a row's largest are raised to ``e^-80``: in float32 they vanish
    in the cumulative sum, so they are drawn only as rarely as before, and exp stays on its fast
    path (``exp`` of very negative numbers gives slow denormals on CPUs).
    """
    if exclude is not None:
        log_w = log_w.masked_fill(exclude, torch.finfo(log_w.dtype).min)
    rel = log_w - log_w.amax(dim=-1, keepdim=True)
    w = rel.clamp_(min=-80.0).exp_()  # unnormalised: the CDF is scaled instead
    if exclude is not None:
        w = w.masked_fill_(exclude, 0.0)
    cdf = torch.cumsum(w, dim=-1)
    if u is None:
        u = torch.rand(*log_w.shape[:-1], 1, generator=generator, dtype=cdf.dtype,
                       device=cdf.device)
    else:
        u = u.to(cdf.dtype).unsqueeze(-1).contiguous()
    idx = torch.searchsorted(cdf, u * cdf[..., -1:], right=True).squeeze(-1)
    return idx.clamp_(max=log_w.shape[-1] - 1)


@dataclass
class GaussianKDE:
    """``G`` kernel densities over ``F`` features with ``M`` points each.

    Attributes:
        data: ``(G, M, F)`` kernel centres.
        bandwidth: ``(G, F)`` kernel standard deviations (σ), all positive.
        valid: optional ``(G, M)`` bool; invalid points carry no kernel.
    """

    data: torch.Tensor
    bandwidth: torch.Tensor
    valid: torch.Tensor | None = None

    def __post_init__(self) -> None:
        if self.data.ndim != 3 or self.bandwidth.shape != (self.data.shape[0], self.data.shape[2]):
            raise ValueError(f"data must be (G, M, F) and bandwidth (G, F); got "
                             f"{tuple(self.data.shape)} and {tuple(self.bandwidth.shape)}")
        if not bool((self.bandwidth > 0).all()):
            raise ValueError("every bandwidth must be positive")

    @classmethod
    def from_data(cls, data: torch.Tensor, sigma_scale: float = 0.1,
                  valid: torch.Tensor | None = None, min_bandwidth: float = 1e-8) -> GaussianKDE:
        """Bandwidth = ``sigma_scale`` × the std of each feature (paper: about 1/10)."""
        if valid is None:
            std = data.std(dim=1)
        else:
            w = valid.to(data.dtype).unsqueeze(-1)
            n = w.sum(1).clamp(min=2)
            mean = (data * w).sum(1) / n
            std = (((data - mean.unsqueeze(1)) ** 2 * w).sum(1) / (n - 1)).sqrt()
        return cls(data, (sigma_scale * std).clamp(min=min_bandwidth), valid)

    def _log_mask(self) -> torch.Tensor:
        if self.valid is None:
            return torch.zeros(self.data.shape[:2], dtype=self.data.dtype, device=self.data.device)
        return torch.where(self.valid, 0.0, -math.inf).to(self.data.dtype)

    def log_prob(self, x: torch.Tensor, dims: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised log density of ``x`` ``(G, B, F)`` (or its marginal over ``dims``).

        Args:
            x: query points; entries outside ``dims`` are ignored.
            dims: optional ``(F,)`` bool mask of the features the density is over.

        Returns:
            ``(G, B)``; differentiable with respect to ``x``.
        """
        mask = torch.ones(self.data.shape[-1], dtype=torch.bool) if dims is None else dims
        m = mask.to(x.dtype)
        z = (x.unsqueeze(-2) - self.data.unsqueeze(-3)) / self.bandwidth[:, None, None, :]
        q = -0.5 * (z**2 * m).sum(-1) + self._log_mask().unsqueeze(-2)  # (G, B, M)
        n = (self.valid.sum(-1) if self.valid is not None else
             torch.full(self.data.shape[:1], self.data.shape[1]))
        log_norm = (torch.log(self.bandwidth) * m).sum(-1) + 0.5 * m.sum() * math.log(2 * math.pi)
        return torch.logsumexp(q, dim=-1) - torch.log(n.to(x.dtype)).unsqueeze(-1) \
            - log_norm.unsqueeze(-1)

    def sample_conditional(self, cond: torch.Tensor, cond_dims: torch.Tensor,
                           generator: torch.Generator | None = None,
                           point_mask: torch.Tensor | None = None) -> torch.Tensor:
        """Exact draw of the other features given ``cond_dims`` of ``cond``.

        Args:
            cond: ``(G, B, F)``; the entries in ``cond_dims`` are the conditioning values.
            cond_dims: ``(F,)`` bool.
            generator: source of randomness.
            point_mask: optional ``(G, B, M)`` bool restricting the points each query may use
                (e.g. the data of the current phase).

        Returns:
            ``(G, B, F)``: ``cond`` on ``cond_dims``, a draw elsewhere.
        """
        inv = 1.0 / self.bandwidth  # (G, F)
        m = cond_dims.to(self.data.dtype)
        y = self.data * inv.unsqueeze(1)
        q = cond * inv.unsqueeze(1) * m
        log_w = kernel_log_weights(q, y.transpose(1, 2), -0.5 * (y**2 * m).sum(-1))
        exclude = None if self.valid is None else ~self.valid.unsqueeze(-2).expand_as(log_w)
        if point_mask is not None:
            exclude = ~point_mask if exclude is None else exclude | ~point_mask
        idx = draw_categorical(log_w, generator, exclude)  # (G, B)
        centres = torch.gather(self.data, 1, idx.unsqueeze(-1).expand(-1, -1, self.data.shape[-1]))
        noise = torch.randn(centres.shape, generator=generator, dtype=centres.dtype)
        drawn = centres + noise * self.bandwidth.unsqueeze(1)
        return torch.where(cond_dims, cond, drawn)


def kde_log_density(points: np.ndarray, data: np.ndarray, bandwidth_factor: float | None = None
                    ) -> np.ndarray:
    """Log density of ``points`` ``(P, F)`` under a Gaussian KDE of ``data`` ``(M, F)``.

    The bandwidth is Scott's rule (``M^(-1/(F+4))`` × std) unless a factor is given.
    """
    M, F = data.shape
    factor = M ** (-1.0 / (F + 4)) if bandwidth_factor is None else bandwidth_factor
    kde = GaussianKDE.from_data(torch.as_tensor(data)[None], sigma_scale=factor)
    return kde.log_prob(torch.as_tensor(points, dtype=torch.float64)[None])[0].numpy()
