import math

import pytest
import torch

from srcp_sb3.common.skills import (
    fb_infer_skill,
    features_to_skills,
    goal_skill,
    infer_skill_from_rewards,
    mix_skills,
    mix_skills_from_features,
    normalize_skill,
    sample_skills,
)


def test_sample_skills_on_sphere_and_reproducible():
    z = sample_skills(16, 8, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(z.norm(dim=-1), torch.full((16,), math.sqrt(8)))
    assert torch.equal(z, sample_skills(16, 8, generator=torch.Generator().manual_seed(0)))
    assert sample_skills(2, 3, dtype=torch.float64).dtype == torch.float64


def test_infer_skill_recovers_linear_reward():
    g = torch.Generator().manual_seed(0)
    phi = torch.randn(300, 6, generator=g, dtype=torch.float64)
    z_true = torch.randn(6, generator=g, dtype=torch.float64)
    z = infer_skill_from_rewards(phi, phi @ z_true, quantile=None)
    torch.testing.assert_close(z, math.sqrt(6) * z_true / z_true.norm())


def test_infer_skill_filter_keeps_exactly_the_top_rows():
    """The reward is linear in φ (along z_top) only on its top 10%; below, it follows another
    direction. Only a filter that keeps exactly the rows ≥ the 0.9 quantile recovers z_top."""
    g = torch.Generator().manual_seed(0)
    phi = torch.randn(400, 6, generator=g, dtype=torch.float64)
    z_top, z_low = (torch.randn(6, generator=g, dtype=torch.float64) for _ in range(2))
    top_reward = phi @ z_top
    top = top_reward >= torch.quantile(top_reward, 0.9)
    rewards = torch.where(top, top_reward, -10.0 + 0.01 * (phi @ z_low))
    z = infer_skill_from_rewards(phi, rewards, quantile=0.9)
    torch.testing.assert_close(z, math.sqrt(6) * z_top / z_top.norm())
    unfiltered = infer_skill_from_rewards(phi, rewards, quantile=None)
    assert torch.dot(unfiltered, z) / 6 < 0.99  # the filter is what made it exact


def test_infer_skill_filter_changes_the_fit():
    g = torch.Generator().manual_seed(1)
    phi = torch.randn(300, 4, generator=g, dtype=torch.float64)
    rewards = (phi[:, 0] > 1.0).double()  # not linear in φ
    a = infer_skill_from_rewards(phi, rewards, quantile=0.9)
    b = infer_skill_from_rewards(phi, rewards, quantile=None)
    assert not torch.allclose(a, b)


def test_goal_skill():
    z = goal_skill(torch.tensor([[1.0, 1.0]]), torch.tensor([[1.0, 4.0]]))
    torch.testing.assert_close(z, torch.tensor([[0.0, math.sqrt(2)]]))


def test_fb_infer_skill_recovers_z():
    g = torch.Generator().manual_seed(0)
    n, d = 64, 5
    q, _ = torch.linalg.qr(torch.randn(n, d, generator=g, dtype=torch.float64))
    b = math.sqrt(n) * q  # BᵀB / n = I
    z_true = torch.randn(d, generator=g, dtype=torch.float64)
    z = fb_infer_skill(b, b @ z_true)
    torch.testing.assert_close(z, normalize_skill(z_true))


def test_features_to_skills_whitens():
    g = torch.Generator().manual_seed(0)
    n, d = 32, 4
    q, _ = torch.linalg.qr(torch.randn(n, d, generator=g, dtype=torch.float64))
    phi = 3.0 * math.sqrt(n) * q  # φᵀφ/B = 9·I, pinv = I/9 → direction of φ itself
    torch.testing.assert_close(features_to_skills(phi), normalize_skill(phi))


def test_mix_skills():
    g = torch.Generator().manual_seed(0)
    z = sample_skills(16, 4, generator=g)
    phi = torch.randn(16, 4, generator=g, requires_grad=True)
    new = features_to_skills(phi)
    assert torch.equal(mix_skills(z, new, mix_ratio=0.0), z)
    assert torch.equal(mix_skills(z, new, mix_ratio=1.0), new)
    mixed = mix_skills_from_features(z, phi, 0.5, torch.Generator().manual_seed(3))
    from_z = (mixed == z).all(-1)
    from_phi = torch.isclose(mixed, new).all(-1)
    assert torch.all(from_z ^ from_phi) and 0 < from_z.sum() < 16
    assert not mixed.requires_grad


def test_inferred_skill_does_not_depend_on_the_reward_scale():
    """Rewards of 1e-20 (a tolerance's tails) give the same skill as rewards of 1."""
    g = torch.Generator().manual_seed(3)
    phi = torch.randn(200, 5, generator=g)
    r = torch.rand(200, generator=g)
    for quantile in (0.9, None):
        big = infer_skill_from_rewards(phi, r, quantile)
        tiny = infer_skill_from_rewards(phi, r * 1e-20, quantile)
        torch.testing.assert_close(tiny, big, rtol=1e-4, atol=1e-4)
        assert abs(tiny.norm().item() - math.sqrt(5)) < 1e-4
    torch.testing.assert_close(fb_infer_skill(phi, r * 1e-30), fb_infer_skill(phi, r))


def test_a_dataset_smaller_than_the_inference_budget_says_so():
    from fakes import TINY_ALGO, TINY_POLICY, make_env

    from srcp_sb3 import SRCP

    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY),
                 **{**TINY_ALGO, "inference_samples": 10_000})
    with pytest.warns(UserWarning, match=r"holds 200 transitions, fewer than "
                      r"inference_samples=10000; z is inferred from all 200"):
        z = model.infer_skill(task="reach_top_left")
    assert z.shape == (model.z_dim,)


def test_infer_skill_draws_its_transitions_by_its_seed():
    """``infer_skill(task=...)`` samples by ``seed=``, else by the model's seed: the same seed
    gives the same z, another seed other transitions and so another z."""
    import numpy as np
    from fakes import TINY_ALGO, TINY_POLICY, make_env

    from srcp_sb3 import SRCP

    for model_seed in (7, 8):
        model = SRCP("MlpPolicy", make_env(), seed=model_seed, policy_kwargs=dict(TINY_POLICY),
                     **TINY_ALGO)

        def z(model=model, **kw):
            return model.infer_skill(task="reach_top_left", n_samples=100, **kw)

        # The same draw gives z up to ~1e-4 (lstsq's float32 noise); another draw moves it by ~1.
        default = z()
        np.testing.assert_allclose(z(), default, atol=1e-3)
        np.testing.assert_allclose(z(seed=model_seed), default, atol=1e-3)
        np.testing.assert_allclose(z(seed=3), z(seed=3), atol=1e-3)
        for other in (3, 15 - model_seed):  # 15 - 7 = 8: the other model's seed
            assert np.abs(z(seed=other) - default).max() > 0.1, (model_seed, other)
