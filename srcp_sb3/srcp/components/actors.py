"""Actors: how actions are chosen and trained, given the representation's Q.

Each actor is its network (so the state-dict keys are the network's) plus
``act(h, z, generator, noise)``, ``loss(h, z, data_action, q, generator)``,
``update_targets()`` and its evaluation mode ``eval_deterministic``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from srcp_sb3.common.consistency_policy import ConsistencyPolicy, actor_loss
from srcp_sb3.common.ddpg_actor import DDPGActor, truncated_normal_action
from srcp_sb3.common.diffusion_policy import DiffusionPolicy
from srcp_sb3.srcp.components.base import Loss, Registry

#: ``q(h, a, z)``: the representation's pessimistic Q with its weights frozen.
QFunction = Callable[[Tensor, Tensor, Tensor], Tensor]


class Actor(nn.Module):
    """Interface of the actor components, built as ``cls(repr_dim, action_dim, z_dim, net,
    **options)`` with ``net`` the policy's network sizes."""

    eval_deterministic: ClassVar[bool]

    def act(self, h: Tensor, z: Tensor, generator: torch.Generator | None = None,
            noise: bool = True) -> Tensor:
        raise NotImplementedError

    def loss(self, h: Tensor, z: Tensor, data_action: Tensor, q: QFunction,
             generator: torch.Generator | None = None) -> Loss:
        raise NotImplementedError

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        return {"actor": list(self.parameters())}

    def update_targets(self) -> None:
        """No actor keeps a target network (CPQL's EMA target is not in the authors' code)."""


class _GuidedActor(Actor):
    """Shared by the consistency and diffusion actors: CFG sampling, and the loss
    ``−Q/|Q| + λ1·BC(a_data; s, z) + λ2·BC(a_rand; s, ∅)`` with the actor's own BC term."""

    def _set_options(self, cfg_omega: float = 3.0, cfg_mix: str = "raw",
                     lambda_cond: float = 0.2, lambda_uncond: float = 0.2,
                     sample_steps: int = 1) -> None:
        self.cfg_omega, self.cfg_mix = cfg_omega, cfg_mix
        self.lambda_cond, self.lambda_uncond = lambda_cond, lambda_uncond
        self.sample_steps = sample_steps

    def act(self, h: Tensor, z: Tensor, generator: torch.Generator | None = None,
            noise: bool = True) -> Tensor:
        return self.sample(h, z, omega=self.cfg_omega, generator=generator,  # type: ignore[attr-defined]
                           mix=self.cfg_mix, n_steps=self.sample_steps)

    def loss(self, h: Tensor, z: Tensor, data_action: Tensor, q: QFunction,
             generator: torch.Generator | None = None) -> Loss:
        al = actor_loss(self, q, h, z, data_action,  # type: ignore[arg-type]
                        lambda_cond=self.lambda_cond, lambda_uncond=self.lambda_uncond,
                        omega=self.cfg_omega, generator=generator, cfg_mix=self.cfg_mix,
                        n_steps=self.sample_steps)
        return Loss(al.loss, dict(q_loss=al.q_loss, bc_loss=al.cl_cond,
                                  bc_uncond_loss=al.cl_uncond, q=al.q))


class ConsistencyActor(_GuidedActor, ConsistencyPolicy):
    """SRCP's consistency policy with classifier-free guidance (one-step sampler)."""

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any], *,
                 cfg_omega: float = 3.0, cfg_mix: str = "raw", lambda_cond: float = 0.2,
                 lambda_uncond: float = 0.2) -> None:
        ConsistencyPolicy.__init__(
            self, repr_dim, action_dim, z_dim, net["actor_hidden_dim"], net["actor_embed_dim"],
            net["t_dim"], sigma_data=net["sigma_data"], sigma_min=net["sigma_min"],
            sigma_max=net["sigma_max"], rho=net["rho"], n_levels=net["n_noise_levels"])
        self._set_options(cfg_omega, cfg_mix, lambda_cond, lambda_uncond)


class DiffusionActor(_GuidedActor, DiffusionPolicy):
    """A denoising-diffusion policy on the same network and noise levels, sampled with
    ``diffusion_steps`` denoiser calls (the paper's actor study: 1 and 40)."""

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any], *,
                 diffusion_steps: int = 1, cfg_omega: float = 3.0, cfg_mix: str = "raw",
                 lambda_cond: float = 0.2, lambda_uncond: float = 0.2) -> None:
        if diffusion_steps < 1:
            raise ValueError(f"diffusion_steps must be at least 1, got {diffusion_steps}")
        DiffusionPolicy.__init__(
            self, repr_dim, action_dim, z_dim, net["actor_hidden_dim"], net["actor_embed_dim"],
            net["t_dim"], sigma_data=net["sigma_data"], sigma_min=net["sigma_min"],
            sigma_max=net["sigma_max"], rho=net["rho"], n_levels=net["n_noise_levels"])
        self._set_options(cfg_omega, cfg_mix, lambda_cond, lambda_uncond, diffusion_steps)


class DDPG(Actor, DDPGActor):
    """The baselines' deterministic actor μ(s, z), trained with truncated-normal noise
    (evaluated with its mean: ``DDPGActor.eval_deterministic``)."""

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 noise_std: float = 0.2, noise_clip: float = 0.3) -> None:
        DDPGActor.__init__(self, repr_dim, action_dim, z_dim, net["actor_hidden_dim"],
                           net["actor_embed_dim"])
        self.noise_std, self.noise_clip = noise_std, noise_clip

    def act(self, h: Tensor, z: Tensor, generator: torch.Generator | None = None,
            noise: bool = True) -> Tensor:
        mu = self(h, z)
        if not noise:
            return mu
        return truncated_normal_action(mu, self.noise_std, self.noise_clip, generator)

    def loss(self, h: Tensor, z: Tensor, data_action: Tensor, q: QFunction,
             generator: torch.Generator | None = None) -> Loss:
        value = q(h, self.act(h, z, generator, noise=True), z)
        return Loss(-value.mean(), dict(q=value.mean()))


ACTORS: Registry[type[Actor]] = Registry("actor")
ACTORS.register("consistency")(ConsistencyActor)
ACTORS.register("ddpg")(DDPG)
ACTORS.register("diffusion")(DiffusionActor)
