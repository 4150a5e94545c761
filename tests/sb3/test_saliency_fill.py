"""The saliency fill of o_α is the authors' unrounded U(min, max) value (issue 24).

srcp.py's ``aug_and_encode_salient`` fills the masked-out pixels of its float view with
``random.uniform(obs.min(), obs.max())``; ``apply_saliency_mask`` used to round it for uint8
frames (up to 0.5/255 off on ~90% of the pixels), found by benchmarks/twin/equivalence.py.
"""

import torch

from srcp_sb3.common.saliency import apply_saliency_mask


def test_uint8_fill_is_not_rounded():
    obs = torch.tensor([[[[0, 255], [10, 20]]]], dtype=torch.uint8)
    mask = torch.tensor([[[[True, True], [False, False]]]])
    g = torch.Generator().manual_seed(0)
    u = torch.rand((), generator=torch.Generator().manual_seed(0))
    out = apply_saliency_mask(obs, mask, generator=g)
    assert out.is_floating_point()
    torch.testing.assert_close(out[0, 0, 1], (255 * u).expand(2))
    torch.testing.assert_close(out[0, 0, 0], torch.tensor([0.0, 255.0]))


def test_float64_frames_get_a_float64_fill():
    obs = torch.randint(0, 256, (2, 3, 4, 4), dtype=torch.uint8)
    mask = torch.zeros(2, 3, 4, 4, dtype=torch.bool)
    out = apply_saliency_mask(obs, mask, dtype=torch.float64)
    assert out.dtype == torch.float64 and out.unique().numel() == 1
    assert obs.min() <= out[0, 0, 0, 0] <= obs.max()
