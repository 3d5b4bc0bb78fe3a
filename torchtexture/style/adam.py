"""Adam over the refinement's variables, with rows (characters) that can be held still.

The update is Kingma & Ba's, step for step as :class:`torch.optim.Adam` computes it (same
operations, same results, tested); it is written here because the first call of PyTorch's
optimisers imports its compiler stack (about 1 s per process, as long as a one-character
refinement), and refinement needs one thing more: a character that has stopped keeps its
values exactly, while the others go on (:meth:`RowAdam.hold`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch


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

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        """One update from the parameters' ``.grad`` (a missing gradient counts as zero)."""
        self.steps += 1
        b1, b2 = self.betas
        step_size = self.lr / (1 - b1 ** self.steps)
        bias2_sqrt = math.sqrt(1 - b2 ** self.steps)
        held = None if self.held is None else torch.nonzero(self.held).flatten()
        for p, m, v in zip(self.params, self.exp_avg, self.exp_avg_sq, strict=True):
            g = p.grad if p.grad is not None else torch.zeros_like(p)
            if held is not None and len(held):
                g.index_fill_(0, held, 0.0)  # held rows get no gradient, whatever made one
            m.lerp_(g, 1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            denom = (v.sqrt() / bias2_sqrt).add_(self.eps)
            p.addcdiv_(m, denom, value=-step_size)

    @torch.no_grad()
    def hold(self, rows: torch.Tensor) -> None:
        """Hold the characters ``rows`` (``(B,)`` bool) where they are, from now on: their
        momentum is zeroed and their gradient is zeroed at every step, so their update is
        exactly zero."""
        rows = torch.as_tensor(rows, dtype=torch.bool)
        self.held = rows.clone() if self.held is None else self.held | rows
        for m in self.exp_avg:
            m[rows] = 0.0


__all__ = ["RowAdam"]
