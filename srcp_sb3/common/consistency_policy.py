"""Skill-conditioned consistency policy with classifier-free guidance (CPQL-style).

g(x, σ, s, z) = clamp(c_out(σ)·F(c_in(σ)·x, t(σ), s, z) + c_skip(σ)·x, −1, 1)
maps a noisy action to a clean one; ``sample`` runs it once from pure noise
at σ_max with classifier-free guidance, ∅ being the zero skill. The authors' guidance
(``cm1.py``) mixes the branches *before* the clamp, ``clamp(g̃(∅) + ω·(g̃(z) − g̃(∅)))``
with g̃ the unclamped output; the paper's text mixes the clamped outputs (``cfg_mix``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import ClassVar, NamedTuple

import torch
from torch import Tensor, nn

from srcp_sb3.common.torch_utils import Mish, mlp_ntanh, randint, randn, randperm

SIGMA_DATA = 0.5
SIGMA_MIN = 0.002
SIGMA_MAX = 80.0
RHO = 7.0
N_LEVELS = 40
#: Classifier-free guidance weight ω (the authors' ``cm1.py``).
CFG_OMEGA = 3.0
#: Weight λ1 = λ2 of the conditional and unconditional BC terms.
BC_WEIGHT = 0.2

#: The branches as guidance mixes them.
MixBranches = Callable[[Tensor, Tensor], tuple[Tensor, Tensor]]


class CfgMix(str):
    """A ``cfg_mix`` name that carries its branch function (equal to the name as a string,
    so settings and logs still read ``"raw"``), resolved once by the actors."""

    branches: MixBranches

    def __new__(cls, name: str, branches: MixBranches) -> CfgMix:
        mix = super().__new__(cls, name)
        mix.branches = branches
        return mix

    def __reduce__(self):
        # Pickle as the registry lookup: a saved model holds the name, not the function.
        return resolve_cfg_mix, (str(self),)


def _raw_branches(g_cond: Tensor, g_uncond: Tensor) -> tuple[Tensor, Tensor]:
    return g_cond, g_uncond


def _clamped_branches(g_cond: Tensor, g_uncond: Tensor) -> tuple[Tensor, Tensor]:
    return g_cond.clamp(-1.0, 1.0), g_uncond.clamp(-1.0, 1.0)


#: Where classifier-free guidance mixes the branches: ``"raw"`` (authors' code: unclamped
#: outputs, one clamp after) or ``"clamped"`` (paper text: clamp each branch, then mix).
CFG_MIXES: dict[str, CfgMix] = {"raw": CfgMix("raw", _raw_branches),
                                "clamped": CfgMix("clamped", _clamped_branches)}


def resolve_cfg_mix(mix: str) -> CfgMix:
    """The :class:`CfgMix` of a ``cfg_mix`` name; a ValueError listing the choices."""
    if isinstance(mix, CfgMix):
        return mix
    try:
        return CFG_MIXES[mix]
    except (KeyError, TypeError):
        raise ValueError(f"cfg_mix must be one of {tuple(CFG_MIXES)}, got {mix!r}") from None


def cfg_combine(g_cond: Tensor, g_uncond: Tensor, omega: float = CFG_OMEGA,
                mix: str = "raw") -> Tensor:
    """Guided action from the two branches' denoised outputs (before any clamp).

    ``"raw"``: ``clamp(g_∅ + ω·(g_z − g_∅))``; ``"clamped"``: clamp each branch, mix, clamp.
    Example: g_z = 0.9, g_∅ = 1.5, ω = 3 give −0.30 (raw) and +0.70 (clamped). The actors
    pass their :class:`CfgMix`, resolved once (a plain name is looked up).
    """
    g_cond, g_uncond = resolve_cfg_mix(mix).branches(g_cond, g_uncond)
    return (g_uncond + omega * (g_cond - g_uncond)).clamp(-1.0, 1.0)


def karras_sigmas(
    n_levels: int = N_LEVELS,
    sigma_min: float = SIGMA_MIN,
    sigma_max: float = SIGMA_MAX,
    rho: float = RHO,
    device: torch.device | str | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """``σ_n = (σmax^{1/ρ} + n/(N−1)·(σmin^{1/ρ} − σmax^{1/ρ}))^ρ``, n = 0..N−1 (descending)."""
    # float64 on the CPU (not every accelerator has float64), then moved.
    ramp = torch.linspace(0, 1, n_levels, dtype=torch.float64)
    lo, hi = sigma_min ** (1 / rho), sigma_max ** (1 / rho)
    return ((hi + ramp * (lo - hi)) ** rho).to(device=device, dtype=dtype)


def consistency_scalings(
    sigma: Tensor, sigma_data: float = SIGMA_DATA, sigma_min: float = SIGMA_MIN
) -> tuple[Tensor, Tensor, Tensor]:
    """(c_skip, c_out, c_in); c_skip = 1 and c_out = 0 at σ_min (boundary condition)."""
    c_skip = sigma_data**2 / ((sigma - sigma_min) ** 2 + sigma_data**2)
    c_out = (sigma - sigma_min) * sigma_data / (sigma**2 + sigma_data**2).sqrt()
    c_in = 1 / (sigma**2 + sigma_data**2).sqrt()
    return c_skip, c_out, c_in


def consistency_weight(sigma: Tensor, sigma_data: float = SIGMA_DATA) -> Tensor:
    """Karras weighting ``λ(σ) = σ⁻² + σ_data⁻²``."""
    return sigma.pow(-2) + sigma_data**-2


class SinusoidalPosEmb(nn.Module):
    """Transformer-style sinusoidal embedding of a scalar per sample."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: Tensor) -> Tensor:
        half = self.dim // 2
        scale = math.log(10000) / (half - 1)
        freqs = torch.exp(torch.arange(half, device=t.device, dtype=t.dtype) * -scale)
        arg = t.reshape(-1, 1) * freqs[None]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class Conditioning(NamedTuple):
    """The parts of F that depend only on (s, z), shared by every call on the same rows:
    ``obs_emb = obs_net(s)``, ``skill = z' = skill_net(z)``, ``obs_z = obs_z_net(s‖z')``."""

    obs_emb: Tensor
    skill: Tensor
    obs_z: Tensor

    def detach(self) -> Conditioning:
        return Conditioning(*(t.detach() for t in self))

    def repeat(self, n: int) -> Conditioning:
        return Conditioning(*(t.repeat(n, 1) for t in self))

    def cat(self, other: Conditioning) -> Conditioning:
        return Conditioning(*(torch.cat([a, b], dim=0) for a, b in zip(self, other)))


class ConsistencyPolicy(nn.Module):
    """Consistency-model actor π(s, z) with its Karras noise schedule.

    Network: time ``SinEmb(t_dim)-Linear(t_dim,2t_dim)-Mish-Linear(2t_dim,t_dim)``;
    skill ``z' = Linear(z,1024)-LN-Tanh-Linear(1024,z)``; time/skill mix
    ``Linear(t‖z', 1024)-ReLU-Linear(1024, t_dim)``; observation embeddings
    ``Linear(repr,1024)-LN-Tanh-Linear(1024,512)`` of s and of s‖z'; trunk of
    three 1024 Mish layers over [s, s‖z', x, mix] and ``Linear(1024, A)``.
    Layers keep PyTorch's default init (CPQL's choice).
    """

    _sigmas: Tensor
    #: The authors evaluate with the stochastic sampler (fresh noise every step).
    eval_deterministic: ClassVar[bool] = False

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        z_dim: int = 50,
        hidden_dim: int = 1024,
        embed_dim: int = 512,
        t_dim: int = 50,
        sigma_data: float = SIGMA_DATA,
        sigma_min: float = SIGMA_MIN,
        sigma_max: float = SIGMA_MAX,
        rho: float = RHO,
        n_levels: int = N_LEVELS,
    ) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.z_dim = z_dim
        self.sigma_data = sigma_data
        self.sigma_min = sigma_min
        self.sigma_max = sigma_max
        self.rho = rho
        self.n_levels = n_levels
        self.register_buffer(
            "_sigmas", karras_sigmas(n_levels, sigma_min, sigma_max, rho), persistent=False
        )
        self.time_mlp = nn.Sequential(
            SinusoidalPosEmb(t_dim),
            nn.Linear(t_dim, 2 * t_dim),
            Mish(),
            nn.Linear(2 * t_dim, t_dim),
        )
        self.skill_net = mlp_ntanh(z_dim, hidden_dim, z_dim)
        self.mix_net = nn.Sequential(
            nn.Linear(t_dim + z_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, t_dim)
        )
        self.obs_net = mlp_ntanh(repr_dim, hidden_dim, embed_dim)
        self.obs_z_net = mlp_ntanh(repr_dim + z_dim, hidden_dim, embed_dim)
        self.trunk = nn.Sequential(
            nn.Linear(2 * embed_dim + action_dim + t_dim, hidden_dim),
            Mish(),
            nn.Linear(hidden_dim, hidden_dim),
            Mish(),
            nn.Linear(hidden_dim, hidden_dim),
            Mish(),
            nn.Linear(hidden_dim, action_dim),
        )

    # ----- schedule -------------------------------------------------------------
    def _apply(self, fn, recurse: bool = True):
        out = super()._apply(fn, recurse)
        # A cast re-derives σ from the float64 formula: a float32 schedule cast to float64
        # would keep its float32 rounding (1e-7 off the authors' float64 σ).
        self._sigmas = karras_sigmas(self.n_levels, self.sigma_min, self.sigma_max, self.rho,
                                     device=self._sigmas.device, dtype=self._sigmas.dtype)
        return out

    def sigmas(
        self, device: torch.device | None = None, dtype: torch.dtype = torch.float32
    ) -> Tensor:
        """The N training noise levels, descending from σ_max to σ_min."""
        return self._sigmas.to(device=device, dtype=dtype)

    def sampling_sigmas(
        self,
        n_steps: int = 1,
        device: torch.device | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> Tensor:
        """Noise levels visited by the multistep sampler: ``n_steps`` levels spread
        evenly (by index) over the schedule, starting at σ_max, never σ_min."""
        if not 1 <= n_steps <= self.n_levels - 1:
            raise ValueError(f"n_steps must be in [1, {self.n_levels - 1}], got {n_steps}")
        idx = torch.linspace(0, self.n_levels - 1, n_steps + 1)[:-1].round().long()
        return self._sigmas[idx.to(self._sigmas.device)].to(device=device, dtype=dtype)

    def scalings(self, sigma: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(c_skip, c_out, c_in) of the denoiser at noise level ``sigma``."""
        return consistency_scalings(sigma, self.sigma_data, self.sigma_min)

    # ----- network ----------------------------------------------------------------
    def condition(self, obs: Tensor, z: Tensor, obs_emb: Tensor | None = None,
                  null: bool = False) -> Conditioning:
        """The (s, z) embeddings of F; ``obs_emb`` reuses ``obs_net(obs)``. With ``null`` (z is
        the null skill) z' is the same for every row and computed once."""
        if obs_emb is None:
            obs_emb = self.obs_net(obs)
        z_p = self.skill_net(z[:1]).expand(z.shape[0], -1) if null else self.skill_net(z)
        return Conditioning(obs_emb, z_p, self.obs_z_net(torch.cat([obs, z_p], dim=-1)))

    def null_condition(self, obs: Tensor, cond: Conditioning) -> Conditioning:
        """:meth:`condition` for the null skill ∅, reusing ``cond``'s observation embedding."""
        zeros = obs.new_zeros(obs.shape[0], self.z_dim)
        return self.condition(obs, zeros, cond.obs_emb, null=True)

    def network(self, x_in: Tensor, t: Tensor, cond: Conditioning) -> Tensor:
        """Raw F(c_in·x, t, s, z), shape (B, A), for the (s, z) embeddings ``cond``."""
        mix = self.mix_net(torch.cat([self.time_mlp(t), cond.skill], dim=-1))
        return self.trunk(torch.cat([cond.obs_emb, cond.obs_z, x_in, mix], dim=-1))

    def denoise(
        self,
        x: Tensor,
        sigma: Tensor | float,
        obs: Tensor,
        z: Tensor,
        clip: bool = True,
        cond: Conditioning | None = None,
    ) -> Tensor:
        """g(x, σ) = clamp(c_out·F(c_in·x, 250·log(σ+1e-44)) + c_skip·x, −1, 1).

        ``sigma``: float or (B,) tensor. ``clip=False`` drops the clamp. ``cond`` reuses the
        (s, z) embeddings of :meth:`condition` (then ``obs`` and ``z`` are not read).
        """
        sigma = torch.as_tensor(sigma, device=x.device, dtype=x.dtype)
        sigma = sigma.expand(x.shape[0]) if sigma.ndim == 0 else sigma.reshape(-1)
        c_skip, c_out, c_in = self.scalings(sigma[:, None])
        t = 250.0 * torch.log(sigma + 1e-44)
        if cond is None:
            cond = self.condition(obs, z)
        out = c_out * self.network(c_in * x, t, cond) + c_skip * x
        return out.clamp(-1.0, 1.0) if clip else out

    def null_skill(self, z: Tensor) -> Tensor:
        """The unconditional skill ∅ (zeros shaped like ``z``)."""
        return torch.zeros_like(z)

    def guided_denoise(
        self, x: Tensor, sigma: Tensor | float, obs: Tensor, z: Tensor,
        omega: float = CFG_OMEGA, mix: str = "raw", cond: Conditioning | None = None,
        null_cond: Conditioning | None = None,
    ) -> Tensor:
        """CFG of :func:`cfg_combine` (clamped to [−1, 1]); both branches run as one batch.

        ``cond`` / ``null_cond``: the embeddings of (s, z) and (s, ∅), if already computed."""
        n = x.shape[0]
        if cond is None:
            cond = self.condition(obs, z)
        if null_cond is None:
            null_cond = self.null_condition(obs, cond)
        g = self.denoise(
            x.repeat(2, 1),
            sigma if not torch.is_tensor(sigma) or sigma.ndim == 0 else sigma.repeat(2),
            obs, z, clip=False, cond=cond.cat(null_cond),
        )
        return cfg_combine(g[:n], g[n:], omega, mix)

    def sample(
        self,
        obs: Tensor,
        z: Tensor,
        omega: float = CFG_OMEGA,
        generator: torch.Generator | None = None,
        n_steps: int = 1,
        mix: str = "raw",
        cond: Conditioning | None = None,
        null_cond: Conditioning | None = None,
    ) -> Tensor:
        """Action in [−1, 1] from x_T = σ_max·ε with CFG (``mix``: see :func:`cfg_combine`);
        differentiable (wrap in no_grad to act).

        ``n_steps > 1`` is consistency multistep sampling: after each
        denoise, noise back to the next level with ``√(σ² − σ_min²)·ε``.
        """
        shape = (obs.shape[0], self.action_dim)
        dev, dt = obs.device, obs.dtype
        sigmas = self.sampling_sigmas(n_steps, dev, dt)
        x = self.sigma_max * randn(shape, device=dev, dtype=dt, generator=generator)
        for k in range(n_steps):
            s = sigmas[k]
            if k > 0:
                noise = randn(shape, device=dev, dtype=dt, generator=generator)
                x = x + (s**2 - self.sigma_min**2).sqrt() * noise
            x = self.guided_denoise(x, s, obs, z, omega, mix, cond, null_cond)
        return x

    def bc_loss_per_sample(self, actions: Tensor, obs: Tensor, z: Tensor,
                           generator: torch.Generator | None = None,
                           cond: Conditioning | None = None) -> Tensor:
        """The behaviour-cloning term of the actor loss: the consistency loss, (B,)."""
        return consistency_loss_per_sample(self, actions, obs, z, generator, cond=cond)


def consistency_loss_per_sample(
    policy: ConsistencyPolicy,
    actions: Tensor,
    obs: Tensor,
    z: Tensor,
    generator: torch.Generator | None = None,
    target_policy: ConsistencyPolicy | None = None,
    cond: Conditioning | None = None,
) -> Tensor:
    """``λ(σ_n)·mean_A((g(a+σ_n ε, σ_n) − sg g(a+σ_{n+1} ε, σ_{n+1}))²)``, shape (B,).

    n ~ U{0..N−2} per sample, shared ε (drawn in that order from ``generator``).
    The stop-gradient target is the online policy unless ``target_policy``
    (CPQL's EMA copy) is given. ``cond``: the online policy's (s, z) embeddings, if known.
    """
    b = actions.shape[0]
    sig = policy.sigmas(actions.device, actions.dtype)
    n = randint(0, policy.n_levels - 1, (b,), device=actions.device, generator=generator)
    s_n, s_n1 = sig[n], sig[n + 1]
    eps = randn(actions.shape, device=actions.device, dtype=actions.dtype, generator=generator)
    pred = policy.denoise(actions + s_n[:, None] * eps, s_n, obs, z, cond=cond)
    with torch.no_grad():
        target_cond = cond.detach() if cond is not None and target_policy is None else None
        tgt = (target_policy or policy).denoise(actions + s_n1[:, None] * eps, s_n1, obs, z,
                                                cond=target_cond)
    return consistency_weight(s_n, policy.sigma_data) * (pred - tgt).pow(2).mean(dim=-1)


def consistency_loss(
    policy: ConsistencyPolicy,
    actions: Tensor,
    obs: Tensor,
    z: Tensor,
    generator: torch.Generator | None = None,
    target_policy: ConsistencyPolicy | None = None,
) -> Tensor:
    """Batch mean of :func:`consistency_loss_per_sample` (behaviour cloning of ``actions``)."""
    return consistency_loss_per_sample(policy, actions, obs, z, generator, target_policy).mean()


def normalized_q_loss(q: Tensor) -> Tensor:
    """``−mean(Q) / mean(|Q|).detach()``: scale-free policy-improvement term."""
    return -q.mean() / q.abs().mean().detach()


class ActorLoss(NamedTuple):
    loss: Tensor
    q_loss: Tensor
    cl_cond: Tensor
    cl_uncond: Tensor
    q: Tensor  # mean min-Q of the sampled action, detached
    action: Tensor  # the CFG sample (with grad)


def actor_loss(
    policy: ConsistencyPolicy,
    q_fn: Callable[[Tensor, Tensor, Tensor], Tensor],
    h: Tensor,
    z: Tensor,
    data_action: Tensor,
    lambda_cond: float = BC_WEIGHT,
    lambda_uncond: float = BC_WEIGHT,
    omega: float = CFG_OMEGA,
    z_perm: Tensor | None = None,
    generator: torch.Generator | None = None,
    cfg_mix: str = "raw",
    n_steps: int = 1,
) -> ActorLoss:
    """``−Q/|Q|.mean().detach() + λ1·CL(a_data; s, z) + λ2·CL(a_rand; s, ∅)``.

    Q = ``q_fn(h, a, z)`` (the representation's min(F1·z, F2·z), its weights frozen) at the
    CFG sample π(s, z); a_rand = π(s, z_perm) without grad (z_perm defaults to z in random
    order). The BC term CL is the policy's ``bc_loss_per_sample`` (the consistency loss;
    the denoising loss for a diffusion policy), ``n_steps`` its sampler's steps.

    Args:
        h: detached encoding of s (the actor does not train the encoder).
        data_action: dataset actions.
    """
    h = h.detach()
    # The (s, z), (s, ∅) and (s, z_perm) embeddings are computed once and shared by the CFG
    # sample, the random-skill sample and both consistency terms (same rows, same weights).
    cond = policy.condition(h, z)
    null_cond = policy.null_condition(h, cond)
    action = policy.sample(h, z, omega=omega, generator=generator, n_steps=n_steps, mix=cfg_mix,
                           cond=cond, null_cond=null_cond)
    q = q_fn(h, action, z)
    q_loss = normalized_q_loss(q)
    with torch.no_grad():
        if z_perm is None:
            perm = randperm(z.shape[0], device=z.device, generator=generator)
            z_perm = z[perm]
            skill = cond.skill[perm].detach()
            perm_cond = Conditioning(cond.obs_emb.detach(), skill,
                                     policy.obs_z_net(torch.cat([h, skill], dim=-1)))
        else:
            perm_cond = policy.condition(h, z_perm, cond.obs_emb.detach())
        a_rand = policy.sample(h, z_perm, omega=omega, generator=generator, n_steps=n_steps,
                               mix=cfg_mix, cond=perm_cond, null_cond=null_cond.detach())
    # Conditional and unconditional BC terms in one batch.
    n = h.shape[0]
    cl = policy.bc_loss_per_sample(
        torch.cat([data_action, a_rand], dim=0),
        h.repeat(2, 1),
        torch.cat([z, policy.null_skill(z)], dim=0),
        generator,
        cond=cond.cat(null_cond),
    )
    cl_cond, cl_uncond = cl[:n].mean(), cl[n:].mean()
    loss = q_loss + lambda_cond * cl_cond + lambda_uncond * cl_uncond
    return ActorLoss(loss, q_loss, cl_cond, cl_uncond, q.detach().mean(), action)
