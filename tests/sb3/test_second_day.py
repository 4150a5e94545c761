"""What a user meets on a second day (issue 38): warnings and messages from ordinary use."""

from __future__ import annotations

import functools
import pickle
import warnings

import cloudpickle
import numpy as np
import pytest
from fakes import TINY_ALGO, TINY_POLICY, make_env

from srcp_sb3 import SRCP
from srcp_sb3.common.consistency_policy import CFG_MIXES


@pytest.mark.parametrize("dumps,loads", [(pickle.dumps, pickle.loads),
                                         (cloudpickle.dumps, cloudpickle.loads)])
def test_a_cfg_mix_pickles_as_its_registry_entry(dumps, loads):
    for mix in CFG_MIXES.values():
        assert loads(dumps(mix)) is mix


def test_a_model_holding_its_actor_saves_and_loads_without_warnings(tmp_path):
    """SB3 pickles every attribute it keeps; one that reaches the actor's cfg_mix (here a
    wrapped method, as tests/sb3/test_srcp.py keeps one) used to fail to load ("Could not
    deserialize object ...")."""
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    model.wrapped = functools.partial(model._batch_to_tensors)
    model.save(tmp_path / "m")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = SRCP.load(tmp_path / "m", env=make_env())
    assert loaded.wrapped.func.__self__.policy.actor._mix is CFG_MIXES["raw"]


def test_rewards_beyond_float32_are_refused_without_an_overflow_warning():
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    obs = model.dataset.sample_labelled(4, "reach_top_left", np.random.default_rng(0))["next_obs"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for big in (1e39, -1e300, np.nan):
            with pytest.raises(ValueError, match="float32's range"):
                model.infer_skill(rewards=np.full(4, big), obs=obs)


def test_skills_beyond_float32_are_refused_without_an_overflow_warning():
    model = SRCP("MlpPolicy", make_env(), seed=0, policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    z = np.ones(model.z_dim)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for big in (1e39, -1e300):
            with pytest.raises(ValueError, match="float32's range"):
                model.set_skill(np.where(np.arange(model.z_dim) == 0, big, z))
        with pytest.raises(ValueError, match="NaN or inf"):
            model.set_skill(np.where(np.arange(model.z_dim) == 0, np.inf, z))
    model.set_skill(z)  # a finite skill still goes through


def test_the_missing_dataset_message_names_srcp_download(tmp_path):
    from srcp_gym.datasets import DatasetNotFoundError, load_dataset

    with pytest.raises(DatasetNotFoundError, match="srcp download --domain walker --algo rnd"):
        load_dataset("rnd", "walker", root=tmp_path)
