"""Zero-shot evaluation (DESIGN.md §4): infer a skill per task, run the policy with it.

Two protocols: ``reward`` (z from N reward-labelled dataset transitions; every domain) and
``goal`` (z from a goal observation, recomputed every step; point-mass maze). Results are
one JSON file per (method, domain, dataset, seed[, protocol]) holding every episode return;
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

from .common.callbacks import ZeroShotEvalCallback

DEFAULT_INFERENCE_TRANSITIONS = 10_000
DEFAULT_EPISODES = 10
GOAL_MARK = " (goal)"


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
    protocol: str = "reward"
    success: dict[str, list[float]] = field(default_factory=dict)  # goal protocol: 1 = reached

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
        suffix = "" if self.protocol == "reward" else f"_{self.protocol}"
        return f"{self.method}_{self.domain}_{self.dataset}_seed{self.seed}{suffix}.json"

    def label(self, task: str) -> str:
        """The task's row name in tables: goal-reaching rows are marked."""
        return task if self.protocol == "reward" else f"{task}{GOAL_MARK}"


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
    try:
        return np.asarray(model.infer_skill(rewards=batch["reward"], obs=batch["next_obs"]))
    except ValueError as exc:
        raise ValueError(f"Cannot infer a skill for task {task!r}: {exc}") from exc


@dataclass
class Episodes:
    """What `rollouts` measured: one entry per finished episode."""

    returns: list[float] = field(default_factory=list)
    min_goal_distance: list[float] = field(default_factory=list)


def rollouts(model, make_env: Callable[[], gym.Env], z: np.ndarray | None, n_episodes: int,
             seed: int, n_envs: int = 1, deterministic: bool = False,
             progress: tqdm | None = None, skill_fn: Callable[[np.ndarray], np.ndarray] | None
             = None, goal_task: str | None = None) -> Episodes:
    """Run `n_episodes` episodes of the skill-conditioned policy, `n_envs` at a time.

    The skill is `z` throughout, or `skill_fn(obs)` ((n_envs, z_dim)) recomputed every step.
    With `goal_task`, each episode also records its closest distance to that task's goal
    (from ``info["goal_distance"]``).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if (z is None) == (skill_fn is None):
        raise ValueError("Give either a fixed skill z or a skill_fn, not both.")
    n_envs = max(1, min(n_envs, n_episodes))
    fns = [make_env] * n_envs
    venv = SubprocVecEnv(fns, start_method="forkserver") if n_envs > 1 else DummyVecEnv(fns)
    out = Episodes()
    try:
        venv.seed(seed)
        obs = venv.reset()
        if z is not None:
            model.set_skill(np.asarray(z))  # one skill, broadcast over the envs
        running = np.zeros(n_envs)
        closest = np.full(n_envs, np.inf)
        started = n_envs
        active = np.ones(n_envs, bool)
        while len(out.returns) < n_episodes:
            if skill_fn is not None:
                model.set_skill(skill_fn(obs), n_envs=n_envs)
            actions, _ = model.predict(obs, deterministic=deterministic)
            obs, rewards, dones, infos = venv.step(actions)
            running += rewards * active
            if goal_task is not None:
                closest = np.minimum(closest, [_goal_distance(i, goal_task) for i in infos])
            for i in np.flatnonzero(dones & active):
                out.returns.append(float(running[i]))
                out.min_goal_distance.append(float(closest[i]))
                running[i], closest[i] = 0.0, np.inf
                if progress is not None:
                    progress.update(1)
                if started < n_episodes:
                    started += 1
                else:
                    active[i] = False
    finally:
        venv.close()
    out.returns = out.returns[:n_episodes]
    out.min_goal_distance = out.min_goal_distance[:n_episodes] if goal_task else []
    return out


def _goal_distance(info: dict, task: str) -> float:
    try:
        return float(info["goal_distance"][task])
    except KeyError:
        raise ValueError("The evaluation env reports no goal distances (info['goal_distance']); "
                         "goal reaching needs a domain with goal states.") from None


def run_episodes(model, make_env: Callable[[], gym.Env], z: np.ndarray, n_episodes: int,
                 seed: int, n_envs: int = 1, deterministic: bool = False,
                 progress: tqdm | None = None) -> list[float]:
    """Returns of `n_episodes` episodes with the fixed skill `z`, `n_envs` at a time."""
    return rollouts(model, make_env, z, n_episodes, seed, n_envs, deterministic,
                    progress).returns


def evaluate_zero_shot(
    model,
    dataset,
    make_env: Callable[[str], gym.Env],
    tasks: Sequence[str],
    *,
    method: str | None = None,
    dataset_name: str | None = None,
    seed: int = 0,
    n_episodes: int = DEFAULT_EPISODES,
    n_inference: int = DEFAULT_INFERENCE_TRANSITIONS,
    n_envs: int = 1,
    deterministic: bool = False,
    progress_bar: bool = True,
) -> ZeroShotResult:
    """The paper's protocol: per task, z from `n_inference` transitions (the whole dataset if
    it is smaller), then `n_episodes` runs.

    `make_env(task)` builds one evaluation env of that task; its render look must match the
    dataset's. The CFG sampler is stochastic by default (noise resampled every step).
    """
    probe = make_env(tasks[0])
    check_render_match(dataset, probe)
    domain = probe.unwrapped.domain.name
    obs_type = probe.unwrapped.obs_type
    probe.close()
    # A dataset smaller than the budget is used whole.
    n_inference = min(n_inference, getattr(dataset, "n_transitions", n_inference))
    rng = np.random.default_rng(seed)
    result = ZeroShotResult(method=_method_name(model, method),
                            domain=domain, dataset=_dataset_name(dataset, dataset_name),
                            seed=seed, obs_type=obs_type, n_inference=n_inference)
    with tqdm(total=len(tasks) * n_episodes, desc=f"zero-shot {domain}", unit="ep",
              disable=not progress_bar) as bar:
        for k, task in enumerate(tasks):
            z = infer_task_skill(model, dataset, task, n_inference, rng)
            result.returns[task] = run_episodes(
                model, _bind(make_env, task), z, n_episodes, seed=seed + 1000 * k,
                n_envs=n_envs, deterministic=deterministic, progress=bar)
            result.meta.setdefault("skills", {})[task] = z.tolist()
    return result


def evaluate_goal_reaching(
    model,
    make_env: Callable[[str], gym.Env],
    tasks: Sequence[str],
    *,
    dataset=None,
    method: str | None = None,
    dataset_name: str | None = None,
    seed: int = 0,
    n_episodes: int = DEFAULT_EPISODES,
    n_envs: int = 1,
    deterministic: bool = False,
    progress_bar: bool = True,
) -> ZeroShotResult:
    """Goal reaching (DESIGN.md §4): per task, the goal is the observation at the task's target.

    Every step the skill is ``model.skill_for_goal(goal, obs)`` (HILP: √d·normalize(φ(g) − φ(s));
    FB: B(g)). Records the task's return and whether the episode came within the domain's
    ``goal_radius`` of the goal (``success``, 1 or 0).
    """
    probe = make_env(tasks[0])
    if dataset is not None:
        check_render_match(dataset, probe)
    domain = probe.unwrapped.domain
    obs_type = probe.unwrapped.obs_type
    probe.close()
    if domain.goal_radius is None:
        domain.goal_state(tasks[0])  # raises the domain's explanation
    result = ZeroShotResult(method=_method_name(model, method), domain=domain.name,
                            dataset=_dataset_name(dataset, dataset_name), seed=seed,
                            obs_type=obs_type, n_inference=0, protocol="goal")
    with tqdm(total=len(tasks) * n_episodes, desc=f"goal reaching {domain.name}", unit="ep",
              disable=not progress_bar) as bar:
        for k, task in enumerate(tasks):
            env = make_env(task)
            goal = env.unwrapped.goal_observation(task)
            env.close()

            def skill_fn(obs, goal=goal):
                return np.atleast_2d(model.skill_for_goal(np.repeat(goal[None], len(obs), 0),
                                                          obs))

            episodes = rollouts(model, _bind(make_env, task), None, n_episodes,
                                seed=seed + 1000 * k, n_envs=n_envs, deterministic=deterministic,
                                progress=bar, skill_fn=skill_fn, goal_task=task)
            result.returns[task] = episodes.returns
            result.success[task] = [float(d <= domain.goal_radius)
                                    for d in episodes.min_goal_distance]
            result.meta.setdefault("min_goal_distance", {})[task] = episodes.min_goal_distance
    return result


class ZeroShotTaskEvalCallback(ZeroShotEvalCallback):
    """SB3 ``EvalCallback`` for zero-shot RL: every ``eval_freq`` gradient steps, run the
    protocol of `evaluate_zero_shot` on ``tasks`` with a few episodes.

    Logs ``eval/<task>`` (mean return) and ``eval/mean_return``; keeps every evaluation in
    ``self.evaluations`` and, with ``log_path``, in an ``.npz`` like SB3's (``timesteps``,
    ``results`` of shape (n_evals, n_tasks, n_episodes), ``tasks``), rewritten atomically.
    The skill-inference sample is the same at every evaluation (``seed``), so the curve
    shows the model changing, not the sample. A resumed run appends to an existing
    ``log_path`` (evaluations after the resume point are dropped, as they are redone).
    """

    def __init__(self, dataset, make_env: Callable[[str], gym.Env], tasks: Sequence[str],
                 eval_freq: int = 10_000, n_episodes: int = 1,
                 n_inference: int = DEFAULT_INFERENCE_TRANSITIONS, n_envs: int = 1,
                 seed: int = 0, log_path: str | os.PathLike | None = None,
                 eval_at_start: bool = False, verbose: int = 0) -> None:
        if not tasks:
            raise ValueError("ZeroShotTaskEvalCallback needs at least one task.")
        super().__init__(self._run, eval_freq=eval_freq, eval_at_start=eval_at_start,
                         prefix="eval", verbose=verbose)
        self.dataset, self.make_env, self.tasks = dataset, make_env, list(tasks)
        self.n_episodes, self.n_inference, self.n_envs = n_episodes, n_inference, n_envs
        self.seed = seed
        self.log_path = Path(log_path) if log_path is not None else None
        self._timesteps: list[int] = []
        self._returns: list[list[list[float]]] = []

    def _on_training_start(self) -> None:
        self._load_earlier()
        super()._on_training_start()

    def _load_earlier(self) -> None:
        """A resumed run keeps the evaluations already in ``log_path`` (up to now)."""
        if self.log_path is None or not self.log_path.exists() or self._timesteps:
            return
        try:
            with np.load(self.log_path) as old:
                steps, results, tasks = old["timesteps"], old["results"], list(old["tasks"])
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"{self.log_path} is not an evaluations file ({exc}); move it "
                             "away or choose another log_path.") from exc
        if tasks != self.tasks or (len(results) and results.shape[2] != self.n_episodes):
            raise ValueError(
                f"{self.log_path} holds evaluations of tasks {tasks} with "
                f"{results.shape[2] if len(results) else '?'} episodes, not {self.tasks} with "
                f"{self.n_episodes}: move it away or choose another log_path.")
        keep = steps <= self.model.num_timesteps
        self._timesteps = [int(t) for t in steps[keep]]
        self._returns = results[keep].tolist()

    def _run(self, model) -> dict[str, float]:
        result = evaluate_zero_shot(
            model, self.dataset, self.make_env, self.tasks, seed=self.seed,
            n_episodes=self.n_episodes, n_inference=self.n_inference, n_envs=self.n_envs,
            progress_bar=False)
        self._timesteps.append(int(model.num_timesteps))
        self._returns.append([result.returns[t] for t in self.tasks])
        if self.log_path is not None:
            self._save()
        means = {t: result.mean(t) for t in self.tasks}
        return {**means, "mean_return": float(np.mean(list(means.values())))}

    def _save(self) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.log_path.with_name(f".{self.log_path.stem}.tmp.npz")
        np.savez(tmp, timesteps=np.asarray(self._timesteps),
                 results=np.asarray(self._returns), tasks=np.asarray(self.tasks))
        os.replace(tmp, self.log_path)


def _method_name(model, given: str | None) -> str:
    return given if given is not None else str(getattr(model, "method", "srcp"))


def _dataset_name(dataset, given: str | None) -> str:
    if given is not None:
        return given
    return str(getattr(getattr(dataset, "location", None), "name", "") or "")


def _bind(fn, task):
    def make():
        return fn(task)

    return make


# -- the table ---------------------------------------------------------------------------------
def aggregate(results: Iterable[ZeroShotResult], metric: str = "return"
              ) -> dict[str, dict[tuple[str, str], list[float]]]:
    """{method: {(domain, task): [per-seed mean, ...]}}; datasets are pooled like seeds.

    ``metric="return"`` (every result) or ``"success"`` (goal-reaching results only, in %).
    """
    if metric not in ("return", "success"):
        raise ValueError(f"metric must be 'return' or 'success', got {metric!r}")
    table: dict[str, dict[tuple[str, str], list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in results:
        values = r.returns if metric == "return" else r.success
        for task, per_episode in values.items():
            scale = 100.0 if metric == "success" else 1.0  # success rates in percent
            table[r.method][(r.domain, r.label(task))].append(scale * float(np.mean(per_episode)))
    return {m: dict(v) for m, v in table.items()}


def _rows(table) -> tuple[list[str], list[list[str]]]:
    methods = sorted(table)
    keys = sorted({k for per in table.values() for k in per})
    header = ["domain", "task", *methods]
    rows = []
    # Reward-based and goal-reaching rows of a domain are averaged separately.
    groups = sorted({(d, t.endswith(GOAL_MARK)) for d, t in keys})
    for domain, goal in groups:
        group = [k for k in keys if k[0] == domain and k[1].endswith(GOAL_MARK) == goal]
        for key in group:
            cells = []
            for m in methods:
                vals = table[m].get(key)
                cells.append(f"{np.mean(vals):.1f} ± {np.std(vals):.1f}" if vals else "—")
            rows.append([domain, key[1], *cells])
        avg = []
        for m in methods:
            per_task = [np.mean(table[m][k]) for k in group if k in table[m]]
            avg.append(f"**{np.mean(per_task):.1f}**" if per_task else "—")
        rows.append([domain, f"**average{GOAL_MARK if goal else ''}**", *avg])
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
