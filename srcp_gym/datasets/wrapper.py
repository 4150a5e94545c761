"""`OfflineDatasetWrapper`: a live environment with its offline dataset attached."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from .dataset import OfflineDataset, load_dataset


class OfflineDatasetWrapper(gym.Wrapper):
    """Passes the environment through unchanged and carries ``dataset``.

    ``env.get_wrapper_attr("dataset")`` (through any outer wrappers) gives the
    :class:`OfflineDataset` with the sampler and relabelling; ``get_dataset(task=None)`` gives a
    D4RL-style dict. ``dataset`` may be an OfflineDataset, a dataset name under the dataset root
    (``$SRCP_DATA`` or ``~/.srcp/datasets``) or a path; it is loaded for this env's domain,
    observation type and render settings, and checked against the env (ValueError when they
    do not match).
    """

    def __init__(self, env: gym.Env, dataset: OfflineDataset | str | os.PathLike,
                 dataset_root: str | os.PathLike | None = None,
                 dataset_options: Mapping[str, Any] | None = None):
        super().__init__(env)
        if not isinstance(dataset, OfflineDataset):
            base = env.unwrapped
            if not hasattr(base, "domain") or not hasattr(base, "obs_type"):
                raise ValueError(f"{type(base).__name__} is not an srcp_gym environment.")
            settings = base.render_settings if base.obs_type == "pixels" else None
            dataset = load_dataset(dataset, base.domain.name, base.obs_type,
                                   root=dataset_root, render_settings=settings,
                                   frame_stack=getattr(base, "frame_stack", 3),
                                   **dict(dataset_options or {}))
        dataset.check_env(env)
        self.dataset = dataset

    def get_dataset(self, task: str | None = None) -> dict[str, Any]:
        return self.dataset.get_dataset(task)
