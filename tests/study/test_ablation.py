"""study/ablation.py: an ablation directory holds one variant. Its finished trainings and
evaluations are kept on a re-run, so a re-run with other data, overrides, scenario overrides
or epochs is refused before anything is touched. No training here: seeds=() runs no job."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_polish.data import datasets as ds
from drake_polish.errors import InputError
from drake_polish.scenario import Scenario, save_scenario
from drake_polish.study.ablation import CONFIG_FILE, run_ablation


def _episode(seed: int) -> ds.TrainingEpisode:
    rng = np.random.default_rng(seed)
    n = 20
    t = np.arange(n) / 50.0
    s = np.exp(-t)
    return ds.TrainingEpisode(t=t, dF=rng.normal(size=(n, 6)), s=s, u=s, C=rng.normal(size=(n, 3)), seed=seed)


@pytest.fixture()
def run(tmp_path):
    """A run directory as far as the ablation reads it before training: its scenario, one
    held-out environment and two episode directories."""
    run = tmp_path / "run"
    save_scenario(Scenario(), run / "scenario.yaml")
    save_scenario(Scenario(), run / "eval" / "env_00" / "scenario.yaml")
    for i, name in enumerate(("dataset1", "dataset2")):
        ds.save_episode(run / name / ds.episode_filename(0), _episode(i))
    return run


def _ablation(run, out, **kw):
    return run_ablation(run, out, seeds=(), workers=1, log=lambda msg: None, **kw)


def test_a_rerun_of_another_variant_is_refused(run, tmp_path):
    out = tmp_path / "ablation"
    _ablation(run, out, overrides="{grad_clip: 0.0}", scenario_overrides="skill: {coupling_delay_samples: 2}")
    config = json.loads((out / CONFIG_FILE).read_text())
    assert config == {
        "data": ["dataset1"],  # inside the run: relative to it
        "overrides": "{grad_clip: 0.0}",
        "scenario_overrides": "skill: {coupling_delay_samples: 2}",
        "epochs": 3000,
    }
    scenario_file = out / "scenarios" / "env_00.yaml"
    written = scenario_file.read_bytes()
    # The same variant again (more seeds or archs would be welcome): accepted.
    _ablation(run, out, overrides="{grad_clip: 0.0}", scenario_overrides="skill: {coupling_delay_samples: 2}")
    for kw, other in (
        ({"overrides": "{grad_clip: 1.0}", "scenario_overrides": "skill: {coupling_delay_samples: 2}"}, "overrides"),
        ({"overrides": "{grad_clip: 0.0}"}, "scenario_overrides"),
        (
            {
                "overrides": "{grad_clip: 0.0, epochs: 5}",
                "scenario_overrides": "skill: {coupling_delay_samples: 2}",
            },
            "overrides, epochs",
        ),
        (
            {
                "overrides": "{grad_clip: 0.0}",
                "scenario_overrides": "skill: {coupling_delay_samples: 2}",
                "data": [run / "dataset2"],
            },
            "data",
        ),
    ):
        with pytest.raises(InputError) as err:
            _ablation(run, out, **kw)
        assert str(err.value) == (
            f"{out / CONFIG_FILE}: this ablation directory holds another variant (other {other}); use another --out"
        )
    # Nothing of the first variant was touched.
    assert json.loads((out / CONFIG_FILE).read_text()) == config
    assert scenario_file.read_bytes() == written


def test_a_new_directory_takes_any_variant(run, tmp_path):
    _ablation(run, tmp_path / "a")
    _ablation(run, tmp_path / "b", overrides="{epochs: 5}", data=[run / "dataset2"])
    assert json.loads((tmp_path / "b" / CONFIG_FILE).read_text())["epochs"] == 5
    assert json.loads((tmp_path / "a" / CONFIG_FILE).read_text())["data"] == ["dataset1"]
