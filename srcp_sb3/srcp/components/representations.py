"""Representations: what learns the successor representation and infers skills.

``sf`` is successor features ψ over a basic-feature learner φ (HILP, LAP, CL, AE, LRA-SR,
FDM: :mod:`~srcp_sb3.srcp.components.basic_features`); ``fb`` is forward-backward F, B.
Both own their networks and EMA targets and give the actor ``q(h, a, z) = min_k F_k·z``.
A model's ``features`` switch names the basic features, and the registry row that takes
them is its representation (:func:`representation_for`): ``"fb"`` is FB's own B.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from srcp_sb3.common.forward_backward import BackwardMap, fb_loss, orthonormality_loss
from srcp_sb3.common.hilbert import states_equal
from srcp_sb3.common.skills import (
    fb_infer_skill,
    goal_skill,
    infer_skill_from_rewards,
    mix_skills,
    mix_skills_from_features,
    normalize_skill,
    sample_skills,
)
from srcp_sb3.common.successor_features import (
    ForwardMap,
    pessimistic_q,
    sf_loss,
    sf_target,
    soft_update,
)
from srcp_sb3.common.torch_utils import randperm
from srcp_sb3.srcp.components.base import (
    DISCOUNT,
    NON_NEGATIVE,
    RATE,
    UNIT,
    Loss,
    Registry,
    TrainStep,
    check_config,
)
from srcp_sb3.srcp.components.basic_features import BASIC_FEATURES, FeaturesConfig


@dataclass(frozen=True)
class RepresentationConfig:
    """The representations' settings (each reads its own); the defaults are the authors'."""

    #: Successor-feature (and FB) discount (the paper states 0.99).
    sf_discount: float = 0.98
    #: Soft-update rate of the ψ/F (and B) targets.
    tau: float = 0.01
    #: Share of training skills taken from the basic features of the batch.
    mix_ratio: float = 0.5
    #: Regress only Q = ψ·z instead of all of ψ's dimensions.
    sf_q_loss_only: bool = False
    #: Multiply the discount by the dataset's per-transition ``discount``.
    use_dataset_discount: bool = True
    #: Detach the goal encoding in the φ loss (the authors' ``srcpc.py``).
    phi_detach_goal: bool = False
    #: Weight of FB's orthonormality loss.
    fb_ortho_coef: float = 1.0

    def __post_init__(self) -> None:
        check_config(self, {"sf_discount": DISCOUNT, "tau": RATE, "mix_ratio": UNIT,
                            "fb_ortho_coef": NON_NEGATIVE})


class Representation(nn.Module):
    """Interface: ψ/F with targets, the basic features, training skills and inference.

    Built as ``cls(repr_dim, action_dim, z_dim, net, config, features, features_config)``.
    """

    #: The encoding whose detached basic features give the training skills.
    skill_view: ClassVar[str]
    #: ``φ(s')ᵀz`` is the reward the skill z predicts (ψ over φ; not FB's B).
    predicts_reward: ClassVar[bool] = False
    #: Goal skills need the current observation as well as the goal.
    goal_needs_obs: ClassVar[bool] = False
    forward_map: ForwardMap

    def __init__(self, z_dim: int, config: RepresentationConfig) -> None:
        super().__init__()
        self.z_dim, self.config = z_dim, config

    @classmethod
    def feature_names(cls) -> tuple[str, ...]:
        """The ``features`` switch values this representation takes."""
        raise NotImplementedError

    @classmethod
    def describe_features(cls) -> str:
        """Those values, for an error message."""
        return " or ".join(repr(n) for n in cls.feature_names())

    @classmethod
    def features_lr_scale(cls, config: FeaturesConfig) -> float:
        """Learning-rate multiplier of the ``features`` optimiser (φ, or FB's B)."""
        raise NotImplementedError

    @property
    def mix_ratio(self) -> float:
        return self.config.mix_ratio

    def _discount(self, step: TrainStep) -> Tensor | None:
        return step.discount if self.config.use_dataset_discount else None

    @property
    def uses_goal(self) -> bool:
        """Whether the loss reads the goal (future) observation."""
        return False

    def encoder_views(self) -> tuple[str, ...]:
        """The encodings through which the SR losses train the encoder, when they do."""
        return ("obs",)

    def phi(self, h: Tensor) -> Tensor:
        """The basic features of encodings ``h``: φ(h) or B(h), (N, z_dim)."""
        raise NotImplementedError

    def _mix(self, z: Tensor, feats: Tensor, generator: torch.Generator | None) -> Tensor:
        raise NotImplementedError

    def training_skills(self, h: Tensor, generator: torch.Generator | None) -> Tensor:
        """z = √d·normalize(N(0, I)), a ``mix_ratio`` share replaced by the skills of the
        basic features of ``h`` (detached) in random order."""
        n = h.shape[0]
        z = sample_skills(n, self.z_dim, generator=generator, device=h.device, dtype=h.dtype)
        if self.mix_ratio <= 0:
            return z
        perm = randperm(n, device=h.device, generator=generator)
        with torch.no_grad():
            feats = self.phi(h[perm])
        return self._mix(z, feats, generator)

    def q(self, h: Tensor, action: Tensor, z: Tensor) -> Tensor:
        """``min(F1·z, F2·z)`` with F frozen: the value the actor climbs."""
        return pessimistic_q(self.forward_map, h, action, z)

    def loss(self, step: TrainStep) -> Loss:
        raise NotImplementedError

    def infer_skill(self, phi: Tensor, rewards: Tensor, quantile: float | None) -> Tensor:
        raise NotImplementedError

    def skill_for_goal(self, phi_s: Tensor | None, phi_g: Tensor) -> Tensor:
        raise ValueError(f"{type(self).__name__} has no goal-reaching skill.")

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        raise NotImplementedError

    def after_update(self) -> None:
        """Called after the representation's optimiser steps."""

    def update_targets(self) -> None:
        raise NotImplementedError

    def _forward_maps(self, h: Tensor, step: TrainStep) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Online F1, F2 at (s, a, z) and target F̄1, F̄2 at (s', a', z)."""
        with torch.no_grad():
            target = self.forward_map_target(step.h["next"], step.next_action, step.z)
        f1, f2 = self.forward_map(h, step.action, step.z)[:2]
        return f1, f2, target[0], target[1]


class SuccessorFeatures(Representation):
    """ψ(s, a, z) regressed onto ``φ(s') + γ·F̄_k(s', a', z)`` over a basic-feature learner."""

    skill_view = "next"

    predicts_reward = True
    goal_needs_obs = True

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: RepresentationConfig, features: str,
                 features_config: FeaturesConfig) -> None:
        super().__init__(z_dim, config)
        self.forward_map = ForwardMap(repr_dim, action_dim, z_dim, net["sf_hidden_dim"],
                                      net["sf_embed_dim"])
        self.forward_map_target = copy.deepcopy(self.forward_map).requires_grad_(False)
        learner = BASIC_FEATURES.get(features)
        self.features = learner(repr_dim, action_dim, z_dim, net["phi_hidden_dim"],
                                **learner.options(features_config))

    @classmethod
    def feature_names(cls) -> tuple[str, ...]:
        return BASIC_FEATURES.names()

    @classmethod
    def describe_features(cls) -> str:
        return f"one of {list(cls.feature_names())} (ψ over those basic features)"

    @classmethod
    def features_lr_scale(cls, config: FeaturesConfig) -> float:
        return config.phi_lr_scale

    @property
    def uses_goal(self) -> bool:
        return self.features.uses_goal

    def encoder_views(self) -> tuple[str, ...]:
        # The goal trains the encoder too unless detached (the authors' srcpc.py).
        detach = self.config.phi_detach_goal
        return ("obs", "goal") if self.uses_goal and not detach else ("obs",)

    def phi(self, h: Tensor) -> Tensor:
        return self.features.phi(h)

    def _mix(self, z: Tensor, feats: Tensor, generator: torch.Generator | None) -> Tensor:
        return mix_skills_from_features(z, feats, self.mix_ratio, generator)

    def loss(self, step: TrainStep) -> Loss:
        h, next_h = step.h["obs"], step.h["next"]
        f1, f2, tf1, tf2 = self._forward_maps(h, step)
        target = sf_target(self.features.phi(next_h), tf1, tf2, step.z,
                           self.config.sf_discount, self._discount(step))
        psi = sf_loss(f1, f2, target, step.z, q_only=self.config.sf_q_loss_only)
        goal = step.h.get("goal")
        is_goal = states_equal(step.batch["obs"], step.batch["goal"]) if self.uses_goal else None
        feat = self.features.loss(h, step.action, next_h, goal, is_goal)
        return Loss(psi + feat.total, {"sf_loss": psi, **feat.logs})

    def infer_skill(self, phi: Tensor, rewards: Tensor, quantile: float | None) -> Tensor:
        return infer_skill_from_rewards(phi, rewards, quantile)

    def skill_for_goal(self, phi_s: Tensor | None, phi_g: Tensor) -> Tensor:
        if not getattr(self.features, "metric", False):
            raise ValueError(
                f"Goal-reaching skills φ(g) − φ(s) need HILP's metric features; "
                f"{type(self.features).__name__} features have none.")
        if phi_s is None:
            raise ValueError("HILP goal skills need the current observation: obs=...")
        return goal_skill(phi_s.expand_as(phi_g), phi_g)

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        return {"sf": list(self.forward_map.parameters()),
                "features": list(self.features.parameters())}

    def after_update(self) -> None:
        self.features.after_update()

    def update_targets(self) -> None:
        soft_update(self.forward_map_target, self.forward_map, self.config.tau)
        self.features.update_targets()


class ForwardBackward(Representation):
    """FB: ``M = F(s, a, z)·B(s')ᵀ`` regressed onto ``γ·F̄(s', a', z)·B̄(s')ᵀ`` off-diagonal
    (``fb_ddpg.py``), with B's orthonormality loss."""

    skill_view = "obs"  # fb_ddpg.py mixes the skills of the current observations
    #: fb_ddpg.py trains B at the base learning rate (sf.py's ×5 is for φ).
    B_LR_SCALE = 1.0

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: RepresentationConfig, features: str = "fb",
                 features_config: FeaturesConfig | None = None) -> None:
        super().__init__(z_dim, config)
        self.forward_map = ForwardMap(repr_dim, action_dim, z_dim, net["sf_hidden_dim"],
                                      net["sf_embed_dim"])
        self.forward_map_target = copy.deepcopy(self.forward_map).requires_grad_(False)
        self.backward_map = BackwardMap(repr_dim, z_dim, net["backward_hidden_dim"])
        self.backward_map_target = copy.deepcopy(self.backward_map).requires_grad_(False)

    @classmethod
    def feature_names(cls) -> tuple[str, ...]:
        return ("fb",)

    @classmethod
    def features_lr_scale(cls, config: FeaturesConfig) -> float:
        return cls.B_LR_SCALE

    def phi(self, h: Tensor) -> Tensor:
        return self.backward_map(h)

    def _mix(self, z: Tensor, feats: Tensor, generator: torch.Generator | None) -> Tensor:
        return mix_skills(z, feats, self.mix_ratio, generator)

    def loss(self, step: TrainStep) -> Loss:
        f1, f2, tf1, tf2 = self._forward_maps(step.h["obs"], step)
        # The encoder is trained only through F(f(o)) (fb_ddpg.py): B sees detached s'.
        b_next = self.backward_map(step.h["next"])
        with torch.no_grad():
            target_b = self.backward_map_target(step.h["next"])
        fbl = fb_loss(f1, f2, b_next, tf1, tf2, target_b, self.config.sf_discount,
                      self._discount(step))
        ortho = orthonormality_loss(b_next)
        return Loss(fbl + self.config.fb_ortho_coef * ortho,
                    {"fb_loss": fbl, "ortho_loss": ortho})

    def infer_skill(self, phi: Tensor, rewards: Tensor, quantile: float | None) -> Tensor:
        return fb_infer_skill(phi, rewards)  # FB never filters rewards

    def skill_for_goal(self, phi_s: Tensor | None, phi_g: Tensor) -> Tensor:
        return normalize_skill(phi_g)

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        return {"sf": list(self.forward_map.parameters()),
                "features": list(self.backward_map.parameters())}

    def update_targets(self) -> None:
        soft_update(self.forward_map_target, self.forward_map, self.config.tau)
        soft_update(self.backward_map_target, self.backward_map, self.config.tau)


REPRESENTATIONS: Registry[type[Representation]] = Registry("representation")
REPRESENTATIONS.register("sf")(SuccessorFeatures)
REPRESENTATIONS.register("fb")(ForwardBackward)


def representation_for(features: str) -> str:
    """The representation whose registry row takes ``features``; a ValueError listing every
    valid value otherwise."""
    rows = [(name, REPRESENTATIONS.get(name)) for name in REPRESENTATIONS.names()]
    for name, cls in rows:
        if features in cls.feature_names():
            return name
    choices = " or ".join(cls.describe_features()
                          for _, cls in sorted(rows, key=lambda r: len(r[1].feature_names())))
    raise ValueError(f"features must be {choices}, got {features!r}.")
