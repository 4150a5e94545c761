"""Every preset's first training steps give the numbers recorded from the code before the
component refactor (issue 13): same seeds, same batches, losses equal to float32 rounding.

Regenerate only on purpose (a change that is meant to alter training):
``python tests/sb3/test_preset_regression.py --record``.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from fakes import TINY_ALGO, TINY_POLICY, make_env, tiny_state_dataset  # noqa: E402

from srcp_sb3 import SRCP  # noqa: E402
from srcp_sb3.methods import method_kwargs  # noqa: E402

RECORD = Path(__file__).parent / "data" / "preset_losses.json"
CASES = [("srcp", "states"), ("hilp", "states"), ("fb", "states"), ("srcp_fb", "states"),
         ("srcp_no_se", "states"), ("srcp_no_cp", "states"), ("srcp", "pixels"),
         ("hilp", "pixels")]
STEPS = 5


def losses(method: str, kind: str) -> list[dict[str, float]]:
    from stable_baselines3.common.logger import configure

    torch.manual_seed(0)
    kwargs = {**method_kwargs(method), **TINY_ALGO, "seed": 0,
              "policy_kwargs": dict(TINY_POLICY)}
    if kind == "pixels":
        model = SRCP("CnnPolicy", make_env("pixels"), **kwargs)
    else:
        model = SRCP("MlpPolicy", None, dataset=tiny_state_dataset(), **kwargs)
    model.set_logger(configure(None, []))
    out = []
    for _ in range(STEPS):
        model.train(1, model.batch_size)
        out.append(dict(model.last_losses))
    return out


@pytest.mark.parametrize(("method", "kind"), CASES)
def test_preset_losses_match_the_recorded_ones(method, kind):
    recorded = json.loads(RECORD.read_text())[f"{method}/{kind}"]
    now = losses(method, kind)
    assert len(now) == len(recorded) == STEPS
    for step, (a, b) in enumerate(zip(now, recorded, strict=True)):
        assert a.keys() == b.keys(), (step, sorted(set(a) ^ set(b)))
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-4, atol=1e-6,
                                       err_msg=f"{method}/{kind} step {step} {key}")


if __name__ == "__main__" and "--record" in sys.argv:
    data = {f"{m}/{k}": losses(m, k) for m, k in CASES}
    RECORD.write_text(json.dumps(data, indent=1, sort_keys=True))
    print(f"recorded {len(data)} cases in {RECORD}")
