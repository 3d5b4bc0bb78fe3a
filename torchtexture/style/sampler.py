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
(the paper's 1-D start density) — unless the timeline begins mid-phase (a plan's walker is
mid-stride at frame 0), when all of the phase's frames are (conditioned on the progress
when the densities use it);
frames 1..N-1 use the 1..N-1 past values available.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from tqdm.auto import tqdm

from ..analysis.phases import phase_progress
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
    """Kernel tables of one level (``G = K·S`` densities over ``F`` conditioning features,
    ``M_p`` data frames in phase ``p``), for each count ``n = 0..N`` of past values available.

    The conditioning features of a DOF are ``[past_1..N, parents, (progress)]``. Kernels have
    bandwidth matrix ``H = diag(σ) R diag(σ)``; ``R = I`` is the paper's axis-aligned kernel,
    ``R`` = the data's (shrunk) correlation is the full kernel. With ``H_cc = L Lᵀ`` on the
    conditioning block, weights are ``exp(-½‖L⁻¹(c − c_i)‖²)`` and each kernel's conditional
    is ``N(x_i + β·(c − c_i), s²)`` with ``β = H_tc H_cc⁻¹``, ``s² = H_tt − β H_ct``.

    Attributes:
        level: which DOFs and parents.
        whiten_t: ``(N+1, G, F, F)`` ``(L⁻¹)ᵀ`` with inactive features zeroed.
        beta: ``(N+1, G, F)``; sd: ``(N+1, G)`` conditional kernel σ.
        data_w: per phase ``(N+1, G, F, M_p)`` whitened data features, transposed.
        bias: per phase ``(N+1, G, M_p)`` ``-½‖L⁻¹ c_i‖²``.
        offset: per phase ``(N+1, G, M_p)`` ``x_i − β·c_i``.
        start_data_w, start_bias, start_offset: the ``n = 0`` tables restricted to the frames
            that begin a phase (the start density of a take's first frame).
    """

    level: Level
    whiten_t: torch.Tensor
    beta: torch.Tensor
    sd: torch.Tensor
    data_w: list[torch.Tensor]
    bias: list[torch.Tensor]
    offset: list[torch.Tensor]
    start_data_w: list[torch.Tensor]
    start_bias: list[torch.Tensor]
    start_offset: list[torch.Tensor]


@dataclass(frozen=True)
class SamplerTables:
    """Everything the sampling loop needs, built from the analysed takes.

    Attributes:
        levels: per-level kernel tables.
        phase_labels: ``(Φ,)`` label of each phase slot.
        bands, order, num_dofs: sizes.
        dtype: dtype of the sampling.
        progress: whether the last feature is the progress through the phase.
    """

    levels: list[LevelTables]
    phase_labels: torch.Tensor
    bands: int
    order: int
    num_dofs: int
    dtype: torch.dtype
    progress: bool = False


def kernel_conditionals(sigma: torch.Tensor, corr: torch.Tensor, active: torch.Tensor
                        ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Whitening and regression of the target on the active conditioning features.

    Args:
        sigma: ``(G, 1+F)`` kernel σ of ``[target, conditioning features]``.
        corr: ``(G, 1+F, 1+F)`` kernel correlation.
        active: ``(G, F)`` bool, conditioning features in use.

    Returns:
        ``whiten_t`` ``(G, F, F)``, ``beta`` ``(G, F)``, ``sd`` ``(G,)``.
    """
    act = torch.cat([torch.ones_like(active[:, :1]), active], dim=1).to(corr.dtype)
    keep = act.unsqueeze(-1) * act.unsqueeze(-2)
    eye = torch.eye(corr.shape[-1], dtype=corr.dtype)
    r = corr * keep + eye * (1 - act).unsqueeze(-1)  # inactive features: decoupled
    h = sigma.unsqueeze(-1) * r * sigma.unsqueeze(-2)
    h_cc, h_tc, h_tt = h[:, 1:, 1:], h[:, 0, 1:], h[:, 0, 0]
    chol = torch.linalg.cholesky(h_cc)
    eye_f = torch.eye(h_cc.shape[-1], dtype=h.dtype).expand_as(h_cc)
    w = torch.linalg.solve_triangular(chol, eye_f, upper=False)  # L⁻¹
    a = active.to(h.dtype)
    w = w * a.unsqueeze(-1) * a.unsqueeze(-2)
    beta = torch.linalg.solve(h_cc, h_tc.unsqueeze(-1)).squeeze(-1) * a
    var = (h_tt - (beta * h_tc).sum(-1)).clamp(min=1e-12 * h_tt)
    return w.transpose(-1, -2), beta, var.sqrt()


def build_tables(band_takes: Sequence[torch.Tensor], label_takes: Sequence[np.ndarray],
                 levels: list[Level], order: int, sigma: torch.Tensor,
                 phase_labels: Sequence[int], progress_bandwidth: float | None = None,
                 kernel: str = "diagonal", shrinkage: float = 1e-3,
                 typical_durations: dict[int, float] | None = None,
                 dtype: torch.dtype = torch.float32) -> SamplerTables:
    """Kernel tables from band-split takes.

    Args:
        band_takes: per take ``(K, T_i, D)`` band values.
        label_takes: per take ``(T_i,)`` phase labels.
        levels: from :func:`conditioning_levels`.
        order: ``N``, past values per DOF.
        sigma: ``(K, D)`` kernel σ of every DOF in every band.
        phase_labels: labels to build tables for.
        progress_bandwidth: if given, every density also conditions on how far the frame is
            through its phase (0..1), with this kernel σ.
        kernel: ``"diagonal"`` (the paper's axis-aligned kernels) or ``"full"`` (kernel
            correlations follow the data's, shrunk towards ``I`` by ``shrinkage``).
        typical_durations: frames per phase label, for the progress of runs cut by a take's
            start or end (see :func:`~torchtexture.analysis.phases.phase_progress`).
    """
    if kernel not in ("full", "diagonal"):
        raise ValueError(f"kernel must be 'full' or 'diagonal', got {kernel!r}")
    N = order
    K, _, D = band_takes[0].shape
    xs, pasts, labs, first, progs = [], [], [], [], []
    for b, lab in zip(band_takes, label_takes, strict=True):
        T = b.shape[1]
        t = torch.arange(N, T)
        progs.append(torch.as_tensor(phase_progress(np.asarray(lab), typical_durations))[t])
        xs.append(b[:, t])  # (K, m, D)
        pasts.append(torch.stack([b[:, t - 1 - n] for n in range(N)], dim=2))  # (K, m, N, D)
        lab = torch.as_tensor(lab)
        labs.append(lab[t])
        first.append(lab[t] != lab[t - 1])
    X = torch.cat(xs, 1).double()
    Pst = torch.cat(pasts, 1).double()
    phase = torch.cat(labs)
    is_start = torch.cat(first)
    prog = torch.cat(progs).double()
    M = X.shape[1]
    groups = [torch.nonzero(phase == p).flatten() for p in phase_labels]
    if any(len(g) == 0 for g in groups):
        missing = [int(p) for p, g in zip(phase_labels, groups, strict=True) if len(g) == 0]
        raise ValueError(f"phases {missing} have no frames after the first {N} of a take")
    sigma = sigma.double()
    tables = []
    for lv in levels:
        dofs, par = lv.dofs, lv.parents
        S, P = par.shape
        G = K * S
        pidx = par.clamp(min=0)
        feats = [X[:, :, dofs].unsqueeze(-1), Pst[:, :, :, dofs].permute(0, 1, 3, 2),
                 X[:, :, pidx.flatten()].reshape(K, M, S, P)]
        sig = [sigma[:, dofs].unsqueeze(-1).expand(K, S, 1 + N),
               sigma[:, pidx.flatten()].reshape(K, S, P)]
        valid = [torch.ones(S, N, dtype=torch.bool), par >= 0]
        if progress_bandwidth is not None:
            feats.append(prog.view(1, M, 1, 1).expand(K, M, S, 1))
            sig.append(torch.full((K, S, 1), float(progress_bandwidth), dtype=torch.float64))
            valid.append(torch.ones(S, 1, dtype=torch.bool))
        f = torch.cat(feats, -1).permute(0, 2, 1, 3).reshape(G, M, -1)  # (G, M, 1+F)
        sg = torch.cat(sig, -1).reshape(G, -1)
        ok = torch.cat(valid, -1).unsqueeze(0).expand(K, S, -1).reshape(G, -1)  # (G, F)
        F = ok.shape[1]
        if kernel == "full":
            z = (f - f.mean(1, keepdim=True)) / f.std(1, keepdim=True).clamp(min=1e-12)
            corr = (z.transpose(1, 2) @ z) / (M - 1)
            corr = (1 - shrinkage) * corr + shrinkage * torch.eye(F + 1, dtype=corr.dtype)
        else:
            corr = torch.eye(F + 1, dtype=torch.float64).expand(G, F + 1, F + 1)
        wts, betas, sds = [], [], []
        for n in range(N + 1):
            act = ok.clone()
            act[:, n:N] = False
            w, be, sd = kernel_conditionals(sg, corr, act)
            wts.append(w)
            betas.append(be)
            sds.append(sd)
        whiten_t, beta, sd = torch.stack(wts), torch.stack(betas), torch.stack(sds)
        c = f[..., 1:]  # (G, M, F)
        cw = torch.einsum("gmf,ngfe->ngme", c, whiten_t)  # (N+1, G, M, F) whitened
        bias_all = -0.5 * (cw**2).sum(-1)  # (N+1, G, M)
        offset_all = f[..., 0].unsqueeze(0) - torch.einsum("gmf,ngf->ngm", c, beta)
        cols: list[list[torch.Tensor]] = [[], [], [], [], [], []]
        for g in groups:
            s0 = is_start[g] if bool(is_start[g].any()) else torch.ones(len(g), dtype=torch.bool)
            dw = cw[:, :, g].transpose(-1, -2)  # (N+1, G, F, M_p)
            parts = (dw, bias_all[:, :, g], offset_all[:, :, g], dw[0][..., s0],
                     bias_all[0][:, g][:, s0], offset_all[0][:, g][:, s0])
            for out, x in zip(cols, parts, strict=True):
                out.append(x.contiguous().to(dtype))
        tables.append(LevelTables(lv, whiten_t.to(dtype), beta.to(dtype), sd.to(dtype), *cols))
    return SamplerTables(tables, torch.as_tensor(list(phase_labels)), K, N, D, dtype,
                         progress_bandwidth is not None)


def sample_bands(tables: SamplerTables, phases: torch.Tensor,
                 generator: torch.Generator | Sequence[torch.Generator],
                 progress: bool = False, timeline_progress: torch.Tensor | None = None
                 ) -> torch.Tensor:
    """Draw band values for every character, frame, band and DOF.

    Args:
        tables: from :func:`build_tables`.
        phases: ``(B, T)`` phase label of every frame of every character.
        generator: source of all randomness: one generator shared by all characters, or one
            per character — then each character's draws come from its own stream (drawn up
            front), so a character's walk does not depend on the others in the batch.
        progress: show a progress bar over frames.
        timeline_progress: ``(B, T)`` progress through the phase of every frame (from
            :meth:`PhaseModel.timeline`); default: from ``phases``, each run taken as complete.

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
    if timeline_progress is None:
        timeline_progress = torch.as_tensor(np.stack([phase_progress(r) for r in phases.numpy()]))
    prog = timeline_progress.to(dtype)  # (B, T)
    # a timeline that begins mid-phase (a plan's walker is mid-stride at frame 0: its first
    # run is cut, so it starts further through than half a frame of its length) draws its
    # first frame from all of the phase's frames, conditioned on that progress, not from the
    # frames that begin the phase
    same = torch.cumprod((ph == ph[:, :1]).to(torch.int64), dim=1)
    mid = prog[:, 0] > 0.5 / same.sum(1).to(dtype) + 1e-6  # (B,)
    hist = torch.zeros(T, B, K, D, dtype=dtype)
    own = None if isinstance(generator, torch.Generator) else _own_draws(tables, T, generator)
    # the paper's axis-aligned kernels do not regress the value on its conditioning (β = 0):
    # their kernels' centres are the data values themselves, so no β·c is computed
    regress = [lt.beta.numel() > 0 and bool(lt.beta.abs().amax() > 0) for lt in tables.levels]
    # nor, with diagonal whitening (the paper's kernels again), a matrix product: the scaling
    # is the same numbers (a product with exact zeros adds nothing), one elementwise product
    scale = [_diagonal_scale(lt.whiten_t) for lt in tables.levels]
    for t in tqdm(range(T), desc="sampling", unit="frame", disable=not progress, leave=False):
        n_av = min(t, N)
        cur = hist[t]  # (B, K, D)
        past = hist[max(0, t - N): t].flip(0)  # (n_av, B, K, D), most recent first
        groups = []  # (phase slot, characters, from the start density)
        for p in torch.unique(ph[:, t]):
            bsel = torch.nonzero(ph[:, t] == p).flatten()
            if t > 0:
                groups.append((p, bsel, False))
                continue
            for from_start in (True, False):
                part = bsel[mid[bsel] != from_start]
                if len(part):
                    groups.append((p, part, from_start))
        # one phase for every character (always so for one character): no group is gathered
        everyone = len(groups) == 1 and len(groups[0][1]) == B
        for li, lt in enumerate(tables.levels):
            dofs, par = lt.level.dofs, lt.level.parents
            S, P = par.shape
            G = K * S
            if n_av == N:
                pv = past[:, :, :, dofs].permute(1, 2, 3, 0)  # (B, K, S, N)
            else:
                pv = torch.zeros(B, K, S, N, dtype=dtype)
                if n_av:
                    pv[..., :n_av] = past[:, :, :, dofs].permute(1, 2, 3, 0)
            parv = cur[:, :, par.clamp(min=0).flatten()].reshape(B, K, S, P)
            extra = [prog[:, t].view(B, 1, 1, 1).expand(B, K, S, 1)] if tables.progress else []
            c = torch.cat([pv, parv, *extra], dim=-1).reshape(B, G, -1).transpose(0, 1)
            c_w = (c * scale[li][n_av] if scale[li] is not None
                   else torch.bmm(c, lt.whiten_t[n_av]))  # (G, B, F) whitened
            mean_c = (c * lt.beta[n_av].unsqueeze(1)).sum(-1) if regress[li] else None  # (G, B)
            # every phase group's values first, then the level's DOFs written once (no group
            # reads them: they condition only later levels)
            new = None if everyone else cur.new_empty(B, K, S)
            for p, bsel, from_start in groups:
                if from_start:
                    data, bias, offset = lt.start_data_w[p], lt.start_bias[p], lt.start_offset[p]
                else:
                    data, bias, offset = lt.data_w[p][n_av], lt.bias[p][n_av], lt.offset[p][n_av]
                rows = slice(None) if everyone else bsel
                log_w = kernel_log_weights(c_w[:, rows], data, bias)
                if own is None:
                    idx = draw_categorical(log_w, generator)  # (G, b)
                    centre = torch.gather(offset, 1, idx)
                    noise = torch.randn(centre.shape, generator=generator, dtype=dtype)
                else:
                    idx = draw_categorical(log_w, u=own[0][li][rows, t].T)
                    centre = torch.gather(offset, 1, idx)
                    noise = own[1][li][rows, t].T
                if mean_c is not None:
                    centre = centre + mean_c[:, rows]
                val = (centre + noise * lt.sd[n_av][:, None]).T.reshape(-1, K, S)
                if everyone:
                    new = val
                else:
                    new.index_copy_(0, bsel, val)
            cur.index_copy_(-1, dofs, new)
    return hist.permute(1, 2, 0, 3).contiguous()


def _diagonal_scale(whiten_t: torch.Tensor) -> torch.Tensor | None:
    """``(N+1, G, 1, F)`` the diagonal of ``whiten_t`` ``(N+1, G, F, F)`` where it is diagonal
    (the paper's axis-aligned kernels), for an elementwise product with the same numbers as
    the matrix product; ``None`` otherwise."""
    d = whiten_t.diagonal(dim1=-2, dim2=-1)
    return d.unsqueeze(2).contiguous() if torch.equal(torch.diag_embed(d), whiten_t) else None


def _own_draws(tables: SamplerTables, T: int, generators: Sequence[torch.Generator]
               ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    """Per level, the uniform and normal numbers ``(B, T, G_l)`` of every character, each
    drawn from that character's own generator."""
    sizes = [tables.bands * len(lt.level.dofs) for lt in tables.levels]
    total = sum(sizes)
    u = torch.stack([torch.rand(T, total, generator=g, dtype=tables.dtype) for g in generators])
    n = torch.stack([torch.randn(T, total, generator=g, dtype=tables.dtype)
                     for g in generators])
    return list(torch.split(u, sizes, dim=-1)), list(torch.split(n, sizes, dim=-1))
