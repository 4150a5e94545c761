"""One home per setting: the ``SRCP`` keywords become frozen component configs once, the
components and the model read the same object, and a setting cannot drift after the build."""

import inspect

import pytest
from fakes import TINY_ALGO, TINY_POLICY, tiny_state_dataset

from srcp_sb3 import SRCP
from srcp_sb3.common.consistency_policy import CfgMix
from srcp_sb3.srcp.components.representations import representation_for
from srcp_sb3.srcp.components.spec import SETTINGS, ComponentSpec

DATA = tiny_state_dataset()


def tiny(**kw) -> SRCP:
    return SRCP("MlpPolicy", None, dataset=DATA, seed=0, policy_kwargs=dict(TINY_POLICY),
                **{**TINY_ALGO, **kw})


def test_every_keyword_default_is_its_configs_default():
    params = inspect.signature(SRCP.__init__).parameters
    spec = ComponentSpec("saliency_dynamics", "hilp", "consistency")
    assert {k: params[k].default for k in SETTINGS} == {k: spec.setting(k) for k in SETTINGS}


def test_model_and_components_read_one_value():
    model = tiny(cfg_omega=1.5, saliency_quantile=0.7, sf_discount=0.9)
    p = model.policy
    assert p.actor.config is model.components.actor_config
    assert p.objective.config is model.components.objective_config
    assert p.representation.config is model.components.representation_config
    assert (model.cfg_omega, model.saliency_quantile, model.sf_discount) == (1.5, 0.7, 0.9)
    assert isinstance(p.actor._mix, CfgMix)  # the cfg_mix name is resolved once


def test_a_setting_cannot_change_after_the_build():
    model = tiny()
    with pytest.raises(AttributeError, match=r"SRCP\(\.\.\., cfg_omega=\.\.\.\)"):
        model.cfg_omega = 1.0
    model.tau = model.tau  # the same value (as SB3's own __init__ stores it) is fine


def test_load_overrides_a_setting_in_the_components(tmp_path):
    tiny().save(tmp_path / "m")
    loaded = SRCP.load(tmp_path / "m", dataset=DATA, cfg_omega=2.5)
    assert loaded.cfg_omega == loaded.policy.actor.config.cfg_omega == 2.5
    assert "cfg_omega" not in vars(loaded)


def test_unknown_keyword_names_the_close_match_and_the_choices():
    with pytest.raises(TypeError, match=r"\['cfg_omgea'\] \(did you mean 'cfg_omega'\?\); "
                                        r"valid: \['policy'"):
        tiny(cfg_omgea=1.0)


def test_the_features_registry_row_is_the_representation():
    assert representation_for("fb") == "fb"
    assert {representation_for(f) for f in ("hilp", "lap", "svd_sr")} == {"sf"}
    assert tiny(features="fb").components.representation == "fb"
    with pytest.raises(ValueError, match="features must be 'fb' or one of .*'hilp'"):
        representation_for("dreamer")


def test_phi_input_norm_without_hilps_phi_is_refused():
    """It would be silently ignored by the other learners: a run would not be the variant
    its settings name."""
    for features in ("fb", "lap"):
        with pytest.raises(ValueError, match=f"features='{features}' has none"):
            tiny(features=features, phi_input_norm=True)
    assert tiny(phi_input_norm=True).policy.representation.features.input_norm


def test_every_numeric_setting_checks_its_range_where_it_is_set():
    """sf_discount 1.5 or NaN was accepted and trained: each config checks each of its
    numbers once, in __post_init__, so no keyword and no load can pass a NaN."""
    import dataclasses

    spec = ComponentSpec("saliency_dynamics", "hilp", "consistency")
    numeric = {k for k in SETTINGS if isinstance(spec.setting(k), int | float)
               and not isinstance(spec.setting(k), bool)}
    assert {"sf_discount", "hilp_discount", "sigma_max", "taco_window"} <= numeric
    for name in sorted(numeric):
        for bad in (float("nan"), float("inf"), "0.5", True):
            with pytest.raises(ValueError, match=rf"^{name} must be "):
                spec.replace(**{name: bad})
    for name, bad in (("sf_discount", 1.5), ("expectile", 0.0), ("tau", 0.0),
                      ("mix_ratio", -0.1), ("n_noise_levels", 1), ("taco_horizon", 0),
                      ("sigma_max", 0.001)):
        with pytest.raises(ValueError, match=rf"^{name} must be "):
            spec.replace(**{name: bad})
    with pytest.raises(ValueError, match="sf_q_loss_only must be true or false"):
        dataclasses.replace(spec.representation_config, sf_q_loss_only="no")
    for name, bad in (("p_randomgoal", 2.0), ("future_discount", 1.0), ("batch_size", 1.5),
                      ("inference_samples", 0), ("augment_pad", -1)):
        with pytest.raises(ValueError, match=rf"^{name} must be "):
            tiny(**{name: bad})
