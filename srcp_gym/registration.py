"""Gymnasium ids: ``SRCP/{Domain}{Pixels|States}-v0``, ``SRCP/{Domain}{Task}{...}-v0``, with
an offline dataset attached ``SRCP/{Domain}{Pixels|States}-{Dataset}-v0``, and with a DMC-GB
distraction ``SRCP/{Domain}Pixels-{Distraction}-v0`` (e.g. ``SRCP/WalkerPixels-ColorHard-v0``)."""

from __future__ import annotations

import gymnasium as gym

from .distractions import DISTRACTIONS
from .domain_specs import SPECS

NAMESPACE = "SRCP"
ENTRY_POINT = "srcp_gym.registration:make_env"
# ExORL's datasets (one per exploration algorithm) and the random-skill data of `srcp collect`.
DATASET_NAMES = ("aps", "apt", "diayn", "disagreement", "icm", "icm_apt", "proto", "random",
                 "rnd", "smm", "random_skill")


def make_env(dataset=None, dataset_root=None, dataset_options=None, **kwargs) -> gym.Env:
    """Entry point of every id: an `SRCPEnv`, wrapped with its offline dataset when
    ``dataset`` (a name under the dataset root, a path, or an OfflineDataset) is given."""
    from .env import SRCPEnv

    env = SRCPEnv(**kwargs)
    if dataset is None:
        return env
    from .datasets.wrapper import OfflineDatasetWrapper

    try:
        return OfflineDatasetWrapper(env, dataset, dataset_root=dataset_root,
                                     dataset_options=dataset_options)
    except BaseException:
        env.close()
        raise


make_env.metadata = {"render_modes": ["rgb_array"], "render_fps": 30}


def camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def env_id(domain: str, task: str | None = None, obs_type: str = "pixels") -> str:
    return f"{NAMESPACE}/{camel(domain)}{camel(task or '')}{camel(obs_type)}-v0"


def dataset_env_id(domain: str, dataset: str, obs_type: str = "pixels") -> str:
    """E.g. ``SRCP/WalkerPixels-Rnd-v0`` = ``SRCP/WalkerPixels-v0`` with ``dataset="rnd"``."""
    return f"{NAMESPACE}/{camel(domain)}{camel(obs_type)}-{camel(dataset)}-v0"


def distraction_env_id(domain: str, distraction: str) -> str:
    """E.g. ``SRCP/WalkerPixels-ColorHard-v0`` = ``SRCP/WalkerPixels-v0`` with
    ``distraction="color_hard"``."""
    return f"{NAMESPACE}/{camel(domain)}Pixels-{camel(distraction)}-v0"


def distraction_env_ids() -> list[str]:
    return [distraction_env_id(domain, name) for domain in SPECS for name in DISTRACTIONS]


def all_env_ids() -> list[str]:
    ids = []
    for domain, spec in SPECS.items():
        for obs_type in ("pixels", "states"):
            ids.append(env_id(domain, None, obs_type))
            ids.extend(env_id(domain, task, obs_type) for task in spec.tasks)
    return ids


def dataset_env_ids() -> list[str]:
    return [dataset_env_id(domain, name, obs_type) for domain in SPECS
            for obs_type in ("pixels", "states") for name in DATASET_NAMES]


def register_envs() -> None:
    for domain, spec in SPECS.items():
        # On the spec, as Gymnasium's own envs do, so wrappers and SB3's evaluate_policy see
        # it (the env also truncates there itself, for direct construction).
        limit = {"max_episode_steps": spec.steps_per_episode}
        for obs_type in ("pixels", "states"):
            base = {"domain": domain, "obs_type": obs_type, "render_quality": "default"}
            for task in (None, *spec.tasks):
                eid = env_id(domain, task, obs_type)
                if eid not in gym.registry:
                    gym.register(id=eid, entry_point=ENTRY_POINT,
                                 kwargs={**base, "task": task or spec.tasks[0]},
                                 disable_env_checker=True, **limit)
            for name in DATASET_NAMES:
                eid = dataset_env_id(domain, name, obs_type)
                if eid not in gym.registry:
                    gym.register(id=eid, entry_point=ENTRY_POINT,
                                 kwargs={**base, "task": spec.tasks[0], "dataset": name},
                                 disable_env_checker=True, **limit)
        for name in DISTRACTIONS:
            eid = distraction_env_id(domain, name)
            if eid not in gym.registry:
                gym.register(id=eid, entry_point=ENTRY_POINT,
                             kwargs={"domain": domain, "obs_type": "pixels",
                                     "render_quality": "default", "task": spec.tasks[0],
                                     "distraction": name},
                             disable_env_checker=True, **limit)
