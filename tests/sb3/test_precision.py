"""Mixed precision: bf16 losses track fp32 on the same weights and batch, training stays
finite, the saliency mask agrees, and the precision travels with the run and the model."""

import numpy as np
import pytest
import torch
from fakes import TINY_ALGO, TINY_POLICY, make_env

from srcp_sb3 import SRCP
from srcp_sb3.common.precision import autocast, keep_fp32_boundaries
from srcp_sb3.common.saliency import guided_attribution, saliency_mask, sf_q_value
from srcp_sb3.methods import method_kwargs


def model(kind="pixels", method="srcp", precision="fp32"):
    return SRCP("CnnPolicy" if kind == "pixels" else "MlpPolicy", make_env(kind), seed=0,
                policy_kwargs=dict(TINY_POLICY), precision=precision,
                **{**method_kwargs(method), **TINY_ALGO})


@pytest.mark.parametrize("method", ["srcp", "hilp", "fb"])
def test_bf16_losses_are_close_to_fp32(method):
    a, b = model(method=method), model(method=method, precision="bf16")
    b.policy.load_state_dict(a.policy.state_dict())
    data = a.dataset.sample(a.batch_size, np.random.default_rng(0))
    la = a.train_step(a._batch_to_tensors(data))
    lb = b.train_step(b._batch_to_tensors(data))
    assert la.keys() == lb.keys()
    for key in (k for k in la if k.endswith("loss")):
        tol = 0.05 * abs(la[key]) + 0.02
        assert abs(la[key] - lb[key]) <= tol, (key, la[key], lb[key])


def test_bf16_training_stays_finite_and_is_recorded(tmp_path):
    m = model(precision="bf16")
    m.learn(4)
    assert all(np.isfinite(v) for v in m.last_losses.values())
    assert {p.dtype for p in m.policy.parameters()} == {torch.float32}  # params stay fp32
    m.save(tmp_path / "m")
    assert SRCP.load(tmp_path / "m", env=make_env("pixels")).precision == "bf16"


def test_fp16_needs_cuda():
    with pytest.raises(ValueError, match="fp16.*CUDA"):
        model(precision="fp16")
    with pytest.raises(ValueError, match="precision must be one of"):
        model(precision="int8")


def test_bf16_saliency_mask_agrees_with_fp32():
    m = model()
    p = m.policy
    data = m._batch_to_tensors(m.dataset.sample(16, np.random.default_rng(0)))
    z = torch.randn(16, m.z_dim, generator=torch.Generator().manual_seed(0))

    def mask():
        attr = guided_attribution(
            data["obs"], lambda x: sf_q_value(p.forward_map, p.encoder(x), data["action"], z),
            (p.encoder, p.forward_map))
        return saliency_mask(attr, n_frames=p.n_frames, quantile=0.9)

    full = mask()
    keep_fp32_boundaries(p, p.encoder)
    with autocast("bf16", m.device):
        low = mask()
    kept = full.bool()
    agree = (low.bool() & kept).sum() / kept.sum()
    assert agree >= 0.95, float(agree)


def test_precision_in_the_run_config_reaches_the_model(tmp_path):
    from test_cli import collect_args, pretrain_args

    from srcp_sb3.cli import main
    from srcp_sb3.runs import RunConfig, load_run_model

    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=1, steps=20)) == 0
    run = tmp_path / "run"
    assert main(pretrain_args(data, run, 3, "--precision", "bf16")) == 0
    assert RunConfig.load(run).precision == "bf16"
    assert load_run_model(run)[1].precision == "bf16"
    assert main(pretrain_args(data, run, 4, "--resume")) == 1  # fp32 is another run
    assert main(pretrain_args(data, run, 4, "--resume", "--precision", "bf16")) == 0
    assert load_run_model(run)[1].precision == "bf16"


def test_bf16_keeps_norms_and_network_outputs_in_fp32():
    m = model(precision="bf16")
    p = m.policy
    seen = {}
    ln = p.forward_map.obs_action_net[1]
    out_layer = p.forward_map.obs_action_net[3]
    ln.register_forward_hook(lambda mod, i, o: seen.update(ln_in=i[0].dtype, ln_out=o.dtype))
    out_layer.register_forward_hook(lambda mod, i, o: seen.update(linear_in=i[0].dtype))
    data = m._batch_to_tensors(m.dataset.sample(8, np.random.default_rng(0)))
    with autocast("bf16", m.device):
        h = p.encoder(data["obs"])
        f = p.forward_map(h, data["action"], torch.zeros(8, m.z_dim))
    assert h.dtype == torch.float32 and f[0].dtype == torch.float32  # outputs
    assert seen["ln_in"] == seen["ln_out"] == torch.float32  # the normalisation
    assert seen["linear_in"] == torch.float32 and out_layer.weight.dtype == torch.float32


@pytest.mark.parametrize(("flags", "expected"), [
    ({"avx2", "avx512f"}, "fp32"), ({"avx512_bf16"}, "bf16"), ({"amx_bf16", "amx_tile"}, "bf16"),
    (set(), "fp32")])
def test_auto_precision_is_bf16_only_where_the_cpu_has_it(flags, expected):
    from srcp_sb3.common.precision import resolve_precision

    cpu = torch.device("cpu")
    assert resolve_precision("auto", cpu, flags) == expected
    assert resolve_precision("fp32", cpu, {"amx_bf16"}) == "fp32"  # explicit values stay
    assert resolve_precision("bf16", cpu, set()) == "bf16"


def test_bf16_on_a_cpu_without_it_warns_once_and_native_bf16_does_not(monkeypatch, recwarn):
    import srcp_sb3.common.precision as precision

    monkeypatch.setattr(precision, "_warned", set())
    cpu = torch.device("cpu")
    precision.check_precision("bf16", cpu, {"amx_bf16"})
    assert not recwarn.list
    with pytest.warns(UserWarning, match=r"without native bf16 .*emulated.*'auto'") as seen:
        precision.check_precision("bf16", cpu, {"avx2"})
    assert len(seen) == 1 and "\n" not in str(seen[0].message)  # one line
    precision.check_precision("bf16", cpu, {"avx2"})
    assert not recwarn.list  # once per process


@pytest.mark.parametrize(("flags", "expected"), [({"avx2"}, "fp32"), ({"amx_bf16"}, "bf16")])
def test_an_auto_model_keeps_what_auto_resolved_to(monkeypatch, tmp_path, flags, expected):
    import srcp_sb3.common.hardware as hardware

    monkeypatch.setattr(hardware, "cpu_flags", lambda: flags)
    m = model(kind="states", precision="auto")
    assert m.precision == expected
    m.save(tmp_path / "m")
    assert SRCP.load(tmp_path / "m", env=make_env("states")).precision == expected


def test_auto_precision_in_the_run_config_is_recorded_resolved(monkeypatch, tmp_path):
    from test_cli import collect_args, pretrain_args

    import srcp_sb3.common.hardware as hardware
    from srcp_sb3.cli import main
    from srcp_sb3.runs import RunConfig

    monkeypatch.setattr(hardware, "cpu_flags", lambda: {"avx2"})
    data = tmp_path / "walker"
    assert main(collect_args("walker", data, episodes=1, steps=20)) == 0
    run = tmp_path / "run"
    assert main(pretrain_args(data, run, 2, "--precision", "auto")) == 0
    assert RunConfig.load(run).precision == "fp32"
    assert main(pretrain_args(data, run, 3, "--resume")) == 0  # auto was fp32: same run



def test_the_api_the_run_config_and_the_cli_share_one_default_precision():
    """`SRCP(...)`, a `RunConfig` and `srcp pretrain` without `--precision` train alike."""
    import argparse
    import inspect

    from srcp_sb3.cli import pretrain
    from srcp_sb3.constants import DEFAULT_PRECISION, PRECISION_CHOICES
    from srcp_sb3.runs import RunConfig

    cli = pretrain.add_parser(argparse.ArgumentParser().add_subparsers())
    assert inspect.signature(SRCP.__init__).parameters["precision"].default == DEFAULT_PRECISION
    assert RunConfig().precision == DEFAULT_PRECISION == cli.get_default("precision")
    assert DEFAULT_PRECISION in PRECISION_CHOICES
