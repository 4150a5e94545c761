"""Actors: how actions are chosen and trained, given the representation's Q.

Each actor is its network (so the state-dict keys are the network's) plus
``act(h, z, generator, noise)``, ``loss(h, z, data_action, q, generator)``,
``update_targets()`` and its evaluation mode ``eval_deterministic``. Every actor reads its
settings from one :class:`ActorConfig`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from srcp_sb3.common.consistency_policy import (
    BC_WEIGHT,
    CFG_OMEGA,
    N_LEVELS,
    RHO,
    SIGMA_DATA,
    SIGMA_MAX,
    SIGMA_MIN,
    ConsistencyPolicy,
    actor_loss,
    resolve_cfg_mix,
)
from srcp_sb3.common.ddpg_actor import NOISE_CLIP, NOISE_STD, DDPGActor, truncated_normal_action
from srcp_sb3.common.diffusion_policy import DiffusionPolicy
from srcp_sb3.srcp.components.base import (
    COUNT,
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    Loss,
    Range,
    Registry,
    check_config,
)

#: ``q(h, a, z)``: the representation's pessimistic Q with its weights frozen.
QFunction = Callable[[Tensor, Tensor, Tensor], Tensor]


@dataclass(frozen=True)
class ActorConfig:
    """The actors' settings (each actor reads its own); the defaults are the authors'."""

    #: Classifier-free guidance weight ω.
    cfg_omega: float = CFG_OMEGA
    #: Where guidance mixes the branches: ``"raw"`` (authors' ``cm1.py``) or ``"clamped"``
    #: (paper text).
    cfg_mix: str = "raw"
    #: Weights λ1, λ2 of the conditional and unconditional BC terms.
    lambda_cond: float = BC_WEIGHT
    lambda_uncond: float = BC_WEIGHT
    #: Denoiser calls per action of the diffusion actor.
    diffusion_steps: int = 1
    #: DDPG's truncated-normal training noise.
    ddpg_noise_std: float = NOISE_STD
    ddpg_noise_clip: float = NOISE_CLIP
    #: Consistency / diffusion noise schedule (Karras).
    n_noise_levels: int = N_LEVELS
    sigma_data: float = SIGMA_DATA
    sigma_min: float = SIGMA_MIN
    sigma_max: float = SIGMA_MAX
    rho: float = RHO

    def __post_init__(self) -> None:
        resolve_cfg_mix(self.cfg_mix)  # an unknown name fails here, listing the choices
        check_config(self, {
            "cfg_omega": FINITE, "lambda_cond": NON_NEGATIVE, "lambda_uncond": NON_NEGATIVE,
            "diffusion_steps": COUNT, "ddpg_noise_std": NON_NEGATIVE,
            "ddpg_noise_clip": NON_NEGATIVE, "n_noise_levels": Range(2, integer=True),
            "sigma_data": POSITIVE, "sigma_min": POSITIVE, "rho": POSITIVE,
            "sigma_max": Range(self.sigma_min if isinstance(self.sigma_min, float | int)
                               else 0.0, low_open=True)})


class Actor(nn.Module):
    """Interface of the actor components, built as ``cls(repr_dim, action_dim, z_dim, net,
    config)`` with ``net`` the policy's network sizes."""

    eval_deterministic: ClassVar[bool]
    #: With an encoder objective that is a ``baseline_encoder``, the authors' pure baseline.
    baseline_actor: ClassVar[bool] = False

    def __init__(self, config: ActorConfig) -> None:
        self.config = config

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


def _noise_schedule(config: ActorConfig) -> dict[str, Any]:
    return dict(sigma_data=config.sigma_data, sigma_min=config.sigma_min,
                sigma_max=config.sigma_max, rho=config.rho, n_levels=config.n_noise_levels)


class _GuidedActor(Actor):
    """Shared by the consistency and diffusion actors: CFG sampling, and the loss
    ``−Q/|Q| + λ1·BC(a_data; s, z) + λ2·BC(a_rand; s, ∅)`` with the actor's own BC term."""

    #: Denoiser calls per action.
    sample_steps: int = 1

    def _set_config(self, config: ActorConfig) -> None:
        Actor.__init__(self, config)
        self._mix = resolve_cfg_mix(config.cfg_mix)  # resolved once, not per step

    def act(self, h: Tensor, z: Tensor, generator: torch.Generator | None = None,
            noise: bool = True) -> Tensor:
        return self.sample(h, z, omega=self.config.cfg_omega, generator=generator,  # type: ignore[attr-defined]
                           mix=self._mix, n_steps=self.sample_steps)

    def loss(self, h: Tensor, z: Tensor, data_action: Tensor, q: QFunction,
             generator: torch.Generator | None = None) -> Loss:
        c = self.config
        al = actor_loss(self, q, h, z, data_action,  # type: ignore[arg-type]
                        lambda_cond=c.lambda_cond, lambda_uncond=c.lambda_uncond,
                        omega=c.cfg_omega, generator=generator, cfg_mix=self._mix,
                        n_steps=self.sample_steps)
        return Loss(al.loss, dict(q_loss=al.q_loss, bc_loss=al.cl_cond,
                                  bc_uncond_loss=al.cl_uncond, q=al.q))


class ConsistencyActor(_GuidedActor, ConsistencyPolicy):
    """SRCP's consistency policy with classifier-free guidance (one-step sampler)."""

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: ActorConfig) -> None:
        ConsistencyPolicy.__init__(
            self, repr_dim, action_dim, z_dim, net["actor_hidden_dim"], net["actor_embed_dim"],
            net["t_dim"], **_noise_schedule(config))
        self._set_config(config)


class DiffusionActor(_GuidedActor, DiffusionPolicy):
    """A denoising-diffusion policy on the same network and noise levels, sampled with
    ``diffusion_steps`` denoiser calls (the paper's actor study: 1 and 40)."""

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: ActorConfig) -> None:
        DiffusionPolicy.__init__(
            self, repr_dim, action_dim, z_dim, net["actor_hidden_dim"], net["actor_embed_dim"],
            net["t_dim"], **_noise_schedule(config))
        self._set_config(config)
        self.sample_steps = config.diffusion_steps


class DDPG(Actor, DDPGActor):
    """The baselines' deterministic actor μ(s, z), trained with truncated-normal noise
    (evaluated with its mean: ``DDPGActor.eval_deterministic``)."""

    baseline_actor = True

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: ActorConfig) -> None:
        DDPGActor.__init__(self, repr_dim, action_dim, z_dim, net["actor_hidden_dim"],
                           net["actor_embed_dim"])
        Actor.__init__(self, config)

    def act(self, h: Tensor, z: Tensor, generator: torch.Generator | None = None,
            noise: bool = True) -> Tensor:
        mu = self(h, z)
        if not noise:
            return mu
        return truncated_normal_action(mu, self.config.ddpg_noise_std,
                                       self.config.ddpg_noise_clip, generator)

    def loss(self, h: Tensor, z: Tensor, data_action: Tensor, q: QFunction,
             generator: torch.Generator | None = None) -> Loss:
        value = q(h, self.act(h, z, generator, noise=True), z)
        return Loss(-value.mean(), dict(q=value.mean()))


ACTORS: Registry[type[Actor]] = Registry("actor")
ACTORS.register("consistency")(ConsistencyActor)
ACTORS.register("ddpg")(DDPG)
ACTORS.register("diffusion")(DiffusionActor)
