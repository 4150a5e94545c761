"""Task rewards at physics states built by hand, against docs/design.md §2 and dm_control."""

import numpy as np
import pytest
from dm_control.suite import cheetah as suite_cheetah
from dm_control.suite import quadruped as suite_quadruped
from dm_control.suite import walker as suite_walker

import srcp_gym
from srcp_gym.domains import make_domain


def linear_tol(x, lower, margin, value_at_margin):
    """tolerance(x, (lower, inf), margin, value_at_margin, 'linear'), written out by hand."""
    if x >= lower:
        return 1.0
    scaled = (lower - x) / margin * (1 - value_at_margin)
    return 1.0 - scaled if scaled < 1 else 0.0


def set_state(domain, qpos=None, qvel=None):
    p = domain.physics
    with p.reset_context():
        p.data.qpos[:] = 0 if qpos is None else qpos
        p.data.qvel[:] = 0 if qvel is None else qvel


def walker_qvel(domain, **named):
    qvel = np.zeros(domain.physics.model.nv)
    for joint, value in named.items():
        qvel[domain.physics.model.joint(joint).dofadr[0]] = value
    return qvel


class TestWalker:
    def test_standing_still(self):
        d = make_domain("walker")
        set_state(d)
        r = d.task_rewards()
        assert r["stand"] == pytest.approx(1.0)
        # v_x = 0 is a full margin below 1 m/s: move term 0, reward 1/6.
        assert r["walk"] == pytest.approx(1 / 6)
        assert r["run"] == pytest.approx(1 / 6)
        assert r["flip"] == pytest.approx(1 / 6)

    def test_moving_at_2_m_per_s(self):
        d = make_domain("walker")
        set_state(d, qvel=walker_qvel(d, rootx=2.0))
        r = d.task_rewards()
        assert d.physics.horizontal_velocity() == pytest.approx(2.0)
        assert r["walk"] == pytest.approx(1.0)
        # run: (8 - 2) / 4 * 0.5 = 0.75 below -> move 0.25 -> (5 * 0.25 + 1) / 6
        assert r["run"] == pytest.approx((5 * 0.25 + 1) / 6)

    @pytest.mark.parametrize("spin", [3.0, 40.0])
    def test_flipping(self, spin):
        d = make_domain("walker")
        set_state(d, qvel=walker_qvel(d, rooty=spin))
        angmom = d.physics.named.data.subtree_angmom["torso"][1]
        assert angmom != 0
        expected = (5 * linear_tol(angmom, 5, 5, 0) + 1) / 6
        assert d.task_rewards()["flip"] == pytest.approx(expected)
        if spin == 40.0:
            assert d.task_rewards()["flip"] == pytest.approx(1.0)

    def test_matches_suite_for_random_states(self):
        d = make_domain("walker")
        rng = np.random.RandomState(0)
        suite_tasks = {t: suite_walker.PlanarWalker(s) for t, s in [("stand", 0), ("walk", 1),
                                                                   ("run", 8)]}
        for _ in range(5):
            set_state(d, qpos=rng.uniform(-1, 1, 9), qvel=rng.normal(0, 3, 9))
            r = d.task_rewards()
            for task, suite_task in suite_tasks.items():
                assert r[task] == pytest.approx(suite_task.get_reward(d.physics))


class TestCheetah:
    @pytest.mark.parametrize(
        "vx, expected",
        [
            (2.0, {"walk": 1.0, "run": 0.2, "walk_backward": 0.0, "run_backward": 0.0}),
            (-10.0, {"walk": 0.0, "run": 0.0, "walk_backward": 1.0, "run_backward": 1.0}),
            (1.0, {"walk": 0.5, "run": 0.1, "walk_backward": 0.0, "run_backward": 0.0}),
        ],
    )
    def test_speeds(self, vx, expected):
        d = make_domain("cheetah")
        qvel = np.zeros(d.physics.model.nv)
        qvel[0] = vx
        set_state(d, qvel=qvel)
        r = d.task_rewards()
        for task, value in expected.items():
            assert r[task] == pytest.approx(value), task

    def test_run_matches_suite_and_ground_is_longer(self):
        d = make_domain("cheetah")
        assert d.physics.named.model.geom_size["ground"][0] == 200
        suite_task = suite_cheetah.Cheetah()
        rng = np.random.RandomState(1)
        for _ in range(5):
            set_state(d, qpos=rng.uniform(-0.5, 0.5, 9), qvel=rng.normal(0, 8, 9))
            assert d.task_rewards()["run"] == pytest.approx(suite_task.get_reward(d.physics))


class TestQuadruped:
    def _set(self, d, quat=(1, 0, 0, 0), z=0.6, vx=0.0):
        qpos = np.zeros(d.physics.model.nq)
        qpos[2], qpos[3:7] = z, quat
        qvel = np.zeros(d.physics.model.nv)
        qvel[0] = vx
        set_state(d, qpos, qvel)

    def test_upright_and_upside_down(self):
        d = make_domain("quadruped")
        self._set(d)
        assert d.task_rewards()["stand"] == pytest.approx(1.0)
        self._set(d, quat=(0, 1, 0, 0))
        assert d.task_rewards()["stand"] == pytest.approx(0.0)
        self._set(d, quat=(np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0))  # on its side: zz = 0
        assert d.task_rewards()["stand"] == pytest.approx(0.5)

    def test_walk_run_and_jump(self):
        d = make_domain("quadruped", "walk")
        self._set(d, vx=0.5, z=2.0)
        r = d.task_rewards()
        assert r["walk"] == pytest.approx(1.0)
        assert r["run"] == pytest.approx(linear_tol(0.5, 5, 5, 0.5))
        assert d.physics.named.data.sensordata["center_of_mass"][2] > 1.0
        assert r["jump"] == pytest.approx(1.0)
        self._set(d, z=0.5)
        com = d.physics.named.data.sensordata["center_of_mass"][2]
        assert d.task_rewards()["jump"] == pytest.approx(linear_tol(com, 1.0, 1.0, 0.5))

    def test_walk_run_match_suite(self):
        for task, speed in [("walk", 0.5), ("run", 5.0)]:
            d = make_domain("quadruped", task)
            suite_task = suite_quadruped.Move(speed)
            rng = np.random.RandomState(2)
            for _ in range(3):
                quat = rng.normal(size=4)
                self._set(d, quat=quat / np.linalg.norm(quat), vx=rng.normal(0, 3))
                assert d.task_rewards()[task] == pytest.approx(suite_task.get_reward(d.physics))

    def test_floor_sizes(self):
        sizes = {t: make_domain("quadruped", t).physics.named.model.geom_size["floor"][0]
                 for t in ("stand", "walk", "run", "jump")}
        assert sizes == {"stand": 10, "walk": 10, "run": 100, "jump": 10}


class TestJaco:
    def test_tcp_at_each_target(self):
        from srcp_gym.domains.jaco import TARGETS

        d = make_domain("jaco")
        d.reset(np.random.RandomState(0))
        p = d.physics
        task = d._task
        for name, xyz in TARGETS.items():
            # Hover 2 cm above the corner: within the 5 cm radius, so the reward is exactly 1.
            goal = np.asarray(xyz) + [0, 0, 0.02]
            task.arm.set_site_to_xpos(p, np.random.RandomState(0), task.tcp, goal)
            p.forward()
            r = d.task_rewards()
            assert np.linalg.norm(p.bind(task.tcp).xpos - goal) < 0.01
            assert r[name] == pytest.approx(1.0), name
            # The other corners are 18 cm away: the gaussian tail is far below 0.1.
            assert all(v < 0.01 for t, v in r.items() if t != name)

    def test_matches_dm_control_reach(self):
        for task_name in ("reach_top_left", "reach_bottom_right"):
            d = make_domain("jaco", task_name)
            for seed in range(3):
                d.reset(np.random.RandomState(seed))
                expected = d._task.get_reward(d.physics)  # dm_control's own Reach reward
                assert d.task_rewards()[task_name] == pytest.approx(expected)


class TestPointMassMaze:
    def _put(self, d, x, y, ctrl=(0.0, 0.0)):
        set_state(d, qpos=[x, y])
        d.physics.data.ctrl[:] = ctrl

    def test_at_target_no_control(self):
        d = make_domain("point_mass_maze")
        self._put(d, -0.15, 0.15)
        r = d.task_rewards()
        assert r["reach_top_left"] == pytest.approx(1.0)
        assert r["reach_top_right"] == pytest.approx(0.0, abs=1e-6)

    def test_control_penalty(self):
        d = make_domain("point_mass_maze")
        self._put(d, 0.15, -0.15, ctrl=(1.0, 1.0))
        assert d.task_rewards()["reach_bottom_right"] == pytest.approx(4 / 5)
        self._put(d, 0.15, -0.15, ctrl=(1.0, 0.0))
        assert d.task_rewards()["reach_bottom_right"] == pytest.approx((0.5 + 4) / 5)

    def test_start_distribution(self):
        env = srcp_gym.SRCPEnv("point_mass_maze", obs_type="states")
        for seed in range(10):
            obs, _ = env.reset(seed=seed)
            assert -0.29 <= obs[0] <= -0.15 and 0.15 <= obs[1] <= 0.29


@pytest.mark.parametrize("domain", list(srcp_gym.DOMAINS))
def test_task_rewards_agree_with_single_task_envs(domain):
    """info['task_rewards'][t] is what the env of task t alone returns, step for step."""
    tasks = srcp_gym.DOMAINS[domain].tasks
    envs = {t: srcp_gym.SRCPEnv(domain, t, obs_type="states") for t in tasks}
    multi = envs[tasks[0]]
    rng = np.random.default_rng(0)
    for env in envs.values():
        env.reset(seed=7)
    for _ in range(15):
        action = rng.uniform(-1, 1, multi.action_space.shape)
        steps = {t: env.step(action) for t, env in envs.items()}
        for t in tasks:
            assert steps[t][1] == pytest.approx(steps[tasks[0]][4]["task_rewards"][t])
