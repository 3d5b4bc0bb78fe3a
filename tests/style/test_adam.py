"""RowAdam: PyTorch's Adam step for step, and characters held still."""

from __future__ import annotations

import pytest
import torch

from torchtexture.style.adam import RowAdam, fused_adam_available


def _loss(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return (x.pow(4) * torch.arange(1, 4.0).view(3, 1)).sum() + (y - 1.5).pow(2).sum() * 3


@pytest.mark.parametrize("fused", [True, False])
def test_row_adam_is_torch_adam_bit_for_bit(fused):
    """Unfused, RowAdam is torch's Adam on the same tensors; fused, it is torch's fused Adam
    with every character's row a tensor of its own."""
    if fused and not fused_adam_available(torch.zeros(1)):
        pytest.skip("this PyTorch has no fused Adam on the CPU (before 2.4)")
    g = torch.Generator().manual_seed(0)
    start = [torch.randn(3, 5, generator=g), torch.randn(3, 2, generator=g)]
    ours = [t.clone().requires_grad_(True) for t in start]
    a = RowAdam(ours, lr=0.05, betas=(0.8, 0.99), eps=1e-6)
    a.fused = fused
    if fused:
        theirs = [t[i].clone().requires_grad_(True) for t in start for i in range(3)]
        b = torch.optim.Adam(theirs, lr=0.05, betas=(0.8, 0.99), eps=1e-6, fused=True)

        def tables() -> list[torch.Tensor]:
            return [torch.stack(theirs[:3]), torch.stack(theirs[3:])]
    else:
        theirs = [t.clone().requires_grad_(True) for t in start]
        b = torch.optim.Adam(theirs, lr=0.05, betas=(0.8, 0.99), eps=1e-6, foreach=False)

        def tables() -> list[torch.Tensor]:
            return theirs
    for i in range(25):
        a.lr = 0.05 * 0.9**i
        for group in b.param_groups:
            group["lr"] = a.lr
        a.zero_grad()
        _loss(*ours).backward()
        a.step()
        b.zero_grad()
        _loss(*tables()).backward()
        b.step()
    for x, y in zip(ours, tables(), strict=True):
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


def test_a_row_gets_the_same_update_alone_and_in_a_batch():
    """Fused or not, a character's update does not depend on the rows beside it (the fused
    kernel's vector lanes and scalar tail round differently: each row is its own tensor)."""
    g = torch.Generator().manual_seed(1)
    start = torch.randn(5, 37, generator=g)
    grads = [torch.randn(5, 37, generator=g) for _ in range(4)]
    for fused in (True, False):
        out = []
        for rows in (slice(None), slice(2, 3)):
            x = start[rows].clone().requires_grad_(True)
            opt = RowAdam([x], lr=0.1)
            opt.fused = fused and opt.fused
            for gr in grads:
                x.grad = gr[rows].clone()
                opt.step()
            out.append(x.detach())
        assert torch.equal(out[0][2], out[1][0])
