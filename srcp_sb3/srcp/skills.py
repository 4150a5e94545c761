"""Zero-shot skills: the skill ``predict`` acts with, inferred from rewards or goals.

ψ over φ (HILP, SF-*): ``z_r = √d·normalize(lstsq(φ(f(s')), r))``; FB:
``z_r = √d·normalize(mean(r·B(f(s'))))``; goals: HILP ``√d·normalize(φ(g) − φ(s))``, FB
``B(g)`` (docs/design.md §4). The representation component does the maths; this is the model's API.
"""

from __future__ import annotations

import warnings
from typing import Any, Literal, TypeVar

import numpy as np
import torch
from torch import Tensor

#: ``infer_skill(quantile=...)`` left out: the model's ``reward_quantile``.
_DEFAULT: Any = object()

SelfSkills = TypeVar("SelfSkills", bound="SkillMixin")


class SkillMixin:
    """``set_skill``, ``infer_skill``, ``skill_for_goal`` and ``basic_features`` of a model
    with an SRCP policy, a ``z_dim``, a dataset, ``inference_samples`` and
    ``reward_quantile``."""

    policy: Any
    z_dim: int
    seed: int | None
    reward_quantile: float | None
    inference_samples: int

    @property
    def skill(self) -> np.ndarray | None:
        """The skill ``predict`` uses (``None`` until ``set_skill``)."""
        return self.policy.skill

    def set_skill(self: SelfSkills, z: np.ndarray | Tensor | None,
                  n_envs: int | None = None) -> SelfSkills:
        """Condition ``predict`` on skill ``z`` of shape ``(z_dim,)`` or ``(n_envs, z_dim)``.

        ``n_envs`` is the number of rows allowed (default: the model's env count), e.g. for
        a batch of evaluation envs that is not the model's own.
        """
        if n_envs is None and self.env is not None:
            n_envs = self.n_envs
        self.policy.set_skill(z, n_envs=n_envs)
        skill = self.policy.skill
        if skill is not None:
            norms = np.linalg.norm(np.atleast_2d(skill), axis=1)
            target = np.sqrt(self.z_dim)
            off = (norms > 0) & ((norms < 0.5 * target) | (norms > 2 * target))
            if off.any():
                warnings.warn(
                    f"The skill's norm is {norms[off][0]:.3g}, far from √z_dim = {target:.3g}, "
                    "the sphere every training skill lies on: the policy never saw such a z. "
                    "Normalise it (z·√d/‖z‖) unless that is what you mean.", stacklevel=2)
        return self

    def _as_obs_batch(self, obs: Any, name: str) -> tuple[np.ndarray, bool]:
        shape = tuple(self.observation_space.shape)
        arr = np.asarray(obs)
        single = arr.shape == shape
        if not single and arr.shape[1:] != shape:
            raise ValueError(f"{name} must have shape {shape} or (N, *{shape}), got {arr.shape}")
        return arr.reshape((-1, *shape)), single

    @torch.no_grad()
    def basic_features(self, obs: Any, chunk_size: int = 1024) -> Tensor:
        """φ(f(obs)) (ψ's basic features) or B(f(obs)) (FB) of a batch of obs, (N, z_dim)."""
        arr, _ = self._as_obs_batch(obs, "obs")
        self.policy.set_training_mode(False)
        out = []
        for i in range(0, len(arr), chunk_size):
            t = torch.as_tensor(arr[i : i + chunk_size]).to(self.device)
            out.append(self.policy.basic_features(self.policy.encoder(t)))
        return torch.cat(out, dim=0)

    def _finite_features(self, obs: Any, caller: str) -> Tensor:
        """:meth:`basic_features`, refused where they are not finite: a solve on them fails
        inside LAPACK (HILP) or returns a NaN skill (FB)."""
        phi = self.basic_features(obs)
        bad = int((~torch.isfinite(phi).all(dim=1)).sum())
        if bad:
            raise ValueError(
                f"{caller}: the model's basic features are not finite for {bad} of {len(phi)} "
                "observations, so its weights are not finite or too large (a training that "
                "diverged): use a checkpoint from before, or train with a lower learning rate.")
        return phi

    def infer_skill(
        self,
        task: str | None = None,
        *,
        rewards: Any = None,
        obs: Any = None,
        n_samples: int | None = None,
        quantile: float | Literal["model"] | None = "model",
        seed: int | None = None,
    ) -> np.ndarray:
        """Zero-shot skill z_r for a reward, shape ``(z_dim,)``.

        Either ``task=`` (``n_samples`` transitions, default ``inference_samples`` or the
        whole dataset if it is smaller, drawn from the dataset and relabelled for the task) or
        ``rewards=`` with ``obs=``, the observations the rewards were received in (the
        transitions' next observations).
        ψ over φ (HILP, SF-*): ``√d·normalize(lstsq(φ(f(obs)), r))`` over rewards ≥ the
        ``quantile`` (``"model"``, the default: the model's ``reward_quantile``; ``None``: every
        reward); FB: ``√d·normalize(mean(r·B(f(obs))))``.
        ``seed`` seeds the dataset draw (default: the model's seed).
        """
        if task is not None:
            if rewards is not None or obs is not None:
                raise ValueError("give either task= or rewards= with obs=, not both")
            rng = np.random.default_rng(self.seed if seed is None else seed)
            dataset = self._require_dataset()
            if n_samples is None:  # the default never asks for more than the dataset holds
                n_samples = min(self.inference_samples, dataset.n_transitions)
                if n_samples < self.inference_samples:
                    warnings.warn(
                        f"infer_skill: the dataset holds {dataset.n_transitions} transitions, "
                        f"fewer than inference_samples={self.inference_samples}; z is inferred "
                        f"from all {n_samples}.", UserWarning, stacklevel=2)
            data = dataset.sample_labelled(n_samples, task, rng)
            obs, rewards = data["next_obs"], data["reward"]
        elif rewards is None or obs is None:
            raise ValueError("infer_skill needs task=..., or rewards=... together with obs=...")
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        arr, _ = self._as_obs_batch(obs, "obs")
        if len(arr) != len(r):
            raise ValueError(f"got {len(r)} rewards for {len(arr)} observations")
        # Checked before the float32 cast, which would overflow to inf (with a warning).
        if len(r) == 0 or not np.all(np.abs(r) <= np.finfo(np.float32).max):
            raise ValueError("rewards must be a non-empty array of finite values within "
                             "float32's range")
        r = r.astype(np.float32)
        if np.ptp(r) == 0:
            # lstsq / mean(r·B) would give z = 0, the CFG null skill: a silent non-answer.
            raise ValueError(
                f"All {len(r)} rewards are equal ({r[0]:g}): the reward never varies on these "
                "transitions, so they say nothing about the task. Use more transitions "
                "(n_samples / --inference-transitions) or data that reaches the task."
            )
        # The regression runs on the CPU: CUDA's lstsq needs full-rank, tall systems.
        phi = self._finite_features(arr, "infer_skill").cpu()
        r_t = torch.as_tensor(r)
        if isinstance(quantile, str):
            if quantile != "model":
                raise ValueError(f"quantile must be a number, None or 'model', got {quantile!r}")
            quantile = self.reward_quantile
        z = self.policy.representation.infer_skill(phi, r_t, quantile)
        return z.cpu().numpy().astype(np.float32)

    def skill_for_goal(self, goal_obs: Any, obs: Any = None) -> np.ndarray:
        """Goal-reaching skill: HILP ``√d·normalize(φ(g) − φ(s))`` (needs ``obs`` = s),
        FB ``B(g)``. Batched goals give ``(N, z_dim)``; a single goal ``(z_dim,)``."""
        goals, single = self._as_obs_batch(goal_obs, "goal_obs")
        phi_g = self._finite_features(goals, "skill_for_goal")
        phi_s = None
        if obs is not None and self.policy.representation.goal_needs_obs:
            phi_s = self._finite_features(obs, "skill_for_goal")
            if phi_s.shape[0] not in (1, phi_g.shape[0]):
                raise ValueError(f"got {phi_s.shape[0]} observations for {phi_g.shape[0]} goals")
        z = self.policy.representation.skill_for_goal(phi_s, phi_g)
        z_np = z.cpu().numpy().astype(np.float32)
        return z_np[0] if single else z_np
