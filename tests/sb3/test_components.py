"""The component registries: every entry's loss is finite, trains only its own parameters,
and ``update_targets`` moves only its targets; unknown names fail with the choices."""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from fakes import TINY_ALGO, TINY_POLICY, tiny_state_dataset  # noqa: E402

from srcp_sb3 import SRCP  # noqa: E402
from srcp_sb3.common.diffusion_policy import DiffusionPolicy, edm_scalings, edm_weight  # noqa: E402
from srcp_sb3.methods import PRESETS  # noqa: E402
from srcp_sb3.srcp import ACTORS, BASIC_FEATURES, ENCODER_OBJECTIVES  # noqa: E402
from srcp_sb3.srcp.components.base import Registry, TrainStep  # noqa: E402

DATA = tiny_state_dataset()


def tiny(**kw) -> SRCP:
    torch.manual_seed(0)
    return SRCP("MlpPolicy", None, dataset=DATA, **{**TINY_ALGO, "seed": 0,
                "policy_kwargs": dict(TINY_POLICY), **kw})


def a_step(model: SRCP) -> TrainStep:
    """A training step's inputs, as ``train_step`` builds them."""
    p = model.policy
    batch = model._batch_to_tensors(model._draw_batch(model.batch_size))
    step = TrainStep(batch, model._generator, batch["discount"],
                     augment=lambda x: p.augment(x, model._generator, model.augment_pad))
    model._encode(step)
    with torch.no_grad():
        step.next_action = p.actor.act(step.h["next"], step.z, step.generator)
    return step


def grads(module: torch.nn.Module) -> dict[str, bool]:
    return {n: q.grad is not None and bool(q.grad.abs().sum() > 0)
            for n, q in module.named_parameters()}


def parts(model: SRCP) -> dict[str, torch.nn.Module]:
    p = model.policy
    return {"encoder": p.encoder, "objective": p.objective, "representation": p.representation,
            "actor": p.actor}


def only_targets_move(component: torch.nn.Module) -> None:
    before = {k: v.clone() for k, v in component.state_dict().items()}
    with torch.no_grad():  # online weights away from their targets
        for name, q in component.named_parameters():
            if "target" not in name:
                q.add_(0.1)
    moved = {k: v.clone() for k, v in component.state_dict().items()}
    component.update_targets()
    after = component.state_dict()
    changed = {k for k in after if not torch.equal(after[k], moved[k])}
    assert all("target" in k for k in changed), changed
    targets = {k for k in before if "target" in k and after[k].is_floating_point()}
    assert changed == targets, (changed, targets)


@pytest.mark.parametrize("name", ENCODER_OBJECTIVES.names())
def test_every_encoder_objective(name):
    model = tiny(encoder_loss=name)
    step = a_step(model)
    objective = model.policy.objective
    loss = objective.loss(step)
    if loss is None:  # the SR losses or nothing train the encoder
        assert not list(objective.parameters())
        return
    assert torch.isfinite(loss.total)
    loss.total.backward()
    got = {k: grads(m) for k, m in parts(model).items()}
    assert any(got["objective"].values())
    assert any(got["encoder"].values()) == objective.trains_encoder
    assert not any(got["representation"].values()) and not any(got["actor"].values())
    only_targets_move(objective)


@pytest.mark.parametrize("name", ["dynamics", "saliency_dynamics"])
def test_the_encoding_std_floor_adds_its_penalty_to_the_dynamics_loss_only_when_set(name):
    from srcp_sb3.common.dynamics import std_floor_penalty

    plain, floored = tiny(encoder_loss=name), tiny(encoder_loss=name, encoder_std_floor=2.0)
    assert plain.encoder_std_floor == 0.0  # the authors' loss by default
    for model in (plain, floored):
        model.policy.load_state_dict(plain.policy.state_dict())
    steps = [a_step(m) for m in (plain, floored)]  # the same seed: the same draws
    a, b = (m.policy.objective.loss(st) for m, st in zip((plain, floored), steps))
    assert "std_floor_penalty" not in a.logs
    want = std_floor_penalty(steps[1].h["obs"], 2.0)
    assert want > 0 and b.logs["std_floor_penalty"] == pytest.approx(want.item(), rel=1e-5)
    assert b.total.item() == pytest.approx(a.total.item() + want.item(), rel=1e-5)
    with pytest.raises(ValueError, match="encoder_std_floor"):
        tiny(encoder_std_floor=-1.0)


@pytest.mark.parametrize("features", ["fb", *BASIC_FEATURES.names()])
def test_every_representation(features):
    # Targets moved after the step, so that update_targets moves every one of them.
    model = tiny(features=features, encoder_loss="sr", phi_targets_in_loss=False)
    step = a_step(model)
    rep = model.policy.representation
    loss = rep.loss(step)
    assert torch.isfinite(loss.total) and all(torch.isfinite(v) for v in loss.logs.values())
    loss.total.backward()
    got = {k: grads(m) for k, m in parts(model).items()}
    trained = {n for n, g in got["representation"].items() if g}
    assert trained and all("target" not in n for n in trained)
    assert any(n.startswith("forward_map.") for n in trained)
    assert any(not n.startswith("forward_map.") for n in trained)  # φ / B learn too
    assert any(got["encoder"].values())  # encoder_loss="sr": the SR losses train f
    assert not any(got["actor"].values()) and not any(got["objective"].values())
    only_targets_move(rep)
    z = rep.infer_skill(rep.phi(step.h["next"]).detach(), torch.randn(len(step.z)), None)
    assert z.shape == (model.z_dim,)


@pytest.mark.parametrize("actor", ACTORS.names())
def test_every_actor(actor):
    model = tiny(actor=actor, diffusion_steps=3)
    step = a_step(model)
    p = model.policy
    loss = p.actor.loss(step.h["obs"].detach(), step.z, step.action, p.representation.q,
                        step.generator)
    assert torch.isfinite(loss.total)
    loss.total.backward()
    got = {k: grads(m) for k, m in parts(model).items()}
    assert any(got["actor"].values())
    assert not any(got["representation"].values()) and not any(got["encoder"].values())
    a = p.actor.act(step.h["obs"].detach(), step.z, step.generator)
    assert a.shape == step.action.shape and a.abs().max() <= 1
    only_targets_move(p.actor)


def test_unknown_or_duplicate_names_fail_with_the_choices():
    with pytest.raises(ValueError, match=r"valid: \['saliency_dynamics'"):
        ENCODER_OBJECTIVES.get("salency")
    with pytest.raises(ValueError, match="features must be 'fb' or one of .*'lap'"):
        tiny(features="laplace")
    with pytest.raises(ValueError, match="Unknown actor 'ddgp'.*'diffusion'"):
        tiny(actor="ddgp")
    reg: Registry[type] = Registry("thing")
    reg.register("a")(int)
    with pytest.raises(ValueError, match="registered twice"):
        reg.register("a")(float)


@pytest.mark.parametrize("k", [1, 4])
def test_the_diffusion_sampler_calls_the_network_k_times_and_stays_in_bounds(k):
    torch.manual_seed(0)
    pol = DiffusionPolicy(6, 3, 4, hidden_dim=16, embed_dim=8, t_dim=8)
    calls = []
    pol.trunk.register_forward_hook(lambda *a: calls.append(1))
    obs, z = torch.randn(7, 6), torch.randn(7, 4)
    with torch.no_grad():
        a = pol.sample(obs, z, omega=3.0, n_steps=k, generator=torch.Generator().manual_seed(0))
    assert len(calls) == k  # both CFG branches run as one batch per step
    assert a.shape == (7, 3) and a.abs().max() <= 1


def test_the_edm_denoiser_is_the_identity_at_zero_noise_and_its_weight_is_unit():
    c_skip, c_out, _ = edm_scalings(torch.tensor([0.0, 0.5]), 0.5)
    assert c_skip.tolist() == [1.0, 0.5] and c_out[0] == 0
    # λ(σ)·c_out(σ)² = 1: every level weighs the same in the loss on F.
    s = torch.tensor([0.01, 1.0, 80.0])
    torch.testing.assert_close(edm_weight(s) * edm_scalings(s)[1] ** 2, torch.ones(3))


def test_the_diffusion_bc_loss_is_zero_for_a_perfect_denoiser(monkeypatch):
    pol = DiffusionPolicy(6, 3, 4, hidden_dim=16, embed_dim=8, t_dim=8)
    actions = torch.rand(5, 3) * 2 - 1
    monkeypatch.setattr(pol, "denoise", lambda x, sigma, obs, z, clip=True, cond=None: actions)
    loss = pol.bc_loss_per_sample(actions, torch.randn(5, 6), torch.randn(5, 4))
    assert loss.shape == (5,) and torch.all(loss == 0)


def test_every_preset_has_its_name_in_the_paper():
    from srcp_sb3.srcp.presets import PAPER_NAMES

    assert set(PAPER_NAMES) == set(PRESETS)
    assert len(set(PAPER_NAMES.values())) == len(PAPER_NAMES)  # tables tell them apart


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_trains_infers_acts_and_round_trips(tmp_path, preset):
    """The one test that trains every preset (states; the float64 regression pins the
    numbers): finite losses, a skill on the √d sphere, actions, and save/load."""
    diffusion = {"diffusion_steps": 2} if "diffusion" in preset else {}
    model = tiny(**{**PRESETS[preset], **diffusion})
    model.learn(2, log_interval=0)
    assert all(np.isfinite(v) for v in model.last_losses.values())
    z = model.infer_skill("reach_top_left")
    assert z.shape == (8,) and np.isclose(np.linalg.norm(z), np.sqrt(8), atol=1e-4)
    model.set_skill(z)
    obs = DATA.sample(5, np.random.default_rng(0))["obs"]
    before, _ = model.predict(obs, deterministic=True)
    assert before.shape == (5, 2)
    model.save(tmp_path / "m")
    loaded = SRCP.load(tmp_path / "m", dataset=DATA)
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    assert model.features_type == PRESETS[preset]["features"]
    assert loaded.method == model.method


def test_a_model_from_a_newer_srcp_is_refused_with_its_version(tmp_path):
    model = tiny()
    model.saved_format, model.saved_by = 99, "9.9"
    import stable_baselines3.common.base_class as base

    base.BaseAlgorithm.save(model, tmp_path / "m")
    with pytest.raises(ValueError, match=r"saved by srcp 9\.9 \(model format 99\).*upgrade"):
        SRCP.load(tmp_path / "m")


def test_the_feature_targets_move_as_the_authors_by_default_and_old_files_as_they_trained(
        tmp_path):
    """``phi_targets_in_loss`` became True (the authors' timing): a new model moves the φ
    targets inside the loss; a file saved with either value keeps it, and a file from before
    the setting existed (its config lacks the field, or a format before 3) loads with the
    timing it trained with, after the step, so a resumed run does not change its training."""
    import stable_baselines3.common.base_class as base

    def timing(model: SRCP) -> bool:
        assert model.phi_targets_in_loss == model.policy.representation.features.targets_in_loss
        return model.phi_targets_in_loss

    assert timing(tiny()) is True
    for value in (False, True):
        tiny(phi_targets_in_loss=value).save(tmp_path / f"m{value}")
        assert timing(SRCP.load(tmp_path / f"m{value}", dataset=DATA)) is value
    old = tiny()
    del vars(old.components.features_config)["phi_targets_in_loss"]  # as unpickled from 0.3
    assert old.components.features_config.phi_targets_in_loss is True  # the class's default
    old.save(tmp_path / "old")
    assert timing(SRCP.load(tmp_path / "old", dataset=DATA)) is False
    two = tiny()
    two.saved_format = 2
    base.BaseAlgorithm.save(two, tmp_path / "two")
    assert timing(SRCP.load(tmp_path / "two", dataset=DATA)) is False
    assert timing(SRCP.load(tmp_path / "two", dataset=DATA, phi_targets_in_loss=True)) is True


def test_goal_skills_exist_for_hilp_and_fb_only():
    obs = DATA.sample(3, np.random.default_rng(0))["obs"]
    assert tiny().skill_for_goal(obs, obs[:1]).shape == (3, 8)
    assert tiny(features="fb").skill_for_goal(obs).shape == (3, 8)
    with pytest.raises(ValueError, match="need HILP's metric features"):
        tiny(features="lap").skill_for_goal(obs, obs[:1])


@pytest.mark.parametrize("encoder_loss, steps", [("saliency_dynamics", 1),
                                                 ("saliency_dynamics+sr", 1), ("sr", 1),
                                                 ("none", 0)])
def test_the_encoder_steps_once_per_update_after_every_loss_that_trains_it(encoder_loss, steps):
    model = tiny(encoder_loss=encoder_loss)
    opt = model.policy.encoder_optimizer
    calls = []
    original = opt.step
    opt.step = lambda *a, **k: calls.append(1) or original(*a, **k)
    model.learn(1, log_interval=0)
    assert len(calls) == steps


def test_the_diffusion_sampler_follows_the_euler_steps_of_the_ode(monkeypatch):
    """With D(x) = x/2 the k-step Euler sampler has a closed form; skipping the step breaks it."""
    pol = DiffusionPolicy(6, 3, 4, hidden_dim=16, embed_dim=8, t_dim=8)
    monkeypatch.setattr(pol, "guided_denoise", lambda x, sigma, *a, **k: 0.5 * x)
    obs, z = torch.randn(5, 6), torch.randn(5, 4)
    got = pol.sample(obs, z, n_steps=3, generator=torch.Generator().manual_seed(1))
    x = pol.sigma_max * torch.randn((5, 3), generator=torch.Generator().manual_seed(1))
    s = pol.sampling_sigmas(3)
    for k in range(2):
        x = 0.5 * x + (s[k + 1] / s[k]) * 0.5 * x
    torch.testing.assert_close(got, 0.5 * x)
