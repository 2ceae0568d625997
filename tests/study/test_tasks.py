"""The study's task runner (study/tasks.py): the serial run's results on a pool and on Dask,
dependencies, resume, failures, a killed worker's task rerun, and no orphans when the driver
is ended by SIGTERM or killed outright. The task functions are module level (pickled to the
spawned workers) and light: files and sleeps, no simulation."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from drake_polish.errors import InputError
from drake_polish.study.tasks import Backend, Task, run_tasks, shared_pool

TESTS_DIR = Path(__file__).resolve().parent


def square_into(arg):
    """(value, path of the input it waits for or "", out path): writes value^2 + input."""
    value, source, out = arg
    extra = json.loads(Path(source).read_text()) if source else 0
    Path(out).write_text(json.dumps(value * value + extra))
    return value * value + extra


def fails(arg):
    raise RuntimeError(f"bad {arg}")


def dies_once(marker):
    """Kills its own worker process the first time (the marker says it was tried)."""
    marker = Path(marker)
    if not marker.exists():
        marker.write_text("tried")
        os.kill(os.getpid(), signal.SIGKILL)
    return "second time lucky"


def chain(tmp_path: Path, n=5) -> list[Task]:
    """Task k reads task k-1's file: only the dependency order gives the right numbers."""
    tasks = []
    for k in range(n):
        source = str(tmp_path / f"t{k - 1}.json") if k else ""
        after = (f"t{k - 1}",) if k else ()
        tasks.append(Task(f"t{k}", square_into, (k, source, str(tmp_path / f"t{k}.json")), after=after))
    # Two independent ones beside the chain, submitted first.
    tasks = [Task(f"x{k}", square_into, (10 + k, "", str(tmp_path / f"x{k}.json"))) for k in range(2)] + tasks
    return tasks


def expected_chain(n=5) -> list[int]:
    values, acc = [], 0
    for k in range(n):
        acc = k * k + acc
        values.append(acc)
    return values


@pytest.mark.parametrize("workers", [1, 2])
def test_dependencies_give_the_serial_results(tmp_path, workers):
    results = {}
    summary = run_tasks(
        chain(tmp_path), Backend(workers=workers), on_result=lambda t, r: results.update({t.key: r}), progress=False
    )
    assert [results[f"t{k}"] for k in range(5)] == expected_chain()
    assert (results["x0"], results["x1"]) == (100, 121)
    assert summary.completed and summary.missing == 0 and not summary.failures
    order = summary.completed
    assert all(order.index(f"t{k - 1}") < order.index(f"t{k}") for k in range(1, 5))


def test_finished_tasks_are_not_run_and_their_dependents_are(tmp_path):
    tasks = chain(tmp_path, n=3)
    for t in tasks[:3]:  # x0, x1, t0 already on disk: t1 reads t0's file
        square_into(t.arg)
        t.finished = True
        t.fn = fails  # would fail if run
    summary = run_tasks(tasks, Backend(workers=2), progress=False)
    assert summary.skipped == 3 and sorted(summary.completed) == ["t1", "t2"] and not summary.failures
    assert json.loads((tmp_path / "t2.json").read_text()) == expected_chain(3)[-1]


def test_a_failure_stops_only_what_waits_for_it(tmp_path):
    tasks = chain(tmp_path, n=4)
    tasks[3] = Task("t1", fails, "t1", after=("t0",))  # t2, t3 wait for it
    summary = run_tasks(tasks, Backend(workers=2), progress=False)
    assert sorted(summary.completed) == ["t0", "x0", "x1"]
    assert summary.failures["t1"]["error"] == "RuntimeError: bad t1"
    assert "t1 failed" in summary.failures["t2"]["error"] and "t2 failed" in summary.failures["t3"]["error"]


def nap(arg):
    time.sleep(0.3)
    return arg


@pytest.mark.slow
def test_a_task_that_becomes_ready_goes_ahead_of_those_listed_after_it():
    """Only a worker's worth is submitted: "late" (listed first, waiting for "a") starts as
    soon as "a" is done, not after the six queued behind it."""
    tasks = [Task("late", nap, "late", after=("a",)), Task("a", nap, "a")] + [Task(f"b{k}", nap, k) for k in range(6)]
    order = run_tasks(tasks, Backend(workers=2), progress=False).completed
    assert order.index("late") < order.index("b4"), order


def test_bad_task_lists_are_refused(tmp_path):
    with pytest.raises(ValueError, match="unique"):
        run_tasks([Task("a", fails, 1), Task("a", fails, 2)], Backend(), progress=False)
    with pytest.raises(ValueError, match="unknown tasks"):
        run_tasks([Task("a", fails, 1, after=("b",))], Backend(), progress=False)
    with pytest.raises(InputError, match="--workers"):
        Backend(workers=0)


@pytest.mark.slow
def test_a_killed_local_worker_s_task_is_rerun(tmp_path):
    tasks = [Task("dies", dies_once, str(tmp_path / "marker"))] + chain(tmp_path, n=3)
    results = {}
    summary = run_tasks(tasks, Backend(workers=2), on_result=lambda t, r: results.update({t.key: r}), progress=False)
    assert results["dies"] == "second time lucky" and summary.reruns >= 1
    assert not summary.failures and [results[f"t{k}"] for k in range(3)] == expected_chain(3)


def worker_pid(_):
    time.sleep(0.5)  # long enough that two submitted at once run on two workers
    return os.getpid()


@pytest.mark.slow
def test_a_shared_pool_keeps_its_workers_between_calls_and_ends_them(tmp_path):
    def pids(n=6):
        got = set()
        tasks = [Task(f"p{k}", worker_pid, k) for k in range(n)]
        run_tasks(tasks, Backend(workers=2), on_result=lambda t, r: got.add(r), progress=False)
        return got

    with shared_pool():
        first, second = pids(), pids()
        assert os.getpid() not in first and len(first) == 2 and second == first  # the same two processes
        # a worker killed inside the block: its task is rerun on a new pool, which the next call keeps
        tasks = [Task("dies", dies_once, str(tmp_path / "marker"))] + chain(tmp_path, n=3)
        summary = run_tasks(tasks, Backend(workers=2), progress=False)
        assert not summary.failures and summary.reruns >= 1
        third = pids()
        assert third.isdisjoint(first) and len(third) == 2 and pids() == third
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in first | third) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in first | third)
    assert pids().isdisjoint(third)  # outside a block: a pool a call


@pytest.mark.slow
def test_the_same_results_on_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        results = {}
        run_tasks(
            chain(tmp_path), Backend(scheduler=c), on_result=lambda t, r: results.update({t.key: r}), progress=False
        )
    assert [results[f"t{k}"] for k in range(5)] == expected_chain()


DRIVER = textwrap.dedent(
    """
    import os, sys, time
    sys.path.insert(0, {tests!r})
    from drake_polish.study.tasks import Backend, Task, run_tasks
    from test_tasks import sleep_and_record
    if __name__ == "__main__":
        out = {out!r}
        tasks = [Task(f"s{{k}}", sleep_and_record, os.path.join(out, f"s{{k}}.pid")) for k in range(2)]
        run_tasks(tasks, Backend(workers=2), progress=False)
    """
)


def sleep_and_record(path):
    Path(path).write_text(str(os.getpid()))
    time.sleep(120)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead for our purpose (its parent, the ended driver, did not reap it).
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(") ")[1][0] != "Z"


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_an_ended_driver_leaves_no_worker_running(tmp_path, sig):
    """SIGTERM: the driver's cleanup ends its workers; SIGKILL (no cleanup): the workers see
    their parent gone and end themselves within a poll."""
    script = tmp_path / "driver.py"
    script.write_text(DRIVER.format(tests=str(TESTS_DIR), out=str(tmp_path)))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pid_files = [tmp_path / f"s{k}.pid" for k in range(2)]
    deadline = time.monotonic() + 120
    while not all(p.is_file() and p.read_text() for p in pid_files):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline, "the workers did not start"
        time.sleep(0.2)
    workers = [int(p.read_text()) for p in pid_files]
    assert all(_alive(w) for w in workers)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    deadline = time.monotonic() + 30
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} outlived their driver ({sig.name})"
    if sig == signal.SIGTERM:
        assert proc.returncode != 0 and "KeyboardInterrupt" in proc.stderr.read()
