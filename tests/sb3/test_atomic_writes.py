"""Every file the project writes is written atomically: a failure halfway through leaves the
old content (or nothing) at the final path, no temporary behind, and the next run works."""

import json

import numpy as np
import pytest
from fakes import TINY_ALGO, TINY_POLICY, make_env

from srcp_sb3 import SRCP


class Boom(RuntimeError):
    pass


def leftovers(folder):
    return sorted(p.name for p in folder.rglob("*") if ".tmp" in p.name)


def half_then_fail(write):
    """Wrap a writer: it writes a little of the file, then fails."""
    def broken(target, *args, **kwargs):
        if hasattr(target, "write"):
            target.write(b"half" if "b" in getattr(target, "mode", "b") else "half")
        else:
            with open(target, "wb") as f:
                f.write(b"half")
        raise Boom("disk full")
    return broken


def test_episode_files(tmp_path, monkeypatch):
    import srcp_gym.datasets.exorl as exorl

    ep = {"observation": np.zeros((3, 4), np.float32), "action": np.zeros((3, 2), np.float32)}
    monkeypatch.setattr(exorl.np, "savez_compressed", half_then_fail(None))
    with pytest.raises(Boom):
        exorl.write_episode(tmp_path, 0, ep, timestamp="20220101T000000")
    assert list(tmp_path.iterdir()) == [] or leftovers(tmp_path) == []
    assert not list(tmp_path.glob("*.npz"))
    monkeypatch.undo()
    path = exorl.write_episode(tmp_path, 0, ep, timestamp="20220101T000000")
    assert exorl.read_episode(path)["observation"].shape == (3, 4)


def test_reward_cache(tmp_path, monkeypatch):
    import srcp_gym.datasets.relabel as relabel

    relabel.save_cached_rewards(tmp_path, "f" * 40, {"walk": np.ones(3, np.float32)})
    monkeypatch.setattr(relabel.np, "savez", half_then_fail(None))
    with pytest.raises(Boom):
        relabel.save_cached_rewards(tmp_path, "f" * 40, {"walk": np.zeros(3, np.float32)})
    monkeypatch.undo()
    assert leftovers(tmp_path) == []
    np.testing.assert_array_equal(relabel.load_cached_rewards(tmp_path, "f" * 40, 3)["walk"],
                                  np.ones(3))


def test_results_configs_and_frame_meta(tmp_path, monkeypatch):
    import srcp_gym.datasets.frames as frames
    from srcp_sb3 import evaluation
    from srcp_sb3.runs import RunConfig

    evaluation.write_json_atomic(tmp_path / "r.json", {"old": 1})
    RunConfig(method="hilp").save(tmp_path)
    frames._write_json_atomic(tmp_path / "meta.json", {"old": 2})
    monkeypatch.setattr(json, "dump", lambda data, f, **kw: f.write("{half") and (_ for _ in
                                                                              ()).throw(Boom()))
    for write in (lambda: evaluation.write_json_atomic(tmp_path / "r.json", {"new": 1}),
                  lambda: RunConfig(method="fb").save(tmp_path),
                  lambda: frames._write_json_atomic(tmp_path / "meta.json", {"new": 2})):
        with pytest.raises(Boom):
            write()
    monkeypatch.undo()
    assert json.loads((tmp_path / "r.json").read_text()) == {"old": 1}
    assert RunConfig.load(tmp_path).method == "hilp"
    assert json.loads((tmp_path / "meta.json").read_text()) == {"old": 2}
    assert leftovers(tmp_path) == []


def test_checkpoints_and_models(tmp_path, monkeypatch):
    from srcp_sb3.runs import model_steps, save_atomic

    model = SRCP("MlpPolicy", make_env(), policy_kwargs=dict(TINY_POLICY), **TINY_ALGO)
    save_atomic(model, tmp_path / "model.zip")
    before = (tmp_path / "model.zip").read_bytes()
    model.learn(2)

    def broken_save(self, path, *args, **kwargs):
        with open(path if str(path).endswith(".zip") else f"{path}.zip", "wb") as f:
            f.write(b"PK half")
        raise Boom("killed")

    monkeypatch.setattr(SRCP, "save", broken_save)
    with pytest.raises(Boom):
        save_atomic(model, tmp_path / "model.zip")
    monkeypatch.undo()
    assert (tmp_path / "model.zip").read_bytes() == before and leftovers(tmp_path) == []
    save_atomic(model, tmp_path / "model.zip")  # the next save works
    assert model_steps(tmp_path / "model.zip") == 2


def test_evaluations_log_and_report(tmp_path, monkeypatch):
    from srcp_sb3 import report as report_module
    from srcp_sb3.evaluation import ZeroShotResult, ZeroShotTaskEvalCallback

    result = ZeroShotResult(method="srcp", domain="walker", dataset="d", seed=0,
                            obs_type="states", n_inference=1, returns={"walk": [1.0]})
    path = result.save(tmp_path / "res" / "r.json")
    out = tmp_path / "rep"
    report_module.write_report([path], out)
    old_md, old_png = (out / "report.md").read_text(), (out / "returns.png").read_bytes()

    import matplotlib.figure

    broken = half_then_fail(None)
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig",
                        lambda self, fname, *a, **k: broken(fname))
    with pytest.raises(Boom):
        report_module.write_report([path], out)
    monkeypatch.undo()
    assert (out / "returns.png").read_bytes() == old_png
    assert (out / "report.md").read_text() == old_md and leftovers(out) == []

    cb = ZeroShotTaskEvalCallback(None, None, ["walk"], log_path=tmp_path / "ev.npz")
    cb._timesteps, cb._returns = [1], [[[1.0]]]
    cb._save()
    monkeypatch.setattr(np, "savez", half_then_fail(None))
    cb._timesteps, cb._returns = [1, 2], [[[1.0]], [[2.0]]]
    with pytest.raises(Boom):
        cb._save()
    monkeypatch.undo()
    assert list(np.load(tmp_path / "ev.npz")["timesteps"]) == [1]
    assert leftovers(tmp_path) == []
