"""The study on a real Dask cluster on this machine: `dask scheduler` and `dask worker
--nworkers 2` as separate processes on 127.0.0.1 (free ports, bounded waits, killed in
teardown), driven as a user drives it, with one worker process killed (SIGKILL) mid-run each
time (Dask reruns the lost task on a worker; the nanny restarts the killed one):

- `drake-polish collect --scheduler tcp://127.0.0.1:PORT`, four short real episodes (a 1 s
  skill, 0.5 s of it per episode): the local pool's episodes bit for bit, every episode whole,
  no temporary left, and a rerun finds all four finished;
- `drake-polish reproduce --scheduler ...`, the tiny reproduction (its collection, trainings
  and evaluations on the cluster): the serial run's report numbers exactly (the session's
  tiny reproduction, tests/study/conftest.py, which test_reproduce checks).

The workers run in another directory than the driver and import drake_polish from the same
installation: what they share with the driver is the run's directories, at the same absolute
paths (the jobs name them so)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drake_polish.cli import main
from drake_polish.data import datasets as ds
from drake_polish.scenario import SHORT_APPROACH
from drake_polish.study import collect

distributed = pytest.importorskip("distributed")

pytestmark = pytest.mark.slow  # a cluster, a demonstration and eight short closed-loop episodes

BIN = Path(sys.executable).parent
# 0.5 s of the skill an episode, after scenario.SHORT_APPROACH
EPISODES = ["--dataset", "1", "--episodes", "4", "--nominal-episodes", "1", "--seed", "0", "--duration", "0.5"]
EPISODES += ["--set", SHORT_APPROACH]
START_TIMEOUT_S = 90
RUN_TIMEOUT_S = 400


def _tool(name: str) -> str:
    path = BIN / name
    return str(path) if path.exists() else (shutil.which(name) or pytest.skip(f"no {name} command"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """The process and its children (own session): SIGTERM, then SIGKILL after 15 s."""
    if proc.poll() is None:
        for sig, wait in ((signal.SIGTERM, 15), (signal.SIGKILL, 15)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                continue


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """(address, client): a scheduler and a two-process worker, each its own process group."""
    home = tmp_path_factory.mktemp("cluster")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    logs = {name: open(home / f"{name}.log", "w") for name in ("scheduler", "worker")}
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [_tool("dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard", "--no-show"],
                cwd=home,
                env=env,
                stdout=logs["scheduler"],
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        procs.append(
            subprocess.Popen(
                [
                    _tool("dask"),
                    "worker",
                    address,
                    "--nworkers",
                    "2",
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--memory-limit",
                    "0",
                    "--death-timeout",
                    "60",
                    "--local-directory",
                    str(home / "worker-space"),
                ],
                cwd=home,
                env=env,
                stdout=logs["worker"],
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        client = distributed.Client(address, timeout=START_TIMEOUT_S)
        try:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
            yield address, client, home
        finally:
            client.close()
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for f in logs.values():
            f.close()


@pytest.fixture(scope="module")
def skill(tmp_path_factory):
    out = tmp_path_factory.mktemp("skill")
    assert main(["demonstrate", "--duration", "1", "--out", str(out), "--no-progress"]) == 0
    return out


def _episode_files(directory: Path) -> dict[str, bytes]:
    """Every episode's npz and sidecar and its demonstration (not the run's summary or its
    collection.json, which records the command line)."""
    skip = {collect.SUMMARY_FILE, collect.COLLECTION_FILE}
    return {
        str(p.relative_to(directory)): p.read_bytes()
        for p in sorted(directory.rglob("*"))
        if p.is_file() and p.name not in skip
    }


def _run_killing_a_worker(client, command, cwd, when, timeout_s):
    """Runs the driver `command` in `cwd` and SIGKILLs the worker process computing a task
    once `when()` holds; returns ((pid, time) killed or None, the driver's exit code, its
    output)."""
    pids = client.run(os.getpid)  # {worker address: its process id}
    assert len(pids) == 2
    proc = subprocess.Popen(
        command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True
    )
    killed = None
    try:
        deadline = time.monotonic() + timeout_s
        while killed is None and proc.poll() is None and time.monotonic() < deadline:
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy and when():
                killed = (pids[sorted(busy)[0]], time.perf_counter())
                os.kill(killed[0], signal.SIGKILL)
                break
            time.sleep(0.1)
        output, _ = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        _stop(proc)
    return killed, proc.returncode, output


def _collect_command(skill, out, *extra):
    return [
        _tool("drake-polish"),
        "collect",
        *EPISODES,
        "--skill",
        str(skill),
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


def test_collect_on_a_dask_cluster_survives_a_killed_worker(cluster, skill, tmp_path):
    address, client, home = cluster
    timings = {}
    # the reference: the same seeds on the local process pool
    t0 = time.perf_counter()
    local = tmp_path / "local"
    done = subprocess.run(
        _collect_command(skill, local, "--workers", "2"), capture_output=True, text=True, timeout=RUN_TIMEOUT_S
    )
    assert done.returncode == 0, done.stdout + done.stderr
    timings["local_pool_s"] = time.perf_counter() - t0

    # the cluster: driver in its own directory, killed worker mid-episode
    out = tmp_path / "dask"
    driver_dir = tmp_path / "driver"
    driver_dir.mkdir()
    t0 = time.perf_counter()
    killed, returncode, output = _run_killing_a_worker(
        client,
        _collect_command(skill, out, "--scheduler", address),
        driver_dir,
        # mid-run: one episode written, another one being computed on a worker
        lambda: len(ds.episode_paths(out)) >= 1,
        RUN_TIMEOUT_S,
    )
    timings["killed_after_s"] = killed[1] - t0 if killed else None
    timings["dask_s"] = time.perf_counter() - t0
    assert killed is not None, "the collection ended before a worker could be killed mid-episode:\n" + output
    assert returncode == 0, output
    summary = json.loads((out / collect.SUMMARY_FILE).read_text())
    assert summary["written"] == 4 and summary["failures"] == [] and summary["backend"] == f"dask {address}"

    # nothing lost or half-written, and the local pool's episodes bit for bit
    assert not list(out.rglob(".*tmp*"))
    assert len(ds.load_episodes(out)) == 4
    a, b = _episode_files(local), _episode_files(out)
    assert len(a) == 16 and a.keys() == b.keys()  # 4 x (npz, json, demonstration npz, json)
    assert [k for k in a if a[k] != b[k]] == []

    # a rerun finds every episode finished
    rerun = subprocess.run(
        _collect_command(skill, out, "--scheduler", address),
        cwd=driver_dir,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
    )
    assert rerun.returncode == 0 and "0 written, 4 already there" in rerun.stdout, rerun.stdout + rerun.stderr
    assert _episode_files(out) == b
    # the nanny brought the killed worker back
    client.wait_for_workers(2, timeout=START_TIMEOUT_S)
    assert killed[0] not in client.run(os.getpid).values()
    print(json.dumps({k: round(v, 1) for k, v in timings.items()}))


def test_reproduce_on_a_dask_cluster_gives_the_local_run_s_numbers(cluster, tiny_reproduction, tmp_path):
    from drake_polish.study.layout import RunLayout

    address, client, home = cluster
    # the reference: the same tiny reproduction run serially in the test process (conftest.py)
    command = [_tool("drake-polish"), "reproduce", "--config", str(tiny_reproduction.config_file)]
    local = tiny_reproduction.reference

    driver_dir = tmp_path / "driver"
    driver_dir.mkdir()
    out = tmp_path / "dask"
    killed, returncode, output = _run_killing_a_worker(
        client,
        command + ["--out", str(out), "--scheduler", address],
        driver_dir,
        # mid-evaluation: the held-out environments written, a closed-loop run on a worker
        lambda: RunLayout(out).environments.is_file(),
        2 * RUN_TIMEOUT_S,
    )
    assert killed is not None, "the reproduction ended before a worker could be killed mid-evaluation:\n" + output
    assert returncode == 0, output[-3000:]
    a, b = (json.loads(RunLayout(d).report_json.read_text()) for d in (local, out))
    for key in ("force_rmse_n", "force_rmse_first_half_n", "training_error"):
        assert a[key] == b[key], key
    metrics = sorted(p.relative_to(out) for p in out.glob("eval/*/*/metrics.json"))
    assert len(metrics) == 5 and metrics == sorted(p.relative_to(local) for p in local.glob("eval/*/*/metrics.json"))
    for rel in metrics:
        ma, mb = (json.loads((d / rel).read_text()) for d in (local, out))
        assert ma["force_rmse_n"] == mb["force_rmse_n"] and ma["model"] == mb["model"], rel
        assert ma["model"] is None or not os.path.isabs(ma["model"])
    client.wait_for_workers(2, timeout=START_TIMEOUT_S)
