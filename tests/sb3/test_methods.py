"""The baselines as SB3 classes: each is SRCP with its row of docs/design.md §5 as defaults."""

import numpy as np
import pytest
import torch
from fakes import TINY_ALGO, TINY_POLICY, make_env, tiny_pixel_dataset, tiny_state_dataset

from srcp_sb3 import FB, HILP, METHODS, SRCP, SRCPFB
from srcp_sb3.methods import method_kwargs

CLASSES = {"hilp": HILP, "fb": FB, "srcp_fb": SRCPFB}


@pytest.mark.parametrize("kind", ["states", "pixels"])
@pytest.mark.parametrize("name", sorted(CLASSES))
def test_class_trains_and_round_trips(name, kind, tmp_path):
    cls = CLASSES[name]
    policy = "CnnPolicy" if kind == "pixels" else "MlpPolicy"
    model = cls(policy, make_env(kind), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    for switch, value in METHODS[name].items():
        attr = {"features": "features_type", "actor": "actor_type"}.get(switch, switch)
        assert getattr(model, attr, getattr(model.policy, attr, None)) == value, switch
    model.learn(2, log_interval=0)
    assert all(np.isfinite(v) for v in model.last_losses.values())
    data = tiny_pixel_dataset() if kind == "pixels" else tiny_state_dataset()
    obs = data.sample(3, np.random.default_rng(0))["obs"]
    z = model.infer_skill("reach_top_left")
    a1, _ = model.set_skill(z).predict(obs, deterministic=True)
    model.save(tmp_path / "m")
    loaded = cls.load(tmp_path / "m", env=make_env(kind))
    assert type(loaded) is cls
    np.testing.assert_array_equal(a1, loaded.predict(obs, deterministic=True)[0])


def test_switches_can_still_be_overridden():
    model = HILP("MlpPolicy", make_env("states"), seed=0, policy_kwargs=dict(TINY_POLICY),
                 actor="consistency", **TINY_ALGO)
    assert model.actor_type == "consistency" and model.encoder_loss == "sr"
    assert model.method == "srcp_no_se"  # the name follows the switches, not the class


@pytest.mark.parametrize("name", sorted(METHODS))
def test_model_names_its_method_for_result_files(name):
    model = SRCP("MlpPolicy", make_env("states"), seed=0, policy_kwargs=dict(TINY_POLICY),
                 **method_kwargs(name), **TINY_ALGO)
    assert model.method == name


def test_hilp_class_equals_srcp_with_hilp_switches():
    kw = dict(seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    a = HILP("MlpPolicy", make_env("states"), **kw).learn(3, log_interval=0)
    b = SRCP("MlpPolicy", make_env("states"), **method_kwargs("hilp"), **kw).learn(
        3, log_interval=0)
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa if torch.is_tensor(sa[k]))


def test_unknown_method():
    with pytest.raises(ValueError, match="valid methods are"):
        method_kwargs("dreamer")
