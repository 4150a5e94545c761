"""Pure tensor functions behind the exploration agents' intrinsic rewards (tested alone).

Each follows URLB (``rll-research/url_benchmark``, ``agent/*.py`` and ``utils.py``); where a
function differs from URLB's code, its docstring says so.
"""

from __future__ import annotations

import math
import re

import numpy as np
import torch as th
import torch.nn.functional as F


def schedule(spec: float | str, step: int) -> float:
    """URLB's ``utils.schedule``: a constant, ``linear(init,final,duration)`` or
    ``step_linear(init,final1,duration1,final2,duration2)``."""
    try:
        return float(spec)
    except ValueError:
        pass
    match = re.fullmatch(r"linear\((.+),(.+),(.+)\)", str(spec).replace(" ", ""))
    if match:
        init, final, duration = (float(g) for g in match.groups())
        mix = float(np.clip(step / duration, 0.0, 1.0))
        return (1.0 - mix) * init + mix * final
    match = re.fullmatch(r"step_linear\((.+),(.+),(.+),(.+),(.+)\)", str(spec).replace(" ", ""))
    if match:
        init, final1, duration1, final2, duration2 = (float(g) for g in match.groups())
        if step <= duration1:
            mix = float(np.clip(step / duration1, 0.0, 1.0))
            return (1.0 - mix) * init + mix * final1
        mix = float(np.clip((step - duration1) / duration2, 0.0, 1.0))
        return (1.0 - mix) * final1 + mix * final2
    raise ValueError(f"Unknown std schedule {spec!r}: use a number, 'linear(a,b,n)' or "
                     "'step_linear(a,b1,n1,b2,n2)'.")


def twin_critic_loss(q1: th.Tensor, q2: th.Tensor, target: th.Tensor) -> th.Tensor:
    """DDPG/TD3 critic loss of URLB: ``mse(Q1, y) + mse(Q2, y)``."""
    return F.mse_loss(q1, target) + F.mse_loss(q2, target)


def td_target(reward: th.Tensor, discount: th.Tensor, q1_next: th.Tensor,
              q2_next: th.Tensor) -> th.Tensor:
    """``r + discount * min(Q1', Q2')``; ``discount`` already holds gamma^n and termination."""
    return reward + discount * th.min(q1_next, q2_next)


def running_moments(mean: th.Tensor, var: th.Tensor, count: float, batch: th.Tensor
                    ) -> tuple[th.Tensor, th.Tensor, float]:
    """Merge a batch (first axis) into running ``(mean, var, count)`` (Chan et al.'s parallel
    update, as URLB's ``utils.RMS``). Deviation: the batch variance is the population one, so
    the running moments are exactly those of all data seen (URLB uses the unbiased batch
    variance, a factor (B-1)/B apart)."""
    n = batch.shape[0]
    delta = batch.mean(0) - mean
    total = count + n
    new_mean = mean + delta * n / total
    new_var = (var * count + batch.var(0, unbiased=False) * n
               + delta.square() * count * n / total) / total
    return new_mean, new_var, total


def rnd_error(prediction: th.Tensor, target: th.Tensor) -> th.Tensor:
    """RND's prediction error per sample, ``mean_j (target_j - prediction_j)^2``, shape (B, 1)."""
    return (target.detach() - prediction).square().mean(-1, keepdim=True)


def rnd_reward(error: th.Tensor, error_var: th.Tensor, scale: float = 1.0) -> th.Tensor:
    """RND's reward: the error over the running std of errors (URLB ``compute_intr_reward``)."""
    return scale * error / (error_var.sqrt() + 1e-8)


def knn_distances(source: th.Tensor, target: th.Tensor, k: int) -> th.Tensor:
    """Euclidean distances from each ``source`` row to its ``k`` nearest ``target`` rows, sorted
    ascending, shape (B, k). With ``target is source`` the first is the point itself (0), as in
    URLB's particle-based entropy."""
    dists = th.cdist(source, target, p=2) if source.shape[0] * target.shape[0] > 0 else \
        source.new_zeros(source.shape[0], target.shape[0])
    return dists.topk(k, dim=1, largest=False, sorted=True).values


def particle_reward(dists: th.Tensor, avg: bool = True, clip: float = 0.0,
                    scale: float | th.Tensor = 1.0) -> th.Tensor:
    """APT's particle-based entropy reward from kNN distances (B, k) (URLB ``utils.PBE``):
    distances over ``scale`` (the running mean distance when ``knn_rms``), ``max(d - clip, 0)``
    (when ``clip >= 0``), averaged over the k neighbours (``avg``) or the k-th only, then
    ``log(1 + .)``. Shape (B, 1)."""
    d = dists if avg else dists[:, -1:]
    d = d / scale
    if clip >= 0.0:
        d = th.clamp(d - clip, min=0.0)
    return th.log1p(d.mean(1, keepdim=True))


def sinkhorn_knopp(scores: th.Tensor, n_iters: int = 3) -> th.Tensor:
    """Proto's soft assignment of B samples to K prototypes from scores (B, K) (SwAV's
    Sinkhorn-Knopp, URLB ``proto.sinkhorn_knopp``): each row sums to 1 and each prototype
    receives about B / K of the mass."""
    q = th.exp(scores - scores.max()).T  # (K, B)
    q = q / q.sum()
    k, b = q.shape
    r = th.full((k,), 1.0 / k, dtype=q.dtype, device=q.device)
    c = th.full((b,), 1.0 / b, dtype=q.dtype, device=q.device)
    for _ in range(n_iters):
        q = q * (r / q.sum(1)).unsqueeze(1)
        q = q * (c / q.sum(0)).unsqueeze(0)
    return (q / q.sum(0, keepdim=True)).T


def swav_loss(target_assignment: th.Tensor, log_prob: th.Tensor) -> th.Tensor:
    """Proto's representation loss: cross-entropy of online log-probabilities against the
    Sinkhorn targets, ``-mean_b sum_k q_bk log p_bk``."""
    return -(target_assignment * log_prob).sum(1).mean()


def queue_knn_reward(z: th.Tensor, queue: th.Tensor, topk: int) -> th.Tensor:
    """Proto's reward: distance from each embedding to its ``topk``-th nearest queue entry."""
    return knn_distances(z, queue, topk)[:, -1:]


def forward_error(next_obs: th.Tensor, next_obs_hat: th.Tensor) -> th.Tensor:
    """ICM's forward-model error, ``||s' - f(s, a)||_2`` per sample, shape (B, 1)."""
    return th.linalg.vector_norm(next_obs - next_obs_hat, dim=-1, keepdim=True)


def icm_reward(error: th.Tensor, scale: float = 1.0) -> th.Tensor:
    """ICM's reward ``log(1 + scale * error)`` (URLB)."""
    return th.log1p(scale * error)


def ensemble_disagreement(predictions: th.Tensor) -> th.Tensor:
    """Disagreement's reward: the variance across ensemble members (M, B, D) of the predicted
    next state (unbiased, as ``torch.var``), averaged over state dimensions, shape (B, 1)."""
    return predictions.var(0).mean(-1, keepdim=True)


def diayn_reward(logits: th.Tensor, skill: th.Tensor) -> th.Tensor:
    """DIAYN's reward ``log q(z | s') - log p(z)`` with a uniform prior over one-hot skills."""
    z = skill.argmax(1)
    log_q = F.log_softmax(logits, dim=1).gather(1, z[:, None])
    return log_q - math.log(1.0 / skill.shape[1])


def sf_reward(rep: th.Tensor, task: th.Tensor) -> th.Tensor:
    """APS's successor-feature reward ``w . phi(s') / ||phi(s')||``, shape (B, 1)."""
    return (task * F.normalize(rep, dim=-1)).sum(-1, keepdim=True)


def aps_loss(rep: th.Tensor, task: th.Tensor) -> th.Tensor:
    """APS's feature loss: maximise ``w . phi(s')`` over unit features (von Mises-Fisher MLE)."""
    return -(task * F.normalize(rep, dim=-1)).sum(-1).mean()


def smm_reward(h_s_z: th.Tensor, h_z_s: th.Tensor, z_dim: int, state_ent_coef: float = 1.0,
               latent_ent_coef: float = 1.0, latent_cond_ent_coef: float = 1.0) -> th.Tensor:
    """SMM's reward (URLB ``smm.py``): ``c1 * (-log q(s|z)) + c2 * H(z) + c3 * (-log d(z|s))``,
    with the VAE's reconstruction error as ``-log q(s|z)``, ``H(z) = log z_dim`` for uniform
    one-hot skills and the skill predictor's cross-entropy as ``-log d(z|s)``."""
    return (state_ent_coef * h_s_z + latent_ent_coef * math.log(z_dim)
            + latent_cond_ent_coef * h_z_s)
