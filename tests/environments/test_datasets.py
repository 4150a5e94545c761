"""srcp_gym.datasets: ExORL format, relabelling, collection, sampling, wrapper, bad input."""

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import srcp_gym
from srcp_gym import SRCPEnv
from srcp_gym.datasets import (
    AGENTS,
    CorruptEpisodeError,
    CorruptEpisodeWarning,
    DatasetError,
    DatasetMismatchError,
    DatasetNotFoundError,
    OfflineDataset,
    OfflineDatasetWrapper,
    collect,
    load_dataset,
    read_episode,
    register_agent,
    render_dataset,
    write_episode,
)
from srcp_gym.datasets import relabel as relabel_module
from srcp_gym.datasets.exorl import parse_episode_file_name
from srcp_gym.registration import dataset_env_id

REPO = Path(__file__).resolve().parents[2]
STEPS = 12


def exorl_episode(rng, n=10, obs_dim=24, act_dim=6, phys_dim=18, physics=True):
    """An episode as ExORL's code writes it (float32 arrays, (T, 1) reward and discount)."""
    ep = {
        "observation": rng.normal(size=(n + 1, obs_dim)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n + 1, act_dim)).astype(np.float32),
        "reward": rng.uniform(size=(n + 1, 1)).astype(np.float32),
        "discount": np.ones((n + 1, 1), np.float32),
    }
    if physics:
        ep["physics"] = rng.normal(size=(n + 1, phys_dim))
    ep["action"][0] = 0
    return ep


def save_like_exorl(buffer: Path, index: int, ep: dict) -> Path:
    buffer.mkdir(parents=True, exist_ok=True)
    path = buffer / f"20220301T120000_{index}_{len(ep['action']) - 1}.npz"
    with open(path, "wb") as f:  # ExORL: np.savez_compressed(bs, **episode)
        np.savez_compressed(f, **ep)
    return path


@pytest.fixture(scope="module")
def walker_data(tmp_path_factory):
    """3 collected walker episodes of STEPS steps (random-skill agent)."""
    out = tmp_path_factory.mktemp("walker") / "random_skill"
    collect("walker", "random_skill", 3, out=out, workers=0, max_episode_steps=STEPS,
            progress=False, seed=3)
    return out


@pytest.fixture(scope="module")
def maze_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("maze") / "random"
    collect("point_mass_maze", "random", 2, out=out, workers=0, max_episode_steps=STEPS,
            progress=False)
    return out


# -- the ExORL format ---------------------------------------------------------------------------
def test_write_read_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    ep = exorl_episode(rng, n=7)
    ep["task_reward_stand"] = rng.uniform(size=8)
    path = write_episode(tmp_path / "buffer", 5, ep, timestamp="20240101T000000")
    assert path.name == "20240101T000000_5_7.npz"
    assert parse_episode_file_name(path.name) == (5, 7)
    back = read_episode(path)
    for key in ("observation", "action", "physics"):
        np.testing.assert_array_equal(back[key], ep[key])
    np.testing.assert_array_equal(back["reward"], ep["reward"][:, 0])
    assert back["observation"].dtype == np.float32 and back["physics"].dtype == np.float64
    with np.load(path) as raw:  # on disk exactly like ExORL's files
        assert list(raw.files)[:5] == ["observation", "action", "reward", "discount", "physics"]
        assert raw["reward"].shape == (8, 1) and raw["discount"].dtype == np.float32
    assert not list((tmp_path / "buffer").glob("*.tmp"))  # written atomically


def test_reads_files_written_like_exorl(tmp_path, monkeypatch):
    rng = np.random.default_rng(1)
    eps = [exorl_episode(rng, n) for n in (10, 6)]
    for i, ep in enumerate(eps):
        save_like_exorl(tmp_path / "walker" / "rnd" / "buffer", i, ep)
    monkeypatch.setenv("SRCP_DATA", str(tmp_path))  # the root comes from $SRCP_DATA
    ds = load_dataset("rnd", "walker", "states")
    assert (ds.n_episodes, ds.n_transitions, ds.action_dim) == (2, 16, 6)
    assert ds.observation_shape == (24,)
    np.testing.assert_array_equal(ds.observation, np.concatenate([e["observation"] for e in eps]))
    np.testing.assert_array_equal(ds.reward, np.concatenate([e["reward"][:, 0] for e in eps]))
    # the same through an explicit path, buffer directory or dataset directory
    for p in (tmp_path / "walker" / "rnd", tmp_path / "walker" / "rnd" / "buffer"):
        assert load_dataset(p, "walker", "states").n_transitions == 16


def test_our_files_load_in_an_exorl_style_loader(walker_data):
    # ExORL / URLB: sorted(glob('*.npz')), index and length from the name, all keys loaded,
    # episode_len = len(first array) - 1, transition i = (obs[i-1], action[i], reward[i], ...).
    files = sorted((walker_data / "buffer").glob("*.npz"))
    assert len(files) == 3
    for fn in files:
        eps_idx, eps_len = [int(x) for x in fn.stem.split("_")[1:]]
        with fn.open("rb") as f:
            episode = np.load(f)
            episode = {k: episode[k] for k in episode.keys()}
        assert next(iter(episode.values())).shape[0] - 1 == eps_len == STEPS
        assert episode["observation"].dtype == np.float32
        assert episode["action"].shape == (STEPS + 1, 6)
        assert episode["reward"].shape == (STEPS + 1, 1)
        assert episode["physics"].shape == (STEPS + 1, 18)
        np.testing.assert_array_equal(episode["action"][0], 0)
        assert {f"task_reward_{t}" for t in ("stand", "walk", "run", "flip")} <= set(episode)


# -- relabelling --------------------------------------------------------------------------------
@pytest.mark.parametrize("data", ["walker_data", "maze_data"])
def test_relabel_equals_live_rewards(data, request):
    path = request.getfixturevalue(data)
    domain = "walker" if data == "walker_data" else "point_mass_maze"
    ds = load_dataset(path, domain, "states")
    for task in ds.tasks:
        live = np.concatenate([read_episode(f.path)[f"task_reward_{task}"][1:, 0]
                               for f in ds.files])
        got = ds.relabel(task)
        assert got.dtype == np.float32 and got.shape == (ds.n_transitions,)
        np.testing.assert_array_equal(got, live)
        assert ds.relabel(task) is got  # cached per task
        assert np.ptp(got) > 0 or domain == "point_mass_maze"  # rewards that tell steps apart


def test_relabel_applies_each_steps_control(tmp_path):
    """The maze reward depends on the control. Every stored state sits on the top-left
    target, so each row's reward is (mean(small_control(a)) + 4) / 5 of its own action."""
    from srcp_gym.domains.point_mass_maze import TARGETS, reach_reward

    rng = np.random.default_rng(0)
    n = 6
    physics = np.zeros((n + 1, 4))
    physics[:, :2] = TARGETS["reach_top_left"][:2]
    action = rng.uniform(-1, 1, (n + 1, 2)).astype(np.float32)
    ep = {"observation": physics.astype(np.float32), "action": action, "physics": physics,
          "reward": np.zeros((n + 1, 1), np.float32), "discount": np.ones((n + 1, 1), np.float32)}
    save_like_exorl(tmp_path / "buffer", 0, ep)
    got = load_dataset(tmp_path, "point_mass_maze", "states").relabel("reach_top_left")
    expected = [reach_reward(0.0, action[i]) for i in range(1, n + 1)]
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    assert np.ptp(got) > 0.01  # the actions differ, so do the rewards


def test_relabel_is_cached_on_disk(walker_data, monkeypatch):
    first = load_dataset(walker_data, "walker", "states").relabel("run")
    assert list((walker_data / "cache").glob("rewards-*.npz"))

    def fail(*a, **k):
        raise AssertionError("recomputed despite the cache")

    monkeypatch.setattr(relabel_module, "relabel_files", fail)
    from srcp_gym.datasets import dataset as dataset_module

    monkeypatch.setattr(dataset_module, "relabel_files", fail)
    np.testing.assert_array_equal(load_dataset(walker_data, "walker", "states").relabel("run"),
                                  first)


def test_relabel_unknown_task_and_no_physics(tmp_path):
    rng = np.random.default_rng(0)
    save_like_exorl(tmp_path / "buffer", 0, exorl_episode(rng, physics=False))
    ds = load_dataset(tmp_path, "walker", "states")
    with pytest.raises(ValueError, match="Unknown task 'jump'"):
        ds.relabel("jump")
    with pytest.raises(DatasetError, match="no 'physics'"):
        ds.relabel("walk")


# -- collection ---------------------------------------------------------------------------------
def test_collect_resume_keeps_files_and_continues_numbering(tmp_path):
    out = tmp_path / "ds"
    kw = dict(out=out, workers=0, max_episode_steps=5, progress=False, seed=7)
    r1 = collect("cheetah", "random_skill", 2, **kw)
    assert [parse_episode_file_name(p.name)[0] for p in r1.written] == [0, 1]
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in r1.written}
    r2 = collect("cheetah", "random_skill", 4, **kw)
    assert r2.kept == 2 and [parse_episode_file_name(p.name)[0] for p in r2.written] == [2, 3]
    for p in r1.written:  # untouched
        assert (p.stat().st_mtime_ns, p.read_bytes()) == before[p.name]
    # an interrupted collection (episode 1 lost) resumed equals the uninterrupted one
    lost = read_episode(r1.written[1])
    r1.written[1].unlink()
    r3 = collect("cheetah", "random_skill", 4, **kw)
    assert [parse_episode_file_name(p.name)[0] for p in r3.written] == [1]
    again = read_episode(r3.written[0])
    for key in lost:
        np.testing.assert_array_equal(again[key], lost[key])
    assert len(list((out / "buffer").glob("*.npz"))) == 4
    # resuming with other options would mix two collections
    with pytest.raises(DatasetError, match="seed"):
        collect("cheetah", "random_skill", 5, **dict(kw, seed=8))


def test_collect_cli_parallel_equals_in_process(tmp_path):
    """`python -m srcp_gym.datasets collect` with 2 workers == in-process collection."""
    args = ["--domain", "point_mass_maze", "--agent", "random_skill", "--episodes", "3",
            "--max-episode-steps", "6", "--seed", "11", "--no-progress"]
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(REPO))
    subprocess.run([sys.executable, "-m", "srcp_gym.datasets", "collect", *args, "--workers",
                    "2", "--out", str(tmp_path / "cli")], check=True, env=env, cwd=tmp_path,
                   capture_output=True)
    collect("point_mass_maze", "random_skill", 3, out=tmp_path / "local", workers=0,
            max_episode_steps=6, seed=11, progress=False)
    a = load_dataset(tmp_path / "cli", "point_mass_maze", "states")
    b = load_dataset(tmp_path / "local", "point_mass_maze", "states")
    np.testing.assert_array_equal(a.observation, b.observation)
    np.testing.assert_array_equal(a.action, b.action)


def test_random_skill_agent_is_reproducible_and_varied():
    agent = AGENTS["random_skill"](action_dim=6, obs_dim=24)
    obs = np.linspace(-1, 1, 24)

    def episode(seed):
        agent.begin_episode(np.random.default_rng(seed))
        return np.array([agent.act(obs, t) for t in range(50)]), agent.kind

    a1, k1 = episode(0)
    a2, _ = episode(0)
    np.testing.assert_array_equal(a1, a2)
    kinds = {episode(s)[1] for s in range(12)}
    assert kinds == {"sine", "linear"}
    assert np.abs(a1).max() <= 1 and a1.dtype == np.float32
    assert not np.allclose(episode(1)[0], a1)


def test_agent_plug_in(tmp_path):
    class Constant:
        def __init__(self, action_dim, obs_dim, value=0.5):
            self.value, self.dim = value, action_dim

        def begin_episode(self, rng):
            pass

        def act(self, observation, step):
            return np.full(self.dim, self.value, np.float32)

    register_agent("constant_test", Constant)
    collect("point_mass_maze", "constant_test", 1, out=tmp_path, workers=0, max_episode_steps=4,
            agent_options={"value": -0.25}, progress=False)
    ds = load_dataset(tmp_path, "point_mass_maze", "states")
    np.testing.assert_array_equal(ds.action[1:], -0.25)
    with pytest.raises(ValueError, match="Unknown agent"):
        collect("walker", "no_such_agent", 1, out=tmp_path / "x", workers=0)


# -- sampling -----------------------------------------------------------------------------------
def coded_dataset(lengths, obs_type="pixels", size=8):
    """Frames / states that encode their own dataset row."""
    episodes, frames, row = [], [], 0
    for n in lengths:
        rows = np.arange(row, row + n + 1)
        obs = np.stack([rows, rows * 2], 1).astype(np.float32)
        act = np.stack([rows, -rows], 1).astype(np.float32) / 1e4
        episodes.append({"observation": obs, "action": act, "discount": np.ones(n + 1)})
        f = np.zeros((n + 1, 3, size, size), np.uint8)
        f[:, 0] = (rows // 256)[:, None, None]
        f[:, 1] = (rows % 256)[:, None, None]
        frames.append(f)
        row += n + 1
    return OfflineDataset.from_arrays(
        "walker", episodes, obs_type, frames=frames if obs_type == "pixels" else None,
        render_settings={"domain": "walker", "image_size": size, "camera_id": 0,
                         "render_quality": "fast"})


def decode(stacks):
    """(B, 9, H, W) -> (B, 3) rows of the stacked frames."""
    s = stacks.reshape(len(stacks), 3, 3, *stacks.shape[2:]).astype(np.int64)
    return s[:, :, 0, 0, 0] * 256 + s[:, :, 1, 0, 0]


def test_sample_shapes_and_dtypes():
    px = coded_dataset([20, 5])
    b = px.sample(16, np.random.default_rng(0))
    assert set(b) == {"obs", "action", "next_obs", "discount", "future_obs", "goal"}
    for k in ("obs", "next_obs", "future_obs", "goal"):
        assert b[k].shape == (16, 9, 8, 8) and b[k].dtype == np.uint8
    assert b["action"].shape == (16, 2) and b["action"].dtype == np.float32
    assert b["discount"].shape == (16,) and b["discount"].dtype == np.float32
    st = coded_dataset([20, 5], "states")
    b = st.sample(16, np.random.default_rng(0))
    assert b["obs"].shape == (16, 2) and b["obs"].dtype == np.float32
    assert st.observation_shape == (2,) and px.observation_shape == (9, 8, 8)
    assert px.frame_stack == 3 and st.render_settings is None


def test_stacks_are_clamped_at_the_episode_start():
    ds = coded_dataset([4, 3, 6])  # episode starts at rows 0, 5, 9
    starts = np.array([0, 5, 9])
    b = ds.sample(400, np.random.default_rng(1), p_randomgoal=0.0)
    obs, nxt = decode(b["obs"]), decode(b["next_obs"])
    c = obs[:, 2]
    start = starts[np.searchsorted(starts, c, side="right") - 1]
    expected = np.maximum(c[:, None] + np.array([-2, -1, 0]), start[:, None])
    np.testing.assert_array_equal(obs, expected)
    np.testing.assert_array_equal(nxt, np.maximum(c[:, None] + np.array([-1, 0, 1]),
                                                  start[:, None]))
    assert (obs[:, 0] == start).sum() > 0  # first-frame repeats do occur
    np.testing.assert_allclose(b["action"][:, 0], (c + 1) / 1e4, rtol=1e-6)
    # never a transition out of the last row of an episode
    assert not np.isin(c, [4, 8, 15]).any()


def test_future_is_geometric_and_clipped():
    ds = coded_dataset([3000], "states")
    b = ds.sample(4000, np.random.default_rng(2), p_randomgoal=0.0, future_discount=0.9)
    c, fut = b["obs"][:, 0].astype(int), b["future_obs"][:, 0].astype(int)
    offset = fut - c
    assert offset.min() >= 1
    inside = c < 2500  # far from the end: unclipped Geometric(0.1), mean 10
    assert abs(offset[inside].mean() - 10) < 0.6
    assert abs((offset[inside] == 1).mean() - 0.1) < 0.02
    short = coded_dataset([3, 3], "states")
    b = short.sample(500, np.random.default_rng(3), p_randomgoal=0.0, future_discount=0.99)
    c, fut = b["obs"][:, 0], b["future_obs"][:, 0]
    last = np.where(c < 4, 3, 7)
    assert np.all((fut > c) & (fut <= last))  # never past the episode end
    assert (fut == last).mean() > 0.95  # offsets ~ 100 are clipped to it
    np.testing.assert_array_equal(b["goal"], b["future_obs"])


def test_p_randomgoal():
    ds = coded_dataset([500, 500], "states")
    n = 4000
    b = ds.sample(n, np.random.default_rng(4), p_randomgoal=0.375)
    differs = (b["goal"] != b["future_obs"]).any(1).mean()
    assert abs(differs - 0.375) < 0.04
    b = ds.sample(n, np.random.default_rng(4), p_randomgoal=1.0)
    goal_rows = b["goal"][:, 0]
    assert goal_rows.min() < 20 and goal_rows.max() > 980  # uniform over the whole dataset
    assert abs(goal_rows.mean() - 500) < 25
    px = coded_dataset([6, 6])
    b = px.sample(200, np.random.default_rng(5), p_randomgoal=1.0)
    g = decode(b["goal"])
    start = np.where(g[:, 2] >= 7, 7, 0)
    np.testing.assert_array_equal(g, np.maximum(g[:, 2:3] + np.array([-2, -1, 0]),
                                                start[:, None]))


def test_sampling_is_reproducible():
    ds = coded_dataset([30, 40])
    a = ds.sample(64, np.random.default_rng(9))
    b = ds.sample(64, np.random.default_rng(9))
    c = ds.sample(64, np.random.default_rng(10))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["obs"], c["obs"])
    with pytest.raises(TypeError, match="Generator"):
        ds.sample(4, np.random.RandomState(0))


def test_sample_labelled(walker_data):
    ds = load_dataset(walker_data, "walker", "states")
    rng = np.random.default_rng(0)
    out = ds.sample_labelled(20, "walk", rng)
    assert set(out) == {"obs", "next_obs", "action", "reward"}
    assert out["obs"].shape == (20, 24) and out["reward"].shape == (20,)
    # rewards belong to the sampled transitions
    t = np.random.default_rng(0).choice(ds.n_transitions, 20, replace=False)
    np.testing.assert_array_equal(out["reward"], ds.relabel("walk")[t])
    rows, _ = ds.index.transition_rows(t)
    np.testing.assert_array_equal(out["next_obs"], ds.observation[rows + 1])
    assert len(np.unique(t)) == 20
    with pytest.raises(ValueError, match="only 36"):
        ds.sample_labelled(37, "walk", rng)


def test_get_dataset_d4rl_style(walker_data):
    ds = load_dataset(walker_data, "walker", "states")
    d = ds.get_dataset("stand")
    n = ds.n_transitions
    for key in ("observations", "actions", "next_observations", "rewards", "terminals",
                "timeouts"):
        assert len(d[key]) == n
    assert d["timeouts"].sum() == 3 and d["timeouts"][STEPS - 1] and not d["terminals"].any()
    np.testing.assert_array_equal(d["next_observations"][0], d["observations"][1])
    np.testing.assert_array_equal(d["rewards"], ds.relabel("stand"))


# -- the wrapper --------------------------------------------------------------------------------
def test_wrapper_through_gym_make(walker_data):
    env = gym.make("SRCP/WalkerStates-v0", dataset=str(walker_data), max_episode_steps=15)
    ds = env.get_wrapper_attr("dataset")
    assert isinstance(ds, OfflineDataset) and ds.n_transitions == 3 * STEPS
    ds.check_env(env)
    batch = ds.sample(8, np.random.default_rng(0))
    assert batch["obs"].shape == (8, 24)
    assert len(env.get_wrapper_attr("get_dataset")()["rewards"]) == 3 * STEPS
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.filterwarnings("ignore", message=".*(minimum|maximum) value is -?infinity")
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        gym_check_env(env, skip_render_check=True)
    # the live env is passed through unchanged
    plain = gym.make("SRCP/WalkerStates-v0", max_episode_steps=15)
    o1, _ = env.reset(seed=3)
    o2, _ = plain.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    a = env.action_space.sample()
    np.testing.assert_array_equal(env.step(a)[0], plain.step(a)[0])
    env.close()


def test_dataset_env_ids():
    assert dataset_env_id("walker", "rnd") == "SRCP/WalkerPixels-Rnd-v0"
    assert dataset_env_id("point_mass_maze", "random_skill", "states") in gym.registry
    assert gym.spec("SRCP/CheetahStates-Proto-v0").kwargs["dataset"] == "proto"
    srcp_gym.register_envs()  # idempotent


def test_dataset_env_id_loads_from_root(tmp_path, walker_data):
    target = tmp_path / "walker" / "random_skill"
    target.mkdir(parents=True)
    (target / "buffer").symlink_to(walker_data / "buffer")
    env = gym.make("SRCP/WalkerStates-RandomSkill-v0", dataset_root=str(tmp_path))
    assert env.get_wrapper_attr("dataset").n_episodes == 3
    assert env.unwrapped.spec.kwargs["dataset"] == "random_skill"


def test_wrapper_rejects_mismatches(walker_data, maze_data):
    with pytest.raises(DatasetMismatchError, match="domain"):
        load_dataset(walker_data, "walker", "states").check_env(
            SRCPEnv("cheetah", obs_type="states"))
    with pytest.raises(ValueError, match="action dimension"):
        ds = load_dataset(maze_data, "point_mass_maze", "states")
        ds.action = np.zeros((ds.n_steps, 3), np.float32)
        ds.action_dim = 3
        ds.check_env(SRCPEnv("point_mass_maze", obs_type="states"))
    with pytest.raises(DatasetMismatchError, match="observation type"):
        load_dataset(maze_data, "point_mass_maze", "states").check_env(
            SRCPEnv("point_mass_maze", obs_type="pixels"))
    # a walker collection loaded for a cheetah env: its collect.json says walker
    with pytest.raises(DatasetMismatchError, match="holds 'walker' data"):
        OfflineDatasetWrapper(SRCPEnv("cheetah", obs_type="states"), str(walker_data))
    with pytest.raises(DatasetMismatchError, match="holds 'walker' data"):
        gym.make("SRCP/CheetahStates-v0", dataset=str(walker_data))


# -- bad input ----------------------------------------------------------------------------------
def test_missing_dataset_says_where_and_how(tmp_path, monkeypatch):
    monkeypatch.setenv("SRCP_DATA", str(tmp_path))
    with pytest.raises(DatasetNotFoundError) as err:
        load_dataset("rnd", "walker", "pixels")
    msg = str(err.value)
    assert str(tmp_path / "walker" / "rnd" / "buffer") in msg
    assert "srcp collect --domain walker" in msg and "ExORL" in msg and "SRCP_DATA" in msg
    with pytest.raises(FileNotFoundError):
        gym.make("SRCP/WalkerPixels-v0", dataset="rnd")
    with pytest.raises(DatasetNotFoundError, match="srcp collect"):
        render_dataset("rnd", "walker", workers=0, progress=False)


def corrupt_buffer(tmp_path):
    rng = np.random.default_rng(0)
    buf = tmp_path / "buffer"
    good = [save_like_exorl(buf, i, exorl_episode(rng, 5)) for i in range(3)]
    data = good[1].read_bytes()
    good[1].write_bytes(data[: len(data) // 2])  # truncated
    save_like_exorl(buf, 3, exorl_episode(rng, 5))
    # a name whose length disagrees with the arrays, a name that is not ExORL's
    save_like_exorl(buf, 4, exorl_episode(rng, 5)).rename(buf / "20220301T120000_4_9.npz")
    (buf / "notes.npz").write_bytes(b"not a zip file")
    return buf, good


def test_corrupt_files_are_skipped_with_a_counting_warning(tmp_path):
    buf, good = corrupt_buffer(tmp_path)
    with pytest.warns(CorruptEpisodeWarning, match=r"Skipped 3 corrupt episode file\(s\) of 6"
                      ) as rec:
        ds = load_dataset(buf, "walker", "states")
    msg = next(str(w.message) for w in rec if w.category is CorruptEpisodeWarning)
    assert good[1].name in msg and "truncated" in msg
    assert ds.n_episodes == 3 and ds.n_transitions == 15
    with pytest.raises(CorruptEpisodeError, match=r"notes\.npz: file name is not ExORL's"):
        load_dataset(buf, "walker", "states", on_corrupt="raise")
    (buf / "notes.npz").unlink()
    with pytest.raises(CorruptEpisodeError, match=rf"{good[1].name}: cannot be read.*truncated"):
        load_dataset(buf, "walker", "states", on_corrupt="raise")


def test_all_files_corrupt_is_an_error(tmp_path):
    (tmp_path / "buffer").mkdir()
    (tmp_path / "buffer" / "20220101T000000_0_5.npz").write_bytes(b"PK\x03\x04 broken")
    with pytest.raises(CorruptEpisodeError, match="None of the 1 episode files"):
        load_dataset(tmp_path, "walker", "states")


def test_episodes_without_physics_cannot_be_rendered(tmp_path):
    rng = np.random.default_rng(0)
    save_like_exorl(tmp_path / "buffer", 0, exorl_episode(rng, 4, physics=False))
    with pytest.raises(DatasetError, match="no 'physics' array.*cannot be rendered"):
        render_dataset(tmp_path, "walker", workers=0, progress=False)


def test_physics_of_another_domain_is_rejected(tmp_path):
    rng = np.random.default_rng(0)
    save_like_exorl(tmp_path / "buffer", 0, exorl_episode(rng, 4, phys_dim=57))
    with pytest.raises(DatasetMismatchError, match="physics 57, observation 24; it fits no domain"):
        render_dataset(tmp_path, "walker", workers=0, render_quality="fast", progress=False)
    with pytest.raises(DatasetMismatchError, match="physics 57"):
        load_dataset(tmp_path, "walker", "states").relabel("stand")


def test_walker_data_under_cheetah_is_refused_naming_walker(tmp_path):
    """Walker and cheetah share 18 physics values and 6-d actions; the 24-d observations
    tell them apart. The error names the domain the data fits, for pixels and states."""
    rng = np.random.default_rng(0)
    for i in range(3):
        save_like_exorl(tmp_path / "cheetah" / "rnd" / "buffer", i, exorl_episode(rng, 4))
    data = tmp_path / "cheetah" / "rnd"
    with pytest.raises(DatasetMismatchError, match="it fits walker.*--domain walker"):
        render_dataset(data, "cheetah", workers=0, render_quality="fast", progress=False)
    assert not (data / "pixels").exists() or not any((data / "pixels").iterdir())
    with pytest.raises(DatasetMismatchError, match="it fits walker"):
        load_dataset(data, "cheetah", "states")
    ds = load_dataset(data, "walker", "states")  # right domain: loads, and is recorded
    assert ds.n_episodes == 3 and json.loads((data / "domain.json").read_text()) == {
        "domain": "walker"}
    with pytest.raises(DatasetMismatchError, match="holds 'walker' data.*domain.json"):
        load_dataset(data, "cheetah", "states")


def test_widths_come_from_the_domain_not_the_first_file(tmp_path):
    """One odd first file (17 columns) is the one dropped, not the three good ones."""
    rng = np.random.default_rng(0)
    save_like_exorl(tmp_path / "buffer", 0, exorl_episode(rng, 4, obs_dim=17))
    for i in range(1, 4):
        save_like_exorl(tmp_path / "buffer", i, exorl_episode(rng, 4))
    with pytest.warns(CorruptEpisodeWarning, match="Skipped 1 corrupt.*_0_4.npz"):
        ds = load_dataset(tmp_path, "walker", "states")
    assert ds.n_episodes == 3


def test_nan_physics_or_observations_are_named(tmp_path):
    rng = np.random.default_rng(0)
    bad = exorl_episode(rng, 4)
    bad["physics"][2, 3] = np.nan
    save_like_exorl(tmp_path / "buffer", 0, bad)
    save_like_exorl(tmp_path / "buffer", 1, exorl_episode(rng, 4))
    with pytest.warns(CorruptEpisodeWarning, match="_0_4.npz: 'physics' holds NaN.*row 2"):
        assert load_dataset(tmp_path, "walker", "states").n_episodes == 1


def test_cli_subcommands_parse():
    import argparse

    from srcp_gym.datasets.cli import add_subcommands

    parser = argparse.ArgumentParser()
    add_subcommands(parser.add_subparsers(dest="cmd"))
    a = parser.parse_args(["collect", "--domain", "walker", "--agent", "random", "--episodes",
                           "3", "--out", "x", "--agent-options", json.dumps({"noise": 0.2})])
    assert a.func.__name__ == "run_collect" and a.agent_options == {"noise": 0.2}
    r = parser.parse_args(["render", "--domain", "jaco", "--dataset", "rnd", "--camera-id",
                           "front_close", "--render-quality", "fast", "--workers", "2"])
    assert r.func.__name__ == "run_render" and r.camera_id == "front_close" and r.workers == 2


def test_a_huge_episode_count_allocates_nothing_up_front(tmp_path):
    """``--episodes 10000000000`` used to build the list of missing indices first (7 GB in
    24 s, no episode written); episodes now stream whatever the count."""
    import tracemalloc

    from srcp_gym.datasets.collect import MissingIndices, collect

    tracemalloc.start()
    report = collect("point_mass_maze", episodes=10**8, out=tmp_path / "d", workers=0,
                     max_episode_steps=3, max_new=2, progress=False)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(report.written) == 2
    assert peak < 50 * 2**20, peak  # a list of 10^8 indices alone is > 800 MB
    missing = MissingIndices(10**10, {0, 2}, limit=3)
    assert len(missing) == 3 and list(missing) == [1, 3, 4] and 2 not in missing
    assert len(MissingIndices(10**10, {0, 2})) == 10**10 - 2
