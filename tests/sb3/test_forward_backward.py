import math

import pytest
import torch

from srcp_sb3.common.forward_backward import BackwardMap, fb_loss, orthonormality_loss


def test_backward_map_normalized():
    bm = BackwardMap(6, z_dim=4, hidden_dim=8)
    b = bm(torch.randn(5, 6))
    torch.testing.assert_close(b.norm(dim=-1), torch.full((5,), 2.0))
    raw = BackwardMap(6, z_dim=4, hidden_dim=8, normalize=False)
    assert not torch.allclose(raw(torch.randn(5, 6)).norm(dim=-1), torch.full((5,), 2.0))


def _offdiag_mean(m):
    n = m.shape[0]
    return sum(m[i, j] for i in range(n) for j in range(n) if i != j) / (n * (n - 1))


def test_fb_loss_diagonal_and_offdiagonal_terms():
    # F = B = I (2×2): M = I, so only the diagonal term acts when target = 0.
    eye = torch.eye(2)
    zero = torch.zeros(2, 2)
    assert fb_loss(eye, eye, eye, zero, zero, zero).item() == pytest.approx(-2.0)
    # Off-diagonal only: M = [[0,1],[1,0]] → 0.5·1 per head, diag 0.
    swap = torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    assert fb_loss(swap, swap, eye, zero, zero, zero).item() == pytest.approx(1.0)
    # The target's diagonal is ignored; its off-diagonal enters scaled by γ.
    t = torch.tensor([[5.0, 2.0], [4.0, 7.0]])
    loss = fb_loss(eye, eye, eye, t, t, eye, gamma=0.5)
    want = 2 * (0.5 * ((0 - 1.0) ** 2 + (0 - 2.0) ** 2) / 2 - 1.0)
    assert loss.item() == pytest.approx(want)


def test_fb_loss_general_by_hand():
    g = torch.Generator().manual_seed(0)
    f1, f2, b, tf1, tf2, tb = (torch.randn(4, 3, generator=g) for _ in range(6))
    f1.requires_grad_(True)
    loss = fb_loss(f1, f2, b, tf1, tf2, tb, gamma=0.9)
    target = torch.minimum(tf1 @ tb.T, tf2 @ tb.T)
    want = 0.0
    for f in (f1, f2):
        m = f @ b.T
        want = want + 0.5 * _offdiag_mean((m - 0.9 * target) ** 2) - m.diagonal().mean()
    torch.testing.assert_close(loss, want)
    disc = torch.tensor([1.0, 0.0, 1.0, 0.5])
    loss_d = fb_loss(f1, f2, b, tf1, tf2, tb, gamma=0.9, discount=disc)
    want_d = 0.0
    for f in (f1, f2):
        m = f @ b.T
        want_d = want_d + 0.5 * _offdiag_mean((m - 0.9 * disc[:, None] * target) ** 2)
        want_d = want_d - m.diagonal().mean()
    torch.testing.assert_close(loss_d, want_d)
    loss.backward()
    assert f1.grad is not None and not tf1.requires_grad


def test_orthonormality_loss_closed_forms():
    q, _ = torch.linalg.qr(torch.randn(8, 5, dtype=torch.float64))
    b = q.T  # 5 orthonormal rows: C = I
    assert orthonormality_loss(b).item() == pytest.approx(-2.0)
    # Rows of norm √d (as B outputs) and mutually orthogonal: C = d·I.
    assert orthonormality_loss(math.sqrt(8) * b).item() == pytest.approx(-16.0)
    g = torch.randn(4, 3, dtype=torch.float64)
    c = g @ g.T
    want = _offdiag_mean(c**2) - 2 * c.diagonal().mean()
    assert orthonormality_loss(g).item() == pytest.approx(want.item())
