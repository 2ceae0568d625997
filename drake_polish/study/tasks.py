"""The study's task runner: one way to run a study's independent computations (episodes,
trainings, closed-loop evaluations) on a local process pool or a Dask cluster.

    backend = Backend(workers=2)                       # or Backend(scheduler="tcp://HOST:8786")
    tasks = [Task("train pmnn", train_one, job, after=("collect dataset1",)), ...]
    summary = run_tasks(tasks, backend, desc="train", on_result=write_it)

What it guarantees, whatever the back end:
- **Resume**: a task built `finished=True` (its artefact is on disk) is counted, never run;
  every artefact a task writes is written atomically, by the task or by `on_result` on the
  driver, so a stopped study loses only what was running.
- **The serial run's results**: every task is a pure function of its argument (its seeds
  inside), so the order and place it runs in change nothing.
- **Dependencies and order**: a task starts as soon as the tasks named in `after` have
  finished (in this call or, `finished`, before it), so one stage's tasks start while
  another's still run and both cores stay busy across a stage boundary. Of the ready tasks the
  earliest in the list goes first: only as many are submitted as there are workers, so a task
  that becomes ready is not queued behind the rest. A task after a failed one is not run (it
  is recorded as failed, naming the one it waited for).
- **A lost worker's task is rerun**: Dask reschedules it itself; a local worker process that
  dies (killed, out of memory) breaks the pool, and the tasks it held are resubmitted to a
  new pool, each at most `retries` times.
- **No orphans**: SIGTERM on the driver is taken as Ctrl-C; both cancel what has not started,
  terminate the local pool's processes and re-raise, keeping everything written. A local
  worker also ends itself if its driver dies without a word (SIGKILL): it watches its parent.
- **Progress** on the driver: one tqdm bar a call.
- **Warm workers across calls**: inside `shared_pool()` (every `drake-polish` command runs in
  one) the local runs share one process pool, so a study's stages (a gain search's
  iterations, its held-out passes) reuse workers that have imported the stack and hold
  what they cached (the approaches of sim.approach.cached_approach) instead of spawning
  new ones per call.

A Dask worker needs drake_polish installed and the run directory at the driver's path (a
shared file system); what it computes is pickled to it (`fn` must be a module-level function).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from tqdm.auto import tqdm

from drake_polish.errors import InputError

PARENT_POLL_S = 1.0  # how often a local worker checks that its driver is alive


@dataclass(frozen=True)
class Backend:
    """Where tasks run: `scheduler` (a Dask scheduler's address, "tcp://HOST:PORT", or
    anything dask.distributed.Client accepts) or else `workers` local processes (1: in the
    driver's own process, no pool)."""

    workers: int = 1
    scheduler: Any = None

    def __post_init__(self):
        if self.scheduler is None and int(self.workers) < 1:
            raise InputError("--workers", f"must be >= 1 (got {self.workers})")

    def describe(self) -> str:
        return f"dask {self.scheduler}" if self.scheduler is not None else f"{self.workers} local worker(s)"

    def capped(self, n_tasks: int) -> "Backend":
        """No more local processes than tasks."""
        if self.scheduler is not None:
            return self
        return Backend(workers=max(1, min(int(self.workers), int(n_tasks))))


@dataclass
class Task:
    """One computation: fn(arg), on whichever worker; `after` names the tasks whose artefacts
    it reads; `finished` says its artefact is already there (resume)."""

    key: str
    fn: Callable[[Any], Any]
    arg: Any
    after: tuple[str, ...] = ()
    finished: bool = False


@dataclass
class TaskSummary:
    requested: int = 0
    skipped: int = 0  # finished before this call
    completed: list[str] = field(default_factory=list)  # in completion order
    failures: dict[str, dict] = field(default_factory=dict)  # key -> {"error", "traceback"}
    reruns: int = 0  # tasks resubmitted after their local worker died
    elapsed_s: float = 0.0
    interrupted: bool = False
    backend: str = ""

    @property
    def missing(self) -> int:
        return self.requested - self.skipped - len(self.completed)


# ---------------------------------------------------------------------------------------
# Executors


def _local_pool(workers: int) -> cf.ProcessPoolExecutor:
    """A local process pool ("spawn": the simulation stack is not fork-safe with threads
    running) whose workers end with their driver."""
    return cf.ProcessPoolExecutor(
        max_workers=max(1, int(workers)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_watch_parent,
        initargs=(os.getpid(),),
    )


class _SharedPool:
    """The pool of a shared_pool() block: opened at its first use, grown (replaced) when a
    call asks for more workers than it has, dropped when broken or interrupted."""

    def __init__(self):
        self.executor: cf.ProcessPoolExecutor | None = None
        self.workers = 0

    def get(self, workers: int) -> cf.ProcessPoolExecutor:
        if self.executor is not None and self.workers < workers:
            self.executor.shutdown(wait=True)
            self.executor = None
        if self.executor is None:
            self.executor, self.workers = _local_pool(workers), int(workers)
        return self.executor

    def drop(self, terminate: bool) -> None:
        if self.executor is not None:
            if terminate:
                terminate_workers(self.executor)
            else:
                self.executor.shutdown(wait=True)
        self.executor, self.workers = None, 0


_SHARED: list[_SharedPool] = []  # the open shared_pool() blocks, innermost last


@contextlib.contextmanager
def shared_pool() -> Iterator[None]:
    """Within the block, every run_tasks on local workers (more than one) uses one process
    pool, kept between calls; its workers end with the block (terminated if it raises)."""
    pool = _SharedPool()
    _SHARED.append(pool)
    try:
        yield
    except BaseException:
        pool.drop(terminate=True)
        raise
    else:
        pool.drop(terminate=False)
    finally:
        _SHARED.remove(pool)


def _retire(executor: cf.Executor) -> None:
    """A broken pool is not handed out again (its tasks go to a new one)."""
    for pool in _SHARED:
        if pool.executor is executor:
            pool.drop(terminate=True)


@contextlib.contextmanager
def open_executor(backend: Backend) -> Iterator[cf.Executor]:
    """A concurrent.futures Executor on `backend`: a local process pool (the innermost
    shared_pool's, else a new one shut down on exit), or a Dask cluster's executor."""
    if backend.scheduler is None and _SHARED:
        pool = _SHARED[-1]
        executor = pool.get(int(backend.workers))
        try:
            yield executor
        except BaseException:
            pool.drop(terminate=True)
            raise
        return
    if backend.scheduler is None:
        executor = _local_pool(int(backend.workers))
        try:
            yield executor
        except BaseException:
            terminate_workers(executor)
            raise
        else:
            executor.shutdown(wait=True)
        return
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("--scheduler", "needs dask.distributed: pip install 'drake_polish[cluster]'") from None
    try:
        client = Client(backend.scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError) as err:
        raise InputError(
            "--scheduler", f"cannot connect to {backend.scheduler!r} ({' '.join(str(err).split())})"
        ) from None
    try:
        # pure=False: two submissions are two runs, never a cached result.
        yield client.get_executor(pure=False)
    finally:
        client.close()


def terminate_workers(executor: cf.Executor) -> None:
    """Cancels what has not started and ends a local pool's processes now (what they were
    computing is lost, what they wrote stays). A Dask executor's tasks are released."""
    # ProcessPoolExecutor has no public way to stop running workers before Python 3.14's
    # terminate_workers(); its process table (emptied by shutdown) is the only handle on them.
    processes = list((getattr(executor, "_processes", None) or {}).values())
    with contextlib.suppress(Exception):
        executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(5)


def _watch_parent(parent_pid: int) -> None:
    """A local worker's initializer: end the worker once its driver is gone (reparented)."""

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="drake_polish-parent-watch", daemon=True).start()


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the main thread for the duration (so the runner's
    cleanup runs, as on Ctrl-C); elsewhere than the main thread, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    before = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


# ---------------------------------------------------------------------------------------
# The runner


def run_tasks(
    tasks: Sequence[Task],
    backend: Backend,
    *,
    desc: str = "tasks",
    unit: str = "task",
    on_result: Callable[[Task, Any], None] | None = None,
    on_failure: Callable[[Task, BaseException], None] | None = None,
    progress: bool = True,
    retries: int = 2,
) -> TaskSummary:
    """Runs every unfinished task once its dependencies are done; returns the summary.

    `on_result(task, result)` runs on the driver as each result arrives (write it there, or
    log it); an exception from it counts as the task's failure. A failed task does not stop
    the others. KeyboardInterrupt (and SIGTERM) cancels, ends the local workers, re-raises.
    """
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError(f"task keys must be unique: {sorted({k for k in keys if keys.count(k) > 1})}")
    by_key = {t.key: t for t in tasks}
    unknown = {a for t in tasks for a in t.after if a not in by_key}
    if unknown:
        raise ValueError(f"tasks wait for unknown tasks: {sorted(unknown)}")
    summary = TaskSummary(requested=len(tasks), backend=backend.describe())
    done = {t.key for t in tasks if t.finished}
    summary.skipped = len(done)
    waiting = [t for t in tasks if not t.finished]
    start = time.perf_counter()
    bar = tqdm(
        total=len(tasks),
        initial=summary.skipped,
        unit=unit,
        desc=desc,
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )

    def fail(task: Task, err: BaseException, text: str | None = None) -> None:
        summary.failures[task.key] = {
            "error": f"{type(err).__name__}: {err}",
            "traceback": text if text is not None else "".join(traceback.format_exception(err)),
        }
        if on_failure is not None:
            on_failure(task, err)
        bar.update(1)

    def finish(task: Task, result) -> None:
        try:
            if on_result is not None:
                on_result(task, result)
        except Exception as err:  # noqa: BLE001 - one task's failure must not stop the others
            fail(task, err)
            return
        done.add(task.key)
        summary.completed.append(task.key)
        bar.update(1)

    def drop_blocked() -> None:
        """Tasks waiting for a failed task fail too (transitively)."""
        changed = True
        while changed:
            changed = False
            for task in list(waiting):
                failed = [a for a in task.after if a in summary.failures]
                if failed:
                    waiting.remove(task)
                    fail(task, RuntimeError(f"not run: {failed[0]} failed"), "")
                    changed = True

    def ready() -> list[Task]:
        drop_blocked()
        out = [t for t in waiting if all(a in done for a in t.after)]
        for t in out:
            waiting.remove(t)
        return out

    try:
        with sigterm_as_interrupt():
            if waiting:
                if backend.scheduler is None and backend.workers <= 1:
                    _run_inline(ready, waiting, finish, fail)
                else:
                    index = {t.key: k for k, t in enumerate(tasks)}
                    _run_on_executor(backend, ready, waiting, finish, fail, summary, retries, index)
    except KeyboardInterrupt:
        summary.interrupted = True
        raise
    finally:
        bar.close()
        summary.elapsed_s = time.perf_counter() - start
    return summary


def _run_inline(ready, waiting, finish, fail) -> None:
    """One worker: in this process, in dependency order (the pool's results, no pickling)."""
    while True:
        batch = ready()
        if not batch:
            break
        for task in batch:
            try:
                result = task.fn(task.arg)
            except Exception as err:  # noqa: BLE001
                fail(task, err)
            else:
                finish(task, result)
    if waiting:  # pragma: no cover - a cycle; run_tasks's checks leave only this
        raise ValueError(f"tasks wait in a cycle: {[t.key for t in waiting]}")


def _slots(backend: Backend, executor) -> int:
    """How many tasks to keep submitted: one a worker (so a task that becomes ready goes
    ahead of those queued behind it in the tasks' order), twice the threads on Dask."""
    if backend.scheduler is None:
        return max(1, int(backend.workers))
    client = getattr(executor, "_client", None)
    with contextlib.suppress(Exception):
        return max(1, 2 * sum(client.nthreads().values()))
    return 1_000_000


def _run_on_executor(backend, ready, waiting, finish, fail, summary: TaskSummary, retries: int, index) -> None:
    attempts: dict[str, int] = {}
    queued: list[Task] = []  # ready, not yet submitted, in the tasks' order

    def in_order(tasks: list[Task]) -> list[Task]:
        return sorted(tasks, key=lambda t: index[t.key])

    while True:
        lost: list[Task] = []
        with open_executor(backend) as executor:
            limit = _slots(backend, executor)
            running: dict[cf.Future, Task] = {}
            queued = in_order(queued + ready())
            while queued or running:
                while queued and len(running) < limit:
                    task = queued.pop(0)
                    running[executor.submit(task.fn, task.arg)] = task
                finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for future in finished:
                    task = running.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        lost.append(task)
                    except Exception as err:  # noqa: BLE001 - record, go on
                        fail(task, err)
                    else:
                        finish(task, result)
                if lost:
                    # A worker died; which task it held is unknown, so every task the pool
                    # held is rerun on a new one (what the others had computed is lost).
                    _retire(executor)
                    lost += list(running.values())
                    again = []
                    for task in lost:
                        attempts[task.key] = attempts.get(task.key, 0) + 1
                        if attempts[task.key] > retries:
                            fail(task, BrokenProcessPool(f"its worker died {attempts[task.key]} times"))
                        else:
                            again.append(task)
                            summary.reruns += 1
                    queued = in_order(again + queued)
                    break
                queued = in_order(queued + ready())
        if not lost:
            break
    if waiting:  # pragma: no cover
        raise ValueError(f"tasks wait in a cycle: {[t.key for t in waiting]}")
