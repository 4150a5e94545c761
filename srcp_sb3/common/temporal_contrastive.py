"""TACO and Premier-TACO temporal contrastive losses, and their projection heads.

TACO (Zheng et al., NeurIPS 2023; github.com/FrankZheng2022/TACO, ``agents/taco.py``,
``utils.py``, ``replay_buffer.py``, ``cfgs/``) contrasts ``G(H(f(o_t)), u_t)`` with
``H(f(o_{t+K}))``, ``u_t`` an encoding of ``a_t .. a_{t+K-1}`` and ``K = 3`` (``multistep: 3``):

- ``H`` (``proj_s``): ``Linear(repr, 50)-LayerNorm-Tanh`` (``feature_dim: 50``), shared by
  both sides; the key side runs under ``no_grad`` (no gradient to ``f`` or ``H``; it is
  called "ema" but there is no EMA copy).
- action encoder: each action through ``Linear(A, 64)-Tanh-Linear(64, d_a)``,
  ``d_a = int(1.25 A) + 1``, concatenated, then ``Linear(K d_a, K d_a)-LayerNorm-Tanh``.
- ``G`` (``proj_sa``): ``Linear(50 + K d_a, 1024)-ReLU-Linear(1024, 50)``.
- score: bilinear ``q_i^T W k_j`` with ``W`` a free ``(50, 50)`` matrix, ``torch.rand`` init;
  no temperature, no normalisation; cross-entropy over the ``B x B`` logits with in-batch
  negatives (the row-max shift TACO applies does not change the loss). Batch 1024.
- TACO also adds a CURL term (same ``W``, two augmentations of ``o_t``) and a reward
  prediction term by default (``curl: true``, ``reward: true``): left out here.

Premier-TACO (Zheng et al., ICML 2024; github.com/PremierTACO/premier-taco,
``premier_taco.py``, ``replay_buffer.py``, ``cfgs/premier_taco_config.yaml``): same ``K = 3``
(``nstep``), ``H`` on top of the encoder's own ``Linear-LayerNorm-Tanh`` trunk
(``feature_dim: 100``), no per-step action encoder (``Linear(K A, K A)-LayerNorm-Tanh`` on
the flat raw actions), ``G`` as TACO's with hidden 1024, keys under ``no_grad``. It has no
in-batch negatives: each anchor gets ONE negative ``o'`` drawn uniformly at offset
``±1 .. ±W`` from ``o_{t+K}`` in the same episode (``window_size: 5``), and the score is the
plain dot product (its ``W`` parameter is never used). The loss is cross-entropy on
``[s, 0]`` logits labelled positive / negative, i.e. the logistic loss
``(softplus(-s_pos) + softplus(s_neg)) / 2``. Batch 4096.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from srcp_sb3.common.precision import at_least_fp32
from srcp_sb3.common.torch_utils import weight_init

TACO_HORIZON = 3
TACO_LATENT_DIM = 50
TACO_HIDDEN_DIM = 1024
PREMIER_TACO_WINDOW = 5


def _project(query: Tensor, weight: Tensor | None) -> Tensor:
    return query if weight is None else query @ weight


def info_nce(query: Tensor, keys: Tensor, *, weight: Tensor | None = None,
             temperature: float = 1.0) -> Tensor:
    """InfoNCE with in-batch negatives: cross-entropy of ``logits[i, j] = q_i^T W k_j / τ``
    (``W = I`` when ``weight`` is None) with the positives on the diagonal.

    ``query`` and ``keys`` are ``(B, d)``; ``weight`` is ``(d, d)``. Keys are used as given
    (detach them for TACO's stop-gradient).
    """
    if query.shape != keys.shape or query.ndim != 2:
        raise ValueError(f"query and keys must both be (B, d), got {tuple(query.shape)} and "
                         f"{tuple(keys.shape)}.")
    logits = at_least_fp32(_project(query, weight) @ keys.T) / temperature
    labels = torch.arange(len(query), device=query.device)
    return F.cross_entropy(logits, labels)


def taco_loss(query: Tensor, key: Tensor, weight: Tensor | None = None) -> Tensor:
    """TACO's temporal contrastive term: bilinear InfoNCE of ``G(h_t, u_t)`` against
    ``H(h_{t+K})`` over the batch (no temperature)."""
    return info_nce(query, key, weight=weight)


def premier_taco_loss(query: Tensor, positive_key: Tensor, negative_keys: Tensor, *,
                      weight: Tensor | None = None,
                      form: Literal["logistic", "softmax"] = "logistic") -> Tensor:
    """Premier-TACO's loss: each anchor against its own windowed negative(s) only.

    ``query``, ``positive_key``: ``(B, d)``; ``negative_keys``: ``(B, d)`` (one negative, as
    Premier-TACO samples) or ``(B, n, d)``. Scores are dot products (``q^T W k`` with
    ``weight``). ``"logistic"`` is the authors' code: ``(mean softplus(-s_pos) +
    mean softplus(s_neg)) / 2``; ``"softmax"`` is ``-log softmax`` of the positive among
    ``[s_pos, s_neg...]``.
    """
    if negative_keys.ndim == 2:
        negative_keys = negative_keys[:, None]
    if (query.shape != positive_key.shape or query.ndim != 2
            or negative_keys.shape[0] != query.shape[0]
            or negative_keys.shape[2:] != query.shape[1:]):
        raise ValueError(f"Expected query and positive_key (B, d) and negative_keys (B, d) or "
                         f"(B, n, d); got {tuple(query.shape)}, {tuple(positive_key.shape)}, "
                         f"{tuple(negative_keys.shape)}.")
    q = _project(query, weight)
    s_pos = at_least_fp32((q * positive_key).sum(-1))
    s_neg = at_least_fp32((q[:, None] * negative_keys).sum(-1))
    if form == "logistic":
        return 0.5 * (F.softplus(-s_pos).mean() + F.softplus(s_neg).mean())
    if form == "softmax":
        logits = torch.cat([s_pos[:, None], s_neg], dim=1)
        return F.cross_entropy(logits, logits.new_zeros(len(logits), dtype=torch.long))
    raise ValueError(f"form must be 'logistic' or 'softmax', got {form!r}.")


class TACOHeads(nn.Module):
    """TACO's heads on an encoder's representation ``h`` (512-d trunk or flat conv output).

    ``H = Linear(repr, latent)-LayerNorm-Tanh``; the action sequence ``(B, K, A)`` goes
    through TACO's per-step ``Linear(A, 64)-Tanh-Linear(64, d_a)`` (skipped with
    ``action_tokenizer=False``, Premier-TACO's way: ``d_a = A``) then
    ``Linear(K d_a, K d_a)-LayerNorm-Tanh``; ``G = Linear(latent + K d_a, hidden)-ReLU-
    Linear(hidden, latent)``. ``weight`` is TACO's bilinear ``W`` (None with
    ``bilinear=False``, Premier-TACO's dot product). DrQ orthogonal init, ``W ~ U[0, 1)``.
    """

    def __init__(self, repr_dim: int, action_dim: int, horizon: int = TACO_HORIZON,
                 latent_dim: int = TACO_LATENT_DIM, hidden_dim: int = TACO_HIDDEN_DIM,
                 action_latent_dim: int | None = None, *, action_tokenizer: bool = True,
                 bilinear: bool = True) -> None:
        super().__init__()
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}.")
        self.horizon = int(horizon)
        self.action_dim = int(action_dim)
        if action_tokenizer:
            # TACO's heuristic for the latent action size.
            d_a = int(1.25 * action_dim) + 1 if action_latent_dim is None else action_latent_dim
            self.action_tokenizer: nn.Module = nn.Sequential(
                nn.Linear(action_dim, 64), nn.Tanh(), nn.Linear(64, d_a))
        else:
            if action_latent_dim not in (None, action_dim):
                raise ValueError("Without the action tokenizer the latent action is the "
                                 f"action itself (action_latent_dim={action_dim}).")
            d_a = action_dim
            self.action_tokenizer = nn.Identity()
        self.action_latent_dim = d_a
        seq = self.horizon * d_a
        self.action_seq = nn.Sequential(nn.Linear(seq, seq), nn.LayerNorm(seq), nn.Tanh())
        self.state = nn.Sequential(
            nn.Linear(repr_dim, latent_dim), nn.LayerNorm(latent_dim), nn.Tanh())
        self.state_action = nn.Sequential(
            nn.Linear(latent_dim + seq, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, latent_dim))
        self.apply(weight_init)
        self.weight = nn.Parameter(torch.rand(latent_dim, latent_dim)) if bilinear else None

    def encode_actions(self, action_seq: Tensor) -> Tensor:
        """``u_t``: ``(B, K, A)`` → ``(B, K d_a)``."""
        if action_seq.shape[1:] != (self.horizon, self.action_dim):
            raise ValueError(f"action_seq must be (B, {self.horizon}, {self.action_dim}), got "
                             f"{tuple(action_seq.shape)}.")
        tokens = self.action_tokenizer(action_seq.to(self.weight_dtype))
        return self.action_seq(tokens.flatten(1))

    @property
    def weight_dtype(self) -> torch.dtype:
        return self.state[0].weight.dtype

    def key(self, h_k: Tensor) -> Tensor:
        """``H(h_{t+K})`` (also works on negatives, any leading shape)."""
        return self.state(h_k)

    def query(self, h: Tensor, action_seq: Tensor) -> Tensor:
        """``G(H(h_t), u_t)``."""
        return self.state_action(torch.cat([self.state(h), self.encode_actions(action_seq)], -1))

    def forward(self, h: Tensor, action_seq: Tensor, h_k: Tensor,
                detach_key: bool = True) -> tuple[Tensor, Tensor]:
        """(query, key); the key is detached by default, as TACO computes it under no_grad."""
        key = self.key(h_k)
        return self.query(h, action_seq), key.detach() if detach_key else key
