"""What a model is made of: three registry rows and each component's settings.

A :class:`ComponentSpec` is built once, from the ``SRCP`` keywords, and read by the policy
that builds the components. Each setting has one home, a field of one component's frozen
config (:data:`SETTINGS` says which), and one default, that field's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from srcp_sb3.srcp.components.actors import ACTORS, Actor, ActorConfig
from srcp_sb3.srcp.components.basic_features import FeaturesConfig
from srcp_sb3.srcp.components.encoder_objectives import (
    ENCODER_OBJECTIVES,
    EncoderObjective,
    ObjectiveConfig,
)
from srcp_sb3.srcp.components.representations import (
    REPRESENTATIONS,
    Representation,
    RepresentationConfig,
    representation_for,
)

#: The config fields of a spec, by the config class they hold.
_CONFIG_FIELDS = {"objective_config": ObjectiveConfig,
                  "representation_config": RepresentationConfig,
                  "features_config": FeaturesConfig, "actor_config": ActorConfig}
#: Every component setting (an ``SRCP`` keyword) -> the spec field whose config holds it.
SETTINGS: dict[str, str] = {f.name: where for where, cls in _CONFIG_FIELDS.items()
                            for f in dataclasses.fields(cls)}
#: The three switches -> their attribute names on a model (``model.features_type`` etc.).
SWITCHES = {"encoder_loss": "encoder_loss", "features": "features_type", "actor": "actor_type"}


@dataclass(frozen=True)
class ComponentSpec:
    """The encoder objective, the basic features (which choose the representation) and the
    actor by registry name, with each one's settings."""

    encoder_loss: str
    features: str
    actor: str
    objective_config: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    representation_config: RepresentationConfig = field(default_factory=RepresentationConfig)
    features_config: FeaturesConfig = field(default_factory=FeaturesConfig)
    actor_config: ActorConfig = field(default_factory=ActorConfig)

    def __post_init__(self) -> None:
        # An unknown name fails here, before anything is built, with the valid choices.
        representation_for(self.features)
        ENCODER_OBJECTIVES.check(self.encoder_loss)
        ACTORS.check(self.actor)
        if self.features_config.phi_input_norm and self.features != "hilp":
            raise ValueError(f"phi_input_norm standardises what HILP's φ nets read; "
                             f"features={self.features!r} has none: use features='hilp' or "
                             "drop phi_input_norm.")

    @classmethod
    def from_settings(cls, encoder_loss: str, features: str, actor: str,
                      **settings: Any) -> ComponentSpec:
        """A spec from the switches and component settings by keyword (``cfg_omega=...``);
        an unknown keyword fails with the valid ones."""
        return cls(encoder_loss, features, actor).replace(**settings)

    def replace(self, **changes: Any) -> ComponentSpec:
        """A copy with switches (by argument or attribute name) and settings changed."""
        switches = {k: changes.pop(k) for k in list(changes) if k in SWITCHES}
        switches.update({k: changes.pop(v) for k, v in SWITCHES.items() if v in changes})
        unknown = sorted(set(changes) - set(SETTINGS))
        if unknown:
            raise TypeError(f"Unknown component settings {unknown}; valid: {sorted(SETTINGS)}.")
        configs = {where: dataclasses.replace(
            getattr(self, where), **{k: v for k, v in changes.items() if SETTINGS[k] == where})
            for where in _CONFIG_FIELDS}
        return dataclasses.replace(self, **switches, **configs)

    def setting(self, name: str) -> Any:
        """The value of one setting or switch, by its ``SRCP`` keyword."""
        if name in SETTINGS:
            return getattr(getattr(self, SETTINGS[name]), name)
        return getattr(self, name)

    # ----- registry rows ------------------------------------------------------------------
    @property
    def representation(self) -> str:
        """The representation's registry name (``"sf"`` or ``"fb"``), from ``features``."""
        return representation_for(self.features)

    @property
    def objective_class(self) -> type[EncoderObjective]:
        return ENCODER_OBJECTIVES.get(self.encoder_loss)

    @property
    def representation_class(self) -> type[Representation]:
        return REPRESENTATIONS.get(self.representation)

    @property
    def actor_class(self) -> type[Actor]:
        return ACTORS.get(self.actor)

    @property
    def authors_baseline(self) -> bool:
        """One of the authors' pure baselines (HILP, FB, SF-*, HILP-TACO: an encoder trained
        without the dynamics loss, a DDPG actor), which they ran without the encoder trunk
        and without the reward filter of skill inference."""
        return self.objective_class.baseline_encoder and self.actor_class.baseline_actor

    def lr_scales(self) -> dict[str, float]:
        """Default learning-rate multiplier per optimiser (φ learns ×5; FB's B does not)."""
        return {"encoder": 1.0, "sf": 1.0, "actor": 1.0,
                "features": self.representation_class.features_lr_scale(self.features_config)}

    def build(self, repr_dim: int, action_dim: int, z_dim: int,
              net: dict[str, Any]) -> tuple[EncoderObjective, Representation, Actor]:
        """The three components, built in this order (it fixes the initial weights' draws)."""
        objective = self.objective_class(repr_dim, action_dim, z_dim, net, self.objective_config)
        representation = self.representation_class(repr_dim, action_dim, z_dim, net,
                                                    self.representation_config, self.features,
                                                    self.features_config)
        actor = self.actor_class(repr_dim, action_dim, z_dim, net, self.actor_config)
        return objective, representation, actor

