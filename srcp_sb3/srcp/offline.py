"""The offline learn loop: SB3's ``learn`` with gradient steps on dataset batches.

``learn(total_timesteps)`` performs one gradient step per timestep on batches drawn from the
offline dataset; the env is never reset or stepped. Subclasses give ``train_step``.
"""

from __future__ import annotations

import inspect
import time
from collections import deque
from typing import Any, NoReturn, TypeVar

import numpy as np
import torch
from stable_baselines3.common import utils
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import MaybeCallback
from torch import Tensor

from srcp_sb3.common.callbacks import OfflineProgressBarCallback
from srcp_sb3.common.prefetch import BatchPrefetcher
from srcp_sb3.common.torch_utils import param_dtype
from srcp_sb3.srcp.components.base import Loss

SelfOffline = TypeVar("SelfOffline", bound="OfflineAlgorithm")

#: Version of the saved-model layout; 1 (no ``saved_format``): before the components;
#: 2: the settings as flat attributes; 3: a :class:`ComponentSpec`.
FORMAT = 3


class NonFiniteLossError(FloatingPointError):
    """A loss became NaN or infinite; training stopped before applying the update."""


class OfflineAlgorithm(OffPolicyAlgorithm):
    """An off-policy algorithm that trains from an offline dataset instead of a replay buffer
    (set by the subclass: ``_dataset``, ``prefetch``, ``p_randomgoal``, ``future_discount``,
    ``_np_rng`` and a policy with ``objective`` and ``representation``)."""

    _dataset: Any = None
    _prefetcher: BatchPrefetcher | None = None
    _last_dump_step: int = -1
    #: True for a model loaded from a file saved with ``include_optimizer=False``.
    inference_only: bool = False

    @property
    def dataset(self) -> Any:
        """The offline dataset ``learn`` and ``infer_skill(task=...)`` sample from."""
        return self._dataset

    def _require_dataset(self) -> Any:
        if self._dataset is None:
            raise RuntimeError(
                f"{type(self).__name__} trains offline and needs a dataset: create the env "
                "with one (gymnasium.make(..., dataset=...)) or pass "
                f"{type(self).__name__}(..., dataset=...) / model.set_dataset(...)."
            )
        return self._dataset

    def _check_trainable(self) -> None:
        if self.inference_only:
            raise ValueError("This model was saved without its optimiser states "
                             "(save(..., include_optimizer=False)): it acts and infers skills "
                             "but cannot train; resume from a full model file or checkpoint.")

    def save(self, path, exclude=None, include=None,  # type: ignore[override]
             include_optimizer: bool = True) -> None:
        """SB3 ``save``, plus the training noise generator so ``learn`` resumes exactly.

        ``include_optimizer=False`` leaves out the optimisers' states (Adam's two moments,
        about two thirds of a model file): the file acts, infers skills and evaluates, but
        ``learn`` refuses to resume from it.
        """
        self._generator_state = (self.device.type, self._generator.get_state())
        from srcp_sb3 import __version__

        self.saved_format, self.saved_by = FORMAT, __version__
        was_inference_only = self.inference_only
        self.inference_only = was_inference_only or not include_optimizer
        rewound = self._prefetcher.rewound() if self._prefetcher is not None else None
        ahead = self._np_rng.bit_generator.state
        if rewound is not None:  # a batch is drawn ahead: store the state before that draw
            self._np_rng.bit_generator.state = rewound
        try:
            super().save(path, exclude=exclude, include=include)
        finally:
            self._np_rng.bit_generator.state = ahead
            self.inference_only = was_inference_only

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_dataset", "_generator", "actor", "_scaler",
                "_prefetcher", "_autocast", "_built"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        if self.inference_only:
            return ["policy"], []
        return ["policy", *(f"policy.{n}" for n in self.policy.optimizers)], []

    def train_step(self, batch: dict[str, Tensor]) -> dict[str, float]:
        """One update on a tensor batch; returns the scalar losses and diagnostics."""
        raise NotImplementedError

    # ----- one update: finiteness, the fp16 scaler ------------------------------------------
    def _backward(self, loss: Tensor, retain_graph: bool = False) -> None:
        scaled = self._scaler.scale(loss) if self._scaler is not None else loss
        scaled.backward(retain_graph=retain_graph)

    def _step(self, optimizer: torch.optim.Optimizer) -> None:
        if self._scaler is not None:
            self._scaler.step(optimizer)
        else:
            optimizer.step()

    def _update(self, name: str, loss: Loss, optimizers: list[torch.optim.Optimizer],
                batch: dict[str, Tensor], retain_graph: bool = False) -> None:
        """Check the loss is finite, backpropagate it and step ``optimizers``."""
        self._check(name, loss, batch)
        self._backward(loss.total, retain_graph=retain_graph)
        for opt in optimizers:
            self._step(opt)
            opt.zero_grad(set_to_none=True)

    def _check(self, name: str, loss: Loss, batch: dict[str, Tensor]) -> None:
        if not self.check_finite or bool(torch.isfinite(loss.total).all()):
            return
        parts = [f"{k}={v.item():.4g}" for k, v in loss.logs.items() if v.numel() == 1]
        self._stop_non_finite(f"{name} is {loss.total.item()} ({', '.join(parts)})", batch)

    def _stop_non_finite(self, what: str, batch: dict[str, Tensor]) -> NoReturn:
        """Raise :class:`NonFiniteLossError` for ``what``, saying whether the batch or the
        networks are at fault."""
        bad = [
            k for k, v in batch.items() if v.is_floating_point() and not torch.isfinite(v).all()
        ]
        where = (
            f" The batch has non-finite values in {bad}: check the dataset."
            if bad
            else " The batch is finite: the networks diverged (try a lower learning rate)."
        )
        raise NonFiniteLossError(
            f"SRCP: {what} at gradient step {self._n_updates + 1}; training stopped before "
            f"applying it.{where}"
        )


    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        # BaseAlgorithm._setup_learn without resetting the env (training is offline).
        self.start_time = time.time_ns()
        if self.ep_info_buffer is None or reset_num_timesteps:
            self.ep_info_buffer = deque(maxlen=self._stats_window_size)
            self.ep_success_buffer = deque(maxlen=self._stats_window_size)
        if reset_num_timesteps:
            self.num_timesteps = 0
            self._episode_num = 0
        else:
            total_timesteps += self.num_timesteps
        self._total_timesteps = total_timesteps
        self._num_timesteps_at_start = self.num_timesteps
        self._last_dump_step = self.num_timesteps
        if self._custom_logger:
            pass
        elif self.tensorboard_log is not None and self.num_timesteps > 0:
            # A continued run (a loaded checkpoint): SB3's folder, but TensorBoard drops
            # the events a killed run logged after this step.
            from srcp_sb3.common.run_log import resumable_logger

            run_id = utils.get_latest_run_id(self.tensorboard_log, tb_log_name)
            folder = f"{self.tensorboard_log}/{tb_log_name}_{max(run_id, 1)}"
            formats = ["stdout", "tensorboard"] if self.verbose >= 1 else ["tensorboard"]
            self._logger = resumable_logger(folder, formats, self.num_timesteps)
        else:
            self._logger = utils.configure_logger(
                self.verbose, self.tensorboard_log, tb_log_name, reset_num_timesteps
            )
        return total_timesteps, self._init_callback(callback, progress_bar)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, OfflineProgressBarCallback()])
        callback.init_callback(self)
        return callback

    def learn(  # type: ignore[override]
        self: SelfOffline,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1000,
        tb_log_name: str = "SRCP",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfOffline:
        """Train offline for ``total_timesteps`` gradient steps.

        :param callback: SB3 callback(s); ``on_step`` runs after every gradient step and
            returning False stops training.
        :param log_interval: dump the logger every this many gradient steps (0: never).
        :param reset_num_timesteps: False continues the step count (and LR schedule).
        """
        self._check_trainable()
        self._check_dataset_sampling(self._require_dataset())
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if self.prefetch:
            batch_size = self.batch_size
            self._prefetcher = BatchPrefetcher(lambda: self._draw_batch(batch_size),
                                               self._np_rng, batch_size)
        try:
            self._learn_loop(total_timesteps, callback, log_interval)
        finally:
            if self._prefetcher is not None:
                self._prefetcher.close()  # the unused batch's draw goes back to the generator
                self._prefetcher = None
        return self

    def _learn_loop(self, total_timesteps: int, callback: BaseCallback,
                    log_interval: int) -> None:
        callback.on_training_start(locals(), globals())
        while self.num_timesteps < total_timesteps:
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            self.train(gradient_steps=1, batch_size=self.batch_size)
            self.num_timesteps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                break
            if log_interval > 0 and self.num_timesteps % log_interval == 0:
                self.dump_logs()
                self._last_dump_step = self.num_timesteps
        if log_interval > 0 and self.num_timesteps != self._last_dump_step:
            self.dump_logs()
            self._last_dump_step = self.num_timesteps
        callback.on_training_end()

    def _update_learning_rate(
        self, optimizers: list[torch.optim.Optimizer] | torch.optim.Optimizer
    ) -> None:
        """Apply the schedule, keeping each optimizer's ``lr_scale`` (φ learns ×5)."""
        lr = self.lr_schedule(self._current_progress_remaining)
        self.logger.record("train/learning_rate", lr)
        if not isinstance(optimizers, list):
            optimizers = [optimizers]
        for opt in optimizers:
            for group in opt.param_groups:
                group["lr"] = lr * group.get("lr_scale", 1.0)

    def train(self, gradient_steps: int, batch_size: int = 512) -> None:
        """``gradient_steps`` updates on fresh dataset batches of ``batch_size``.

        Inside ``learn`` the next batch is drawn in a background thread meanwhile
        (:class:`~srcp_sb3.common.prefetch.BatchPrefetcher`); the batches are the same.
        """
        self._check_trainable()
        self._require_dataset()
        self.policy.set_training_mode(True)
        self._update_learning_rate(list(self.policy.optimizers.values()))
        for _ in range(gradient_steps):
            if self._prefetcher is not None and self._prefetcher.batch_size == batch_size:
                data = self._prefetcher.next()
            else:
                data = self._draw_batch(batch_size)
            batch = self._batch_to_tensors(data)
            self.last_losses = self.train_step(batch)
            self._n_updates += 1
            for key, value in self.last_losses.items():
                self.logger.record_mean(f"train/{key}", value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _check_dataset_sampling(self, dataset: Any) -> None:
        needed = self.policy.objective.sample_options
        accepted = inspect.signature(dataset.sample).parameters
        missing = [k for k in needed if k not in accepted] if not any(
            p.kind is p.VAR_KEYWORD for p in accepted.values()) else []
        if missing:
            raise ValueError(
                f"encoder_loss={self.encoder_loss!r} samples with {missing}, which "
                f"{type(dataset).__name__}.sample does not take: use an OfflineDataset "
                "(srcp_gym.datasets) or add those options to its sample().")

    def _draw_batch(self, batch_size: int) -> dict[str, np.ndarray]:
        return self._require_dataset().sample(batch_size, self._np_rng,
                                              p_randomgoal=self.p_randomgoal,
                                              future_discount=self.future_discount,
                                              **self.policy.objective.sample_options)

    def _batch_to_tensors(self, data: dict[str, np.ndarray]) -> dict[str, Tensor]:
        """The batch as tensors on the device; floats in the policy's dtype (fp32, or float64
        for a ``policy.double()`` model), integer frames as they are."""
        shape = tuple(self.observation_space.shape)
        dtype = param_dtype(self.policy)
        out: dict[str, Tensor] = {}
        extra = tuple(self.policy.objective.batch_views.values())
        for key in ("obs", "next_obs", "goal", *extra):
            if key not in data:
                if key == "goal" and not self.policy.representation.uses_goal:
                    continue
                raise KeyError(f"the dataset batch has no {key!r} entry")
            arr = np.asarray(data[key])
            if arr.shape[1:] != shape:
                raise ValueError(
                    f"dataset batch {key!r} has shape {arr.shape}; expected (B, *{shape})"
                )
            t = torch.as_tensor(arr).to(self.device)
            out[key] = t if not t.is_floating_point() else t.to(dtype)
        action = np.asarray(data["action"], dtype=np.float32)
        low, high = self.action_space.low, self.action_space.high
        if not (np.all(low == -1.0) and np.all(high == 1.0)):
            action = self.policy.scale_action(action).astype(np.float32)
        out["action"] = torch.as_tensor(action).to(self.device, dtype)
        if "action_seq" in data:
            seq = np.asarray(data["action_seq"], dtype=np.float32)
            if not (np.all(low == -1.0) and np.all(high == 1.0)):
                seq = self.policy.scale_action(seq).astype(np.float32)
            out["action_seq"] = torch.as_tensor(seq).to(self.device, dtype)
        n = out["obs"].shape[0]
        discount = data.get("discount")
        if discount is None:
            out["discount"] = torch.ones(n, device=self.device, dtype=dtype)
        else:
            out["discount"] = torch.as_tensor(np.asarray(discount, np.float32)).reshape(n)
            out["discount"] = out["discount"].to(self.device, dtype)
        return out
