"""What a model was trained for, and whether an observation, dataset, env or file fits it.

A model records its domain, tasks and (for pixels) render look from its dataset or env;
data or an env of another domain or look is refused with one line saying what to use.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper


def check_model_file(path: Any) -> Any:
    """The path SB3 will open, or a FileNotFoundError that names the file looked for."""
    if not isinstance(path, str | pathlib.Path):
        return path
    p = pathlib.Path(path)
    candidates = [p] if p.suffix == ".zip" else [p, p.with_name(p.name + ".zip")]
    for c in candidates:
        if c.is_file():
            return c
    raise FileNotFoundError(f"No model file at {' or '.join(map(str, candidates))}.")


#: The largest |value| of a float observation ``predict`` takes: far beyond any state of the
#: domains, and far below where the encoder's float32 overflows to NaN actions (~1e19).
OBS_LIMIT = 1e6


def check_observation(obs: Any, space: spaces.Box) -> None:
    """Raise ValueError unless ``obs`` (one observation or a batch) fits ``space`` (float
    observations also within ±:data:`OBS_LIMIT`)."""
    arr = np.asarray(obs)
    shape = tuple(space.shape)
    if arr.shape != shape and (arr.ndim != len(shape) + 1 or arr.shape[1:] != shape):
        hint = ""
        if len(shape) == 3 and arr.shape[-3:] == (shape[1], shape[2], shape[0]):
            hint = " (these look channels-last: the env's frames are channels-first)"
        raise ValueError(f"Observations must have shape {shape} or (N, *{shape}), got "
                         f"{arr.shape}{hint}.")
    expected = f"{space.dtype} in [{np.min(space.low)}, {np.max(space.high)}]"
    if np.issubdtype(space.dtype, np.integer):
        if not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(
                f"Observations must be {expected} (pixels as stored by the env), got "
                f"{arr.dtype}{' in [0, 1]' if arr.size and arr.max() <= 1 else ''}: pass the "
                "env's uint8 frames, not normalised floats.")
    elif not np.issubdtype(arr.dtype, np.number) or not np.isfinite(arr).all():
        raise ValueError(f"Observations must be finite {expected}, got NaN, inf or "
                         f"{arr.dtype} values.")
    if arr.size and (np.any(arr < space.low) or np.any(arr > space.high)):
        raise ValueError(f"Observations must be {expected}; got values in "
                         f"[{arr.min()}, {arr.max()}].")
    if arr.size and not np.issubdtype(space.dtype, np.integer) and \
            np.abs(arr).max() > OBS_LIMIT:
        raise ValueError(f"Observations must lie in [-{OBS_LIMIT:g}, {OBS_LIMIT:g}] (larger "
                         "values overflow the networks' float32 into NaN actions); got values "
                         f"in [{arr.min():g}, {arr.max():g}].")


def spaces_from_dataset(dataset: Any) -> tuple[spaces.Box, spaces.Box]:
    """The observation and action spaces of an offline dataset (for a model without env)."""
    shape = tuple(int(s) for s in dataset.observation_shape)
    if dataset.obs_type == "pixels":
        observation_space = spaces.Box(0, 255, shape, np.uint8)
    else:
        observation_space = spaces.Box(-np.inf, np.inf, shape, np.float32)
    return observation_space, spaces.Box(-1.0, 1.0, (int(dataset.action_dim),), np.float32)


def local_env(env: VecEnv | None) -> Any:
    """The first gymnasium env of a (wrapped) DummyVecEnv, else None."""
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    if isinstance(env, DummyVecEnv):
        return env.envs[0]
    return None


def dataset_from_env(env: VecEnv | None) -> Any:
    """The offline dataset a (wrapped) local env carries, else None."""
    local = local_env(env)
    if local is None:
        return None
    try:
        return local.get_wrapper_attr("dataset")
    except AttributeError:
        return None


def check_dataset(dataset: Any, observation_space: spaces.Space, action_space: spaces.Space,
                  pixel_policy: bool, policy_name: str, env: Any = None) -> None:
    """Raise ValueError unless ``dataset``'s observations and actions fit the spaces, its
    observation type fits the policy, and it fits the local ``env`` (if any)."""
    action_dim = int(np.prod(action_space.shape))
    if int(dataset.action_dim) != action_dim:
        raise ValueError(
            f"The dataset's actions have {dataset.action_dim} dimensions but the env's "
            f"action space {action_space} has {action_dim}: "
            f"dataset ({getattr(dataset, 'domain', '?')}) and env do not match."
        )
    if tuple(dataset.observation_shape) != tuple(observation_space.shape):
        raise ValueError(
            f"The dataset's observations have shape {tuple(dataset.observation_shape)} "
            f"but the observation space is {observation_space}."
        )
    obs_type = getattr(dataset, "obs_type", None)
    if obs_type is not None and (obs_type == "pixels") != pixel_policy:
        raise ValueError(
            f"A {obs_type!r} dataset needs "
            f"{'CnnPolicy' if obs_type == 'pixels' else 'MlpPolicy'}, got {policy_name}."
        )
    if env is not None and hasattr(dataset, "check_env"):
        dataset.check_env(env)


def env_identity(env: Any) -> tuple[str, tuple[str, ...], dict[str, Any] | None] | None:
    """``(domain, tasks, render settings or None for states)`` of an srcp_gym env, else None."""
    base = getattr(env, "unwrapped", None)
    domain = getattr(base, "domain", None)
    if domain is None or not hasattr(domain, "name"):
        return None
    pixels = getattr(base, "obs_type", None) == "pixels"
    look = dict(base.render_settings) if pixels else None
    return domain.name, tuple(domain.tasks), look


def check_identity(model_domain: str | None, model_look: dict[str, Any] | None,
                   domain: str | None, look: Any, what: str) -> None:
    """Refuse data or an env (``what``) of another domain or render look than the model's."""
    if domain is not None and model_domain is not None and domain != model_domain:
        raise ValueError(f"This model was trained on {model_domain!r}; the {what} is "
                         f"{domain!r}. Use a {model_domain} {what}, or train a model for "
                         f"{domain}.")
    if look and model_look:
        from srcp_gym.rendering import settings_diff

        diff = settings_diff(model_look, look)
        if diff:
            raise ValueError(
                f"This model was trained on pixels rendered with {model_look}; the {what} "
                f"renders with {dict(look)} ({diff}). Make the {what} with the model's "
                "settings.")


class IdentityMixin:
    """A model's dataset and env, checked against what it was trained for: ``set_dataset``,
    ``set_env`` and the record of its domain, tasks and render look."""

    domain: str | None
    tasks: tuple[str, ...] | None
    render_settings: dict[str, Any] | None
    _dataset: Any

    def _pixel_policy(self) -> bool:
        raise NotImplementedError

    def set_dataset(self, dataset: Any) -> None:
        """Attach an offline dataset after checking it against the spaces and the env.

        Raises ValueError when its observations or actions do not match.
        """
        if dataset is None:
            self._dataset = None
            return
        check_dataset(dataset, self.observation_space, self.action_space, self._pixel_policy(),
                      getattr(self.policy_class, "__name__", str(self.policy_class)),
                      local_env(self.env))
        check_identity(self.domain, self.render_settings,
                       getattr(dataset, "domain", None),
                       getattr(dataset, "render_settings", None), "dataset")
        self._dataset = dataset
        self.domain = getattr(dataset, "domain", None) or self.domain
        if self.domain is not None and self.tasks is None:
            self.tasks = tuple(getattr(dataset, "tasks", ()) or ()) or None
        self.render_settings = getattr(dataset, "render_settings", None) or self.render_settings

    def _record_env_identity(self, env: Any) -> None:
        found = env_identity(env)
        if found is None:
            return
        domain, tasks, look = found
        check_identity(getattr(self, "domain", None),
                       getattr(self, "render_settings", None), domain, look, "env")
        self.domain, self.tasks = domain, tasks
        if look is not None:
            self.render_settings = look

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._record_env_identity(local_env(self.env))
        found = dataset_from_env(self.env)
        if found is not None:
            self.set_dataset(found)
