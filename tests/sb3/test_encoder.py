import pytest
import torch

from srcp_sb3.common.encoder import PixelEncoder, StateEncoder, fused_encode, random_shift


def test_flat_size_of_default_pixel_encoder():
    enc = PixelEncoder((9, 64, 64), trunk=False)
    assert enc.flat_dim == 32 * 25 * 25 == enc.repr_dim
    enc = PixelEncoder((9, 64, 64), trunk=True)
    assert enc.repr_dim == 512
    h = enc(torch.zeros(2, 9, 64, 64, dtype=torch.uint8))
    assert h.shape == (2, 512)


def test_flat_size_is_generic():
    enc = PixelEncoder((6, 16, 16), n_filters=4, trunk=False)
    # 16 -> 7 (stride 2) -> 5 -> 3 -> 1
    assert enc.flat_dim == 4 * 1 * 1
    assert enc(torch.zeros(3, 6, 16, 16)).shape == (3, 4)


def test_orthogonal_init():
    enc = PixelEncoder((9, 16, 16), n_filters=8, repr_dim=8)
    for conv in [m for m in enc.modules() if isinstance(m, torch.nn.Conv2d)]:
        w = conv.weight.reshape(conv.out_channels, -1)
        # Rows orthogonal with the ReLU gain √2.
        torch.testing.assert_close(w @ w.T, 2.0 * torch.eye(w.shape[0]), atol=1e-5, rtol=0)
        assert torch.all(conv.bias == 0)
    lin = enc.trunk[0]
    w = lin.weight  # (8, flat): orthonormal rows
    torch.testing.assert_close(w @ w.T, torch.eye(8), atol=1e-5, rtol=0)
    assert torch.all(lin.bias == 0)


def test_preprocessing_uint8_equals_float_and_centres():
    enc = PixelEncoder((3, 16, 16), n_filters=4, trunk=False)
    obs = torch.randint(0, 256, (2, 3, 16, 16), dtype=torch.uint8)
    torch.testing.assert_close(enc(obs), enc(obs.float()))
    # obs = 127.5 maps to an all-zero input, so with zero biases every feature is 0.
    assert torch.all(enc(torch.full((1, 3, 16, 16), 127.5)) == 0)


def test_channels_last_matches():
    torch.manual_seed(0)
    a = PixelEncoder((3, 16, 16), n_filters=4, repr_dim=8)
    b = PixelEncoder((3, 16, 16), n_filters=4, repr_dim=8, channels_last=True)
    b.load_state_dict(a.state_dict())
    obs = torch.randint(0, 256, (2, 3, 16, 16), dtype=torch.uint8)
    torch.testing.assert_close(a(obs), b(obs), atol=1e-5, rtol=1e-5)


def test_fused_encode_equals_separate_passes():
    enc = PixelEncoder((3, 16, 16), n_filters=4, repr_dim=8)
    batches = [torch.randint(0, 256, (n, 3, 16, 16), dtype=torch.uint8) for n in (2, 3, 1)]
    fused = fused_encode(enc, *batches)
    assert [f.shape[0] for f in fused] == [2, 3, 1]
    for f, b in zip(fused, batches):
        torch.testing.assert_close(f, enc(b), atol=1e-6, rtol=1e-5)


def test_state_encoder():
    mlp = StateEncoder(5, repr_dim=7, hidden_dim=11)
    assert mlp(torch.zeros(3, 5, dtype=torch.float64)).shape == (3, 7)
    ident = StateEncoder(5, identity=True)
    x = torch.randn(3, 5, dtype=torch.float64)
    assert ident.repr_dim == 5
    torch.testing.assert_close(ident(x), x.float())
    assert ident.double()(x).dtype == torch.float64


def _candidate_crops(img: torch.Tensor, pad: int) -> list[torch.Tensor]:
    padded = torch.nn.functional.pad(img[None].float(), (pad,) * 4, mode="replicate")[0]
    h, w = img.shape[-2:]
    return [
        padded[:, dy : dy + h, dx : dx + w]
        for dy in range(2 * pad + 1)
        for dx in range(2 * pad + 1)
    ]


@pytest.mark.parametrize("dtype", [torch.uint8, torch.float32])
def test_random_shift_is_a_replicate_pad_crop_per_sample(dtype):
    pad = 2
    x = torch.randint(0, 256, (16, 3, 8, 8)).to(dtype)
    out = random_shift(x, pad=pad, generator=torch.Generator().manual_seed(0))
    assert out.dtype == dtype and out.shape == x.shape
    chosen = []
    for i in range(x.shape[0]):
        crops = _candidate_crops(x[i], pad)
        hits = [k for k, c in enumerate(crops) if torch.equal(c, out[i].float())]
        assert hits, f"sample {i} is not a shifted crop"
        chosen.append(hits[0])
    # Independent shifts: 16 samples over 25 shifts are not all alike.
    assert len(set(chosen)) > 3


def test_random_shift_generator_reproducible_and_differentiable():
    x = torch.rand(4, 3, 8, 8, requires_grad=True)
    a = random_shift(x, 3, torch.Generator().manual_seed(5))
    b = random_shift(x, 3, torch.Generator().manual_seed(5))
    c = random_shift(x, 3, torch.Generator().manual_seed(6))
    assert torch.equal(a, b) and not torch.equal(a, c)
    a.sum().backward()
    # Each output pixel reads exactly one input pixel.
    assert x.grad.sum().item() == pytest.approx(a.numel())
    assert torch.equal(random_shift(x, 0), x)
