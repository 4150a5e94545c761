"""The φ/ψ stability diagnostics: what they log, and that logging them changes no training."""

import csv
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from fakes import TINY_ALGO, TINY_POLICY, tiny_state_dataset  # noqa: E402

from srcp_sb3 import SRCP  # noqa: E402
from srcp_sb3.analysis.stability import (  # noqa: E402
    COLUMNS,
    StabilityDiagnostics,
    probe_batch,
    representation_diagnostics,
)

DATA = tiny_state_dataset()


def tiny(**kw) -> SRCP:
    torch.manual_seed(0)
    return SRCP("MlpPolicy", None, dataset=DATA, prefetch=False,
                **{**TINY_ALGO, "seed": 0, "policy_kwargs": dict(TINY_POLICY), **kw})


def test_the_callback_logs_every_quantity_and_leaves_training_as_it_was(tmp_path):
    plain, logged = tiny(), tiny()
    plain.learn(6, progress_bar=False)
    path = tmp_path / "diag.csv"
    logged.learn(6, callback=StabilityDiagnostics(path, every=2, probe_size=32),
                 progress_bar=False)
    # Its probe draws and passes touch no training state.
    for (name, a), b in zip(plain.policy.named_parameters(), logged.policy.parameters(),
                            strict=True):
        assert torch.equal(a, b), name
    for (name, a), b in zip(plain.policy.named_buffers(), logged.policy.buffers(), strict=True):
        assert torch.equal(a, b), name
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [2, 4, 6]
    assert list(rows[0]) == ["step", *COLUMNS]
    for key in COLUMNS:  # a HILP-feature SRCP has every one, drift from the second row on
        values = [float(r[key]) for r in rows[1:]]
        assert np.all(np.isfinite(values)), key


def test_a_resumed_run_appends_to_its_file_and_a_foreign_file_is_left_alone(tmp_path):
    path = tmp_path / "diag.csv"
    model = tiny()
    model.learn(2, callback=StabilityDiagnostics(path, every=2, probe_size=32),
                progress_bar=False)
    model.learn(2, callback=StabilityDiagnostics(path, every=2, probe_size=32),
                progress_bar=False, reset_num_timesteps=False)
    with open(path, newline="") as f:
        assert [int(r["step"]) for r in csv.DictReader(f)] == [2, 4]
    other = tmp_path / "other.csv"
    other.write_text("step,h_norm\n10,1.0\n")  # an older version's columns, or not ours
    with pytest.raises(ValueError, match="other columns .*step, h_norm"):
        model.learn(2, callback=StabilityDiagnostics(other, every=2), progress_bar=False)
    assert other.read_text() == "step,h_norm\n10,1.0\n"


def test_diagnostics_by_hand_on_a_fixed_probe():
    model = tiny()
    probe = probe_batch(model, 32)
    values, h = representation_diagnostics(model, probe)
    with torch.no_grad():
        want = model.policy.encoder(probe["obs"])
    assert torch.equal(h, want)
    assert values["h_norm"] == torch.linalg.vector_norm(want, dim=-1).mean().item()
    assert values["h_dim_var"] == want.var(dim=0).mean().item()
    assert np.isnan(values["h_drift"])  # nothing to compare with yet
    again, _ = representation_diagnostics(model, probe, previous_h=h)
    assert again["h_drift"] == 0.0  # the same weights, the same probe
    assert values["adv_weight"] == 0.5  # the authors' expectile 0.5 weighs every sample alike
    # V1 = −‖φ1(s) − φ1(g)‖ ≤ 0: the relative TD error is the TD error over −mean V1
    assert values["value"] < 0
    assert values["td_relative"] == pytest.approx(values["td_error"] / -values["value"],
                                                  rel=1e-6)


def test_with_phi_input_norm_phi_is_diagnosed_on_what_it_reads():
    model = tiny(phi_input_norm=True)
    model.learn(3, progress_bar=False)  # the input statistics leave their start
    feats = model.policy.representation.features
    assert bool(feats.input_seen) and not torch.allclose(feats.input_var,
                                                         torch.ones_like(feats.input_var))
    probe = probe_batch(model, 32)
    values, h = representation_diagnostics(model, probe)
    with torch.no_grad():
        want = model.policy.encoder(probe["obs"])
        phi1 = feats.phi1(feats.phi_input(want))
    assert torch.equal(h, want)  # the drift is the encoder's, not the standardised input's
    assert values["phi_norm"] == phi1.norm(dim=-1).mean().item()
