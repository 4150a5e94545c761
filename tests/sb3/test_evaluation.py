"""Zero-shot evaluation protocol, result files, the table and the report."""

import json

import numpy as np
import pytest

import srcp_gym
from srcp_sb3.evaluation import (
    ZeroShotResult,
    ZeroShotTaskEvalCallback,
    aggregate,
    check_render_match,
    evaluate_goal_reaching,
    evaluate_zero_shot,
    to_csv,
    to_markdown,
)
from srcp_sb3.report import write_report


class CountingDataset:
    """Stands in for OfflineDataset: records how many transitions each inference drew."""

    render_settings = None

    def __init__(self):
        self.drawn = []

    def sample_labelled(self, n, task, rng):
        self.drawn.append(n)
        return {"obs": np.zeros((n, 4), np.float32), "next_obs": rng.normal(size=(n, 4)),
                "action": np.zeros((n, 2), np.float32), "reward": rng.random(n)}


class ConstantPolicy:
    """Acts with a fixed action per skill sign; enough to check the plumbing."""

    z_dim = 3

    def __init__(self, action_dim=2):
        self.action_dim = action_dim
        self.inferred_with = []
        self.z = None

    def infer_skill(self, rewards, obs):
        self.inferred_with.append(len(rewards))
        return np.array([1.0, 0.0, 0.0])

    def set_skill(self, z):
        self.z = np.asarray(z)
        return self

    def predict(self, obs, deterministic=False):
        return np.full((len(obs), self.action_dim), 0.5, np.float32), None


def make_maze(task):
    return srcp_gym.SRCPEnv("point_mass_maze", task, obs_type="states", max_episode_steps=15)


def test_protocol_uses_exactly_n_transitions_and_runs_all_episodes():
    data, model = CountingDataset(), ConstantPolicy()
    tasks = ["reach_top_left", "reach_bottom_right"]
    result = evaluate_zero_shot(model, data, make_maze, tasks, n_episodes=3, n_inference=123,
                                progress_bar=False)
    assert data.drawn == [123, 123] and model.inferred_with == [123, 123]
    assert set(result.returns) == set(tasks)
    assert all(len(v) == 3 for v in result.returns.values())
    assert model.z.shape == (3,)


def test_episode_return_is_the_envs_sum_of_rewards():
    def make_walker(task):
        return srcp_gym.SRCPEnv("walker", task, obs_type="states", max_episode_steps=15)

    result = evaluate_zero_shot(ConstantPolicy(6), CountingDataset(), make_walker, ["stand"],
                                n_episodes=1, n_inference=5, seed=4, progress_bar=False)
    env = make_walker("stand")
    env.reset(seed=4)
    total = sum(env.step(np.full(6, 0.5))[1] for _ in range(15))
    assert total > 0
    assert result.returns["stand"][0] == pytest.approx(total)


def test_parallel_envs_give_all_episodes():
    result = evaluate_zero_shot(ConstantPolicy(), CountingDataset(), make_maze,
                                ["reach_top_left"], n_episodes=3, n_inference=10, n_envs=2,
                                progress_bar=False)
    assert len(result.returns["reach_top_left"]) == 3


def test_render_look_mismatch_is_an_error():
    class PixelData:
        render_settings = {"domain": "walker", "image_size": 64, "camera_id": 0,
                           "render_quality": "fast"}

    env = srcp_gym.SRCPEnv("walker", render_quality="default")
    with pytest.raises(ValueError, match="render_quality.*'fast'"):
        check_render_match(PixelData(), env)
    check_render_match(PixelData(), srcp_gym.SRCPEnv("walker", render_quality="fast"))


def _result(method, seed, walk, stand):
    return ZeroShotResult(method=method, domain="walker", dataset="rnd", seed=seed,
                          obs_type="pixels", n_inference=10,
                          returns={"walk": walk, "stand": stand})


def test_table_mean_std_over_seeds_and_domain_average(tmp_path):
    results = [_result("srcp", 0, [100, 300], [500]), _result("srcp", 1, [400], [700]),
               _result("hilp", 0, [50], [60])]
    table = aggregate(results)
    assert table["srcp"][("walker", "walk")] == [200, 400]
    md = to_markdown(table)
    assert "| domain | task | hilp | srcp |" in md
    assert "| walker | walk | 50.0 | 300.0 ± 100.0 |" in md  # one seed: no ±
    assert "| walker | **average** | **55.0** | **450.0** |" in md
    assert "walker,walk,50.0,300.0 ± 100.0" in to_csv(table)


def test_result_round_trip_and_report(tmp_path):
    run = tmp_path / "run"
    (run / "eval").mkdir(parents=True)
    r = _result("srcp", 0, [10.0, 20.0], [30.0])
    r.save(run / "eval" / r.filename)
    assert ZeroShotResult.load(run / "eval" / r.filename) == r
    (run / "progress.csv").write_text(
        "time/total_timesteps,train/sf_loss,train/actor_loss\n1,3.0,1.0\n2,2.0,0.5\n")
    report = write_report([run], tmp_path / "report")
    text = report.read_text()
    assert "| walker | walk | 15.0 |" in text
    for png in ("returns.png", "learning_curves.png"):
        assert f"]({png})" in text
        assert (tmp_path / "report" / png).read_bytes()[:4] == b"\x89PNG"


def test_report_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="neither a run folder"):
        write_report([tmp_path / "missing"], tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="srcp eval"):
        write_report([tmp_path / "empty"], tmp_path / "out")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"x": 1}))
    with pytest.raises(ValueError, match="not a zero-shot result"):
        ZeroShotResult.load(bad)


# ----- goal reaching ---------------------------------------------------------------------
class GoalSeeker:
    """z = goal − obs on maze states; acts as a PD controller on z (gain 0: stands still)."""

    z_dim = 4

    def __init__(self, gain=20.0):
        self.gain, self.calls, self.z = gain, 0, None

    def skill_for_goal(self, goal_obs, obs):
        self.calls += 1
        assert np.asarray(goal_obs).shape == np.asarray(obs).shape
        return np.asarray(goal_obs) - np.asarray(obs)

    def set_skill(self, z, n_envs=None):
        assert np.asarray(z).shape == (n_envs, 4)
        self.z = np.asarray(z)
        return self

    def predict(self, obs, deterministic=False):
        action = self.gain * self.z[:, :2] + 2.0 * self.z[:, 2:]
        return np.clip(action, -1, 1).astype(np.float32), None


def make_maze_100(task):
    return srcp_gym.SRCPEnv("point_mass_maze", task, obs_type="states", max_episode_steps=100)


@pytest.mark.parametrize("n_envs", [1, 2])
def test_goal_reaching_conditions_on_the_goal_every_step_and_scores_success(n_envs):
    seeker = GoalSeeker()
    result = evaluate_goal_reaching(seeker, make_maze_100, ["reach_top_left"], n_episodes=3,
                                    n_envs=n_envs, goal_source="target", progress_bar=False)
    assert result.protocol == "goal" and "_goal_" in result.filename
    assert result.success == {"reach_top_left": [1.0, 1.0, 1.0]}
    assert all(r > 10 for r in result.returns["reach_top_left"])
    if n_envs == 1:
        assert seeker.calls == 3 * 100  # a new skill from the current observation each step
    still = evaluate_goal_reaching(GoalSeeker(gain=0.0), make_maze_100, ["reach_top_left"],
                                   n_episodes=3, goal_source="target", progress_bar=False)
    assert still.success == {"reach_top_left": [0.0, 0.0, 0.0]}
    assert min(still.meta["min_goal_distance"]["reach_top_left"]) > 0.015


def test_goal_reaching_needs_a_domain_with_goals():
    def make_walker(task):
        return srcp_gym.SRCPEnv("walker", task, obs_type="states", max_episode_steps=5)

    with pytest.raises(ValueError, match="point_mass_maze"):
        evaluate_goal_reaching(GoalSeeker(), make_walker, ["walk"], n_episodes=1,
                               goal_source="target", progress_bar=False)


def test_goal_rows_and_success_table_are_kept_apart():
    reward = ZeroShotResult(method="srcp", domain="point_mass_maze", dataset="d", seed=0,
                            obs_type="states", n_inference=10, returns={"reach_top_left": [10]})
    goal = ZeroShotResult(method="srcp", domain="point_mass_maze", dataset="d", seed=0,
                          obs_type="states", n_inference=0, protocol="goal",
                          returns={"reach_top_left": [30]}, success={"reach_top_left": [1, 0]})
    md = to_markdown(aggregate([reward, goal]))
    assert "| point_mass_maze | reach_top_left | 10.0 |" in md
    assert "| point_mass_maze | reach_top_left (goal) | 30.0 |" in md
    assert "| point_mass_maze | **average** | **10.0** |" in md
    assert "| point_mass_maze | **average (goal)** | **30.0** |" in md
    assert aggregate([reward, goal], metric="success") == {
        "srcp": {("point_mass_maze", "reach_top_left (goal)"): [50.0]}}


# ----- with a real model ----------------------------------------------------------------
WALKER_TASKS = ["stand", "walk", "run", "flip"]


@pytest.fixture(scope="module")
def walker_model():
    """A tiny SRCP bound to its own (single) env, on walker states: dense rewards."""
    import gymnasium as gym
    from fakes import TINY_ALGO, TINY_POLICY, DatasetWrapper, FakeDataset

    from srcp_sb3 import SRCP

    data = FakeDataset("SRCP/WalkerStates-v0", n_episodes=2, episode_len=40, seed=0)
    env = DatasetWrapper(gym.make("SRCP/WalkerStates-v0", max_episode_steps=40), data)
    model = SRCP("MlpPolicy", env, seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    return model, data


def make_walker(task):
    return srcp_gym.SRCPEnv("walker", task, obs_type="states", max_episode_steps=12)


def test_parallel_evaluation_of_a_model_with_its_own_env(walker_model):
    model, data = walker_model
    result = evaluate_zero_shot(model, data, make_walker, ["walk"], n_episodes=3,
                                n_inference=60, n_envs=2, progress_bar=False)
    assert len(result.returns["walk"]) == 3 and result.method == "srcp"
    assert model.n_envs == 1  # evaluating in 2 envs did not need the model's env to change


# ----- the evaluation callback -----------------------------------------------------------
def test_eval_callback_logs_every_task_during_learn(walker_model, tmp_path):
    from stable_baselines3.common.logger import configure

    from srcp_sb3.report import read_progress

    model, data = walker_model
    model.set_logger(configure(str(tmp_path), ["csv"]))
    start = model.num_timesteps
    cb = ZeroShotTaskEvalCallback(data, make_walker, WALKER_TASKS, eval_freq=2, n_episodes=2,
                                  n_inference=50, log_path=tmp_path / "ev.npz")
    model.learn(4, callback=cb, log_interval=0, reset_num_timesteps=False)
    assert [t for t, _ in cb.evaluations] == [start + 2, start + 4]
    for _, res in cb.evaluations:
        assert set(res) == {*WALKER_TASKS, "mean_return"}
        assert res["mean_return"] == pytest.approx(np.mean([res[t] for t in WALKER_TASKS]))
    saved = np.load(tmp_path / "ev.npz")
    assert saved["results"].shape == (2, 4, 2)  # evaluations × tasks × episodes
    np.testing.assert_array_equal(saved["timesteps"], [start + 2, start + 4])
    log = read_progress(tmp_path)
    np.testing.assert_array_equal(log["time/total_timesteps"], [start + 2, start + 4])
    np.testing.assert_allclose(log["eval/walk"], [r["walk"] for _, r in cb.evaluations])


def test_learning_curves_colour_runs_by_method(tmp_path):
    from srcp_sb3.report import _run_group, learning_curves

    runs = []
    for name, method in (("a_s0", "hilp"), ("a_s1", "hilp"), ("b", None)):
        run = tmp_path / name
        run.mkdir()
        if method:
            (run / "config.json").write_text(json.dumps({"method": method}))
        (run / "progress.csv").write_text("time/total_timesteps,train/sf_loss\n1,2.0\n2,1.0\n")
        runs.append(run)
    assert [_run_group(r) for r in runs] == ["hilp", "hilp", "b"]
    png = learning_curves(runs, tmp_path / "curves.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_eval_callback_log_survives_a_resume(walker_model, tmp_path):
    model, data = walker_model
    log = tmp_path / "ev.npz"

    def callback():
        return ZeroShotTaskEvalCallback(data, make_walker, ["walk"], eval_freq=1, n_episodes=1,
                                        n_inference=50, log_path=log)

    start = model.num_timesteps
    model.learn(2, callback=callback(), log_interval=0, reset_num_timesteps=False)
    model.learn(1, callback=callback(), log_interval=0, reset_num_timesteps=False)
    np.testing.assert_array_equal(np.load(log)["timesteps"], [start + 1, start + 2, start + 3])
    other = ZeroShotTaskEvalCallback(data, make_walker, ["stand"], eval_freq=1, log_path=log)
    with pytest.raises(ValueError, match="another log_path"):
        model.learn(1, callback=other, log_interval=0, reset_num_timesteps=False)


# ----- what reaches where: per-task data, skills and seeds --------------------------------
class TaskRewards(CountingDataset):
    """Rewards near 10·k for the k-th task: the skill inferred from them shows the task."""

    tasks = ("reach_top_left", "reach_top_right", "reach_bottom_left")

    def sample_labelled(self, n, task, rng):
        batch = super().sample_labelled(n, task, rng)
        batch["reward"] = batch["reward"] + 10.0 * self.tasks.index(task)
        return batch


class Echo:
    """infer_skill echoes its inputs; set_skill and predict record what they were given."""

    eval_deterministic = True

    def __init__(self):
        self.set_calls, self.modes = [], set()

    def infer_skill(self, rewards, obs):
        return np.array([float(np.mean(rewards)), float(len(rewards)), float(len(obs))])

    def set_skill(self, z, n_envs=None):
        self.set_calls.append(np.asarray(z).copy())
        return self

    def predict(self, obs, deterministic=False):
        self.modes.add(deterministic)
        return np.zeros((len(obs), 2), np.float32), None


def test_each_task_gets_its_own_data_skill_and_seed():
    import gymnasium as gym

    resets = []

    class Seeds(gym.Wrapper):
        def reset(self, *, seed=None, options=None):
            if seed is not None:
                resets.append((self.env.unwrapped.task, seed))
            return self.env.reset(seed=seed, options=options)

    data, echo = TaskRewards(), Echo()
    tasks = list(data.tasks)
    result = evaluate_zero_shot(echo, data, lambda t: Seeds(make_maze(t)), tasks, seed=7,
                                n_episodes=1, n_inference=40, progress_bar=False)
    for k, task in enumerate(tasks):
        mean, n, n_obs = result.meta["skills"][task]
        assert 10 * k < mean < 10 * k + 1 and n == n_obs == 40
        np.testing.assert_array_equal(echo.set_calls[k], result.meta["skills"][task])
    assert resets == [(t, 7 + 1000 * k) for k, t in enumerate(tasks)]
    assert echo.modes == {True} and result.deterministic is True


@pytest.mark.parametrize("n_seeds", [1, 3])
def test_the_report_shows_spread_and_intervals_only_with_more_than_one_seed(tmp_path, n_seeds):
    """The demo's report used to print ± 0.0, a "mean ± std over seeds" chart and rliable
    intervals like 0.005 (0.005–0.005) for one seed, the scores note twice, and "2 evaluation
    run(s)" for one run evaluated twice; and its distraction table looked identical to the
    clean one without saying how far apart they were."""
    run = tmp_path / "run"
    (run / "eval").mkdir(parents=True)
    for seed in range(n_seeds):
        for distraction, shift in ((None, 0.0), ("color_hard", 0.004)):
            r = ZeroShotResult(method="srcp", domain="walker", dataset="rnd", seed=seed,
                               obs_type="pixels", n_inference=10,
                               returns={t: [100.0 + 10 * seed + i + shift] for i, t in
                                        enumerate(("stand", "walk", "run", "flip"))},
                               settings={"distraction": distraction} if distraction else {})
            r.save(run / "eval" / r.filename)
    (run / "progress.csv").write_text("time/total_timesteps,train/rep_loss,train/sf_loss\n"
                                      "1,3.0,1.0\n2,2.0,0.5\n")
    text = write_report([run], tmp_path / "rep", preamble="**A smoke run.**",
                        pictures=[(run / "progress.csv", "the log")]).read_text()
    assert text.index("**A smoke run.**") < text.index("## Returns")
    assert f"{2 * n_seeds} result file(s) of {n_seeds} trained run(s)" in text
    assert text.count("Scores: return ÷") == (1 if n_seeds > 1 else 0)
    assert ("± 0.0" in text) is False
    if n_seeds == 1:
        assert "One seed per method" in text and "Not computed: the intervals need" in text
    else:
        assert "Mean ± std over seeds (srcp: n = 3)" in text and "## Aggregate metrics" in text
        assert " ± " in text
    assert "Distracted − clean, per method and task: srcp flip +0.004" in text
    assert "rep_loss is the saliency-dynamics (ICM) loss" in text  # the curves' caption
    assert "](progress.csv)" in text and (tmp_path / "rep" / "progress.csv").exists()



@pytest.mark.parametrize("method", ["srcp", "hilp"])
def test_a_recorded_episode_is_the_evaluated_policy_and_follows_its_seed(tmp_path, method):
    """The video of an HILP run showed DDPG's noisy samples, not the mean it is evaluated
    with; and SRCP's video drew torch's global stream, so one seed gave another episode."""
    import torch
    from fakes import TINY_ALGO, TINY_POLICY, make_env

    from srcp_sb3 import HILP, SRCP
    from srcp_sb3.visualization import record_episode

    model = {"srcp": SRCP, "hilp": HILP}[method](
        "MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    z = np.ones(TINY_ALGO["z_dim"])  # on the sphere of radius √z_dim
    env = make_env()
    before = torch.random.get_rng_state()
    _, r1 = record_episode(model, env, z, tmp_path / "a.gif", seed=3, max_steps=20)
    assert torch.equal(torch.random.get_rng_state(), before)  # the caller's stream untouched
    torch.rand(7)  # whatever the caller draws in between
    _, r2 = record_episode(model, env, z, tmp_path / "b.gif", seed=3, max_steps=20)
    assert r1 == r2
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()
    assert model.eval_deterministic == (method == "hilp")
    if method == "hilp":  # the mean's episode, by hand
        obs, _ = env.reset(seed=3)
        model.set_skill(z)
        by_hand = 0.0
        for _ in range(20):
            obs, reward, *_ = env.step(model.predict(obs, deterministic=True)[0])
            by_hand += float(reward)
        assert r1 == by_hand


def test_an_evaluation_is_a_function_of_its_seed():
    """Two evaluations of one SRCP model with seed=0 differed: its sampled actions drew
    torch's global stream, wherever the process had left it."""
    import torch
    from fakes import TINY_ALGO, TINY_POLICY, make_env, tiny_state_dataset

    from srcp_sb3 import SRCP

    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    assert not model.eval_deterministic

    def episodes(seed):
        torch.rand(5)  # whatever else the process draws
        before = torch.random.get_rng_state()
        result = evaluate_zero_shot(model, tiny_state_dataset(), lambda task: make_env(),
                                    ["reach_top_left"], n_episodes=2, n_inference=50,
                                    seed=seed, progress_bar=False)
        assert torch.equal(torch.random.get_rng_state(), before)
        return result.returns["reach_top_left"]

    assert episodes(0) == episodes(0) != episodes(1)


def test_the_table_keeps_observations_and_budgets_apart():
    """States and pixels runs of one method, or two budgets, were averaged as its seeds."""
    def result(seed, obs_type="pixels", steps=1000, value=1.0):
        return ZeroShotResult(method="srcp", domain="walker", dataset="rnd", seed=seed,
                              obs_type=obs_type, n_inference=100, returns={"walk": [value]},
                              meta={"steps": steps})

    assert aggregate([result(0), result(1, value=3.0)]) == {"srcp": {("walker", "walk"):
                                                                     [1.0, 3.0]}}
    table = aggregate([result(0), result(1, obs_type="states"), result(2, steps=3000)])
    assert table == {"srcp [pixels, 1000 steps]": {("walker", "walk"): [1.0]},
                     "srcp [states, 1000 steps]": {("walker", "walk"): [1.0]},
                     "srcp [pixels, 3000 steps]": {("walker", "walk"): [1.0]}}
    old = result(3)
    old.meta = {}  # written before the step count was recorded: not pooled with a known one
    assert sorted(aggregate([result(0), old])) == ["srcp", "srcp [1000 steps]"]
