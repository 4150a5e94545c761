"""Basic features φ(s) for successor features ψ: HILP and the authors' ``sf.py`` learners.

Every learner maps an encoder representation h to φ(h) of size z_dim (ψ's target, the
training-skill mixing and lstsq skill inference use it) and has its own loss. Attribute
names follow the authors' (``feature_net``, ``mu_net``, ``decoder``, ...) so their
``feature_learner`` state dicts line up with ours; HILP keeps :class:`HilbertFeatures`' keys.
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from srcp_sb3.common.basic_features import (
    autoencoder_loss,
    contrastive_feature_loss,
    fdm_loss,
    laplacian_loss,
    lra_sr_loss,
)
from srcp_sb3.common.forward_backward import orthonormality_loss
from srcp_sb3.common.hilbert import HilbertFeatures, hilbert_feature_loss, hilbert_phi_net
from srcp_sb3.common.skills import normalize_skill
from srcp_sb3.common.successor_features import soft_update
from srcp_sb3.common.torch_utils import mlp, weight_init
from srcp_sb3.srcp.components.base import (
    DISCOUNT,
    POSITIVE,
    RATE,
    UNIT,
    Loss,
    Registry,
    check_config,
)

__all__ = [
    "BASIC_FEATURES",
    "AutoEncoderFeatures",
    "BasicFeatures",
    "ContrastiveFeatures",
    "FeaturesConfig",
    "HILPFeatures",
    "L2Output",
    "LaplacianFeatures",
    "LowRankSRFeatures",
    "TransitionFeatures",
]


@dataclass(frozen=True)
class FeaturesConfig:
    """The basic-feature learners' settings (each reads its own, :meth:`BasicFeatures.options`);
    the defaults are the authors'."""

    #: HILP's value discount γ_h and expectile τ.
    hilp_discount: float = 0.96
    expectile: float = 0.5
    #: Soft-update rate of φ's targets, and the momentum of HILP's running mean of φ.
    phi_tau: float = 0.005
    phi_mean_momentum: float = 0.995
    #: The learners' learning-rate multiplier (``sf.py``'s ``lr_coef``).
    phi_lr_scale: float = 5.0
    #: Soft-update HILP's and LRA-SR's φ targets inside the loss, before the optimiser step,
    #: as ``sf.py`` does; False moves them after the step, with the other targets (the
    #: targets phase of ``SRCP.train``; srcp 0.3's behaviour).
    phi_targets_in_loss: bool = True
    #: Beyond the paper (off: the authors'): HILP's φ nets read the encoding standardised
    #: per dimension by running batch statistics (momentum ``phi_mean_momentum``), so a
    #: shrinking spread of the encoding does not shrink φ's input.
    phi_input_norm: bool = False

    def __post_init__(self) -> None:
        check_config(self, {"hilp_discount": DISCOUNT, "expectile": DISCOUNT, "phi_tau": RATE,
                            "phi_mean_momentum": UNIT, "phi_lr_scale": POSITIVE})


class BasicFeatures(nn.Module):
    """A feature learner: ``phi(h)`` for downstream use and ``loss(...)`` to train it.

    Subclasses take their options as keyword-only arguments; leftovers fail here.
    """

    uses_goal: ClassVar[bool] = False  # loss() needs h_goal (the future/goal view)

    @classmethod
    def options(cls, config: FeaturesConfig) -> dict[str, Any]:
        """This learner's keyword options, read from a model's :class:`FeaturesConfig`."""
        return {}

    def __init__(
        self, repr_dim: int, action_dim: int, z_dim: int, hidden_dim: int = 512, **options: Any
    ) -> None:
        super().__init__()
        self._set_sizes(repr_dim, action_dim, z_dim, hidden_dim, options)

    def _set_sizes(
        self, repr_dim: int, action_dim: int, z_dim: int, hidden_dim: int, options: dict
    ) -> None:
        if options:
            params = inspect.signature(type(self).__init__).parameters.values()
            valid = [p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY]
            raise TypeError(f"{type(self).__name__} got unknown options {sorted(options)}; "
                            f"valid: {valid}.")
        self.repr_dim, self.action_dim = repr_dim, action_dim
        self.z_dim, self.hidden_dim = z_dim, hidden_dim

    def forward(self, h: Tensor) -> Tensor:
        return self.phi(h)

    def phi(self, h: Tensor) -> Tensor:
        """Features used downstream, shape (B, z_dim)."""
        raise NotImplementedError

    def loss(
        self,
        h_obs: Tensor,
        action: Tensor,
        h_next: Tensor,
        h_goal: Tensor | None,
        is_goal: Tensor | None,
    ) -> Loss:
        """The learner's loss; ``h_next`` arrives detached, ``is_goal`` is (B,) bool s == g."""
        raise NotImplementedError

    def after_update(self) -> None:
        """Called after the optimizer step."""

    def update_targets(self) -> None:
        """Soft-update the learner's own EMA targets."""

    def _goal(self, h_goal: Tensor | None) -> Tensor:
        if h_goal is None:
            raise ValueError(f"{type(self).__name__}.loss needs h_goal (the future view).")
        return h_goal


class L2Output(nn.Module):
    """``√d·normalize(x)`` along the last dim (the authors' ``"L2"`` layer)."""

    def forward(self, x: Tensor) -> Tensor:
        return normalize_skill(x)


def _phi_net(in_dim: int, z_dim: int, hidden_dim: int, l2: bool = True) -> nn.Sequential:
    """``Linear-LN-Tanh-Linear-ReLU-Linear`` (orthogonal init), then ``√d·normalize`` if
    ``l2``; flat, so its keys are the authors' ``mlp`` keys (0, 1, 3, 5)."""
    net = hilbert_phi_net(in_dim, z_dim, hidden_dim)
    return nn.Sequential(*net, L2Output()) if l2 else net


def _relu_mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    """``Linear-ReLU-Linear-ReLU-Linear``, orthogonal init (authors' decoders)."""
    net = mlp(in_dim, hidden_dim, out_dim)
    net.apply(weight_init)
    return net


class _L2Features(BasicFeatures):
    """Learners whose φ is one ``feature_net`` with the L2 output."""

    def __init__(
        self, repr_dim: int, action_dim: int, z_dim: int, hidden_dim: int = 512, **options: Any
    ) -> None:
        super().__init__(repr_dim, action_dim, z_dim, hidden_dim, **options)
        self.feature_net = _phi_net(repr_dim, z_dim, hidden_dim)

    def phi(self, h: Tensor) -> Tensor:
        return self.feature_net(h)


class LaplacianFeatures(_L2Features):
    """LAP: φ(s) close to φ(s'), orthonormal over the batch."""

    def loss(self, h_obs: Tensor, action: Tensor, h_next: Tensor, h_goal: Tensor | None,
             is_goal: Tensor | None) -> Loss:
        phi, next_phi = self.feature_net(torch.cat([h_obs, h_next])).split(h_obs.shape[0])
        total = laplacian_loss(phi, next_phi)
        with torch.no_grad():
            ortho = orthonormality_loss(phi)
        return Loss(total, {"phi_loss": total, "ortho_loss": ortho})


class ContrastiveFeatures(_L2Features):
    """CL: φ(s) and μ(s_future) contrasted over the batch (the future view is h_goal)."""

    uses_goal = True

    def __init__(
        self, repr_dim: int, action_dim: int, z_dim: int, hidden_dim: int = 512, **options: Any
    ) -> None:
        super().__init__(repr_dim, action_dim, z_dim, hidden_dim, **options)
        self.mu_net = _phi_net(repr_dim, z_dim, hidden_dim)

    def loss(self, h_obs: Tensor, action: Tensor, h_next: Tensor, h_goal: Tensor | None,
             is_goal: Tensor | None) -> Loss:
        total = contrastive_feature_loss(self.feature_net(h_obs), self.mu_net(self._goal(h_goal)))
        return Loss(total, {"phi_loss": total})


class AutoEncoderFeatures(_L2Features):
    """AE: a decoder reconstructs h from φ(h)."""

    def __init__(
        self, repr_dim: int, action_dim: int, z_dim: int, hidden_dim: int = 512, **options: Any
    ) -> None:
        super().__init__(repr_dim, action_dim, z_dim, hidden_dim, **options)
        self.decoder = _relu_mlp(z_dim, hidden_dim, repr_dim)

    def loss(self, h_obs: Tensor, action: Tensor, h_next: Tensor, h_goal: Tensor | None,
             is_goal: Tensor | None) -> Loss:
        # The target is h_obs itself, not detached (as the authors').
        total = autoencoder_loss(self.decoder(self.feature_net(h_obs)), h_obs)
        return Loss(total, {"phi_loss": total})


class _MovingTargets:
    """EMA targets moved after the optimiser step (``update_targets``), or with
    ``targets_in_loss`` right after each loss, before the step, as the authors' ``sf.py``."""

    targets_in_loss: bool = FeaturesConfig.phi_targets_in_loss

    def soft_update_all(self) -> None:
        raise NotImplementedError

    def _loss_done(self) -> None:
        if self.targets_in_loss:
            with torch.no_grad():
                self.soft_update_all()

    def update_targets(self) -> None:
        if not self.targets_in_loss:
            with torch.no_grad():
                self.soft_update_all()


class LowRankSRFeatures(_MovingTargets, _L2Features):
    """LRA-SR (``svd_sr``): the successor representation factored as φ(s)·μ(s')ᵀ.

    Options: ``discount`` (0.99), ``target_tau`` (0.01) of the EMA targets of φ and μ,
    ``targets_in_loss`` (:class:`_MovingTargets`).
    """

    @classmethod
    def options(cls, config: FeaturesConfig) -> dict[str, Any]:
        # A model has always passed γ_h and φ's target rate here (srcp ≤ 0.3 matched the
        # signature); kept so saved models train on unchanged.
        return {"discount": config.hilp_discount, "target_tau": config.phi_tau,
                "targets_in_loss": config.phi_targets_in_loss}

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        z_dim: int,
        hidden_dim: int = 512,
        *,
        discount: float = 0.99,
        target_tau: float = 0.01,
        targets_in_loss: bool = FeaturesConfig.phi_targets_in_loss,
        **options: Any,
    ) -> None:
        super().__init__(repr_dim, action_dim, z_dim, hidden_dim, **options)
        self.discount, self.target_tau = discount, target_tau
        self.targets_in_loss = targets_in_loss
        self.mu_net = _phi_net(repr_dim, z_dim, hidden_dim, l2=False)
        self.target_feature_net = copy.deepcopy(self.feature_net).requires_grad_(False)
        self.target_mu_net = copy.deepcopy(self.mu_net).requires_grad_(False)

    def loss(self, h_obs: Tensor, action: Tensor, h_next: Tensor, h_goal: Tensor | None,
             is_goal: Tensor | None) -> Loss:
        phi = self.feature_net(h_obs)
        with torch.no_grad():
            target_phi, target_mu = self.target_feature_net(h_next), self.target_mu_net(h_next)
            ortho = orthonormality_loss(phi)
        total = lra_sr_loss(phi, self.mu_net(h_next), target_phi, target_mu, self.discount)
        self._loss_done()
        return Loss(total, {"phi_loss": total, "ortho_loss": ortho})

    def soft_update_all(self) -> None:
        soft_update(self.target_feature_net, self.feature_net, self.target_tau)
        soft_update(self.target_mu_net, self.mu_net, self.target_tau)


class TransitionFeatures(_L2Features):
    """FDM (``transition``): a forward model predicts h(s') from (φ(s), a)."""

    def __init__(
        self, repr_dim: int, action_dim: int, z_dim: int, hidden_dim: int = 512, **options: Any
    ) -> None:
        super().__init__(repr_dim, action_dim, z_dim, hidden_dim, **options)
        self.forward_dynamic_net = _relu_mlp(z_dim + action_dim, hidden_dim, repr_dim)

    def loss(self, h_obs: Tensor, action: Tensor, h_next: Tensor, h_goal: Tensor | None,
             is_goal: Tensor | None) -> Loss:
        phi = self.feature_net(h_obs)
        pred = self.forward_dynamic_net(torch.cat([phi, action.to(phi.dtype)], dim=-1))
        total = fdm_loss(pred, h_next)
        return Loss(total, {"phi_loss": total})


class HILPFeatures(_MovingTargets, BasicFeatures, HilbertFeatures):
    """HILP: :class:`HilbertFeatures` (same state-dict keys) behind this interface.

    ``phi = φ1 − running_mean``. Options: ``discount`` γ_h (0.96), ``expectile`` (0.5),
    ``target_tau`` (0.005), ``mean_momentum`` (0.995) of the running mean,
    ``targets_in_loss`` (:class:`_MovingTargets`), ``input_norm``: φ1 and φ2 (and their
    targets) read ``(h − μ)/σ``, the encoding standardised per dimension by running batch
    statistics (buffers ``input_mean``/``input_var``, set from the first batch, then
    updated with ``mean_momentum`` after each step).
    """

    uses_goal = True
    #: V(s, g) = −‖φ(s) − φ(g)‖ is a metric: goal skills φ(g) − φ(s) are defined.
    metric = True

    @classmethod
    def options(cls, config: FeaturesConfig) -> dict[str, Any]:
        return {"discount": config.hilp_discount, "expectile": config.expectile,
                "target_tau": config.phi_tau, "mean_momentum": config.phi_mean_momentum,
                "targets_in_loss": config.phi_targets_in_loss,
                "input_norm": config.phi_input_norm}

    def __init__(
        self,
        repr_dim: int,
        action_dim: int,
        z_dim: int,
        hidden_dim: int = 512,
        *,
        discount: float = FeaturesConfig.hilp_discount,
        expectile: float = FeaturesConfig.expectile,
        target_tau: float = FeaturesConfig.phi_tau,
        mean_momentum: float = FeaturesConfig.phi_mean_momentum,
        targets_in_loss: bool = FeaturesConfig.phi_targets_in_loss,
        input_norm: bool = FeaturesConfig.phi_input_norm,
        **options: Any,
    ) -> None:
        # HilbertFeatures.__init__ sets up the nn.Module; BasicFeatures.__init__ would redo it.
        HilbertFeatures.__init__(self, repr_dim, z_dim, hidden_dim)
        self._set_sizes(repr_dim, action_dim, z_dim, hidden_dim, options)
        self.discount, self.expectile = discount, expectile
        self.target_tau, self.mean_momentum = target_tau, mean_momentum
        self.targets_in_loss, self.input_norm = targets_in_loss, input_norm
        if input_norm:  # only then: the authors' state-dict keys stay as they are
            self.register_buffer("input_mean", torch.zeros(repr_dim))
            self.register_buffer("input_var", torch.ones(repr_dim))
            self.register_buffer("input_seen", torch.zeros((), dtype=torch.bool))
        self._last_phi1: Tensor | None = None
        self._last_h: Tensor | None = None

    def phi_input(self, h: Tensor) -> Tensor:
        """What φ's nets read: ``h``, or with ``input_norm`` ``h`` standardised."""
        if not self.input_norm:
            return h
        return (h - self.input_mean) * torch.rsqrt(self.input_var + 1e-5)

    def phi(self, h: Tensor) -> Tensor:
        return HilbertFeatures.forward(self, self.phi_input(h))

    def loss(self, h_obs: Tensor, action: Tensor, h_next: Tensor, h_goal: Tensor | None,
             is_goal: Tensor | None) -> Loss:
        if is_goal is None:
            raise ValueError("HILPFeatures.loss needs is_goal (s == g per sample).")
        if self.input_norm and not bool(self.input_seen):
            self._update_input_stats(h_obs, momentum=0.0)  # the first batch's statistics
        norm = self.phi_input
        hl = hilbert_feature_loss(
            self, norm(h_obs), norm(h_next), norm(self._goal(h_goal)), is_goal, self.discount,
            self.expectile
        )
        self._last_phi1, self._last_h = hl.phi1_obs, h_obs.detach()
        self._loss_done()
        return Loss(hl.loss, {
            "phi_loss": hl.loss,
            "phi_value": hl.value,
            "phi_advantage": hl.advantage.mean(),
            "goal_reached": is_goal.float().mean(),
        })

    def after_update(self) -> None:
        # φ1(obs) from before the step, as the authors (their EMA runs inside the loss).
        if self._last_phi1 is not None:
            self.update_running_mean(self._last_phi1, self.mean_momentum)
            self._last_phi1 = None
        if self.input_norm and self._last_h is not None:
            self._update_input_stats(self._last_h, self.mean_momentum)
        self._last_h = None

    @torch.no_grad()
    def _update_input_stats(self, h: Tensor, momentum: float) -> None:
        h = h.detach().to(self.input_mean.dtype)
        self.input_mean.mul_(momentum).add_(h.mean(dim=0), alpha=1.0 - momentum)
        self.input_var.mul_(momentum).add_(h.var(dim=0, unbiased=False), alpha=1.0 - momentum)
        self.input_seen.fill_(True)

    def soft_update_all(self) -> None:
        self.soft_update_targets(self.target_tau)


BASIC_FEATURES: Registry[type[BasicFeatures]] = Registry("basic features")
for _name, _cls in (
    ("hilp", HILPFeatures),
    ("lap", LaplacianFeatures),
    ("contrastive", ContrastiveFeatures),
    ("autoencoder", AutoEncoderFeatures),
    ("svd_sr", LowRankSRFeatures),
    ("transition", TransitionFeatures),
):
    BASIC_FEATURES.register(_name)(_cls)
del _name, _cls
