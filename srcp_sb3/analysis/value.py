"""Value–return analysis: do the model's predicted rewards and values rank trajectories
by their true return? (The paper's "value and performance analysis", Walker Stand.)

Trajectories of varying quality come from the zero-shot policy, the same policy with
Gaussian action noise of a few scales, and uniformly random actions. For each the mean
predicted reward φ(f(s′))ᵀz (successor-feature methods) and the mean predicted value
min_k ψ_k(f(s), a, z)ᵀz are recorded; the Spearman correlation of each with the return
is the number reported.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..common.torch_utils import seeded_global_stream
from . import analysis_dir, pyplot, save_figure

DEFAULT_NOISE_SCALES = (0.0, 0.2, 0.5, 1.0)


def spearman(x: Sequence[float], y: Sequence[float]) -> float:
    """Spearman rank correlation; NaN when either side is constant (no ranking to compare)."""
    from scipy.stats import spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) != len(y):
        raise ValueError(f"spearman: {len(x)} values against {len(y)}.")
    if len(x) < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return float("nan")
    return float(spearmanr(x, y).statistic)


def rollout(model: Any, env: Any, z: np.ndarray, noise_std: float = 0.0,
            random_actions: bool = False, seed: int = 0,
            max_steps: int | None = None) -> dict[str, np.ndarray]:
    """One episode: the policy of skill ``z`` (plus N(0, noise_std) action noise, clipped to
    the action bounds) or uniformly random actions. Returns stacked ``obs``, ``action``,
    ``next_obs`` and ``reward``."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    obs, _ = env.reset(seed=seed)
    model.set_skill(z, n_envs=1)
    deterministic = model.policy.eval_deterministic
    keys: dict[str, list[np.ndarray]] = {"obs": [], "action": [], "next_obs": [], "reward": []}
    with seeded_global_stream(seed):  # SRCP's sampler: the episode follows its seed
        while True:
            if random_actions:
                action = rng.uniform(low, high).astype(np.float32)
            else:
                action, _ = model.predict(obs, deterministic=deterministic)
                if noise_std > 0:
                    action = action + rng.normal(0.0, noise_std, size=action.shape)
                action = np.clip(action, low, high).astype(np.float32)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            for k, v in (("obs", obs), ("action", action), ("next_obs", next_obs),
                         ("reward", np.float32(reward))):
                keys[k].append(np.asarray(v))
            obs = next_obs
            if terminated or truncated or (max_steps and len(keys["reward"]) >= max_steps):
                break
    return {k: np.stack(v) for k, v in keys.items()}


@torch.no_grad()
def trajectory_predictions(model: Any, traj: dict[str, np.ndarray],
                           z: np.ndarray) -> dict[str, float | None]:
    """Mean predicted reward φ(f(s′))ᵀz (None for FB, which has no reward features) and
    mean predicted value min_k ψ_k(f(s), a, z)ᵀz over one trajectory."""
    policy = model.policy
    policy.set_training_mode(False)
    zt = torch.as_tensor(z, dtype=torch.float32, device=model.device)
    pred_reward = None
    if policy.representation.predicts_reward:  # ψ over φ: φ(s′)ᵀz is the predicted reward
        phi = model.basic_features(traj["next_obs"]).float()
        pred_reward = float((phi @ zt).mean())
    obs = torch.as_tensor(traj["obs"]).to(model.device)
    action = torch.as_tensor(traj["action"], dtype=torch.float32, device=model.device)
    h = policy.encoder(obs).float()
    zb = zt.expand(len(h), -1)
    qs = torch.stack([(f.float() * zb).sum(-1) for f in policy.forward_map(h, action, zb)])
    return {"pred_reward": pred_reward, "pred_value": float(qs.min(0).values.mean())}


def value_analysis(run: str | os.PathLike, task: str,
                   noise_scales: Sequence[float] = DEFAULT_NOISE_SCALES,
                   episodes: int = 3, random_episodes: int | None = None,
                   max_steps: int | None = None, seed: int = 0, n_inference: int | None = None,
                   checkpoint: str | None = None) -> dict[str, Any]:
    """Roll out trajectories of varying return, predict their rewards and values, and
    correlate; writes ``<run>/analysis/value_<task>.json``."""
    import srcp_gym
    from srcp_gym.atomic import write_json_atomic
    from srcp_sb3.runs import RunConfig, load_run_dataset, load_run_model, make_eval_env

    cfg = RunConfig.load(run)
    tasks = list(srcp_gym.DOMAINS[cfg.domain].tasks)
    if task not in tasks:
        raise ValueError(f"Unknown task {task!r} for {cfg.domain}; valid: {tasks}.")
    if episodes < 1:
        raise ValueError("episodes must be at least 1.")
    dataset = load_run_dataset(cfg)
    _, model = load_run_model(run, dataset=dataset, checkpoint=checkpoint, device=cfg.device)
    z = model.infer_skill(task=task, n_samples=n_inference, seed=seed)
    env = make_eval_env(cfg, task)
    sources = [(f"noise {s:g}", float(s), False) for s in noise_scales]
    sources.append(("random", 0.0, True))
    trajectories = []
    for name, std, random in sources:
        n = (random_episodes if random_episodes is not None else episodes) if random \
            else episodes
        for k in range(n):
            ep_seed = seed + 1000 * len(trajectories) + k
            traj = rollout(model, env, z, noise_std=std, random_actions=random, seed=ep_seed,
                           max_steps=max_steps)
            trajectories.append({"source": name, "noise_std": std, "seed": ep_seed,
                                 "return": float(traj["reward"].sum()),
                                 "length": int(len(traj["reward"])),
                                 **trajectory_predictions(model, traj, z)})
    env.close()
    returns = [t["return"] for t in trajectories]
    has_reward = model.policy.representation.predicts_reward
    result = {
        "run": str(run), "method": cfg.method, "domain": cfg.domain, "task": task,
        "features": model.features_type, "steps": int(model.num_timesteps),
        "spearman_reward": spearman(returns, [t["pred_reward"] for t in trajectories])
        if has_reward else None,
        "spearman_value": spearman(returns, [t["pred_value"] for t in trajectories]),
        "trajectories": trajectories,
    }
    if not has_reward:
        result["note"] = ("Predicted reward φ(s′)ᵀz is defined for successor-feature (HILP-φ) "
                          "methods only; FB has no reward features, so only the value is "
                          "correlated.")
    # JSON has no NaN: a constant side (no ranking) is written as null.
    for key in ("spearman_reward", "spearman_value"):
        if result[key] is not None and np.isnan(result[key]):
            result[key] = None
    write_json_atomic(analysis_dir(run) / f"value_{task}.json", result)
    return result


def plot_value_analysis(result: dict[str, Any], out: str | os.PathLike) -> Path:
    """Panel (a): return against mean predicted reward / value, coloured by source;
    panel (b): bar chart of the two Spearman correlations."""
    plt = pyplot()
    trajs = result["trajectories"]
    panels = [("pred_reward", "mean predicted reward φ(s′)ᵀz")] \
        if any(t["pred_reward"] is not None for t in trajs) else []
    panels.append(("pred_value", "mean predicted value ψ(s,a,z)ᵀz"))
    fig, axes = plt.subplots(1, len(panels) + 1, figsize=(3.6 * (len(panels) + 1), 3.3))
    sources = list(dict.fromkeys(t["source"] for t in trajs))
    for ax, (key, label) in zip(axes, panels):
        for src in sources:
            pts = [(t[key], t["return"]) for t in trajs if t["source"] == src]
            ax.scatter(*zip(*pts), label=src, s=18)
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel("episode return", fontsize=8)
    axes[0].legend(fontsize=7)
    names = ["reward", "value"] if len(panels) == 2 else ["value"]
    vals = [result[f"spearman_{n}"] for n in names]
    bar = axes[-1]
    bar.bar(names, [0.0 if v is None else v for v in vals], color=["C0", "C1"][:len(names)])
    for i, v in enumerate(vals):
        bar.text(i, 0 if v is None else v, "n/a" if v is None else f"{v:.2f}", ha="center",
                 va="bottom", fontsize=8)
    bar.set_ylim(-1, 1)
    bar.axhline(0, color="k", lw=0.5)
    bar.set_ylabel("Spearman ρ with return", fontsize=8)
    fig.suptitle(f"{result['method']} {result['domain']} {result['task']}", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out)
