import math
from functools import partial

import pytest
import torch

from srcp_sb3.common.consistency_policy import (
    ConsistencyPolicy,
    actor_loss,
    cfg_combine,
    consistency_loss,
    consistency_loss_per_sample,
    consistency_scalings,
    consistency_weight,
    karras_sigmas,
    normalized_q_loss,
)
from srcp_sb3.common.skills import sample_skills
from srcp_sb3.common.successor_features import ForwardMap, min_q, pessimistic_q


def q_of(fm):
    """The actor's critic: min(F1·z, F2·z) of ``fm``, its weights frozen."""
    return partial(pessimistic_q, fm)


def _policy(seed=0, **kw):
    torch.manual_seed(seed)
    return ConsistencyPolicy(6, 2, z_dim=4, hidden_dim=16, embed_dim=8, t_dim=6, **kw)


def _batch(b=5, seed=1):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, 6, generator=g), sample_skills(b, 4, generator=g)


def test_karras_schedule():
    s = karras_sigmas()
    assert s.shape == (40,)
    assert s[0].item() == pytest.approx(80.0) and s[-1].item() == pytest.approx(0.002)
    assert torch.all(s[1:] < s[:-1])
    n = 13
    want = (80 ** (1 / 7) + n / 39 * (0.002 ** (1 / 7) - 80 ** (1 / 7))) ** 7
    assert s[n].item() == pytest.approx(want, rel=1e-6)


def test_schedule_of_a_float64_policy_is_float64_exact():
    # A float32 schedule cast up kept its rounding (1e-7 off the float64 σ): the float64
    # twin check against the authors' code then failed on AVX-512 CPUs.
    pol = _policy().to(torch.float64)
    exact = [(80 ** (1 / 7) + n / 39 * (0.002 ** (1 / 7) - 80 ** (1 / 7))) ** 7 for n in range(40)]
    assert pol.sigmas(dtype=torch.float64).tolist() == pytest.approx(exact, rel=1e-14)
    assert pol.to(torch.float32).sigmas().dtype == torch.float32


def test_scalings_and_weight():
    c_skip, c_out, c_in = consistency_scalings(torch.tensor([0.002, 1.0]))
    assert c_skip[0].item() == pytest.approx(1.0) and c_out[0].item() == 0.0
    assert c_skip[1].item() == pytest.approx(0.25 / (0.998**2 + 0.25))
    assert c_out[1].item() == pytest.approx(0.998 * 0.5 / math.sqrt(1.25))
    assert c_in[1].item() == pytest.approx(1 / math.sqrt(1.25))
    assert consistency_weight(torch.tensor(2.0)).item() == pytest.approx(0.25 + 4.0)


def test_architecture_sizes():
    pol = ConsistencyPolicy(512, 6, z_dim=50)
    assert pol.trunk[0].in_features == 512 + 512 + 6 + 50
    assert [pol.trunk[i].out_features for i in (0, 2, 4, 6)] == [1024, 1024, 1024, 6]
    assert pol.mix_net[0].in_features == 100 and pol.mix_net[-1].out_features == 50
    assert pol.time_mlp[1].out_features == 100 and pol.skill_net[-1].out_features == 50
    assert pol.obs_z_net[0].in_features == 562


def test_boundary_condition_is_identity():
    pol = _policy()
    obs, z = _batch()
    x = torch.rand(5, 2) * 2 - 1
    torch.testing.assert_close(pol.denoise(x, 0.002, obs, z), x)
    # Away from σ_min the network matters.
    assert not torch.allclose(pol.denoise(x, 1.0, obs, z), x)
    assert pol.denoise(x * 50, 80.0, obs, z).abs().max() <= 1


def test_cfg_branches():
    """The authors' guidance mixes the unclamped branches and clamps once."""
    pol = _policy()
    obs, z = _batch()

    def x_t(seed):
        return 80.0 * torch.randn(5, 2, generator=torch.Generator().manual_seed(seed))

    cond = pol.denoise(x_t(7), 80.0, obs, z, clip=False)
    uncond = pol.denoise(x_t(7), 80.0, obs, torch.zeros_like(z), clip=False)
    g = torch.Generator
    torch.testing.assert_close(pol.sample(obs, z, 1.0, g().manual_seed(7)), cond.clamp(-1, 1))
    torch.testing.assert_close(pol.sample(obs, z, 0.0, g().manual_seed(7)), uncond.clamp(-1, 1))
    raw = (uncond + 3.0 * (cond - uncond)).clamp(-1, 1)
    torch.testing.assert_close(pol.sample(obs, z, 3.0, g().manual_seed(7)), raw)
    cl_c, cl_u = cond.clamp(-1, 1), uncond.clamp(-1, 1)
    paper = (cl_u + 3.0 * (cl_c - cl_u)).clamp(-1, 1)
    torch.testing.assert_close(pol.sample(obs, z, 3.0, g().manual_seed(7), mix="clamped"), paper)


def test_cfg_combine_pinned_example():
    """docs/design.md §4: cond 0.9, uncond 1.5, ω = 3 → −0.30 (authors), +0.70 (paper)."""
    cond, uncond = torch.tensor([0.9]), torch.tensor([1.5], requires_grad=True)
    raw = cfg_combine(cond, uncond, 3.0, "raw")
    torch.testing.assert_close(raw, torch.tensor([-0.3]))
    torch.testing.assert_close(cfg_combine(cond, uncond), raw.detach())  # the default
    torch.testing.assert_close(cfg_combine(cond, uncond, 3.0, "clamped"), torch.tensor([0.7]))
    raw.sum().backward()  # no per-branch clamp: the unclamped branch still gets a gradient
    torch.testing.assert_close(uncond.grad, torch.tensor([-2.0]))
    with pytest.raises(ValueError, match="cfg_mix"):
        cfg_combine(cond, uncond, 3.0, "sum")


def test_sample_reproducible_with_generator():
    pol = _policy()
    obs, z = _batch()
    a = pol.sample(obs, z, generator=torch.Generator().manual_seed(0))
    b = pol.sample(obs, z, generator=torch.Generator().manual_seed(0))
    c = pol.sample(obs, z, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert a.shape == (5, 2) and a.abs().max() <= 1


def test_multistep_sampler():
    pol = _policy()
    obs, z = _batch()
    sig = pol.sampling_sigmas(2)
    torch.testing.assert_close(sig, karras_sigmas()[[0, 20]])
    gen = torch.Generator().manual_seed(3)
    x = 80.0 * torch.randn(5, 2, generator=gen)
    x = pol.guided_denoise(x, sig[0], obs, z, 3.0)
    x = x + math.sqrt(sig[1].item() ** 2 - 0.002**2) * torch.randn(5, 2, generator=gen)
    x = pol.guided_denoise(x, sig[1], obs, z, 3.0)
    got = pol.sample(obs, z, generator=torch.Generator().manual_seed(3), n_steps=2)
    torch.testing.assert_close(got, x)
    with pytest.raises(ValueError):
        pol.sampling_sigmas(40)


def test_consistency_loss_by_hand():
    pol = _policy()
    obs, z = _batch()
    a = torch.rand(5, 2) * 2 - 1
    got = consistency_loss_per_sample(pol, a, obs, z, torch.Generator().manual_seed(4))
    # Documented draw order: level indices, then the shared ε.
    gen = torch.Generator().manual_seed(4)
    n = torch.randint(0, 39, (5,), generator=gen)
    eps = torch.randn(5, 2, generator=gen)
    s = karras_sigmas()
    with torch.no_grad():
        g1 = pol.denoise(a + s[n, None] * eps, s[n], obs, z)
        g2 = pol.denoise(a + s[n + 1, None] * eps, s[n + 1], obs, z)
    want = (s[n] ** -2 + 4.0) * ((g1 - g2) ** 2).mean(-1)
    torch.testing.assert_close(got, want)
    torch.testing.assert_close(
        consistency_loss(pol, a, obs, z, torch.Generator().manual_seed(4)), want.mean()
    )


def test_consistency_target_is_stop_gradient():
    pol, tgt = _policy(0), _policy(1)
    obs, z = _batch()
    a = torch.rand(5, 2) * 2 - 1
    consistency_loss(pol, a, obs, z, target_policy=tgt).backward()
    assert all(p.grad is None for p in tgt.parameters())
    assert pol.trunk[0].weight.grad.abs().sum() > 0


def test_actor_loss_composition_and_gradients():
    pol = _policy()
    fm = ForwardMap(6, 2, z_dim=4, hidden_dim=8, embed_dim=5)
    obs, z = _batch()
    h = obs.clone().requires_grad_(True)
    a_data = torch.rand(5, 2) * 2 - 1
    out = actor_loss(pol, q_of(fm), h, z, a_data, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(out.loss, out.q_loss + 0.2 * out.cl_cond + 0.2 * out.cl_uncond)
    # The Q term is normalised: ±1 when all Q share a sign, |q_loss| ≤ 1 always.
    assert abs(out.q_loss.item()) <= 1 + 1e-6
    q = min_q(*fm(obs, out.action.detach(), z), z)
    torch.testing.assert_close(out.q, q.mean())
    torch.testing.assert_close(normalized_q_loss(torch.tensor([-2.0, -4.0])), torch.tensor(1.0))
    out.loss.backward()
    assert h.grad is None
    assert all(p.grad is None for p in fm.parameters())
    assert all(p.requires_grad for p in fm.parameters())
    assert pol.obs_z_net[0].weight.grad.abs().sum() > 0


def test_fast_mish_equals_mish_and_its_gradient():
    from srcp_sb3.common.torch_utils import Mish

    x = torch.linspace(-30, 30, 2001, dtype=torch.float64, requires_grad=True)
    y = Mish()(x)
    ref = torch.nn.functional.mish(x.detach().clone().requires_grad_())
    torch.testing.assert_close(y, ref.detach())
    (g,) = torch.autograd.grad(y.sum(), x)
    xr = x.detach().clone().requires_grad_()
    (gr,) = torch.autograd.grad(torch.nn.functional.mish(xr).sum(), xr)
    torch.testing.assert_close(g, gr)


def test_actor_loss_consistency_terms_by_hand():
    """λ1·CL(a_data; s, z) + λ2·CL(a_rand; s, ∅) with a_rand = π(s, z_perm): recomputed from
    the same draws, in the same order."""
    from srcp_sb3.common.torch_utils import randperm

    # float64, and a skill embedding that matters: at init z moves F by ~1e-6, which float32
    # tolerances would not see.
    pol = _policy().double()
    with torch.no_grad():
        pol.skill_net[-1].weight.mul_(50.0)
    fm = ForwardMap(6, 2, z_dim=4, hidden_dim=8, embed_dim=5).double()
    obs, z = (t.double() for t in _batch())
    a_data = torch.rand(5, 2, dtype=torch.float64) * 2 - 1
    out = actor_loss(pol, q_of(fm), obs, z, a_data, lambda_cond=0.3, lambda_uncond=0.7, omega=2.0,
                     generator=torch.Generator().manual_seed(0))
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        action = pol.sample(obs, z, 2.0, generator=gen)
        perm = randperm(5, device=obs.device, generator=gen)
        a_rand = pol.sample(obs, z[perm], 2.0, generator=gen)
        cl = consistency_loss_per_sample(pol, torch.cat([a_data, a_rand]), obs.repeat(2, 1),
                                         torch.cat([z, torch.zeros_like(z)]), gen)
    torch.testing.assert_close(out.action.detach(), action)
    torch.testing.assert_close(out.cl_cond.detach(), cl[:5].mean())
    torch.testing.assert_close(out.cl_uncond.detach(), cl[5:].mean())
    torch.testing.assert_close(out.loss.detach(),
                               out.q_loss.detach() + 0.3 * cl[:5].mean() + 0.7 * cl[5:].mean())
