"""PI2 trials in the Drake loop (study/pi2.py): on a plate raised by 0.5 mm, two iterations
of four samples lower the force error below the nominal skill's (the parameterisation, the
DMP inverse and the update's sign all have to be right); a rerun simulates nothing; other
settings are refused."""

import json

import pytest

from drake_polish.cli import main
from drake_polish.errors import InputError

pytestmark = pytest.mark.slow  # closed-loop passes


def test_pi2_lowers_the_raised_plate_s_force_error_and_resumes(tmp_path):
    from drake_polish.dmp import load_skill
    from drake_polish.feedback.pi2 import Pi2Config
    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
    from drake_polish.study.pi2 import run_pi2

    skill_dir = tmp_path / "skill"
    assert main(["demonstrate", "--duration", "5", "--out", str(skill_dir), "--no-progress"]) == 0
    scenario = load_scenario(NOMINAL_SCENARIO, data="perturbation: {normal_offset: 0.0005}")
    config = Pi2Config(iterations=2, samples=4, n_basis=4)
    out = tmp_path / "pi2"
    result = run_pi2(scenario, load_skill(skill_dir), config, out)
    nominal, final = result["curve"][0]["force_rmse_n"], result["final"]["force_rmse_n"]
    assert nominal > 0.8 and final < 0.7 * nominal, (nominal, final, result["curve"])
    assert len(list(out.glob("iter_*/sample_*.json"))) == 8
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "pi2.json"}
    again = run_pi2(scenario, load_skill(skill_dir), config, out)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != "pi2.json"} == before
    assert json.loads(json.dumps(again["final"])) == result["final"]
    with pytest.raises(InputError, match="other settings"):
        run_pi2(scenario, load_skill(skill_dir), Pi2Config(iterations=3, samples=4, n_basis=4), out)
