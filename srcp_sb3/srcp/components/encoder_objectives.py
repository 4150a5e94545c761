"""Encoder objectives: what trains the encoder f.

``saliency_dynamics`` (SRCP's SE: the ICM on o and on the saliency-masked o_α), ``dynamics``
(the ICM alone), ``sr`` (the representation's own losses: "w/o SE", HILP, FB, SF-*),
``saliency_dynamics+sr`` (both, the authors' cheetah runs), ``taco`` / ``ptaco`` (temporal
contrastive losses) and ``none`` (a frozen encoder). Each owns its networks and returns its
loss; with ``sr_trains_encoder`` the encoder's step waits for the representation's loss.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from torch import Tensor, nn

from srcp_sb3.common.dynamics import (
    ICM,
    SALIENCY_BETA,
    icm_errors,
    representation_loss,
    std_floor_penalty,
)
from srcp_sb3.common.saliency import SALIENCY_QUANTILE
from srcp_sb3.common.temporal_contrastive import (
    PREMIER_TACO_WINDOW,
    TACO_HORIZON,
    TACOHeads,
    premier_taco_loss,
    taco_loss,
)
from srcp_sb3.srcp.components.base import (
    COUNT,
    NON_NEGATIVE,
    UNIT,
    Loss,
    Registry,
    TrainStep,
    check_config,
)


@dataclass(frozen=True)
class ObjectiveConfig:
    """The encoder objectives' settings (each reads its own); the defaults are the authors'."""

    #: Squared L2 dynamics errors (the paper's text) instead of plain norms (the code's).
    squared_rep_error: bool = False
    #: Weight β of the saliency-masked terms, and the saliency quantile that o_α keeps.
    saliency_beta: float = SALIENCY_BETA
    saliency_quantile: float = SALIENCY_QUANTILE
    #: TACO's K, and Premier-TACO's negative window W.
    taco_horizon: int = TACO_HORIZON
    taco_window: int = PREMIER_TACO_WINDOW
    #: Beyond the paper (0: off, the authors'): keep each dimension's spread of the encoding
    #: over the batch above this floor in the dynamics loss (``std_floor_penalty``).
    encoder_std_floor: float = 0.0

    def __post_init__(self) -> None:
        check_config(self, {"saliency_beta": NON_NEGATIVE, "saliency_quantile": UNIT,
                            "taco_horizon": COUNT, "taco_window": COUNT,
                            "encoder_std_floor": NON_NEGATIVE})


class EncoderObjective(nn.Module):
    """Interface, built as ``cls(repr_dim, action_dim, z_dim, net, config)``."""

    #: The observation's encoding carries encoder gradient.
    trains_encoder: ClassVar[bool] = True
    #: The representation's losses also train the encoder (its step is deferred to theirs).
    sr_trains_encoder: ClassVar[bool] = False
    uses_dynamics: ClassVar[bool] = False
    uses_saliency: ClassVar[bool] = False
    #: With a DDPG actor this is one of the authors' pure baselines (no trunk, no filter).
    baseline_encoder: ClassVar[bool] = False
    #: Extra dataset observations the objective reads (encoded without gradient): view name
    #: -> batch key.
    batch_views: ClassVar[dict[str, str]] = {}
    loss_name: ClassVar[str] = "rep_loss"

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: ObjectiveConfig) -> None:
        super().__init__()
        self.config = config

    @property
    def sample_options(self) -> dict[str, Any]:
        """Options the dataset's ``sample`` needs for this objective (e.g. action sequences)."""
        return {}

    def grad_views(self) -> tuple[str, ...]:
        """The views this objective trains the encoder through (besides ``extra_views``)."""
        return ("obs",) if self.trains_encoder else ()

    def extra_views(self, step: TrainStep, policy: Any) -> dict[str, Tensor]:
        """Observations built during the step (e.g. o_α), encoded with gradient."""
        return {}

    def loss(self, step: TrainStep) -> Loss | None:
        return None

    def param_groups(self) -> dict[str, list[nn.Parameter]]:
        """Trained with the encoder, by the encoder optimiser."""
        return {"encoder": list(self.parameters())}

    def update_targets(self) -> None:
        """No objective here keeps a target network."""


class SR(EncoderObjective):
    """The encoder is trained by the representation's losses only."""

    sr_trains_encoder = True
    baseline_encoder = True


class Frozen(EncoderObjective):
    """Nothing trains the encoder."""

    trains_encoder = False


class Dynamics(EncoderObjective):
    """ICM forward and inverse errors on f(o), f(o') detached (no target encoder)."""

    uses_dynamics = True

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: ObjectiveConfig) -> None:
        super().__init__(repr_dim, action_dim, z_dim, net, config)
        self.icm = ICM(repr_dim, action_dim, net["icm_hidden_dim"])

    def loss(self, step: TrainStep) -> Loss | None:
        fwd, inv = icm_errors(self.icm, step.h["obs"], step.action, step.h["next"],
                              self.config.squared_rep_error)
        return self._with_std_floor(step, Loss(fwd + inv, {"forward_error": fwd,
                                                           "inverse_error": inv}))

    def _with_std_floor(self, step: TrainStep, loss: Loss) -> Loss:
        floor = self.config.encoder_std_floor
        if floor <= 0:
            return loss
        penalty = std_floor_penalty(step.h["obs"], floor)
        return Loss(loss.total + penalty, {**loss.logs, "std_floor_penalty": penalty})


class SaliencyDynamics(Dynamics):
    """SRCP's SE: ``fwd(o) + inv(o) + β·(fwd(o_α) + inv(o_α))``, o_α keeping the pixels of a
    fresh view whose guided-backprop saliency of F1·z is in the top ``1 − quantile``."""

    uses_saliency = True

    def extra_views(self, step: TrainStep, policy: Any) -> dict[str, Tensor]:
        view = step.augment(step.batch["obs"])
        return {"masked": policy.saliency_obs(view, step.action, step.z,
                                              self.config.saliency_quantile, step.generator)}

    def loss(self, step: TrainStep) -> Loss | None:
        c = self.config
        rep = representation_loss(self.icm, step.h["obs"], step.h["masked"], step.action,
                                  step.h["next"], beta=c.saliency_beta,
                                  squared=c.squared_rep_error)
        return self._with_std_floor(step, Loss(rep.loss, {
            "forward_error": rep.forward, "inverse_error": rep.inverse,
            "forward_error_masked": rep.forward_masked,
            "inverse_error_masked": rep.inverse_masked}))


class SaliencyDynamicsSR(SaliencyDynamics):
    """The authors' cheetah variant: the SE and the SR losses both train the encoder."""

    sr_trains_encoder = True


class TACO(EncoderObjective):
    """TACO's temporal contrastive loss: InfoNCE between ``G(H(f(o_t)), u(a_t..a_{t+K−1}))``
    and ``H(f(o_{t+K}))`` (keys without gradient), in-batch negatives, bilinear score."""

    batch_views = {"obs_k": "obs_k"}
    baseline_encoder = True
    loss_name = "taco_loss"

    def __init__(self, repr_dim: int, action_dim: int, z_dim: int, net: dict[str, Any],
                 config: ObjectiveConfig) -> None:
        super().__init__(repr_dim, action_dim, z_dim, net, config)
        self.heads = self._heads(repr_dim, action_dim, net["taco_hidden_dim"])

    def _heads(self, repr_dim: int, action_dim: int, hidden: int) -> TACOHeads:
        return TACOHeads(repr_dim, action_dim, self.config.taco_horizon, 50, hidden)

    @property
    def sample_options(self) -> dict[str, Any]:
        return {"action_horizon": self.config.taco_horizon}

    def loss(self, step: TrainStep) -> Loss | None:
        query, key = self.heads(step.h["obs"], step.batch["action_seq"], step.h["obs_k"])
        loss = taco_loss(query, key, self.heads.weight)
        return Loss(loss)


class PremierTACO(TACO):
    """Premier-TACO: one negative per anchor from a window of ±``window`` steps around
    o_{t+K} in the same episode, dot-product score, logistic loss (its code's form)."""

    batch_views = {"obs_k": "obs_k", "negative": "negative_obs"}
    loss_name = "ptaco_loss"

    def _heads(self, repr_dim: int, action_dim: int, hidden: int) -> TACOHeads:
        return TACOHeads(repr_dim, action_dim, self.config.taco_horizon, 100, hidden,
                         action_tokenizer=False, bilinear=False)

    @property
    def sample_options(self) -> dict[str, Any]:
        return {"action_horizon": self.config.taco_horizon,
                "negative_window": self.config.taco_window}

    def loss(self, step: TrainStep) -> Loss | None:
        query, key = self.heads(step.h["obs"], step.batch["action_seq"], step.h["obs_k"])
        negative = self.heads.key(step.h["negative"]).detach()
        return Loss(premier_taco_loss(query, key, negative))


ENCODER_OBJECTIVES: Registry[type[EncoderObjective]] = Registry("encoder_loss")
ENCODER_OBJECTIVES.register("saliency_dynamics")(SaliencyDynamics)
ENCODER_OBJECTIVES.register("dynamics")(Dynamics)
ENCODER_OBJECTIVES.register("sr")(SR)
ENCODER_OBJECTIVES.register("saliency_dynamics+sr")(SaliencyDynamicsSR)
ENCODER_OBJECTIVES.register("taco")(TACO)
ENCODER_OBJECTIVES.register("ptaco")(PremierTACO)
ENCODER_OBJECTIVES.register("none")(Frozen)
