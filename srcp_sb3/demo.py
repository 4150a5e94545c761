"""`make demo`: the whole SRCP pipeline on a small walker dataset, on a CPU, in minutes.

collect (random-skill agent) → render pixels → pretrain SRCP → zero-shot eval on all four
tasks, clean and under DMC-GB's color_hard → saliency grid, episode gif → linear probe of
the encoder → report. Re-running resumes wherever it stopped.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class DemoSizes:
    episodes: int = 16
    episode_steps: int = 250
    train_steps: int = 120
    batch_size: int = 32
    eval_episodes: int = 1
    inference_transitions: int = 2000
    checkpoint_every: int = 40


QUICK = DemoSizes(episodes=3, episode_steps=20, train_steps=4, batch_size=4, eval_episodes=1,
                  inference_transitions=40, checkpoint_every=4)
DOMAIN, LOOK = "walker", "fast"


def _stage(name: str, t0: float) -> None:
    print(f"\n=== {name} (t = {time.perf_counter() - t0:.0f} s)", flush=True)


def run_demo(out: Path, quick: bool = False, keep_checkpoints: bool = False) -> Path:
    from srcp_gym.datasets.collect import collect

    from .report import write_report
    from .runs import (
        RunConfig,
        checkpoints,
        evaluate_run,
        load_run_dataset,
        load_run_model,
        make_eval_env,
        pretrain,
    )
    from .visualization import (
        record_episode,
        render_distraction_pairs,
        render_domain_grid,
        saliency_grid,
    )

    sizes = QUICK if quick else DemoSizes()
    out = Path(out)
    t0 = time.perf_counter()
    data = out / "data" / DOMAIN / "random_skill"
    run = out / "runs" / "srcp_walker"

    _stage(f"1/7 collect {sizes.episodes} reward-free walker episodes", t0)
    collect(DOMAIN, "random_skill", sizes.episodes, out=data,
            max_episode_steps=sizes.episode_steps, workers=0 if quick else None)

    _stage("2/7 pretrain SRCP (pixels are rendered from physics first)", t0)
    cfg = RunConfig(domain=DOMAIN, dataset=str(data), method="srcp", steps=sizes.train_steps,
                    seed=0, obs_type="pixels", batch_size=sizes.batch_size,
                    checkpoint_every=sizes.checkpoint_every, render_quality=LOOK)
    if not (run / "model.zip").exists():
        pretrain(cfg, run, resume=(run / "config.json").exists(), verbose=0)
    if not keep_checkpoints:  # they are for resuming; the finished model.zip is all we need
        for _, path in checkpoints(run):
            path.unlink()

    _stage(f"3/7 zero-shot evaluation, {sizes.eval_episodes} episode(s) per task, clean and "
           "under color_hard", t0)
    result = evaluate_run(run, n_episodes=sizes.eval_episodes,
                          n_inference=sizes.inference_transitions,
                          max_episode_steps=sizes.episode_steps)
    print(f"results: {result}")
    # The same model under DMC-GB's colour_hard distraction (the report has its own table).
    hard = evaluate_run(run, n_episodes=sizes.eval_episodes,
                        n_inference=sizes.inference_transitions,
                        max_episode_steps=sizes.episode_steps, distraction="color_hard")
    print(f"results under color_hard: {hard}")

    _stage("4/7 saliency pictures", t0)
    import numpy as np

    dataset = load_run_dataset(cfg)
    _, model = load_run_model(run, dataset=dataset)
    batch = dataset.sample(4, np.random.default_rng(0))
    z = model.infer_skill(task="walk", n_samples=sizes.inference_transitions)
    saliency_grid(model.policy, batch["obs"], batch["action"], z, run / "saliency.png",
                  quantile=model.saliency_quantile, title="SRCP walker, skill for 'walk'")

    _stage("5/7 a zero-shot 'walk' episode as a gif, and the domains", t0)
    _, walk_return = record_episode(
        model, make_eval_env(cfg, "walk", max_episode_steps=sizes.episode_steps), z,
        out / "walk.gif", max_steps=sizes.episode_steps)
    render_domain_grid(out / "domains.png", quality=LOOK)
    render_distraction_pairs(out / "color_hard.png", DOMAIN, "color_hard", quality=LOOK)

    _stage("6/7 linear probe: how well f(o) predicts the physics state", t0)
    from .analysis.probe import plot_probe_curves, probe_run

    probe = probe_run(run, iterations=30 if quick else 300,
                      frames_per_episode=5 if quick else 40)
    plot_probe_curves([probe], run / "analysis" / "probe.png")
    print(f"probe validation MSE {probe['final_val_mse']:.3f} (1 = the mean's)")

    _stage("7/7 report", t0)
    preamble = (f"**A smoke run, not a result:** SRCP pretrained for {sizes.train_steps} gradient "
                f"steps at batch {sizes.batch_size} on {sizes.episodes} random-skill walker "
                f"episodes of {sizes.episode_steps} steps, evaluated on {sizes.eval_episodes} "
                "episode(s) per task and seed (the paper: 500k steps at batch 512 on ExORL's "
                "data, 50 episodes × 7 rounds). It checks that every stage runs; the numbers "
                "say nothing about the method. In particular, the `color_hard` table may equal "
                "the clean one: a policy this barely trained hardly depends on what it sees, "
                "so new colours change little; the distraction is applied all the same (the "
                "clean and distracted frames are shown below). Equal scores here are no "
                "evidence of robustness.")
    gif_caption = (f"A zero-shot episode of task 'walk', skill inferred from "
                   f"{sizes.inference_transitions} reward-labelled dataset transitions: return "
                   f"{walk_return:.1f} over {sizes.episode_steps} steps")
    report = write_report([run], out / "report", preamble=preamble,
                          pictures=[(out / "walk.gif", gif_caption),
                                    (out / "color_hard.png", "The distraction: the same states "
                                     "clean (top) and under color_hard (bottom)"),
                                    (out / "domains.png", "The five domains (render look "
                                     f"{LOOK!r})")])
    _stage(f"done: {report}", t0)
    return report
