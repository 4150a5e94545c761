"""DMC-GB distractions: pixels change, physics and rewards do not, and seeds fix them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import srcp_gym
from srcp_gym.distractions import _KNOWN_TEXTURES, VIDEOS_ENV_VAR, texture_data

ACTION = np.full(6, 0.3, np.float32)


def rollout(steps: int = 3, seed: int = 1, **kwargs):
    """Observations (steps+1, 9, 64, 64), rewards and final physics state of a fixed rollout."""
    env = gym.make("SRCP/WalkerPixels-v0", max_episode_steps=10, **kwargs)
    obs, info = env.reset(seed=seed)
    frames, rewards, states = [obs], [], [info["physics"]]
    for _ in range(steps):
        obs, reward, _, _, info = env.step(ACTION)
        frames.append(obs)
        rewards.append(reward)
        states.append(info["physics"])
    env.close()
    return np.stack(frames), rewards, np.stack(states)


@pytest.fixture(scope="module")
def clean():
    return rollout()


@pytest.fixture()
def videos(tmp_path):
    """A moving gradient (8 frames): frame t is a horizontal ramp shifted by t."""
    ramp = np.linspace(0, 255, 32)[None, None, :, None]
    frames = np.stack([np.roll(ramp, 4 * t, axis=2) * np.ones((1, 32, 32, 3))
                       for t in range(8)])[:, 0]
    np.save(tmp_path / "gradient.npy", frames.astype(np.uint8))
    return tmp_path


def test_regenerated_textures_match_the_model():
    """The colour code regenerates MuJoCo's own builtin textures (to rounding)."""
    model = srcp_gym.make_domain("walker").physics.model
    for i in range(model.ntex):
        key = (int(model.tex_type[i]), int(model.tex_width[i]), int(model.tex_height[i]))
        spec = _KNOWN_TEXTURES.get(key) or _KNOWN_TEXTURES[(*key, model.id2name(i, "texture"))]
        data = texture_data(spec, spec.rgb1, spec.rgb2, spec.markrgb)
        adr = int(model.tex_adr[i])
        assert np.abs(model.tex_data[adr:adr + data.size].astype(int) - data).max() <= 1


def test_colors_change_pixels_not_physics(clean):
    obs0, rewards0, states0 = clean
    obs, rewards, states = rollout(distraction="color_hard")
    assert rewards == rewards0
    np.testing.assert_array_equal(states, states0)
    assert np.abs(obs.astype(int) - obs0).mean() > 5


def test_same_seed_same_frames_other_seed_other_colors():
    first, _, _ = rollout(steps=1, seed=3, distraction="color_easy")
    again, _, _ = rollout(steps=1, seed=3, distraction="color_easy")
    other, _, _ = rollout(steps=1, seed=4, distraction="color_easy")
    np.testing.assert_array_equal(first, again)
    # The walker starts elsewhere too; the sky's corner (no body there) shows the colour alone.
    assert not np.array_equal(first[0, :3, :4, :4], other[0, :3, :4, :4])


def test_hard_colors_stray_further_than_easy():
    """DMC-GB's hard tables are about twice as spread as the easy ones."""
    env = gym.make("SRCP/WalkerPixels-v0", max_episode_steps=10).unwrapped
    clean_frame = env.reset(seed=0)[0][:3].astype(int)
    gaps = {}
    for mode in ("color_easy", "color_hard"):
        env = gym.make(f"SRCP/WalkerPixels-{srcp_gym.registration.camel(mode)}-v0").unwrapped
        gaps[mode] = np.mean([np.abs(env.reset(seed=0 if k == 0 else None)[0][:3] - clean_frame)
                              .mean() for k in range(6)])
        env.close()
    assert gaps["color_hard"] > gaps["color_easy"]


def test_video_replaces_background_and_advances(clean, videos):
    obs0, rewards0, states0 = clean
    obs, rewards, states = rollout(distraction="video_easy", distraction_videos=str(videos))
    assert rewards == rewards0
    np.testing.assert_array_equal(states, states0)
    newest = obs[:, 6:]  # the newest frame of each stack
    assert not np.array_equal(newest[1], newest[2])  # the video moved between steps
    top_left = newest[:, :, 0, 0]  # sky pixel: the video's own pixel
    assert top_left[0, 0] == 0 and top_left[1, 0] != top_left[0, 0]


def test_video_hard_also_covers_the_floor(videos):
    easy, _, _ = rollout(steps=0, distraction="video_easy", distraction_videos=str(videos))
    hard, _, _ = rollout(steps=0, distraction="video_hard", distraction_videos=str(videos))
    bottom = slice(58, 64)  # the floor fills the bottom rows of the walker camera
    assert not np.array_equal(easy[0, :3, bottom], hard[0, :3, bottom])
    np.testing.assert_array_equal(easy[0, :3, :4], hard[0, :3, :4])  # the sky is the same


def test_video_from_env_var(monkeypatch, videos):
    monkeypatch.setenv(VIDEOS_ENV_VAR, str(videos))
    env = gym.make("SRCP/WalkerPixels-VideoHard-v0")
    assert env.unwrapped.distraction == "video_hard"
    env.close()


def test_missing_videos_and_unknown_name_are_clear(monkeypatch):
    monkeypatch.delenv(VIDEOS_ENV_VAR, raising=False)
    with pytest.raises(ValueError, match=r"distraction_videos=DIR.*\$SRCP_VIDEOS"):
        gym.make("SRCP/WalkerPixels-VideoEasy-v0")
    with pytest.raises(ValueError, match="color_easy.*video_hard"):
        gym.make("SRCP/WalkerPixels-v0", distraction="colour_hard")


def test_ids_exist_for_every_domain():
    for domain in srcp_gym.DOMAINS:
        for name in srcp_gym.DISTRACTIONS:
            assert srcp_gym.distraction_env_id(domain, name) in gym.registry
    assert gym.spec("SRCP/WalkerPixels-ColorHard-v0").kwargs["distraction"] == "color_hard"


def test_eval_under_distraction_gets_its_own_file_and_table(tmp_path):
    """`srcp eval --distraction` on a tiny pixel run, beside its clean evaluation."""
    import json

    from srcp_sb3 import cli

    assert cli.DISTRACTIONS == srcp_gym.DISTRACTIONS
    data, run = tmp_path / "data", tmp_path / "run"
    assert cli.main(["collect", "--domain", "walker", "--episodes", "2", "--max-episode-steps",
                     "20", "--out", str(data), "--workers", "0", "--no-progress"]) == 0
    tiny = {"repr_dim": 16, "encoder_hidden_dim": 16, "icm_hidden_dim": 16, "sf_hidden_dim": 16,
            "sf_embed_dim": 16, "phi_hidden_dim": 16, "backward_hidden_dim": 16,
            "actor_hidden_dim": 16, "actor_embed_dim": 16, "t_dim": 8}
    assert cli.main(["pretrain", "--domain", "walker", "--dataset", str(data), "--obs-type",
                     "pixels", "--steps", "1", "--batch-size", "4", "--policy-kwargs",
                     json.dumps(tiny), "--hyperparameters", json.dumps({"z_dim": 4}),
                     "--out", str(run), "--verbose", "0", "--no-progress"]) == 0
    base = ["eval", "--run", str(run), "--tasks", "stand", "--episodes", "1", "--rounds", "1",
            "--inference-transitions", "20", "--max-episode-steps", "10", "--no-progress"]
    assert cli.main(base) == 0
    assert cli.main([*base, "--distraction", "color_hard"]) == 0
    files = sorted((run / "eval").glob("*.json"))
    assert len(files) == 2 and any("distraction-color_hard" in f.name for f in files)
    metas = {json.loads(f.read_text())["meta"].get("distraction") for f in files}
    assert metas == {None, "color_hard"}
    assert cli.main(["report", str(run), "--out", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Returns under distraction color_hard" in text


def test_an_unreadable_video_is_named_before_any_work(videos, tmp_path):
    """A text file named clip.mp4 used to give a 73-line ffmpeg traceback after skill
    inference; now it is one line naming the file, before anything runs."""
    from srcp_gym.distractions import check_videos

    assert [p.name for p in check_videos(videos)] == ["gradient.npy"]
    (videos / "clip.mp4").write_text("not a video")
    with pytest.raises(ValueError, match=r"clip\.mp4 cannot be read as a video .*remove or "
                       r"replace it") as err:
        check_videos(videos)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="clip.mp4 cannot be read"):  # at construction
        gym.make("SRCP/WalkerPixels-VideoEasy-v0", distraction_videos=str(videos),
                 image_size=32)


def test_a_long_reason_for_an_unreadable_video_is_cut_at_a_word(tmp_path, monkeypatch):
    """A reader's long message was cut at 120 characters, mid-word ("…probably inter")."""
    from srcp_gym.distractions import _read_frames

    long = ("the file could not be decoded because its header is damaged or it was written "
            "by a codec this build does not know, probably interrupted while saving")
    assert len(long) > 120

    def fail(*args, **kwargs):
        raise ValueError(long)

    monkeypatch.setattr(np, "load", fail)
    with pytest.raises(ValueError) as err:
        _read_frames(tmp_path / "clip.npy")
    reason = str(err.value).split("(ValueError: ", 1)[1].rsplit("): remove", 1)[0]
    kept = reason.removesuffix(" …")
    assert reason.endswith(" …") and len(kept) <= 120
    assert long.startswith(kept + " ")  # whole words only
