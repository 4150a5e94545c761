"""The worker pool behind collect, render and relabel: results stream in, and a pool that
cannot start or loses a worker says which of the two happened and what to do."""

import math
import signal
import subprocess
import sys
import textwrap

import pytest

from srcp_gym.datasets._pool import WorkerDied, run_jobs


def test_results_arrive_in_this_process_in_and_out_of_workers():
    for workers in (0, 1):
        got = {}
        run_jobs([1.0, 4.0, 9.0], math.sqrt, workers, got.__setitem__)
        assert got == {1.0: 1.0, 4.0: 2.0, 9.0: 3.0}


def test_a_killed_worker_says_run_again():
    with pytest.raises(WorkerDied, match="killed or out of memory.*run the same command again"):
        run_jobs([signal.SIGKILL], signal.raise_signal, 1, lambda job, result: None)


SCRIPT = """
    import math
    from srcp_gym.datasets._pool import run_jobs
    run_jobs([1.0, 4.0], math.sqrt, 1, lambda job, result: None)
"""


def _run(args, stdin=None):
    return subprocess.run([sys.executable, *args], input=stdin, capture_output=True,
                          text=True, timeout=120)


def test_a_script_read_from_stdin_is_refused_before_any_worker_starts():
    out = _run(["-"], stdin=textwrap.dedent(SCRIPT))
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("ValueError: Worker processes cannot start from a script read from")
    assert "workers=0" in last


def test_an_unguarded_script_is_named_with_the_fix(tmp_path):
    script = tmp_path / "collect_all.py"
    script.write_text(textwrap.dedent(SCRIPT))
    out = _run([str(script)])
    last = out.stderr.strip().splitlines()[-1]
    assert "WorkerDied: Worker processes could not start" in last
    assert str(script) in last and "__main__" in last and "killed" not in last
    guarded = tmp_path / "guarded.py"
    guarded.write_text(textwrap.dedent(SCRIPT).replace(
        "run_jobs(", 'if __name__ == "__main__":\n    run_jobs('))
    assert _run([str(guarded)]).returncode == 0
