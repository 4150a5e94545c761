"""Wiring of the data paths: what a user gets from coverage, relabelling, the distracted envs
and Minari is, on the same small input, exactly what the pure function gives: coverage is
`coverage_grid` of the stored states; relabelled (and cached) rewards are the domain's
`task_rewards` at the stored physics; distractions leave physics alone and change pixels
the way `VideoDistraction`/`ColorDistraction` say; a Minari round trip gives back the data."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import srcp_gym  # noqa: F401  (registers the ids)
from srcp_gym.datasets import collect, load_dataset, read_episode, scan_buffer, write_episode
from srcp_gym.datasets.coverage import (
    coverage_grid,
    dataset_coverage,
    plot_coverage,
    spec_for,
    visited_share,
)
from srcp_gym.domains import get_domain_class, make_domain

MAZE = "point_mass_maze"


@pytest.fixture(scope="module")
def maze_data(tmp_path_factory):
    """Two random point-mass-maze episodes of 15 steps (states, physics, every task's reward)."""
    out = tmp_path_factory.mktemp("maze") / "random"
    collect(MAZE, "random", 2, out=out, max_episode_steps=15, workers=0, progress=False)
    return out


def _episodes(buffer):
    return [read_episode(p) for p in scan_buffer(buffer)]


# --- coverage -------------------------------------------------------------------------------

def test_dataset_coverage_is_the_grid_of_the_stored_states(maze_data, tmp_path, monkeypatch):
    """The share and grid `dataset_coverage` reports, and the heatmaps and titles
    `plot_coverage` draws, are `coverage_grid`/`visited_share` of the buffer's states."""
    import matplotlib.figure

    spec = spec_for(MAZE)
    points = np.concatenate([ep["observation"][:, list(spec.indices)]
                             for ep in _episodes(maze_data / "buffer")])
    assert len(points) == 2 * 16  # the reset rows count too
    want = coverage_grid(points, spec.ranges, bins=20)
    share, grid = dataset_coverage(maze_data / "buffer", MAZE, bins=20)
    np.testing.assert_array_equal(grid, want)
    assert share == visited_share(want) and 0 < share < 1

    drawn = []
    original = matplotlib.figure.Figure.savefig

    def keep(fig, *args, **kwargs):
        drawn.append(fig)
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    half = coverage_grid(points[:16], spec.ranges, bins=20)  # one episode: another share
    assert visited_share(half) != share
    plot_coverage({"both": grid, "first": half}, MAZE, tmp_path / "c.png")
    (fig,) = drawn
    for ax, (name, g) in zip(fig.axes, (("both", grid), ("first", half)), strict=False):
        assert ax.get_title() == f"{name}: {visited_share(g):.1%}"
        shown = np.ma.getdata(ax.images[0].get_array())
        np.testing.assert_array_equal(np.isnan(shown), g.T == 0)  # white = never visited


# --- relabelling ----------------------------------------------------------------------------

def _task_rewards_at(domain_name, episodes):
    """Each task's reward at every stored physics state after the first (the transition's
    next state), with its action's control: the domain's own ``task_rewards``."""
    domain = make_domain(domain_name)
    low, high = domain.action_bounds
    out = {t: [] for t in domain.tasks}
    for ep in episodes:
        for phys, act in zip(ep["physics"][1:], ep["action"][1:], strict=True):
            domain.set_state(phys)
            a = np.clip(np.asarray(act, np.float64), -1.0, 1.0)
            domain.physics.set_control(low + (a + 1.0) * 0.5 * (high - low))
            for task, value in domain.task_rewards().items():
                out[task].append(value)
    return {t: np.asarray(v, np.float32) for t, v in out.items()}


def test_relabelled_and_cached_rewards_are_the_task_rewards_of_the_physics(maze_data):
    """`dataset.relabel(task)`, its on-disk cache and a reload from that cache all give the
    domain's `task_rewards` at the stored physics states, which are also the rewards the
    env gave live while collecting."""
    episodes = _episodes(maze_data / "buffer")
    want = _task_rewards_at(MAZE, episodes)
    live = {t: np.concatenate([ep[f"task_reward_{t}"].reshape(-1)[1:] for ep in episodes])
            for t in want}
    ds = load_dataset(maze_data, MAZE, "states", workers=0, progress=False)
    assert ds.location.cache.exists() is False or not list(ds.location.cache.glob("*.npz"))
    for task in ds.tasks:
        np.testing.assert_array_equal(ds.relabel(task), want[task], err_msg=task)
        np.testing.assert_array_equal(want[task], live[task], err_msg=task)
    assert len({float(ds.relabel(t).std()) for t in ds.tasks}) > 1  # the tasks differ
    (cache,) = ds.location.cache.glob("rewards-*.npz")
    with np.load(cache) as npz:
        for task in ds.tasks:
            np.testing.assert_array_equal(npz[task], want[task], err_msg=task)
    again = load_dataset(maze_data, MAZE, "states", workers=0, progress=False)
    for task in again.tasks:
        np.testing.assert_array_equal(again.relabel(task), want[task], err_msg=task)


# --- distractions ---------------------------------------------------------------------------

WALKER_PIXELS = {"image_size": 32, "render_quality": "fast", "max_episode_steps": 10}
ACTIONS = np.random.default_rng(0).uniform(-1, 1, (3, 4, 6)).astype(np.float32)


def _rollout(**kwargs):
    """Three episodes (the first seeded) of fixed actions: newest frames, rewards, physics.
    (Three: a stray draw from the env's PCG64 can leave the second episode's seed alone,
    as it hands out the buffered half of the first 64-bit draw.)"""
    env = gym.make("SRCP/WalkerPixels-v0", **WALKER_PIXELS, **kwargs)
    frames, rewards, physics = [], [], []
    for e, actions in enumerate(ACTIONS):
        obs, info = env.reset(seed=5 if e == 0 else None)
        frames.append(obs[-3:].transpose(1, 2, 0))
        physics.append(info["physics"])
        for a in actions:
            obs, reward, _, _, info = env.step(a)
            frames.append(obs[-3:].transpose(1, 2, 0))
            rewards.append(reward)
            physics.append(info["physics"])
    env.close()
    return np.stack(frames), np.asarray(rewards), np.stack(physics)


@pytest.fixture(scope="module")
def clean_walker():
    return _rollout()


def test_colour_distraction_keeps_physics_and_recolours_the_sky(clean_walker):
    """color_hard: the same actions and seed give the same physics and rewards over three
    episodes (the distraction's RNG is not the env's), while the sky's pixels change."""
    frames0, rewards0, physics0 = clean_walker
    frames, rewards, physics = _rollout(distraction="color_hard")
    np.testing.assert_array_equal(physics, physics0)
    np.testing.assert_array_equal(rewards, rewards0)
    sky = (slice(0, 3), slice(0, 3))  # the top-left corner shows the skybox
    assert not np.array_equal(frames[0][sky], frames0[0][sky])
    assert not np.array_equal(frames[5][sky], frames[0][sky])  # a new colour per episode


def test_video_distraction_shows_frame_t_where_the_background_is(clean_walker, tmp_path):
    """video_easy: physics and rewards are the clean env's, and each step's frame is the
    clean frame with the background replaced by the video's frame t (t from the reset)."""
    colours = np.array([[255, 0, 255], [0, 255, 255], [255, 255, 0], [255, 128, 0],
                        [128, 0, 255]], np.uint8)  # not in the scene
    video = np.broadcast_to(colours[:, None, None, :], (5, 16, 16, 3))
    np.save(tmp_path / "solid.npy", np.ascontiguousarray(video))
    frames0, rewards0, physics0 = clean_walker
    frames, rewards, physics = _rollout(distraction="video_easy", distraction_videos=tmp_path)
    np.testing.assert_array_equal(physics, physics0)
    np.testing.assert_array_equal(rewards, rewards0)
    for i, (new, old) in enumerate(zip(frames, frames0, strict=True)):
        colour = colours[(i % 5) % len(colours)]  # 5 frames per episode: reset + 4 steps
        video_px = (new == colour).all(-1)
        assert ((new == old).all(-1) | video_px).all(), i  # clean or the video, nothing else
        assert video_px.mean() > 0.1, i  # the sky is the video's frame t


# --- Minari ---------------------------------------------------------------------------------

def test_minari_round_trip_gives_back_the_data_and_its_rewards(maze_data, tmp_path,
                                                               monkeypatch):
    """export-minari then import-minari: observations, actions, physics and every task's
    rewards come back identical; Minari's own episodes hold the chosen task's rewards of
    each step. An episode without stored task rewards is exported with the relabelled ones."""
    minari = pytest.importorskip("minari")
    pytest.importorskip("h5py")
    from srcp_gym.datasets.minari_io import export_minari, import_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    tasks = get_domain_class(MAZE).tasks
    task = tasks[-1]
    original = _episodes(maze_data / "buffer")
    stripped = tmp_path / "stripped"  # the second episode without its task rewards
    for k, ep in enumerate(original):
        keep = {key: v for key, v in ep.items()
                if k == 0 or not key.startswith("task_reward_")}
        write_episode(stripped / "buffer", k, keep)
    export_minari(stripped, MAZE, task, "srcp/maze-wiring-v0")
    ds = minari.load_dataset("srcp/maze-wiring-v0")
    assert ds.total_episodes == 2
    for orig, ep in zip(original, ds.iterate_episodes(), strict=True):
        np.testing.assert_array_equal(ep.observations, orig["observation"])
        np.testing.assert_array_equal(ep.actions, orig["action"][1:])
        np.testing.assert_array_equal(ep.rewards, orig[f"task_reward_{task}"].reshape(-1)[1:])
    back = import_minari("srcp/maze-wiring-v0", out=tmp_path / "back")
    for orig, new in zip(original, _episodes(back.buffer), strict=True):
        for key in ("observation", "action", "physics", "discount",
                    *(f"task_reward_{t}" for t in tasks)):
            np.testing.assert_array_equal(new[key].reshape(orig[key].shape), orig[key],
                                          err_msg=key)
        np.testing.assert_array_equal(new["reward"][1:].reshape(-1),
                                      orig[f"task_reward_{task}"].reshape(-1)[1:])
