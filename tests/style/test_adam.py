"""RowAdam: PyTorch's Adam step for step, and characters held still."""

from __future__ import annotations

import torch

from torchtexture.style.adam import RowAdam


def _loss(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return (x.pow(4) * torch.arange(1, 4.0).view(3, 1)).sum() + (y - 1.5).pow(2).sum() * 3


def test_row_adam_is_torch_adam_bit_for_bit():
    g = torch.Generator().manual_seed(0)
    start = [torch.randn(3, 5, generator=g), torch.randn(3, 2, generator=g)]
    ours = [t.clone().requires_grad_(True) for t in start]
    theirs = [t.clone().requires_grad_(True) for t in start]
    a = RowAdam(ours, lr=0.05, betas=(0.8, 0.99), eps=1e-6)
    b = torch.optim.Adam(theirs, lr=0.05, betas=(0.8, 0.99), eps=1e-6)
    for i in range(25):
        a.lr = 0.05 * 0.9**i
        for group in b.param_groups:
            group["lr"] = a.lr
        a.zero_grad()
        _loss(*ours).backward()
        a.step()
        b.zero_grad()
        _loss(*theirs).backward()
        b.step()
    for x, y in zip(ours, theirs, strict=True):
        assert torch.equal(x, y)
    assert not torch.equal(ours[0], start[0])


def test_a_held_row_does_not_move():
    x = torch.randn(4, 6, requires_grad=True)
    opt = RowAdam([x], lr=0.1)
    for _ in range(3):
        opt.zero_grad()
        x.pow(2).sum().backward()
        opt.step()
    held = torch.tensor([False, True, False, True])
    opt.hold(held)
    before = x.detach().clone()
    for _ in range(5):
        opt.zero_grad()
        x.pow(2).sum().backward()  # held rows get a gradient too: it is ignored
        opt.step()
    assert torch.equal(x.detach()[held], before[held])
    assert not torch.equal(x.detach()[~held], before[~held])
