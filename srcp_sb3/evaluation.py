"""Zero-shot evaluation (DESIGN.md §4): infer a skill per task from N labelled transitions, run it.

Results are one JSON file per (method, domain, dataset, seed) holding every episode return;
`aggregate` turns a set of them into the paper's table (mean ± std over seeds per task,
domain average, one column per method).
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

DEFAULT_INFERENCE_TRANSITIONS = 10_000
DEFAULT_EPISODES = 10


@dataclass
class ZeroShotResult:
    """Every episode return of one evaluation run."""

    method: str
    domain: str
    dataset: str
    seed: int
    obs_type: str
    n_inference: int
    returns: dict[str, list[float]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def mean(self, task: str) -> float:
        return float(np.mean(self.returns[task]))

    def save(self, path: str | os.PathLike) -> Path:
        return write_json_atomic(path, asdict(self))

    @classmethod
    def load(cls, path: str | os.PathLike) -> ZeroShotResult:
        try:
            data = json.loads(Path(path).read_text())
            return cls(**data)
        except (OSError, json.JSONDecodeError, TypeError) as exc:
            raise ValueError(f"{path} is not a zero-shot result file ({exc}).") from exc

    @property
    def filename(self) -> str:
        return f"{self.method}_{self.domain}_{self.dataset}_seed{self.seed}.json"


def write_json_atomic(path: str | os.PathLike, data: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1)
    os.chmod(tmp, 0o644)  # mkstemp creates 0600
    os.replace(tmp, path)
    return path


def check_render_match(dataset, env: gym.Env) -> None:
    """The policy was trained on the dataset's pixels: evaluate on the same look."""
    dataset_settings = getattr(dataset, "render_settings", None)
    env_settings = getattr(env.unwrapped, "render_settings", None)
    if dataset_settings is None or env_settings is None:
        return
    if getattr(env.unwrapped, "obs_type", "pixels") != "pixels":
        return
    diff = {k: (dataset_settings.get(k), v) for k, v in env_settings.items()
            if k in dataset_settings and dataset_settings[k] != v}
    if diff:
        raise ValueError(
            "The evaluation env renders differently from the dataset the model was trained on: "
            + ", ".join(f"{k}: dataset {a!r} vs env {b!r}" for k, (a, b) in diff.items())
            + ". Make the env with the dataset's settings, e.g. "
            f"render_quality={dataset_settings.get('render_quality')!r}."
        )


def infer_task_skill(model, dataset, task: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """z for `task` from exactly `n` reward-labelled dataset transitions."""
    batch = dataset.sample_labelled(n, task, rng)
    return np.asarray(model.infer_skill(rewards=batch["reward"], obs=batch["next_obs"]))


def run_episodes(model, make_env: Callable[[], gym.Env], z: np.ndarray, n_episodes: int,
                 seed: int, n_envs: int = 1, deterministic: bool = False,
                 progress: tqdm | None = None) -> list[float]:
    """Returns of `n_episodes` episodes of the skill-conditioned policy, `n_envs` at a time."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    n_envs = max(1, min(n_envs, n_episodes))
    fns = [make_env] * n_envs
    venv = SubprocVecEnv(fns, start_method="forkserver") if n_envs > 1 else DummyVecEnv(fns)
    returns: list[float] = []
    try:
        venv.seed(seed)
        obs = venv.reset()
        model.set_skill(np.broadcast_to(z, (n_envs, len(z))).copy())
        running = np.zeros(n_envs)
        started = n_envs
        active = np.ones(n_envs, bool)
        while len(returns) < n_episodes:
            actions, _ = model.predict(obs, deterministic=deterministic)
            obs, rewards, dones, _ = venv.step(actions)
            running += rewards * active
            for i in np.flatnonzero(dones & active):
                returns.append(float(running[i]))
                running[i] = 0.0
                if progress is not None:
                    progress.update(1)
                if started < n_episodes:
                    started += 1
                else:
                    active[i] = False
    finally:
        venv.close()
    return returns[:n_episodes]


def evaluate_zero_shot(
    model,
    dataset,
    make_env: Callable[[str], gym.Env],
    tasks: Sequence[str],
    *,
    method: str = "srcp",
    dataset_name: str = "",
    seed: int = 0,
    n_episodes: int = DEFAULT_EPISODES,
    n_inference: int = DEFAULT_INFERENCE_TRANSITIONS,
    n_envs: int = 1,
    deterministic: bool = False,
    progress_bar: bool = True,
) -> ZeroShotResult:
    """The paper's protocol: per task, z from `n_inference` transitions, then `n_episodes` runs.

    `make_env(task)` builds one evaluation env of that task; its render look must match the
    dataset's. The CFG sampler is stochastic by default (noise resampled every step).
    """
    probe = make_env(tasks[0])
    check_render_match(dataset, probe)
    domain = probe.unwrapped.domain.name
    obs_type = probe.unwrapped.obs_type
    probe.close()
    rng = np.random.default_rng(seed)
    result = ZeroShotResult(method=method, domain=domain, dataset=dataset_name, seed=seed,
                            obs_type=obs_type, n_inference=n_inference)
    with tqdm(total=len(tasks) * n_episodes, desc=f"zero-shot {domain}", unit="ep",
              disable=not progress_bar) as bar:
        for k, task in enumerate(tasks):
            z = infer_task_skill(model, dataset, task, n_inference, rng)
            result.returns[task] = run_episodes(
                model, _bind(make_env, task), z, n_episodes, seed=seed + 1000 * k,
                n_envs=n_envs, deterministic=deterministic, progress=bar)
            result.meta.setdefault("skills", {})[task] = z.tolist()
    return result


def _bind(fn, task):
    def make():
        return fn(task)

    return make


# -- the table ---------------------------------------------------------------------------------
def aggregate(results: Iterable[ZeroShotResult]) -> dict[str, dict[tuple[str, str], list[float]]]:
    """{method: {(domain, task): [per-seed mean return, ...]}}; datasets are pooled like seeds."""
    table: dict[str, dict[tuple[str, str], list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in results:
        for task in r.returns:
            table[r.method][(r.domain, task)].append(r.mean(task))
    return {m: dict(v) for m, v in table.items()}


def _rows(table) -> tuple[list[str], list[list[str]]]:
    methods = sorted(table)
    keys = sorted({k for per in table.values() for k in per})
    header = ["domain", "task", *methods]
    rows = []
    for domain in sorted({d for d, _ in keys}):
        for d, task in keys:
            if d != domain:
                continue
            cells = []
            for m in methods:
                vals = table[m].get((d, task))
                cells.append(f"{np.mean(vals):.1f} ± {np.std(vals):.1f}" if vals else "—")
            rows.append([domain, task, *cells])
        avg = []
        for m in methods:
            per_seed = [np.mean(v) for (d, _), v in table[m].items() if d == domain]
            avg.append(f"**{np.mean(per_seed):.1f}**" if per_seed else "—")
        rows.append([domain, "**average**", *avg])
    return header, rows


def to_markdown(table) -> str:
    header, rows = _rows(table)
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def to_csv(table) -> str:
    header, rows = _rows(table)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    writer.writerows([[c.replace("**", "") for c in r] for r in rows])
    return buf.getvalue()
