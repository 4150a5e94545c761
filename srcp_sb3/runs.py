"""Run folders: `srcp pretrain` (checkpointed, resumable), `srcp eval`, saliency and video.

A run folder holds ``config.json``, ``checkpoints/step_*.zip`` (the latest two), the SB3 CSV
log ``progress*.csv`` (with ``eval/<task>`` columns when ``eval_every`` is set, and
``evaluations.npz``), the final ``model.zip`` and ``eval/*.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .evaluation import (
    DEFAULT_EPISODES,
    DEFAULT_INFERENCE_TRANSITIONS,
    DEFAULT_ROUNDS,
    ZeroShotResult,
    ZeroShotTaskEvalCallback,
    evaluate_goal_reaching,
    evaluate_zero_shot,
    write_json_atomic,
)
from .methods import domain_preset, method_kwargs

CHECKPOINT_RE = re.compile(r"step_(\d+)\.zip$")


@dataclass
class RunConfig:
    """Everything that decides a pretraining run; stored as ``config.json``."""

    domain: str = "walker"
    dataset: str = "rnd"
    method: str = "srcp"
    steps: int = 500_000
    seed: int = 0
    obs_type: str = "pixels"
    batch_size: int = 512
    checkpoint_every: int = 10_000
    eval_every: int = 0  # 0: no evaluation during training
    eval_episodes: int = 1
    eval_inference: int = DEFAULT_INFERENCE_TRANSITIONS
    render_quality: str = "default"
    domain_preset: str | None = None  # e.g. "hilp_authors" (methods.DOMAIN_PRESETS)
    dataset_root: str | None = None
    device: str = "auto"
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparameters: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def load(cls, run: str | os.PathLike) -> RunConfig:
        path = Path(run) / "config.json"
        if not path.exists():
            raise FileNotFoundError(
                f"{run} is not a run folder (no config.json); create one with `srcp pretrain "
                f"--out {run} ...`."
            )
        data = json.loads(path.read_text())
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})

    def save(self, run: str | os.PathLike) -> None:
        write_json_atomic(Path(run) / "config.json", dataclasses.asdict(self))

    @property
    def identity(self) -> dict[str, Any]:
        """What a resumed run must share with the original."""
        d = dataclasses.asdict(self)
        d.pop("steps")
        d.pop("device")
        for key in ("checkpoint_every", "eval_every", "eval_episodes", "eval_inference"):
            d.pop(key)  # they do not change the trained parameters
        return d


def algorithm_class(policy_obs_type: str):
    from .srcp import SRCP

    return SRCP, ("CnnPolicy" if policy_obs_type == "pixels" else "MlpPolicy")


def load_run_dataset(cfg: RunConfig):
    from srcp_gym.datasets import load_dataset

    return load_dataset(cfg.dataset, cfg.domain, cfg.obs_type, root=cfg.dataset_root,
                        render_quality=cfg.render_quality, render=cfg.obs_type == "pixels")


def make_eval_env(cfg: RunConfig, task: str | None = None, **kwargs):
    import srcp_gym

    return srcp_gym.SRCPEnv(cfg.domain, task, obs_type=cfg.obs_type,
                            render_quality=cfg.render_quality, **kwargs)


def checkpoints(run: str | os.PathLike) -> list[tuple[int, Path]]:
    found = []
    for p in (Path(run) / "checkpoints").glob("step_*.zip"):
        m = CHECKPOINT_RE.search(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def save_atomic(model, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)
    return path


class CheckpointEvery(BaseCallback):
    """Atomically saves ``checkpoints/step_N.zip`` every ``every`` steps; keeps the last few."""

    def __init__(self, run: Path, every: int, keep: int = 2):
        super().__init__()
        self.run, self.every, self.keep = Path(run), int(every), keep

    def _on_step(self) -> bool:
        if self.every > 0 and self.model.num_timesteps % self.every == 0:
            name = f"step_{self.model.num_timesteps:09d}.zip"
            save_atomic(self.model, self.run / "checkpoints" / name)
            for _, old in checkpoints(self.run)[: -self.keep]:
                old.unlink(missing_ok=True)
        return True


def _rotate_progress(run: Path) -> None:
    """SB3's CSV logger truncates progress.csv: keep earlier segments beside it."""
    cur = run / "progress.csv"
    if cur.exists() and cur.stat().st_size:
        k = len(list(run.glob("progress.*.csv")))
        os.replace(cur, run / f"progress.{k:03d}.csv")


def pretrain(cfg: RunConfig, out: str | os.PathLike, resume: bool = False,
             progress_bar: bool = True, verbose: int = 1, callback=None):
    """Train ``cfg.method`` on ``cfg.dataset``; resumable from the last checkpoint."""
    from stable_baselines3.common.logger import configure

    run = Path(out)
    existing = (run / "config.json").exists()
    if existing and not resume:
        raise FileExistsError(
            f"{run} already holds a run. Pass --resume to continue it, or choose another --out."
        )
    if resume:
        if not existing:
            raise FileNotFoundError(f"Cannot resume: {run} holds no run (no config.json).")
        saved = RunConfig.load(run)
        if saved.identity != cfg.identity:
            diff = {k: (v, cfg.identity[k]) for k, v in saved.identity.items()
                    if cfg.identity[k] != v}
            raise ValueError(f"Cannot resume {run} with different settings: {diff}.")
    run.mkdir(parents=True, exist_ok=True)
    cfg.save(run)

    dataset = load_run_dataset(cfg)
    algo, policy = algorithm_class(cfg.obs_type)
    ckpts = checkpoints(run) if resume else []
    if ckpts:
        model = algo.load(ckpts[-1][1], dataset=dataset, device=cfg.device)
        _rotate_progress(run)
    else:
        kwargs = {**method_kwargs(cfg.method), **domain_preset(cfg.domain_preset, cfg.domain),
                  **cfg.hyperparameters}
        model = algo(policy, None, dataset=dataset, batch_size=cfg.batch_size, seed=cfg.seed,
                     policy_kwargs=cfg.policy_kwargs or None, device=cfg.device,
                     verbose=verbose, **kwargs)
    model.set_logger(configure(str(run), ["stdout", "csv"] if verbose else ["csv"]))
    remaining = cfg.steps - model.num_timesteps
    callbacks = [CheckpointEvery(run, cfg.checkpoint_every)]
    if cfg.eval_every > 0:
        import srcp_gym

        callbacks.append(ZeroShotTaskEvalCallback(
            dataset, _EnvFactory(cfg, None), srcp_gym.DOMAINS[cfg.domain].tasks,
            eval_freq=cfg.eval_every, n_episodes=cfg.eval_episodes,
            n_inference=cfg.eval_inference, seed=cfg.seed, log_path=run / "evaluations.npz",
            verbose=verbose))
    if callback is not None:
        callbacks.append(callback)
    if remaining > 0:
        model.learn(remaining, callback=callbacks, progress_bar=progress_bar,
                    reset_num_timesteps=False, log_interval=max(1, min(1000, cfg.steps // 50)))
    save_atomic(model, run / "model.zip")
    return model


def load_run_model(run: str | os.PathLike, dataset=None, checkpoint: str | None = None,
                   device: str = "auto"):
    cfg = RunConfig.load(run)
    path = Path(checkpoint) if checkpoint else Path(run) / "model.zip"
    if not path.exists():
        ckpts = checkpoints(run)
        if checkpoint or not ckpts:
            raise FileNotFoundError(f"No model in {run}: neither model.zip nor a checkpoint.")
        path = ckpts[-1][1]
    algo, _ = algorithm_class(cfg.obs_type)
    model = algo.load(path, dataset=dataset, device=device)
    _check_model_matches(model, cfg, path)
    return cfg, model


def _check_model_matches(model, cfg: RunConfig, path: Path) -> None:
    env = make_eval_env(cfg)
    if model.observation_space != env.observation_space or \
            model.action_space.shape != env.action_space.shape:
        raise ValueError(
            f"{path} was trained on observations {model.observation_space} and actions "
            f"{model.action_space.shape}, but the run's domain {cfg.domain!r} ({cfg.obs_type}) "
            f"has {env.observation_space} and {env.action_space.shape}: it is a checkpoint of "
            "another domain or observation type."
        )
    env.close()


PROTOCOLS = ("reward", "goal")


def evaluate_run(run: str | os.PathLike, tasks: list[str] | None = None,
                 n_episodes: int = DEFAULT_EPISODES,
                 n_inference: int = DEFAULT_INFERENCE_TRANSITIONS, n_envs: int = 1,
                 seed: int | None = None, checkpoint: str | None = None,
                 max_episode_steps: int | None = None, progress_bar: bool = True,
                 protocol: str = "reward", n_rounds: int = DEFAULT_ROUNDS,
                 deterministic: bool | None = None, goal_source: str = "dataset",
                 skill_update: str = "per_step") -> Path:
    """Zero-shot evaluation of a run on its domain's tasks; writes ``eval/<...>.json``.

    ``protocol="reward"`` infers z from ``n_inference`` labelled transitions, afresh in each
    of ``n_rounds`` rounds; ``"goal"`` (point-mass maze) conditions on each task's goal
    observation (``goal_source``, ``skill_update``). ``deterministic=None`` evaluates the
    actor as its authors do. The file is named by the settings; an earlier file of the same
    settings keeps the tasks this evaluation did not redo.
    """
    import srcp_gym

    if protocol not in PROTOCOLS:
        raise ValueError(f"Unknown protocol {protocol!r}; valid: {list(PROTOCOLS)}.")
    run = Path(run)
    cfg = RunConfig.load(run)
    all_tasks = list(srcp_gym.DOMAINS[cfg.domain].tasks)
    tasks = all_tasks if not tasks or tasks == ["all"] else tasks
    unknown = set(tasks) - set(all_tasks)
    if unknown:
        raise ValueError(f"Unknown task(s) {sorted(unknown)} for {cfg.domain}; valid: {all_tasks}.")
    if protocol == "goal" and srcp_gym.DOMAINS[cfg.domain].goal_radius is None:
        raise ValueError(f"Goal reaching is defined for point_mass_maze, not {cfg.domain}; "
                         "use --protocol reward.")
    dataset = load_run_dataset(cfg)
    _, model = load_run_model(run, dataset=dataset, checkpoint=checkpoint, device=cfg.device)
    common = dict(method=safe_name(cfg.method, "method"),
                  dataset_name=safe_name(Path(cfg.dataset).name, "dataset"),
                  seed=cfg.seed if seed is None else seed, n_episodes=n_episodes,
                  n_inference=n_inference, n_envs=n_envs, deterministic=deterministic,
                  progress_bar=progress_bar)
    make_env = _EnvFactory(cfg, max_episode_steps)
    if protocol == "goal":
        result = evaluate_goal_reaching(model, make_env, tasks, dataset=dataset,
                                        goal_source=goal_source, skill_update=skill_update,
                                        **common)
    else:
        result = evaluate_zero_shot(model, dataset, make_env, tasks, n_rounds=n_rounds,
                                    **common)
    result.meta["steps"] = int(model.num_timesteps)
    if checkpoint:  # another model than the run's final one
        result.settings["step"] = int(model.num_timesteps)
    path = inside(run / "eval", result.filename)
    if path.exists():
        try:
            result = result.merged_into(ZeroShotResult.load(path))
        except ValueError:
            pass  # an unreadable earlier file is replaced (atomically) by this one
    return result.save(path)


#: Names taken from files (method, dataset, task, domain) become parts of paths.
SAFE_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


def safe_name(name: str, what: str) -> str:
    """``name`` if it can be one path component, else a ValueError naming ``what``."""
    if not isinstance(name, str) or not SAFE_NAME_RE.match(name) or ".." in name:
        raise ValueError(f"The {what} name {name!r} cannot be part of a file name: use "
                         "letters, digits and _ . + - only.")
    return name


def inside(folder: Path, name: str) -> Path:
    """``folder / name``, refusing a name that would resolve outside ``folder``."""
    path = (folder / name).resolve()
    if path.parent != folder.resolve():
        raise ValueError(f"{name!r} would be written outside {folder}.")
    return folder / name


class _EnvFactory:
    """Picklable env maker for subprocess evaluation."""

    def __init__(self, cfg: RunConfig, max_episode_steps: int | None):
        self.cfg, self.max_episode_steps = cfg, max_episode_steps

    def __call__(self, task: str):
        return make_eval_env(self.cfg, task, max_episode_steps=self.max_episode_steps)


def sample_observations(dataset, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    return dataset.sample(n, np.random.default_rng(seed))


__all__ = ["RunConfig", "ZeroShotResult", "evaluate_run", "load_run_model", "pretrain"]
