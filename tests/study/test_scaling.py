"""The data-scaling study (study/scaling.py, `drake-polish scaling`) at tiny sizes: nested
sets that are links to the collection's first N episodes, every size's models and
evaluations, the table and the figure; a rerun resumes without computing; other settings
are refused."""

import json
import os

import pytest

from drake_polish.cli import main

pytestmark = pytest.mark.slow  # a collection, trainings and closed-loop passes

TINY = "{dataset1_episodes: 2, epochs: 2, held_out_environments: 1, duration: 2.0}"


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
    # the table of what is finished: a size missing one evaluation is left out, and said so
    table_before = json.loads((out / "scaling.json").read_text())
    (out / "n003" / "seed_0" / "eval" / "env_00" / "pmdrnn" / "metrics.json").unlink()
    capsys.readouterr()
    assert main(["scaling", "--out", str(out), "--table-only"]) == 0
    partial = json.loads((out / "scaling.json").read_text())
    assert partial["sizes"] == [2] and partial["planned_sizes"] == [2, 3]
    assert partial["archs"]["pmdrnn"]["2"] == table_before["archs"]["pmdrnn"]["2"]
    assert "Sizes still to run (the study stopped or continues): 3." in capsys.readouterr().out
    assert main(["scaling", "--out", str(tmp_path / "empty"), "--table-only"]) == 2
