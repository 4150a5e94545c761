import pytest
import torch

from srcp_sb3.common.dynamics import ICM, icm_errors, representation_loss


def _setup(seed=0):
    torch.manual_seed(seed)
    icm = ICM(repr_dim=6, action_dim=2, hidden_dim=8)
    h = torch.randn(5, 6, requires_grad=True)
    h_m = torch.randn(5, 6, requires_grad=True)
    nh = torch.randn(5, 6, requires_grad=True)
    a = torch.rand(5, 2) * 2 - 1
    return icm, h, h_m, nh, a


def test_icm_architecture():
    icm = ICM(repr_dim=512, action_dim=6)
    assert [m.out_features for m in icm.forward_net if hasattr(m, "out_features")] == [1024, 512]
    assert icm.forward_net[0].in_features == 518 and icm.inverse_net[0].in_features == 1024
    _, a_hat = icm(torch.randn(3, 512) * 100, torch.zeros(3, 6), torch.randn(3, 512) * 100)
    assert a_hat.abs().max() <= 1


@pytest.mark.parametrize("squared", [False, True])
def test_representation_loss_by_hand(squared):
    icm, h, h_m, nh, a = _setup()
    out = representation_loss(icm, h, h_m, a, nh, beta=0.5, squared=squared)

    def err(pred, tgt):
        d = ((pred - tgt) ** 2).sum(-1)
        return (d if squared else d.sqrt()).mean()

    f, i = icm(h, a, nh)
    fm, im = icm(h_m, a, nh)
    fwd, inv, fwd_m, inv_m = err(f, nh), err(i, a), err(fm, nh), err(im, a)
    for got, want in zip(out[1:], (fwd, inv, fwd_m, inv_m)):
        torch.testing.assert_close(got, want)
    torch.testing.assert_close(out.loss, fwd + inv + 0.5 * (fwd_m + inv_m))
    torch.testing.assert_close(
        representation_loss(icm, h, h_m, a, nh, beta=2.0, squared=squared).loss,
        fwd + inv + 2.0 * (fwd_m + inv_m),
    )
    torch.testing.assert_close(icm_errors(icm, h, a, nh, squared)[0], fwd)


def test_representation_loss_gradients():
    icm, h, h_m, nh, a = _setup()
    representation_loss(icm, h, h_m, a, nh).loss.backward()
    # The o' target is stop-gradient; o and o_α both train the encoder.
    assert nh.grad is None
    assert h.grad.abs().sum() > 0 and h_m.grad.abs().sum() > 0
    assert all(p.grad is not None for p in icm.parameters())


def test_norm_loss_has_finite_gradient_at_zero_error():
    icm = ICM(2, 1, hidden_dim=4)
    for p in icm.parameters():
        torch.nn.init.zeros_(p)
    h = torch.zeros(2, 2, requires_grad=True)
    out = representation_loss(icm, h, h, torch.zeros(2, 1), torch.zeros(2, 2))
    out.loss.backward()
    assert out.loss.item() == 0 and torch.isfinite(h.grad).all()


def test_std_floor_penalty_by_hand_and_its_pull():
    from srcp_sb3.common.dynamics import std_floor_penalty

    h = torch.tensor([[0.0, 1.0], [0.2, -1.0], [0.4, 1.0]], dtype=torch.float64,
                     requires_grad=True)
    std = torch.sqrt(torch.tensor([0.04, 4.0 / 3.0], dtype=torch.float64) + 1e-4)
    want = torch.relu(0.5 - std).mean()
    got = std_floor_penalty(h, 0.5)
    assert got.item() == pytest.approx(want.item(), rel=1e-12)
    got.backward()
    # Only the collapsed dimension is pushed, and outwards (away from its mean 0.2).
    assert h.grad[:, 1].abs().max() == 0
    assert h.grad[0, 0] > 0 and h.grad[2, 0] < 0
    assert std_floor_penalty(h, 0.0).item() == 0.0
