"""Which domain a buffer's data comes from, told by the data itself (ExORL files name none).

Each domain fixes the row widths of ``action``, ``physics`` (``physics.get_state()``) and
``observation`` (the flattened state observation). Walker, cheetah and jaco all have 18
physics values and walker and cheetah 6-d actions, so the observation width is what tells
walker data from cheetah data.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..atomic import write_json_atomic
from .errors import CorruptEpisodeError, DatasetMismatchError

WIDTH_KEYS = ("action", "physics", "observation")
#: Written beside ``buffer/`` on the first successful load of a dataset that has no record.
DOMAIN_RECORD = "domain.json"


@functools.cache
def domain_widths(domain: str) -> dict[str, int]:
    """Row widths of ``domain``'s action, physics state and state observation."""
    from ..env import SRCPEnv

    env = SRCPEnv(domain, obs_type="states")
    try:
        env.reset(seed=0)
        return {"action": int(env.action_space.shape[0]),
                "physics": int(env.unwrapped.domain.get_state().size),
                "observation": int(env.observation_space.shape[0])}
    finally:
        env.close()


def episode_widths(shapes: Mapping[str, tuple[int, ...]]) -> dict[str, int]:
    """Row widths from array shapes (T, ...) of an episode."""
    return {k: int(np.prod(shapes[k][1:])) for k in WIDTH_KEYS if k in shapes}


def fitting_domains(widths: Mapping[str, int]) -> list[str]:
    """Every domain whose widths match all of ``widths``."""
    from ..domains import DOMAINS

    return [d for d in DOMAINS
            if all(domain_widths(d)[k] == v for k, v in widths.items())]


def describe_fit(widths: Mapping[str, int]) -> str:
    shown = ", ".join(f"{k} {v}" for k, v in widths.items())
    fits = fitting_domains(widths)
    which = f"it fits {' or '.join(fits)}" if fits else "it fits no domain"
    return f"{shown}; {which}"


def check_episode(path: Path, shapes: Mapping[str, tuple[int, ...]], domain: str,
                  need_observation: bool) -> None:
    """Raise CorruptEpisodeError (with ``mismatch = True``) when the episode is not
    ``domain``'s. The observation must match when ``need_observation``; otherwise a
    different observation width only counts when the widths fit another domain exactly."""
    widths = episode_widths(shapes)
    expected = domain_widths(domain)
    wrong = [k for k in ("action", "physics") if k in widths and widths[k] != expected[k]]
    if "observation" in widths and widths["observation"] != expected["observation"]:
        others = [d for d in fitting_domains(widths) if d != domain]
        if need_observation or others:
            wrong.append("observation")
    if wrong:
        want = ", ".join(f"{k} {expected[k]}" for k in wrong)
        exc = CorruptEpisodeError(f"{path}: its rows do not fit {domain!r} ({want} expected; "
                                  f"the file has {describe_fit(widths)}).")
        exc.widths = widths  # type: ignore[attr-defined]
        raise exc


def mismatch_error(buffer_dir, domain: str, widths: Mapping[str, int]) -> DatasetMismatchError:
    fits = [d for d in fitting_domains(widths) if d != domain]
    hint = (f" Load it as {fits[0]!r} (`--domain {fits[0]}`) or move it under "
            f"<root>/{fits[0]}/." if fits else " Check where it was downloaded or collected.")
    return DatasetMismatchError(
        f"{buffer_dir} does not hold {domain!r} data: every episode's rows have "
        f"{describe_fit(widths)} (a {domain} episode has "
        f"{', '.join(f'{k} {v}' for k, v in domain_widths(domain).items())}).{hint}")


def record_domain(directory: Path, domain: str) -> None:
    """Note the verified domain beside the buffer (atomically); a read-only folder is fine."""
    path = Path(directory) / DOMAIN_RECORD
    if path.exists():
        return
    try:
        write_json_atomic(path, {"domain": domain})
    except OSError:
        pass


def recorded_domain(directory: Path) -> str | None:
    try:
        return json.loads((Path(directory) / DOMAIN_RECORD).read_text()).get("domain")
    except (OSError, ValueError, AttributeError):
        return None
