"""What drives the successor representation's losses: diagnostics on a fixed probe batch.

SRCP's φ (HILP) loss falls, then grows without bound on pixels, and ψ's with it. These
numbers, logged every few steps, say which quantity moves first:

- ``h_norm``, ``h_dim_var``, ``h_saturated``: the encoding φ reads (its mean norm, the mean
  per-dimension variance over the batch, the share of tanh units beyond ±0.99);
- ``h_drift``: how far the encoding of the same observations moved since the last call,
  relative to its norm (what φ, whose targets move at τ = 0.005, has to follow);
- ``phi_norm``, ``phi_target_gap``: ‖φ1(h)‖ and ‖φ1(h) − φ̄1(h)‖ on the same encodings;
- ``running_mean_norm``: HILP's running mean of φ1;
- ``value``, ``value_target``, ``td_error``: V1(s, g), V̄1(s, g) and |q − V1| of the φ loss;
- ``td_relative``: ``td_error`` over the values' mean magnitude: a squared TD loss grows with
  the square of the values it fits, so this says whether the fit worsens or the values grow;
- ``adv_weight``: the expectile weights' mean (constant 0.5 at the authors' τ = 0.5);
- ``psi_norm``: ‖ψ1(h, a, z)‖ at the probe's skills.

:class:`StabilityDiagnostics` is an SB3 callback writing them to a CSV during ``learn``.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from torch import Tensor

from srcp_sb3.common.hilbert import HilbertFeatures, hilbert_value, states_equal
from srcp_sb3.common.skills import sample_skills

COLUMNS = ("h_norm", "h_dim_var", "h_saturated", "h_drift", "phi_norm", "phi_target_gap",
           "running_mean_norm", "value", "value_target", "td_error", "td_relative", "adv_weight",
           "psi_norm")


def probe_batch(model: Any, n: int = 256, seed: int = 0) -> dict[str, Tensor]:
    """A fixed batch of the model's dataset (no augmentation) and fixed skills."""
    rng = np.random.default_rng(seed)
    batch = model._batch_to_tensors(model.dataset.sample(
        n, rng, p_randomgoal=model.p_randomgoal, future_discount=model.future_discount))
    g = torch.Generator().manual_seed(seed)
    batch["z"] = sample_skills(n, model.z_dim, generator=g).to(batch["action"])
    return batch


@torch.no_grad()
def representation_diagnostics(model: Any, probe: dict[str, Tensor],
                               previous_h: Tensor | None = None) -> tuple[dict[str, float],
                                                                           Tensor]:
    """The quantities of the module docstring on ``probe``; (values, the encoding of
    ``probe["obs"]``, to pass back as ``previous_h`` next time)."""
    p = model.policy
    h, next_h, goal_h = (p.encoder(probe[k]) for k in ("obs", "next_obs", "goal"))
    norm = h.norm(dim=-1).mean()
    out: dict[str, float] = {
        "h_norm": float(norm),
        "h_dim_var": float(h.var(dim=0).mean()),
        "h_saturated": float((h.abs() > 0.99).float().mean()),
        "h_drift": float((h - previous_h).norm(dim=-1).mean() / norm)
        if previous_h is not None else float("nan"),
    }
    feats = getattr(p.representation, "features", None)
    if isinstance(feats, HilbertFeatures):
        # What φ's nets read (the standardised encoding with phi_input_norm); ψ reads h.
        read = getattr(feats, "phi_input", lambda x: x)
        x, next_x, goal_x = read(h), read(next_h), read(goal_h)
        phi1, phi1_t = feats.phi1(x), feats.phi1_target(x)
        v = hilbert_value(phi1, feats.phi1(goal_x))
        v_t = hilbert_value(phi1_t, feats.phi1_target(goal_x))
        is_goal = states_equal(probe["obs"], probe["goal"])
        nv_t = torch.minimum(hilbert_value(feats.phi1_target(next_x), feats.phi1_target(goal_x)),
                             hilbert_value(feats.phi2_target(next_x), feats.phi2_target(goal_x)))
        goal = is_goal.to(h.dtype)
        q = goal - 1.0 + feats.discount * (1.0 - goal) * nv_t
        v2_t = hilbert_value(feats.phi2_target(x), feats.phi2_target(goal_x))
        adv = q - 0.5 * (v_t + v2_t)
        weight = (feats.expectile - (adv < 0).to(h.dtype)).abs()
        td = (q - v).abs().mean()
        out.update(phi_norm=float(phi1.norm(dim=-1).mean()),
                   phi_target_gap=float((phi1 - phi1_t).norm(dim=-1).mean()),
                   running_mean_norm=float(feats.running_mean.norm()),
                   value=float(v.mean()), value_target=float(v_t.mean()),
                   td_error=float(td), td_relative=float(td / v.abs().mean()),
                   adv_weight=float(weight.mean()))
    fmap = getattr(p.representation, "forward_map", None)
    if fmap is not None:
        f1 = fmap(h, probe["action"], probe["z"])[0]
        out["psi_norm"] = float(f1.norm(dim=-1).mean())
    return out, h


class StabilityDiagnostics(BaseCallback):
    """Writes :func:`representation_diagnostics` every ``every`` steps to ``path`` (CSV, one
    row per call: ``step`` then :data:`COLUMNS`)."""

    def __init__(self, path: str | os.PathLike, every: int = 10, probe_size: int = 256,
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.path, self.every, self.probe_size = Path(path), every, probe_size
        self._probe: dict[str, Tensor] | None = None
        self._previous: Tensor | None = None

    def _on_training_start(self) -> None:
        self._probe = probe_batch(self.model, self.probe_size)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = ["step", *COLUMNS]
        if not self.path.exists():
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(header)
            return
        with open(self.path, newline="") as f:  # a resumed run appends to its own file
            found = next(csv.reader(f), [])
        if found != header:
            raise ValueError(
                f"{self.path} has other columns ({', '.join(found) or 'none'}) than these "
                f"diagnostics write: give StabilityDiagnostics another path, or move that "
                "file away.")

    def _on_step(self) -> bool:
        step = self.model.num_timesteps
        if step % self.every == 0:
            training = self.model.policy.training
            self.model.policy.set_training_mode(False)
            values, self._previous = representation_diagnostics(self.model, self._probe,
                                                                self._previous)
            self.model.policy.set_training_mode(training)
            with open(self.path, "a", newline="") as f:
                csv.writer(f).writerow([step, *(values.get(k, float("nan")) for k in COLUMNS)])
        return True
