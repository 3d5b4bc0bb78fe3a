"""The paper's §3.2.1 sampling, batched over characters, bands and DOFs.

Every DOF ``d`` in band ``k`` is drawn at frame ``t`` from the conditional kernel density

    P(x_t | x_{t-1}, …, x_{t-N}, parents_t)

built from the data frames of the character's current phase, where ``x`` is the DOF's value
in band ``k`` and ``parents_t`` are up to ``P`` DOFs of the nearest ancestor joint (same band,
already drawn at ``t``), chosen as the ones most correlated with ``d``. The root's rotation
comes first, then the root's height and planar velocities (conditioned on it), then outward
along the hierarchy. DOFs whose parents are done form one *level*; a level is one batched
kernel evaluation over (characters × bands × DOFs), so the sequential loop is
``frames × levels``, not ``frames × DOFs``.

At the first frame only data frames at the start of that phase are used and no past values
(the paper's 1-D start density); frames 1..N-1 use the 1..N-1 past values available.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from .kde import draw_categorical, kernel_log_weights


@dataclass(frozen=True)
class Level:
    """DOFs drawn together: ``dofs`` ``(S,)`` and their conditioning ``parents`` ``(S, P)``
    (column indices into the DOF table, ``-1`` = unused slot)."""

    dofs: torch.Tensor
    parents: torch.Tensor


def conditioning_levels(dof_joints: np.ndarray, root_rotation: np.ndarray, parents: Sequence[int],
                        signal: np.ndarray, max_parents: int) -> list[Level]:
    """Which DOFs condition which, and in what order they are drawn.

    Args:
        dof_joints: ``(D,)`` joint of each DOF (root DOFs: 0).
        root_rotation: ``(D,)`` bool, the root's own rotation DOFs (drawn first).
        parents: skeleton parent of each joint.
        signal: ``(M, D)`` data used to rank candidate parents by absolute correlation.
        max_parents: at most this many parents per DOF.

    Returns:
        levels in drawing order.
    """
    D = len(dof_joints)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.nan_to_num(np.abs(np.corrcoef(signal, rowvar=False)))
    by_joint: dict[int, list[int]] = {}
    for d, j in enumerate(dof_joints):
        by_joint.setdefault(int(j), []).append(d)
    cond: list[list[int]] = []
    for d in range(D):
        j = int(dof_joints[d])
        if j == 0:
            cands = [] if root_rotation[d] else [c for c in by_joint[0] if root_rotation[c]]
        else:
            a = parents[j]
            while a >= 0 and a not in by_joint:
                a = parents[a]
            cands = by_joint.get(a, []) if a >= 0 else []
        cands = sorted(cands, key=lambda c: -corr[d, c])[:max_parents]
        cond.append(cands)
    level = np.full(D, -1)
    while (level < 0).any():
        for d in range(D):
            if level[d] < 0 and all(level[c] >= 0 for c in cond[d]):
                level[d] = 1 + max((level[c] for c in cond[d]), default=-1)
    out = []
    P = max(1, max_parents)
    for lv in range(level.max() + 1):
        dofs = np.flatnonzero(level == lv)
        par = -np.ones((len(dofs), P), dtype=np.int64)
        for s, d in enumerate(dofs):
            par[s, : len(cond[d])] = cond[d]
        out.append(Level(torch.as_tensor(dofs), torch.as_tensor(par)))
    return out


@dataclass(frozen=True)
class LevelTables:
    """Kernel tables of one level, one entry per phase (``G = K·S`` densities, ``M_p`` data
    frames in phase ``p``).

    Attributes:
        level: which DOFs and parents.
        scaled_t: per phase ``(G, F, M_p)`` features / bandwidth, transposed for the matrix
            product; features are ``[target, past_1..N, parents]``.
        bias: per phase ``(N+1, G, M_p)``: ``-½ Σ_f mask_f scaled_f²`` for ``n`` past values.
        target: per phase ``(G, M_p)`` target values (kernel centres of the drawn DOF).
        start_scaled_t, start_bias, start_target: the same restricted to the frames that begin
            a phase, with no past values (the start density of a take's first frame).
        target_bw: ``(G,)`` target bandwidth (kernel noise σ).
        inv_bw: ``(G, F)`` inverse bandwidth of each feature (0 = unused feature).
    """

    level: Level
    scaled_t: list[torch.Tensor]
    bias: list[torch.Tensor]
    target: list[torch.Tensor]
    start_scaled_t: list[torch.Tensor]
    start_bias: list[torch.Tensor]
    start_target: list[torch.Tensor]
    target_bw: torch.Tensor
    inv_bw: torch.Tensor


@dataclass(frozen=True)
class SamplerTables:
    """Everything the sampling loop needs, built from the analysed takes.

    Attributes:
        levels: per-level kernel tables.
        phase_labels: ``(Φ,)`` label of each phase slot.
        bands, order, num_dofs: sizes.
        dtype: dtype of the sampling.
    """

    levels: list[LevelTables]
    phase_labels: torch.Tensor
    bands: int
    order: int
    num_dofs: int
    dtype: torch.dtype


def build_tables(band_takes: Sequence[torch.Tensor], label_takes: Sequence[np.ndarray],
                 levels: list[Level], order: int, sigma: torch.Tensor,
                 phase_labels: Sequence[int], dtype: torch.dtype = torch.float32
                 ) -> SamplerTables:
    """Kernel tables from band-split takes.

    Args:
        band_takes: per take ``(K, T_i, D)`` band values.
        label_takes: per take ``(T_i,)`` phase labels.
        levels: from :func:`conditioning_levels`.
        order: ``N``, past values per DOF.
        sigma: ``(K, D)`` kernel σ of every DOF in every band.
        phase_labels: labels to build tables for.
    """
    N = order
    K, _, D = band_takes[0].shape
    xs, pasts, labs, first = [], [], [], []
    for b, lab in zip(band_takes, label_takes, strict=True):
        T = b.shape[1]
        t = torch.arange(N, T)
        xs.append(b[:, t])  # (K, m, D)
        pasts.append(torch.stack([b[:, t - 1 - n] for n in range(N)], dim=2))  # (K, m, N, D)
        lab = torch.as_tensor(lab)
        labs.append(lab[t])
        first.append(lab[t] != lab[t - 1])
    X = torch.cat(xs, 1)
    Pst = torch.cat(pasts, 1)
    phase = torch.cat(labs)
    is_start = torch.cat(first)
    groups = [torch.nonzero(phase == p).flatten() for p in phase_labels]
    if any(len(g) == 0 for g in groups):
        missing = [int(p) for p, g in zip(phase_labels, groups, strict=True) if len(g) == 0]
        raise ValueError(f"phases {missing} have no frames after the first {N} of a take")
    tables = []
    for lv in levels:
        dofs, par = lv.dofs, lv.parents
        S, P = par.shape
        pidx = par.clamp(min=0)
        feats = torch.cat([X[:, :, dofs].unsqueeze(-1),
                           Pst[:, :, :, dofs].permute(0, 1, 3, 2),
                           X[:, :, pidx.flatten()].reshape(K, -1, S, P)], dim=-1)  # (K,M,S,F)
        feats = feats.permute(0, 2, 1, 3)  # (K, S, M, F)
        bw_t = sigma[:, dofs]  # (K, S)
        bw = torch.cat([bw_t.unsqueeze(-1).expand(K, S, 1 + N),
                        sigma[:, pidx.flatten()].reshape(K, S, P)], dim=-1)
        inv = torch.where((par >= 0).unsqueeze(0).expand(K, S, P),
                          1.0 / bw[..., 1 + N:], torch.zeros(()))
        inv = torch.cat([1.0 / bw[..., : 1 + N], inv], dim=-1)  # (K, S, F)
        inv[..., 0] = 0.0  # the target is never a conditioning feature
        F = inv.shape[-1]
        G = K * S
        masks = past_masks(N, F)
        cols: list[list[torch.Tensor]] = [[], [], [], [], [], []]
        for g in groups:
            f = feats[:, :, g].reshape(G, len(g), F)
            sc = f * inv.reshape(G, 1, F)
            b = torch.stack([-0.5 * (sc**2 * m).sum(-1) for m in masks])  # (N+1, G, M_p)
            s0 = is_start[g] if bool(is_start[g].any()) else torch.ones(len(g), dtype=torch.bool)
            sc_t = sc.transpose(1, 2)
            for out, x in zip(cols, (sc_t, b, f[..., 0], sc_t[..., s0], b[0][..., s0],
                                     f[..., 0][..., s0]), strict=True):
                out.append(x.contiguous().to(dtype))
        tables.append(LevelTables(lv, *cols, bw_t.reshape(G).to(dtype),
                                  inv.reshape(G, F).to(dtype)))
    return SamplerTables(tables, torch.as_tensor(list(phase_labels)), K, N, D, dtype)


def past_masks(order: int, num_features: int) -> list[torch.Tensor]:
    """Feature masks ``(F,)`` for ``n = 0..N`` past values available (target never, parents
    always)."""
    out = []
    for n in range(order + 1):
        m = torch.ones(num_features, dtype=torch.float64)
        m[0] = 0.0
        m[1 + n: 1 + order] = 0.0
        out.append(m)
    return out


def sample_bands(tables: SamplerTables, phases: torch.Tensor, generator: torch.Generator,
                 progress: bool = False) -> torch.Tensor:
    """Draw band values for every character, frame, band and DOF.

    Args:
        tables: from :func:`build_tables`.
        phases: ``(B, T)`` phase label of every frame of every character.
        generator: source of all randomness.
        progress: show a progress bar over frames.

    Returns:
        ``(B, K, T, D)`` sampled band values (sum over ``K`` for the DOF table).
    """
    B, T = phases.shape
    K, N, D = tables.bands, tables.order, tables.num_dofs
    dtype = tables.dtype
    slot = {int(lab): i for i, lab in enumerate(tables.phase_labels)}
    try:
        ph = torch.as_tensor([[slot[int(p)] for p in row] for row in phases.tolist()])
    except KeyError as e:
        raise ValueError(f"phase {e.args[0]} has no data in this model") from None
    hist = torch.zeros(T, B, K, D, dtype=dtype)
    masks = [m.to(dtype) for m in past_masks(N, tables.levels[0].inv_bw.shape[-1])]
    for t in tqdm(range(T), desc="sampling", unit="frame", disable=not progress, leave=False):
        n_av = min(t, N)
        cur = hist[t]  # (B, K, D)
        past = hist[max(0, t - N): t].flip(0)  # (n_av, B, K, D), most recent first
        groups = [(p, torch.nonzero(ph[:, t] == p).flatten()) for p in torch.unique(ph[:, t])]
        for lt in tables.levels:
            dofs, par = lt.level.dofs, lt.level.parents
            S, P = par.shape
            G = K * S
            pv = torch.zeros(B, K, S, N, dtype=dtype)
            if n_av:
                pv[..., :n_av] = past[:, :, :, dofs].permute(1, 2, 3, 0)
            parv = cur[:, :, par.clamp(min=0).flatten()].reshape(B, K, S, P)
            q = torch.cat([torch.zeros(B, K, S, 1, dtype=dtype), pv, parv], dim=-1)
            q = (q.reshape(B, G, -1) * lt.inv_bw * masks[n_av]).transpose(0, 1)  # (G, B, F)
            for p, bsel in groups:
                if t == 0:
                    data, bias, target = lt.start_scaled_t[p], lt.start_bias[p], lt.start_target[p]
                else:
                    data, bias, target = lt.scaled_t[p], lt.bias[p][n_av], lt.target[p]
                log_w = kernel_log_weights(q[:, bsel], data, bias)
                idx = draw_categorical(log_w, generator)  # (G, b)
                centre = torch.gather(target, 1, idx)
                noise = torch.randn(centre.shape, generator=generator, dtype=dtype)
                val = (centre + noise * lt.target_bw[:, None]).T.reshape(-1, K, S)
                cur[bsel.unsqueeze(-1).unsqueeze(-1), torch.arange(K).view(1, K, 1),
                    dofs.view(1, 1, S)] = val
    return hist.permute(1, 2, 0, 3).contiguous()
