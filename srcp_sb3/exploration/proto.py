"""Proto-RL (Yarats et al., 2021) as URLB's ``agent/proto.py`` / ``proto.yaml``: prototypes
learned with a SwAV loss (Sinkhorn-Knopp targets from the next state), and a kNN reward
against a queue of prototype-selected embeddings."""

from __future__ import annotations

import copy

import torch as th
import torch.nn.functional as F
from torch import nn

from . import functional as fn
from .common import ExplorationAlgorithm, ExplorationSamples, mlp, weight_init


class ProtoModule(nn.Module):
    def __init__(self, obs_dim: int, pred_dim: int, proj_dim: int, num_protos: int,
                 queue_size: int, lr: float):
        super().__init__()
        # For states URLB's encoder is the identity, so the predictor sees the raw state.
        self.predictor = nn.Linear(obs_dim, pred_dim)
        self.projector = mlp(pred_dim, proj_dim, pred_dim, n_hidden=1)
        self.protos = nn.Linear(pred_dim, num_protos, bias=False)
        self.apply(weight_init)
        self.predictor_target = copy.deepcopy(self.predictor).requires_grad_(False)
        self.register_buffer("queue", th.zeros(queue_size, pred_dim))
        self.register_buffer("queue_ptr", th.zeros((), dtype=th.long))
        self.optimizer = th.optim.Adam([*self.predictor.parameters(),
                                        *self.projector.parameters(),
                                        *self.protos.parameters()], lr=lr)

    @th.no_grad()
    def normalize_protos(self) -> None:
        self.protos.weight.copy_(F.normalize(self.protos.weight, dim=1))

    @th.no_grad()
    def enqueue(self, z: th.Tensor) -> None:
        idx = (self.queue_ptr + th.arange(z.shape[0], device=z.device)) % self.queue.shape[0]
        self.queue[idx] = z
        self.queue_ptr.copy_((self.queue_ptr + z.shape[0]) % self.queue.shape[0])


class Proto(ExplorationAlgorithm):
    """Proto-RL. URLB ``proto.yaml``: ``pred_dim`` 128, ``proj_dim`` 512, ``num_protos`` 512,
    ``tau`` (softmax temperature) 0.1, ``topk`` 3, ``queue_size`` 2048,
    ``encoder_target_tau`` 0.05; the reward is on the n-step next state."""

    def __init__(self, policy="MlpPolicy", env=None, pred_dim: int = 128, proj_dim: int = 512,
                 num_protos: int = 512, temperature: float = 0.1, topk: int = 3,
                 queue_size: int = 2048, encoder_target_tau: float = 0.05,
                 sinkhorn_iters: int = 3, **kwargs):
        self.pred_dim, self.proj_dim, self.num_protos = int(pred_dim), int(proj_dim), \
            int(num_protos)
        self.temperature, self.topk, self.queue_size = float(temperature), int(topk), \
            int(queue_size)
        self.encoder_target_tau, self.sinkhorn_iters = float(encoder_target_tau), \
            int(sinkhorn_iters)
        super().__init__(policy, env, **kwargs)

    def _make_intrinsic(self, obs_dim: int, action_dim: int) -> nn.Module:
        return ProtoModule(obs_dim, self.pred_dim, self.proj_dim, self.num_protos,
                           self.queue_size, self.learning_rate)

    def intrinsic_update(self, batch: ExplorationSamples) -> tuple[th.Tensor, dict[str, float]]:
        m, obs, next_obs = self.intrinsic, batch.observations, batch.next_observations
        m.normalize_protos()
        s = F.normalize(m.projector(m.predictor(obs)), dim=1)
        log_p = F.log_softmax(m.protos(s) / self.temperature, dim=1)
        with th.no_grad():
            t = F.normalize(m.predictor_target(next_obs), dim=1)
            q = fn.sinkhorn_knopp(m.protos(t) / self.temperature, self.sinkhorn_iters)
        loss = self._step(m.optimizer, fn.swav_loss(q, log_p), "proto loss")
        m.normalize_protos()
        with th.no_grad():
            z = F.normalize(m.predictor(next_obs), dim=1)
            prob = F.softmax(m.protos(z).T, dim=1)  # (K, B): one candidate per prototype
            m.enqueue(z[th.multinomial(prob, 1).squeeze(1)])
            reward = fn.queue_knn_reward(z, m.queue, self.topk)
            for p, tp in zip(m.predictor.parameters(), m.predictor_target.parameters()):
                tp.lerp_(p, self.encoder_target_tau)
        return reward, {"proto_loss": loss}
