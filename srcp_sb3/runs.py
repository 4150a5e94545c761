"""Run folders: `srcp pretrain` (checkpointed, resumable), `srcp eval`, saliency and video.

A run folder holds ``config.json``, ``checkpoints/step_*.zip`` (the latest two), the SB3 CSV
log ``progress.csv`` (with ``eval/<task>`` columns when ``eval_every`` is set, and
``evaluations.npz``; a resume continues both), the final ``model.zip`` and ``eval/*.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from srcp_gym.atomic import atomic_path
from srcp_gym.datasets.paths import dataset_name, safe_name

from .constants import DEFAULT_PRECISION, RunInUseError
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
    precision: str = DEFAULT_PRECISION  # "fp32" / "bf16" / "fp16" / "auto" (SRCP(precision=...))
    compile: bool = False  # torch.compile the networks (SRCP(compile=True)); for CUDA
    dataset_root: str | None = None
    pixels_dir: str | None = None  # frames and caches outside a read-only dataset
    device: str = "auto"
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    #: The episode files the run started on (names and sizes); a resume on others is refused.
    dataset_fingerprint: str | None = None

    @classmethod
    def load(cls, run: str | os.PathLike) -> RunConfig:
        path = Path(run) / "config.json"
        if not path.exists():
            raise FileNotFoundError(
                f"{run} is not a run folder (no config.json); create one with `srcp pretrain "
                f"--out {run} ...`."
            )
        try:
            data = json.loads(path.read_text())
            known = {f.name for f in dataclasses.fields(cls)}
            cfg = cls(**{k: v for k, v in data.items() if k in known})
        except (ValueError, TypeError, AttributeError) as exc:
            raise ValueError(f"{path} is not a valid run config ({exc}).") from exc
        cfg.validate(f"{path}: ")
        return cfg

    def validate(self, where: str = "") -> None:
        """Names that become parts of paths, and the values a run cannot work with."""
        import srcp_gym

        from .common.precision import PRECISION_CHOICES
        from .methods import METHODS

        def positive_int(value: Any, least: int) -> bool:
            return isinstance(value, int) and not isinstance(value, bool) and value >= least

        for name, valid in (("method", list(METHODS)), ("domain", list(srcp_gym.DOMAINS)),
                            ("obs_type", ["pixels", "states"]),
                            ("precision", list(PRECISION_CHOICES))):
            value = getattr(self, name)
            if not isinstance(value, str) or value not in valid:
                raise ValueError(f"{where}{name} must be one of {valid}, got {value!r}.")
        if not isinstance(self.dataset, str | os.PathLike):
            raise ValueError(f"{where}dataset must be a name or a path, got {self.dataset!r}.")
        try:
            dataset_name(Path(self.dataset).name)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}") from None
        for name, least in (("steps", 1), ("batch_size", 2), ("eval_episodes", 1),
                            ("seed", 0), ("checkpoint_every", 0), ("eval_every", 0)):
            value = getattr(self, name)
            if not positive_int(value, least):
                kind = {0: "a non-negative integer", 1: "a positive integer",
                        2: "an integer of at least 2"}[least]
                raise ValueError(f"{where}{name} must be {kind}, got {value!r}.")
        for name in ("policy_kwargs", "hyperparameters"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{where}{name} must be a JSON object (a dict), got "
                                 f"{getattr(self, name)!r}.")

    def save(self, run: str | os.PathLike) -> None:
        write_json_atomic(Path(run) / "config.json", dataclasses.asdict(self))

    @property
    def identity(self) -> dict[str, Any]:
        """What a resumed run must share with the original."""
        d = dataclasses.asdict(self)
        d.pop("steps")
        d.pop("device")
        d.pop("dataset_fingerprint")
        d.pop("pixels_dir")  # where the frames are, not what they are
        for key in ("checkpoint_every", "eval_every", "eval_episodes", "eval_inference"):
            d.pop(key)  # they do not change the trained parameters
        return d


def algorithm_class(policy_obs_type: str):
    from .srcp import SRCP

    return SRCP, ("CnnPolicy" if policy_obs_type == "pixels" else "MlpPolicy")


def load_run_dataset(cfg: RunConfig):
    from srcp_gym.datasets import load_dataset

    return load_dataset(cfg.dataset, cfg.domain, cfg.obs_type, root=cfg.dataset_root,
                        render_quality=cfg.render_quality, render=cfg.obs_type == "pixels",
                        work_dir=cfg.pixels_dir)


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
    with atomic_path(path, keep_suffix=True) as tmp:
        model.save(tmp)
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


def model_steps(path: Path) -> int | None:
    """Gradient steps of a saved model, read from its zip without loading it."""
    try:
        with zipfile.ZipFile(path) as z:
            return int(json.loads(z.read("data"))["num_timesteps"])
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile):
        return None


LOCK = ".srcp.lock"


#: What a fresh run writes before its first checkpoint (removed if it fails before one).
_FRESH_RUN_FILES = ("config.json", "progress.csv", "evaluations.npz")


def pretrain(cfg: RunConfig, out: str | os.PathLike, resume: bool = False,
             progress_bar: bool = True, verbose: int = 1, callback=None):
    """Train ``cfg.method`` on ``cfg.dataset``; resumable from the last checkpoint.

    One process per run folder: a second ``pretrain`` into the same ``out`` is refused while
    the first runs (a lock naming its holder; a crashed holder's lock is taken over).
    ``config.json`` is written only once the dataset is loaded and the model built, and a
    fresh run that fails before its first checkpoint (a NaN loss at step 1, say) removes what
    it wrote, so nothing is left to refuse the corrected command. A resume asking for fewer
    steps than are done, or on other episode files, is refused; a finished model is never
    replaced by an older one.
    """
    from srcp_gym.atomic import holder_lock

    run = Path(out)
    created = not run.exists()
    run.mkdir(parents=True, exist_ok=True)
    fresh = not (run / "config.json").exists()
    try:
        with holder_lock(run / LOCK, lambda holder: RunInUseError(
                f"{run} is being trained by {holder}: one run per folder. Wait for it, or "
                "stop it and pass --resume to continue it.")):
            try:
                return _pretrain(cfg, run, resume, progress_bar, verbose, callback)
            except Exception:  # not Ctrl-C: an interrupted run stays resumable
                if fresh and not checkpoints(run) and not (run / "model.zip").exists():
                    for name in _FRESH_RUN_FILES:
                        (run / name).unlink(missing_ok=True)
                raise
    finally:
        if created and {p.name for p in run.iterdir()} <= {LOCK}:
            (run / LOCK).unlink(missing_ok=True)
            run.rmdir()


def _pretrain(cfg: RunConfig, run: Path, resume: bool, progress_bar: bool, verbose: int,
              callback):
    from .common.run_log import resumable_logger

    cfg.validate()
    if cfg.precision == "auto":  # the run records what "auto" resolved to on this device
        from stable_baselines3.common.utils import get_device

        from srcp_sb3.common.precision import resolve_precision

        cfg.precision = resolve_precision(cfg.precision, get_device(cfg.device))
    existing = (run / "config.json").exists()
    if existing and not resume:
        raise FileExistsError(
            f"{run} already holds a run. Pass --resume to continue it, or choose another --out."
        )
    saved = None
    if resume:
        if not existing:
            raise FileNotFoundError(f"Cannot resume: {run} holds no run (no config.json).")
        saved = RunConfig.load(run)
        if saved.identity != cfg.identity:
            diff = {k: (v, cfg.identity[k]) for k, v in saved.identity.items()
                    if cfg.identity.get(k) != v}
            raise ValueError(f"Cannot resume {run} with different settings: {diff}.")
        done = max([s for s, _ in checkpoints(run)] +
                   [model_steps(run / "model.zip") or 0])
        if cfg.steps < done:
            raise ValueError(f"{run} is already trained for {done} steps; --steps {cfg.steps} "
                             f"is fewer. Its model is kept; pass --steps {done} or more to "
                             "continue it.")

    dataset = load_run_dataset(cfg)
    from srcp_gym.datasets.exorl import fingerprint

    files = getattr(dataset, "files", None)
    cfg.dataset_fingerprint = fingerprint(files) if files is not None else None
    if saved is not None and saved.dataset_fingerprint not in (None, cfg.dataset_fingerprint):
        raise ValueError(
            f"Cannot resume {run}: the episode files of {cfg.dataset} changed since the run "
            "started (files added, removed or rewritten). Restore them, or start a new run.")
    algo, policy = algorithm_class(cfg.obs_type)
    ckpts = checkpoints(run) if resume else []
    if ckpts:
        model = algo.load(ckpts[-1][1], dataset=dataset, device=cfg.device)
    else:
        kwargs = {**method_kwargs(cfg.method), **domain_preset(cfg.domain_preset, cfg.domain),
                  "precision": cfg.precision, "compile": cfg.compile, **cfg.hyperparameters}
        try:
            model = algo(policy, None, dataset=dataset, batch_size=cfg.batch_size,
                         seed=cfg.seed, policy_kwargs=cfg.policy_kwargs or None,
                         device=cfg.device, verbose=verbose, **kwargs)
        except TypeError as exc:  # an unknown key in --hyperparameters / --policy-kwargs
            raise ValueError(f"Bad --hyperparameters or --policy-kwargs: {exc}.") from exc
    run.mkdir(parents=True, exist_ok=True)
    cfg.save(run)
    formats = ["stdout", "csv"] if verbose else ["csv"]
    if model.tensorboard_log:  # from --hyperparameters; continued as progress.csv is
        formats.append("tensorboard")
    model.set_logger(resumable_logger(run, formats, model.num_timesteps,
                                      tensorboard_dir=model.tensorboard_log))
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
    final = run / "model.zip"
    if (model_steps(final) or -1) <= model.num_timesteps:
        save_atomic(model, final)
    return model


def load_run_model(run: str | os.PathLike, dataset=None, checkpoint: str | None = None,
                   device: str = "auto"):
    cfg = RunConfig.load(run)
    path = Path(checkpoint) if checkpoint else Path(run) / "model.zip"
    if checkpoint and not path.is_file():
        raise FileNotFoundError(f"No checkpoint file {path}.")
    if not path.exists():
        ckpts = checkpoints(run)
        if not ckpts:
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
                 skill_update: str = "per_step", distraction: str | None = None,
                 distraction_videos: str | os.PathLike | None = None) -> Path:
    """Zero-shot evaluation of a run on its domain's tasks; writes ``eval/<...>.json``.

    ``distraction`` (a DMC-GB mode, `srcp_gym.DISTRACTIONS`) renders the evaluation episodes
    with it while z is still inferred from the clean dataset; it is part of the settings, so
    the result gets its own file (video modes: ``distraction_videos`` or ``$SRCP_VIDEOS``).

    ``protocol="reward"`` infers z from ``n_inference`` labelled transitions, afresh in each
    of ``n_rounds`` rounds; ``"goal"`` (point-mass maze) conditions on each task's goal
    observation (``goal_source``, ``skill_update``). ``deterministic=None`` evaluates the
    actor as its authors do. The file is named by the settings; an earlier file of the same
    settings keeps the tasks this evaluation did not redo.
    """
    import srcp_gym
    from srcp_gym.distractions import check_distraction, check_videos, resolve_video_dir

    if protocol not in PROTOCOLS:
        raise ValueError(f"Unknown protocol {protocol!r}; valid: {list(PROTOCOLS)}.")
    run = Path(run)
    cfg = RunConfig.load(run)
    env_kwargs: dict[str, Any] = {}
    if check_distraction(distraction) is not None:
        if cfg.obs_type != "pixels":
            raise ValueError(f"--distraction changes pixels; run {run} observes {cfg.obs_type}.")
        env_kwargs["distraction"] = distraction
        if distraction.startswith("video"):  # resolved here: workers need not see the env var
            env_kwargs["distraction_videos"] = str(resolve_video_dir(distraction,
                                                                     distraction_videos))
            check_videos(Path(env_kwargs["distraction_videos"]))  # before any work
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
                  dataset_name=dataset_name(Path(cfg.dataset).name),
                  seed=cfg.seed if seed is None else seed, n_episodes=n_episodes,
                  n_inference=n_inference, n_envs=n_envs, deterministic=deterministic,
                  progress_bar=progress_bar)
    make_env = _EnvFactory(cfg, max_episode_steps, env_kwargs)
    if protocol == "goal":
        result = evaluate_goal_reaching(model, make_env, tasks, dataset=dataset,
                                        goal_source=goal_source, skill_update=skill_update,
                                        **common)
    else:
        result = evaluate_zero_shot(model, dataset, make_env, tasks, n_rounds=n_rounds,
                                    **common)
    result.meta["steps"] = int(model.num_timesteps)
    result.meta["distraction"] = distraction
    if distraction is not None:  # in the file name: it does not overwrite the clean result
        result.settings["distraction"] = distraction
        if "distraction_videos" in env_kwargs:
            result.meta["distraction_videos"] = env_kwargs["distraction_videos"]
    if checkpoint:  # another model than the run's final one
        result.settings["step"] = int(model.num_timesteps)
    if result.seed != cfg.seed:  # an evaluation seed is a setting, not another trained run
        result.settings["eval_seed"] = result.seed
        result.seed = cfg.seed
    full = srcp_gym.DOMAINS[cfg.domain].steps_per_episode()
    result.meta["episode_steps"] = min(max_episode_steps or full, full)
    if result.meta["episode_steps"] != full:  # shorter episodes give other returns
        result.settings["len"] = result.meta["episode_steps"]
    path = inside(run / "eval", result.filename)
    older = _readable_result(path)
    apart = None if older is None else _kept_apart(older, result)
    if apart:  # its own name, as an evaluation with that setting is named; never merged in
        older.settings.update(apart)
        apart_path = inside(run / "eval", older.filename)
        kept = _readable_result(apart_path)
        (older.merged_into(kept) if kept is not None else older).save(apart_path)
        older = None
    if older is not None:
        result = result.merged_into(older)
    return result.save(path)


def _kept_apart(older: ZeroShotResult, new: ZeroShotResult) -> dict[str, int]:
    """The setting that keeps an earlier file of the same name apart from a new result:
    older evaluation code's returns (the same settings gave other numbers), or an earlier
    model's (the run trained on since); empty when the new result joins it."""
    if older.evaluation_version != new.evaluation_version:
        return {"evaluation": older.evaluation_version}
    if older.meta.get("steps", new.meta["steps"]) != new.meta["steps"]:
        return {"step": int(older.meta["steps"])}
    return {}


def _readable_result(path: Path) -> ZeroShotResult | None:
    """The result in ``path``; None when there is none or it cannot be read (an unreadable
    earlier file is replaced, atomically, by the new one)."""
    if not path.exists():
        return None
    try:
        return ZeroShotResult.load(path)
    except ValueError:
        return None


def inside(folder: Path, name: str) -> Path:
    """``folder / name``, refusing a name that would resolve outside ``folder``."""
    path = (folder / name).resolve()
    if path.parent != folder.resolve():
        raise ValueError(f"{name!r} would be written outside {folder}.")
    return folder / name


class _EnvFactory:
    """Picklable env maker for subprocess evaluation."""

    def __init__(self, cfg: RunConfig, max_episode_steps: int | None,
                 env_kwargs: dict[str, Any] | None = None):
        self.cfg, self.max_episode_steps = cfg, max_episode_steps
        self.env_kwargs = dict(env_kwargs or {})

    def __call__(self, task: str):
        return make_eval_env(self.cfg, task, max_episode_steps=self.max_episode_steps,
                             **self.env_kwargs)


def sample_observations(dataset, n: int, seed: int = 0) -> dict[str, np.ndarray]:
    return dataset.sample(n, np.random.default_rng(seed))


__all__ = ["RunConfig", "ZeroShotResult", "evaluate_run", "load_run_model", "pretrain"]
