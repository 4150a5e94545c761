"""Each loss of the real training step (``SRCP._train_step``) trains only its own parts:
SRCP's encoder learns only from the dynamics loss, the baselines' only from the SR losses,
the actor never reaches the encoder or ψ/F, and the saliency pass leaves every ``.grad``
alone. A spy on ``_backward`` records, after each backward, who received gradient."""

import numpy as np
import pytest
import torch
from fakes import TINY_ALGO, TINY_POLICY, make_env
from stable_baselines3.common.logger import configure

from srcp_sb3 import SRCP
from srcp_sb3.methods import method_kwargs


def parts(model: SRCP) -> dict[str, torch.nn.Module]:
    p = model.policy
    rep = p.representation
    return {"encoder": p.encoder, "objective": p.objective, "forward_map": rep.forward_map,
            "features": getattr(rep, "features", None) or rep.backward_map, "actor": p.actor}


def with_grad(module: torch.nn.Module) -> bool:
    return any(q.grad is not None and bool(q.grad.abs().sum() > 0) for q in module.parameters())


def one_step(method: str) -> list[tuple[set[str], set[str]]]:
    """For each backward of one training step: (who had gradient before, who has after)."""
    model = SRCP("CnnPolicy", make_env("pixels"), seed=0, policy_kwargs=dict(TINY_POLICY),
                 **method_kwargs(method), **TINY_ALGO)
    model.set_logger(configure(None, []))
    original, seen = model._backward, []

    def spy(loss, retain_graph=False):
        before = {k for k, m in parts(model).items() if with_grad(m)}
        original(loss, retain_graph=retain_graph)
        seen.append((before, {k for k, m in parts(model).items() if with_grad(m)}))

    model._backward = spy
    model.train(1, model.batch_size)
    assert all(np.isfinite(v) for v in model.last_losses.values())
    return seen


def test_srcp_trains_the_encoder_only_through_the_dynamics_loss():
    (pre, dyn), (_, rep), (_, act) = one_step("srcp")
    assert pre == set()  # the guided saliency pass of o_α leaves .grad alone
    assert dyn == {"encoder", "objective"}
    assert rep == {"forward_map", "features"}  # detached encodings: f is not reached
    assert act == {"actor"}  # ψ frozen inside Q, h detached


@pytest.mark.parametrize("method", ["hilp", "fb"])
def test_baselines_train_the_encoder_through_their_sr_losses(method):
    (pre, rep), (_, act) = one_step(method)
    assert pre == set()
    assert rep == {"encoder", "forward_map", "features"}
    assert act == {"actor"}


def test_the_cheetah_variant_trains_the_encoder_with_both():
    (_, dyn), (_, rep), (_, act) = one_step("srcp_cheetah")
    assert dyn == {"encoder", "objective"}
    # The encoder's step waits for the SR losses, so its gradient now holds both.
    assert rep == {"encoder", "objective", "forward_map", "features"}
    assert act == {"actor"}
