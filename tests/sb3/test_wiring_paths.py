"""Wiring beyond the algorithm: each public path a user runs gives, on the same small input,
exactly what its pure function gives. ``srcp collect --agent X`` learns from
``functional.<X reward>``; ``srcp report`` prints rliable's own aggregates; ``srcp sweep``
skips exactly the cells ``is_done`` calls done; ``srcp analyze`` writes the pure fits.

Where the path calls the very same function on the very same tensors, equality is exact."""

from __future__ import annotations

import copy
import json
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch as th
import torch.nn.functional as F
from stable_baselines3.common.callbacks import BaseCallback

from srcp_sb3.exploration import functional as fn
from srcp_sb3.exploration.collect import collect_online

# --- exploration: the reward `srcp collect --agent X` learns from -------------------------

TINY = {"hidden_dim": 16, "batch_size": 8, "learning_starts": 8, "buffer_size": 100,
        "device": "cpu"}


@pytest.fixture()
def one_thread():
    """Recomputing a forward pass gives the same bits on one thread."""
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


def _knn(model, m_pbe, rep):
    """APT/APS's particle reward from the pure functions: kNN within the batch, over the
    running mean distance (the module's RMS after this batch) when ``knn_rms``."""
    dists = fn.knn_distances(rep, rep, min(model.knn_k, rep.shape[0]))
    scale = m_pbe.rms.mean if model.knn_rms else 1.0
    return fn.particle_reward(dists, model.knn_avg, model.knn_clip, scale)


# agent: (options, "post" = recompute on the networks after the update / "pre" = before it,
#         the expected reward from functional.py)
AGENTS = {
    "rnd": ({"rnd_rep_dim": 8, "rnd_scale": 2.0}, "post",
            lambda model, m, b: fn.rnd_reward(m(b.observations), m.error_rms.var,
                                              model.rnd_scale)),
    "apt": ({"icm_rep_dim": 8, "knn_k": 3, "knn_avg": False, "knn_rms": True}, "post",
            lambda model, m, b: _knn(model, m.pbe, m.trunk(b.observations))),
    "proto": ({"pred_dim": 4, "proj_dim": 8, "num_protos": 4, "queue_size": 16, "topk": 2},
              "post",
              lambda model, m, b: fn.queue_knn_reward(
                  F.normalize(m.predictor(b.next_observations), dim=1), m.queue, model.topk)),
    "icm": ({"icm_scale": 2.0}, "post",
            lambda model, m, b: fn.icm_reward(
                m(b.observations, b.actions, b.next_observations)[0], model.icm_scale)),
    "disagreement": ({"n_models": 3}, "post",
                     lambda model, m, b: fn.ensemble_disagreement(m(b.observations, b.actions))),
    "diayn": ({"skill_dim": 4, "diayn_scale": 2.0}, "post",
              lambda model, m, b: fn.diayn_reward(m.net(b.next_observations), b.skills)
              * model.diayn_scale),
    "aps": ({"sf_dim": 4, "knn_k": 3}, "post",
            lambda model, m, b: _knn(model, m.pbe, m.state_feat_net(b.next_observations))
            + fn.sf_reward(m.state_feat_net(b.next_observations), b.skills)),
    "smm": ({"z_dim": 3, "state_ent_coef": 0.5, "latent_ent_coef": 2.0,
             "latent_cond_ent_coef": 3.0}, "pre",
            lambda model, m, b: fn.smm_reward(
                m.vae.loss(th.cat([b.observations, b.skills], 1))[1],
                F.cross_entropy(m.z_pred_net(b.observations), b.skills.argmax(1),
                                reduction="none")[:, None],
                model.z_dim, model.state_ent_coef, model.latent_ent_coef,
                model.latent_cond_ent_coef)),
}


class RewardSpy(BaseCallback):
    """For every update of the collection run: the reward the agent's update returned (the
    one its TD target uses and its log shows) and the reward the pure function gives on the
    batch, computed on a copy of the agent's networks (before or after the update) so the
    run itself is not disturbed."""

    def __init__(self, when: str, expected):
        super().__init__()
        self.when, self.expected = when, expected
        self.pairs: list[tuple[th.Tensor, th.Tensor]] = []

    def _on_training_start(self) -> None:
        model = self.model
        original = model.intrinsic_update

        def spy(batch):
            rng = th.get_rng_state()
            before = copy.deepcopy(model.intrinsic)
            reward, logs = original(batch)
            after_rng = th.get_rng_state()
            net = before if self.when == "pre" else copy.deepcopy(model.intrinsic)
            net.train()
            th.set_rng_state(rng)  # the same noise draws as the update (SMM's VAE)
            with th.no_grad():
                want = self.expected(model, net, batch)
            th.set_rng_state(after_rng)
            self.pairs.append((reward.detach().clone(), want))
            return reward, logs

        model.intrinsic_update = spy  # an instance attribute: train() looks it up there

    def _on_training_end(self) -> None:
        vars(self.model).pop("intrinsic_update", None)  # the checkpoint saves the plain agent

    def _on_step(self) -> bool:
        return True


@pytest.mark.parametrize("agent", list(AGENTS))
def test_collect_learns_from_the_functional_reward(agent, tmp_path, one_thread):
    """`srcp collect --agent X`: every update's intrinsic reward (what the critic's target
    and the `intrinsic_reward` log use) is exactly functional.py's reward of the batch."""
    options, when, expected = AGENTS[agent]
    spy = RewardSpy(when, expected)
    collect_online("point_mass_maze", agent, 20, out=tmp_path / agent, max_episode_steps=20,
                   seed=1, agent_options={**TINY, **options}, progress=False, callback=spy)
    assert len(spy.pairs) >= 3  # updates happened
    for got, want in spy.pairs:
        assert got.shape == want.shape == (TINY["batch_size"], 1)
        assert th.equal(got, want), (got.flatten(), want.flatten())
    assert spy.pairs[-1][1].std() > 0  # a reward that tells states apart
    model = spy.model
    assert model.last_logs["intrinsic_reward"] == float(spy.pairs[-1][1].mean())


# --- report: the aggregates `srcp report` prints are rliable's own ------------------------

TASKS = ("flip", "run", "stand", "walk")  # sorted: the columns of the score matrix


def _result_files(tmp_path, rng):
    """Walker results of two methods × three seeds (two episodes per task), plus a distracted
    evaluation of one method that must not enter the clean aggregates. Returns the files and
    the clean score matrices (per-seed mean return ÷ 1000, walker's maximum return)."""
    from srcp_sb3.evaluation import ZeroShotResult

    files, scores = [], {}
    for method, base in (("srcp", 500.0), ("hilp", 300.0)):
        rows = []
        for seed in range(3):
            returns = {t: list(base + rng.uniform(-250, 250, 2)) for t in TASKS}
            files.append(ZeroShotResult(method=method, domain="walker", dataset="rnd",
                                        seed=seed, obs_type="states", n_inference=100,
                                        returns=returns).save(tmp_path / f"{method}{seed}.json"))
            rows.append([np.mean(returns[t]) / 1000.0 for t in TASKS])
        scores[method] = np.array(rows)
    distracted = ZeroShotResult(method="srcp", domain="walker", dataset="rnd", seed=0,
                                obs_type="states", n_inference=100,
                                returns={t: [990.0, 999.0] for t in TASKS},
                                settings={"distraction": "color_hard"})
    files.append(distracted.save(tmp_path / "srcp_distracted.json"))
    return files, scores


def _printed_aggregates(text):
    """{method: (cells of IQM/mean/median/gap as printed, P(srcp > method) as printed)}."""
    rows = {}
    for line in text.splitlines():
        m = re.fullmatch(r"\| (\w+) \| (\d+) × (\d+) \| (.*) \|", line)
        if m:
            cells = m.group(4).split(" | ")
            rows[m.group(1)] = (cells[:4], cells[4])
    return rows


def test_report_prints_rliables_aggregates_of_the_clean_scores(tmp_path):
    """`srcp report`: IQM, mean, median and optimality gap, and P(srcp > method), are
    rliable's numbers on the clean score matrix, to the printed digits; the 95%
    stratified-bootstrap intervals are rliable's up to resampling noise (see the xfail below:
    rliable draws them from the global NumPy RNG, so they are not reproducible)."""
    pytest.importorskip("rliable")
    import warnings

    from rliable import library as rly
    from rliable import metrics

    from srcp_sb3.report import write_report

    files, scores = _result_files(tmp_path, np.random.default_rng(0))
    text = write_report(files, tmp_path / "rep").read_text()
    printed = _printed_aggregates(text.split("## Aggregate metrics")[1])
    assert set(printed) == {"srcp", "hilp"}

    def funcs(x):
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x),
                         metrics.aggregate_median(x), metrics.aggregate_optimality_gap(x)])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        points, cis = rly.get_interval_estimates(scores, funcs, reps=2000,
                                                 random_state=np.random.RandomState(0))
    assert len(set(points["srcp"])) == 4  # four different statistics, not one four times
    for m in scores:
        cells = [re.fullmatch(r"(\S+) \((\S+)–(\S+)\)", c).groups() for c in printed[m][0]]
        assert [c[0] for c in cells] == [f"{v:.3f}" for v in points[m]], m
        # 2000 resamples of 3 seeds: the 2.5% and 97.5% quantiles move by about 0.01 between
        # unseeded draws; 0.03 still tells apart the interval of another statistic or matrix.
        lo, hi = np.array([[float(c[1]), float(c[2])] for c in cells]).T
        np.testing.assert_allclose(lo, cis[m][0], atol=0.03, err_msg=m)
        np.testing.assert_allclose(hi, cis[m][1], atol=0.03, err_msg=m)
    p = metrics.probability_of_improvement(scores["srcp"], scores["hilp"])
    assert printed["hilp"][1] == f"{p:.2f}" and printed["srcp"][1] == "–"
    assert 0.0 < p < 1.0 and f"{p:.2f}" != f"{1 - p:.2f}"  # the arguments' order shows


def test_seeded_aggregate_intervals_are_reproducible():
    """The report's intervals are seeded (`aggregate_metrics(seed=0)`): the same scores and
    seed give the same intervals, whatever the process drew before (rliable's bootstrap
    draws from the global np.random, which the call seeds and restores)."""
    pytest.importorskip("rliable")
    from srcp_sb3.statistics import aggregate_metrics

    scores = {"srcp": np.random.default_rng(0).uniform(0, 1, (3, 4))}
    first = aggregate_metrics(scores, reps=200, seed=0)[1]["srcp"]
    np.random.seed(12345)  # whatever else the process drew before
    again = aggregate_metrics(scores, reps=200, seed=0)[1]["srcp"]
    np.testing.assert_array_equal(first, again)
    state = np.random.get_state()[1].copy()
    aggregate_metrics(scores, reps=20, seed=0)
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # the caller's RNG is kept


# --- sweep: a resumed `srcp sweep` reruns exactly the cells `is_done` says are not done ----

class _Ref:
    """A finished task: its value or its error (hashable, as Ray's object refs are)."""

    def __init__(self, value, error):
        self.value, self.error = value, error


class _SyncRay(types.ModuleType):
    """Just enough of Ray for ``run_sweep``: a task runs at once, in this process."""

    def __init__(self):
        super().__init__("ray")
        self.started = False

    def is_initialized(self):
        return self.started

    def init(self, *args, **kwargs):
        self.started = True

    def shutdown(self):
        self.started = False

    def cluster_resources(self):
        return {"CPU": 2.0, "GPU": 0.0}

    def remote(self, fn):
        class Remote:
            def options(self, **kwargs):
                return self

            def remote(self, *args):
                try:
                    return _Ref(fn(*args), None)
                except Exception as exc:  # noqa: BLE001 - handed to run_sweep, like Ray
                    return _Ref(None, exc)

        return Remote()

    def wait(self, refs, num_returns=1, timeout=None):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        if ref.error is not None:
            raise ref.error
        return ref.value


def test_resumed_sweep_reruns_exactly_the_cells_not_done(tmp_path, monkeypatch):
    """`srcp sweep` run again after a partial sweep: a cell is skipped exactly when the pure
    decision `is_done(folder, config, eval)` says so (done marker of these settings and its
    result file), and every other cell runs again."""
    from srcp_sb3 import runs
    from srcp_sb3.sweep import MARKER, expand_grid, is_done, parse_spec, run_sweep

    ran: list[str] = []

    def fake_pretrain(cfg, out, **kwargs):
        ran.append(Path(out).name)

    def fake_evaluate(run, **kwargs):
        path = Path(run) / "eval" / "result.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("{}")
        return path

    monkeypatch.setattr(runs, "pretrain", fake_pretrain)  # run_cell's real marker logic stays
    monkeypatch.setattr(runs, "evaluate_run", fake_evaluate)
    monkeypatch.setitem(sys.modules, "ray", _SyncRay())
    data = tmp_path / "data"
    data.mkdir()
    table = {"domain": "walker", "dataset": str(data), "obs_type": "states", "steps": 2,
             "seed": [0, 1, 2, 3, 4], "eval": {"episodes": 1}}
    out = tmp_path / "sweep"
    first = run_sweep(parse_spec(table), out, progress=False, report=False)
    assert first.count("done") == 5 and sorted(ran) == [f"seed={s}" for s in range(5)]

    # The folder state a killed or changed sweep leaves behind:
    (out / "seed=1" / "eval" / "result.json").unlink()  # a result lost
    marker = json.loads((out / "seed=2" / MARKER).read_text())
    (out / "seed=2" / MARKER).write_text(json.dumps({**marker, "status": "running"}))  # killed
    (out / "seed=3" / MARKER).write_text("{not json")  # half written
    key = json.loads((out / "seed=4" / MARKER).read_text())
    key["key"]["eval"]["n_episodes"] = 7  # done, but with other [eval] settings
    (out / "seed=4" / MARKER).write_text(json.dumps(key))

    spec = parse_spec(table)
    decision = {}
    for cell in expand_grid(spec):
        decision[cell.name] = is_done(out / cell.name, cell.config, spec.eval)
    assert decision == {"seed=0": True, "seed=1": False, "seed=2": False, "seed=3": False,
                        "seed=4": False}
    ran.clear()
    again = run_sweep(spec, out, progress=False, report=False)
    status = {s.cell.name: s.status for s in again.states}
    assert status == {name: "skipped" if done else "done" for name, done in decision.items()}
    assert sorted(ran) == sorted(name for name, done in decision.items() if not done)
    written = json.loads((out / "status.json").read_text())
    assert {k: v["status"] for k, v in written.items()} == status


# --- analyses: `srcp analyze probe/value/budget` write what their pure parts compute ------

@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 2-step state run on 4 tiny walker episodes (as tests/sb3/test_analysis.py)."""
    from test_cli import collect_args, pretrain_args

    from srcp_sb3.cli import main

    root = tmp_path_factory.mktemp("wiring_analysis")
    data, run = root / "walker", root / "run"
    assert main(collect_args("walker", data, episodes=4, steps=30)) == 0
    assert main(pretrain_args(data, run, 2)) == 0
    return run


def _model_and_data(run):
    from srcp_sb3.runs import RunConfig, load_run_dataset, load_run_model

    cfg = RunConfig.load(run)
    dataset = load_run_dataset(cfg)
    _, model = load_run_model(run, dataset=dataset, device=cfg.device)
    return cfg, dataset, model


def test_probe_run_writes_the_pure_fit_on_its_split(tiny_run):
    """`srcp analyze probe`: the curve written is `fit_linear_probe` of the encoder's features
    of `probe_data`'s frames, split by `split_episodes`, with the user's lr and seed."""
    from srcp_sb3.analysis.probe import fit_linear_probe, probe_data, probe_run, split_episodes

    result = probe_run(tiny_run, iterations=20, lr=0.05, frames_per_episode=5,
                       val_fraction=0.5, eval_every=10, seed=3)
    saved = json.loads((tiny_run / "analysis" / "probe.json").read_text())
    _, dataset, model = _model_and_data(tiny_run)
    feats, targets, eps = probe_data(model, dataset, 5, 3)
    train, val = split_episodes(dataset.index.n_episodes, 0.5, 3)
    tr, va = np.isin(eps, train), np.isin(eps, val)
    curve = fit_linear_probe(th.as_tensor(feats[tr]), th.as_tensor(targets[tr]),
                             th.as_tensor(feats[va]), th.as_tensor(targets[va]),
                             iterations=20, lr=0.05, eval_every=10, seed=3)
    for out in (result, saved):
        assert out["train_episodes"] == train.tolist() and out["val_episodes"] == val.tolist()
        assert (out["n_train"], out["n_val"]) == (int(tr.sum()), int(va.sum()))
        for key in ("iterations", "val_mse", "train_mse", "final_val_mse"):
            assert out[key] == curve[key], key
    assert curve["val_mse"][0] != curve["val_mse"][-1]  # the probe did move


def test_value_analysis_correlates_its_own_predictions(tiny_run):
    """`srcp analyze value`: each trajectory's predictions are `trajectory_predictions` of
    the `rollout` it names, and the Spearman numbers are `spearman` of those columns."""
    from srcp_sb3.analysis.value import rollout, spearman, trajectory_predictions, value_analysis
    from srcp_sb3.runs import make_eval_env

    result = value_analysis(tiny_run, "stand", noise_scales=(0.0, 0.5), episodes=1,
                            random_episodes=1, max_steps=5, seed=2, n_inference=50)
    trajs = result["trajectories"]
    assert [t["source"] for t in trajs] == ["noise 0", "noise 0.5", "random"]
    cfg, _, model = _model_and_data(tiny_run)
    z = model.infer_skill(task="stand", n_samples=50, seed=2)
    env = make_eval_env(cfg, "stand")
    for t in trajs:
        traj = rollout(model, env, z, noise_std=t["noise_std"],
                       random_actions=t["source"] == "random", seed=t["seed"], max_steps=5)
        assert t["return"] == float(traj["reward"].sum())
        want = trajectory_predictions(model, traj, z)
        # float32 means over a reloaded model: equal to a few ulps, not bit for bit
        for key in ("pred_reward", "pred_value"):
            assert t[key] == pytest.approx(want[key], rel=1e-5, abs=1e-6), key
    env.close()
    returns = [t["return"] for t in trajs]
    assert len(set(returns)) == 3
    for key, column in (("spearman_reward", "pred_reward"), ("spearman_value", "pred_value")):
        want = spearman(returns, [t[column] for t in trajs])
        assert result[key] == (None if np.isnan(want) else want), key


def test_budget_study_evaluates_each_budget_and_tabulates_it(tiny_run):
    """`srcp analyze budget`: each budget is the inference size of its own evaluation, and
    the table written is `budget_table` of those evaluations' returns."""
    from srcp_sb3.analysis.budget import budget_study, budget_table
    from srcp_sb3.evaluation import ZeroShotResult

    out = budget_study(tiny_run, [60, 20], tasks=["stand"], n_episodes=2, n_rounds=1,
                       max_episode_steps=5, progress_bar=False)
    assert out["budgets"] == [20, 60]
    results = {int(b): ZeroShotResult.load(f) for b, f in out["eval_files"].items()}
    assert {b: r.n_inference for b, r in results.items()} == {20: 20, 60: 60}
    assert out["tasks"] == budget_table({b: {"stand": r.returns["stand"]}
                                         for b, r in results.items()})
    saved = json.loads((tiny_run / "analysis" / "budget.json").read_text())
    assert saved["tasks"] == out["tasks"]
