"""Zero-shot evaluation (docs/design.md §4): infer a skill per task, run the policy with it.

Two protocols: ``reward`` (z from N reward-labelled dataset transitions, afresh in each of
``n_rounds`` rounds; every domain) and ``goal`` (z from a goal observation; point-mass
maze). Each actor is evaluated the way its authors evaluate it unless told otherwise
(``deterministic=None``: DDPG with its mean, the consistency sampler stochastically).
Results are one JSON file per (method, domain, dataset, seed, protocol, settings) holding
every episode return; `aggregate` turns a set of them into the paper's table (mean ± std
over seeds per task, domain average, one column per method).
"""

from __future__ import annotations

import csv
import io
import json
import os
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm.auto import tqdm

from srcp_gym.atomic import atomic_path, write_json_atomic

from .common.callbacks import ZeroShotEvalCallback
from .constants import (  # noqa: F401 - re-exported; the CLI reads them from .constants
    DEFAULT_EPISODES,
    DEFAULT_INFERENCE_TRANSITIONS,
    DEFAULT_ROUNDS,
)

#: Bumped when the same model, seed and settings would give other returns: 2 = the actor's
#: samples follow the episode seed (SRCP's sampler drew from torch's stream as it stood).
EVALUATION_VERSION = 2
GOAL_MARK = " (goal)"
GOAL_SOURCES = ("dataset", "target")
SKILL_UPDATES = ("per_step", "per_episode")


def resolve_deterministic(model, deterministic: bool | None) -> bool:
    """``None``: the actor's own evaluation mode (``model.eval_deterministic``; False when
    the model does not say)."""
    if deterministic is None:
        return bool(getattr(model, "eval_deterministic", False))
    return bool(deterministic)


def mode_name(deterministic: bool | None) -> str:
    return {True: "deterministic", False: "stochastic", None: "unrecorded"}[deterministic]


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
    deterministic: bool | None = None  # the action mode used (None: an older file)
    n_rounds: int = 1
    #: reward protocol: each round's returns (its own z); ``returns`` holds them all.
    round_returns: dict[str, list[list[float]]] = field(default_factory=dict)
    #: protocol options that change the numbers (goal source, skill update, checkpoint…).
    settings: dict[str, Any] = field(default_factory=dict)
    #: :data:`EVALUATION_VERSION` of the code that wrote it (1: a file from before it).
    evaluation_version: int = 1

    def mean(self, task: str) -> float:
        return float(np.mean(self.returns[task]))

    def save(self, path: str | os.PathLike) -> Path:
        return write_json_atomic(path, asdict(self))

    @classmethod
    def load(cls, path: str | os.PathLike) -> ZeroShotResult:
        try:
            data = json.loads(Path(path).read_text())
            result = cls(**data)
            result._validate()
            return result
        except (OSError, json.JSONDecodeError, TypeError, ValueError) as exc:
            raise ValueError(f"{path} is not a zero-shot result file ({exc}).") from exc

    def _validate(self) -> None:
        for name in ("method", "domain", "dataset", "obs_type", "protocol"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"{name!r} must be a string")
        for name in ("returns", "success"):
            values = getattr(self, name)
            if not isinstance(values, dict) or not all(
                    isinstance(v, list) and v and all(isinstance(x, int | float) for x in v)
                    for v in values.values()):
                raise ValueError(f"{name!r} must map each task to a non-empty list of numbers")

    @property
    def mode(self) -> str:
        """``"deterministic"`` or ``"stochastic"``: how the actor chose its actions."""
        return mode_name(self.deterministic)

    @property
    def tag(self) -> str:
        """Every evaluation setting, as a short name (part of ``filename``)."""
        rounds = f"r{self.n_rounds}" if self.protocol == "reward" else ""
        return "_".join(p for p in (self.protocol, f"ep{self.n_episodes}", rounds,
                                    self.estimand) if p)

    @property
    def estimand(self) -> str:
        """The settings that change what is measured (not how many episodes measure it):
        the inference budget, the action mode and the protocol options."""
        parts = [f"inf{self.n_inference}"] if self.protocol == "reward" else []
        parts += [f"{k}-{v}" for k, v in sorted(self.settings.items())]
        parts.append(self.mode if self.deterministic is not None else "")
        return "_".join(p for p in parts if p)

    @property
    def n_episodes(self) -> int:
        counts = {len(v) for v in self.returns.values()}
        return max(counts, default=0) // max(1, self.n_rounds)

    @property
    def filename(self) -> str:
        """Named by the settings too: an evaluation with other settings keeps its own file."""
        return f"{self.method}_{self.domain}_{self.dataset}_seed{self.seed}_{self.tag}.json"

    def merged_into(self, older: ZeroShotResult) -> ZeroShotResult:
        """This result plus the tasks of an ``older`` one with the same settings that this
        one did not re-evaluate (a later ``srcp eval --tasks`` keeps the earlier tasks)."""
        if older.filename != self.filename:
            raise ValueError("only results with the same settings can be merged")
        merged = ZeroShotResult(**{**asdict(older), **{k: v for k, v in asdict(self).items()
                                                       if not isinstance(v, dict)}})
        for name in ("returns", "success", "round_returns", "meta"):
            old, new = getattr(older, name), getattr(self, name)
            if name == "meta":
                combined = {**old, **new}
                for key, value in new.items():
                    if isinstance(value, dict) and isinstance(old.get(key), dict):
                        combined[key] = {**old[key], **value}
            else:
                combined = {**old, **new}
            setattr(merged, name, combined)
        return merged

    def label(self, task: str) -> str:
        """The task's row name in tables: goal-reaching rows are marked."""
        return task if self.protocol == "reward" else f"{task}{GOAL_MARK}"


def check_render_match(dataset, env: gym.Env) -> None:
    """The policy was trained on the dataset's pixels: evaluate on the same look."""
    dataset_settings = getattr(dataset, "render_settings", None)
    env_settings = getattr(env.unwrapped, "render_settings", None)
    if dataset_settings is None or env_settings is None:
        return
    if getattr(env.unwrapped, "obs_type", "pixels") != "pixels":
        return
    from srcp_gym.rendering import settings_diff

    diff = settings_diff(dataset_settings, env_settings)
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
             = None, goal_task: str | None = None,
             skill_update: str = "per_step") -> Episodes:
    """Run `n_episodes` episodes of the skill-conditioned policy, `n_envs` at a time.

    The skill is `z` throughout, or `skill_fn(obs)` ((n_envs, z_dim)) recomputed every step
    (``skill_update="per_step"``) or at each episode's first step (``"per_episode"``).
    With `goal_task`, each episode also records its closest distance to that task's goal
    (from ``info["goal_distance"]``).
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from .common.torch_utils import seeded_global_stream

    if (z is None) == (skill_fn is None):
        raise ValueError("Give either a fixed skill z or a skill_fn, not both.")
    if skill_update not in SKILL_UPDATES:
        raise ValueError(f"skill_update must be one of {SKILL_UPDATES}, got {skill_update!r}")
    n_envs = max(1, min(n_envs, n_episodes))
    fns = [make_env] * n_envs
    venv = SubprocVecEnv(fns, start_method="forkserver") if n_envs > 1 else DummyVecEnv(fns)
    out = Episodes()
    # The actor's samples (SRCP's sampler) follow the seed too: the same call, the same episodes.
    with seeded_global_stream(seed):
        try:
            venv.seed(seed)
            obs = venv.reset()
            if z is not None:
                model.set_skill(np.asarray(z))  # one skill, broadcast over the envs
            running = np.zeros(n_envs)
            closest = np.full(n_envs, np.inf)
            started = n_envs
            active = np.ones(n_envs, bool)
            fresh = np.ones(n_envs, bool)  # envs at an episode's first step
            skills = None
            while len(out.returns) < n_episodes:
                if skill_fn is not None and (skill_update == "per_step" or fresh.any()):
                    new = np.asarray(skill_fn(obs))
                    skills = new if skills is None or skill_update == "per_step" else \
                        np.where(fresh[:, None], new, skills)
                    model.set_skill(skills, n_envs=n_envs)
                fresh[:] = False
                actions, _ = model.predict(obs, deterministic=deterministic)
                obs, rewards, dones, infos = venv.step(actions)
                running += rewards * active
                if goal_task is not None:
                    closest = np.minimum(closest, [_goal_distance(i, goal_task) for i in infos])
                fresh |= dones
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
                 seed: int, n_envs: int = 1, deterministic: bool | None = None,
                 progress: tqdm | None = None) -> list[float]:
    """Returns of `n_episodes` episodes with the fixed skill `z`, `n_envs` at a time."""
    return rollouts(model, make_env, z, n_episodes, seed, n_envs,
                    resolve_deterministic(model, deterministic), progress).returns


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
    n_rounds: int = DEFAULT_ROUNDS,
    n_envs: int = 1,
    deterministic: bool | None = None,
    progress_bar: bool = True,
) -> ZeroShotResult:
    """The paper's protocol: per task and round, z from `n_inference` fresh transitions (the
    whole dataset if it is smaller), then `n_episodes` runs. The authors' final evaluation
    is 7 rounds of 50 episodes.

    `make_env(task)` builds one evaluation env of that task; its render look must match the
    dataset's. ``deterministic=None`` acts as the actor's authors do (DDPG: the mean;
    consistency: the stochastic sampler, noise resampled every step).
    """
    _check_counts(n_episodes=n_episodes, n_rounds=n_rounds, n_envs=n_envs)
    if n_inference < 1:
        raise ValueError(f"n_inference must be at least 1, got {n_inference}")
    probe = make_env(tasks[0])
    check_render_match(dataset, probe)
    domain = probe.unwrapped.domain.name
    obs_type = probe.unwrapped.obs_type
    probe.close()
    deterministic = resolve_deterministic(model, deterministic)
    available = getattr(dataset, "n_transitions", n_inference)
    if n_inference > available:  # a dataset smaller than the budget is used whole
        warnings.warn(f"The dataset holds {available} transitions, fewer than the "
                      f"{n_inference} asked for skill inference: using all {available}.",
                      stacklevel=2)
        n_inference = available
    rng = np.random.default_rng(seed)
    result = ZeroShotResult(evaluation_version=EVALUATION_VERSION,
                            method=_method_name(model, method),
                            domain=domain, dataset=_dataset_name(dataset, dataset_name),
                            seed=seed, obs_type=obs_type, n_inference=n_inference,
                            deterministic=deterministic, n_rounds=n_rounds)
    with tqdm(total=len(tasks) * n_episodes * n_rounds, desc=f"zero-shot {domain}", unit="ep",
              disable=not progress_bar) as bar:
        for k, task in enumerate(tasks):
            per_round, skills = [], []
            for r in range(n_rounds):
                z = infer_task_skill(model, dataset, task, n_inference, rng)
                per_round.append(run_episodes(
                    model, _bind(make_env, task), z, n_episodes,
                    seed=seed + 1000 * k + ROUND_SEED_STRIDE * r, n_envs=n_envs,
                    deterministic=deterministic, progress=bar))
                skills.append(z.tolist())
            result.round_returns[task] = per_round
            result.returns[task] = [x for returns in per_round for x in returns]
            result.meta.setdefault("skills", {})[task] = skills[0] if n_rounds == 1 else skills
    return result


#: Rounds of one task use episode seeds this far apart.
ROUND_SEED_STRIDE = 100_003


def _check_counts(**counts: int) -> None:
    for name, value in counts.items():
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")


def goal_from_dataset(model, dataset, task: str, n: int, rng: np.random.Generator
                      ) -> np.ndarray:
    """The authors' goal (``get_argmax_goal``): of ``n`` labelled dataset transitions, the
    next observation with the highest reward for ``task``."""
    batch = dataset.sample_labelled(n, task, rng)
    rewards = np.asarray(batch["reward"]).reshape(-1)
    best = int(np.argmax(rewards))
    if not rewards[best] > 0:
        raise ValueError(
            f"No one of the {len(rewards)} sampled dataset transitions has a positive reward "
            f"for {task!r}, so the dataset holds no goal for it: use goal_source='target' "
            "(--goal-source target) or data that reaches the task.")
    return np.asarray(batch["next_obs"][best])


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
    n_inference: int = DEFAULT_INFERENCE_TRANSITIONS,
    n_envs: int = 1,
    deterministic: bool | None = None,
    goal_source: str = "dataset",
    skill_update: str = "per_step",
    progress_bar: bool = True,
) -> ZeroShotResult:
    """Goal reaching (docs/design.md §4) on each task's goal observation.

    ``goal_source``: ``"dataset"`` (the authors': the observation with the highest task reward
    among ``n_inference`` labelled dataset transitions) or ``"target"`` (the observation of
    the task's target state, at rest). The skill is ``model.skill_for_goal(goal, obs)``
    (HILP: √d·normalize(φ(g) − φ(s)); FB: B(g)), recomputed every step (``"per_step"``, the
    default for every method) or once per episode (``"per_episode"``; the authors do this
    for SRCP and per step for HILP). Records the return and whether the episode came within
    the domain's ``goal_radius`` of the task's target (``success``, 1 or 0).
    """
    _check_counts(n_episodes=n_episodes, n_envs=n_envs)
    if goal_source not in GOAL_SOURCES:
        raise ValueError(f"goal_source must be one of {GOAL_SOURCES}, got {goal_source!r}")
    if skill_update not in SKILL_UPDATES:
        raise ValueError(f"skill_update must be one of {SKILL_UPDATES}, got {skill_update!r}")
    if goal_source == "dataset" and dataset is None:
        raise ValueError("goal_source='dataset' needs the dataset (dataset=...).")
    probe = make_env(tasks[0])
    if dataset is not None:
        check_render_match(dataset, probe)
    domain = probe.unwrapped.domain
    obs_type = probe.unwrapped.obs_type
    probe.close()
    if domain.goal_radius is None:
        domain.goal_state(tasks[0])  # raises the domain's explanation
    deterministic = resolve_deterministic(model, deterministic)
    if dataset is not None:
        n_inference = min(n_inference, getattr(dataset, "n_transitions", n_inference))
    rng = np.random.default_rng(seed)
    result = ZeroShotResult(evaluation_version=EVALUATION_VERSION,
                            method=_method_name(model, method), domain=domain.name,
                            dataset=_dataset_name(dataset, dataset_name), seed=seed,
                            obs_type=obs_type,
                            n_inference=n_inference if goal_source == "dataset" else 0,
                            protocol="goal", deterministic=deterministic,
                            settings={"goal": goal_source, "skill": skill_update})
    with tqdm(total=len(tasks) * n_episodes, desc=f"goal reaching {domain.name}", unit="ep",
              disable=not progress_bar) as bar:
        for k, task in enumerate(tasks):
            if goal_source == "dataset":
                goal = goal_from_dataset(model, dataset, task, n_inference, rng)
            else:
                env = make_env(task)
                goal = env.unwrapped.goal_observation(task)
                env.close()

            def skill_fn(obs, goal=goal):
                return np.atleast_2d(model.skill_for_goal(np.repeat(goal[None], len(obs), 0),
                                                          obs))

            episodes = rollouts(model, _bind(make_env, task), None, n_episodes,
                                seed=seed + 1000 * k, n_envs=n_envs, deterministic=deterministic,
                                progress=bar, skill_fn=skill_fn, goal_task=task,
                                skill_update=skill_update)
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
                 eval_at_start: bool = False, deterministic: bool | None = None,
                 verbose: int = 0) -> None:
        if not tasks:
            raise ValueError("ZeroShotTaskEvalCallback needs at least one task.")
        super().__init__(self._run, eval_freq=eval_freq, eval_at_start=eval_at_start,
                         prefix="eval", verbose=verbose)
        self.dataset, self.make_env, self.tasks = dataset, make_env, list(tasks)
        self.n_episodes, self.n_inference, self.n_envs = n_episodes, n_inference, n_envs
        self.seed, self.deterministic = seed, deterministic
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
            deterministic=self.deterministic, progress_bar=False)
        self._timesteps.append(int(model.num_timesteps))
        self._returns.append([result.returns[t] for t in self.tasks])
        if self.log_path is not None:
            self._save()
        means = {t: result.mean(t) for t in self.tasks}
        return {**means, "mean_return": float(np.mean(list(means.values())))}

    def _save(self) -> None:
        with atomic_path(self.log_path, keep_suffix=True) as tmp:
            np.savez(tmp, timesteps=np.asarray(self._timesteps),
                     results=np.asarray(self._returns), tasks=np.asarray(self.tasks))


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
    """{method: {(domain, task): [per-seed mean, ...]}}; datasets are pooled like seeds, and
    rounds like episodes.

    ``metric="return"`` (every result) or ``"success"`` (goal-reaching results only, in %).
    A method evaluated with several settings of one protocol (other than the episode and
    round counts) gets a column per setting, ``"method [estimand]"``, and so do models of one
    method trained on other observations or for other numbers of gradient steps
    (``"srcp [3000 steps]"``), so that they are not averaged together as seeds.
    """
    if metric not in ("return", "success"):
        raise ValueError(f"metric must be 'return' or 'success', got {metric!r}")
    results = list(results)

    def parts(r: ZeroShotResult) -> tuple[str, str, str]:
        steps = r.meta.get("steps")  # None: written before it was recorded
        known = steps is not None and "step" not in r.settings  # a checkpoint's: in estimand
        return r.estimand, r.obs_type, f"{steps} steps" if known else ""

    seen: dict[tuple[str, str], set[tuple[str, str, str]]] = defaultdict(set)
    for r in results:
        seen[(r.method, r.protocol)].add(parts(r))
    table: dict[str, dict[tuple[str, str], list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in results:
        variants = seen[(r.method, r.protocol)]
        varying = [p for i, p in enumerate(parts(r)) if p and len({v[i] for v in variants}) > 1]
        column = f"{r.method} [{', '.join(varying)}]" if varying else r.method
        values = r.returns if metric == "return" else r.success
        for task, per_episode in values.items():
            scale = 100.0 if metric == "success" else 1.0  # success rates in percent
            table[column][(r.domain, r.label(task))].append(scale * float(np.mean(per_episode)))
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
                # A spread only where there is one: a single seed has no ± (not "± 0.0").
                cells.append("—" if not vals else f"{np.mean(vals):.1f}" if len(vals) == 1
                             else f"{np.mean(vals):.1f} ± {np.std(vals):.1f}")
            rows.append([domain, key[1], *cells])
        avg = []
        for m in methods:
            per_task = [np.mean(table[m][k]) for k in group if k in table[m]]
            avg.append(f"**{np.mean(per_task):.1f}**" if per_task else "—")
        rows.append([domain, f"**average{GOAL_MARK if goal else ''}**", *avg])
    return header, rows


def seeds_per_method(table) -> dict[str, int]:
    """The largest number of seeds (values per cell) of each method in ``table``."""
    return {m: max((len(v) for v in per.values()), default=0) for m, per in table.items()}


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
