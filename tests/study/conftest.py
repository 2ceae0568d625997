"""Fixtures shared by the closed-loop studies' tests (DAgger, the gain search)."""

import fcntl
import os

import pytest

TINY = dict(quick=True, dataset1_episodes=3, dataset2_episodes=2, epochs=3, held_out_environments=1, duration=2.0)


def _build_tiny_run(out):
    from drake_polish.study import collect
    from drake_polish.study.layout import ReproduceConfig, dataset_config, held_out_environments
    from drake_polish.study.reproduce import prepare, stage_demonstrate, write_environments

    config = ReproduceConfig(**TINY)
    layout, scenario = prepare(config, out)
    stage_demonstrate(config, layout, scenario, lambda *a: None)
    write_environments(config, layout, scenario, held_out_environments(config))
    specs = collect.make_specs(dataset_config(config, "dataset1"), scenario, layout.skill, layout.dataset("dataset1"))
    assert not collect.run_collection(specs, workers=1, progress=False).failures


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A run directory as a reproduction leaves it after its collection: skill, dataset1's
    3 episodes, one held-out environment. Read only. Under pytest-xdist it is built once for
    all the test processes (the first to ask builds it, under a file lock, in the session's
    shared temporary directory), as each would build the same directory."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):  # not under xdist
        out = tmp_path_factory.mktemp("run")
        _build_tiny_run(out)
        return out
    shared = tmp_path_factory.getbasetemp().parent  # this session's, common to its workers
    out, done = shared / "tiny_run", shared / "tiny_run.done"
    with open(shared / "tiny_run.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            _build_tiny_run(out)
            done.touch()
    return out
