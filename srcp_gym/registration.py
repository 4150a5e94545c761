"""Gymnasium ids: ``SRCP/{Domain}{Pixels|States}-v0`` and ``SRCP/{Domain}{Task}{...}-v0``."""

from __future__ import annotations

import gymnasium as gym

from .domains import DOMAINS

NAMESPACE = "SRCP"
ENTRY_POINT = "srcp_gym.env:SRCPEnv"


def camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def env_id(domain: str, task: str | None = None, obs_type: str = "pixels") -> str:
    return f"{NAMESPACE}/{camel(domain)}{camel(task or '')}{camel(obs_type)}-v0"


def all_env_ids() -> list[str]:
    ids = []
    for domain, cls in DOMAINS.items():
        for obs_type in ("pixels", "states"):
            ids.append(env_id(domain, None, obs_type))
            ids.extend(env_id(domain, task, obs_type) for task in cls.tasks)
    return ids


def register_envs() -> None:
    for domain, cls in DOMAINS.items():
        for obs_type in ("pixels", "states"):
            for task in (None, *cls.tasks):
                eid = env_id(domain, task, obs_type)
                if eid in gym.registry:
                    continue
                gym.register(
                    id=eid,
                    entry_point=ENTRY_POINT,
                    kwargs={
                        "domain": domain,
                        "task": task or cls.tasks[0],
                        "obs_type": obs_type,
                        "render_quality": "default",
                    },
                    disable_env_checker=True,
                )
