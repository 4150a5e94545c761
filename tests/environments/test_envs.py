"""The Gymnasium contract of every registered id, seeding, frame stacking and bad input."""

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import srcp_gym

ALL_IDS = srcp_gym.all_env_ids()


def test_ids_cover_every_domain_and_task():
    assert len(ALL_IDS) == 5 * 5 * 2
    for eid in ["SRCP/WalkerPixels-v0", "SRCP/CheetahRunBackwardPixels-v0",
                "SRCP/QuadrupedJumpStates-v0", "SRCP/JacoReachTopLeftPixels-v0",
                "SRCP/PointMassMazeReachBottomRightStates-v0"]:
        assert eid in ALL_IDS and eid in gym.registry


def test_the_spec_table_is_what_the_domains_and_dm_control_say():
    """Registration reads srcp_gym.domain_specs, the domain classes read the same rows, and
    jaco's control timestep is dm_control's manipulation constant."""
    from dm_control.manipulation.shared import constants

    from srcp_gym.domain_specs import SPECS

    assert list(srcp_gym.DOMAINS) == list(SPECS)
    for name, cls in srcp_gym.DOMAINS.items():
        assert (cls.tasks, cls.time_limit, cls.control_timestep) == tuple(SPECS[name])
        assert gym.spec(srcp_gym.env_id(name)).max_episode_steps == cls.steps_per_episode()
    assert SPECS["jaco"].control_timestep == constants.CONTROL_TIMESTEP


def test_import_registers_the_ids_without_dm_control():
    """`import srcp_gym` registers every id from the light table; dm_control loads (with its
    GL check) only when an env is made."""
    code = ("import os, sys; os.environ.pop('MUJOCO_GL', None); import gymnasium, srcp_gym; "
            "assert os.environ['MUJOCO_GL'] == 'egl'; "
            "assert not {'dm_control', 'mujoco'} & set(sys.modules), 'loaded dm_control'; "
            "assert all(i in gymnasium.registry for i in srcp_gym.all_env_ids()); "
            "gymnasium.make('SRCP/WalkerStates-v0').reset(seed=0); "
            "assert 'dm_control' in sys.modules")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_checkers_pass(env_id):
    env = gym.make(env_id, max_episode_steps=20).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # a checker warning is a failure here
        # dm_control state observations are unbounded, like shimmy's: that warning is expected.
        warnings.filterwarnings("ignore", message=".*(minimum|maximum) value is -?infinity")
        gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    if "Pixels" in env_id:
        assert env.observation_space == gym.spaces.Box(0, 255, (9, 64, 64), np.uint8)
    else:
        assert env.observation_space.dtype == np.float32 and len(env.observation_space.shape) == 1
    env.close()


def test_make_without_import():
    code = ("import gymnasium as gym; e = gym.make('srcp_gym:SRCP/CheetahRunStates-v0'); "
            "o, _ = e.reset(seed=0); print(e.unwrapped.task, o.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["run", "(17,)"]


def test_default_task_and_task_kwarg():
    assert gym.make("SRCP/WalkerPixels-v0").unwrapped.task == "stand"
    assert gym.make("SRCP/WalkerPixels-v0", task="flip").unwrapped.task == "flip"
    assert gym.make("SRCP/CheetahRunBackwardPixels-v0").unwrapped.task == "run_backward"


def test_render_quality_recorded_in_spec():
    assert gym.make("SRCP/WalkerPixels-v0").spec.kwargs["render_quality"] == "default"
    env = gym.make("SRCP/WalkerPixels-v0", render_quality="fast")
    assert env.spec.kwargs["render_quality"] == "fast"
    assert env.unwrapped.render_settings["render_quality"] == "fast"


def test_fast_look_differs_a_little():
    frames = []
    for quality in ("default", "fast"):
        env = srcp_gym.SRCPEnv("walker", render_quality=quality)
        obs, _ = env.reset(seed=0)
        frames.append(obs[-3:].astype(np.int16))
    diff = np.abs(frames[0] - frames[1]).mean()
    assert 0.5 < diff < 30  # docs/design.md §2: about 7/255 on average


@pytest.mark.parametrize("obs_type", ["pixels", "states"])
@pytest.mark.parametrize("domain", list(srcp_gym.DOMAINS))
def test_seeding_is_deterministic(domain, obs_type):
    def rollout(seed):
        env = srcp_gym.SRCPEnv(domain, obs_type=obs_type)
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rewards = []
        for _ in range(3):
            obs, r, *_ = env.step(env.action_space.sample())
            out.append(obs)
            rewards.append(r)
        return np.stack(out), rewards

    np.random.seed(0)
    a, ra = rollout(3)
    np.random.seed(12345)  # the global RNG must not matter
    b, rb = rollout(3)
    c, _ = rollout(4)
    np.testing.assert_array_equal(a, b)
    assert ra == rb
    assert not np.array_equal(a[0], c[0])


def test_frame_stack_order():
    env = srcp_gym.SRCPEnv("walker", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    first = env.render().transpose(2, 0, 1)
    for k in range(3):
        np.testing.assert_array_equal(obs[3 * k:3 * k + 3], first)  # reset repeats frame 1
    history = [first] * 3
    for _ in range(4):
        obs, *_ = env.step(env.action_space.sample())
        history.append(env.render().transpose(2, 0, 1))
        np.testing.assert_array_equal(obs, np.concatenate(history[-3:]))  # oldest first
    assert not np.array_equal(history[-1], history[-2])


def test_frame_options():
    env = srcp_gym.SRCPEnv("cheetah", frame_stack=2, image_size=32, camera_id=1)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6, 32, 32) and env.observation_space.shape == (6, 32, 32)


@pytest.mark.parametrize("domain, steps", [("walker", 1000), ("quadruped", 1000),
                                           ("cheetah", 1000), ("jaco", 250),
                                           ("point_mass_maze", 1000)])
def test_episode_length_and_truncation(domain, steps):
    env = srcp_gym.SRCPEnv(domain, obs_type="states")
    assert env.max_episode_steps == steps
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape, np.float32)
    for t in range(1, steps + 1):
        _, _, terminated, truncated, _ = env.step(zero)
        assert not terminated
        assert truncated == (t == steps)


def test_action_repeat_shortens_episode_and_sums_rewards():
    env = srcp_gym.SRCPEnv("cheetah", obs_type="states", action_repeat=2)
    ref = srcp_gym.SRCPEnv("cheetah", obs_type="states")
    assert env.max_episode_steps == 500
    env.reset(seed=1)
    ref.reset(seed=1)
    a = np.full(6, 0.3)
    _, r, *_ = env.step(a)
    r_ref = ref.step(a)[1] + ref.step(a)[1]
    assert r == pytest.approx(r_ref)


def test_physics_round_trip_reproduces_frame():
    env = srcp_gym.SRCPEnv("quadruped")
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, info = env.step(env.action_space.sample())
    frame = env.render_frame()
    state = info["physics"]
    np.testing.assert_array_equal(state, env.get_physics_state())
    env.reset(seed=1)
    assert not np.array_equal(env.render_frame(), frame)
    env.set_physics_state(state)
    np.testing.assert_array_equal(env.render_frame(), frame)
    with pytest.raises(ValueError, match="shape"):
        env.set_physics_state(state[:-1])


def test_info_carries_all_task_rewards_and_physics():
    env = gym.make("SRCP/QuadrupedPixels-v0")
    _, info = env.reset(seed=0)
    assert set(info["task_rewards"]) == {"stand", "walk", "run", "jump"}
    _, r, _, _, info = env.step(env.action_space.sample())
    assert r == info["task_rewards"]["stand"]
    assert info["physics"].shape == env.unwrapped.get_physics_state().shape


class TestBadInput:
    def test_unknown_domain(self):
        with pytest.raises(ValueError, match="valid domains are.*walker"):
            srcp_gym.SRCPEnv("humanoid")

    def test_unknown_task(self):
        with pytest.raises(ValueError, match="valid tasks are.*'stand', 'walk', 'run', 'flip'"):
            gym.make("SRCP/WalkerPixels-v0", task="dance")

    def test_unknown_obs_type_and_quality(self):
        with pytest.raises(ValueError, match="obs_type"):
            srcp_gym.SRCPEnv("walker", obs_type="rgb")
        with pytest.raises(ValueError, match="render_quality"):
            srcp_gym.SRCPEnv("walker", render_quality="ultra")

    def test_wrong_action_shape(self):
        env = srcp_gym.SRCPEnv("walker", obs_type="states")
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"shape \(6,\).*got \(5,\)"):
            env.step(np.zeros(5))
        with pytest.raises(ValueError, match="NaN"):
            env.step(np.full(6, np.nan))

    def test_out_of_range_actions_are_clipped(self):
        a, b = (srcp_gym.SRCPEnv("cheetah", obs_type="states") for _ in range(2))
        a.reset(seed=0)
        b.reset(seed=0)
        big = np.array([5, -3, 2, -9, 1.5, -1.2])
        np.testing.assert_array_equal(a.step(big)[0], b.step(np.clip(big, -1, 1))[0])
        np.testing.assert_array_equal(a.physics.data.ctrl, np.clip(big, -1, 1))


def test_mujoco_gl_defaults_to_egl_without_warnings():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = ("import warnings; warnings.simplefilter('error'); import os, srcp_gym; "
            "e = srcp_gym.SRCPEnv('walker'); e.reset(seed=0); print(os.environ['MUJOCO_GL'])")
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "egl"
    assert "Warning" not in out.stderr


def test_broken_backend_says_what_to_install():
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    code = "import srcp_gym; e = srcp_gym.SRCPEnv('walker'); e.reset(seed=0)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode == 0:
        pytest.skip("osmesa is installed on this machine")
    assert "apt-get install" in out.stderr and "MUJOCO_GL" in out.stderr


def test_async_vector_env():
    envs = gym.make_vec("SRCP/WalkerPixels-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "forkserver"})
    obs, info = envs.reset(seed=0)
    assert obs.shape == (2, 9, 64, 64)
    assert not np.array_equal(obs[0], obs[1])
    obs, r, term, trunc, info = envs.step(envs.action_space.sample())
    assert r.shape == (2,) and "task_rewards" in info
    envs.close()


def test_async_vector_env_forks_after_a_render():
    """The default start method, fork, after the parent rendered: each process builds its own
    GL context. LP_NUM_THREADS=2 gives Mesa's software rasteriser its threads even on one
    core: a child that rendered on its parent's display with them hung."""
    code = (
        "import numpy as np, gymnasium as gym, srcp_gym\n"
        "if __name__ == '__main__':\n"
        "    env = gym.make('SRCP/WalkerPixels-v0', render_quality='fast')\n"
        "    first, _ = env.reset(seed=0)\n"
        "    envs = gym.make_vec('SRCP/WalkerPixels-v0', num_envs=2, "
        "vectorization_mode='async', render_quality='fast')\n"
        "    obs, _ = envs.reset(seed=0)\n"
        "    for _ in range(3):\n"
        "        obs, *_ = envs.step(envs.action_space.sample())\n"
        "    envs.close()\n"
        "    again, _ = env.reset(seed=0)\n"
        "    print(obs.shape, np.array_equal(obs[0], obs[1]), np.array_equal(first, again))\n"
    )
    env = dict(os.environ, LP_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == ["(2,", "9,", "64,", "64)", "False", "True"], out.stdout


def test_sb3_subproc_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("SRCP/CheetahStates-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = venv.reset()
    assert obs.shape == (2, 17)
    obs, r, done, infos = venv.step(np.zeros((2, 6), np.float32))
    assert r.shape == (2,) and set(infos[0]["task_rewards"]) == {
        "walk", "walk_backward", "run", "run_backward"}
    venv.close()


# ----- goal states (point-mass maze goal reaching) -------------------------------------
MAZE_TARGETS = {"reach_top_left": (-0.15, 0.15), "reach_top_right": (0.15, 0.15),
                "reach_bottom_left": (-0.15, -0.15), "reach_bottom_right": (0.15, -0.15)}


@pytest.mark.parametrize("task", list(MAZE_TARGETS))
def test_maze_goal_observation_is_the_mass_at_rest_on_the_target(task):
    env = srcp_gym.SRCPEnv("point_mass_maze", task, obs_type="states")
    obs, _ = env.reset(seed=3)
    goal = env.goal_observation()
    np.testing.assert_allclose(goal[:2], MAZE_TARGETS[task], atol=1e-9)
    np.testing.assert_array_equal(goal[2:], 0.0)
    # The env is left where it was: the episode continues exactly as without the call.
    twin = srcp_gym.SRCPEnv("point_mass_maze", task, obs_type="states")
    twin.reset(seed=3)
    a = np.array([0.3, -0.7], np.float32)
    np.testing.assert_array_equal(env.step(a)[0], twin.step(a)[0])
    env.set_physics_state(env.domain.goal_state(task))
    info = env.step(np.zeros(2, np.float32))[4]
    assert info["goal_distance"][task] < 1e-3
    others = [d for t, d in info["goal_distance"].items() if t != task]
    assert min(others) > 0.29


def test_maze_pixel_goal_is_a_still_frame_stack_and_keeps_the_episode():
    env = srcp_gym.SRCPEnv("point_mass_maze", "reach_bottom_right", image_size=32,
                           render_quality="fast")
    obs, _ = env.reset(seed=0)
    obs1 = env.step(np.ones(2, np.float32))[0]
    goal = env.goal_observation()
    assert goal.shape == obs.shape == (9, 32, 32)
    np.testing.assert_array_equal(goal[:3], goal[6:])  # three copies of one frame
    assert not np.array_equal(goal[6:], obs1[6:])
    np.testing.assert_array_equal(env._observation(), obs1)  # frame stack untouched


def test_goal_states_exist_only_for_the_maze():
    env = srcp_gym.SRCPEnv("walker", "walk", obs_type="states")
    with pytest.raises(ValueError, match="point_mass_maze"):
        env.goal_observation()
    assert "goal_distance" not in env.reset(seed=0)[1]


def test_maze_looks_like_urlbs():
    """URLB's maze: inner walls of the translucent `site` material (the floor shows through,
    so where the two cross they are brighter than either alone) and outer walls as planes."""
    env = srcp_gym.SRCPEnv("point_mass_maze", "reach_top_left")
    env.reset(seed=0)
    frame = env.render_frame().astype(int)
    physics = env.unwrapped.physics
    model = physics.model
    kinds = physics.named.model.geom_type
    for wall in ("wall_left", "wall_right", "wall_top", "wall_bottom"):
        assert kinds[wall] == mujoco.mjtGeom.mjGEOM_PLANE
    for wall in ("maze_x", "maze_y"):
        assert kinds[wall] == mujoco.mjtGeom.mjGEOM_BOX
        assert model.mat_rgba[physics.named.model.geom_matid[wall]][3] < 1
    center, arm, floor = frame[32, 32], frame[32, 20], frame[20, 20]
    assert center.sum() > arm.sum() + 60 > floor.sum() + 60  # two layers over one over none
    assert abs(int(arm[2]) - int(arm[0])) > 10  # the blue floor tints the grey wall
    env.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"camera_id": 99}, "camera_id 99 does not exist"),
    ({"camera_id": "top"}, "no camera 'top'"),
    ({"image_size": 0}, "positive integer"),
    ({"image_size": -8}, "positive integer"),
    ({"image_size": 100000}, "between 1 and"),
    ({"max_episode_steps": 0}, "max_episode_steps must be a positive"),
    ({"max_episode_steps": -3}, "max_episode_steps must be a positive"),
])
def test_bad_camera_size_or_length_is_named_before_any_gl(kwargs, match, monkeypatch):
    import srcp_gym.rendering as rendering

    def no_gl(*a, **k):
        raise AssertionError("OpenGL was touched")

    monkeypatch.setattr(rendering.FrameRenderer, "bind", no_gl)
    with pytest.raises(ValueError, match=match):
        srcp_gym.SRCPEnv("walker", **kwargs)


def test_step_before_reset_is_an_error():
    env = srcp_gym.SRCPEnv("walker", obs_type="states")
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(env.action_space.sample())
    env.reset(seed=0)
    env.step(env.action_space.sample())


@pytest.mark.parametrize(("env_id", "steps"), [("SRCP/WalkerPixels-v0", 1000),
                                               ("SRCP/JacoReachTopLeftStates-v0", 250),
                                               ("SRCP/CheetahPixels-ColorHard-v0", 1000)])
def test_the_spec_carries_the_episode_length(env_id, steps):
    """Wrappers and SB3's evaluate_policy read the limit from the spec, as for Gymnasium's
    own envs; a shorter ``max_episode_steps`` given to make still wins."""
    assert gym.spec(env_id).max_episode_steps == steps
    env = gym.make(env_id, max_episode_steps=3)
    env.reset(seed=0)
    truncated = [env.step(env.action_space.sample())[3] for _ in range(3)]
    assert truncated == [False, False, True]
    env.close()
