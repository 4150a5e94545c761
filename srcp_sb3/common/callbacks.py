"""Callbacks for offline (dataset-driven) SRCP training."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback


class OfflineProgressBarCallback(BaseCallback):
    """A tqdm bar of gradient steps (SB3's advances by ``n_envs`` and draws with rich, which
    shows nothing in many terminals and logs). The postfix shows each loss averaged over the
    last ``postfix_every`` steps (over every step so far, before that), as the log table
    averages over its interval (one step's loss jumps around), and the bar's label says so."""

    def __init__(self, postfix_every: int = 50) -> None:
        super().__init__()
        self.postfix_every = postfix_every
        self.pbar = None
        self._window: deque[dict[str, float]] = deque()
        self._sums: dict[str, float] = {}

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        total = self.locals["total_timesteps"]
        self.pbar = tqdm(total=total, initial=self.model.num_timesteps, unit="step",
                         desc=f"pretraining (losses: mean of the last {self.postfix_every} "
                              "steps)", dynamic_ncols=True, smoothing=0.05)

    def _on_step(self) -> bool:
        self.pbar.update(1)
        losses = getattr(self.model, "last_losses", None) or {}
        step = {k: float(v) for k, v in losses.items() if k.endswith("loss")}
        self._window.append(step)
        for k, v in step.items():
            self._sums[k] = self._sums.get(k, 0.0) + v
        if len(self._window) > self.postfix_every:  # a running window: drop the oldest
            for k, v in self._window.popleft().items():
                self._sums[k] -= v
        counts = {k: sum(k in s for s in self._window) for k in self._sums}
        shown = {k: f"{v / counts[k]:.3g}" for k, v in self._sums.items() if counts[k]}
        self.pbar.set_postfix(shown, refresh=False)
        return True

    def _on_training_end(self) -> None:
        if self.pbar is not None:
            self.pbar.close()
            self.pbar = None


class ZeroShotEvalCallback(BaseCallback):
    """Periodic zero-shot evaluation hook for ``SRCP.learn``.

    Every ``eval_freq`` gradient steps it calls ``eval_fn(model)``, which returns a
    mapping of scalar results (e.g. ``{"walk/return": 312.0}``); they are logged as
    ``{prefix}/{key}`` and kept in ``self.evaluations`` as ``(num_timesteps, results)``.
    The model's skill is restored afterwards, so ``eval_fn`` may call ``set_skill``.
    If ``eval_fn`` returns ``None`` nothing is logged; if the results hold
    ``"stop": True`` training stops.

    Args:
        eval_fn: ``model -> Mapping[str, float] | None``.
        eval_freq: gradient steps between evaluations (> 0).
        eval_at_start: also evaluate before the first gradient step.
        prefix: logger namespace.
    """

    def __init__(
        self,
        eval_fn: Callable[[Any], Mapping[str, Any] | None],
        eval_freq: int = 10_000,
        eval_at_start: bool = False,
        prefix: str = "eval",
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if eval_freq < 1:
            raise ValueError(f"eval_freq must be positive, got {eval_freq}")
        self.eval_fn = eval_fn
        self.eval_freq = eval_freq
        self.eval_at_start = eval_at_start
        self.prefix = prefix
        self.evaluations: list[tuple[int, dict[str, Any]]] = []

    def _evaluate(self) -> bool:
        skill = getattr(self.model, "skill", None)
        try:
            results = self.eval_fn(self.model)
        finally:
            if hasattr(self.model, "set_skill"):
                self.model.set_skill(skill)
        if results is None:
            return True
        results = dict(results)
        stop = bool(results.pop("stop", False))
        self.evaluations.append((self.num_timesteps, results))
        for key, value in results.items():
            self.logger.record(f"{self.prefix}/{key}", value)
        self.logger.record("time/total_timesteps", self.num_timesteps)
        self.logger.dump(self.num_timesteps)
        if self.verbose >= 1:
            shown = ", ".join(f"{k}={v:.4g}" for k, v in results.items())
            print(f"[{self.prefix}] step {self.num_timesteps}: {shown}")
        return not stop

    def _on_training_start(self) -> None:
        if self.eval_at_start:
            self._evaluate()

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            return self._evaluate()
        return True
