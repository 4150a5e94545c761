"""Models saved by the release before the component refactor still load and act the same."""

from pathlib import Path

import numpy as np
import pytest

from srcp_sb3 import SRCP

DATA = Path(__file__).parent / "data" / "release_models"
NAMES = ["srcp_states", "fb_states", "hilp_pixels"]


@pytest.mark.parametrize("name", NAMES)
def test_a_model_saved_before_the_refactor_loads_and_acts_the_same(name):
    expected = np.load(DATA / f"{name}_expected.npz")
    model = SRCP.load(DATA / f"{name}.zip", device="cpu")
    # Saved before phi_targets_in_loss existed: it trained with the targets moved after the
    # step, and so it resumes, whatever today's default.
    assert model.phi_targets_in_loss is False
    features = getattr(model.policy.representation, "features", None)  # FB's B has none
    assert getattr(features, "targets_in_loss", False) is False
    np.testing.assert_allclose(model.basic_features(expected["obs"]).numpy(),
                               expected["features"], rtol=1e-5, atol=1e-6)
    model.set_skill(expected["z"])
    action, _ = model.predict(expected["obs"], deterministic=True)
    np.testing.assert_allclose(action, expected["action"], rtol=1e-5, atol=1e-6)
