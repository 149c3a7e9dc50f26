"""core.forked and the planner's robustness stage shared over processes: same results as one process."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from core import forked, plan
from core.examples import example_task

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


#: Set in the fresh interpreter that `elsewhere` starts.
_ALONE = "TASKGRASP_TEST_FORKED_ALONE"


def elsewhere(request: pytest.FixtureRequest) -> bool:
    """Run this test in a fresh interpreter when this one runs other threads, where nothing forks.

    In the whole suite, other modules' session services keep threads (log pumps, Playwright)
    alive in the pytest process. Returns True when the test ran (and passed) there: the caller
    returns at once; False means run it here.
    """
    if forked.can_fork() or os.environ.get(_ALONE):
        return False
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", request.node.nodeid]
    run = subprocess.run(command, cwd=Path(__file__).resolve().parents[1], env={**os.environ, _ALONE: "1"},
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"in a fresh interpreter:\n{run.stdout[-4000:]}\n{run.stderr[-2000:]}"
    return True


def _square_and_pid(k: int) -> tuple[int, int]:
    return k * k, os.getpid()


def test_jobs_are_shared_round_robin_and_yielded_in_order(request) -> None:
    if elsewhere(request):
        return
    assert forked.can_fork(), "the test process runs other threads: nothing here would fork"
    with forked.RoundRobin(_square_and_pid, 7, 3) as results:
        got = list(results)
    assert [v for v, _ in got] == [k * k for k in range(7)]
    pids = [pid for _, pid in got]
    assert {pids[k] for k in range(0, 7, 3)} == {os.getpid()}
    assert len({pids[1], pids[2], os.getpid()}) == 3  # two forked copies
    assert pids[4] == pids[1] and pids[5] == pids[2]


def test_a_copy_that_dies_leaves_its_jobs_to_this_process(request) -> None:
    if elsewhere(request):
        return
    def work(k: int) -> int:
        if forked._IN_COPY and k == 3:
            os._exit(9)  # killed mid-way: job 1 was delivered, 3 and 5 were not
        return k + 100

    with forked.RoundRobin(work, 6, 2) as results:
        assert list(results) == [100, 101, 102, 103, 104, 105]


def test_an_error_in_a_copy_is_raised_here(request) -> None:
    if elsewhere(request):
        return
    def work(k: int) -> int:
        if k == 3:
            raise ValueError("job 3 cannot be done")
        return k

    with pytest.raises(ValueError, match="job 3"), forked.RoundRobin(work, 6, 2) as results:
        list(results)


def test_leaving_early_kills_and_reaps_the_copies(request) -> None:
    if elsewhere(request):
        return
    rr = forked.RoundRobin(_square_and_pid, 50, 2)
    with rr as results:
        next(results)
        pids = [pid for pid, _ in rr._copies.values()]
    assert len(pids) == 1
    with pytest.raises(ChildProcessError):  # reaped: no zombie left behind
        os.waitpid(pids[0], os.WNOHANG)


def test_no_fork_while_other_threads_run() -> None:
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        rr = forked.RoundRobin(_square_and_pid, 4, 2)
        with rr as results:
            assert {pid for _, pid in results} == {os.getpid()}
        assert rr.workers == 1
    finally:
        stop.set()
        thread.join()


def _without_timings(result) -> dict:
    data = result.model_dump(mode="json")
    data["stats"].pop("seconds")
    data["stats"].pop("total_seconds")
    return data


@pytest.mark.parametrize("name", ["tweezers", "spray_bottle"])
def test_plan_on_several_processes_equals_the_one_process_plan(name: str, monkeypatch, request) -> None:
    if elsewhere(request):
        return
    used = []
    original = forked.RoundRobin.__enter__

    def spy(self):
        used.append(self.workers)
        return original(self)

    monkeypatch.setattr(forked.RoundRobin, "__enter__", spy)
    spec = {**example_task(name), "sampling": {"num_grasps": 60}, "robustness": {"num_perturbations": 30}}
    one = _without_timings(plan(f"example:{name}", spec, workers=1))
    for workers in (2, 3):
        assert _without_timings(plan(f"example:{name}", spec, workers=workers)) == one
    assert used == [1, 2, 3]
    assert len(one["grasps"]) > 25  # more than one chunk to share out


_CLI_RECORDING_WORKERS = """
import sys
from core import forked
used = []
enter = forked.RoundRobin.__enter__
def spy(self):
    used.append(self.workers)
    return enter(self)
forked.RoundRobin.__enter__ = spy
from api.cli import main
code = main(sys.argv[1:])
print("workers used:", used, file=sys.stderr)
sys.exit(code)
"""


def test_taskgrasp_plan_shares_the_robustness_stage_over_the_cores(tmp_path) -> None:
    """The CLI's progress bar must not start a thread (it would keep the plan on one core)."""
    out = tmp_path / "result.json"
    env = {**os.environ, "TASKGRASP_PLAN_WORKERS": "2"}
    proc = subprocess.run([sys.executable, "-c", _CLI_RECORDING_WORKERS, "plan", "example:tweezers",
                           "--out", str(out)], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert "workers used: [2]" in proc.stderr, proc.stderr[-2000:]
    assert out.is_file()
