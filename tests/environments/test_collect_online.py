"""``srcp collect --agent rnd --steps N``: online, reward-free collection with resume."""

import json

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from srcp_gym.datasets import collect
from srcp_gym.datasets.cli import main
from srcp_gym.datasets.errors import DatasetError
from srcp_gym.datasets.exorl import parse_episode_file_name, read_episode, scan_buffer
from srcp_gym.datasets.online import is_online_agent
from srcp_sb3.exploration import replay_checkpoint as replay
from srcp_sb3.exploration.collect import collect_online, read_checkpoint

TINY = {"hidden_dim": 32, "batch_size": 16, "learning_starts": 30, "buffer_size": 500,
        "device": "cpu"}


@pytest.fixture(autouse=True)
def deterministic_torch():
    threads = th.get_num_threads()
    th.set_num_threads(1)
    th.use_deterministic_algorithms(True)
    yield
    th.use_deterministic_algorithms(False)
    th.set_num_threads(threads)


def episodes(directory) -> dict[int, dict[str, np.ndarray]]:
    return {parse_episode_file_name(p.name)[0]: read_episode(p)
            for p in scan_buffer(directory / "buffer")}


def restored_buffer(directory):
    """The replay buffer the newest checkpoint under ``directory`` restores."""
    ckpt = read_checkpoint(directory / "checkpoint")
    return replay.load_buffer(directory / "checkpoint", ckpt["dir"] / replay.STATE_FILE,
                              directory / "buffer", ckpt["replay"], ckpt["num_timesteps"])


class KillAt(BaseCallback):
    """Raises as a kill would, after ``step`` env steps (mid-episode)."""

    def __init__(self, step: int):
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        if self.model.num_timesteps >= self.step:
            raise KeyboardInterrupt
        return True


@pytest.mark.parametrize("agent, options", [("rnd", {"rnd_rep_dim": 8}),
                                            ("aps", {"sf_dim": 4, "knn_k": 3})])
def test_resumed_collection_equals_uninterrupted(tmp_path, agent, options):
    kw = dict(agent=agent, steps=100, max_episode_steps=20, seed=3, checkpoint_every=40,
              agent_options={**TINY, **options}, progress=False)
    full = collect_online("walker", out=tmp_path / "full", **kw)
    assert [parse_episode_file_name(p.name)[0] for p in full.written] == [0, 1, 2, 3, 4]
    with pytest.raises(KeyboardInterrupt):  # killed in episode 3, after the checkpoint at 40
        collect_online("walker", out=tmp_path / "cut", callback=KillAt(70), **kw)
    pointer = json.loads((tmp_path / "cut/checkpoint/latest.json").read_text())
    assert pointer["next_episode"] == 2 and pointer["num_timesteps"] == 40
    assert sorted(episodes(tmp_path / "cut")) == [0, 1, 2]  # episode 2 is past the checkpoint
    resumed = collect_online("walker", out=tmp_path / "cut", **kw)
    assert resumed.kept == 2 and len(resumed.written) == 3
    a, b = episodes(tmp_path / "full"), episodes(tmp_path / "cut")
    assert sorted(a) == sorted(b) == [0, 1, 2, 3, 4]
    for i in a:
        assert a[i].keys() == b[i].keys()
        for key in a[i]:
            assert np.array_equal(a[i][key], b[i][key]), (i, key)
    # a longer --steps continues the same run
    longer = collect_online("walker", out=tmp_path / "cut", **{**kw, "steps": 120})
    assert longer.kept == 5 and len(longer.written) == 1


class KeepModel(BaseCallback):
    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("agent, options", [("diayn", {"skill_dim": 4}),
                                            ("stable_baselines3:TD3",
                                             {"policy_kwargs": {"net_arch": [16]}})])
def test_incremental_checkpoints_restore_the_buffer_bit_for_bit(tmp_path, agent, options):
    # 50 slots for 100 steps: the buffer wraps; a checkpoint every episode (20 steps)
    opts = {**TINY, "buffer_size": 50, **options}
    if agent == "diayn":
        opts["hidden_dim"] = 16
    else:
        opts.pop("hidden_dim")
    keep = KeepModel()
    collect_online("walker", agent, 100, out=tmp_path / "d", max_episode_steps=20, seed=1,
                   checkpoint_every=20, agent_options=opts, progress=False, callback=keep)
    live, restored = keep.model.replay_buffer, restored_buffer(tmp_path / "d")
    assert (restored.pos, restored.full) == (live.pos, live.full) == (0, True)
    fields = replay.row_fields(live)
    assert "observations" in fields and fields == replay.row_fields(restored)
    for name in fields:
        assert getattr(restored, name).tobytes() == getattr(live, name).tobytes(), name
    pointer = read_checkpoint(tmp_path / "d/checkpoint")
    # Only the segments of the last 50 transitions are kept, and none repeats what the
    # episode files hold (observations are never written twice).
    assert [(s["start"], s["stop"]) for s in pointer["replay"]] == [(40, 60), (60, 80),
                                                                      (80, 100)]
    assert all({"observations", "next_observations", "dones"} <= set(s["derived"])
               for s in pointer["replay"])
    files = sorted(p.name for p in (tmp_path / "d/checkpoint/replay").iterdir())
    assert files == [s["file"] for s in pointer["replay"]]
    assert not list((tmp_path / "d/checkpoint").rglob("replay_buffer.pkl"))


def test_online_episode_layout_matches_collect(tmp_path):
    collect("walker", "random", 1, out=tmp_path / "random", max_episode_steps=20, workers=0,
            progress=False)
    collect_online("walker", "icm", 20, out=tmp_path / "icm", max_episode_steps=20,
                   agent_options=TINY, progress=False)
    ref, ep = episodes(tmp_path / "random")[0], episodes(tmp_path / "icm")[0]
    assert ref.keys() == ep.keys()
    assert {k: v.shape for k, v in ref.items()} == {k: v.shape for k, v in ep.items()}
    assert {k: v.dtype for k, v in ref.items()} == {k: v.dtype for k, v in ep.items()}
    assert np.all(ep["action"][0] == 0) and ep["reward"][0] == 0 and ep["discount"][0] == 1
    # 'reward' is the first task's (row 0 is the reset's 0)
    assert np.allclose(ep["reward"].ravel()[1:], ep["task_reward_stand"].ravel()[1:])
    assert np.abs(ep["action"]).max() <= 1
    # reset seeds are the non-learning collection's: same first state
    assert np.array_equal(ep["physics"][0], ref["physics"][0])


def test_cli_collect_steps_writes_manifest_with_settings(tmp_path):
    out = tmp_path / "rnd"
    args = ["collect", "--domain", "walker", "--agent", "rnd", "--steps", "40",
            "--max-episode-steps", "20", "--out", str(out), "--no-progress",
            "--agent-options", json.dumps({**TINY, "rnd_rep_dim": 8})]
    assert main(args) == 0
    assert len(episodes(out)) == 2
    manifest = json.loads((out / "collect.json").read_text())
    assert manifest["agent"] == "rnd" and manifest["mode"] == "online"
    settings = manifest["agent_settings"]
    assert settings["rnd_rep_dim"] == 8 and settings["rnd_scale"] == 1.0
    assert settings["n_step"] == 3 and settings["tau"] == 0.01 and settings["hidden_dim"] == 32
    # resuming with other settings is an error, naming the difference
    bad = args[:-1] + [json.dumps({**TINY, "rnd_rep_dim": 16})]
    with pytest.raises(DatasetError, match="rnd_rep_dim"):
        collect_online("walker", "rnd", 40, out=out, max_episode_steps=20, progress=False,
                       agent_options={**TINY, "rnd_rep_dim": 16})
    assert main(bad) == 2


@pytest.mark.parametrize("args, message", [
    (["--agent", "rnd", "--episodes", "2"], "learns online: give --steps"),
    (["--agent", "random", "--steps", "20"], "does not learn: give --episodes"),
    (["--agent", "nope", "--steps", "20"], "Unknown agent 'nope'.*rnd"),
    (["--agent", "rnd", "--steps", "20", "--agent-options", '{"bogus": 1}'],
     "accepts .*rnd_rep_dim"),
])
def test_cli_errors(tmp_path, capsys, args, message):
    rc = main(["collect", "--domain", "walker", "--out", str(tmp_path / "d"), "--no-progress",
               *args])
    assert rc == 2
    assert pytest.importorskip("re").search(message, capsys.readouterr().err)


def test_without_an_online_collector_online_agents_name_srcp_sb3(tmp_path, capsys, monkeypatch):
    from srcp_gym.datasets import online

    monkeypatch.setattr(online, "entry_points", lambda group: [])
    online.online_collectors.cache_clear()
    try:
        for agent in ("rnd", "stable_baselines3:TD3"):
            rc = main(["collect", "--domain", "walker", "--agent", agent, "--steps", "20",
                       "--out", str(tmp_path / "d"), "--no-progress"])
            err = capsys.readouterr().err
            assert rc == 2 and err.count("\n") == 1 and "need the srcp_sb3 package" in err
        assert not (tmp_path / "d").exists()
    finally:
        online.online_collectors.cache_clear()


def test_srcp_gym_never_imports_srcp_sb3():
    import ast
    from pathlib import Path

    import srcp_gym

    for path in Path(srcp_gym.__file__).parent.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n.split(".")[0] == "srcp_sb3" for n in names), path


def test_sb3_algorithm_class_collects_reward_free(tmp_path):
    assert is_online_agent("stable_baselines3:TD3")
    assert not is_online_agent("srcp_gym.datasets.agents:RandomAgent")
    options = {"learning_starts": 10, "buffer_size": 100, "batch_size": 8, "device": "cpu",
               "policy_kwargs": {"net_arch": [16]}}
    report = collect_online("walker", "stable_baselines3:TD3", 40, out=tmp_path / "td3",
                            max_episode_steps=20, agent_options=options, progress=False)
    assert len(report.written) == 2
    manifest = json.loads((tmp_path / "td3/collect.json").read_text())
    assert manifest["agent_settings"] == json.loads(json.dumps(options))
    buffer = restored_buffer(tmp_path / "td3")
    assert buffer.pos == 40 and np.all(buffer.rewards == 0)  # it never saw a reward
    assert np.any(episodes(tmp_path / "td3")[0]["reward"] != 0)  # the dataset keeps them
