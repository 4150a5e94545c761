"""``srcp collect``, ``render``, ``download``, ``export-minari`` and ``import-minari``:
argparse sub-commands (wired into the ``srcp`` script by ``add_subcommands``; also
``python -m srcp_gym.datasets collect|render ...``)."""

from __future__ import annotations

import argparse
import json
import sys


def _camera(value: str):
    return int(value) if value.lstrip("-").isdigit() else value


def non_negative_int(value: str) -> int:
    """argparse type for seeds and counts: a clear message that argparse prefixes with the
    flag's name (``argument --seed: ...``)."""
    try:
        number = int(value)
    except ValueError:
        number = -1
    if number < 0 or str(number) != value.strip().lstrip("+"):
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {value!r}")
    return number


SEED_HELP = "random seed, a non-negative integer (default: %(default)s)"


def _workers_help() -> str:
    return "worker processes (default: one per core; 0 = in this process)"


class _OnlineAgentNames:
    """The installed online agents as help text, looked up only when help is printed
    (loading their provider imports torch)."""

    def __str__(self) -> str:
        from .errors import DatasetError
        from .online import online_agents

        try:
            return " | ".join(online_agents()) or "(online agents need srcp_sb3)"
        except DatasetError as exc:
            return f"(online agents unavailable: {exc})"


def add_subcommands(subparsers) -> None:
    """Add ``collect``, ``render``, ``download``, ``export-minari`` and ``import-minari`` to
    an ``argparse`` sub-parser group (each sets ``func``, called with the parsed namespace)."""
    from ..domain_specs import SPECS as DOMAINS  # the names only: no dm_control for --help
    from .agents import AGENTS

    c = subparsers.add_parser(
        "collect", help="collect reward-free episodes in ExORL format",
        description="Collect reward-free episodes (state observation, action, physics state "
        "and every task's reward per step) into <out>/buffer/*.npz, ExORL's format. Resumable: "
        "episodes on disk are kept and numbering continues; --episodes is the total wanted. "
        "Exploration agents (URLB's, as ExORL collected its data) learn online for --steps "
        "env steps, checkpointing every --checkpoint-every steps so a rerun resumes.")
    c.add_argument("--domain", required=True, choices=sorted(DOMAINS))
    agent = c.add_argument(
        "--agent", default="random",
        help=f"{' | '.join(sorted(AGENTS))} (with --episodes) | %(online_agents)s (learn "
        "online, with --steps) | package.module:Class (default random; an SB3 "
        "OffPolicyAlgorithm subclass learns online); a package.module:Class is imported, which "
        "runs its code: name only code you trust")
    agent.online_agents = _OnlineAgentNames()  # argparse fills %(online_agents)s from here
    c.add_argument("--episodes", type=int, default=None,
                   help="number of episodes the buffer should hold (non-learning agents)")
    c.add_argument("--steps", type=int, default=None,
                   help="total env steps to train an online agent for, rounded up to whole "
                   "episodes; every episode it experiences is written")
    c.add_argument("--checkpoint-every", type=int, default=100_000,
                   help="online agents: checkpoint the agent and its replay buffer every this "
                   "many steps (at episode ends; default 100000)")
    c.add_argument("--out", default=None,
                   help="dataset directory (default $SRCP_DATA or ~/.srcp/datasets, then "
                   "<domain>/<name>)")
    c.add_argument("--name", default=None, help="dataset name (default: the agent's name)")
    c.add_argument("--root", default=None, help="dataset root instead of $SRCP_DATA")
    c.add_argument("--workers", type=int, default=None, help=_workers_help())
    c.add_argument("--seed", type=non_negative_int, default=0, help=SEED_HELP)
    c.add_argument("--max-episode-steps", type=int, default=None,
                   help="shorter episodes than the domain's time limit")
    c.add_argument("--task", default=None, help="task whose reward fills the 'reward' key")
    c.add_argument("--agent-options", type=json.loads, default=None,
                   help='JSON dict of agent constructor options, e.g. \'{"noise": 0.2}\'')
    c.add_argument("--no-progress", action="store_true")
    c.set_defaults(func=run_collect)

    r = subparsers.add_parser(
        "render", help="render a dataset's physics states to pixels",
        description="Render every stored physics state of a dataset to a memory-mapped frame "
        "store beside its buffer. Resumable: rerun after an interruption to continue.")
    r.add_argument("--domain", required=True, choices=sorted(DOMAINS))
    r.add_argument("--dataset", required=True, help="dataset name under the root, or a path")
    r.add_argument("--root", default=None, help="dataset root instead of $SRCP_DATA")
    r.add_argument("--image-size", type=int, default=64,
                   help="rendered frame size in pixels (default: %(default)s)")
    r.add_argument("--camera-id", type=_camera, default=None,
                   help="camera id or name (default: the domain's)")
    r.add_argument("--render-quality", choices=("default", "fast"), default="default",
                   help="render look; must match the environment's (default: %(default)s)")
    r.add_argument("--workers", type=int, default=None, help=_workers_help())
    r.add_argument("--pixels-dir", "--pixels-out", dest="pixels_dir", default=None,
                   help="write the frames (and reward cache) under DIR instead of beside the "
                   "buffer, e.g. for a read-only dataset; pretrain with the same --pixels-dir")
    r.add_argument("--max-episodes", type=int, default=None,
                   help="stop after rendering this many episodes (continue later)")
    r.add_argument("--on-corrupt", choices=("warn", "raise"), default="warn",
                   help="skip corrupt episode files with a warning, or stop")
    r.add_argument("--force", action="store_true",
                   help="replace frames rendered from another version of the domain's model "
                   "(or by an srcp that did not record it), which are refused otherwise")
    r.add_argument("--ray", action="store_true",
                   help="render on Ray actors (this machine's cores, or a cluster with "
                   "--ray-address); needs srcp[sweep]")
    r.add_argument("--ray-address", default=None,
                   help="Ray cluster address, e.g. auto (default: $RAY_ADDRESS or local)")
    r.add_argument("--no-progress", action="store_true")
    r.set_defaults(func=run_render)

    d = subparsers.add_parser(
        "download", help="download an ExORL dataset (or --list what is available)",
        description="Download ExORL's <domain>/<algo>.zip and unpack its episodes into "
        "<root>/<domain>/<algo>/buffer. Resumable: rerun after an interruption to continue; "
        "a second run with the same request does nothing.")
    d.add_argument("--list", action="store_true",
                   help="list ExORL's datasets and the episodes already on disk")
    d.add_argument("--domain", default=None, help="walker, quadruped, cheetah, jaco, "
                   "point_mass_maze")
    d.add_argument("--algo", default=None, help="aps, diayn, disagreement, icm, icm_apt (= apt), "
                   "proto, random, rnd, smm")
    d.add_argument("--episodes", type=int, default=None,
                   help="unpack only the first N episodes (default: all)")
    d.add_argument("--root", default=None, help="dataset root instead of $SRCP_DATA")
    d.add_argument("--out", default=None,
                   help="dataset directory (default <root>/<domain>/<algo>)")
    d.add_argument("--base-url", default=None,
                   help="where <domain>/<algo>.zip are (default $SRCP_EXORL_URL or ExORL's)")
    d.add_argument("--keep-archive", action="store_true",
                   help="keep the downloaded zip beside the buffer")
    d.add_argument("--no-progress", action="store_true")
    d.set_defaults(func=run_download)
    _add_minari_subcommands(subparsers, sorted(DOMAINS))


def _add_minari_subcommands(subparsers, domains: list[str]) -> None:
    """``export-minari`` and ``import-minari`` (need the ``srcp[minari]`` extra)."""
    e = subparsers.add_parser(
        "export-minari", help="write a dataset as a Minari dataset",
        description="Write an ExORL-format dataset as the Minari dataset NAME (under "
        "$MINARI_DATASETS_PATH, default ~/.minari/datasets): observations, actions and TASK's "
        "rewards, with infos holding the physics state, discount and every task's reward. "
        "recover_environment() gives srcp's env for TASK. Needs `pip install 'srcp[minari]'`.")
    e.add_argument("name", metavar="NAME", help="Minari dataset id, e.g. srcp/walker-rnd-v0")
    e.add_argument("--dataset", required=True, help="dataset name under the root, or a path")
    e.add_argument("--domain", required=True, choices=domains)
    e.add_argument("--task", required=True, help="task whose rewards fill Minari's rewards")
    e.add_argument("--obs-type", choices=("states", "pixels"), default="states",
                   help="pixels: the frames `srcp render` made (run it first)")
    e.add_argument("--root", default=None, help="dataset root instead of $SRCP_DATA")
    e.add_argument("--image-size", type=int, default=64, help="pixels: the rendered size")
    e.add_argument("--camera-id", type=_camera, default=None,
                   help="pixels: the rendered camera (default: the domain's)")
    e.add_argument("--render-quality", choices=("default", "fast"), default="default",
                   help="pixels: the rendered look")
    e.add_argument("--author", default=None, help="author recorded in the Minari metadata")
    e.add_argument("--overwrite", action="store_true", help="replace an existing NAME")
    e.set_defaults(func=run_export_minari)

    i = subparsers.add_parser(
        "import-minari", help="read a Minari dataset into an ExORL-format buffer",
        description="Read the Minari dataset NAME (one whose infos hold physics states, as "
        "`srcp export-minari` writes) into <root>/<domain>/<name>/buffer/*.npz or "
        "<out>/buffer. Needs `pip install 'srcp[minari]'`.")
    i.add_argument("name", metavar="NAME", help="Minari dataset id, e.g. srcp/walker-rnd-v0")
    where = i.add_mutually_exclusive_group()
    where.add_argument("--out", default=None, help="dataset directory to write")
    where.add_argument("--root", default=None, help="dataset root instead of $SRCP_DATA")
    i.add_argument("--as", dest="dataset_name", default=None,
                   help="dataset name under the root (default: NAME without its namespace)")
    i.add_argument("--domain", default=None, choices=domains,
                   help="domain, when the Minari env spec is not srcp's")
    i.add_argument("--overwrite", action="store_true", help="replace existing episodes")
    i.set_defaults(func=run_import_minari)


def run_collect(args: argparse.Namespace) -> int:
    from .collect import collect
    from .errors import DatasetError
    from .online import is_online_agent, online_agents, online_collector

    try:
        online = is_online_agent(args.agent)
    except ValueError as exc:
        raise DatasetError(str(exc)) from exc
    if online:
        if args.episodes is not None or args.steps is None:
            raise DatasetError(f"--agent {args.agent} learns online: give --steps N (total env "
                               "steps), not --episodes.")
        if args.workers not in (None, 0, 1):
            raise DatasetError("An online agent learns in one process: drop --workers.")
        collect_online = online_collector(args.agent)
        report = collect_online(args.domain, args.agent, args.steps, out=args.out,
                                name=args.name, root=args.root, seed=args.seed,
                                max_episode_steps=args.max_episode_steps, task=args.task,
                                agent_options=args.agent_options,
                                checkpoint_every=args.checkpoint_every,
                                progress=not args.no_progress)
    else:
        if args.steps is not None or args.episodes is None:
            raise DatasetError(f"--agent {args.agent} does not learn: give --episodes N. --steps "
                               f"is for online agents ({', '.join(online_agents())} or an SB3 "
                               "OffPolicyAlgorithm class).")
        report = collect(args.domain, args.agent, args.episodes, out=args.out, name=args.name,
                         root=args.root, workers=args.workers, seed=args.seed,
                         max_episode_steps=args.max_episode_steps, task=args.task,
                         agent_options=args.agent_options, progress=not args.no_progress)
    print(f"{report.buffer}: wrote {len(report.written)} episode(s), kept {report.kept}.")
    return 0


def run_render(args: argparse.Namespace) -> int:
    from . import render_dataset
    from .frames import default_settings, discard_stale_store
    from .paths import locate

    if args.force:
        settings = default_settings(args.domain, args.image_size, args.camera_id,
                                    args.render_quality)
        pixels = locate(args.dataset, args.domain, args.root, args.pixels_dir).pixels
        if discard_stale_store(pixels, settings):
            print(f"{pixels}: removed frames rendered from another {args.domain} model.",
                  file=sys.stderr)
    report = render_dataset(args.dataset, args.domain, root=args.root,
                            image_size=args.image_size, camera_id=args.camera_id,
                            render_quality=args.render_quality, workers=args.workers,
                            max_episodes=args.max_episodes, on_corrupt=args.on_corrupt,
                            progress=not args.no_progress, work_dir=args.pixels_dir,
                            ray=args.ray, ray_address=args.ray_address)
    state = "complete" if report.complete else \
        f"incomplete, {report.remaining_episodes} episode(s) left (rerun to continue)"
    print(f"{report.store}: {report.n_frames} frames, rendered {report.rendered_episodes} "
          f"episode(s), reused {report.reused_episodes}; {state}.")
    return 0


def run_download(args: argparse.Namespace) -> int:
    from . import download as dl

    if args.list:
        print(dl.format_listing(args.root, args.base_url))
        return 0
    if not args.domain or args.algo is None:  # an empty --algo meets the name rule
        raise dl.DownloadError("srcp download needs --domain and --algo (or --list to see "
                               "what ExORL publishes).")
    report = dl.download(args.domain, args.algo, episodes=args.episodes, root=args.root,
                         out=args.out, base=args.base_url, keep_archive=args.keep_archive,
                         progress=not args.no_progress)
    print(dl.describe(report))
    return 0


def run_export_minari(args: argparse.Namespace) -> int:
    from .minari_io import export_minari

    r = export_minari(args.dataset, args.domain, args.task, args.name, obs_type=args.obs_type,
                      root=args.root, image_size=args.image_size, camera_id=args.camera_id,
                      render_quality=args.render_quality, overwrite=args.overwrite,
                      author=args.author)
    relabelled = f", {r.relabelled} relabelled from physics" if r.relabelled else ""
    print(f"{r.dataset_id} ({r.path}): {r.n_episodes} episode(s), {r.n_steps} steps, env "
          f"{r.env_id}{relabelled}.")
    return 0


def run_import_minari(args: argparse.Namespace) -> int:
    from .minari_io import import_minari

    r = import_minari(args.name, out=args.out, root=args.root, name=args.dataset_name,
                      domain=args.domain, overwrite=args.overwrite)
    print(f"{r.buffer}: wrote {r.n_episodes} {r.domain} episode(s), {r.n_steps} steps.")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m srcp_gym.datasets")
    sub = parser.add_subparsers(dest="command", required=True)
    add_subcommands(sub)
    args = parser.parse_args(argv)
    from .errors import DatasetError

    try:
        return args.func(args)
    except (DatasetError, ImportError) as exc:  # ImportError: an optional extra is missing
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to continue.", file=sys.stderr)
        return 130
