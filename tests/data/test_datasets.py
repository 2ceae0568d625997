"""Training episodes and demonstration records: round trips and every validation error."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_polish.data import datasets as ds
from drake_polish.errors import InputError


def make_episode(n=60, seed=3) -> ds.TrainingEpisode:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 50.0
    s = np.exp(-t / 2.0)
    return ds.TrainingEpisode(
        t=t,
        dF=rng.normal(size=(n, 6)),
        s=s,
        u=1.0 * s,
        C=rng.normal(size=(n, 3)),
        seed=seed,
        dataset=1,
        perturbation={"normal_offset": 0.001, "tilt": [0.0, 0.01]},
        scenario="random_seed: 3\n",
        skill="/tmp/skill",
        extra={"index": 7, "nominal": False},
    )


def make_record(n=40, seed=5) -> ds.DemonstrationRecord:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return ds.DemonstrationRecord(
        t=0.5 + np.arange(n) / 50.0,
        p=rng.normal(size=(n, 3)),
        q=q,
        wrench=rng.normal(size=(n, 6)),
        seed=seed,
        perturbation={"normal_offset": -0.002},
        scenario="random_seed: 5\n",
        source="simulation",
        extra={"path_start": [0.5, 0.0]},
    )


def test_episode_round_trip(tmp_path):
    ep = make_episode()
    path = ds.save_episode(tmp_path / ds.episode_filename(7), ep)
    assert path.name == "episode_0007.npz"
    meta = json.loads((tmp_path / "episode_0007.json").read_text())
    assert meta["format"] == "drake_polish.episode" and meta["version"] == 1
    assert {"seed", "dataset", "perturbation", "scenario", "skill"} <= set(meta)
    back = ds.load_episode(path)
    assert back == ep  # dataclass equality compares the metadata
    for name in ds.EPISODE_ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(ep, name))
    assert back.extra == {"index": 7, "nominal": False}
    # Loading from the sidecar's path works too, and the npz is a plain numpy archive.
    assert ds.load_episode(tmp_path / "episode_0007.json").seed == 3
    with np.load(path) as data:
        assert set(data.files) == set(ds.EPISODE_ARRAYS)


def test_same_episode_gives_identical_bytes(tmp_path):
    a = ds.save_episode(tmp_path / "a" / "episode_0000.npz", make_episode())
    b = ds.save_episode(tmp_path / "b" / "episode_0000.npz", make_episode())
    assert a.read_bytes() == b.read_bytes()
    assert ds.sidecar_path(a).read_bytes() == ds.sidecar_path(b).read_bytes()


def test_load_episodes_sorted_and_errors(tmp_path):
    for i in (2, 0, 1):
        ds.save_episode(tmp_path / ds.episode_filename(i), make_episode(seed=i))
    # An npz without its sidecar (an interrupted write) is not a finished episode.
    np.savez(tmp_path / "episode_0009.npz", t=np.zeros(2))
    eps = ds.load_episodes(tmp_path)
    assert [e.seed for e in eps] == [0, 1, 2]
    with pytest.raises(InputError, match="no such episode directory"):
        ds.load_episodes(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no training episodes"):
        ds.load_episodes(tmp_path / "empty")


def _broken_arrays(ep: ds.TrainingEpisode, case: str) -> dict:
    a = {name: getattr(ep, name).copy() for name in ds.EPISODE_ARRAYS}
    if case == "t_not_increasing":
        a["t"][10] = a["t"][9]
    elif case == "t_wrong_rate":
        a["t"] = np.arange(len(a["t"])) / 100.0
    elif case == "t_jitter":
        a["t"][20:] += 0.0005  # one 2.5 % step
    elif case == "nan_dF":
        a["dF"][4, 2] = np.nan
    elif case == "inf_C":
        a["C"][5, 0] = np.inf
    elif case == "shape_dF":
        a["dF"] = a["dF"][:, :3]
    elif case == "length_C":
        a["C"] = a["C"][:-1]
    elif case == "s_zero":
        a["s"][-1] = 0.0
    elif case == "s_above_one":
        a["s"][0] = 1.01
    elif case == "u_negative":
        a["u"][3] = -0.1
    elif case == "missing_array":
        del a["u"]
    elif case == "t_2d":
        a["t"] = a["t"][:, None]
    return a


@pytest.mark.parametrize(
    "case, key, words",
    [
        ("t_not_increasing", "t", "strictly increasing"),
        ("t_wrong_rate", "t", "50 Hz"),
        ("t_jitter", "t", "50 Hz"),
        ("nan_dF", "dF", "non-finite"),
        ("inf_C", "C", "non-finite"),
        ("shape_dF", "dF", "shape (n, 6)"),
        ("length_C", "C", "shape (n, 3)"),
        ("s_zero", "s", "(0, 1]"),
        ("s_above_one", "s", "(0, 1]"),
        ("u_negative", "u", ">= 0"),
        ("missing_array", "u", "missing array"),
        ("t_2d", "t", "shape (n,)"),
    ],
)
def test_episode_validation_errors(tmp_path, case, key, words):
    ep = make_episode()
    path = ds.save_episode(tmp_path / "episode_0000.npz", ep)
    np.savez(path, **_broken_arrays(ep, case))  # overwrite the arrays, keep the sidecar
    with pytest.raises(InputError) as err:
        ds.load_episode(path)
    assert err.value.key == key
    assert words in err.value.problem
    assert "episode_0000.npz" in str(err.value)


@pytest.mark.parametrize(
    "edit, key, words",
    [
        (lambda m: m.update(format="something.else"), "format", "format must be"),
        (lambda m: m.update(version=2), "version", "unsupported version"),
        (lambda m: m.pop("seed"), "seed", "missing key"),
        (lambda m: m.pop("skill"), "skill", "missing key"),
        (lambda m: m.update(seed="7"), "seed", "integer"),
        (lambda m: m.update(dataset=1.5), "dataset", "integer"),
        (lambda m: m.update(perturbation=[1, 2]), "perturbation", "object"),
    ],
)
def test_episode_sidecar_errors(tmp_path, edit, key, words):
    path = ds.save_episode(tmp_path / "episode_0001.npz", make_episode())
    side = ds.sidecar_path(path)
    meta = json.loads(side.read_text())
    edit(meta)
    side.write_text(json.dumps(meta))
    with pytest.raises(InputError) as err:
        ds.load_episode(path)
    assert err.value.key == key and words in err.value.problem
    assert "episode_0001.json" in str(err.value)


def test_episode_file_level_errors(tmp_path):
    path = ds.save_episode(tmp_path / "episode_0002.npz", make_episode())
    ds.sidecar_path(path).write_text("{not json")
    with pytest.raises(InputError, match="episode_0002.json: not valid JSON"):
        ds.load_episode(path)
    ds.sidecar_path(path).unlink()
    with pytest.raises(InputError, match="missing sidecar"):
        ds.load_episode(path)
    path = ds.save_episode(tmp_path / "episode_0003.npz", make_episode())
    path.write_bytes(b"truncated")
    with pytest.raises(InputError, match="episode_0003.npz: not a readable npz"):
        ds.load_episode(path)
    with pytest.raises(InputError, match="no such file"):
        ds.load_episode(tmp_path / "episode_0042.npz")


def test_save_refuses_invalid_episode_and_leaves_nothing(tmp_path):
    ep = make_episode()
    ep.dF[0, 0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        ds.save_episode(tmp_path / "episode_0000.npz", ep)
    assert list(tmp_path.iterdir()) == []


def test_demonstration_round_trip(tmp_path):
    rec = make_record()
    path = ds.save_demonstration(tmp_path / ds.demonstration_filename(0), rec)
    meta = json.loads(ds.sidecar_path(path).read_text())
    assert meta["format"] == "drake_polish.demonstration" and meta["source"] == "simulation"
    back = ds.load_demonstration(path)
    assert back == rec
    np.testing.assert_array_equal(back.q, rec.q)
    assert back.extra == {"path_start": [0.5, 0.0]}
    assert [r.seed for r in ds.load_demonstrations(tmp_path)] == [5]
    # A real-robot record has no seed.
    rec2 = make_record()
    rec2.seed = None
    assert ds.load_demonstration(ds.save_demonstration(tmp_path / "demo_0001.npz", rec2)).seed is None


@pytest.mark.parametrize(
    "case, key, words",
    [
        ("q_not_unit", "q", "unit length"),
        ("q_shape", "q", "shape (n, 4)"),
        ("p_nan", "p", "non-finite"),
        ("wrench_shape", "wrench", "shape (n, 6)"),
        ("t_rate", "t", "50 Hz"),
        ("t_decreasing", "t", "strictly increasing"),
    ],
)
def test_demonstration_validation_errors(tmp_path, case, key, words):
    rec = make_record()
    path = ds.save_demonstration(tmp_path / "demo_0000.npz", rec)
    a = {name: getattr(rec, name).copy() for name in ds.DEMONSTRATION_ARRAYS}
    if case == "q_not_unit":
        a["q"][7] *= 1.01
    elif case == "q_shape":
        a["q"] = a["q"][:, :3]
    elif case == "p_nan":
        a["p"][1, 1] = np.nan
    elif case == "wrench_shape":
        a["wrench"] = a["wrench"][:-2]
    elif case == "t_rate":
        a["t"] = a["t"] * 1.02
    elif case == "t_decreasing":
        a["t"][5] = a["t"][3]
    np.savez(path, **a)
    with pytest.raises(InputError) as err:
        ds.load_demonstration(path)
    assert err.value.key == key and words in err.value.problem
    assert "demo_0000.npz" in str(err.value)


def test_demonstration_directory_errors(tmp_path):
    with pytest.raises(InputError, match="no such demonstration directory"):
        ds.load_demonstrations(tmp_path / "nope")
    with pytest.raises(InputError, match="no demonstration records"):
        ds.load_demonstrations(tmp_path)
