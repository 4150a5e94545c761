"""Minari interop: export to Minari and import back round-trips, the env spec is ours, data
without physics is refused, and the CLI reports one-line errors."""

from __future__ import annotations

import sys

import numpy as np
import pytest

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

from srcp_gym.datasets import collect, read_episode, render_dataset, scan_buffer  # noqa: E402
from srcp_gym.datasets.errors import DatasetError  # noqa: E402
from srcp_gym.datasets.exorl import write_episode  # noqa: E402
from srcp_gym.datasets.minari_io import export_minari, import_minari  # noqa: E402
from srcp_gym.domains import get_domain_class  # noqa: E402

TASKS = get_domain_class("walker").tasks


@pytest.fixture(autouse=True)
def minari_home(tmp_path, monkeypatch):
    """Every Minari dataset of these tests lives under tmp_path, never in ~/.minari."""
    home = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(home))
    return home


@pytest.fixture(scope="module")
def walker_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("walker") / "random"
    collect("walker", "random", 2, out=out, max_episode_steps=12, workers=0, progress=False)
    return out


def _episodes(buffer):
    return [read_episode(p) for p in scan_buffer(buffer)]


def test_round_trip_states(walker_data, tmp_path):
    report = export_minari(walker_data, "walker", "run", "srcp/walker-random-v0")
    assert report.n_episodes == 2 and report.n_steps == 24
    ds = minari.load_dataset("srcp/walker-random-v0")
    assert ds.total_episodes == 2 and ds.total_steps == 24
    ep = ds[0]
    assert ep.observations.shape == (13, 24) and ep.actions.shape == (12, 6)
    assert ep.truncations[-1] and not ep.terminations.any()

    back = import_minari("srcp/walker-random-v0", out=tmp_path / "back")
    assert back.n_episodes == 2 and back.domain == "walker"
    for orig, new in zip(_episodes(walker_data / "buffer"), _episodes(back.buffer), strict=True):
        for key in ("observation", "action", "physics", "discount",
                    *(f"task_reward_{t}" for t in TASKS)):
            np.testing.assert_array_equal(new[key], orig[key], err_msg=key)
        # Minari's rewards are the chosen task's; row 0 (the reset) stays ExORL's dummy 0.
        np.testing.assert_array_equal(new["reward"][1:], orig["task_reward_run"][1:, 0])
        assert new["reward"][0] == 0 and not new["action"][0].any()


def test_recover_environment_is_ours_with_the_task(walker_data):
    export_minari(walker_data, "walker", "run", "srcp/walker-env-v1")
    env = minari.load_dataset("srcp/walker-env-v1").recover_environment()
    try:
        from srcp_gym import SRCPEnv

        assert isinstance(env.unwrapped, SRCPEnv)
        assert env.unwrapped.task == "run" and env.unwrapped.obs_type == "states"
        assert env.spec.id == "SRCP/WalkerRunStates-v0"
    finally:
        env.close()


def test_exorl_files_without_task_rewards_are_relabelled(walker_data, tmp_path):
    bare = tmp_path / "bare" / "buffer"
    originals = _episodes(walker_data / "buffer")
    for i, ep in enumerate(originals):  # as ExORL distributes them: no task_reward_* keys
        write_episode(bare, i, {k: ep[k] for k in
                                ("observation", "action", "reward", "discount", "physics")})
    report = export_minari(bare.parent, "walker", "walk", "walker-bare-v0")
    assert report.relabelled == 2
    back = import_minari("walker-bare-v0", out=tmp_path / "back")
    for orig, new in zip(originals, _episodes(back.buffer), strict=True):
        for t in TASKS:  # transitions are recomputed with the env's own reward code
            np.testing.assert_allclose(new[f"task_reward_{t}"][1:], orig[f"task_reward_{t}"][1:],
                                       rtol=1e-5, atol=1e-6)


def test_round_trip_pixels(walker_data, tmp_path):
    with pytest.raises(DatasetError, match="srcp render"):
        export_minari(walker_data, "walker", "walk", "srcp/walker-px-v0", obs_type="pixels",
                      image_size=32)
    render_dataset(walker_data, "walker", image_size=32, workers=0, progress=False)
    export_minari(walker_data, "walker", "walk", "srcp/walker-px-v0", obs_type="pixels",
                  image_size=32)
    ds = minari.load_dataset("srcp/walker-px-v0")
    ep = ds[0]
    assert ep.observations.shape == (13, 9, 32, 32) and ep.observations.dtype == np.uint8
    env = ds.recover_environment()
    try:
        assert env.observation_space.shape == (9, 32, 32)
        assert env.unwrapped.task == "walk"
    finally:
        env.close()
    from srcp_gym.datasets import load_dataset

    pix = load_dataset(walker_data, "walker", "pixels", image_size=32, progress=False)
    try:  # lossless: exactly the stacked frames the dataset samples
        np.testing.assert_array_equal(ep.observations, pix.observations(np.arange(13),
                                                                        np.zeros(13, int)))
    finally:
        pix.close()
    back = import_minari("srcp/walker-px-v0", out=tmp_path / "back")
    for orig, new in zip(_episodes(walker_data / "buffer"), _episodes(back.buffer), strict=True):
        for key in ("observation", "action", "physics", "task_reward_walk"):
            np.testing.assert_array_equal(new[key], orig[key], err_msg=key)


def test_minari_dataset_without_physics_is_refused(tmp_path):
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    env = gym.make("Pendulum-v1")
    obs = np.zeros((4, 3), np.float32)
    buf = EpisodeBuffer(id=0, observations=obs, actions=np.zeros((3, 1), np.float32),
                        rewards=np.zeros(3), terminations=np.zeros(3, bool),
                        truncations=np.array([False, False, True]), infos={})
    with pytest.warns(UserWarning):
        minari.create_dataset_from_buffers("plain/pendulum-v0", [buf], env=env,
                                           algorithm_name="none")
    with pytest.raises(DatasetError, match="no physics"):
        import_minari("plain/pendulum-v0", out=tmp_path / "x", domain="walker")
    assert not (tmp_path / "x" / "buffer").exists()  # nothing half-written is left


def _walker_minari(dataset_id, walker_data, *, physics_nan=False, short_task=None):
    """A Minari dataset of walker_data's first episode, optionally damaged."""
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    ep = _episodes(walker_data / "buffer")[0]
    n = len(ep["action"])
    physics = ep["physics"].copy()
    if physics_nan:
        physics[3, 2] = np.nan
    rewards = {t: np.ravel(ep[f"task_reward_{t}"]) for t in TASKS}
    if short_task:
        rewards[short_task] = rewards[short_task][:-2]
    buf = EpisodeBuffer(id=0, observations=ep["observation"], actions=ep["action"][1:],
                        rewards=np.ravel(ep["reward"])[1:], terminations=np.zeros(n - 1, bool),
                        truncations=np.eye(n - 1, dtype=bool)[-1],
                        infos={"physics": physics, "task_rewards": rewards})
    with pytest.warns(UserWarning):
        minari.create_dataset_from_buffers(dataset_id, [buf], env=gym.make("Pendulum-v1"),
                                           algorithm_name="none")


@pytest.mark.parametrize(("damage", "match"), [
    ({"physics_nan": True}, "physics states hold NaN or inf"),
    ({"short_task": "walk"}, r"task_rewards\['walk'\] holds 11 values for 13 rows"),
])
def test_a_damaged_import_is_refused_and_leaves_no_folder(walker_data, tmp_path, damage, match):
    from srcp_gym.datasets.errors import CorruptEpisodeError

    _walker_minari("plain/walker-damaged-v0", walker_data, **damage)
    out = tmp_path / "new" / "walker"
    with pytest.raises(CorruptEpisodeError, match=match):
        import_minari("plain/walker-damaged-v0", out=out, domain="walker")
    assert not (tmp_path / "new").exists()  # no empty dataset folder blocks the next try


def test_cli(walker_data, tmp_path, capsys):
    from srcp_sb3.cli import main

    assert main(["export-minari", "--dataset", str(walker_data), "--domain", "walker",
                 "--task", "walk", "srcp/cli-v0"]) == 0
    assert "2 episode(s)" in capsys.readouterr().out
    assert main(["import-minari", "srcp/cli-v0", "--root", str(tmp_path / "root")]) == 0
    assert len(scan_buffer(tmp_path / "root" / "walker" / "cli-v0" / "buffer")) == 2
    capsys.readouterr()

    def fails(argv, match):
        assert main(argv) == 1
        err = capsys.readouterr().err.strip()
        print(err, file=sys.__stderr__)
        assert len(err.splitlines()) == 1 and match in err, err

    base = ["export-minari", "--dataset", str(walker_data), "--domain", "walker"]
    fails([*base, "--task", "walk", "srcp/cli-v0"], "already exists")
    assert main([*base, "--task", "walk", "--overwrite", "srcp/cli-v0"]) == 0
    capsys.readouterr()
    fails([*base, "--task", "fly", "srcp/other-v0"], "Unknown task 'fly'")
    fails([*base, "--task", "walk", "no version"], "namespace/name-v0")
    fails(["export-minari", "--dataset", str(tmp_path / "missing"), "--domain", "walker",
           "--task", "walk", "srcp/x-v0"], "No dataset")
    fails(["import-minari", "srcp/cli-v0", "--root", str(tmp_path / "root")], "--overwrite")
    fails(["import-minari", "srcp/absent-v0"], "No Minari dataset")
    bad = tmp_path / "bad" / "buffer"
    bad.mkdir(parents=True)
    (bad / "20240101T000000_0_12.npz").write_bytes(b"not a zip")
    fails(["export-minari", "--dataset", str(bad.parent), "--domain", "walker", "--task",
           "walk", "srcp/bad-v0"], "cannot be read")
    assert not minari.list_local_datasets().get("srcp/bad-v0")
    # A failed --overwrite keeps the old dataset.
    fails(["export-minari", "--dataset", str(bad.parent), "--domain", "walker", "--task",
           "walk", "--overwrite", "srcp/cli-v0"], "cannot be read")
    assert minari.load_dataset("srcp/cli-v0").total_episodes == 2
    fails(["import-minari", "srcp/cli-v0", "--domain", "cheetah", "--out",
           str(tmp_path / "c")], "do not fit 'cheetah'")


def test_missing_minari_says_how_to_install(monkeypatch, walker_data):
    monkeypatch.setitem(sys.modules, "minari", None)  # as if not installed
    with pytest.raises(ImportError, match=r"pip install 'srcp\[minari\]'"):
        export_minari(walker_data, "walker", "walk", "srcp/none-v0")
