"""The data-scaling study (study/scaling.py, `drake-polish scaling`) at tiny sizes: nested
sets that are links to the collection's first N episodes, every size's models and
evaluations, the table and the figure; a rerun resumes without computing; other settings
are refused; a closed-loop column added to the finished study."""

import json
import os

import pytest

from drake_polish.cli import main
from drake_polish.scenario import SHORT_APPROACH

pytestmark = pytest.mark.slow  # a collection, trainings and closed-loop passes
# the tiny study's sizes and scenario.SHORT_APPROACH, as a --config-set YAML
TINY = (
    "{dataset1_episodes: 2, epochs: 2, held_out_environments: 1, duration: 1.0,"
    f" scenario_overrides: [{json.dumps(SHORT_APPROACH)}]}}"
)


def test_tiny_scaling_study(tmp_path, capsys):
    out = tmp_path / "scaling"
    command = ["scaling", "--out", str(out), "--episodes", "2", "3", "--seeds", "0", "--config-set", TINY]
    assert main(command + ["--workers", "2"]) == 0
    table = json.loads((out / "scaling.json").read_text())
    assert table["sizes"] == [2, 3] and set(table["archs"]) == {"linear", "pmnn", "pmdrnn"}
    for arch in table["archs"].values():
        for row in arch.values():
            assert row["force_rmse_n"]["mean"] > 0
    assert set(table["baselines"]) == {"none", "force_pi"}
    # nested: the 2-episode set is the 3-episode set's first, both links into dataset1/
    small, large = (sorted(p.name for p in (out / "sets" / n).iterdir()) for n in ("n002", "n003"))
    assert set(small) < set(large) and len(large) == 6  # npz + json each
    link = out / "sets" / "n003" / large[0]
    assert link.is_symlink() and not os.path.isabs(os.readlink(link)) and link.resolve().parent.name == "dataset1"
    assert (out / "scaling.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 3 |" in (out / "scaling.md").read_text()
    models = {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")}
    assert len(models) == 2 * 3
    capsys.readouterr()
    assert main(command + ["--workers", "1"]) == 0  # resumes: nothing recomputed
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")} == models
    assert "0 tasks run" in capsys.readouterr().err
    assert main(["scaling", "--out", str(out), "--episodes", "2", "4", "--seeds", "0", "--config-set", TINY]) == 2
    assert main(["scaling", "--out", str(tmp_path / "x"), "--episodes", "3", "2"]) == 2
    assert main(["scaling", "--out", str(tmp_path / "x"), "--episodes", "1", "2"]) == 2
    assert main(command + ["--closed-loop", "dagger"]) == 2  # the gain search's methods only

    # a closed-loop column added to the finished study: a gain search per size and seed, its
    # passes in the first training and validation environment only; the open-loop part untouched
    open_loop = {p: p.stat().st_mtime_ns for p in out.glob("n*/seed_*/*.pt")}
    settings = "{closed_loop_iterations: 1, closed_loop_samples: 2}"
    closed = ["--closed-loop", "pi2_fi", "--closed-loop-environments", "1", "--config-set", settings]
    assert main(command + closed) == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("n*/seed_*/*.pt")} == open_loop
    table = json.loads((out / "scaling.json").read_text())
    column = table["archs"]["linear_pi2_fi"]
    assert set(column) == {"2", "3"} and table["closed_loop"]["columns"] == ["linear_pi2_fi"]
    assert table["closed_loop"]["archs"] == ["linear"]
    search = json.loads((out / "n003" / "seed_0" / "pi2_fi" / "gain_search.json").read_text())
    assert search["config"]["episodes"] == 3 and search["config"]["rollout_environments"] == 1
    assert len(search["environments"]["train"]) == len(search["environments"]["val"]) == 1
    paper = json.loads((out / "n003" / "seed_0" / "pi2_fi" / "linear" / "paper" / "history.json").read_text())
    assert (len(paper["train_episodes"]), len(paper["val_episodes"])) == (2, 1)  # it trains on the whole split
    assert column["3"]["force_rmse_n"]["mean"] == search["archs"]["linear"]["force_rmse_n"]
    assert (
        column["3"]["rollouts_used"]["mean"]
        == search["archs"]["linear"]["iterations"][search["archs"]["linear"]["kept"]]["rollouts_used"]
    )
    assert "linear_pi2_fi" in (out / "scaling.md").read_text()
    # a rerun without the option keeps the column and computes nothing; other search settings are refused
    passes = {p: p.stat().st_mtime_ns for p in out.rglob("*.npz")}
    assert main(command) == 0
    assert "linear_pi2_fi" in json.loads((out / "scaling.json").read_text())["archs"]
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.npz")} == passes
    assert main(command + closed[:2] + ["--closed-loop-environments", "2", "--config-set", settings]) == 2
    # the table of what is finished: a size missing one evaluation is left out, and said so
    table_before = json.loads((out / "scaling.json").read_text())
    (out / "n003" / "seed_0" / "eval" / "env_00" / "pmdrnn" / "metrics.json").unlink()
    capsys.readouterr()
    assert main(["scaling", "--out", str(out), "--table-only"]) == 0
    partial = json.loads((out / "scaling.json").read_text())
    assert partial["sizes"] == [2] and partial["planned_sizes"] == [2, 3]
    assert partial["archs"]["pmdrnn"]["2"] == table_before["archs"]["pmdrnn"]["2"]
    assert partial["archs"]["linear_pi2_fi"]["2"] == table_before["archs"]["linear_pi2_fi"]["2"]
    assert "Sizes still to run (the study stopped or continues): 3." in capsys.readouterr().out
    # a closed-loop search still to finish leaves its cell empty, and says so
    (out / "n002" / "seed_0" / "pi2_fi" / "gain_search.json").unlink()
    assert main(["scaling", "--out", str(out), "--table-only"]) == 0
    assert json.loads((out / "scaling.json").read_text())["archs"]["linear_pi2_fi"] == {}
    text = capsys.readouterr().out
    assert "| 2 | " in text and " - |" in text and "a search still to finish (linear_pi2_fi)" in text
    assert main(["scaling", "--out", str(tmp_path / "empty"), "--table-only"]) == 2
