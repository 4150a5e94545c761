"""The `srcp` command line (`python -m srcp_sb3` too).

Every subcommand takes `--config FILE` (JSON or TOML; keys are the flag names with
underscores); flags given on the command line override it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from srcp_gym.datasets.cli import SEED_HELP, non_negative_int

from .common.precision import PRECISION_CHOICES
from .evaluation import DEFAULT_EPISODES, DEFAULT_INFERENCE_TRANSITIONS, DEFAULT_ROUNDS
from .methods import DOMAIN_PRESETS, METHODS
from .runs import RunInUseError

# = srcp_gym.DISTRACTIONS, written out: importing srcp_gym loads MuJoCo and GL.
DISTRACTIONS = ("color_easy", "color_hard", "video_easy", "video_hard")


def _cmd_envs(args: argparse.Namespace) -> int:
    import srcp_gym

    for eid in srcp_gym.all_env_ids():
        print(eid)
    return 0


def _run_config(args: argparse.Namespace):
    from .runs import RunConfig

    return RunConfig(
        domain=args.domain, dataset=args.dataset, method=args.method, steps=args.steps,
        seed=args.seed, obs_type=args.obs_type, batch_size=args.batch_size,
        checkpoint_every=args.checkpoint_every, eval_every=args.eval_every,
        eval_episodes=args.eval_episodes, eval_inference=args.eval_inference,
        render_quality=args.render_quality, domain_preset=args.domain_preset,
        precision=args.precision, compile=args.compile,
        dataset_root=args.root, pixels_dir=args.pixels_dir, device=args.device,
        policy_kwargs=args.policy_kwargs or {},
        hyperparameters=args.hyperparameters or {})


def _cmd_pretrain(args: argparse.Namespace) -> int:
    from .runs import pretrain

    cfg = _run_config(args)
    out = Path(args.out or f"runs/{cfg.method}_{cfg.domain}_{Path(cfg.dataset).name}_s{cfg.seed}")
    pretrain(cfg, out, resume=args.resume, progress_bar=not args.no_progress,
             verbose=args.verbose)
    print(f"Run saved in {out} (model.zip, checkpoints/, progress.csv).")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    import numpy as np

    from .runs import evaluate_run

    path = evaluate_run(args.run, tasks=args.tasks, n_episodes=args.episodes,
                        n_inference=args.inference_transitions, n_envs=args.envs,
                        seed=args.seed, checkpoint=args.checkpoint,
                        max_episode_steps=args.max_episode_steps,
                        progress_bar=not args.no_progress, protocol=args.protocol,
                        n_rounds=args.rounds, deterministic=args.deterministic,
                        goal_source=args.goal_source, skill_update=args.skill_update,
                        distraction=args.distraction,
                        distraction_videos=args.distraction_videos)
    from .evaluation import ZeroShotResult

    result = ZeroShotResult.load(path)
    print(f"Actions: {result.mode}; {result.n_rounds} round(s) of {result.n_episodes} "
          "episode(s) per task.")
    for task, returns in result.returns.items():
        line = f"{task:>20}: {sum(returns) / len(returns):8.1f} over {len(returns)} episode(s)"
        if task in result.success:
            line += f", reached the goal in {100 * np.mean(result.success[task]):.0f}%"
        print(line)
    print(f"Results in {path}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .report import write_report

    report = write_report(args.paths, args.out)
    print(f"Report: {report}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep import format_summary, load_spec, run_sweep

    spec = load_spec(args.spec)
    opts = spec.options  # the [sweep] table; flags given on the command line win

    def pick(name: str, default):
        value = getattr(args, name)
        return value if value is not None else opts.get(name, default)

    result = run_sweep(spec, pick("out", f"sweeps/{Path(args.spec).stem}"),
                       address=pick("address", None),
                       cpus_per_run=float(pick("cpus_per_run", 1.0)),
                       gpus_per_run=float(pick("gpus_per_run", 0.0)),
                       retries=int(pick("retries", 2)), progress=not args.no_progress)
    print(format_summary(result))
    return 1 if result.count("failed") else 0


def _cmd_saliency(args: argparse.Namespace) -> int:
    import numpy as np

    from .runs import RunConfig, load_run_dataset, load_run_model
    from .visualization import attention_comparison, saliency_grid

    runs = args.run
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
    batch = dataset.sample(args.frames, np.random.default_rng(args.seed))
    models = {}
    for run, c in zip(runs, cfgs, strict=True):
        label = c.method if [x.method for x in cfgs].count(c.method) == 1 else \
            f"{c.method} ({Path(run).name})"
        models[label] = load_run_model(run, dataset=dataset, device=c.device)[1]

    def skill(model):
        if args.task:
            return model.infer_skill(task=args.task)
        z = np.random.default_rng(args.seed).normal(size=model.z_dim)
        return z / np.linalg.norm(z) * np.sqrt(model.z_dim)

    what = f"skill: {args.task or 'random'}"
    if len(models) == 1:
        (label, model), = models.items()
        out = Path(args.out) / f"saliency_{cfg.domain}.png"
        saliency_grid(model.policy, batch["obs"], batch["action"], skill(model), out,
                      quantile=model.saliency_quantile, title=f"{label} {cfg.domain} — {what}")
    else:
        out = Path(args.out) / f"attention_{cfg.domain}_{'_'.join(c.method for c in cfgs)}.png"
        attention_comparison({k: m.policy for k, m in models.items()}, batch["obs"],
                             batch["action"], {k: skill(m) for k, m in models.items()}, out,
                             title=f"{cfg.domain}: attention of each method — {what}")
    print(f"Saliency grid: {out}")
    return 0


def _cmd_video(args: argparse.Namespace) -> int:
    from .runs import RunConfig, load_run_dataset, load_run_model, make_eval_env
    from .visualization import record_episode

    cfg = RunConfig.load(args.run)
    dataset = load_run_dataset(cfg)
    _, model = load_run_model(args.run, dataset=dataset, device=cfg.device)
    z = model.infer_skill(task=args.task)
    env = make_eval_env(cfg, args.task)
    out = Path(args.out or Path(args.run) / f"{args.task}.gif")
    path, ret = record_episode(model, env, z, out, seed=args.seed, max_steps=args.max_steps)
    print(f"Episode return {ret:.1f}; video: {path}")
    return 0


def _cmd_analyze_probe(args: argparse.Namespace) -> int:
    from .analysis.probe import plot_probe_curves, probe_run

    results = []
    for run in args.run:
        r = probe_run(run, iterations=args.iterations, lr=args.lr,
                      frames_per_episode=args.frames_per_episode,
                      val_fraction=args.val_fraction, seed=args.seed)
        plot_probe_curves([r], Path(run) / "analysis" / "probe.png")
        print(f"{r['method']:>12} {run}: validation MSE {r['final_val_mse']:.4f} "
              f"({r['n_train']} train / {r['n_val']} validation frames)")
        results.append(r)
    out = Path(args.out) if args.out else Path(args.run[0]) / "analysis" / (
        "probe.png" if len(args.run) == 1 else "probe_compare.png")
    plot_probe_curves(results, out)
    print(f"Probe curves: {out}")
    return 0


def _cmd_analyze_value(args: argparse.Namespace) -> int:
    from .analysis.value import plot_value_analysis, value_analysis

    r = value_analysis(args.run, args.task, noise_scales=args.noise_scales,
                       episodes=args.episodes, random_episodes=args.random_episodes,
                       max_steps=args.max_episode_steps, seed=args.seed,
                       n_inference=args.inference_transitions)
    out = Path(args.out) if args.out else Path(args.run) / "analysis" / f"value_{args.task}.png"
    plot_value_analysis(r, out)

    def fmt(v: float | None) -> str:
        return "n/a" if v is None else f"{v:+.3f}"

    print(f"{len(r['trajectories'])} trajectories; Spearman with return: predicted reward "
          f"{fmt(r['spearman_reward'])}, predicted value {fmt(r['spearman_value'])}")
    if "note" in r:
        print(r["note"])
    print(f"Figure: {out}")
    return 0


def _cmd_analyze_budget(args: argparse.Namespace) -> int:
    from .analysis.budget import budget_study, plot_budget

    r = budget_study(args.run, args.budgets, tasks=args.tasks, n_episodes=args.episodes,
                     n_rounds=args.rounds, seed=args.seed,
                     max_episode_steps=args.max_episode_steps, progress_bar=not args.no_progress)
    out = Path(args.out) if args.out else Path(args.run) / "analysis" / "budget.png"
    plot_budget(r, out)
    for task, row in r["tasks"].items():
        cells = ", ".join(f"{b}: {m:.1f}" for b, m in zip(row["budgets"], row["mean"]))
        print(f"{task:>20}: {cells}")
    print(f"Figure: {out}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    report = run_demo(Path(args.out), quick=args.quick,
                      keep_checkpoints=args.keep_checkpoints)
    print(f"\nDemo report: {report}")
    return 0


def _load_config_file(path: str) -> dict:
    p = Path(path)
    if p.suffix not in (".json", ".toml"):
        raise ValueError(f"Config file {path}: use a .json or .toml file (got {p.suffix!r}).")
    if not p.is_file():
        raise FileNotFoundError(f"Config file {path} does not exist.")
    try:
        if p.suffix == ".toml":
            import tomllib

            data = tomllib.loads(p.read_text())
        else:
            data = json.loads(p.read_text())
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ValueError(f"Config file {path} is not valid {p.suffix[1:].upper()}: {exc}") \
            from exc
    if not isinstance(data, dict):
        raise ValueError(f"Config file {path} must hold a table of flag values.")
    return data


def _json_object(text: str) -> dict:
    """argparse type: a JSON object (dict), with the reason when it is not one."""
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not valid JSON ({exc}): {text!r}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object like '{{\"key\": 1}}', "
                                         f"got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="srcp",
        description="SRCP: visual zero-shot RL. Collect and render datasets, pretrain SRCP or a "
        "baseline, evaluate zero-shot, and report with tables and pictures.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from srcp_gym.datasets.cli import add_subcommands

    add_subcommands(sub)  # collect, render

    p = sub.add_parser("pretrain", help="pretrain a method on a reward-free dataset",
                       description="Offline pretraining with checkpoints every K steps; "
                       "--resume continues from the last one with the same result as an "
                       "uninterrupted run.")
    p.add_argument("--domain", default="walker")
    p.add_argument("--dataset", default="rnd", help="dataset name under the root, or a path")
    p.add_argument("--root", default=None, help="dataset root (default $SRCP_DATA)")
    p.add_argument("--pixels-dir", default=None,
                   help="where the dataset's frames and caches are (default: beside its buffer; "
                   "as given to `srcp render --pixels-dir`)")
    p.add_argument("--method", default="srcp", choices=sorted(METHODS))
    p.add_argument("--steps", type=int, default=500_000, help="gradient steps (paper: 500k)")
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    p.add_argument("--obs-type", default="pixels", choices=["pixels", "states"])
    p.add_argument("--render-quality", default="default", choices=["default", "fast"],
                   help="render look of the dataset's frames (default: %(default)s)")
    p.add_argument("--domain-preset", default=None, choices=sorted(DOMAIN_PRESETS),
                   help="per-domain settings: hilp_authors = the HILP authors' γ_h 0.98 on "
                   "cheetah/quadruped/jaco and Q-only ψ on quadruped/jaco (docs/fidelity.md)")
    p.add_argument("--checkpoint-every", type=int, default=10_000)
    p.add_argument("--eval-every", type=int, default=0,
                   help="zero-shot evaluation every K steps, logged as eval/<task> (0: off)")
    p.add_argument("--eval-episodes", type=int, default=1, help="episodes per task (--eval-every)")
    p.add_argument("--eval-inference", type=int, default=DEFAULT_INFERENCE_TRANSITIONS,
                   help="labelled transitions for skill inference (--eval-every)")
    p.add_argument("--device", default="auto")
    p.add_argument("--precision", default="fp32", choices=list(PRECISION_CHOICES),
                   help="mixed precision: bf16 (CPUs with AVX512-BF16/AMX, GPUs; emulated "
                   "and many times slower elsewhere), fp16 (CUDA, gradient scaler), or auto "
                   "(bf16 where native, else fp32); losses, norms and linear algebra stay fp32")
    p.add_argument("--compile", action="store_true",
                   help="torch.compile the networks (for CUDA; on CPU it did not pay)")
    p.add_argument("--policy-kwargs", type=_json_object, default=None,
                   help="JSON dict of network sizes, e.g. '{\"sf_hidden_dim\": 256}'")
    p.add_argument("--hyperparameters", type=_json_object, default=None,
                   help="JSON dict of SRCP constructor arguments, e.g. '{\"sf_discount\": 0.99}'")
    p.add_argument("--out", default=None, help="run folder (default runs/<method>_<domain>_...)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--verbose", type=int, default=1)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_pretrain)

    p = sub.add_parser("eval", help="zero-shot evaluation of a run on its domain's tasks")
    p.add_argument("--run", required=True, help="run folder written by `srcp pretrain`")
    p.add_argument("--tasks", nargs="+", default=["all"])
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES,
                   help="episodes per task (authors' final evaluation: 50)")
    p.add_argument("--inference-transitions", type=int, default=DEFAULT_INFERENCE_TRANSITIONS,
                   help="reward-labelled transitions for skill inference")
    p.add_argument("--protocol", default="reward", choices=["reward", "goal"],
                   help="reward: z from labelled transitions (every domain); goal: z from each "
                   "task's goal observation (point_mass_maze)")
    p.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                   help="rounds per task, each with a fresh skill inference (authors' final "
                   "evaluation: 7 rounds of 50 episodes)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--deterministic", dest="deterministic", action="store_const",
                      const=True, default=None,
                      help="act with the DDPG mean / a fixed sampler noise")
    mode.add_argument("--stochastic", dest="deterministic", action="store_const", const=False,
                      help="act with DDPG's training noise / fresh sampler noise every step "
                      "(default: each actor as its authors evaluate it: DDPG deterministic, "
                      "the consistency sampler stochastic)")
    p.add_argument("--goal-source", default="dataset", choices=["dataset", "target"],
                   help="goal protocol: the dataset observation with the highest task reward "
                   "(authors') or the task's target state at rest")
    p.add_argument("--skill-update", default="per_step", choices=["per_step", "per_episode"],
                   help="goal protocol: recompute the goal skill every step or once per episode")
    p.add_argument("--envs", type=int, default=1, help="parallel environments")
    p.add_argument("--seed", type=non_negative_int, default=None,
                   help="random seed, a non-negative integer (default: the run's)")
    p.add_argument("--checkpoint", default=None, help="a checkpoint file instead of model.zip")
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--distraction", default=None, choices=list(DISTRACTIONS),
                   help="evaluate under a DMC-GB distraction (pixel runs; z still from the "
                   "clean dataset); the result gets its own file and report table")
    p.add_argument("--distraction-videos", default=None, metavar="DIR",
                   help="videos for video_easy/video_hard (default: $SRCP_VIDEOS)")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("report", help="results table, bar chart, learning curves, saliency")
    p.add_argument("paths", nargs="+", help="run folders and/or result .json files")
    p.add_argument("--out", default="report")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("saliency", help="saliency pictures (observation, mask, heatmap); with "
                       "several --run, their attention side by side on the same frames")
    p.add_argument("--run", required=True, nargs="+",
                   help="one run, or several (e.g. SRCP, HILP, FB) to compare on the same frames")
    p.add_argument("--out", default="pics")
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--task", default=None, help="skill of this task (default: a random skill)")
    p.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    p.set_defaults(func=_cmd_saliency)

    p = sub.add_parser("video", help="a gif/mp4 of one zero-shot episode")
    p.add_argument("--run", required=True)
    p.add_argument("--task", required=True)
    p.add_argument("--out", default=None, help="output .gif or .mp4 (default <run>/<task>.gif)")
    p.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    p.add_argument("--max-steps", type=int, default=None)
    p.set_defaults(func=_cmd_video)

    p = sub.add_parser("analyze", help="representation analyses: probe, value, budget",
                       description="The paper's analyses of a run; each writes JSON + PNG "
                       "into <run>/analysis/.")
    asub = p.add_subparsers(dest="analysis", metavar="ANALYSIS", required=True)
    a = asub.add_parser("probe", help="linear probe of the frozen encoder onto physics states")
    a.add_argument("--run", required=True, action="append",
                   help="run folder (repeat for several runs in one figure)")
    a.add_argument("--out", default=None, help="figure of every run's curve (default "
                   "<first run>/analysis/probe.png, or probe_compare.png for several runs)")
    a.add_argument("--iterations", type=int, default=1000)
    a.add_argument("--lr", type=float, default=1e-2)
    a.add_argument("--frames-per-episode", type=int, default=50)
    a.add_argument("--val-fraction", type=float, default=0.2,
                   help="share of episodes held out for validation")
    a.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    a.set_defaults(func=_cmd_analyze_probe)
    a = asub.add_parser("value", help="Spearman of return with predicted reward and value")
    a.add_argument("--run", required=True)
    a.add_argument("--task", required=True)
    a.add_argument("--noise-scales", type=float, nargs="+", default=[0.0, 0.2, 0.5, 1.0],
                   help="std of the Gaussian action noise added to the zero-shot policy")
    a.add_argument("--episodes", type=int, default=3, help="episodes per noise scale")
    a.add_argument("--random-episodes", type=int, default=None,
                   help="episodes of random actions (default: --episodes)")
    a.add_argument("--inference-transitions", type=int, default=None,
                   help="labelled transitions for the skill (default: the model's)")
    a.add_argument("--max-episode-steps", type=int, default=None)
    a.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    a.add_argument("--out", default=None, help="figure (default <run>/analysis/value_TASK.png)")
    a.set_defaults(func=_cmd_analyze_value)
    a = asub.add_parser("budget", help="zero-shot return against the inference budget")
    a.add_argument("--run", required=True)
    a.add_argument("--budgets", type=int, nargs="+", default=[100, 1000, 5000, 10000, 20000])
    a.add_argument("--tasks", nargs="+", default=["all"])
    a.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    a.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS)
    a.add_argument("--seed", type=non_negative_int, default=None,
                   help="random seed, a non-negative integer (default: the run's)")
    a.add_argument("--max-episode-steps", type=int, default=None)
    a.add_argument("--no-progress", action="store_true")
    a.add_argument("--out", default=None, help="figure (default <run>/analysis/budget.png)")
    a.set_defaults(func=_cmd_analyze_budget)
    for action in asub.choices.values():
        action.add_argument("--config", default=None,
                            help="JSON/TOML file of flag values (flags override it)")

    p = sub.add_parser("sweep", help="a grid of runs (pretrain + eval), each a Ray task",
                       description="Expand the grid of a TOML/JSON sweep file (any RunConfig "
                       "field may be a list; [eval] holds the eval settings), run each cell "
                       "as a Ray task, resume unfinished cells, retry failed ones, then "
                       "write <out>/report/report.md. Needs pip install 'srcp[sweep]'.")
    p.add_argument("spec", metavar="SWEEP.toml", help="the sweep file")
    p.add_argument("--out", default=None, help="sweep folder (default sweeps/<file stem>)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address, e.g. auto (default: $RAY_ADDRESS, else a local "
                   "Ray on this machine's cores)")
    p.add_argument("--cpus-per-run", type=float, default=None, help="CPUs per cell (default 1)")
    p.add_argument("--gpus-per-run", type=float, default=None,
                   help="GPUs per cell; fractions share a GPU (default 0)")
    p.add_argument("--retries", type=int, default=None,
                   help="retries of a failed cell before it is reported (default 2)")
    p.add_argument("--no-progress", action="store_true", help="plain lines, no live table")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("envs", help="list the registered Gymnasium ids")
    p.set_defaults(func=_cmd_envs)
    p = sub.add_parser("demo", help="the end-to-end demo that `make demo` runs")
    p.add_argument("--out", default="demo_output", help="output folder (default: demo_output)")
    p.add_argument("--quick", action="store_true", help="tiny sizes (for tests)")
    p.add_argument("--keep-checkpoints", action="store_true",
                   help="keep the training checkpoints (default: only the final model, which "
                   "is all the rest of the demo needs)")
    p.set_defaults(func=_cmd_demo)

    for name, action in sub.choices.items():
        if name == "analyze":  # its subcommands carry --config themselves
            continue
        action.add_argument("--config", default=None,
                            help="JSON/TOML file of flag values (flags override it)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        if args.config:
            sub = parser._subparsers._group_actions[0].choices[args.command]  # noqa: SLF001
            if args.command == "analyze":  # the flags belong to the analysis' own parser
                sub = sub._subparsers._group_actions[0].choices[args.analysis]  # noqa: SLF001
            values = {k.replace("-", "_"): v for k, v in _load_config_file(args.config).items()}
            unknown = set(values) - set(vars(args))
            if unknown:
                parser.error(f"unknown keys in {args.config}: {sorted(unknown)}")
            sub.set_defaults(**values)
            args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except PermissionError as exc:
        print(f"srcp {args.command}: error: cannot write {exc.filename or ''} ({exc.strerror}). "
              "Choose a folder you can write to: --out, or for render --pixels-dir DIR.",
              file=sys.stderr)
        return 1
    except (ValueError, FileNotFoundError, FileExistsError, ImportError, TypeError,
            FloatingPointError, RunInUseError) as exc:  # FloatingPointError: a NaN loss
        print(f"srcp {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # every long command keeps its work; say how to go on
        hint = "add --resume to continue" if args.command == "pretrain" else \
            "rerun the same command to continue"
        print(f"srcp {args.command}: interrupted; {hint}.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
