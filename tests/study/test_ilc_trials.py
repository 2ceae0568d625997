"""ILC and PI2 trials in the Drake loop (study/ilc.py, `drake-polish ilc`; study/pi2.py): on
a plate raised by 0.5 mm the learnt coupling removes most of the nominal skill's force error
within one trial (the sign, the gain and the DMP inverse all have to be right for that), the
run resumes without simulating again, and a directory of other settings is refused."""

import json
import shutil

import numpy as np
import pytest

from drake_polish.cli import main
from drake_polish.errors import InputError

pytestmark = pytest.mark.slow  # closed-loop passes


@pytest.fixture(scope="module")
def skill(tmp_path_factory):
    out = tmp_path_factory.mktemp("skill")
    assert main(["demonstrate", "--duration", "5", "--out", str(out), "--no-progress"]) == 0
    return out


def test_ilc_learns_the_raised_plate_s_coupling_and_resumes(skill, tmp_path, capsys):
    out = tmp_path / "ilc"
    command = ["ilc", "--skill", str(skill), "--set", "perturbation: {normal_offset: 0.0005}", "--out", str(out)]
    assert main(command + ["--iterations", "2"]) == 0
    curve = json.loads((out / "ilc.json").read_text())["curve"]
    rmse = [c["force_rmse_n"] for c in curve]
    assert len(rmse) == 3 and rmse[0] > 0.8  # the raised plate presses ~1 N harder
    assert rmse[1] < 0.4 * rmse[0] and rmse[2] < rmse[1], rmse
    assert abs(curve[2]["force_mean_error_n"]) < 0.2 * abs(curve[0]["force_mean_error_n"])
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("trial_*")}
    capsys.readouterr()
    assert main(command + ["--iterations", "2"]) == 0  # resumes: nothing simulated again
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("trial_*")} == before
    assert json.loads((out / "ilc.json").read_text())["curve"] == curve
    assert main(command + ["--iterations", "2", "--gain", "0.5"]) == 2
    assert "other settings" in capsys.readouterr().err
    assert main(command + ["--gain", "2.5"]) == 2
    # Trials and settings written before the residual existed resume as they are.
    identity = json.loads((out / "ilc_run.json").read_text())
    del identity["config"]["residual"]
    (out / "ilc_run.json").write_text(json.dumps(identity))
    for npz in out.glob("trial_*.npz"):
        with np.load(npz) as d:
            old = {k: d[k] for k in d.files if k != "R"}
        np.savez(npz, **old)
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("trial_*")}
    assert main(command + ["--iterations", "2"]) == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("trial_*")} == before
    assert json.loads((out / "ilc.json").read_text())["curve"] == curve


def test_ilc_on_a_run_s_held_out_environments(skill, tmp_path, capsys):
    """--run: every RUN/eval/<env>/scenario.yaml with RUN/skill, one task each on the pool."""
    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario, save_scenario

    run = tmp_path / "run"
    shutil.copytree(skill, run / "skill")
    for env, offset in (("env_00", 0.0005), ("env_01", -0.0005)):
        scenario = load_scenario(NOMINAL_SCENARIO, data=f"perturbation: {{normal_offset: {offset}}}")
        save_scenario(scenario, run / "eval" / env / "scenario.yaml")
    out = tmp_path / "ceiling"
    assert main(["ilc", "--run", str(run), "--iterations", "1", "--out", str(out), "--workers", "2"]) == 0
    result = json.loads((out / "ilc_ceiling.json").read_text())
    assert sorted(result["environments"]) == ["env_00", "env_01"]
    for curve in result["environments"].values():
        assert curve[1]["force_rmse_n"] < 0.4 * curve[0]["force_rmse_n"]
    # opposite signs: the raised plate presses harder, the lowered one lighter
    means = [result["environments"][e][0]["force_mean_error_n"] for e in ("env_00", "env_01")]
    assert means[0] > 0.5 and means[1] < -0.5
    assert (out / "ilc_ceiling.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 1 |" in (out / "ilc_ceiling.md").read_text()
    assert main(["ilc", "--run", str(run), "--set", "wheel: {radius: 0.02}", "--out", str(out)]) == 2


def test_pi2_lowers_the_raised_plate_s_force_error_and_resumes(skill, tmp_path):
    """PI2 trials in the loop (study/pi2.py): on the plate raised by 0.5 mm, two iterations of
    three samples lower the force error well below the nominal skill's (the parameterisation,
    the DMP inverse and the update's sign all have to be right); a rerun simulates nothing;
    other settings are refused."""
    from drake_polish.dmp import load_skill
    from drake_polish.feedback.pi2 import Pi2Config
    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
    from drake_polish.study.pi2 import run_pi2

    skill_dir = skill
    scenario = load_scenario(NOMINAL_SCENARIO, data="perturbation: {normal_offset: 0.0005}")
    config = Pi2Config(iterations=2, samples=3, n_basis=4)
    out = tmp_path / "pi2"
    result = run_pi2(scenario, load_skill(skill_dir), config, out)
    nominal, final = result["curve"][0]["force_rmse_n"], result["final"]["force_rmse_n"]
    assert nominal > 0.8 and final < 0.7 * nominal, (nominal, final, result["curve"])
    assert len(list(out.glob("iter_*/sample_*.json"))) == 6
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "pi2.json"}
    again = run_pi2(scenario, load_skill(skill_dir), config, out)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "pi2.json"} == before
    assert json.loads(json.dumps(again["final"])) == result["final"]
    with pytest.raises(InputError, match="other settings"):
        run_pi2(scenario, load_skill(skill_dir), Pi2Config(iterations=3, samples=3, n_basis=4), out)


def test_the_residual_removes_the_start_s_error_the_coupling_leaves(skill, tmp_path):
    """--residual (ilc_residual): after one trial on the raised plate the first 0.5 s, which
    the start ramp withholds from the coupling, tracks far better than with the coupling
    alone; the residual applied is zero past the ramp. Both runs share trial 0 (the nominal
    skill), copied: a trial on disk is resumed, not simulated again."""
    command = ["ilc", "--skill", str(skill), "--set", "perturbation: {normal_offset: 0.0005}", "--iterations", "1"]
    assert main(command + ["--residual", "--out", str(tmp_path / "residual")]) == 0
    (tmp_path / "alone").mkdir()
    for name in ("trial_00.npz", "trial_00.json"):
        shutil.copy(tmp_path / "residual" / name, tmp_path / "alone" / name)
    assert main(command + ["--out", str(tmp_path / "alone")]) == 0

    def start_rms(run):
        with np.load(tmp_path / run / "trial_01.npz") as d:
            start = (d["t"] < 0.5) & (d["F_n"] != 0)
            return float(np.sqrt(np.mean((d["F_n"] - d["F_n_expected"])[start] ** 2))), d["t"], d["R"]

    alone, _, R_alone = start_rms("alone")
    both, t, R = start_rms("residual")
    assert not R_alone.any()
    assert both < 0.5 * alone, (both, alone)
    assert np.abs(R[t < 0.1]).max() > 0.1 and not R[t > 0.5 + 0.02].any()
    curves = {run: json.loads((tmp_path / run / "ilc.json").read_text())["curve"] for run in ("alone", "residual")}
    assert curves["residual"][1]["force_rmse_n"] < curves["alone"][1]["force_rmse_n"]
    assert json.loads((tmp_path / "residual" / "ilc_run.json").read_text())["config"]["residual"] is True
