"""The soft term of refinement: kernel densities of every DOF's values over a time window.

For DOF ``d`` in band ``k`` at frame ``t`` the feature vector is

    [x_{t-W}, …, x_{t+W}, parents_t, (progress_t)]

— its own values ``W`` frames into the past **and the future** (the paper's window), the values
at ``t`` of the DOFs it is conditioned on when sampling, and how far ``t`` is through its
phase. Its density is a Gaussian kernel density over the data frames of the same phase, with
the sampler's bandwidths (``sigma_scale`` × each feature's std). The log-likelihood of a whole
take is the sum over DOFs, bands and frames; :meth:`WindowDensity.log_prob` evaluates it
exactly (every kernel of the phase, no nearest-neighbour cut), batched over characters ×
bands × DOFs, in cache-sized query chunks gathered straight from the table, whose kernel
weights give the value and the analytic gradient at once; the gradient goes back onto the
table in the same pass (only that, the size of the table, is kept for the backward pass), so
memory stays bounded whatever the number of characters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import torch
from torch.autograd.function import once_differentiable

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
        log_norm: ``(G,)`` log normaliser of one kernel, ``Σ log σ + F/2 log 2π``.
        column_scale: ``(K, N)`` 1 / bandwidth of every column of the table read (a window
            value and a parent value of a DOF have that DOF's bandwidth), so a query is
            whitened by scaling the table once, before its windows are gathered.
        progress_scale: 1 / bandwidth of the phase progress, the last feature (a 0-dim
            tensor), or ``None`` when the densities do not use the progress.
    """

    dofs: torch.Tensor
    parents: torch.Tensor
    window: int
    phase_labels: torch.Tensor
    data: list[torch.Tensor]
    half_sq: list[torch.Tensor]
    log_norm: torch.Tensor
    column_scale: torch.Tensor
    progress_scale: torch.Tensor | None

    @property
    def num_features(self) -> int:
        return self.data[0].shape[-1]

    @property
    def progress(self) -> bool:
        """Whether the last feature is the phase progress."""
        return self.progress_scale is not None

    @cached_property
    def data_aug(self) -> list[torch.Tensor]:
        """Per phase slot ``(G, F + 1, M_p)``: the data with ``½‖data‖²`` as a last feature,
        transposed, so that ``[q, −1] @ data_aug = q·y − ½‖y‖²`` is one product. Made once
        per density (not once per refinement step), and contiguous: a transposed view of
        ``M_p`` columns not a multiple of 16 takes the CPU's matrix product 1.5–3× longer."""
        return [torch.cat([d, h.unsqueeze(-1)], dim=-1).transpose(1, 2).contiguous()
                for d, h in zip(self.data, self.half_sq, strict=True)]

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
                   log_norm.reshape(G).to(dtype),
                   (1.0 / sigma.double().clamp(min=1e-12)).to(dtype),
                   None if progress_bandwidth is None else inv[0, 0, -1].to(dtype))

    def on_columns(self, columns: torch.Tensor) -> WindowDensity:
        """The same densities reading a table of only ``columns`` ``(C,)`` of the DOF table:
        its ``dofs`` and ``parents`` renumbered to positions in ``columns`` (every DOF and
        parent must be among them)."""
        cols = torch.as_tensor(columns, dtype=torch.int64)
        pos = torch.full((int(max(int(cols.max()), int(self.dofs.max()),
                                  int(self.parents.max()))) + 1,), -1, dtype=torch.int64)
        pos[cols] = torch.arange(len(cols))
        need = torch.cat([self.dofs, self.parents[self.parents >= 0]])
        if bool((pos[need] < 0).any()):
            missing = sorted(set(need[pos[need] < 0].tolist()))
            raise ValueError(f"columns {missing} of the densities are not in the table")
        parents = torch.where(self.parents >= 0, pos[self.parents.clamp(min=0)],
                              self.parents)
        return replace(self, dofs=pos[self.dofs], parents=parents,
                       column_scale=self.column_scale[:, cols])

    def log_prob(self, bands: torch.Tensor, phase_slot: torch.Tensor,
                 progress: torch.Tensor | None = None, frames: torch.Tensor | None = None,
                 chunk_elements: int = 2**20) -> torch.Tensor:
        """Mean log density per (band, DOF, frame), per character: ``(B,)``.

        Args:
            bands: ``(B, K, T, D)`` band values, the columns of the table the densities
                read (all DOF columns, or those given to :meth:`on_columns`).
            phase_slot: ``(B, T)`` index into ``phase_labels`` of every frame.
            progress: ``(B, T)`` phase progress (needed when the densities use it).
            frames: optional ``(B, T)`` bool, the frames to score (e.g. a random subset); only
                frames with a full window (``W ≤ t < T − W``) are ever scored.
            chunk_elements: about this many kernel weights are held at once (a chunk has at
                least :data:`_MIN_ROWS` query rows, so a phase with many kernels may hold
                more).

        Differentiable with respect to ``bands``. Same as :meth:`log_prob_frames` on
        ``bands.transpose(1, 2)``.
        """
        return self.log_prob_frames(bands.transpose(1, 2), phase_slot, progress, frames,
                                    chunk_elements)

    def log_prob_frames(self, x: torch.Tensor, phase_slot: torch.Tensor,
                        progress: torch.Tensor | None = None, frames: torch.Tensor | None = None,
                        chunk_elements: int = 2**20) -> torch.Tensor:
        """:meth:`log_prob` of frame-major band values ``x`` ``(B, T, K, C)`` → ``(B,)``.

        The scored frames are taken phase by phase, in cache-sized chunks whose windows are
        gathered from ``x``, scored and given their gradient in one pass
        (:class:`_WindowKernelSums`). A character's result does not depend on the others in
        the batch: every row of a kernel sum is computed as it would be alone (each product
        has at least :data:`_MIN_ROWS` rows, so the BLAS path is the same for any batch).
        """
        B, T, K, C = x.shape
        W = self.window
        if T < 2 * W + 1:
            return x.sum((1, 2, 3)) * 0.0
        G = self.data[0].shape[0]
        dt = self.column_scale.dtype
        t_all = torch.arange(T)
        ok = (t_all >= W) & (t_all < T - W)
        use = ok.expand(B, T) if frames is None else frames & ok
        # the rows (b·T + t) to score, phase by phase; within a phase by character and frame
        flat_slot = torch.where(use, phase_slot, torch.full_like(phase_slot, -1)).reshape(-1)
        order = torch.argsort(flat_slot * (B * T) + torch.arange(B * T), stable=True)
        n_skip = int((flat_slot < 0).sum())
        rows = order[n_skip:]
        Q = len(rows)
        if Q == 0:
            return x.sum((1, 2, 3)) * 0.0
        counts = torch.bincount(flat_slot[rows], minlength=len(self.data))
        xs = x.to(dt).reshape(B * T, K, C)
        pr = None
        if self.progress:
            pr = progress.reshape(B * T).index_select(0, rows).to(dt) * self.progress_scale
        sums = _WindowKernelSums.apply(xs, self, rows, counts.tolist(), pr, T, chunk_elements)
        # each scored row's normalisers: Σ_g log_norm_g + G log M_p for its phase p
        owner = torch.div(rows, T, rounding_mode="floor")
        per_phase = self.log_norm.sum() + G * torch.log(torch.as_tensor(
            [float(d.shape[1]) for d in self.data], dtype=dt))
        n_bp = torch.bincount(owner * len(self.data) + flat_slot[rows],
                              minlength=B * len(self.data)).view(B, -1).to(dt)
        count = n_bp.sum(1) * G
        # an elementwise sum, not ``n_bp @ per_phase``: a matrix-vector product's rounding
        # depends on how many rows it has, so a character's value would depend on its batch
        return (sums - (n_bp * per_phase).sum(1)) / count.clamp(min=1.0)


#: every kernel-sum product has at least this many query rows: below that, the CPU's matrix
#: products take other paths (one row: a matrix-vector product; a few: a naive loop) whose
#: rounding differs, and a character alone would not get what it gets in a batch
_MIN_ROWS = 48


class _WindowKernelSums(torch.autograd.Function):
    """Per character ``(B,)``: the sum over its scored rows and the ``G`` densities of
    ``log Σ_i exp(−½‖q − y_i‖²)``, the whitened queries ``q`` gathered from the table ``xs``
    ``(B·T, K, C)`` (each row's window of own values, its parents, its progress; whitened by
    ``column_scale`` as they are gathered).

    The queries are built chunk by chunk straight from the table, so no ``(G, Q, F)`` tensor
    of all queries exists: a chunk's windows, its kernel weights and its gradient stay in
    the CPU's cache. The weights give the value and the analytic gradient ``Σ_i p_i y_i − q``
    at once, and the gradient goes back onto the table's rows in the same pass; only that
    ``(B·T, K, C)`` gradient is kept. A row's windows lie within its own character, so the
    backward pass scales each character's rows by its incoming gradient."""

    @staticmethod
    def forward(ctx, xs: torch.Tensor, dens: WindowDensity, rows: torch.Tensor,
                counts: list[int], progress: torch.Tensor | None, T: int,
                chunk_elements: int) -> torch.Tensor:
        BT, K, C = xs.shape
        B = BT // T
        W = dens.window
        S, P = dens.parents.shape
        G, F = K * S, dens.num_features
        n_win = 2 * W + 1
        want = ctx.needs_input_grad[0]
        gx = torch.zeros_like(xs) if want else None
        out = xs.new_zeros(B)
        offs = torch.arange(-W, W + 1)
        d0 = int(dens.dofs[0])
        own_slice = torch.equal(dens.dofs, torch.arange(d0, d0 + S))
        par_cols = dens.parents.clamp(min=0).flatten()
        par_mask = (dens.parents >= 0).to(xs.dtype)  # (S, P)
        scale = dens.column_scale.to(xs.dtype)  # (K, C)
        start = 0
        for p, cnt in enumerate(counts):
            if cnt == 0:
                continue
            r_p = rows[start:start + cnt]
            # q·y − ½‖y‖² as one product: q gets a column of −1, the data their ½‖y‖²
            data, data_aug = dens.data[p], dens.data_aug[p]
            step = max(chunk_elements // (G * data.shape[1]), _MIN_ROWS)
            for c0 in range(0, cnt, step):
                rc = r_p[c0:c0 + step]
                n = len(rc)
                at = (rc.unsqueeze(1) + offs).reshape(-1)
                win = xs.index_select(0, at).view(n, n_win, K, C) * scale
                own = win.narrow(-1, d0, S) if own_slice else win.index_select(-1, dens.dofs)
                par = win[:, W].index_select(-1, par_cols).view(n, K, S, P) * par_mask
                # at least _MIN_ROWS rows (zero rows as padding): the same BLAS path for any
                # batch, so a character alone gets what it gets among others
                qa = xs.new_zeros(K, S, max(n, _MIN_ROWS), F + 1)
                qa[:, :, :n, :n_win] = own.permute(2, 3, 0, 1)
                qa[:, :, :n, n_win:n_win + P] = par.permute(1, 2, 0, 3)
                if progress is not None:
                    qa[:, :, :n, F - 1] = progress[start + c0:start + c0 + n]
                qa[..., F] = -1.0
                qa = qa.view(G, -1, F + 1)
                qc = qa[..., :F]
                w_pad = torch.bmm(qa, data_aug)  # (G, max(n, 48), M)
                # the weights of the n real rows only (a row's reductions over M are the
                # same whatever rows stand beside it; the padding's are never read)
                w = w_pad[:, :n]
                top = w.amax(dim=-1)
                # weights below e^-80 of the largest are raised to e^-80: exp stays off the
                # CPU's very slow denormal path; a sum changes by less than M·e^-80
                w.sub_(top.unsqueeze(-1)).clamp_(min=-80.0).exp_()
                total = w.sum(-1)
                qn = qc[:, :n]
                value = top + torch.log(total) - 0.5 * (qn * qn).sum(-1)  # (G, n)
                # summed over G as each row's own contiguous reduction: a sum over the first
                # dimension rounds a column by where it falls among the others
                out.index_add_(0, torch.div(rc, T, rounding_mode="floor"),
                               value.t().contiguous().sum(-1))
                if want:
                    # the padded product again: its BLAS path does not depend on the batch
                    gq = torch.bmm(w_pad, data)[:, :n] / total.unsqueeze(-1) - qn
                    gq = gq.reshape(K, S, n, F)
                    g_win = xs.new_zeros(n, n_win, K, C)
                    g_own = gq[..., :n_win].permute(2, 3, 0, 1)  # (n, 2W+1, K, S)
                    if own_slice:
                        g_win.narrow(-1, d0, S).copy_(g_own)
                    else:  # a DOF listed twice gets both gradients
                        g_win.index_add_(-1, dens.dofs, g_own)
                    g_par = (gq[..., n_win:n_win + P] * par_mask.unsqueeze(1)).permute(2, 0, 1, 3)
                    g_win[:, W].index_add_(-1, par_cols, g_par.reshape(n, K, S * P))
                    gx.index_add_(0, at, (g_win * scale).view(n * n_win, K, C))
            start += cnt
        ctx.save_for_backward(gx if want else xs.new_zeros(0))
        ctx.T = T
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad: torch.Tensor):
        (gx,) = ctx.saved_tensors
        BT, K, C = gx.shape
        g = (gx.view(-1, ctx.T, K, C) * grad.view(-1, 1, 1, 1)).view(BT, K, C)
        return g, None, None, None, None, None, None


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
