"""srcp_gym.datasets pixels: rendering from physics equals the env, resumable, atomic, checked."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from srcp_gym import SRCPEnv
from srcp_gym.datasets import (
    CorruptEpisodeWarning,
    DatasetError,
    DatasetMismatchError,
    FramesNotRenderedError,
    FrameStore,
    StackedFrames,
    collect,
    load_dataset,
    render_dataset,
    write_episode,
)
from srcp_gym.domains import model_hash

REPO = Path(__file__).resolve().parents[2]


def live_rollouts(domain, out, episodes=2, steps=8, quality="fast"):
    """Episodes from a pixel env, saved in ExORL format; returns the env's observations."""
    env = SRCPEnv(domain, obs_type="pixels", render_quality=quality, max_episode_steps=steps)
    rng = np.random.default_rng(0)
    observations = []
    for i in range(episodes):
        obs, info = env.reset(seed=i)
        ep = {"observation": [env.domain.observation()],
              "action": [np.zeros(env.action_space.shape, np.float32)],
              "physics": [info["physics"]]}
        observations.append(obs)
        done = False
        while not done:
            a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            obs, _, term, trunc, info = env.step(a)
            done = term or trunc
            observations.append(obs)
            ep["observation"].append(env.domain.observation())
            ep["action"].append(a)
            ep["physics"].append(info["physics"])
        write_episode(Path(out) / "buffer", i, {k: np.array(v) for k, v in ep.items()})
    return env, np.array(observations)


@pytest.mark.parametrize("domain", ["walker", "cheetah", "point_mass_maze"])
def test_rendered_observations_equal_the_env(domain, tmp_path):
    env, live = live_rollouts(domain, tmp_path)
    report = render_dataset(tmp_path, domain, render_quality="fast", workers=0, progress=False)
    assert report.complete and report.n_frames == len(live)
    ds = load_dataset(tmp_path, domain, "pixels", render_quality="fast")
    ds.check_env(env)
    rows = np.arange(ds.n_steps)
    starts = ds.index.starts[ds.index.episode_of_step(rows)]
    np.testing.assert_array_equal(ds.observations(rows, starts), live)  # stacks included
    # stored once: the store holds one frame per step, channel-first
    assert ds.frames.array.shape == (len(live), 3, 64, 64)
    np.testing.assert_array_equal(ds.frames.array, live[:, -3:])
    batch = ds.sample(16, np.random.default_rng(0))
    assert batch["obs"].shape == (16, 9, 64, 64) and batch["goal"].dtype == np.uint8
    env.close()


@pytest.fixture(scope="module")
def walker_fast(tmp_path_factory):
    """4 collected walker episodes (9 steps) and their fast-look frames, rendered in-process."""
    ref = tmp_path_factory.mktemp("ref") / "random"
    collect("walker", "random", 4, out=ref, workers=0, max_episode_steps=9, progress=False)
    render_dataset(ref, "walker", render_quality="fast", workers=0, progress=False)
    return ref


def copy_buffer(src: Path, dst: Path) -> Path:
    shutil.copytree(src / "buffer", dst / "buffer")
    return dst


def test_interrupted_render_resumes_to_the_same_frames(walker_fast, tmp_path):
    data = copy_buffer(walker_fast, tmp_path / "ds")
    first = render_dataset(data, "walker", render_quality="fast", workers=0, max_episodes=1,
                           progress=False)
    assert not first.complete and first.rendered_episodes == 1 and first.remaining_episodes == 3
    assert not (data / "pixels" / "64px-cam0-fast").exists()  # a partial is never "complete"
    with pytest.raises(FramesNotRenderedError, match="interrupted"):
        load_dataset(data, "walker", "pixels", render_quality="fast")
    rest = render_dataset(data, "walker", render_quality="fast", workers=2, progress=False)
    assert rest.complete and rest.rendered_episodes == 3
    assert not (data / "pixels" / "64px-cam0-fast.partial").exists()
    got = load_dataset(data, "walker", "pixels", render_quality="fast").frames.array
    ref = load_dataset(walker_fast, "walker", "pixels", render_quality="fast").frames.array
    np.testing.assert_array_equal(got, ref)
    again = render_dataset(data, "walker", render_quality="fast", workers=0, progress=False)
    assert again.complete and again.rendered_episodes == 0  # nothing left to do


def test_killed_render_resumes_to_the_same_frames(tmp_path):
    """Kill `python -m srcp_gym.datasets render` (and its worker) halfway, then rerun."""
    src = tmp_path / "src"
    collect("walker", "random", 6, out=src, workers=0, max_episode_steps=15, progress=False)
    data = copy_buffer(src, tmp_path / "ds")
    cmd = [sys.executable, "-m", "srcp_gym.datasets", "render", "--domain", "walker",
           "--dataset", str(data), "--workers", "1", "--no-progress"]
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONPATH=str(REPO))
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    log = data / "pixels" / "64px-cam0-default.partial" / "done.log"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and log.read_text().count("\n") >= 1:
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the parent and its worker, mid-episode
        proc.wait()
    if (data / "pixels" / "64px-cam0-default").exists():
        pytest.skip("the render finished before it could be killed")
    n_done = log.read_text().count("\n")
    assert 1 <= n_done < 6
    with pytest.raises(FramesNotRenderedError):
        load_dataset(data, "walker", "pixels")
    resumed = render_dataset(data, "walker", workers=0, progress=False)
    assert resumed.complete and resumed.rendered_episodes == 6 - n_done
    render_dataset(src, "walker", workers=0, progress=False)  # uninterrupted reference
    np.testing.assert_array_equal(load_dataset(data, "walker", "pixels").frames.array,
                                  load_dataset(src, "walker", "pixels").frames.array)


def test_episodes_added_during_an_interrupted_render_keep_its_progress(walker_fast, tmp_path):
    data = copy_buffer(walker_fast, tmp_path / "ds")
    render_dataset(data, "walker", render_quality="fast", workers=0, max_episodes=2,
                   progress=False)
    collect("walker", "random", 5, out=data, workers=0, max_episode_steps=9, progress=False)
    report = render_dataset(data, "walker", render_quality="fast", workers=0, progress=False)
    assert report.complete and report.reused_episodes == 2 and report.rendered_episodes == 3
    got = load_dataset(data, "walker", "pixels", render_quality="fast")
    ref = load_dataset(walker_fast, "walker", "pixels", render_quality="fast")
    np.testing.assert_array_equal(got.frames.array[:ref.n_steps], ref.frames.array)
    assert not list((data / "pixels").glob("*.stale-*"))


def test_render_settings_must_match_the_env(walker_fast, tmp_path):
    with pytest.raises(FramesNotRenderedError, match="render_quality='fast'") as err:
        load_dataset(walker_fast, "walker", "pixels")  # default look: not rendered
    assert "srcp render --domain walker" in str(err.value)
    ds = load_dataset(walker_fast, "walker", "pixels", render_quality="fast")
    with pytest.raises(DatasetMismatchError, match="render settings"):
        ds.check_env(SRCPEnv("walker", render_quality="default"))
    with pytest.raises(FramesNotRenderedError):
        gym.make("SRCP/WalkerPixels-v0", dataset=str(walker_fast))  # env's look is default
    # a store whose recorded settings differ from its name is not trusted either
    data = copy_buffer(walker_fast, tmp_path / "ds")
    shutil.copytree(walker_fast / "pixels", data / "pixels")
    meta_path = data / "pixels" / "64px-cam0-fast" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["settings"]["render_quality"] = "default"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(DatasetMismatchError, match="rendered with"):
        load_dataset(data, "walker", "pixels", render_quality="fast")


def _set_model_hash(store: Path, value) -> None:
    meta_path = store / "meta.json"
    meta = json.loads(meta_path.read_text())
    if value is None:
        meta.pop("model_hash", None)  # as a store written before hashes were recorded
    else:
        meta["model_hash"] = value
    meta_path.write_text(json.dumps(meta))


@pytest.mark.parametrize("recorded", ["0123456789abcdef", None])
def test_frames_of_another_model_are_refused_until_render_force(walker_fast, tmp_path, recorded):
    from srcp_gym.datasets.cli import main

    data = copy_buffer(walker_fast, tmp_path / "ds")
    shutil.copytree(walker_fast / "pixels", data / "pixels")
    ref = load_dataset(walker_fast, "walker", "pixels", render_quality="fast").frames.array
    load_dataset(data, "walker", "pixels", render_quality="fast").close()  # same model: fine
    _set_model_hash(data / "pixels" / "64px-cam0-fast", recorded)
    for attempt in (lambda: load_dataset(data, "walker", "pixels", render_quality="fast"),
                    lambda: render_dataset(data, "walker", render_quality="fast", workers=0,
                                           progress=False)):
        with pytest.raises(DatasetMismatchError, match="srcp render --force") as err:
            attempt()
        assert "\n" not in str(err.value) and "walker model is now" in str(err.value)
    args = ["render", "--domain", "walker", "--dataset", str(data), "--render-quality", "fast",
            "--workers", "0", "--no-progress", "--force"]
    assert main(args) == 0
    got = load_dataset(data, "walker", "pixels", render_quality="fast")
    assert got.frames.meta["model_hash"] == model_hash("walker")
    np.testing.assert_array_equal(got.frames.array, ref)  # rendered again, not copied
    assert main(args) == 0  # --force keeps frames of the current model


def test_model_hash_follows_the_model_xml_and_assets(monkeypatch):
    from srcp_gym.domains import PointMassMaze, jaco, make_domain

    before = model_hash("point_mass_maze")
    env = {**os.environ, "PYTHONHASHSEED": "1"}
    code = "from srcp_gym.domains import model_hash; print(model_hash('point_mass_maze'))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()[-1]
    assert out == before  # another process computes the same hash
    xml, assets = PointMassMaze.model_source("reach_top_left")
    for changed in ((xml.replace("<worldbody>", '<worldbody><light pos="0 0 1"/>', 1), assets),
                    (xml, {**assets, next(iter(assets)): b"changed"})):
        monkeypatch.setattr(PointMassMaze, "model_source", classmethod(lambda cls, t, c=changed: c))
        model_hash.cache_clear()
        assert model_hash("point_mass_maze") != before
    monkeypatch.undo()
    model_hash.cache_clear()
    assert model_hash("point_mass_maze") == before
    # Jaco's physics is compiled by composer: the hashed XML is the one its env compiled.
    domain = make_domain("jaco")
    assert domain._task.root_entity.mjcf_model.to_xml_string() == \
        jaco.Jaco.model_source(domain.task)[0]


def test_wrapper_with_pixels_passes_the_env_checker(walker_fast):
    env = gym.make("SRCP/WalkerPixels-v0", dataset=str(walker_fast), render_quality="fast",
                   max_episode_steps=10)
    ds = env.get_wrapper_attr("dataset")
    assert ds.obs_type == "pixels" and ds.observation_shape == (9, 64, 64)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.filterwarnings("ignore", message=".*is different from the unwrapped version")
        gym_check_env(env, skip_render_check=True)
    d = env.get_wrapper_attr("get_dataset")()
    assert isinstance(d["observations"], StackedFrames)
    assert d["observations"][3].shape == (9, 64, 64)
    np.testing.assert_array_equal(d["observations"][1:3], d["next_observations"][0:2])
    assert len(d["observations"]) == len(d["rewards"]) == ds.n_transitions
    env.close()


def test_buffer_changes_after_rendering(walker_fast, tmp_path):
    data = copy_buffer(walker_fast, tmp_path / "ds")
    shutil.copytree(walker_fast / "pixels", data / "pixels")
    collect("walker", "random", 5, out=data, workers=0, max_episode_steps=9, progress=False)
    with pytest.warns(CorruptEpisodeWarning, match="1 episode file.*no rendered frames"):
        ds = load_dataset(data, "walker", "pixels", render_quality="fast")
    assert ds.n_episodes == 4
    report = render_dataset(data, "walker", render_quality="fast", workers=0, progress=False)
    assert report.complete and report.reused_episodes == 4 and report.rendered_episodes == 1
    assert load_dataset(data, "walker", "pixels", render_quality="fast").n_episodes == 5
    # an episode rewritten after rendering: its frames are stale
    victim = sorted((data / "buffer").glob("*_0_*.npz"))[0]
    victim.write_bytes(victim.read_bytes() + b"\0")
    with pytest.raises(DatasetError, match="changed or disappeared"):
        load_dataset(data, "walker", "pixels", render_quality="fast")


def test_dataset_object_through_gym_make_and_pickle(walker_fast):
    import pickle

    ds = load_dataset(walker_fast, "walker", "pixels", render_quality="fast")
    env = gym.make("SRCP/WalkerPixels-v0", dataset=ds, render_quality="fast")
    assert env.get_wrapper_attr("dataset") is ds and env.spec is not None
    back = pickle.loads(pickle.dumps(ds))  # the frame store reopens by path
    b1, b2 = (d.sample(4, np.random.default_rng(1)) for d in (ds, back))
    np.testing.assert_array_equal(b1["obs"], b2["obs"])
    env.close()


def test_frame_store_reads(walker_fast):
    store = FrameStore(walker_fast / "pixels" / "64px-cam0-fast")
    full = np.asarray(store.array)
    index = np.array([[0, 0, 1], [5, 6, 7], [39, 39, 2]])
    np.testing.assert_array_equal(store.gather(index), full[index])
    np.testing.assert_array_equal(store.read(3, 9), full[3:9])
    with pytest.raises(IndexError):
        store.gather(np.array([len(store)]))
    store.close()


@pytest.mark.parametrize("kwargs", [{"camera_id": 99}, {"image_size": 0},
                                    {"image_size": 100000}])
def test_bad_render_settings_fail_before_writing(tmp_path, kwargs):
    from srcp_gym.datasets import collect, render_dataset

    collect("walker", "random", 1, out=tmp_path / "d", workers=0, max_episode_steps=3,
            progress=False)
    with pytest.raises(ValueError):
        render_dataset(tmp_path / "d", "walker", workers=0, progress=False, **kwargs)
    assert not (tmp_path / "d" / "pixels").exists()


def test_render_on_ray_equals_the_local_render_and_resumes(walker_fast, tmp_path):
    """`srcp render --ray`: the same frames as local workers, after a partial local render
    (the store's per-episode progress is shared by both backends)."""
    ray = pytest.importorskip("ray")
    from srcp_sb3.cli import main

    data = copy_buffer(walker_fast, tmp_path / "ds")
    first = render_dataset(data, "walker", render_quality="fast", workers=0, max_episodes=1,
                           progress=False)
    assert first.rendered_episodes == 1
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        assert main(["render", "--domain", "walker", "--dataset", str(data),
                     "--render-quality", "fast", "--ray", "--no-progress"]) == 0
    finally:
        ray.shutdown()
    got = load_dataset(data, "walker", "pixels", render_quality="fast").frames.array
    ref = load_dataset(walker_fast, "walker", "pixels", render_quality="fast").frames.array
    np.testing.assert_array_equal(got, ref)
