"""Pictures a person reads: saliency grids (paper Fig. 1b) and zero-shot episode videos."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .common.saliency import SALIENCY_QUANTILE, guided_attribution, saliency_mask, sf_q_value


def saliency_maps(policy, obs: np.ndarray, action: np.ndarray, z: np.ndarray,
                  quantile: float = SALIENCY_QUANTILE) -> tuple[np.ndarray, np.ndarray]:
    """Guided-backprop |∂Q/∂o| (max over RGB, per frame) and the top-(1-quantile) mask.

    Q = F1(f(o), a, z)ᵀz, exactly what trains the saliency-dynamics encoder.
    Returns (heat, mask), each (B, n_frames, H, W).
    """
    device = next(policy.parameters()).device
    o = torch.as_tensor(obs, device=device)
    a = torch.as_tensor(action, dtype=torch.float32, device=device)
    zt = torch.as_tensor(z, dtype=torch.float32, device=device).expand(len(o), -1)

    def q_fn(x):
        return sf_q_value(policy.forward_map, policy.encoder(x), a, zt)

    attr = guided_attribution(o, q_fn, (policy.encoder, policy.forward_map))
    n_frames = attr.shape[1] // 3
    heat = attr.abs().reshape(len(o), n_frames, 3, *attr.shape[2:]).amax(2)
    mask = saliency_mask(attr, n_frames=n_frames, quantile=quantile)[:, ::3]
    return heat.cpu().numpy(), mask.cpu().numpy()


def saliency_grid(policy, obs: np.ndarray, action: np.ndarray, z: np.ndarray,
                  path: str | os.PathLike, quantile: float = SALIENCY_QUANTILE,
                  title: str = "") -> Path:
    """One row per observation: the newest frame, its saliency mask, the heatmap overlaid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if obs.ndim != 4 or obs.shape[1] % 3:
        raise ValueError(
            f"Saliency pictures need stacked RGB pixels (B, 3k, H, W), got {obs.shape}."
        )
    heat, mask = saliency_maps(policy, obs, action, z, quantile)
    n = len(obs)
    fig, axes = plt.subplots(n, 3, figsize=(5.4, 1.9 * n), squeeze=False)
    for i in range(n):
        frame = obs[i, -3:].transpose(1, 2, 0)
        h = heat[i, -1]
        h = h / (h.max() + 1e-12)
        masked = frame * mask[i, -1][..., None]
        axes[i, 0].imshow(frame)
        axes[i, 1].imshow(masked.astype(np.uint8))
        axes[i, 2].imshow(frame)
        shown = axes[i, 2].imshow(h, cmap="jet", alpha=0.5, vmin=0, vmax=1)
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
    for ax, label in zip(axes[0], ["observation", f"mask (top {1 - quantile:.0%})", "attention"]):
        ax.set_title(label, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _attention_colorbar(fig, shown, axes[:, -1])
    from srcp_gym.atomic import save_figure

    return save_figure(fig, path)


def _attention_colorbar(fig, image, axes) -> None:
    """One bar, right of the figure, for the attention maps (each scaled to its own
    maximum); the plots make room for it."""
    fig.subplots_adjust(right=0.84)
    bar = fig.colorbar(image, cax=fig.add_axes((0.87, 0.3, 0.025, 0.4)), ticks=[0, 0.5, 1])
    bar.set_label("attention: |guided backprop|\n÷ the frame's maximum", fontsize=7)
    bar.ax.tick_params(labelsize=7)


def attention_comparison(policies: dict[str, object], obs: np.ndarray, action: np.ndarray,
                         skills: dict[str, np.ndarray], path: str | os.PathLike,
                         title: str = "") -> Path:
    """The paper's SR-methods attention figure: one row per observation, the newest frame,
    then one column per method with its guided-backprop attention overlaid (each map scaled
    to its own maximum, so columns compare where a method looks, not how strongly)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from srcp_gym.atomic import save_figure

    if obs.ndim != 4 or obs.shape[1] % 3:
        raise ValueError(
            f"Attention maps need stacked RGB pixels (B, 3k, H, W), got {obs.shape}."
        )
    heats = {name: saliency_maps(pol, obs, action, skills[name])[0][:, -1]
             for name, pol in policies.items()}
    n, m = len(obs), len(policies)
    fig, axes = plt.subplots(n, m + 1, figsize=(1.8 * (m + 1), 1.9 * n), squeeze=False)
    for i in range(n):
        frame = obs[i, -3:].transpose(1, 2, 0)
        axes[i, 0].imshow(frame)
        for j, heat in enumerate(heats.values(), start=1):
            h = heat[i] / (heat[i].max() + 1e-12)
            axes[i, j].imshow(frame)
            shown = axes[i, j].imshow(h, cmap="jet", alpha=0.5, vmin=0, vmax=1)
        for ax in axes[i]:
            ax.set_xticks([])
            ax.set_yticks([])
    for ax, label in zip(axes[0], ["observation", *policies], strict=True):
        ax.set_title(label, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _attention_colorbar(fig, shown, axes[:, 1:].ravel())
    return save_figure(fig, path)


def run_saliency(runs: Sequence[str | os.PathLike], out: str | os.PathLike, frames: int = 4,
                 task: str | None = None, seed: int = 0) -> Path:
    """`srcp saliency`: the saliency grid of one pixel run, or several runs' attention side by
    side, on ``frames`` frames of the first run's dataset; returns the PNG written in ``out``.

    The skill is the task's (inferred from its rewards) or, without ``task``, one random skill
    of norm sqrt(z_dim) drawn from ``seed``.
    """
    from .runs import RunConfig, load_run_dataset, load_run_model

    cfgs = [RunConfig.load(run) for run in runs]
    for run, cfg in zip(runs, cfgs, strict=True):
        if cfg.obs_type != "pixels":
            raise ValueError(f"Saliency pictures need pixel runs (obs_type='pixels'); {run} "
                             f"is a {cfg.obs_type} run.")
    looks = {(c.domain, c.render_quality) for c in cfgs}
    if len(looks) > 1:
        raise ValueError(f"The runs see different frames {sorted(looks)} (domain, look): "
                         "compare runs of one domain and render look.")
    cfg = cfgs[0]
    dataset = load_run_dataset(cfg)  # every run is shown the same frames, from the first's data
    batch = dataset.sample(frames, np.random.default_rng(seed))
    methods = [c.method for c in cfgs]
    models = {}
    for run, c in zip(runs, cfgs, strict=True):
        label = c.method if methods.count(c.method) == 1 else f"{c.method} ({Path(run).name})"
        models[label] = load_run_model(run, dataset=dataset, device=c.device)[1]

    def skill(model) -> np.ndarray:
        if task:
            return model.infer_skill(task=task)
        z = np.random.default_rng(seed).normal(size=model.z_dim)
        return z / np.linalg.norm(z) * np.sqrt(model.z_dim)

    what = f"skill: {task or 'random'}"
    if len(models) == 1:
        (label, model), = models.items()
        path = Path(out) / f"saliency_{cfg.domain}.png"
        return saliency_grid(model.policy, batch["obs"], batch["action"], skill(model), path,
                             quantile=model.saliency_quantile,
                             title=f"{label} {cfg.domain} — {what}")
    path = Path(out) / f"attention_{cfg.domain}_{'_'.join(methods)}.png"
    return attention_comparison({k: m.policy for k, m in models.items()}, batch["obs"],
                                batch["action"], {k: skill(m) for k, m in models.items()}, path,
                                title=f"{cfg.domain}: attention of each method — {what}")


VIDEO_FORMATS = (".gif", ".mp4")


def record_episode(model, env, z: np.ndarray, path: str | os.PathLike, seed: int = 0,
                   fps: int = 30, size: int = 256,
                   max_steps: int | None = None) -> tuple[Path, float]:
    """Run one zero-shot episode with skill z, write it as .gif or .mp4; return (path, return).

    The actor acts in its evaluation mode (the mean for HILP and FB, the sampler for SRCP),
    and ``seed`` fixes the episode: the env's reset and the actor's samples."""
    import imageio.v2 as imageio

    path = Path(path)
    if path.suffix not in VIDEO_FORMATS:
        raise ValueError(f"Video file {path} must end in one of {list(VIDEO_FORMATS)}.")
    if path.suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ImportError("Writing .mp4 needs ffmpeg: `pip install 'srcp[video]'` (or "
                               "imageio-ffmpeg), or write a .gif.") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    from .common.torch_utils import seeded_global_stream
    from .evaluation import resolve_deterministic

    deterministic = resolve_deterministic(model, None)
    obs, _ = env.reset(seed=seed)
    model.set_skill(z)
    frames, total, steps = [], 0.0, 0
    unwrapped = env.unwrapped
    with seeded_global_stream(seed):
        while True:
            frames.append(_upscale(unwrapped.render_frame(), size))
            action, _ = model.predict(obs, deterministic=deterministic)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            steps += 1
            if terminated or truncated or (max_steps and steps >= max_steps):
                break
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    if path.suffix == ".gif":
        imageio.mimsave(tmp, frames, duration=1000 / fps, loop=0)
    else:
        try:
            imageio.mimsave(tmp, frames, fps=fps)
        except (ValueError, RuntimeError, ImportError, OSError) as exc:
            raise RuntimeError(f"Could not write {path} ({exc}); write a .gif instead.") from exc
    os.replace(tmp, path)
    return path, total


def _upscale(frame: np.ndarray, size: int) -> np.ndarray:
    k = max(1, size // frame.shape[0])
    return np.repeat(np.repeat(frame, k, axis=0), k, axis=1)


def render_domain_grid(out: Path, frames_per_domain: int = 6, seed: int = 0,
                       quality: str = "default") -> Path:
    """Render a few frames of every domain under random actions into one PNG grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import srcp_gym

    domains = list(srcp_gym.DOMAINS)
    fig, axes = plt.subplots(len(domains), frames_per_domain,
                             figsize=(1.6 * frames_per_domain, 1.7 * len(domains)))
    stride = 10
    for row, domain in enumerate(domains):
        env = srcp_gym.SRCPEnv(domain, render_quality=quality)
        env.action_space.seed(seed)
        env.reset(seed=seed)
        for col in range(frames_per_domain):
            ax = axes[row, col]
            ax.imshow(env.render_frame())
            ax.set_xticks([])
            ax.set_yticks([])
            if col == 0:
                ax.set_ylabel(domain, fontsize=8)
            ax.set_title(f"t={col * stride}", fontsize=7)
            for _ in range(stride):
                env.step(env.action_space.sample())
        env.close()
    fig.suptitle("srcp_gym: 64x64 observations under random actions", fontsize=9)
    fig.tight_layout()
    from srcp_gym.atomic import atomic_path

    with atomic_path(out, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return out


def render_distraction_pairs(out: Path, domain: str, distraction: str, frames: int = 5,
                             seed: int = 0, quality: str = "default", stride: int = 10) -> Path:
    """The same states rendered clean (top row) and under ``distraction`` (bottom row): the
    two envs share the seed and the actions, so only the pixels differ."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import srcp_gym
    from srcp_gym.atomic import save_figure

    envs = {"clean": srcp_gym.SRCPEnv(domain, render_quality=quality),
            distraction: srcp_gym.SRCPEnv(domain, render_quality=quality,
                                          distraction=distraction)}
    for env in envs.values():
        env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(2, frames, figsize=(1.6 * frames, 3.6), squeeze=False)
    for col in range(frames):
        for row, (name, env) in enumerate(envs.items()):
            ax = axes[row, col]
            ax.imshow(env.render_frame())
            ax.set_xticks([])
            ax.set_yticks([])
            if col == 0:
                ax.set_ylabel(name, fontsize=8)
            if row == 0:
                ax.set_title(f"t={col * stride}", fontsize=7)
        for _ in range(stride):
            action = rng.uniform(-1, 1, envs["clean"].action_space.shape).astype(np.float32)
            for env in envs.values():
                env.step(action)
    for env in envs.values():
        env.close()
    fig.suptitle(f"{domain}: the same states, clean and under {distraction}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out)
    return out
