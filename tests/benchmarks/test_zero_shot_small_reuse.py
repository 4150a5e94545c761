"""zero_shot_small.py reuses a run's evaluation only when it is this protocol's: a campaign
unit that resumed used to take whichever file came last by name."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import zero_shot_small  # noqa: E402

from srcp_sb3.evaluation import EVALUATION_VERSION, ZeroShotResult  # noqa: E402


def _result(path: Path, episodes: int, steps: int, version: int = EVALUATION_VERSION,
            **settings) -> Path:
    r = ZeroShotResult("srcp", "walker", "rnd", 0, "states", 10_000,
                       returns={"walk": [1.0] * episodes}, meta={"steps": steps},
                       deterministic=False, settings=settings, evaluation_version=version)
    return r.save(path)


def test_only_this_protocols_evaluation_of_the_final_model_is_reused(tmp_path):
    args = zero_shot_small.build_parser().parse_args(["--steps", "3000"])
    run = tmp_path / "run"
    (run / "eval").mkdir(parents=True)
    assert zero_shot_small.earlier_evaluation(run, args) is None
    _result(run / "eval" / "a_other_episodes.json", args.eval_episodes + 5, 3000)
    _result(run / "eval" / "b_earlier_model.json", args.eval_episodes, 1000)
    _result(run / "eval" / "c_distracted.json", args.eval_episodes, 3000,
            distraction="color_hard")
    # Older evaluation code (SRCP's sampler not yet seeded): the same model scored otherwise.
    _result(run / "eval" / "d_older_code.json", args.eval_episodes, 3000, version=1)
    assert zero_shot_small.earlier_evaluation(run, args) is None
    mine = _result(run / "eval" / "0_this_protocol.json", args.eval_episodes, 3000)
    assert zero_shot_small.earlier_evaluation(run, args) == mine
