"""Linear probe of a frozen encoder: how linearly f(o) predicts the physics state.

The paper's "prediction loss of physical states": a linear layer is fitted from the
encoder's features of dataset frames to the MuJoCo physics state of those frames, with a
train/validation split by episode (frames of one episode are strongly correlated, so a
split by frame would measure memorisation). The validation MSE over the fitting iterations
is the curve; both features and targets are standardised with the training statistics, so
an MSE of 1 is "no better than predicting the mean".
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from . import analysis_dir, pyplot, save_figure

PROBE_FILE = "probe.json"


def split_episodes(n_episodes: int, val_fraction: float = 0.2,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Disjoint (train, validation) episode ids; at least one episode on each side."""
    if n_episodes < 2:
        raise ValueError(f"A split by episode needs at least 2 episodes, got {n_episodes}.")
    if not 0 < val_fraction < 1:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}.")
    perm = np.random.default_rng(seed).permutation(n_episodes)
    n_val = min(n_episodes - 1, max(1, round(val_fraction * n_episodes)))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def _standardise(train: torch.Tensor, *others: torch.Tensor) -> list[torch.Tensor]:
    mean, std = train.mean(0), train.std(0, unbiased=False)
    std = torch.where(std > 1e-8, std, torch.ones_like(std))  # constant columns stay 0
    return [(t - mean) / std for t in (train, *others)]


def fit_linear_probe(x_train: torch.Tensor, y_train: torch.Tensor, x_val: torch.Tensor,
                     y_val: torch.Tensor, iterations: int = 1000, lr: float = 1e-2,
                     eval_every: int = 10, seed: int = 0) -> dict[str, Any]:
    """Fit ``y ≈ W x + b`` by full-batch Adam on standardised x and y.

    Returns ``iterations`` (where the curve was read), ``val_mse`` and ``train_mse`` there,
    and ``final_val_mse`` / ``final_train_mse`` after the last iteration.
    """
    if iterations < 1 or eval_every < 1:
        raise ValueError("iterations and eval_every must be positive.")
    xt, xv = _standardise(x_train.float(), x_val.float())
    yt, yv = _standardise(y_train.float(), y_val.float())
    gen = torch.Generator().manual_seed(seed)
    layer = torch.nn.Linear(xt.shape[1], yt.shape[1])
    with torch.no_grad():  # a seeded init, so a probe is reproducible
        bound = 1 / np.sqrt(xt.shape[1])
        layer.weight.copy_(torch.empty_like(layer.weight).uniform_(-bound, bound, generator=gen))
        layer.bias.zero_()
    opt = torch.optim.Adam(layer.parameters(), lr=lr)
    steps, val, train = [], [], []

    def record(it: int) -> None:
        with torch.no_grad():
            steps.append(it)
            train.append(float(((layer(xt) - yt) ** 2).mean()))
            val.append(float(((layer(xv) - yv) ** 2).mean()))

    record(0)
    for it in range(1, iterations + 1):
        opt.zero_grad(set_to_none=True)
        loss = ((layer(xt) - yt) ** 2).mean()
        loss.backward()
        opt.step()
        if it % eval_every == 0 or it == iterations:
            record(it)
    return {"iterations": steps, "val_mse": val, "train_mse": train,
            "final_val_mse": val[-1], "final_train_mse": train[-1]}


def episode_physics(dataset: Any) -> list[np.ndarray]:
    """The physics states of every dataset episode, one ``(steps, P)`` array each."""
    physics = getattr(dataset, "_physics", None)
    if physics is not None:
        return [np.asarray(p, np.float64).reshape(len(p), -1) for p in physics]
    files = getattr(dataset, "files", None)
    if files is None:
        raise ValueError("This dataset has no physics states (no episode files, no physics "
                         "arrays), so there is nothing to probe.")
    from srcp_gym.datasets.exorl import read_episode

    out = []
    for f in files:
        ep = read_episode(f.path, keys=["physics"])
        if "physics" not in ep:
            raise ValueError(f"{f.path} holds no 'physics' array; the probe needs the physics "
                             "state of every frame.")
        out.append(np.asarray(ep["physics"], np.float64).reshape(f.n_steps, -1))
    return out


@torch.no_grad()
def encode_observations(model: Any, obs: np.ndarray, chunk_size: int = 512) -> np.ndarray:
    """The frozen encoder's f(o) of a batch of observations, float32 ``(N, repr)``."""
    model.policy.set_training_mode(False)
    out = []
    for i in range(0, len(obs), chunk_size):
        t = torch.as_tensor(obs[i:i + chunk_size]).to(model.device)
        out.append(model.policy.encoder(t).float().cpu())
    return torch.cat(out).numpy()


def probe_data(model: Any, dataset: Any, frames_per_episode: int = 50,
               seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features, physics targets and episode id of up to ``frames_per_episode`` random frames
    of every episode."""
    physics = episode_physics(dataset)
    index = dataset.index
    if len(physics) != index.n_episodes:
        raise ValueError(f"{len(physics)} physics arrays for {index.n_episodes} episodes.")
    rng = np.random.default_rng(seed)
    rows, starts, targets, eps = [], [], [], []
    for e, phys in enumerate(physics):
        n = int(index.steps[e])
        t = np.sort(rng.choice(n, size=min(n, frames_per_episode), replace=False))
        rows.append(index.starts[e] + t)
        starts.append(np.full(len(t), index.starts[e]))
        targets.append(phys[t])
        eps.append(np.full(len(t), e))
    rows_a, starts_a = np.concatenate(rows), np.concatenate(starts)
    feats = encode_observations(model, dataset.observations(rows_a, starts_a))
    return feats, np.concatenate(targets), np.concatenate(eps)


def probe_run(run: str | os.PathLike, iterations: int = 1000, lr: float = 1e-2,
              frames_per_episode: int = 50, val_fraction: float = 0.2, eval_every: int = 10,
              seed: int = 0, checkpoint: str | None = None) -> dict[str, Any]:
    """Probe one run's encoder on its own dataset; writes ``<run>/analysis/probe.json``."""
    from srcp_sb3.runs import RunConfig, load_run_dataset, load_run_model

    cfg = RunConfig.load(run)
    dataset = load_run_dataset(cfg)
    _, model = load_run_model(run, dataset=dataset, checkpoint=checkpoint, device=cfg.device)
    feats, targets, eps = probe_data(model, dataset, frames_per_episode, seed)
    train_ep, val_ep = split_episodes(dataset.index.n_episodes, val_fraction, seed)
    tr, va = np.isin(eps, train_ep), np.isin(eps, val_ep)
    curve = fit_linear_probe(torch.as_tensor(feats[tr]), torch.as_tensor(targets[tr]),
                             torch.as_tensor(feats[va]), torch.as_tensor(targets[va]),
                             iterations=iterations, lr=lr, eval_every=eval_every, seed=seed)
    result = {"run": str(run), "method": cfg.method, "domain": cfg.domain,
              "dataset": Path(str(cfg.dataset)).name, "obs_type": cfg.obs_type,
              "steps": int(model.num_timesteps), "feature_dim": int(feats.shape[1]),
              "physics_dim": int(targets.shape[1]), "train_episodes": train_ep.tolist(),
              "val_episodes": val_ep.tolist(), "n_train": int(tr.sum()),
              "n_val": int(va.sum()), "lr": lr, "seed": seed, **curve}
    from srcp_gym.atomic import write_json_atomic

    write_json_atomic(analysis_dir(run) / PROBE_FILE, result)
    return result


def plot_probe_curves(results: Sequence[dict[str, Any]], out: str | os.PathLike) -> Path:
    """Validation MSE against probe iterations, one line per run (labelled by method)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    labels = [r["method"] for r in results]
    for r, label in zip(results, labels):
        if labels.count(label) > 1:  # two runs of one method: tell them apart
            label = f"{label} ({Path(r['run']).name})"
        ax.plot(r["iterations"], r["val_mse"], label=f"{label}: {r['final_val_mse']:.3f}")
    ax.set_xlabel("probe iterations")
    ax.set_ylabel("validation MSE (standardised physics)")
    ax.set_yscale("log")
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    # Ticks at 1, 2, 3, 5 × 10^k, as plain numbers: a curve within one decade still gets
    # several labels (the default labels only the powers of ten, often just "1.0").
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 3.0, 5.0)))
    ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.axhline(1.0, color="grey", ls=":", lw=1, label="predicting the mean (1)")
    domains = sorted({r["domain"] for r in results})
    ax.set_title(f"Linear probe of f(o) → physics state ({', '.join(domains)})", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)
