import math

import pytest
import torch

from srcp_sb3.common.basic_features import (
    autoencoder_loss,
    contrastive_feature_loss,
    fdm_loss,
    laplacian_loss,
    lra_sr_loss,
)
from srcp_sb3.common.forward_backward import orthonormality_loss
from srcp_sb3.common.hilbert import HilbertFeatures, hilbert_feature_loss
from srcp_sb3.srcp.components.basic_features import (
    BASIC_FEATURES,
    FeaturesConfig,
    HILPFeatures,
)

R, A, Z, H, B = 16, 3, 8, 32, 6
#: Targets moved by ``update_targets`` (after the step), so that it can be tested alone.
AFTER_STEP = FeaturesConfig(phi_targets_in_loss=False)


def _authors_ortho(phi: torch.Tensor) -> torch.Tensor:
    cov = phi @ phi.T
    off = ~torch.eye(cov.shape[0], dtype=torch.bool)
    return cov[off].pow(2).mean() - 2 * cov.diagonal().mean()


def test_orthonormality_matches_authors_and_prefers_orthonormal_batches():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(7, 5, generator=g)
    torch.testing.assert_close(orthonormality_loss(x), _authors_ortho(x))
    # Φᵀ Φ / n = I with n ≫ d is (up to O(d/n)) the minimiser; scaling or mixing is worse.
    n, d = 512, 4
    q, _ = torch.linalg.qr(torch.randn(n, d, generator=g, dtype=torch.float64))
    phi = (math.sqrt(n) * q).float()
    best = orthonormality_loss(phi).item()
    for scale in (0.8, 1.25):
        assert orthonormality_loss(scale * phi).item() > best
    for _ in range(3):
        mix = torch.eye(d) + 0.3 * torch.randn(d, d, generator=g)
        assert orthonormality_loss(phi @ mix).item() > best


def test_laplacian_loss():
    phi = torch.randn(5, 4)
    # No drift: only the orthonormality term is left.
    torch.testing.assert_close(laplacian_loss(phi, phi.clone()), orthonormality_loss(phi))
    eye = torch.eye(2)
    nxt = torch.tensor([[0.0, 0.0], [0.0, 1.0]])
    # drift (1 + 0 + 0 + 0) / 4 = 0.25; C = I → ortho = 0 − 2·1.
    assert laplacian_loss(eye, nxt).item() == pytest.approx(0.25 - 2.0)


def test_contrastive_feature_loss():
    # logits = I: each row −1 + logsumexp([0]) = −1; invariant to the rows' scale.
    eye = torch.eye(2)
    assert contrastive_feature_loss(eye, eye).item() == pytest.approx(-1.0)
    assert contrastive_feature_loss(3 * eye, 0.5 * eye).item() == pytest.approx(-1.0)
    g = torch.Generator().manual_seed(1)
    phi = torch.randn(8, 4, generator=g)
    shuffled = phi.roll(1, dims=0)  # no row stays in place
    assert contrastive_feature_loss(phi, phi) < contrastive_feature_loss(phi, shuffled)
    # Hand value with a nonzero off-diagonal (unit rows already).
    phi2 = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    mu2 = torch.tensor([[0.6, 0.8], [0.0, 1.0]])
    # logits [[0.6, 0], [0.8, 1]] → rows: −0.6 + 0, −1 + 0.8.
    assert contrastive_feature_loss(phi2, mu2).item() == pytest.approx((-0.6 - 0.2) / 2)


def test_reconstruction_losses():
    h = torch.randn(4, 6)
    assert autoencoder_loss(h.clone(), h).item() == 0.0
    assert fdm_loss(h.clone(), h).item() == 0.0
    assert autoencoder_loss(h + 2.0, h).item() == pytest.approx(4.0)
    assert fdm_loss(h - 1.0, h).item() == pytest.approx(1.0)


def test_lra_sr_loss_by_hand():
    phi = torch.eye(2, requires_grad=True)
    mu = torch.tensor([[2.0, 0.0], [3.0, 1.0]], requires_grad=True)
    t_phi = torch.tensor([[1.0, 1.0], [0.0, 1.0]], requires_grad=True)
    t_mu = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    # SR = [[2, 3], [0, 1]], T = [[1, 2], [0, 2]]; γ = 0.5:
    # −2·mean(2, 1) = −3; off-diagonal (3 − 1)², (0 − 0)² → mean 2; ortho(I) = −2.
    loss = lra_sr_loss(phi, mu, t_phi, t_mu, discount=0.5)
    assert loss.item() == pytest.approx(-3.0)
    loss.backward()
    assert phi.grad is not None and mu.grad is not None and t_phi.grad is None


def _inputs(uses_goal: bool):
    g = torch.Generator().manual_seed(2)
    h_obs = torch.randn(B, R, generator=g, requires_grad=True)
    action = torch.rand(B, A, generator=g) * 2 - 1
    h_next = torch.randn(B, R, generator=g)
    h_goal = torch.randn(B, R, generator=g, requires_grad=True) if uses_goal else None
    is_goal = torch.zeros(B, dtype=torch.bool)
    if uses_goal:
        h_goal.data[0] = h_obs.data[0]
        is_goal[0] = True
    return h_obs, action, h_next, h_goal, is_goal


def _is_target(name: str) -> bool:
    return "target" in name


@pytest.mark.parametrize("name", BASIC_FEATURES.names())
def test_registry_entries_conform(name):
    torch.manual_seed(0)
    cls = BASIC_FEATURES.get(name)
    learner = cls(R, A, Z, H, **cls.options(AFTER_STEP))
    h_obs, action, h_next, h_goal, is_goal = _inputs(learner.uses_goal)

    phi = learner.phi(h_obs)
    assert phi.shape == (B, Z)
    torch.testing.assert_close(learner(h_obs), phi)
    if name != "hilp":  # the L2 learners
        torch.testing.assert_close(phi.norm(dim=-1), torch.full((B,), math.sqrt(Z)))

    loss = learner.loss(h_obs, action, h_next, h_goal, is_goal)
    assert torch.isfinite(loss.total) and loss.total.ndim == 0
    assert "phi_loss" in loss.logs
    assert all(not v.requires_grad for v in loss.logs.values())
    loss.total.backward()
    for pname, p in learner.named_parameters():
        if _is_target(pname):
            assert not p.requires_grad and p.grad is None, pname
        else:
            assert p.grad is not None and torch.isfinite(p.grad).all(), pname
    assert h_obs.grad is not None
    if learner.uses_goal:
        assert h_goal.grad is not None

    # After a step online != target, so only targets (if any) move.
    with torch.no_grad():
        for pname, p in learner.named_parameters():
            if not _is_target(pname):
                p.sub_(0.1 * p.grad)
    before = {k: v.clone() for k, v in learner.state_dict().items()}
    learner.update_targets()
    after = learner.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    targets = {k for k in before if _is_target(k)}
    assert changed == targets


@pytest.mark.parametrize("name", ["hilp", "svd_sr"])
@pytest.mark.parametrize("in_loss", [False, True])
def test_targets_move_where_the_setting_says(name, in_loss):
    """``phi_targets_in_loss``: True (the default, the authors') moves the targets inside the
    loss (so this step's loss read the old ones), False after the optimiser step; never
    both, never twice."""
    torch.manual_seed(0)
    learner = BASIC_FEATURES.get(name)(R, A, Z, H, targets_in_loss=in_loss)
    with torch.no_grad():  # online != target, so a soft update shows
        for pname, p in learner.named_parameters():
            if not _is_target(pname):
                p.add_(0.1 * torch.randn_like(p))

    def targets():
        return {k: v.clone() for k, v in learner.state_dict().items() if _is_target(k)}

    start = targets()
    reference = BASIC_FEATURES.get(name)(R, A, Z, H, targets_in_loss=False)
    reference.load_state_dict(learner.state_dict())
    inputs = _inputs(learner.uses_goal)
    torch.testing.assert_close(learner.loss(*inputs).total, reference.loss(*inputs).total)
    after_loss = targets()
    learner.update_targets()
    after_step = targets()
    reference.update_targets()  # one soft update, after the step
    moved = {k: v for k, v in reference.state_dict().items() if _is_target(k)}
    assert any(not torch.equal(start[k], moved[k]) for k in start)
    for k in start:
        assert torch.equal(after_loss[k], moved[k] if in_loss else start[k]), k
        assert torch.equal(after_step[k], moved[k]), k


@pytest.mark.parametrize("name", BASIC_FEATURES.names())
def test_after_update_touches_only_hilp_running_mean(name):
    torch.manual_seed(0)
    learner = BASIC_FEATURES.get(name)(R, A, Z, H)
    learner.loss(*_inputs(learner.uses_goal))
    before = {k: v.clone() for k, v in learner.state_dict().items()}
    learner.after_update()
    after = learner.state_dict()
    changed = {k for k in before if not torch.equal(before[k], after[k])}
    assert changed == ({"running_mean"} if name == "hilp" else set())


def test_goal_learners_require_goal():
    for name in BASIC_FEATURES.names():
        learner = BASIC_FEATURES.get(name)(R, A, Z, H)
        h_obs, action, h_next, _, is_goal = _inputs(True)
        if learner.uses_goal:
            with pytest.raises(ValueError, match="h_goal"):
                learner.loss(h_obs, action, h_next, None, is_goal)
        else:
            learner.loss(h_obs, action, h_next, None, None)


def test_registry_names_and_errors():
    assert set(BASIC_FEATURES.names()) == {
        "hilp", "lap", "contrastive", "autoencoder", "svd_sr", "transition"
    }
    with pytest.raises(ValueError, match="svd_sr"):
        BASIC_FEATURES.get("nope")
    with pytest.raises(TypeError, match="target_tau"):
        BASIC_FEATURES.get("svd_sr")(R, A, Z, H, target_taw=0.1)
    with pytest.raises(TypeError, match="unknown options"):
        BASIC_FEATURES.get("lap")(R, A, Z, H, discount=0.9)


def test_authors_state_dict_layout():
    phi = {f"feature_net.{i}.{w}" for i in (0, 1, 3, 5) for w in ("weight", "bias")}

    def net(prefix, idx=(0, 1, 3, 5)):
        return {f"{prefix}.{i}.{w}" for i in idx for w in ("weight", "bias")}

    want = {
        "lap": phi,
        "contrastive": phi | net("mu_net"),
        "autoencoder": phi | net("decoder", (0, 2, 4)),
        "svd_sr": phi | net("mu_net") | net("target_feature_net") | net("target_mu_net"),
        "transition": phi | net("forward_dynamic_net", (0, 2, 4)),
    }
    for name, keys in want.items():
        assert set(BASIC_FEATURES.get(name)(R, A, Z, H).state_dict()) == keys, name


def test_hilp_adapter_is_hilbert_features():
    torch.manual_seed(0)
    learner = HILPFeatures(R, A, Z, H, discount=0.9, expectile=0.7, mean_momentum=0.5)
    assert isinstance(learner, HilbertFeatures)
    assert set(learner.state_dict()) == set(HilbertFeatures(R, Z, H).state_dict())
    h_obs, action, h_next, h_goal, is_goal = _inputs(True)
    loss = learner.loss(h_obs, action, h_next, h_goal, is_goal)
    ref = hilbert_feature_loss(learner, h_obs, h_next, h_goal, is_goal, 0.9, 0.7)
    torch.testing.assert_close(loss.total, ref.loss)
    assert set(loss.logs) == {"phi_loss", "phi_value", "phi_advantage", "goal_reached"}
    assert loss.logs["goal_reached"].item() == pytest.approx(1 / B)
    learner.after_update()
    torch.testing.assert_close(learner.running_mean, 0.5 * ref.phi1_obs.mean(0))
    torch.testing.assert_close(learner.phi(h_obs), learner.phi1(h_obs) - learner.running_mean)
    learner.after_update()  # nothing new to fold in
    torch.testing.assert_close(learner.running_mean, 0.5 * ref.phi1_obs.mean(0))


def test_hilp_input_norm_makes_phi_blind_to_the_encodings_spread():
    """``phi_input_norm``: an encoding whose spread shrinks (the stability study's collapse)
    or shifts reaches φ standardised, so φ and its loss are what the original gives; off,
    the state dict keeps the authors' keys."""
    assert not any("input_" in k for k in HILPFeatures(R, A, Z, H).state_dict())
    torch.manual_seed(0)
    a = HILPFeatures(R, A, Z, H, input_norm=True)
    b = HILPFeatures(R, A, Z, H, input_norm=True)
    b.load_state_dict(a.state_dict())
    h_obs, action, h_next, h_goal, is_goal = _inputs(True)

    def squeezed(x):
        return 0.1 * x + 3.0

    la = a.loss(h_obs, action, h_next, h_goal, is_goal)
    lb = b.loss(squeezed(h_obs), action, squeezed(h_next), squeezed(h_goal), is_goal)
    # Equal but for the ε = 1e-5 added to the variance, 100× the squeezed one's share.
    torch.testing.assert_close(lb.total, la.total, rtol=2e-3, atol=1e-6)
    torch.testing.assert_close(b.phi(squeezed(h_next)), a.phi(h_next), rtol=2e-3, atol=2e-3)
    plain = HILPFeatures(R, A, Z, H)
    plain.load_state_dict({k: v for k, v in a.state_dict().items() if "input_" not in k})
    assert not torch.allclose(plain.phi(squeezed(h_next)), plain.phi(h_next))
    # The statistics follow the encodings after each step, at the running mean's momentum.
    before = a.input_mean.clone()
    a.loss(h_obs + 1.0, action, h_next, h_goal, is_goal)
    a.after_update()
    torch.testing.assert_close(a.input_mean, before + (1 - a.mean_momentum) * 1.0)
