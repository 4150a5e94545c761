import pytest
import torch
from torch import nn

from srcp_sb3.common.encoder import PixelEncoder
from srcp_sb3.common.saliency import (
    apply_saliency_mask,
    guided_attribution,
    guided_relu,
    saliency_mask,
    saliency_masked_obs,
    sf_q_value,
)
from srcp_sb3.common.skills import sample_skills
from srcp_sb3.common.successor_features import ForwardMap


def _hand_attribution(b=2, n_frames=3, side=10, seed=0, spread=1.0):
    """Per frame the ranks are a permutation of 1..side²; the score is the rank times
    ``spread**frame · (sample + 1)``, placed in a random RGB channel with a random sign; the
    other two channels hold smaller magnitudes. Returns (attribution, ranks)."""
    g = torch.Generator().manual_seed(seed)
    n = side * side
    attr = torch.empty(b, 3 * n_frames, n)
    score = torch.empty(b, n_frames, n)
    for i in range(b):
        for f in range(n_frames):
            rank = (torch.randperm(n, generator=g) + 1).float()
            score[i, f] = rank
            s = rank * spread**f * (i + 1)
            chan = torch.randint(0, 3, (n,), generator=g)
            sign = torch.randint(0, 2, (3, n), generator=g).float() * 2 - 1
            vals = torch.rand(3, n, generator=g) * 0.5 * s  # strictly below the score
            vals[chan, torch.arange(n)] = s
            attr[i, 3 * f : 3 * f + 3] = vals * sign
    return attr.reshape(b, 3 * n_frames, side, side), score


def test_mask_keeps_exactly_top_10_percent_per_frame():
    # Frames (and samples) differ in scale, so a threshold over the whole stack or batch
    # would keep another set of pixels than one per frame.
    attr, score = _hand_attribution(spread=10.0)
    mask = saliency_mask(attr, n_frames=3, quantile=0.9)
    assert mask.dtype == torch.bool and mask.shape == attr.shape
    m = mask.reshape(2, 3, 3, 100)
    # Identical over each frame's three channels.
    assert torch.equal(m[:, :, 0], m[:, :, 1]) and torch.equal(m[:, :, 0], m[:, :, 2])
    # Exactly the 10 pixels with scores 91..100 per frame.
    torch.testing.assert_close(m[:, :, 0].sum(-1), torch.full((2, 3), 10))
    assert torch.equal(m[:, :, 0], score > 90)


def test_mask_quantile_option():
    attr, score = _hand_attribution(b=1, side=20)
    mask = saliency_mask(attr, quantile=0.5).reshape(1, 3, 3, 400)[:, :, 0]
    assert torch.equal(mask, score > 200)


def test_mask_needs_whole_frames():
    with pytest.raises(ValueError):
        saliency_mask(torch.zeros(1, 8, 4, 4), n_frames=3)


@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_fill_is_one_value_between_batch_min_and_max(dtype):
    obs = torch.randint(10, 200, (3, 9, 6, 6)).to(dtype)
    mask = torch.rand(3, 9, 6, 6, generator=torch.Generator().manual_seed(0)) < 0.3
    out = apply_saliency_mask(obs, mask, torch.Generator().manual_seed(1))
    assert out.dtype == torch.float32  # uint8 frames come back float: the fill is unrounded
    assert torch.equal(out[mask], obs[mask].float())
    fill = out[~mask].unique()
    assert fill.numel() == 1
    assert obs.min() <= fill.item() <= obs.max()
    again = apply_saliency_mask(obs, mask, torch.Generator().manual_seed(1))
    assert torch.equal(out, again)


def _small_net(seed=0):
    torch.manual_seed(seed)
    enc = PixelEncoder((9, 16, 16), n_filters=4, repr_dim=8)
    fm = ForwardMap(enc.repr_dim, 2, z_dim=4, hidden_dim=8, embed_dim=6)
    return enc, fm


class _QNet(nn.Module):
    def __init__(self, enc, fm):
        super().__init__()
        self.enc, self.fm = enc, fm

    def forward(self, obs, action, z):
        return sf_q_value(self.fm, self.enc(obs), action, z)


def _inputs(b=4, seed=1):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randint(0, 256, (b, 9, 16, 16), generator=g, dtype=torch.uint8)
    action = torch.rand(b, 2, generator=g) * 2 - 1
    z = sample_skills(b, 4, generator=g)
    return obs, action, z


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_guided_attribution_equals_captum():
    from captum.attr import GuidedBackprop

    enc, fm = _small_net()
    obs, action, z = _inputs()
    qnet = _QNet(enc, fm)
    ours = guided_attribution(obs, lambda x: qnet(x, action, z), (enc, fm))
    ref = GuidedBackprop(qnet).attribute(obs.float(), additional_forward_args=(action, z))
    assert ours.abs().max() > 0
    torch.testing.assert_close(ours, ref, atol=1e-7, rtol=1e-5)
    # Guided backprop really differs from the plain input gradient here.
    x = obs.float().requires_grad_(True)
    (plain,) = torch.autograd.grad(qnet(x, action, z).sum(), x)
    assert not torch.allclose(plain, ours)


def test_guided_relu_context_restores_relu_and_leaves_param_grads():
    enc, fm = _small_net()
    obs, action, z = _inputs()
    qnet = _QNet(enc, fm)

    def plain_grad():
        x = obs.float().requires_grad_(True)
        return torch.autograd.grad(qnet(x, action, z).sum(), x)[0]

    before = plain_grad()
    guided_attribution(obs, lambda x: qnet(x, action, z), (enc, fm))
    with guided_relu(enc, enc, qnet):  # overlapping roots
        pass
    torch.testing.assert_close(plain_grad(), before)
    assert all(p.grad is None for p in qnet.parameters())
    assert all("forward" not in m.__dict__ for m in qnet.modules())


def test_guided_relu_backward_rule():
    relu = nn.ReLU()
    x = torch.tensor([-1.0, 0.5, 2.0, 3.0], requires_grad=True)
    with guided_relu(relu):
        y = relu(x)
    y.backward(torch.tensor([5.0, -2.0, 3.0, 0.0]))
    # Only positive upstream gradients at active units pass.
    assert torch.equal(x.grad, torch.tensor([0.0, 0.0, 3.0, 0.0]))


def test_saliency_masked_obs_keeps_top_pixels_of_the_attribution():
    enc, fm = _small_net()
    obs, action, z = _inputs()
    qnet = _QNet(enc, fm)
    out = saliency_masked_obs(enc, fm, obs, action, z, generator=torch.Generator())
    assert out.dtype == torch.float32 and out.shape == obs.shape  # the encoder's dtype
    attr = guided_attribution(obs, lambda x: qnet(x, action, z), (enc, fm))
    mask = saliency_mask(attr)
    assert torch.equal(out[mask], obs[mask].float())
    assert out[~mask].unique().numel() == 1
    # 256 pixels per frame: the top 26 are kept (0.9 quantile lies between ranks).
    kept = mask.reshape(4, 3, 3, 256)[:, :, 0].sum(-1)
    salient = attr.abs().reshape(4, 3, 3, 256).amax(2).gt(0).sum(-1) >= 26
    assert salient.any()
    assert torch.all(kept[salient] == 26)
    # A frame whose attribution is all zero (every guided gradient blocked) is kept whole.
    assert torch.all(kept[attr.abs().reshape(4, 3, -1).amax(-1) == 0] == 256)


@pytest.mark.parametrize("q", [0.9, 0.5, 0.0, 1.0, 0.37])
def test_mask_threshold_equals_torch_quantile(q):
    g = torch.Generator().manual_seed(0)
    attr = torch.randn(3, 9, 16, 16, generator=g)
    attr[0, :3] = torch.randint(0, 4, (3, 16, 16), generator=g).float()  # many ties
    score = attr.abs().reshape(3, 3, 3, 256).amax(2)
    want = score >= torch.quantile(score, q, dim=-1, keepdim=True)
    got = saliency_mask(attr, quantile=q).reshape(3, 3, 3, 256)[:, :, 0]
    assert torch.equal(got, want)
