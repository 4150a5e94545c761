"""SRCP policies: every network of the agent in one SB3 ``BasePolicy``.

``CnnPolicy`` (pixel observations, DrQ CNN encoder) and ``MlpPolicy`` (state
vectors, MLP encoder) hold the same components (:mod:`srcp_sb3.srcp.components`):

- ``encoder`` f(o);
- ``objective``: what trains the encoder (e.g. the ICM of the saliency dynamics loss);
- ``representation``: ψ over basic features φ, or FB's F and B, with their targets;
- ``actor``: consistency (CFG), DDPG or diffusion;
- the current skill z used by ``predict`` (part of the state dict).

Which components, and their settings, come from the model's
:class:`~srcp_sb3.srcp.components.spec.ComponentSpec`; hidden sizes from ``policy_kwargs``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.type_aliases import Schedule
from torch import Tensor, nn

from srcp_sb3.common.encoder import PixelEncoder, StateEncoder, fused_encode, random_shift
from srcp_sb3.common.saliency import SALIENCY_QUANTILE, saliency_masked_obs
from srcp_sb3.common.successor_features import ForwardMap
from srcp_sb3.srcp.components.actors import Actor
from srcp_sb3.srcp.components.base import COUNT
from srcp_sb3.srcp.components.encoder_objectives import EncoderObjective
from srcp_sb3.srcp.components.representations import Representation
from srcp_sb3.srcp.components.spec import ComponentSpec

#: Seed of the noise ``predict(..., deterministic=True)`` uses for the consistency sampler.
DETERMINISTIC_NOISE_SEED = 0
#: State-dict prefixes of models saved before the components (srcp ≤ 0.4): old -> new.
_OLD_KEYS = {"icm.": "objective.icm.", "forward_map.": "representation.forward_map.",
             "forward_map_target.": "representation.forward_map_target.",
             "features.": "representation.features.",
             "backward_map.": "representation.backward_map.",
             "backward_map_target.": "representation.backward_map_target."}


def _space_error(policy: str, space: spaces.Space, why: str) -> ValueError:
    return ValueError(f"{policy} cannot be used with the observation space {space}: {why}")


class SRCPPolicy(BasePolicy):
    """All SRCP networks, their optimizers and the skill used for acting.

    :param observation_space: observation space (checked by ``check_observation_space``).
    :param action_space: a bounded 1-D ``Box``.
    :param lr_schedule: learning-rate schedule; optimizers start at ``lr_schedule(1)``.
    :param z_dim: skill / feature dimension d.
    :param components: the encoder objective, representation and actor with their settings.
    :param encoder_trunk: pixel encoder with the ``Linear-LN-Tanh`` trunk (``repr_dim``)
        or the flat conv features (authors' HILP/FB).
    :param repr_dim: representation size with a trunk (pixels) or of the state MLP encoder.
    :param n_filters: conv filters; ``n_conv_layers``: conv layers (pixels).
    :param channels_last: run the convolutions channels-last (pixels).
    :param encoder_hidden_dim: hidden size of the state MLP encoder.
    :param encoder_identity: states only: use the state itself as the representation.
    :param icm_hidden_dim: ICM hidden size; ``taco_hidden_dim``: TACO's G hidden size.
    :param sf_hidden_dim, sf_embed_dim: ψ / F hidden and embedding sizes.
    :param phi_hidden_dim: HILP φ hidden size; ``backward_hidden_dim``: FB's B hidden size.
    :param actor_hidden_dim, actor_embed_dim, t_dim: actor sizes (``t_dim``: consistency
        time embedding).
    :param lr_scales: learning-rate multiplier per optimizer name (``encoder``, ``sf``,
        ``features``, ``actor``), over the components' defaults (HILP φ: ×5).
    :param optimizer_class, optimizer_kwargs: optimizer (Adam) and its extra arguments.
    """

    objective: EncoderObjective
    representation: Representation
    actor: Actor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        *,
        z_dim: int = 50,
        components: ComponentSpec,
        encoder_trunk: bool = True,
        repr_dim: int = 512,
        n_filters: int = 32,
        n_conv_layers: int = 4,
        channels_last: bool = False,
        encoder_hidden_dim: int = 1024,
        encoder_identity: bool = False,
        icm_hidden_dim: int = 1024,
        taco_hidden_dim: int = 1024,
        sf_hidden_dim: int = 1024,
        sf_embed_dim: int = 512,
        phi_hidden_dim: int = 512,
        backward_hidden_dim: int = 512,
        actor_hidden_dim: int = 1024,
        actor_embed_dim: int = 512,
        t_dim: int = 50,
        lr_scales: dict[str, float] | None = None,
        optimizer_class: type[torch.optim.Optimizer] = torch.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.check_observation_space(observation_space)
        check_action_space(action_space)
        sizes = dict(z_dim=z_dim, repr_dim=repr_dim, n_filters=n_filters,
                     n_conv_layers=n_conv_layers, encoder_hidden_dim=encoder_hidden_dim,
                     icm_hidden_dim=icm_hidden_dim, taco_hidden_dim=taco_hidden_dim,
                     sf_hidden_dim=sf_hidden_dim, sf_embed_dim=sf_embed_dim,
                     phi_hidden_dim=phi_hidden_dim, backward_hidden_dim=backward_hidden_dim,
                     actor_hidden_dim=actor_hidden_dim, actor_embed_dim=actor_embed_dim,
                     t_dim=t_dim)
        for name, size in sizes.items():  # before torch's "negative dimension" traceback
            COUNT.check(name, size)
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,  # actions come out in [-1, 1]; predict rescales to the box
            normalize_images=False,  # the encoder does obs/255 - 0.5 itself
        )
        self.z_dim = z_dim
        self.components = components
        self.action_dim = int(np.prod(action_space.shape))
        self.net_kwargs = dict(
            z_dim=z_dim,
            components=components,
            encoder_trunk=encoder_trunk,
            repr_dim=repr_dim,
            n_filters=n_filters,
            n_conv_layers=n_conv_layers,
            channels_last=channels_last,
            encoder_hidden_dim=encoder_hidden_dim,
            encoder_identity=encoder_identity,
            icm_hidden_dim=icm_hidden_dim,
            taco_hidden_dim=taco_hidden_dim,
            sf_hidden_dim=sf_hidden_dim,
            sf_embed_dim=sf_embed_dim,
            phi_hidden_dim=phi_hidden_dim,
            backward_hidden_dim=backward_hidden_dim,
            actor_hidden_dim=actor_hidden_dim,
            actor_embed_dim=actor_embed_dim,
            t_dim=t_dim,
            lr_scales=dict(lr_scales or {}),
        )
        self._skill: Tensor | None = None

        a = self.action_dim
        self.encoder = self.make_encoder()
        r = self.encoder.repr_dim
        self.repr_dim = r
        # Built in this order (encoder, objective, ψ/F, φ/B, actor): it fixes the init draws.
        self.objective, self.representation, self.actor = components.build(
            r, a, z_dim, self.net_kwargs)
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
        default_scales = self.components.lr_scales()
        scales = {**default_scales, **self.net_kwargs["lr_scales"]}
        unknown = set(scales) - set(default_scales)
        if unknown:
            raise ValueError(f"lr_scales has unknown optimizer names {sorted(unknown)}")

        opt_kwargs = dict(self.optimizer_kwargs)
        if self.optimizer_class is torch.optim.Adam and not {"fused", "foreach"} & set(opt_kwargs):
            # One kernel per step instead of ~10 passes over 25M parameters: ~30% of a CPU step.
            opt_kwargs["fused"] = True

        groups: dict[str, list[nn.Parameter]] = {"encoder": list(self.encoder.parameters())}
        for component in (self.objective, self.representation, self.actor):
            for name, params in component.param_groups().items():
                groups.setdefault(name, []).extend(params)

        def make(name: str) -> torch.optim.Optimizer | None:
            params = groups.get(name, [])
            if not params:
                return None
            opt = self.optimizer_class(params, lr=lr * scales[name], **opt_kwargs)
            for group in opt.param_groups:
                group["lr_scale"] = scales[name]
            return opt

        # None where a component has no parameters (e.g. an identity state encoder).
        self.encoder_optimizer = make("encoder")
        self.sf_optimizer = make("sf")
        self.features_optimizer = make("features")
        self.actor_optimizer = make("actor")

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
            a = np.asarray(z, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(f"the skill must be a real array, got {type(z).__name__}") from e
        if np.abs(a[np.isfinite(a)]).max(initial=0.0) > np.finfo(np.float32).max:
            # Checked before the cast, which would warn and make them inf.
            raise ValueError("the skill has values beyond float32's range (±3.4e38)")
        t = torch.as_tensor(a.astype(np.float32))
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
        return fused_encode(self.encoder, *batches)

    @property
    def forward_map(self) -> ForwardMap:
        """ψ / F: the map whose F1·z the saliency attributes."""
        return self.representation.forward_map

    def basic_features(self, h: Tensor) -> Tensor:
        """The representation's basic features of ``h``: φ(h) (ψ) or B(h) (FB)."""
        return self.representation.phi(h)

    def load_state_dict(self, state_dict: Any, strict: bool = True, assign: bool = False) -> Any:
        """``nn.Module.load_state_dict``; also reads the keys of models saved before the
        components (``icm.*``, ``forward_map.*``, ``features.*``, ``backward_map.*``)."""
        renamed = {}
        for key, value in state_dict.items():
            for old, new in _OLD_KEYS.items():
                if key.startswith(old):
                    key = new + key[len(old):]
                    break
            renamed[key] = value
        return super().load_state_dict(renamed, strict=strict, assign=assign)

    def saliency_obs(
        self,
        obs: Tensor,
        action: Tensor,
        z: Tensor,
        quantile: float = SALIENCY_QUANTILE,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """o_α of this policy's encoder and F1 (:func:`~srcp_sb3.common.saliency.
        saliency_masked_obs`): pixels masked per stacked frame, states per dimension."""
        return saliency_masked_obs(self.encoder, self.forward_map, obs, action, z,
                                   n_frames=self.n_frames if self.is_pixel else 1,
                                   quantile=quantile, generator=generator)

    def act(
        self,
        h: Tensor,
        z: Tensor,
        generator: torch.Generator | None = None,
        noise: bool = True,
    ) -> Tensor:
        """π(h, z) in [-1, 1]: the actor's sample (DDPG: μ(h, z), plus noise if ``noise``)."""
        return self.actor.act(h, z, generator, noise)

    # ----- acting -----------------------------------------------------------------------
    @property
    def eval_deterministic(self) -> bool:
        """How the actor acts at evaluation by its authors: DDPG with its mean (True), the
        consistency and diffusion samplers stochastically (False)."""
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
