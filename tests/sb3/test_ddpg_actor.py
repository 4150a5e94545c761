import torch

from srcp_sb3.common.ddpg_actor import DDPGActor, truncated_normal_action
from srcp_sb3.common.successor_features import min_q
from srcp_sb3.srcp.components.actors import DDPG, ActorConfig


def test_actor_architecture_and_range():
    actor = DDPGActor(512, 6, z_dim=50)
    assert actor.obs_net[0].in_features == 512 and actor.obs_z_net[0].in_features == 562
    assert isinstance(actor.obs_net[-1], torch.nn.ReLU)
    assert actor.policy[0].in_features == 1024 and actor.policy[-1].out_features == 6
    small = DDPGActor(4, 3, z_dim=2, hidden_dim=8, embed_dim=5)
    a = small(torch.randn(6, 4) * 100, torch.randn(6, 2))
    assert a.shape == (6, 3) and a.abs().max() <= 1


def test_truncated_noise_bounds_and_straight_through_gradient():
    mean = torch.tensor([[0.0, 0.95, -0.99, 0.5]] * 16, requires_grad=True)
    a = truncated_normal_action(mean, std=0.2, clip=0.3, generator=torch.Generator())
    assert torch.all((a - mean).abs() <= 0.3 + 1e-6)
    assert torch.all(a.abs() < 1)
    # Big std saturates the clip.
    wide = truncated_normal_action(mean, std=100.0, clip=0.3,
                                   generator=torch.Generator().manual_seed(3))  # unseeded: flaky
    at_clip = ((wide - mean).abs() - 0.3).abs() < 1e-5
    assert torch.all(at_clip | (wide.abs() >= 1 - 2e-6))
    a.sum().backward()
    assert torch.equal(mean.grad, torch.ones_like(mean))
    g = torch.Generator
    x1 = truncated_normal_action(mean, generator=g().manual_seed(0))
    assert torch.equal(x1, truncated_normal_action(mean, generator=g().manual_seed(0)))


def test_truncated_noise_unclipped_and_global_stream():
    """clip=None (the exploration agents' acting noise) leaves the noise unclipped but the
    action inside (−1, 1); without a generator it draws torch's global stream, as URLB does."""
    mean = torch.zeros(4000, 2, requires_grad=True)
    torch.manual_seed(5)
    a = truncated_normal_action(mean, std=0.5, clip=None)
    torch.manual_seed(5)
    assert torch.equal(a, (0.5 * torch.randn_like(mean)).clamp(-1 + 1e-6, 1 - 1e-6))
    assert (a.abs() > 0.3).any() and (a.abs() < 1).all()
    a.sum().backward()
    assert torch.equal(mean.grad, torch.ones_like(mean))


def test_ddpg_actor_loss_by_hand():
    """The DDPG component's loss is −min(F1·z, F2·z).mean() at its noisy action."""
    z = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    f1 = torch.tensor([[3.0, 5.0], [0.0, 1.0]])  # Q1 = 3, 2
    f2 = torch.tensor([[1.0, 5.0], [9.0, 4.0]])  # Q2 = 1, 8
    net = {"actor_hidden_dim": 8, "actor_embed_dim": 4}
    actor = DDPG(3, 2, 2, net, ActorConfig())
    loss = actor.loss(torch.zeros(2, 3), z, torch.zeros(2, 2), lambda h, a, z_: min_q(f1, f2, z_))
    assert loss.total.item() == -(1.0 + 2.0) / 2
