"""Every setting reaches the part it configures: changing any constructor argument changes
what one training step (or inference, or acting) does, and each CLI flag arrives where it is
meant to. Table-driven over ``SRCP.__init__``'s signature, so a new argument without a row
fails here."""

import inspect

import numpy as np
import pytest
import torch
from fakes import TINY_ALGO, TINY_POLICY, make_env, tiny_state_dataset

from srcp_sb3 import SRCP
from srcp_sb3.methods import method_kwargs


class HalfTerminal:
    """The tiny state dataset with discount 0 on every other sampled transition."""

    def __init__(self, base):
        self._base = base

    def __getattr__(self, name):
        return getattr(self._base, name)

    def sample(self, batch_size, rng, p_randomgoal=0.375, future_discount=0.99, **options):
        batch = self._base.sample(batch_size, rng, p_randomgoal, future_discount, **options)
        batch["discount"] = (np.arange(batch_size) % 2).astype(np.float32)
        return batch


DATA = HalfTerminal(tiny_state_dataset())

# argument: (changed value, method preset, extra kwargs for both models, what shows it)
STEP, INFER, ACT, SAME = "step", "infer", "act", "same"
# Shown from the second step: the targets start as copies, so a soft update inside the
# first loss (the default timing) moves nothing, whatever its rate.
TWO_STEPS = "two steps"
TABLE = {
    "learning_rate": (3e-3, "srcp", {}, STEP),
    "batch_size": (12, "srcp", {}, STEP),
    "z_dim": (6, "srcp", {}, STEP),
    "features": ("fb", "srcp", {}, STEP),
    "encoder_loss": ("dynamics", "srcp", {}, STEP),
    "actor": ("ddpg", "srcp", {}, STEP),
    "encoder_trunk": (False, "srcp", {"pixels": True}, STEP),
    "sf_discount": (0.5, "srcp", {}, STEP),
    "hilp_discount": (0.5, "srcp", {}, STEP),
    "expectile": (0.9, "srcp", {}, STEP),
    "p_randomgoal": (1.0, "srcp", {}, STEP),
    "future_discount": (0.5, "srcp", {}, STEP),
    "mix_ratio": (0.9, "srcp", {}, STEP),  # not 0: that returns before the mixing
    "saliency_beta": (2.0, "srcp", {}, STEP),
    "saliency_quantile": (0.5, "srcp", {}, STEP),
    "squared_rep_error": (True, "srcp", {}, STEP),
    "encoder_std_floor": (1.0, "srcp", {}, STEP),
    "cfg_omega": (1.0, "srcp", {}, STEP),
    # Branches must leave [-1, 1] for the two mixes to differ: a large last actor layer.
    "cfg_mix": ("clamped", "srcp", {"actor_output_scale": 100.0}, STEP),
    "lambda_cond": (2.0, "srcp", {}, STEP),
    "lambda_uncond": (2.0, "srcp", {}, STEP),
    "tau": (0.5, "srcp", {}, STEP),
    "phi_tau": (0.5, "srcp", {}, TWO_STEPS),
    "phi_lr_scale": (1.0, "srcp", {}, STEP),
    "phi_targets_in_loss": (False, "srcp", {}, STEP),
    "phi_input_norm": (True, "srcp", {}, STEP),
    "phi_mean_momentum": (0.5, "srcp", {}, STEP),
    "sf_q_loss_only": (True, "srcp", {}, STEP),
    "use_dataset_discount": (False, "srcp", {}, STEP),
    "n_noise_levels": (10, "srcp", {}, STEP),
    "sigma_data": (1.0, "srcp", {}, STEP),
    "sigma_min": (0.05, "srcp", {}, STEP),
    "sigma_max": (10.0, "srcp", {}, STEP),
    "rho": (3.0, "srcp", {}, STEP),
    "augment_pad": (0, "srcp", {"pixels": True}, STEP),
    "ddpg_noise_std": (0.9, "hilp", {}, STEP),
    "ddpg_noise_clip": (0.05, "hilp", {}, STEP),
    "fb_ortho_coef": (5.0, "fb", {}, STEP),
    "diffusion_steps": (3, "srcp_diffusion1", {}, STEP),
    "taco_horizon": (2, "hilp_taco", {}, STEP),
    "taco_window": (2, "hilp_ptaco", {}, STEP),
    "phi_detach_goal": (False, "srcp_cheetah", {}, STEP),
    "precision": ("bf16", "srcp", {}, STEP),
    "seed": (5, "srcp", {}, STEP),
    "policy_kwargs": ({"sf_hidden_dim": 24}, "srcp", {}, STEP),
    "reward_quantile": (0.5, "srcp", {}, INFER),
    "inference_samples": (50, "srcp", {}, INFER),
    "prefetch": (False, "srcp", {}, SAME),  # the same batches by design
    "compile": ({"backend": "aot_eager"}, "srcp", {}, SAME),  # the same maths, traced
}
# Not about what is learnt: where data and logs come from, and how the object is built.
NOT_LEARNING = {"self", "policy", "env", "dataset", "tensorboard_log", "verbose", "device",
                "_init_setup_model", "check_finite"}


def test_every_constructor_argument_has_a_row():
    params = set(inspect.signature(SRCP.__init__).parameters)
    assert params - NOT_LEARNING == set(TABLE), "add a row to TABLE for each new argument"


def build(method, extra, **changed):
    pixels = extra.get("pixels", False)
    scale = extra.get("actor_output_scale")
    kwargs = {**method_kwargs(method), **TINY_ALGO, "seed": 0,
              "policy_kwargs": dict(TINY_POLICY), **{k: v for k, v in extra.items()
                                                      if k not in ("pixels",
                                                                   "actor_output_scale")},
              **changed}
    if "policy_kwargs" in changed:
        kwargs["policy_kwargs"] = {**TINY_POLICY, **changed["policy_kwargs"]}
    from stable_baselines3.common.logger import configure

    if pixels:
        model = SRCP("CnnPolicy", make_env("pixels"), **kwargs)
    else:
        model = SRCP("MlpPolicy", None, dataset=DATA, **kwargs)
    model.set_logger(configure(None, []))
    if scale is not None:
        with torch.no_grad():
            model.policy.actor.trunk[-1].weight.mul_(scale)
    return model


def outcome(model, kind):
    if kind in (STEP, SAME, TWO_STEPS):
        model.train(2 if kind == TWO_STEPS else 1, model.batch_size)
        state = model.policy.state_dict()
        return {k: v.clone() for k, v in state.items() if torch.is_tensor(v)}
    model.learn(2)
    rng = np.random.default_rng(0)
    r = rng.normal(size=120).astype(np.float32)
    obs = tiny_state_dataset().sample_labelled(120, "reach_top_left", rng)["next_obs"]
    return {"rewards": torch.as_tensor(model.infer_skill(rewards=r, obs=obs)),
            "task": torch.as_tensor(model.infer_skill(task="reach_top_left", seed=0))}


def same(a, b, atol: float = 0.0) -> bool:
    """Equal (training is bit-reproducible); inference within ``atol`` (lstsq threads)."""
    return a.keys() == b.keys() and all(
        a[k].shape == b[k].shape and torch.allclose(a[k], b[k], rtol=0, atol=atol) for k in a)


@pytest.mark.parametrize("name", sorted(TABLE))
def test_each_argument_changes_what_it_configures(name):
    value, method, extra, kind = TABLE[name]
    atol = 1e-3 if kind == INFER else 0.0
    default = outcome(build(method, extra), kind)
    again = outcome(build(method, extra), kind)
    assert same(default, again, atol), "not reproducible: the test would mean nothing"
    changed = outcome(build(method, extra, **{name: value}), kind)
    if kind == SAME:
        assert same(default, changed), f"{name} must not change training"
    else:
        assert not same(default, changed, 10 * atol), f"{name}={value!r} changed nothing"


def test_check_finite_stops_on_a_nan_batch_only_when_on():
    from fakes import NaNDataset
    from stable_baselines3.common.logger import configure

    from srcp_sb3.srcp.srcp import NonFiniteLossError

    nan = NaNDataset(tiny_state_dataset())
    model = SRCP("MlpPolicy", None, dataset=nan, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    model.set_logger(configure(None, []))
    with pytest.raises(NonFiniteLossError, match="non-finite values in \\['obs'\\]"):
        model.train(1, model.batch_size)
    off = SRCP("MlpPolicy", None, dataset=nan, policy_kwargs=dict(TINY_POLICY),
               check_finite=False, **TINY_ALGO)
    off.set_logger(configure(None, []))
    off.train(1, off.batch_size)  # goes on (and learns NaNs): the user asked for it


def test_diverged_features_stop_training_with_the_finite_check_not_a_linalg_error():
    """φ blown up (a long run diverging): the training skills' pinv(φᵀφ) cannot be taken.
    The user gets the finite check's line, naming the networks, with nothing changed."""
    from stable_baselines3.common.logger import configure

    from srcp_sb3.srcp.srcp import NonFiniteLossError

    model = SRCP("MlpPolicy", None, dataset=tiny_state_dataset(),
                 policy_kwargs=dict(TINY_POLICY), **{**TINY_ALGO, **method_kwargs("hilp")})
    model.set_logger(configure(None, []))
    with torch.no_grad():
        for name, p in model.policy.representation.features.named_parameters():
            if "target" not in name and name.endswith("weight"):
                p.mul_(1e12)  # φ's outputs overflow float32
    before = {k: v.clone() for k, v in model.policy.state_dict().items() if torch.is_tensor(v)}
    with pytest.raises(NonFiniteLossError, match=r"training skills could not be drawn .* "
                                                 r"step 1; .*the networks diverged"):
        model.train(1, model.batch_size)
    after = model.policy.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)


@pytest.mark.parametrize("method", ["hilp", "fb"])
def test_a_diverged_model_refuses_to_infer_a_skill_in_one_line(method):
    """Weights blown up: HILP's lstsq used to fail inside LAPACK with an internal assert,
    FB's mean(r·B) to return a NaN skill. Both now say what is wrong, for rewards and goals."""
    data = tiny_state_dataset()
    model = SRCP("MlpPolicy", None, dataset=data, policy_kwargs=dict(TINY_POLICY),
                 **{**TINY_ALGO, **method_kwargs(method)})
    with torch.no_grad():
        for name, p in model.policy.named_parameters():
            if name.endswith("weight"):
                p.mul_(1e20)
    with pytest.raises(ValueError, match=r"infer_skill: the model's basic features are not "
                                         r"finite for \d+ of 50 observations.*diverged"):
        model.infer_skill(task="reach_top_left", n_samples=50)
    obs = data.sample(3, np.random.default_rng(0))["obs"]
    with pytest.raises(ValueError, match="skill_for_goal: the model's basic features"):
        model.skill_for_goal(obs, obs)


# ----- CLI flags -------------------------------------------------------------------------
PRETRAIN_FLAGS = {  # flag: (value, RunConfig field, expected)
    "--domain": ("cheetah", "domain", "cheetah"),
    "--dataset": ("apt", "dataset", "apt"),
    "--root": ("/data", "dataset_root", "/data"),
    "--pixels-dir": ("/work", "pixels_dir", "/work"),
    "--method": ("fb", "method", "fb"),
    "--steps": ("7", "steps", 7),
    "--batch-size": ("64", "batch_size", 64),
    "--seed": ("3", "seed", 3),
    "--obs-type": ("states", "obs_type", "states"),
    "--render-quality": ("fast", "render_quality", "fast"),
    "--domain-preset": ("hilp_authors", "domain_preset", "hilp_authors"),
    "--precision": ("bf16", "precision", "bf16"),
    "--checkpoint-every": ("5", "checkpoint_every", 5),
    "--eval-every": ("9", "eval_every", 9),
    "--eval-episodes": ("2", "eval_episodes", 2),
    "--eval-inference": ("77", "eval_inference", 77),
    "--device": ("cpu", "device", "cpu"),
    "--policy-kwargs": ('{"sf_hidden_dim": 8}', "policy_kwargs", {"sf_hidden_dim": 8}),
    "--hyperparameters": ('{"tau": 0.1}', "hyperparameters", {"tau": 0.1}),
}


@pytest.mark.parametrize("flag", sorted(PRETRAIN_FLAGS))
def test_each_pretrain_flag_reaches_the_run_config(flag, monkeypatch, tmp_path):
    import srcp_sb3.runs as runs
    from srcp_sb3.cli import main

    seen = {}
    monkeypatch.setattr(runs, "pretrain", lambda cfg, out, **kw: seen.update(cfg=cfg))
    value, field, expected = PRETRAIN_FLAGS[flag]
    assert main(["pretrain", flag, value, "--out", str(tmp_path / "r")]) == 0
    assert getattr(seen["cfg"], field) == expected


EVAL_FLAGS = {  # flag(s): evaluate_run keyword and expected value
    ("--tasks", "walk", "run"): ("tasks", ["walk", "run"]),
    ("--episodes", "4"): ("n_episodes", 4),
    ("--inference-transitions", "99"): ("n_inference", 99),
    ("--rounds", "7"): ("n_rounds", 7),
    ("--deterministic",): ("deterministic", True),
    ("--stochastic",): ("deterministic", False),
    ("--protocol", "goal"): ("protocol", "goal"),
    ("--goal-source", "target"): ("goal_source", "target"),
    ("--skill-update", "per_episode"): ("skill_update", "per_episode"),
    ("--envs", "3"): ("n_envs", 3),
    ("--seed", "11"): ("seed", 11),
    ("--checkpoint", "c.zip"): ("checkpoint", "c.zip"),
    ("--max-episode-steps", "12"): ("max_episode_steps", 12),
    ("--no-progress",): ("progress_bar", False),
}


@pytest.mark.parametrize("flags", sorted(EVAL_FLAGS))
def test_each_eval_flag_reaches_evaluate_run(flags, monkeypatch, tmp_path):
    import srcp_sb3.runs as runs
    from srcp_sb3.cli import main
    from srcp_sb3.evaluation import ZeroShotResult

    seen = {}
    path = ZeroShotResult(method="m", domain="walker", dataset="d", seed=0, obs_type="states",
                          n_inference=1, returns={"walk": [1.0]}).save(tmp_path / "r.json")

    def spy(run, **kwargs):
        seen.update(kwargs)
        return path

    monkeypatch.setattr(runs, "evaluate_run", spy)
    assert main(["eval", "--run", "x", *flags]) == 0
    key, expected = EVAL_FLAGS[flags]
    assert seen[key] == expected
    defaults = {"deterministic": None, "n_rounds": 1, "goal_source": "dataset"}
    for k, v in defaults.items():
        if k != key:
            assert seen[k] == v


def test_srcp_passes_its_settings_to_the_losses(monkeypatch):
    """The values reach the very calls that use them (not only some other path)."""
    from srcp_sb3.srcp.components import actors, basic_features, encoder_objectives
    from srcp_sb3.srcp.components import representations as reps

    seen = {}
    for module, name in ((actors, "actor_loss"), (encoder_objectives, "representation_loss"),
                         (basic_features, "hilbert_feature_loss"), (reps, "sf_loss"),
                         (reps, "sf_target")):
        original = getattr(module, name)

        def spy(*args, _name=name, _original=original, **kwargs):
            seen[_name] = (args, kwargs)
            return _original(*args, **kwargs)

        monkeypatch.setattr(module, name, spy)
    quantiles = []
    model = build("srcp", {}, cfg_omega=1.5, lambda_cond=0.7, lambda_uncond=0.3,
                  cfg_mix="clamped", saliency_beta=0.25, squared_rep_error=True,
                  hilp_discount=0.8, expectile=0.6, sf_q_loss_only=True, sf_discount=0.9,
                  saliency_quantile=0.75)
    original_saliency = model.policy.saliency_obs
    model.policy.saliency_obs = lambda o, a, z, q, g: quantiles.append(q) or \
        original_saliency(o, a, z, q, g)
    model.train(1, model.batch_size)
    kw = seen["actor_loss"][1]
    assert (kw["omega"], kw["lambda_cond"], kw["lambda_uncond"], kw["cfg_mix"]) == \
        (1.5, 0.7, 0.3, "clamped")
    assert seen["representation_loss"][1] == {"beta": 0.25, "squared": True}
    assert seen["hilbert_feature_loss"][0][-2:] == (0.8, 0.6)
    assert seen["sf_loss"][1] == {"q_only": True}
    assert seen["sf_target"][0][4] == 0.9
    discount = seen["sf_target"][0][5]
    assert discount is not None and (discount == 0).any()  # the dataset's terminal steps
    assert quantiles == [0.75]
