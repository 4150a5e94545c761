"""SRCP policies: every network of the agent in one SB3 ``BasePolicy``.

``CnnPolicy`` (pixel observations, DrQ CNN encoder) and ``MlpPolicy`` (state
vectors, MLP encoder) hold the same components:

- ``encoder`` f(o) and, when the encoder is trained by the dynamics loss, the ``icm``;
- ``forward_map`` ψ / F(h, a, z) with its EMA ``forward_map_target``;
- basic features: ``features`` (HILP φ1/φ2 with their targets) or ``backward_map``
  B (FB, with ``backward_map_target``);
- ``actor``: a :class:`ConsistencyPolicy` (CFG sampling) or a :class:`DDPGActor`;
- the current skill z used by ``predict`` (part of the state dict).

Architecture switches (``features``, ``actor``, ``encoder_trunk``...) are set by
the :class:`~srcp_sb3.srcp.srcp.SRCP` constructor; hidden sizes come from
``policy_kwargs``.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.type_aliases import Schedule
from torch import Tensor, nn

from srcp_sb3.common.consistency_policy import ConsistencyPolicy
from srcp_sb3.common.ddpg_actor import DDPGActor, truncated_normal_action
from srcp_sb3.common.dynamics import ICM
from srcp_sb3.common.encoder import PixelEncoder, StateEncoder, random_shift
from srcp_sb3.common.forward_backward import BackwardMap
from srcp_sb3.common.hilbert import HilbertFeatures
from srcp_sb3.common.saliency import (
    apply_saliency_mask,
    guided_attribution,
    saliency_mask,
    sf_q_value,
)
from srcp_sb3.common.successor_features import ForwardMap

FEATURES = ("hilp", "fb")
ACTORS = ("consistency", "ddpg")

#: Seed of the noise ``predict(..., deterministic=True)`` uses for the consistency sampler.
DETERMINISTIC_NOISE_SEED = 0


def _space_error(policy: str, space: spaces.Space, why: str) -> ValueError:
    return ValueError(f"{policy} cannot be used with the observation space {space}: {why}")


class SRCPPolicy(BasePolicy):
    """All SRCP networks, their optimizers and the skill used for acting.

    :param observation_space: observation space (checked by ``check_observation_space``).
    :param action_space: a bounded 1-D ``Box``.
    :param lr_schedule: learning-rate schedule; optimizers start at ``lr_schedule(1)``.
    :param z_dim: skill / feature dimension d.
    :param features: ``"hilp"`` (HILP φ + successor features ψ) or ``"fb"`` (forward-backward).
    :param actor: ``"consistency"`` (consistency policy + CFG) or ``"ddpg"``.
    :param use_icm: build the ICM dynamics model (needed by the dynamics encoder loss).
    :param encoder_trunk: pixel encoder with the ``Linear-LN-Tanh`` trunk (``repr_dim``)
        or the flat conv features (authors' HILP/FB).
    :param repr_dim: representation size with a trunk (pixels) or of the state MLP encoder.
    :param n_filters: conv filters; ``n_conv_layers``: conv layers (pixels).
    :param channels_last: run the convolutions channels-last (pixels).
    :param encoder_hidden_dim: hidden size of the state MLP encoder.
    :param encoder_identity: states only: use the state itself as the representation.
    :param icm_hidden_dim: ICM hidden size.
    :param sf_hidden_dim, sf_embed_dim: ψ / F hidden and embedding sizes.
    :param phi_hidden_dim: HILP φ hidden size; ``backward_hidden_dim``: FB's B hidden size.
    :param actor_hidden_dim, actor_embed_dim, t_dim: actor sizes (``t_dim``: consistency
        time embedding).
    :param n_noise_levels, sigma_data, sigma_min, sigma_max, rho: consistency noise schedule.
    :param cfg_omega: classifier-free guidance weight ω used for every consistency sample.
    :param cfg_mix: ``"raw"`` (authors: mix unclamped branches, clamp once) or ``"clamped"``.
    :param ddpg_noise_std, ddpg_noise_clip: truncated-normal action noise of the DDPG actor.
    :param lr_scales: learning-rate multiplier per optimizer name (``encoder``, ``sf``,
        ``features``, ``actor``); HILP φ defaults to ×5.
    :param optimizer_class, optimizer_kwargs: optimizer (Adam) and its extra arguments.
    """

    forward_map_target: ForwardMap

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        *,
        z_dim: int = 50,
        features: str = "hilp",
        actor: str = "consistency",
        use_icm: bool = True,
        encoder_trunk: bool = True,
        repr_dim: int = 512,
        n_filters: int = 32,
        n_conv_layers: int = 4,
        channels_last: bool = False,
        encoder_hidden_dim: int = 1024,
        encoder_identity: bool = False,
        icm_hidden_dim: int = 1024,
        sf_hidden_dim: int = 1024,
        sf_embed_dim: int = 512,
        phi_hidden_dim: int = 512,
        backward_hidden_dim: int = 512,
        actor_hidden_dim: int = 1024,
        actor_embed_dim: int = 512,
        t_dim: int = 50,
        n_noise_levels: int = 40,
        sigma_data: float = 0.5,
        sigma_min: float = 0.002,
        sigma_max: float = 80.0,
        rho: float = 7.0,
        cfg_omega: float = 3.0,
        cfg_mix: str = "raw",
        ddpg_noise_std: float = 0.2,
        ddpg_noise_clip: float = 0.3,
        lr_scales: dict[str, float] | None = None,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.check_observation_space(observation_space)
        check_action_space(action_space)
        if features not in FEATURES:
            raise ValueError(f"features must be one of {FEATURES}, got {features!r}")
        if actor not in ACTORS:
            raise ValueError(f"actor must be one of {ACTORS}, got {actor!r}")
        if z_dim < 1:
            raise ValueError(f"z_dim must be positive, got {z_dim}")
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,  # actions come out in [-1, 1]; predict rescales to the box
            normalize_images=False,  # the encoder does obs/255 - 0.5 itself
        )
        self.z_dim = z_dim
        self.features_type = features
        self.actor_type = actor
        self.cfg_omega = cfg_omega
        self.cfg_mix = cfg_mix
        self.ddpg_noise_std = ddpg_noise_std
        self.ddpg_noise_clip = ddpg_noise_clip
        self.action_dim = int(np.prod(action_space.shape))
        self.net_kwargs = dict(
            z_dim=z_dim,
            features=features,
            actor=actor,
            use_icm=use_icm,
            encoder_trunk=encoder_trunk,
            repr_dim=repr_dim,
            n_filters=n_filters,
            n_conv_layers=n_conv_layers,
            channels_last=channels_last,
            encoder_hidden_dim=encoder_hidden_dim,
            encoder_identity=encoder_identity,
            icm_hidden_dim=icm_hidden_dim,
            sf_hidden_dim=sf_hidden_dim,
            sf_embed_dim=sf_embed_dim,
            phi_hidden_dim=phi_hidden_dim,
            backward_hidden_dim=backward_hidden_dim,
            actor_hidden_dim=actor_hidden_dim,
            actor_embed_dim=actor_embed_dim,
            t_dim=t_dim,
            n_noise_levels=n_noise_levels,
            sigma_data=sigma_data,
            sigma_min=sigma_min,
            sigma_max=sigma_max,
            rho=rho,
            cfg_omega=cfg_omega,
            cfg_mix=cfg_mix,
            ddpg_noise_std=ddpg_noise_std,
            ddpg_noise_clip=ddpg_noise_clip,
            lr_scales=dict(lr_scales or {}),
        )
        self._skill: Tensor | None = None

        a = self.action_dim
        self.encoder = self.make_encoder()
        r = self.encoder.repr_dim
        self.repr_dim = r
        self.icm = ICM(r, a, icm_hidden_dim) if use_icm else None
        self.forward_map = ForwardMap(r, a, z_dim, sf_hidden_dim, sf_embed_dim)
        self.forward_map_target = copy.deepcopy(self.forward_map).requires_grad_(False)
        self.features: HilbertFeatures | None = None
        self.backward_map: BackwardMap | None = None
        self.backward_map_target: BackwardMap | None = None
        if features == "hilp":
            self.features = HilbertFeatures(r, z_dim, phi_hidden_dim)
        else:
            self.backward_map = BackwardMap(r, z_dim, backward_hidden_dim)
            self.backward_map_target = copy.deepcopy(self.backward_map).requires_grad_(False)
        self.actor: ConsistencyPolicy | DDPGActor
        if actor == "consistency":
            self.actor = ConsistencyPolicy(
                r,
                a,
                z_dim,
                actor_hidden_dim,
                actor_embed_dim,
                t_dim,
                sigma_data=sigma_data,
                sigma_min=sigma_min,
                sigma_max=sigma_max,
                rho=rho,
                n_levels=n_noise_levels,
            )
        else:
            self.actor = DDPGActor(r, a, z_dim, actor_hidden_dim, actor_embed_dim)
        self._build_optimizers(lr_schedule)

    # ----- construction ---------------------------------------------------------------
    @classmethod
    def check_observation_space(cls, observation_space: spaces.Space) -> None:
        """Raise a ValueError if this policy cannot encode ``observation_space``."""
        raise NotImplementedError

    def make_encoder(self) -> nn.Module:
        raise NotImplementedError

    @property
    def is_pixel(self) -> bool:
        return isinstance(self.encoder, PixelEncoder)

    @property
    def n_frames(self) -> int:
        """Stacked frames per pixel observation (channels / 3 when divisible)."""
        c = self.observation_space.shape[0]
        return c // 3 if c % 3 == 0 else 1

    def _build_optimizers(self, lr_schedule: Schedule) -> None:
        lr = lr_schedule(1)
        default_scales = {"encoder": 1.0, "sf": 1.0, "actor": 1.0}
        default_scales["features"] = 5.0 if self.features_type == "hilp" else 1.0
        scales = {**default_scales, **self.net_kwargs["lr_scales"]}
        unknown = set(scales) - set(default_scales)
        if unknown:
            raise ValueError(f"lr_scales has unknown optimizer names {sorted(unknown)}")

        opt_kwargs = dict(self.optimizer_kwargs)
        if self.optimizer_class is torch.optim.Adam and not {"fused", "foreach"} & set(opt_kwargs):
            # One kernel per step instead of ~10 passes over 25M parameters: ~30% of a CPU step.
            opt_kwargs["fused"] = True

        def make(name: str, *modules: nn.Module | None) -> torch.optim.Optimizer | None:
            params = [p for m in modules if m is not None for p in m.parameters()]
            if not params:
                return None
            opt = self.optimizer_class(params, lr=lr * scales[name], **opt_kwargs)
            for group in opt.param_groups:
                group["lr_scale"] = scales[name]
            return opt

        # None where a component has no parameters (e.g. an identity state encoder).
        self.encoder_optimizer = make("encoder", self.encoder, self.icm)
        self.sf_optimizer = make("sf", self.forward_map)
        self.features_optimizer = make("features", self.features, self.backward_map)
        self.actor_optimizer = make("actor", self.actor)

    @property
    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The optimizers that exist, by attribute name."""
        names = ("encoder_optimizer", "sf_optimizer", "features_optimizer", "actor_optimizer")
        return {n: getattr(self, n) for n in names if getattr(self, n) is not None}

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(self.net_kwargs)
        data.update(
            lr_schedule=self._dummy_schedule,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    # ----- skill ----------------------------------------------------------------------
    @property
    def skill(self) -> np.ndarray | None:
        """The skill ``predict`` conditions on: ``(z_dim,)`` or ``(n_envs, z_dim)``."""
        return None if self._skill is None else self._skill.cpu().numpy()

    def set_skill(self, z: np.ndarray | Tensor | None, n_envs: int | None = None) -> None:
        """Store the skill; ``None`` clears it. Raises ValueError on a bad shape or value."""
        if z is None:
            self._skill = None
            return
        if torch.is_tensor(z):
            z = z.detach().cpu().numpy()
        try:
            t = torch.as_tensor(np.asarray(z, dtype=np.float32))
        except (TypeError, ValueError) as e:
            raise ValueError(f"the skill must be a real array, got {type(z).__name__}") from e
        expected = f"({self.z_dim},)" + (f" or ({n_envs}, {self.z_dim})" if n_envs else "")
        ok_1d = t.ndim == 1 and t.shape[0] == self.z_dim
        rows_ok = t.ndim == 2 and (n_envs is None or t.shape[0] in (1, n_envs))
        ok_2d = rows_ok and t.shape[1] == self.z_dim
        if not (ok_1d or ok_2d):
            raise ValueError(
                f"the skill must have shape {expected} (z_dim={self.z_dim}), got {tuple(t.shape)}"
            )
        if not torch.isfinite(t).all():
            raise ValueError("the skill contains NaN or inf")
        self._skill = t.clone()

    def get_extra_state(self) -> dict[str, Any]:
        return {"skill": self._skill}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        skill = state.get("skill") if isinstance(state, dict) else None
        self._skill = None if skill is None else torch.as_tensor(skill).float().cpu().clone()

    def skill_for_batch(self, n: int, device: torch.device) -> Tensor:
        """The stored skill as an (n, z_dim) tensor on ``device``."""
        if self._skill is None:
            raise RuntimeError(
                "No skill set: call model.set_skill(z) first, e.g. with "
                "z = model.infer_skill(task=...) or model.skill_for_goal(goal_obs, obs)."
            )
        z = self._skill.to(device)
        if z.ndim == 1 or z.shape[0] == 1:
            return z.reshape(1, -1).expand(n, -1)
        if z.shape[0] != n:
            raise ValueError(
                f"the skill has {z.shape[0]} rows (one per env) but {n} observations were given"
            )
        return z

    # ----- building blocks used by the algorithm ------------------------------------------
    def augment(self, obs: Tensor, generator: torch.Generator | None, pad: int) -> Tensor:
        """DrQ random shift for pixels (a fresh shift per call); states pass through."""
        if self.is_pixel and pad > 0:
            return random_shift(obs, pad, generator)
        return obs

    def encode(self, *batches: Tensor) -> tuple[Tensor, ...]:
        """Encode several batches with one encoder pass (per-sample layers only)."""
        if len(batches) <= 1:
            return tuple(self.encoder(b) for b in batches)
        sizes = [b.shape[0] for b in batches]
        return tuple(self.encoder(torch.cat(batches, dim=0)).split(sizes, dim=0))

    def basic_features(self, h: Tensor) -> Tensor:
        """φ(h) = φ1(h) − running mean (HILP) or B(h) (FB)."""
        if self.features is not None:
            return self.features(h)
        assert self.backward_map is not None
        return self.backward_map(h)

    def saliency_obs(
        self,
        obs: Tensor,
        action: Tensor,
        z: Tensor,
        quantile: float = 0.9,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """o_α: guided-backprop saliency of ``F1(f(o), a, z)ᵀz`` → keep top pixels → fill.

        For pixels the mask is per stacked frame over ``max_RGB |attr|``; for states it is
        over the state dimensions. One guided forward/backward pass; no parameter grads.
        """
        z = z.detach()

        def q_fn(x: Tensor) -> Tensor:
            return sf_q_value(self.forward_map, self.encoder(x), action, z)

        attr = guided_attribution(obs, q_fn, (self.encoder, self.forward_map))
        if self.is_pixel:
            mask = saliency_mask(attr, n_frames=self.n_frames, quantile=quantile)
        else:
            flat = attr.reshape(attr.shape[0], 1, 1, -1)
            mask = saliency_mask(flat, n_frames=1, quantile=quantile).reshape(attr.shape)
        return apply_saliency_mask(obs.detach(), mask, generator=generator)

    def act(
        self,
        h: Tensor,
        z: Tensor,
        generator: torch.Generator | None = None,
        noise: bool = True,
    ) -> Tensor:
        """π(h, z) in [-1, 1]: a CFG consistency sample, or μ(h, z) (+ truncated noise)."""
        if isinstance(self.actor, ConsistencyPolicy):
            return self.actor.sample(h, z, omega=self.cfg_omega, generator=generator,
                                     mix=self.cfg_mix)
        mu = self.actor(h, z)
        if not noise:
            return mu
        return truncated_normal_action(mu, self.ddpg_noise_std, self.ddpg_noise_clip, generator)

    # ----- acting -----------------------------------------------------------------------
    @property
    def eval_deterministic(self) -> bool:
        """How the actor acts at evaluation by its authors: DDPG with its mean (True), the
        consistency sampler stochastically (False)."""
        return bool(self.actor.eval_deterministic)

    def forward(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: Tensor, deterministic: bool = False) -> Tensor:  # type: ignore[override]
        obs = observation
        z = self.skill_for_batch(obs.shape[0], obs.device)
        h = self.encoder(obs)
        generator = None
        if deterministic:
            generator = torch.Generator(device=h.device).manual_seed(DETERMINISTIC_NOISE_SEED)
        return self.act(h, z.to(h.dtype), generator=generator, noise=not deterministic)


def check_action_space(action_space: spaces.Space) -> None:
    if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
        raise ValueError(f"SRCP needs a 1-D continuous Box action space, got {action_space}")
    if not np.all(np.isfinite(action_space.low)) or not np.all(np.isfinite(action_space.high)):
        raise ValueError(f"SRCP needs a bounded action space, got {action_space}")


class CnnPolicy(SRCPPolicy):
    """SRCP policy for channel-first uint8 image observations (e.g. (9, 64, 64) stacks)."""

    @classmethod
    def check_observation_space(cls, observation_space: spaces.Space) -> None:
        if not isinstance(observation_space, spaces.Box):
            raise _space_error("CnnPolicy", observation_space, "it needs a Box image space")
        if not is_image_space(observation_space, check_channels=False):
            raise _space_error(
                "CnnPolicy",
                observation_space,
                "it needs a 3-D uint8 image space with bounds 0..255 "
                "(use MlpPolicy for state vectors)",
            )
        if not is_image_space_channels_first(observation_space):
            raise _space_error(
                "CnnPolicy", observation_space, "images must be channel-first (C, H, W)"
            )

    def make_encoder(self) -> nn.Module:
        k = self.net_kwargs
        return PixelEncoder(
            tuple(self.observation_space.shape),
            n_filters=k["n_filters"],
            n_layers=k["n_conv_layers"],
            trunk=k["encoder_trunk"],
            repr_dim=k["repr_dim"],
            channels_last=k["channels_last"],
        )


class MlpPolicy(SRCPPolicy):
    """SRCP policy for flat state-vector observations (an MLP replaces the CNN)."""

    @classmethod
    def check_observation_space(cls, observation_space: spaces.Space) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            why = "it needs a 1-D Box of state features"
            if isinstance(observation_space, spaces.Box) and len(observation_space.shape) == 3:
                why += " (use CnnPolicy for images)"
            raise _space_error("MlpPolicy", observation_space, why)
        if not np.issubdtype(observation_space.dtype, np.floating):
            raise _space_error("MlpPolicy", observation_space, "state features must be floats")

    def make_encoder(self) -> nn.Module:
        k = self.net_kwargs
        return StateEncoder(
            int(self.observation_space.shape[0]),
            repr_dim=k["repr_dim"],
            hidden_dim=k["encoder_hidden_dim"],
            identity=k["encoder_identity"],
        )
