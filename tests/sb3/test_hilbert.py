import pytest
import torch

from srcp_sb3.common.hilbert import (
    HilbertFeatures,
    expectile_value_loss,
    hilbert_feature_loss,
    hilbert_value,
    states_equal,
)


def test_hilbert_value():
    phi_s = torch.tensor([[3.0, 4.0], [1.0, 1.0]])
    phi_g = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    torch.testing.assert_close(hilbert_value(phi_s, phi_g), torch.tensor([-5.0, -1e-3]))


def test_expectile_value_loss_by_hand():
    tau, gamma = 0.7, 0.9
    v1 = torch.tensor([-2.0, -1.0, -3.0], requires_grad=True)
    v2 = torch.tensor([-2.5, -0.5, -3.0], requires_grad=True)
    v1_t = torch.tensor([-2.0, -1.0, -1.0])
    v2_t = torch.tensor([-3.0, -1.0, -1.0])
    nv1_t = torch.tensor([-1.0, -4.0, -2.0])
    nv2_t = torch.tensor([-2.0, -3.0, -2.0])
    is_goal = torch.tensor([False, False, True])
    loss, adv = expectile_value_loss(
        v1, v2, v1_t, v2_t, nv1_t, nv2_t, is_goal, gamma=gamma, expectile=tau
    )
    # sample 0: q = -1 + .9·(-2) = -2.8, adv = -2.8 + 2.5 = -0.3 < 0 → weight 0.3
    #   q1 = -1.9, q2 = -2.8
    # sample 1: q = -1 + .9·(-4) = -4.6, adv = -3.6 < 0 → 0.3;  q1 = -4.6, q2 = -3.7
    # sample 2 (s == g): r = 0, mask = 0 → q = q_i = 0, adv = 1 ≥ 0 → weight 0.7
    torch.testing.assert_close(adv, torch.tensor([-0.3, -3.6, 1.0]))
    l1 = (0.3 * (-1.9 + 2.0) ** 2 + 0.3 * (-4.6 + 1.0) ** 2 + 0.7 * 3.0**2) / 3
    l2 = (0.3 * (-2.8 + 2.5) ** 2 + 0.3 * (-3.7 + 0.5) ** 2 + 0.7 * 3.0**2) / 3
    assert loss.item() == pytest.approx(l1 + l2, rel=1e-6)


def test_running_mean_and_feature():
    feats = HilbertFeatures(repr_dim=4, z_dim=3, hidden_dim=8)
    b1, b2 = torch.ones(5, 3), torch.full((5, 3), 3.0)
    feats.update_running_mean(b1)
    feats.update_running_mean(b2, momentum=0.9)
    want = 0.9 * (0.005 * 1.0) + 0.1 * 3.0
    torch.testing.assert_close(feats.running_mean, torch.full((3,), want))
    h = torch.randn(2, 4)
    torch.testing.assert_close(feats(h), feats.phi1(h) - want)


def test_target_soft_update():
    feats = HilbertFeatures(repr_dim=4, z_dim=3, hidden_dim=8)
    before = [p.clone() for p in feats.phi1_target.parameters()]
    with torch.no_grad():
        for p in feats.phi1.parameters():
            p.add_(1.0)
    feats.soft_update_targets(tau=0.25)
    for b, t, o in zip(before, feats.phi1_target.parameters(), feats.phi1.parameters()):
        torch.testing.assert_close(t, 0.75 * b + 0.25 * o)
    assert not any(p.requires_grad for p in feats.phi1_target.parameters())


def test_hilbert_feature_loss_matches_parts_and_trains_online_nets_only():
    torch.manual_seed(0)
    feats = HilbertFeatures(repr_dim=4, z_dim=3, hidden_dim=8)
    with torch.no_grad():  # targets differ from online nets
        for p in feats.phi2_target.parameters():
            p.mul_(0.5)
    h, nh, g = torch.randn(6, 4), torch.randn(6, 4), torch.randn(6, 4)
    g[0] = h[0]
    is_goal = states_equal(h, g)
    assert is_goal.tolist() == [True] + [False] * 5
    out = hilbert_feature_loss(feats, h, nh, g, is_goal)
    f = feats
    want, _ = expectile_value_loss(
        hilbert_value(f.phi1(h), f.phi1(g)),
        hilbert_value(f.phi2(h), f.phi2(g)),
        hilbert_value(f.phi1_target(h), f.phi1_target(g)),
        hilbert_value(f.phi2_target(h), f.phi2_target(g)),
        hilbert_value(f.phi1_target(nh), f.phi1_target(g)),
        hilbert_value(f.phi2_target(nh), f.phi2_target(g)),
        is_goal,
        gamma=0.96,
        expectile=0.5,
    )
    torch.testing.assert_close(out.loss, want)
    torch.testing.assert_close(out.phi1_obs, f.phi1(h).detach())
    out.loss.backward()
    assert all(p.grad is not None for p in [*f.phi1.parameters(), *f.phi2.parameters()])
    assert all(p.grad is None for p in f.phi1_target.parameters())
