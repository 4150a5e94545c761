"""`srcp sweep`: grid expansion and naming, and tiny sweeps on a local Ray."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_cli import TINY, collect_args

from srcp_sb3.cli import main
from srcp_sb3.runs import RunConfig, checkpoints, model_steps, pretrain
from srcp_sb3.sweep import (
    RAY_RECORD,
    CellState,
    RayRecord,
    cell_name,
    expand_grid,
    parse_spec,
    process_start,
    report_labels,
    run_sweep,
    stop_stale_ray,
)

EVAL = {"episodes": 1, "inference_transitions": 50, "max_episode_steps": 5,
        "tasks": ["stand", "walk"]}


def tiny_spec(data: Path, **fields) -> dict:
    """A sweep table of tiny state-based walker runs; ``fields`` add axes or override."""
    return {"domain": "walker", "dataset": str(data), "obs_type": "states", "steps": 2,
            "batch_size": 16, "checkpoint_every": 2, "policy_kwargs": TINY,
            "hyperparameters": {"z_dim": 4}, "device": "cpu", "eval": dict(EVAL), **fields}


def toml_text(table: dict) -> str:
    """Enough TOML for the tests (tomllib reads; the standard library writes none)."""
    def value(v):
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return json.dumps(v)

    top = [f"{k} = {value(v)}" for k, v in table.items() if k != "eval"]
    ev = [f"{k} = {value(v)}" for k, v in table.get("eval", {}).items()]
    return "\n".join(top + ["", "[eval]"] + ev) + "\n"


# --- pure: grid and names --------------------------------------------------------------

def test_grid_expansion_and_names():
    spec = parse_spec({"method": ["srcp", "hilp"], "seed": [0, 1, 2], "domain": "walker",
                       "dataset": "/data/exorl/rnd", "eval": {"episodes": 3, "tasks": "walk"}})
    cells = expand_grid(spec)
    assert [c.name for c in cells[:4]] == ["method=srcp,seed=0", "method=srcp,seed=1",
                                           "method=srcp,seed=2", "method=hilp,seed=0"]
    assert len(cells) == 6 and len({c.name for c in cells}) == 6
    assert all(c.config.dataset == "/data/exorl/rnd" for c in cells)
    assert (cells[4].config.method, cells[4].config.seed) == ("hilp", 1)
    assert spec.eval == {"n_episodes": 3, "tasks": ["walk"]}
    # Dataset paths by their last part; dicts as k-v; everything safe in a folder name.
    assert cell_name({"dataset": "/a/b/apt", "hyperparameters": {"z_dim": 8, "lr": 1e-4},
                      "compile": True}) == \
        "dataset=apt,hyperparameters=lr-0.0001+z_dim-8,compile=true"
    assert cell_name({}) == "base"
    assert [c.name for c in expand_grid(parse_spec({"seed": 0}))] == ["base"]
    # Two dataset paths with one name: numbered, not one folder.
    names = [c.name for c in expand_grid(parse_spec({"dataset": ["/x/rnd", "/y/rnd"]}))]
    assert names == ["dataset=rnd,cell=1", "dataset=rnd,cell=2"]


def test_the_report_keeps_cells_of_other_settings_apart():
    """A sweep over steps or hyperparameters reported every cell of a method as one column,
    its settings pooled as seeds."""
    only_seeds = expand_grid(parse_spec({"method": ["srcp", "fb"], "seed": [0, 1]}))
    assert report_labels([CellState(c, Path(c.name)) for c in only_seeds]) == {}
    cells = expand_grid(parse_spec({"steps": [100, 200], "seed": [0, 1],
                                    "hyperparameters": [{"z_dim": 8}]}))
    labels = report_labels([CellState(c, Path(c.name)) for c in cells])
    assert labels[Path("steps=100,seed=1,hyperparameters=z_dim-8")] == \
        "srcp [steps=100,hyperparameters=z_dim-8]"
    assert len(set(labels.values())) == 2  # one column per budget, seeds pooled within it


def test_spec_errors(tmp_path, capsys):
    with pytest.raises(ValueError, match="unknown run field.*'methods'.*valid RunConfig"):
        parse_spec({"methods": ["srcp"]})
    with pytest.raises(ValueError, match="grid empty"):
        parse_spec({"seed": []})
    with pytest.raises(ValueError, match=r"unknown \[eval\] key.*episodez"):
        parse_spec({"eval": {"episodez": 1}})
    with pytest.raises(ValueError, match="method must be one of .*, got 'nope'"):
        expand_grid(parse_spec({"method": ["srcp", "nope"]}))
    bad = tmp_path / "bad.toml"
    bad.write_text("method = [srcp\n")
    assert main(["sweep", str(bad), "--no-progress"]) == 1
    assert "not valid TOML" in capsys.readouterr().err
    bad.write_text('seed = [0]\nmethods = "srcp"\n')
    assert main(["sweep", str(bad), "--no-progress"]) == 1
    assert "valid RunConfig fields" in capsys.readouterr().err


def test_ray_missing_says_which_extra(tmp_path, monkeypatch, capsys):
    conf = tmp_path / "s.toml"
    conf.write_text("seed = [0, 1]\n")
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    assert main(["sweep", str(conf), "--out", str(tmp_path / "sw"), "--no-progress"]) == 1
    assert "pip install 'srcp[sweep]'" in capsys.readouterr().err


# --- on a local Ray --------------------------------------------------------------------

@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def walker_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "walker"
    assert main(collect_args("walker", out, episodes=2, steps=30)) == 0
    return out


@pytest.fixture(scope="module")
def grid_sweep(local_ray, walker_data, tmp_path_factory):
    """A 2×2 grid (methods × seeds) run through the CLI with its TOML file."""
    root = tmp_path_factory.mktemp("grid")
    conf = root / "grid.toml"
    conf.write_text(toml_text(tiny_spec(walker_data, method=["srcp", "fb"], seed=[0, 1])))
    out = root / "sweep"
    assert main(["sweep", str(conf), "--out", str(out), "--no-progress",
                 "--cpus-per-run", "1"]) == 0
    return conf, out


def test_grid_completes_and_is_reported(grid_sweep):
    _, out = grid_sweep
    names = ["method=srcp,seed=0", "method=srcp,seed=1", "method=fb,seed=0", "method=fb,seed=1"]
    for name in names:
        marker = json.loads((out / name / "cell.json").read_text())
        assert marker["status"] == "done"
        result = json.loads((out / name / marker["result"]).read_text())
        assert set(result["returns"]) == {"stand", "walk"}
        assert model_steps(out / name / "model.zip") == 2
    text = (out / "report" / "report.md").read_text()
    assert "| walker | walk |" in text and "srcp" in text and "fb" in text
    status = json.loads((out / "status.json").read_text())
    assert {v["status"] for v in status.values()} == {"done"}


def test_second_sweep_does_nothing(grid_sweep, capsys):
    conf, out = grid_sweep
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*")
              if p.is_file() and p.name != "status.json" and p.name != "sweep.json"}
    assert main(["sweep", str(conf), "--out", str(out), "--no-progress"]) == 0
    assert "0 done, 4 already done" in capsys.readouterr().out
    after = {p: p.stat().st_mtime_ns for p in stamps}
    assert after == stamps  # no pretraining, no eval, no report rewritten


def test_killed_cell_resumes(local_ray, walker_data, tmp_path):
    """A cell left with config.json and a checkpoint but no done marker is resumed."""
    spec = parse_spec(tiny_spec(walker_data, steps=4, seed=[0]))
    out = tmp_path / "sweep"
    cfg = RunConfig(**{**spec.fixed, "seed": 0, "steps": 2})
    pretrain(cfg, out / "seed=0", progress_bar=False, verbose=0)  # "killed" at step 2
    (out / "seed=0" / "model.zip").unlink()  # as a kill before the end leaves it
    assert [s for s, _ in checkpoints(out / "seed=0")] == [2]
    result = run_sweep(spec, out, progress=False)
    assert result.count("done") == 1 and result.states[0].attempts == 1
    run = out / "seed=0"
    assert [s for s, _ in checkpoints(run)] == [2, 4]  # continued, not restarted
    from srcp_sb3.report import read_progress

    logged = read_progress(run)["time/total_timesteps"]
    assert list(logged) == sorted(set(logged)) and logged[-1] == 4  # continued, one log
    assert model_steps(run / "model.zip") == 4
    assert json.loads((run / "cell.json").read_text())["status"] == "done"


def test_failing_cell_is_reported_without_blocking(local_ray, walker_data, tmp_path):
    spec = parse_spec(tiny_spec(walker_data, hyperparameters=[
        {"z_dim": 4}, {"z_dim": 4, "no_such_argument": 1}]))
    out = tmp_path / "sweep"
    result = run_sweep(spec, out, retries=1, progress=False)
    good, bad = result.states
    assert good.status == "done" and good.attempts == 1
    assert bad.status == "failed" and bad.attempts == 2  # the first try and one retry
    assert "no_such_argument" in bad.error
    assert "Traceback" in (bad.folder / "error.txt").read_text()
    marker = json.loads((bad.folder / "cell.json").read_text())
    assert marker["status"] == "failed" and "no_such_argument" in marker["error"]
    assert result.report is not None and "walk" in result.report.read_text()


def test_worker_killed_mid_run_is_retried(local_ray, walker_data, tmp_path):
    """A worker process that dies (as under the OOM killer) counts as an attempt; the retry
    resumes and finishes."""
    def dies_once(folder, cfg, eval_kwargs):
        import os

        from srcp_sb3.sweep import run_cell

        flag = Path(folder) / "died"
        if not flag.exists():
            flag.parent.mkdir(parents=True, exist_ok=True)
            flag.touch()
            os._exit(9)
        return run_cell(folder, cfg, eval_kwargs)

    spec = parse_spec(tiny_spec(walker_data, seed=[0]))
    result = run_sweep(spec, tmp_path / "sweep", retries=1, progress=False, cell_fn=dies_once)
    (s,) = result.states
    assert s.status == "done" and s.attempts == 2


def test_more_gpus_than_the_cluster_has_is_refused(local_ray, walker_data, tmp_path):
    spec = parse_spec(tiny_spec(walker_data, seed=[0]))
    with pytest.raises(ValueError, match="1 gpu per run, the cluster has 0"):
        run_sweep(spec, tmp_path / "sweep", gpus_per_run=1, progress=False)


def test_sigterm_reaches_the_drivers_cleanup():
    """A terminated sweep driver runs its finally (which shuts its local Ray down) instead of
    dying at once and leaving ray:: workers behind."""
    import os
    import signal
    import time

    from srcp_sb3.sweep import sigterm_as_exit

    before = signal.getsignal(signal.SIGTERM)
    cleaned = []
    with pytest.raises(SystemExit) as stop:
        with sigterm_as_exit():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)  # the handler raises long before this ends
            finally:
                cleaned.append(True)
    assert cleaned == [True] and stop.value.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before  # restored


# --- a SIGKILLed driver: the next sweep stops the local Ray it left --------------------

needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")


def sleeper(*argv: str, ignore_sigterm: bool = False) -> subprocess.Popen:
    """A python that sleeps, with ``argv`` in its command line (``ray::...`` looks like Ray)."""
    code = "import signal, sys, time\n"
    if ignore_sigterm:  # as Ray's agents do once their raylet is gone
        code += "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
    code += "print(flush=True)\ntime.sleep(120)\n"
    p = subprocess.Popen([sys.executable, "-c", code, *argv], stdout=subprocess.PIPE)
    p.stdout.readline()  # its handler is set
    return p


def entry(p: subprocess.Popen, start: int | None = None) -> dict:
    return {"pid": p.pid, "start": process_start(p.pid) if start is None else start,
            "cmdline": ""}


@needs_proc
def test_stale_record_stops_only_its_live_ray_processes(tmp_path, capsys):
    left = sleeper("ray::IDLE")
    stubborn = sleeper("ray::DashboardAgent", ignore_sigterm=True)
    moved = sleeper("ray::other")  # the recorded pid's process ended; this one got the pid
    plain = subprocess.Popen(["sleep", "120"])  # recorded pid now a process that is not Ray
    busy = sleeper("ray::busy")  # recorded by a driver that still runs
    dead = sleeper("ray::gone")
    dead_entry = entry(dead)
    dead.kill()
    dead.wait()
    procs = [left, stubborn, moved, plain, busy]
    try:
        stale = tmp_path / RAY_RECORD.format(pid=dead.pid)
        stale.write_text(json.dumps({
            "driver": dead_entry, "session_dir": "/tmp/ray/session_x",
            "processes": [entry(left), entry(stubborn), entry(moved, process_start(moved.pid) - 1),
                          entry(plain), dead_entry]}))
        live = tmp_path / RAY_RECORD.format(pid=os.getpid())
        me = {"pid": os.getpid(), "start": process_start(os.getpid())}
        live.write_text(json.dumps({"driver": me, "processes": [entry(busy)]}))

        assert stop_stale_ray(tmp_path, grace_s=0.5) == [left.pid, stubborn.pid]
        assert left.wait(timeout=10) == -signal.SIGTERM
        assert stubborn.wait(timeout=10) == -signal.SIGKILL  # after the grace
        assert [p.poll() for p in (moved, plain, busy)] == [None] * 3
        assert not stale.exists() and live.exists()
        out = capsys.readouterr().out
        assert out == (f"Stopped 2 Ray process(es) left running by the killed sweep driver "
                       f"{dead.pid} (Ray session /tmp/ray/session_x).\n")
        assert stop_stale_ray(tmp_path) == [] and capsys.readouterr().out == ""
    finally:
        for p in procs:
            p.kill()
            p.wait()


@needs_proc
def test_driver_records_the_ray_processes_below_it(tmp_path):
    worker, other = sleeper("ray::IDLE"), subprocess.Popen(["sleep", "120"])
    try:
        record = RayRecord(tmp_path, "/tmp/ray/session_y")
        record.update()
        data = json.loads(record.path.read_text())
        assert record.path.name == f"ray-driver-{os.getpid()}.json"
        assert data["driver"] == {"pid": os.getpid(), "start": process_start(os.getpid())}
        pids = [p["pid"] for p in data["processes"]]
        assert worker.pid in pids and other.pid not in pids
        assert stop_stale_ray(tmp_path) == []  # its driver (this process) still runs
        worker.kill()
        worker.wait()
        record.update()  # the processes changed: written again
        assert worker.pid not in [p["pid"] for p in json.loads(record.path.read_text())[
            "processes"]]
        record.remove()
        assert not record.path.exists()
    finally:
        for p in (worker, other):
            p.kill()
            p.wait()


DRIVER = """
import sys, time

from srcp_sb3.sweep import parse_spec, run_sweep


def hang(folder, cfg, eval_kwargs):
    time.sleep(600)


run_sweep(parse_spec({"seed": [0]}), sys.argv[1], progress=False, report=False, cell_fn=hang,
          poll_s=0.2)
"""


@needs_proc
def test_sigkilled_driver_leaves_no_ray_processes_after_the_next_sweep(local_ray, tmp_path,
                                                                      capsys):
    """Issue 29: a SIGKILLed driver cannot shut its Ray down; the next sweep of the folder
    stops what it recorded (and only that)."""
    from srcp_sb3.sweep import _cmdline, _is_ray

    out = tmp_path / "sweep"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    driver = subprocess.Popen([sys.executable, "-c", DRIVER, str(out)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    path, procs = out / RAY_RECORD.format(pid=driver.pid), []

    def cell_recorded() -> bool:  # the worker running the cell is among the recorded
        return any(_cmdline(p["pid"]) == "ray::hang" for p in procs)

    try:
        deadline = time.time() + 180
        while time.time() < deadline and not cell_recorded():
            time.sleep(0.5)
            with contextlib.suppress(OSError, ValueError):
                procs = json.loads(path.read_text())["processes"]
        assert cell_recorded(), "the driver recorded no worker of its local Ray"
    finally:
        driver.kill()
        driver.wait()
    try:
        time.sleep(2)  # what dies with the driver has died
        lingering = [p for p in procs if _is_ray(p["pid"], p["start"])]

        def quick(folder, cfg, eval_kwargs):
            import time

            return {"status": "done", "started": time.time(), "finished": time.time()}

        result = run_sweep(parse_spec({"seed": [0]}), out, progress=False, report=False,
                           cell_fn=quick)
        assert result.count("done") == 1
        assert not [p for p in procs if _is_ray(p["pid"], p["start"])]
        assert not path.exists()
        if lingering:
            assert "left running by the killed sweep driver" in capsys.readouterr().out
    finally:
        for p in procs:
            if _is_ray(p["pid"], p["start"]):
                os.kill(p["pid"], signal.SIGKILL)
