"""The collection pipeline: specs from seeds, executor plumbing (local pool and Dask), resume,
failures, a killed run. The episode function is a light fake here (module level, so it
pickles); the real one is tested in the simulation tests below it."""

from __future__ import annotations

import atexit
import dataclasses
import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from drake_polish.data import datasets as ds
from drake_polish.data import target
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario, load_scenario
from drake_polish.study import collect

pytestmark = pytest.mark.slow  # collection pipelines over process pools and dask

TESTS_DIR = Path(__file__).resolve().parent


def fake_compute(spec: collect.EpisodeSpec) -> collect.EpisodeResult:
    """A deterministic stand-in for the simulation: arrays from the spec's seed."""
    rng = np.random.default_rng(spec.seed)
    n = 30
    t = np.arange(n) / 50.0
    s = np.exp(-t)
    env = load_scenario(data=spec.scenario_yaml)
    ep = ds.TrainingEpisode(
        t=t,
        dF=rng.normal(size=(n, 6)),
        s=s,
        u=s,
        C=rng.normal(size=(n, 3)),
        seed=spec.seed,
        dataset=spec.dataset,
        perturbation=spec.perturbation,
        scenario=spec.scenario_yaml,
        skill=spec.skill_reference,
        extra=spec.sidecar_extra(),
    )
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    p = np.column_stack([t, 0 * t + spec.path_offset[1], 0 * t + env.perturbation.normal_offset])
    demo = ds.DemonstrationRecord(
        t=t,
        p=p,
        q=q,
        wrench=rng.normal(size=(n, 6)),
        seed=spec.seed,
        perturbation=spec.perturbation,
        scenario=spec.scenario_yaml,
    )
    return collect.EpisodeResult(episode=ep, demonstration=demo, wall_s=0.01)


def fake_compute_failing(spec):
    if spec.index == 1:
        raise RuntimeError("contact lost")
    return fake_compute(spec)


def fake_compute_bad_input(spec):
    """A worker's InputError, e.g. a skill file that went bad under a running collection."""
    if spec.index == 1:
        raise InputError("/skills/s/skill.json", "not valid JSON", key="meta")
    return fake_compute(spec)


def fake_compute_slow(spec):
    time.sleep(0.25)
    return fake_compute(spec)


@functools.cache
def fake_skill_dir() -> str:
    """A valid skill directory for the fake episodes (make_specs checks the skill; the fake
    episode never reads it): the drawing skill, in a temporary directory removed at exit."""
    from drake_polish.dmp import save_skill
    from drake_polish.sim.closed_loop import drawing_skill

    d = tempfile.mkdtemp(prefix="collect_skill_")
    atexit.register(shutil.rmtree, d, True)
    skill = drawing_skill(Scenario())
    save_skill(d, skill.dmp, skill.expected_force)
    return d


def specs_for(out, dataset=1, episodes=4, seed=10, nominal=1, skill=None):
    config = ds.DatasetConfig(dataset=dataset, episodes=episodes, nominal_episodes=nominal, seed=seed)
    return collect.make_specs(config, Scenario(), skill or fake_skill_dir(), out)


def files_of(directory: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(directory)): p.read_bytes()
        for p in sorted(directory.rglob("*"))
        if p.is_file() and p.name != collect.SUMMARY_FILE
    }


def test_specs_follow_the_seeds_and_the_dataset(tmp_path):
    s1 = specs_for(tmp_path, dataset=1, episodes=5, nominal=2)
    s2 = specs_for(tmp_path, dataset=2, episodes=5, nominal=2)
    assert [s.seed for s in s1] == [10, 11, 12, 13, 14]
    assert [s.nominal for s in s1] == [True, True, False, False, False]
    nominal = dataclasses.asdict(ds.PerturbationConfig())
    assert s1[0].perturbation == nominal and s1[1].perturbation == nominal
    assert s1[2].perturbation != nominal
    # dataset 1 moves the path, dataset 2 keeps it; both draw the same environments per seed.
    assert all(s.path_offset == (0.0, 0.0) for s in s2)
    assert len({s.path_offset for s in s1}) == 5
    assert [s.perturbation for s in s1] == [s.perturbation for s in s2]
    # The perturbation is inside its ranges and in the episode's scenario.
    r = ds.PerturbationRanges()
    for s in s1[2:]:
        p = s.perturbation
        assert r.normal_offset[0] <= p["normal_offset"] <= r.normal_offset[1]
        assert max(abs(v) for v in p["tilt"]) <= r.tilt
        assert r.modulus_scale[0] <= p["modulus_scale"] <= r.modulus_scale[1]
        assert dataclasses.asdict(load_scenario(data=s.scenario_yaml).perturbation) == p
    # Same config, same specs; a different base seed gives other environments.
    assert specs_for(tmp_path, dataset=1, episodes=5, nominal=2) == s1
    assert specs_for(tmp_path, seed=11)[3].perturbation == s1[4].perturbation
    assert specs_for(tmp_path, seed=99)[3].perturbation != s1[3].perturbation


def test_make_specs_checks_the_skill(tmp_path):
    """The library's collection refuses a bad skill before any episode runs, as the command does."""
    config = ds.DatasetConfig(dataset=2, episodes=2, nominal_episodes=1)
    with pytest.raises(InputError, match="missing: no such skill directory"):
        collect.make_specs(config, Scenario(), tmp_path / "missing", tmp_path / "out")
    with pytest.raises(InputError, match=r"skill\.json: no such file"):
        collect.make_specs(config, Scenario(), tmp_path, tmp_path / "out")
    from drake_polish.dmp import load_skill, save_skill

    skill = load_skill(fake_skill_dir())
    save_skill(tmp_path / "no_force", skill.dmp)
    with pytest.raises(InputError, match=r"skill\.npz: the skill has no expected force profile"):
        collect.make_specs(config, Scenario(), tmp_path / "no_force", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_dataset_config_validation():
    with pytest.raises(InputError, match="must be 1 or 2"):
        ds.DatasetConfig(dataset=3).validate()
    with pytest.raises(InputError, match="nominal_episodes"):
        ds.DatasetConfig(episodes=2, nominal_episodes=3).validate()
    with pytest.raises(InputError, match="normal_offset"):
        ds.DatasetConfig(ranges=ds.PerturbationRanges(normal_offset=(0.002, -0.002))).validate()


def test_moved_paths_must_stay_on_the_plate(tmp_path):
    config = ds.DatasetConfig(dataset=1, episodes=2, nominal_episodes=1, path_shift=(0.08, 0.0))
    with pytest.raises(InputError, match="path_shift"):
        collect.make_specs(config, Scenario(), fake_skill_dir(), tmp_path)
    collect.make_specs(dataclasses.replace(config, dataset=2), Scenario(), fake_skill_dir(), tmp_path)
    # Dataset 1's moved path goes with the demonstrator (plate frame) in the episode's scenario.
    spec = specs_for(tmp_path)[2]
    env = load_scenario(data=spec.scenario_yaml)
    nominal = Scenario().demonstrator
    np.testing.assert_allclose(np.subtract(env.demonstrator.start, nominal.start), spec.path_offset)
    np.testing.assert_allclose(np.subtract(env.demonstrator.end, nominal.end), spec.path_offset)


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None)
    yield cluster
    cluster.close()


def test_local_pool_and_dask_give_identical_files(tmp_path, dask_cluster):
    local, dask = tmp_path / "local", tmp_path / "dask"
    s_local = collect.run_collection(
        specs_for(local, episodes=2),
        compute=fake_compute,
        workers=2,
        progress=False,
        summary_path=local / collect.SUMMARY_FILE,
    )
    s_dask = collect.run_collection(
        specs_for(dask, episodes=2), compute=fake_compute, scheduler=dask_cluster.scheduler_address, progress=False
    )
    assert s_local.written == 2 and s_dask.written == 2 and not s_local.failures
    a, b = files_of(local), files_of(dask)
    assert sorted(a) == [
        "demonstrations/demo_0000.json",
        "demonstrations/demo_0000.npz",
        "demonstrations/demo_0001.json",
        "demonstrations/demo_0001.npz",
        "episode_0000.json",
        "episode_0000.npz",
        "episode_0001.json",
        "episode_0001.npz",
    ]
    assert a == b
    eps = ds.load_episodes(local)
    assert [e.seed for e in eps] == [10, 11]
    assert eps[0].extra["nominal"] is True and eps[1].extra["index"] == 1
    summary = json.loads((local / collect.SUMMARY_FILE).read_text())
    assert summary["written"] == 2 and summary["failures"] == []


def test_resume_skips_finished_and_refuses_a_different_collection(tmp_path):
    specs = specs_for(tmp_path, episodes=3)
    first = collect.run_collection(specs[:2], compute=fake_compute, workers=1, progress=False)
    assert first.written == 2
    before = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("episode_*")}
    second = collect.run_collection(specs, compute=fake_compute, workers=1, progress=False)
    assert (second.skipped, second.written, second.failures) == (2, 1, [])
    assert all(tmp_path.joinpath(n).stat().st_mtime_ns == m for n, m in before.items())
    third = collect.run_collection(specs, compute=fake_compute_failing, workers=1, progress=False)
    assert (third.skipped, third.written) == (3, 0)  # nothing left to run, nothing started
    # Same directory, other seeds or another scenario: refused, nothing overwritten.
    with pytest.raises(InputError, match=r"different collection \(other seed, path_offset, scenario\)"):
        collect.run_collection(specs_for(tmp_path, seed=50), compute=fake_compute, progress=False)
    other = collect.make_specs(
        ds.DatasetConfig(episodes=4, nominal_episodes=1, seed=10),
        Scenario(wheel=dataclasses.replace(Scenario().wheel, friction_coefficient=0.4)),
        fake_skill_dir(),
        tmp_path,
    )
    with pytest.raises(InputError, match=r"different collection \(other scenario\)"):
        collect.run_collection(other, compute=fake_compute, progress=False)
    assert all(tmp_path.joinpath(n).stat().st_mtime_ns == m for n, m in before.items())


def test_a_collection_moved_with_its_skill_resumes(tmp_path):
    """A run directory checked out or copied elsewhere (its skill beside it) resumes: the
    episodes record the skill by its path from their directory, never an absolute one."""
    first, moved = tmp_path / "checkout_a" / "run", tmp_path / "checkout_b" / "run"
    shutil.copytree(fake_skill_dir(), first / "skill")
    specs = specs_for(first / "dataset1", episodes=3, skill=first / "skill")
    assert collect.run_collection(specs[:2], compute=fake_compute, workers=1, progress=False).written == 2
    sidecars = [p.read_text() for p in (first / "dataset1").glob("episode_*.json")]
    assert len(sidecars) == 2 and not any(str(tmp_path) in text for text in sidecars)
    shutil.move(first, moved)
    again = collect.run_collection(
        specs_for(moved / "dataset1", episodes=3, skill=moved / "skill"),
        compute=fake_compute,
        workers=1,
        progress=False,
    )
    assert (again.skipped, again.written) == (2, 1)
    # Another skill is still another collection.
    shutil.copytree(fake_skill_dir(), moved / "other_skill")
    with pytest.raises(InputError, match=r"different collection \(other skill\)"):
        collect.run_collection(specs_for(moved / "dataset1", episodes=3, skill=moved / "other_skill"), progress=False)


def test_a_failed_episode_is_reported_and_the_others_finish(tmp_path):
    summary = collect.run_collection(
        specs_for(tmp_path, episodes=3), compute=fake_compute_failing, workers=2, progress=False
    )
    assert summary.written == 2
    assert [(f["index"], f["seed"]) for f in summary.failures] == [(1, 11)]
    assert "contact lost" in summary.failures[0]["error"]
    assert "FAILED episode 1 (seed 11)" in summary.text()
    assert sorted(p.name for p in tmp_path.glob("episode_*.npz")) == ["episode_0000.npz", "episode_0002.npz"]
    retry = collect.run_collection(specs_for(tmp_path, episodes=3), compute=fake_compute, progress=False)
    assert (retry.skipped, retry.written) == (2, 1)


@pytest.mark.parametrize("backend", ["local", "dask"])
def test_an_input_error_in_a_worker_loses_only_its_episode(tmp_path, backend, request):
    # The error comes back by pickle: one that cannot be unpickled broke the local pool and
    # lost every episode in it (1 written, 5 BrokenProcessPool). Dask rebuilds exceptions
    # its own way (tblib); this pins that it keeps the type and the message.
    where = (
        dict(workers=2)
        if backend == "local"
        else dict(scheduler=request.getfixturevalue("dask_cluster").scheduler_address)
    )
    summary = collect.run_collection(
        specs_for(tmp_path, episodes=6), compute=fake_compute_bad_input, progress=False, **where
    )
    assert summary.written == 5
    assert [(f["index"], f["seed"]) for f in summary.failures] == [(1, 11)]
    assert summary.failures[0]["error"] == "InputError: /skills/s/skill.json: meta: not valid JSON"
    assert len(ds.episode_paths(tmp_path)) == 5


def _project_exception_classes() -> set[str]:
    """Names of the exception classes drake_polish defines (any base named *Error or
    *Exception), read from the source so a new one cannot be missed below."""
    import ast

    names = set()
    for path in (TESTS_DIR.parents[1] / "drake_polish").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                (getattr(b, "id", None) or getattr(b, "attr", "")).endswith(("Error", "Exception")) for b in node.bases
            ):
                names.add(node.name)
    return names


def _pickle_cases():
    from drake_polish.bench.figures import Unavailable
    from drake_polish.feedback.training import TrainingDiverged

    noted = InputError("/data/episode_0001.npz", "non-finite values", key="dF")
    noted.add_note("while loading the training set")
    return {
        "InputError": [InputError("/skills/s/skill.json", "no such file"), InputError(None, "no episodes"), noted],
        "Unavailable": [Unavailable("analysis/x.py not found")],
        "TrainingDiverged": [TrainingDiverged("training diverged at epoch 3 (loss nan)", 3)],
    }


def test_every_project_error_survives_pickle():
    """What a worker raises reaches the driver by pickle (local pool and Dask)."""
    import io
    import pickle

    def round_trip(obj):
        # An empty dispatch table, as in a fresh pool worker: a Dask run in this process
        # registers tblib's exception reducers in copyreg, which would hide the bug.
        buf = io.BytesIO()
        pickler = pickle.Pickler(buf)
        pickler.dispatch_table = {}
        pickler.dump(obj)
        return pickle.loads(buf.getvalue())

    cases = _pickle_cases()
    assert set(cases) == _project_exception_classes()
    for errors in cases.values():
        for err in errors:
            back = round_trip(err)
            assert type(back) is type(err)
            assert (back.args, str(back), vars(back)) == (err.args, str(err), vars(err))


KILL_SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    import test_collect
    from drake_polish.study import collect
    specs = test_collect.specs_for({out!r}, episodes=30, skill={skill!r})
    collect.run_collection(specs, compute=test_collect.fake_compute_slow, workers=2, progress=False)
""")


def test_a_killed_run_loses_nothing_already_written(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT.format(tests=str(TESTS_DIR), out=str(out), skill=fake_skill_dir())],
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while len(ds.episode_paths(out)) < 3 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the run and its pool workers, no clean-up
        proc.wait()
    written = ds.episode_paths(out)
    assert 3 <= len(written) < 30
    for path in written:  # every finished episode is whole
        ds.load_episode(path)
    # The re-run skips them and completes the rest; no temporary is left behind.
    summary = collect.run_collection(specs_for(out, episodes=30), compute=fake_compute, workers=1, progress=False)
    assert summary.skipped >= len(written) and summary.skipped + summary.written == 30
    assert len(ds.load_episodes(out)) == 30
    assert not list(out.rglob(".*tmp*"))


# ---------------------------------------------------------------------------------------
# The real episode: short simulations (a 2 s skill), both back ends, physics of the target.

RAISE = 0.001  # m


@pytest.fixture(scope="module")
def short_skill(tmp_path_factory):
    from drake_polish.scenario import NOMINAL_SCENARIO, SHORT_APPROACH
    from drake_polish.sim.demonstrator import demonstrate_skill

    scenario = load_scenario(NOMINAL_SCENARIO, data=SHORT_APPROACH)  # still above the plate raised by RAISE
    scenario.demonstrator = dataclasses.replace(scenario.demonstrator, duration=2.0, ramp_time=0.5, n_strokes=2)
    skill_dir = tmp_path_factory.mktemp("skill")
    demonstrate_skill(scenario, skill_dir, progress=False)
    return scenario, skill_dir


def real_specs(scenario, skill_dir, out):
    """Dataset 1 (moved paths): episode 0 nominal, episode 1 the plate raised by 1 mm."""
    config = ds.DatasetConfig(dataset=1, episodes=2, nominal_episodes=1, seed=0)
    specs = collect.make_specs(config, scenario, skill_dir, out)
    specs[1] = specs[1].with_perturbation(ds.PerturbationConfig(normal_offset=RAISE))
    assert specs[0].path_offset != (0.0, 0.0) and specs[1].path_offset != (0.0, 0.0)
    return specs


@pytest.fixture(scope="module")
def real_local(short_skill, tmp_path_factory):
    scenario, skill_dir = short_skill
    out = tmp_path_factory.mktemp("real_local")
    summary = collect.run_collection(real_specs(scenario, skill_dir, out), workers=2, progress=False)
    assert summary.failures == [] and summary.written == 2
    return out


def test_real_episodes_identical_on_local_pool_and_dask(short_skill, real_local, tmp_path, dask_cluster):
    scenario, skill_dir = short_skill
    # The perturbed episode again (the nominal one is the same code path), on Dask.
    summary = collect.run_collection(
        real_specs(scenario, skill_dir, tmp_path)[1:], progress=False, scheduler=dask_cluster.scheduler_address
    )
    assert summary.failures == [] and summary.written == 1
    local = {k: v for k, v in files_of(real_local).items() if "0001" in k}
    assert len(local) == 4 and local == files_of(tmp_path)


def test_real_episode_targets(short_skill, real_local):
    from drake_polish.dmp import load_skill

    scenario, skill_dir = short_skill
    nominal, raised = ds.load_episodes(real_local)
    ab = load_skill(skill_dir).dmp.ab[0]  # alpha_p * beta_p: the coupling of a static 1 m offset
    lift = ab * RAISE  # the target of a trajectory that rides RAISE higher
    for ep in (nominal, raised):
        assert ep.n >= 99 and ep.t[-1] >= 1.97
        assert ep.extra["target_reference"] == "nominal demonstration"
    # Nominal environment (on a moved path): the target coupling is about zero.
    assert np.sqrt(np.mean(nominal.C**2)) < 0.05 * lift
    # Plate 1 mm higher: the nominal skill presses harder (dF along the normal > 0) and the
    # target lifts the tool (+z, the plate's normal) by about the 1 mm the plate rose.
    late = raised.t > 0.2
    assert np.mean(raised.dF[late, 2]) > 1.0
    assert np.all(raised.C[late, 2] > 0)
    assert np.median(raised.C[late, 2]) == pytest.approx(lift, rel=0.2)
    assert np.max(np.abs(raised.C[late, :2])) < 0.2 * lift
    # The corrected demonstrations are stored beside the episodes, traceable to the seed.
    demo = ds.load_demonstration(real_local / nominal.extra["demonstration"])
    assert demo.seed == nominal.seed and demo.extra["index"] == 0
    assert load_scenario(data=raised.scenario).perturbation.normal_offset == RAISE


def test_collect_command_bad_options(tmp_path):
    import argparse

    from drake_polish.commands import collect as command

    def run(*argv):
        parser = argparse.ArgumentParser()
        command.add_arguments(parser)
        return command.run(parser.parse_args(list(argv)))

    with pytest.raises(InputError, match="no such skill directory"):
        run("--dataset", "1", "--skill", str(tmp_path / "missing"), "--out", str(tmp_path / "out"))
    with pytest.raises(InputError, match="episodes: must be >= 1"):
        run("--dataset", "2", "--episodes", "0", "--skill", str(tmp_path), "--out", str(tmp_path / "out"))
    with pytest.raises(InputError, match="workers"):
        run("--dataset", "2", "--workers", "0", "--skill", str(tmp_path), "--out", str(tmp_path / "out"))
    assert not (tmp_path / "out").exists()


def test_episode_from_recordings(short_skill, tmp_path):
    """Two recordings of one environment (as import-rtde writes them) -> a training episode."""
    from drake_polish.dmp import load_skill

    scenario, skill_dir = short_skill
    skill = load_skill(skill_dir)
    nominal = ds.load_demonstration(skill_dir / "demonstration.npz")
    # The corrected pass rode 1 mm higher and pressed 2 N less along z.
    corrected = dataclasses.replace(nominal, p=nominal.p + [0.0, 0.0, RAISE], source="rtde:corrected.csv")
    run = dataclasses.replace(
        nominal, wrench=nominal.wrench + [0.0, 0.0, 2.0, 0.0, 0.0, 0.0], source="rtde:nominal_run.csv"
    )
    ep = target.episode_from_records(skill_dir, run, corrected, seed=4, dataset=2, note="bench test")
    path = ds.save_episode(tmp_path / "episode_0000.npz", ep)
    ep = ds.load_episode(path)
    assert ep.n == nominal.n and ep.extra["corrected"] == "rtde:corrected.csv" and ep.extra["note"] == "bench test"
    np.testing.assert_allclose(ep.C, np.tile([0.0, 0.0, skill.dmp.ab[0] * RAISE], (ep.n, 1)), atol=1e-6)
    np.testing.assert_allclose(ep.dF[:, 2], 2.0, atol=0.2)  # F_expected fits the wrench within 0.2 N
    np.testing.assert_allclose(ep.s, np.exp(-skill.dmp.alpha_s * ep.t / skill.dmp.tau))
    late = dataclasses.replace(corrected, t=corrected.t + 0.5)
    with pytest.raises(InputError, match="must start at the skill's start"):
        target.episode_from_records(skill_dir, run, late)


def test_the_first_target_row_is_held_from_the_second(monkeypatch):
    """Row 0 of the target formula is the start-up of the recording (2 tau^2 / dt times the
    first displacement's difference from rest), not a response to force: it repeats row 1."""
    from drake_polish.dmp import CartesianDmp

    t = np.arange(0, 3.0 + 1e-9, 0.02)
    p = np.stack([0.1 * t, 0.02 * np.sin(t), np.zeros_like(t)], axis=1)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    dmp = CartesianDmp.fit(t, p, q, n_basis=10)
    moved = p + np.array([1e-5, 0.0, 0.0]) * (t[:, None] > 0)  # a 10 um step after the first sample

    class _Skill:
        pass

    skill = _Skill()
    skill.dmp = dmp
    raw = dmp.target_coupling(t, moved)[:, :3]
    monkeypatch.setattr(target, "nominal_target_coupling", lambda skill_dir, smoothing=None: None)
    C, reference = target.corrected_target(skill, "skill", t, moved)
    assert reference == "none"
    assert np.abs(raw[0] - raw[1]).max() > 10.0  # the formula's row 0 spikes
    np.testing.assert_array_equal(C[0], C[1])
    np.testing.assert_array_equal(C[1:], raw[1:])
