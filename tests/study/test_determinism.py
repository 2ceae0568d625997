"""Determinism: the same command with the same seed gives identical metrics, logs and
checkpoints.

What is NOT compared, and why:
- wall-clock numbers: metrics.json's `wall_s`, `real_time_factor`, `cpu_s`,
  `cpu_real_time_factor`; a checkpoint's meta.training.wall_time_s and the history's
  wall_time_s / epoch_time_s (WALL_CLOCK_KEYS).
- log.npz's bytes: np.savez stamps the current time into each zip member; the arrays inside
  are compared bit for bit instead.
- checkpoints are byte-identical: save_checkpoint leaves the wall-clock timings out of the
  file (they stay in the history JSON) and writes the torch archive through a file object
  (given a path, torch.save names the archive's root folder after the random temporary
  file name atomic_path writes to).
"""

import json

import numpy as np
import pytest
import torch

from drake_polish.cli import main
from drake_polish.data import datasets as ds
from drake_polish.dmp import save_skill
from drake_polish.scenario import Scenario
from drake_polish.sim.closed_loop import drawing_skill, load_log

pytestmark = pytest.mark.slow  # two full command pipelines, compared

WALL_CLOCK_KEYS = {"wall_s", "real_time_factor", "cpu_s", "cpu_real_time_factor", "wall_time_s", "epoch_time_s"}
NOISY = (
    "sensor: {noise_std: [0.3, 0.3, 0.3, 0.003, 0.003, 0.003], "
    "faults: [{kind: spike, start: 0.2, magnitude: [0, 0, 80, 0, 0, 0]}, "
    "{kind: noise, start: 0.3, duration: 0.1, magnitude: [1, 1, 1, 0, 0, 0]}]}"
)


def _strip(obj):
    """obj without the wall-clock keys, at any depth."""
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def skill_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("skill")
    skill = drawing_skill(Scenario())
    save_skill(d, skill.dmp, skill.expected_force)
    return d


def _simulate(skill_dir, out, seed=0):
    argv = [
        "simulate",
        "--skill",
        str(skill_dir),
        "--duration",
        "0.5",
        "--out",
        str(out),
        "--no-progress",
        "--set",
        NOISY,
        "--set",
        f"random_seed: {seed}",
    ]
    assert main(argv) == 0
    return json.loads((out / "metrics.json").read_text()), load_log(out / "log.npz")


@pytest.fixture(scope="module")
def runs(skill_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        name: (root / name, *_simulate(skill_dir, root / name, seed))
        for name, seed in (("a", 0), ("b", 0), ("other_seed", 1))
    }


def test_two_identical_runs_give_identical_metrics_and_logs(runs):
    dir_a, m_a, log_a = runs["a"]
    dir_b, m_b, log_b = runs["b"]
    assert set(m_a) == set(m_b)
    assert _strip(m_a) == _strip(m_b)  # exact equality of every float
    assert WALL_CLOCK_KEYS & set(m_a)  # the excluded keys exist (the exclusion is not vacuous)
    assert set(log_a) == set(log_b)
    for key in log_a:
        np.testing.assert_array_equal(log_a[key], log_b[key], err_msg=key)
    assert (dir_a / "scenario.yaml").read_bytes() == (dir_b / "scenario.yaml").read_bytes()


def test_the_seed_matters(runs):
    """The sensor noise is seeded by the scenario's random_seed: another seed, another run
    (so the identical runs above are identical because of the seed, not by accident)."""
    _, m_a, log_a = runs["a"]
    _, m_c, log_c = runs["other_seed"]
    assert np.any(log_a["wrench"] != log_c["wrench"])
    assert _strip(m_a) != _strip(m_c)


@pytest.fixture(scope="module")
def episodes(tmp_path_factory):
    d = tmp_path_factory.mktemp("episodes")
    n = 100
    t = np.arange(n) / ds.SAMPLE_RATE_HZ
    s = np.exp(-t / 2.0)
    rng = np.random.default_rng(0)
    for i in range(4):
        ds.save_episode(
            d / ds.episode_filename(i),
            ds.TrainingEpisode(t=t, dF=rng.normal(size=(n, 6)), s=s, u=s, C=rng.normal(size=(n, 3)), seed=i, dataset=1),
        )
    return d


@pytest.mark.parametrize("arch", ["pmnn", "pmdrnn"])
def test_training_twice_gives_identical_checkpoints(arch, episodes, tmp_path, capsys):
    paths = []
    for r in (1, 2):
        out = tmp_path / f"{arch}{r}.pt"
        assert (
            main(
                [
                    "train",
                    "--arch",
                    arch,
                    "--data",
                    str(episodes),
                    "--out",
                    str(out),
                    "--epochs",
                    "3",
                    "--seed",
                    "1",
                    "--eval-every",
                    "1",
                    "--no-progress",
                ]
            )
            == 0
        )
        paths.append(out)
    a, b = (torch.load(p, map_location="cpu", weights_only=True) for p in paths)
    assert a["state_dict"].keys() == b["state_dict"].keys()
    for k in a["state_dict"]:
        assert torch.equal(a["state_dict"][k], b["state_dict"][k]), k  # bit for bit
    meta_a, meta_b = json.loads(a["meta"]), json.loads(b["meta"])
    assert _strip(meta_a) == _strip(meta_b)
    hist_a, hist_b = (json.loads(p.with_name(p.stem + ".history.json").read_text()) for p in paths)
    assert _strip(hist_a) == _strip(hist_b)
    assert not WALL_CLOCK_KEYS & set(meta_a.get("training", {}))
    assert paths[0].read_bytes() == paths[1].read_bytes()  # byte for byte


def test_dataset_files_are_byte_identical(tmp_path):
    """Episode files have fixed zip timestamps: the same episode, the same bytes."""
    n = 60
    t = np.arange(n) / ds.SAMPLE_RATE_HZ
    ep = ds.TrainingEpisode(
        t=t, dF=np.sin(t)[:, None] * np.ones(6), s=np.exp(-t), u=np.exp(-t), C=np.zeros((n, 3)), seed=3, dataset=2
    )
    a = ds.save_episode(tmp_path / "a" / ds.episode_filename(0), ep)
    b = ds.save_episode(tmp_path / "b" / ds.episode_filename(0), ep)
    assert a.read_bytes() == b.read_bytes()
    assert ds.sidecar_path(a).read_bytes() == ds.sidecar_path(b).read_bytes()
