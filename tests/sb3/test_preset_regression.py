"""Every preset's first training steps give the recorded numbers: same seeds, same batches,
same losses, on every CPU.

The recorded cases are built and trained in float64 (the default dtype set around them, so
the initial weights are drawn and orthogonalised in float64 too; float batches follow the
policy's dtype). float32 results differ between CPU families: AVX2 and AVX-512 kernels sum
in other orders, float32 ``randn`` has its own AVX2 path, and the orthogonal init's QR
differs, by up to 1e-3 relative at step 0. In float64
those differences sit near 1e-12, so ``RTOL`` holds on every CPU and still catches a
one-line change to a loss (``tests/mutation.py`` plants some). The pixel cases train on
frames drawn by numpy's PCG64 instead of rendered ones, so no renderer enters the numbers;
uint8 frames are exact in float64, so the pixel path is as strict as the state path. The
state data come from MuJoCo; their fingerprint is recorded too, so a machine whose physics
differ says so instead of failing on a loss.

Regenerate only on purpose (a change that is meant to alter training):
``python tests/sb3/test_preset_regression.py --record``.
"""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from fakes import (  # noqa: E402
    TINY_ALGO,
    TINY_POLICY,
    float64_default,
    make_env,
    synthetic_pixel_dataset,
    tiny_state_dataset,
)

from srcp_sb3 import SRCP  # noqa: E402
from srcp_sb3.methods import method_kwargs  # noqa: E402

RECORD = Path(__file__).parent / "data" / "preset_losses.json"
CASES = [("srcp", "states"), ("hilp", "states"), ("fb", "states"), ("srcp_fb", "states"),
         ("srcp_no_se", "states"), ("srcp_no_cp", "states"), ("srcp", "pixels"),
         ("hilp", "pixels")]
STEPS = 5
# Measured on an AMD EPYC (AVX2): ATen's AVX2 and default kernels, MKL's own path and its
# CBWR=COMPATIBLE one, 1 and 2 threads all give the same float64 losses (difference 0.0),
# where the same variants differ by up to 2e-5 in float32. The margin is for other CPU
# families; a mutated loss moves the numbers by 1e-3 or more.
RTOL, ATOL = 1e-6, 1e-9


def dataset(kind: str):
    return synthetic_pixel_dataset() if kind == "pixels" else tiny_state_dataset()


def fingerprint(ds) -> str:
    """sha256 of the arrays the batches are drawn from."""
    h = hashlib.sha256()
    for arr in (ds._obs, ds._actions):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def losses(method: str, kind: str) -> list[dict[str, float]]:
    with float64_default():
        return _losses(method, kind)


def _losses(method: str, kind: str) -> list[dict[str, float]]:
    from stable_baselines3.common.logger import configure

    torch.manual_seed(0)
    kwargs = {**method_kwargs(method), **TINY_ALGO, "seed": 0,
              "policy_kwargs": dict(TINY_POLICY)}
    if kind == "pixels":
        model = SRCP("CnnPolicy", make_env("pixels", dataset=dataset(kind)), **kwargs)
    else:
        model = SRCP("MlpPolicy", None, dataset=dataset(kind), **kwargs)
    assert {p.dtype for p in model.policy.parameters()} == {torch.float64}
    model.set_logger(configure(None, []))
    out = []
    for _ in range(STEPS):
        model.train(1, model.batch_size)
        out.append(dict(model.last_losses))
    return out


def test_a_double_policy_trains_in_float64():
    from stable_baselines3.common.logger import configure

    from srcp_sb3.common.torch_utils import param_dtype

    model = SRCP("MlpPolicy", None, dataset=tiny_state_dataset(),
                 **{**TINY_ALGO, "seed": 0, "policy_kwargs": dict(TINY_POLICY)})
    model.policy.double()  # the optimisers hold the same Parameter objects
    model.set_logger(configure(None, []))
    batch = model._batch_to_tensors(model._draw_batch(model.batch_size))
    assert {t.dtype for t in batch.values() if t.is_floating_point()} == {torch.float64}
    model.train(1, model.batch_size)
    assert param_dtype(model.policy) == torch.float64
    assert all(np.isfinite(v) for v in model.last_losses.values())


@pytest.mark.parametrize("kind", ["states", "pixels"])
def test_the_regression_data_are_the_recorded_ones(kind):
    recorded = json.loads(RECORD.read_text())["fingerprints"][kind]
    assert fingerprint(dataset(kind)) == recorded, (
        f"the tiny {kind} dataset differs from the one the losses were recorded on "
        "(MuJoCo or numpy gives other numbers on this machine): the loss comparison "
        "below says nothing until this holds")


@pytest.mark.parametrize(("method", "kind"), CASES)
def test_preset_losses_match_the_recorded_ones(method, kind):
    recorded = json.loads(RECORD.read_text())["losses"][f"{method}/{kind}"]
    now = losses(method, kind)
    assert len(now) == len(recorded) == STEPS
    for step, (a, b) in enumerate(zip(now, recorded, strict=True)):
        assert a.keys() == b.keys(), (step, sorted(set(a) ^ set(b)))
        for key in a:
            np.testing.assert_allclose(a[key], b[key], rtol=RTOL, atol=ATOL,
                                       err_msg=f"{method}/{kind} step {step} {key}")


def record(path: Path = RECORD) -> None:
    data = {"dtype": "float64",
            "fingerprints": {k: fingerprint(dataset(k)) for k in ("states", "pixels")},
            "losses": {f"{m}/{k}": losses(m, k) for m, k in CASES}}
    path.write_text(json.dumps(data, indent=1, sort_keys=True))
    print(f"recorded {len(data['losses'])} cases in {path}")


def max_relative_difference(path: Path) -> float:
    """Largest relative difference between the losses of this process and ``path``'s."""
    other = json.loads(path.read_text())["losses"]
    worst = 0.0
    for m, k in CASES:
        for a, b in zip(losses(m, k), other[f"{m}/{k}"], strict=True):
            for key in a:
                worst = max(worst, abs(a[key] - b[key]) / max(abs(b[key]), ATOL / RTOL))
    return worst


if __name__ == "__main__":
    if "--record" in sys.argv:
        record(Path(sys.argv[sys.argv.index("--record") + 1])
               if len(sys.argv) > sys.argv.index("--record") + 1 else RECORD)
    elif "--compare" in sys.argv:
        print(f"max relative difference: {max_relative_difference(Path(sys.argv[-1])):.3g}")
