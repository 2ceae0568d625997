"""The sweep over the realistic station's effects (study/sweep.py): its points are the named
scenarios, and one tiny point runs end to end through the command line."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drake_polish.scenario import NOMINAL_SCENARIO, SHORT_APPROACH, load_scenario, package_path, scenario_to_yaml
from drake_polish.study.layout import CONTROLLERS, RunLayout, load_config
from drake_polish.study.sweep import DEFAULT_POINTS, LEARNED, SWEEP_POINTS, SweepConfig, point_config


def _scenario(name):
    config = point_config(SWEEP_POINTS[name], SweepConfig())
    s = load_scenario(config.scenario)
    for data in config.scenario_overrides:
        s = load_scenario(data=data, defaults=s)
    return s


def test_points_switch_effects_off_and_nothing_else():
    ideal, felt, sensing, every = (_scenario(n) for n in DEFAULT_POINTS)
    realistic = load_scenario(NOMINAL_SCENARIO.parent / "realistic.yaml")
    assert scenario_to_yaml(ideal) == scenario_to_yaml(load_scenario(NOMINAL_SCENARIO))
    assert scenario_to_yaml(every) == scenario_to_yaml(realistic)
    assert felt.felt == realistic.felt and not felt.runout.enabled
    assert felt.sensor.filter_order == 0 and not any(felt.sensor.noise_std) and not any(felt.sensor.resolution)
    assert felt.controller.command_delay_cycles == 0
    assert not sensing.felt.enabled
    assert (sensing.runout, sensing.sensor, sensing.controller) == (
        realistic.runout,
        realistic.sensor,
        realistic.controller,
    )
    slow = _scenario("felt_slow2x")
    # the slow stage's share of F(0+) - F(long), in units of F(long): 0.5 at ratio 2 -> 1.0
    share = lambda f: f.relaxation_shares[1] * (f.modulus_ratio - 1.0)  # noqa: E731
    assert math.isclose(share(slow.felt), 2 * share(realistic.felt))
    assert math.isclose(slow.felt.relaxation_shares[0] * (slow.felt.modulus_ratio - 1.0), 0.5)  # fast unchanged
    smoothed = _scenario("all_smoothed")
    assert smoothed.skill.target_coupling_smoothing == 0.5
    smoothed.skill.target_coupling_smoothing = realistic.skill.target_coupling_smoothing
    assert scenario_to_yaml(smoothed) == scenario_to_yaml(realistic)


def test_points_name_their_scenario_by_package_url():
    """No path of the checkout in a point's reproduce.yaml, so a sweep resumes from another."""
    config = point_config(SWEEP_POINTS["all"], SweepConfig())
    assert config.scenario == "package://drake_polish/scenarios/realistic.yaml"
    assert package_path(config.scenario) == NOMINAL_SCENARIO.parent / "realistic.yaml"
    assert package_path("runs/x/scenario.yaml") == Path("runs/x/scenario.yaml")


def test_unknown_point_is_refused(tmp_path, capsys):
    from drake_polish.cli import main

    assert main(["sweep", "--out", str(tmp_path / "s"), "--points", "ideal", "wobble"]) == 2
    assert "wobble" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_tiny_sweep_point_end_to_end(tmp_path):
    """The realistic point at tiny sizes with two training seeds: the run directory, the
    run's own models as seed 0, the table and the figure."""
    from drake_polish.study.sweep import run_sweep

    tiny = "{dataset1_episodes: 2, dataset2_episodes: 2, epochs: 3, held_out_environments: 1, duration: 1.0}"
    approach = f"{{scenario_overrides: [{json.dumps(SHORT_APPROACH)}]}}"
    config = SweepConfig(points=["all"], seeds=[0, 1], workers=1, config_set=[tiny, approach])
    table = run_sweep(config, tmp_path, log=lambda msg: None)
    run = RunLayout(tmp_path / "all")
    assert json.loads(run.report_json.read_text())["force_rmse_n"].keys() == set(CONTROLLERS)
    # config_set's scenario overrides come after the point's own
    stored = load_config(run.config).scenario_overrides
    assert stored == [*SWEEP_POINTS["all"].overrides, SHORT_APPROACH]
    row = table["all"]
    assert set(CONTROLLERS) <= set(row)
    for c in CONTROLLERS:
        v = row[c]
        assert all(math.isfinite(v[k]) for k in ("mean", "min", "max")) and v["min"] <= v["mean"] <= v["max"]
        assert v["n_seeds"] == (2 if c in LEARNED else 1)
    # seed 0 is the run's own model and evaluation
    seeds = json.loads((tmp_path / "all" / "ablation" / "seeds" / "ablation.json").read_text())["summary"]
    env = "env_00"
    for arch in LEARNED:
        own = json.loads(run.eval_metrics(env, arch).read_text())["force_rmse_n"]
        assert np.isclose(seeds[arch]["seeds"]["0"]["force_rmse_n"], own)
    assert json.loads((tmp_path / "sweep.json").read_text()) == json.loads(json.dumps(table))
    md = (tmp_path / "sweep.md").read_text()
    assert "| all | realistic.yaml: every effect |" in md
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    # docs/results.md's generator takes the sweep (here the tiny run stands in for the quick one)
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "analysis" / "results_md.py"
    page = tmp_path / "results.md"
    cmd = [sys.executable, str(script), "--quick", str(tmp_path / "all"), "--sweep", str(tmp_path), "--out", str(page)]
    subprocess.run(cmd, check=True, capture_output=True)
    text = page.read_text()
    assert "## The realistic station and the sweep over its effects" in text
    assert "| all | realistic.yaml: every effect |" in text
