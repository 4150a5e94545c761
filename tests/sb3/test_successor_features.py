import torch

from srcp_sb3.common.successor_features import (
    ForwardMap,
    min_q,
    sf_loss,
    sf_target,
    soft_update,
)


def test_forward_map_architecture():
    fm = ForwardMap(repr_dim=512, action_dim=6, z_dim=50)
    assert fm.obs_action_net[0].in_features == 518 and fm.obs_z_net[0].in_features == 562
    assert isinstance(fm.obs_action_net[-1], torch.nn.ReLU)
    assert len(fm.heads) == 2 and fm.heads[0][0].in_features == 1024
    small = ForwardMap(repr_dim=4, action_dim=2, z_dim=3, hidden_dim=8, embed_dim=5)
    f1, f2 = small(torch.randn(7, 4), torch.randn(7, 2), torch.randn(7, 3))
    assert f1.shape == f2.shape == (7, 3) and not torch.equal(f1, f2)


def test_sf_target_uses_min_head_per_sample():
    z = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    phi = torch.tensor([[0.5, 0.5], [1.0, -1.0]])
    f1 = torch.tensor([[2.0, 9.0], [5.0, 1.0]])  # F1·z = 2, 1
    f2 = torch.tensor([[3.0, 0.0], [0.0, 4.0]])  # F2·z = 3, 4
    # Sample 0 takes F1 (2 < 3), sample 1 takes F1 (1 < 4); swap to test F2.
    want = phi + 0.9 * f1
    torch.testing.assert_close(sf_target(phi, f1, f2, z, gamma=0.9), want)
    torch.testing.assert_close(sf_target(phi, f2, f1, z, gamma=0.9), want)
    f2b = torch.tensor([[1.0, 7.0], [0.0, 4.0]])  # sample 0 now prefers F2 (1 < 2)
    want_b = torch.stack([phi[0] + 0.98 * f2b[0], phi[1] + 0.98 * f1[1]])
    torch.testing.assert_close(sf_target(phi, f1, f2b, z), want_b)
    disc = torch.tensor([1.0, 0.0])
    torch.testing.assert_close(
        sf_target(phi, f1, f2, z, gamma=0.9, discount=disc),
        torch.stack([phi[0] + 0.9 * f1[0], phi[1]]),
    )
    phi_g = phi.clone().requires_grad_(True)
    assert not sf_target(phi_g, f1, f2, z).requires_grad


def test_sf_loss_by_hand():
    z = torch.tensor([[1.0, 2.0]])
    target = torch.tensor([[1.0, 1.0]])
    f1 = torch.tensor([[2.0, 1.0]], requires_grad=True)
    f2 = torch.tensor([[1.0, 3.0]])
    # full: ((1)² + 0)/2 + (0 + 2²)/2 = 0.5 + 2
    assert sf_loss(f1, f2, target, z).item() == 2.5
    # Q-only: target·z = 3, F1·z = 4, F2·z = 7 → 1 + 16
    assert sf_loss(f1, f2, target, z, q_only=True).item() == 17.0
    torch.testing.assert_close(min_q(f1, f2, z), torch.tensor([4.0]))


def test_soft_update():
    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    wa, wb = a.weight.detach().clone(), b.weight.detach().clone()
    soft_update(a, b, 0.1)
    torch.testing.assert_close(a.weight.detach(), 0.9 * wa + 0.1 * wb)
    soft_update(a, b, 1.0)
    torch.testing.assert_close(a.bias.detach(), b.bias.detach())
