"""A model cast to float64 trains in float64 end to end (no hard-coded float32 on the way):
every loss of the real step, o_α and the actor's actions keep the policy's dtype."""

import torch
from fakes import TINY_ALGO, TINY_POLICY, make_env
from stable_baselines3.common.logger import configure

from srcp_sb3 import SRCP


def test_float64_pipeline():
    model = SRCP("CnnPolicy", make_env("pixels"), seed=0, policy_kwargs=dict(TINY_POLICY),
                 **TINY_ALGO)
    model.set_logger(configure(None, []))
    model.policy.double()
    p, dtypes = model.policy, {}
    backward, saliency, act = model._backward, p.saliency_obs, p.actor.act

    def spy_backward(loss, retain_graph=False):
        dtypes.setdefault("losses", []).append(loss.dtype)
        backward(loss, retain_graph=retain_graph)

    def spy_saliency(*args, **kwargs):
        out = saliency(*args, **kwargs)
        dtypes["masked"] = out.dtype
        return out

    def spy_act(*args, **kwargs):
        out = act(*args, **kwargs)
        dtypes["action"] = out.dtype
        return out

    model._backward, p.saliency_obs, p.actor.act = spy_backward, spy_saliency, spy_act
    model.train(1, model.batch_size)
    assert dtypes["losses"] == [torch.float64] * 3
    assert dtypes["masked"] == dtypes["action"] == torch.float64
    assert all(q.dtype == torch.float64 for q in p.parameters())


def test_float64_step_logs_float64_losses():
    """The float64 twin check compares these logs with the authors' float64 losses: logged
    as float32 numbers they differed by 5e-8 where the computation agreed to 1e-13."""
    import numpy as np

    model = SRCP("CnnPolicy", make_env("pixels"), seed=0, policy_kwargs=dict(TINY_POLICY),
                 **TINY_ALGO)
    model.set_logger(configure(None, []))
    model.policy.double()
    batch = model._batch_to_tensors(model.dataset.sample(model.batch_size,
                                                         np.random.default_rng(0)))
    logs = model.train_step(batch)
    losses = {k: v for k, v in logs.items() if k.endswith("_loss")}
    assert len(losses) >= 3
    assert any(v != float(np.float32(v)) for v in losses.values()), losses
