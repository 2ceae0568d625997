"""Fixtures shared by the study tests: the tiny run of the closed-loop studies (DAgger, the
gain search) and the tiny reproduction (test_reproduce, test_dask_cluster's reference).
Under pytest-xdist each is built once for all the test processes: the first to ask builds
it, under a file lock, in the session's shared temporary directory."""

import fcntl
import json
import os
import shutil
from types import SimpleNamespace

import pytest

from drake_polish.scenario import SHORT_APPROACH

# The tiny run's settings: 3 + 2 episodes, a few epochs, 1 s passes after scenario.SHORT_APPROACH.
TINY = dict(
    quick=True,
    dataset1_episodes=3,
    dataset2_episodes=2,
    epochs=3,
    held_out_environments=1,
    duration=1.0,
    scenario_overrides=[SHORT_APPROACH],
)
# The tiny reproduction's settings: the tiny run's with 2 episodes per dataset, serial.
TINY_REPRODUCTION = dict(TINY, dataset1_episodes=2, workers=1)


def _shared(tmp_path_factory, name: str, build):
    """tmp/<name>, built by build(path) once per session (once for all xdist workers)."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):  # not under xdist
        out = tmp_path_factory.mktemp(name)
        build(out)
        return out
    shared = tmp_path_factory.getbasetemp().parent  # this session's, common to its workers
    out, done = shared / name, shared / f"{name}.done"
    with open(shared / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            out.mkdir(exist_ok=True)
            build(out)
            done.touch()
    return out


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
    3 episodes, one held-out environment. Read only."""
    return _shared(tmp_path_factory, "tiny_run", _build_tiny_run)


def _build_tiny_reproduction(root):
    """root/tiny: the tiny reproduction through the command line, uninterrupted;
    root/after_collect: a copy of its run directory as it stood right after the collection
    (what a run stopped there leaves behind), taken on the way; root/reference: its report
    and its evaluations' metrics as written, which the tests that add to the run leave alone."""
    from drake_polish.cli import main
    from drake_polish.study import reproduce as rp
    from drake_polish.study.layout import ReproduceConfig, save_config

    out, after_collect = root / "tiny", root / "after_collect"
    save_config(ReproduceConfig(**TINY_REPRODUCTION), root / "tiny.yaml")
    stage_train = rp.stage_train

    def copy_then_train(*args, **kwargs):
        shutil.copytree(out, after_collect)
        return stage_train(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rp, "stage_train", copy_then_train)
        assert main(["reproduce", "--config", str(root / "tiny.yaml"), "--out", str(out)]) == 0
    reference = root / "reference"
    for path in [out / "report.json", out / "report.md", *out.glob("eval/*/*/metrics.json")]:
        copy = reference / path.relative_to(out)
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, copy)


@pytest.fixture(scope="session")
def tiny_reproduction(tmp_path_factory):
    """The tiny reproduction: config (TINY_REPRODUCTION, as tiny.yaml holds it), root, out (root/tiny), after_collect,
    config_file, reference (its report.{json,md} and eval/<env>/<controller>/metrics.json as
    written), report (report.json's dict as written). Only test_reproduce adds to out and
    after_collect; every other module reads the reference."""
    from drake_polish.study.layout import load_config

    root = _shared(tmp_path_factory, "tiny_reproduction", _build_tiny_reproduction)
    return SimpleNamespace(
        config=load_config(root / "tiny.yaml"),
        root=root,
        out=root / "tiny",
        after_collect=root / "after_collect",
        config_file=root / "tiny.yaml",
        reference=root / "reference",
        report=json.loads((root / "reference" / "report.json").read_text()),
    )
