"""Adam over the refinement's variables, with rows (characters) that can be held still.

The update is Kingma & Ba's, step for step as :class:`torch.optim.Adam` computes it with
``fused=True`` (PyTorch's one-pass kernel, ``torch._fused_adam_``: one read and write of
every tensor instead of seven; same results, tested). Where that kernel has no CPU version
(PyTorch before 2.4: :func:`fused_adam_available` tries it once per optimiser) the step runs
as the seven operations of the unfused Adam. It is written here
because the first call of PyTorch's optimisers imports its compiler stack (about 1 s per
process, as long as a one-character refinement), and refinement needs one thing more: a
character that has stopped keeps its values exactly, while the others go on
(:meth:`RowAdam.hold`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch


def fused_adam_available(like: torch.Tensor) -> bool:
    """Whether ``torch._fused_adam_`` runs on tensors of ``like``'s dtype and device (one
    step on a one-element tensor)."""
    if not hasattr(torch, "_fused_adam_"):
        return False
    p, g, m, v = (torch.zeros(1, dtype=like.dtype, device=like.device) for _ in range(4))
    try:
        torch._fused_adam_([p], [g], [m], [v], [], [torch.tensor(1.0)], lr=0.1, beta1=0.9,
                           beta2=0.999, weight_decay=0.0, eps=1e-8, amsgrad=False,
                           maximize=False)
    except (RuntimeError, NotImplementedError):
        return False
    return True


class RowAdam:
    """Adam on tensors whose first dimension is the character.

    Args:
        params: leaf tensors ``(B, ...)`` with ``requires_grad``.
        lr: step size (change it between steps through :attr:`lr`).
        betas, eps: Adam's.
    """

    def __init__(self, params: Sequence[torch.Tensor], lr: float,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.params = list(params)
        self.lr = float(lr)
        self.betas = (float(betas[0]), float(betas[1]))
        self.eps = float(eps)
        self.steps = 0
        self.exp_avg = [torch.zeros_like(p) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p) for p in self.params]
        self.held: torch.Tensor | None = None  # (B,) bool, rows held still
        if len({(p.dtype, p.device) for p in self.params}) > 1:
            raise ValueError("RowAdam needs every parameter of one dtype and device")
        self.fused = bool(self.params) and fused_adam_available(self.params[0])

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One update from the parameters' ``.grad`` (a missing gradient counts as zero)."""
        self.steps += 1
        if self.fused:
            self._fused_step()
            return
        b1, b2 = self.betas
        step_size = self.lr / (1 - b1 ** self.steps)
        bias2_sqrt = math.sqrt(1 - b2 ** self.steps)
        held = None if self.held is None else torch.nonzero(self.held).flatten()
        grads = []
        for p in self.params:
            g = p.grad if p.grad is not None else torch.zeros_like(p)
            if held is not None and len(held):
                g.index_fill_(0, held, 0.0)  # held rows get no gradient, whatever made one
            grads.append(g)
        for p, g, m, v in zip(self.params, grads, self.exp_avg, self.exp_avg_sq, strict=True):
            m.lerp_(g, 1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            denom = (v.sqrt() / bias2_sqrt).add_(self.eps)
            p.addcdiv_(m, denom, value=-step_size)

    def _fused_step(self) -> None:
        """One fused update, every character's rows as a tensor of their own in the list:
        the kernel splits each tensor into vector lanes and a scalar tail, which round
        differently, so a whole batch as one tensor would give a character other bits than
        it gets alone; held characters are left out."""
        B = self.params[0].shape[0]
        keep = [b for b in range(B) if self.held is None or not bool(self.held[b])]
        if not keep:
            return
        ps, gs, ms, vs = [], [], [], []
        for p, m, v in zip(self.params, self.exp_avg, self.exp_avg_sq, strict=True):
            g = p.grad if p.grad is not None else torch.zeros_like(p)
            for b in keep:
                ps.append(p.data[b])
                gs.append(g[b])
                ms.append(m[b])
                vs.append(v[b])
        step = torch.tensor(float(self.steps))
        b1, b2 = self.betas
        torch._fused_adam_(ps, gs, ms, vs, [], [step] * len(ps), lr=self.lr, beta1=b1,
                           beta2=b2, weight_decay=0.0, eps=self.eps, amsgrad=False,
                           maximize=False)

    @torch.no_grad()
    def hold(self, rows: torch.Tensor) -> None:
        """Hold the characters ``rows`` (``(B,)`` bool) where they are, from now on: their
        momentum is zeroed and their gradient is zeroed at every step, so their update is
        exactly zero."""
        rows = torch.as_tensor(rows, dtype=torch.bool)
        self.held = rows.clone() if self.held is None else self.held | rows
        for m in self.exp_avg:
            m[rows] = 0.0


__all__ = ["RowAdam", "fused_adam_available"]
