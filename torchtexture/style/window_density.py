"""The soft term of refinement: kernel densities of every DOF's values over a time window.

For DOF ``d`` in band ``k`` at frame ``t`` the feature vector is

    [x_{t-W}, …, x_{t+W}, parents_t, (progress_t)]

— its own values ``W`` frames into the past **and the future** (the paper's window), the values
at ``t`` of the DOFs it is conditioned on when sampling, and how far ``t`` is through its
phase. Its density is a Gaussian kernel density over the data frames of the same phase, with
the sampler's bandwidths (``sigma_scale`` × each feature's std). The log-likelihood of a whole
take is the sum over DOFs, bands and frames; :meth:`WindowDensity.log_prob` evaluates it
exactly (every kernel of the phase, no nearest-neighbour cut), batched over characters ×
bands × DOFs, in query chunks whose kernel weights are recomputed in the backward pass (with
the analytic gradient), so memory stays bounded whatever the number of characters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from ..analysis.phases import phase_progress


@dataclass(frozen=True)
class WindowDensity:
    """Kernel densities of ``G = K·S`` (band, DOF) pairs over ``F`` window features.

    Attributes:
        dofs: ``(S,)`` DOF columns the densities are of.
        parents: ``(S, P)`` conditioning DOF columns (``-1`` unused).
        window: ``W``, frames either side.
        phase_labels: ``(Φ,)`` phase label of each table slot.
        data: per phase slot ``(G, M_p, F)`` data features divided by the bandwidth.
        half_sq: per phase slot ``(G, M_p)`` ``½‖data‖²``.
        inv_sigma: ``(G, F)`` 1 / bandwidth (0 for unused parent slots).
        log_norm: ``(G,)`` log normaliser of one kernel, ``Σ log σ + F/2 log 2π``.
        progress: whether the last feature is the phase progress.
    """

    dofs: torch.Tensor
    parents: torch.Tensor
    window: int
    phase_labels: torch.Tensor
    data: list[torch.Tensor]
    half_sq: list[torch.Tensor]
    inv_sigma: torch.Tensor
    log_norm: torch.Tensor
    progress: bool

    @property
    def num_features(self) -> int:
        return self.inv_sigma.shape[-1]

    @classmethod
    def build(cls, band_takes: Sequence[torch.Tensor], label_takes: Sequence[np.ndarray],
              dofs: torch.Tensor, parents: torch.Tensor, window: int, sigma: torch.Tensor,
              phase_labels: Sequence[int], progress_bandwidth: float | None = None,
              typical_durations: dict[int, float] | None = None,
              dtype: torch.dtype = torch.float32) -> WindowDensity:
        """Densities from band-split takes ``[(K, T_i, D)]`` and their labels ``[(T_i,)]``.

        ``sigma`` ``(K, D)`` are the kernel widths of every DOF in every band (the sampler's).
        A take shorter than ``2W + 1`` frames contributes nothing.
        """
        W = int(window)
        if W < 0:
            raise ValueError(f"window must be ≥ 0, got {window}")
        K = band_takes[0].shape[0]
        S, P = parents.shape
        feats, labs = [], []
        for b, lab in zip(band_takes, label_takes, strict=True):
            if b.shape[1] < 2 * W + 1:
                continue
            prog = torch.as_tensor(phase_progress(np.asarray(lab), typical_durations))
            f = _features(b.unsqueeze(0).double(), dofs, parents, W,
                          prog.unsqueeze(0) if progress_bandwidth is not None else None)
            feats.append(f[0])  # (K, S, T', F)
            labs.append(torch.as_tensor(np.asarray(lab))[W: b.shape[1] - W])
        if not feats:
            raise ValueError(f"no take has the {2 * W + 1} frames a window of ±{W} needs")
        X = torch.cat(feats, dim=2)  # (K, S, M, F)
        lab = torch.cat(labs)
        sig = [sigma[:, dofs].double().unsqueeze(-1).expand(K, S, 2 * W + 1),
               sigma[:, parents.clamp(min=0).flatten()].double().reshape(K, S, P)]
        if progress_bandwidth is not None:
            sig.append(torch.full((K, S, 1), float(progress_bandwidth), dtype=torch.float64))
        sg = torch.cat(sig, -1)
        used = torch.cat([torch.ones(S, 2 * W + 1, dtype=torch.bool), parents >= 0] +
                         ([torch.ones(S, 1, dtype=torch.bool)] if progress_bandwidth
                          is not None else []), -1).expand(K, S, -1)
        inv = torch.where(used, 1.0 / sg.clamp(min=1e-12), torch.zeros_like(sg))
        log_norm = (torch.log(sg) * used).sum(-1) + 0.5 * used.sum(-1) * math.log(2 * math.pi)
        G, F = K * S, sg.shape[-1]
        Xw = (X * inv.unsqueeze(2)).reshape(G, -1, F)
        data, half = [], []
        for p in phase_labels:
            sel = torch.nonzero(lab == int(p)).flatten()
            if len(sel) == 0:
                raise ValueError(f"phase {int(p)} has no frames with a full ±{W} window")
            d = Xw[:, sel].contiguous()
            data.append(d.to(dtype))
            half.append((0.5 * (d**2).sum(-1)).to(dtype))
        return cls(dofs, parents, W, torch.as_tensor(list(phase_labels)), data, half,
                   inv.reshape(G, F).to(dtype), log_norm.reshape(G).to(dtype),
                   progress_bandwidth is not None)

    def log_prob(self, bands: torch.Tensor, phase_slot: torch.Tensor,
                 progress: torch.Tensor | None = None, frames: torch.Tensor | None = None,
                 chunk_elements: int = 2**24) -> torch.Tensor:
        """Mean log density per (band, DOF, frame), per character: ``(B,)``.

        Args:
            bands: ``(B, K, T, D)`` band values (all DOF columns).
            phase_slot: ``(B, T)`` index into ``phase_labels`` of every frame.
            progress: ``(B, T)`` phase progress (needed when the densities use it).
            frames: optional ``(B, T)`` bool, the frames to score (e.g. a random subset); only
                frames with a full window (``W ≤ t < T − W``) are ever scored.
            chunk_elements: at most this many kernel weights are held at once.

        Differentiable with respect to ``bands``.
        """
        B, K, T, _ = bands.shape
        W = self.window
        if T < 2 * W + 1:
            return bands.sum((1, 2, 3)) * 0.0
        G, F = self.inv_sigma.shape
        S, P = self.parents.shape
        dt = self.inv_sigma.dtype
        # rows (b, t) of the frames to score, and the DOF and parent values at every row
        own = bands.index_select(-1, self.dofs).permute(0, 2, 1, 3).reshape(B * T, K * S)
        par = bands.index_select(-1, self.parents.clamp(min=0).flatten()).permute(0, 2, 1, 3)
        par = (par.reshape(B, T, K, S, P) * (self.parents >= 0).to(bands.dtype)).reshape(
            B * T, K * S * P)
        prog = progress.reshape(B * T) if self.progress else None
        t_all = torch.arange(T)
        ok = (t_all >= W) & (t_all < T - W)
        use = ok.expand(B, T) if frames is None else frames & ok
        offs = torch.arange(-W, W + 1)
        total = torch.zeros(B, dtype=dt)
        count = torch.zeros(B, dtype=dt)
        for p in range(len(self.data)):
            rows = torch.nonzero(((phase_slot == p) & use).reshape(-1)).flatten()
            if len(rows) == 0:
                continue
            Q = len(rows)
            win = own.index_select(0, (rows.unsqueeze(1) + offs).reshape(-1))
            parts_f = [win.view(Q, 2 * W + 1, K * S).permute(2, 0, 1),
                       par.index_select(0, rows).view(Q, K * S, P).permute(1, 0, 2)]
            if prog is not None:
                parts_f.append(prog.index_select(0, rows).to(bands.dtype).view(1, Q, 1)
                               .expand(K * S, Q, 1))
            qp = torch.cat(parts_f, -1).to(dt) * self.inv_sigma.unsqueeze(1)  # (G, Q, F)
            owner = torch.div(rows, T, rounding_mode="floor")
            data, half = self.data[p], self.half_sq[p]
            step = max(1, chunk_elements // (G * data.shape[1]))
            # one character's frames at a time: a matrix product's rounding depends on how
            # many rows it has, and a character's result must not depend on its batch
            who, counts = torch.unique_consecutive(owner, return_counts=True)
            for b, q_b in zip(who.tolist(), qp.split(counts.tolist(), dim=1), strict=True):
                parts = [_LogSumKernels.apply(qc, data, half) for qc in q_b.split(step, dim=1)]
                lp = torch.cat(parts, dim=1) - self.log_norm.unsqueeze(1)  # (G, Q_b)
                total = total.index_add(0, torch.tensor([b]), lp.sum().view(1)
                                        - math.log(data.shape[1]) * lp.numel())
                count = count.index_add(0, torch.tensor([b]),
                                        torch.tensor([float(lp.numel())], dtype=dt))
        return total / count.clamp(min=1.0)


class _LogSumKernels(torch.autograd.Function):
    """``log Σ_i exp(−½‖q − y_i‖²)`` for whitened queries ``(G, Q, F)`` and data ``(G, M, F)``
    → ``(G, Q)``, with the analytic gradient ``Σ_i p_i y_i − q`` (``p`` the kernels'
    softmax). Only ``q`` is saved; the weights are recomputed in the backward pass, so memory
    is one chunk's ``(G, Q, M)`` at a time."""

    @staticmethod
    def forward(ctx, q: torch.Tensor, data: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(q, data, half)
        p, top, total = _softmax_weights(q, data, half)
        return top + torch.log(total) - 0.5 * (q * q).sum(-1)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        q, data, half = ctx.saved_tensors
        p, _, total = _softmax_weights(q, data, half)
        p.div_(total.unsqueeze(-1))
        g = torch.bmm(p, data) - q  # (G, Q, F)
        return g * grad.unsqueeze(-1), None, None


def _softmax_weights(q: torch.Tensor, data: torch.Tensor, half: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Unnormalised kernel weights ``(G, Q, M)`` relative to each row's largest, that largest
    log weight ``(G, Q)`` and the row sums ``(G, Q)``. Weights below ``e^-80`` of the largest
    are raised to ``e^-80``: exp stays off the CPU's very slow denormal path (as in the
    sampler's draws); a sum changes by less than ``M·e^-80``."""
    w = torch.baddbmm(-half.unsqueeze(1), q, data.transpose(1, 2))  # q·y − ½‖y‖²
    top = w.amax(dim=-1)
    w.sub_(top.unsqueeze(-1)).clamp_(min=-80.0).exp_()
    return w, top, w.sum(-1)


def _features(bands: torch.Tensor, dofs: torch.Tensor, parents: torch.Tensor, W: int,
              progress: torch.Tensor | None) -> torch.Tensor:
    """Window features ``(B, K, S, T − 2W, F)`` from bands ``(B, K, T, D)``."""
    B, K, T, _ = bands.shape
    S, P = parents.shape
    own = bands[..., dofs].unfold(2, 2 * W + 1, 1)  # (B, K, T', S, 2W+1)
    par = bands[:, :, W:T - W][..., parents.clamp(min=0).flatten()].reshape(B, K, T - 2 * W,
                                                                             S, P)
    par = par * (parents >= 0).to(bands.dtype)
    parts = [own, par]
    if progress is not None:
        pr = progress[:, W:T - W].to(bands.dtype).view(B, 1, T - 2 * W, 1, 1)
        parts.append(pr.expand(B, K, T - 2 * W, S, 1))
    return torch.cat(parts, -1).permute(0, 1, 3, 2, 4)
