"""analysis/results_md.py's curved section: written into an existing page in place (the
other sections kept byte for byte), replaced on a rerun, refused without a page."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "analysis" / "results_md.py"
PASS = {
    "robot": "ur16e",
    "part": "curved_convex",
    "duration_s": 25.0,
    "demonstrator_force_rmse_n": 0.025,
    "force_rmse_n": 0.088,
    "force_rmse_first_half_n": 0.074,
    "contact_lost_s": 0.0,
    "tool_to_normal_max_deg": 0.16,
    "normal_turn_max_deg": 17.4,
    "removal_volume_m3": 2.0e-12,
    "removal_preston_integral_m3": 2.0e-12,
    "real_time_factor": 1.0,
}


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_the_curved_section_goes_into_the_page_in_place(tmp_path):
    passes = tmp_path / "passes.json"
    passes.write_text(json.dumps({"passes": [PASS]}))
    page = tmp_path / "results.md"
    before, after = "# Measured results\n\n## The reproduction\n\nkept\n", "## Learning in the loop\n\nalso kept\n"
    page.write_text(before + "\n## Curved workpieces\n\nold numbers\n\n" + after)
    assert _run("--curved-passes", passes, "--out", page).returncode == 0
    text = page.read_text()
    assert text.startswith(before) and text.endswith(after)
    assert (
        "old numbers" not in text and "| ur16e | curved_convex | 17.4 | 0.025 | 0.088 (0.074) | 0.16 | 1.0000 |" in text
    )
    passes.write_text(json.dumps({"passes": [dict(PASS, force_rmse_n=0.09)]}))
    assert _run("--curved-passes", passes, "--out", page).returncode == 0
    again = page.read_text()
    assert again.count("## Curved workpieces") == 1 and "| 0.090 (0.074) |" in again and again.endswith(after)


def test_without_a_page_to_update_it_is_one_error_line(tmp_path):
    passes = tmp_path / "passes.json"
    passes.write_text(json.dumps({"passes": [PASS]}))
    r = _run("--curved-passes", passes, "--out", tmp_path / "missing.md")
    assert r.returncode == 2 and "missing.md" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _gain_table(seed, kept_rmse):
    rows = [
        {
            "iteration": 0,
            "gains": [1.0, 1.0, 1.0],
            "rollouts_used": 2,
            "held_out_force_rmse_n": 1.5,
            "held_out_force_rmse_first_half_n": 1.6,
        },
        {
            "iteration": 1,
            "gains": [2.0, 3.0, 9.5],
            "rollouts_used": 40,
            "held_out_force_rmse_n": kept_rmse,
            "held_out_force_rmse_first_half_n": 0.5,
        },
    ]
    arch = {"iterations": rows, "kept": 1, "force_rmse_n": kept_rmse, "force_rmse_first_half_n": 0.5}
    return {
        "run": "scaling",
        "config": {"search": {"iterations": 1, "samples": 6}, "dataset": "dataset1", "episodes": 8, "seed": seed},
        "environments": {"train": ["e0", "e1"], "val": ["e2"], "held_out": ["env_00"]},
        "archs": {"linear": arch},
        "baselines": {"none": {"force_rmse_n": 1.86, "force_rmse_first_half_n": 1.9}},
    }


def _study(path: Path, table: dict) -> Path:
    """A gain search's directory holding table as its gain_search.json."""
    path.mkdir()
    (path / "gain_search.json").write_text(json.dumps(table))
    return path


def test_the_gain_search_section_per_seed_and_over_seeds(tmp_path):
    dirs = [_study(tmp_path / f"gains_s{seed}", _gain_table(seed, rmse)) for seed, rmse in ((0, 0.4), (1, 0.6))]
    nets = _gain_table(0, 0.9)  # another arch on one seed: a row of its own
    nets["archs"] = {"pmnn": nets["archs"]["linear"]}
    dirs.append(_study(tmp_path / "gains_nets_s0", nets))
    page = tmp_path / "results.md"
    page.write_text("# Measured results\n\n## Curved workpieces\n\nkept\n")
    assert _run("--gain-search", *dirs, "--out", page).returncode == 0
    text = page.read_text()
    assert text.startswith("# Measured results\n\n## Curved workpieces\n\nkept\n")
    assert "| linear | 1.50 / 1.60 | 0.40 / 0.50 | 1 | 2.00, 3.00, 9.50 | 40 |" in text
    # the overview: one row per method, arch and settings, the seeds as columns
    assert "| method | arch | run, episodes, samples x iterations | seed 0 | seed 1 | mean [min, max] |" in text
    assert (
        "| loop gain | linear | runs/scaling, 8, 6 x 1 | 0.40 | 0.60 | 0.50 [0.40, 0.60] | 0.50 | 1.50 (paper's training) | 40 | - |"
        in text
    )
    assert "| loop gain | pmnn | runs/scaling, 8, 6 x 1 | 0.90 | - | 0.90 | 0.50 |" in text
    assert "--seed 1` (dataset1, 2 training and 1 validation environments)" in text
    assert "| pmnn | 1.50 / 1.60 | 0.90 / 0.50 |" in text
    r = _run("--gain-search", tmp_path / "nothing", "--out", page)
    assert r.returncode == 2 and "gain_search.json" in r.stderr


def test_the_overview_keeps_budgets_apart_and_refuses_a_seed_twice(tmp_path):
    """Studies of one seed that differ in their search's budget (samples, or a cap on the
    rollout environments) are experiments of their own (rows of their own); two of the same
    settings and seed are one counted twice, refused by name."""
    dirs = []
    for name, samples, capped, rmse in (("s0", 6, 0, 0.4), ("s0_more", 12, 0, 0.3), ("s0_k2", 6, 2, 0.5)):
        t = _gain_table(0, rmse)
        t["config"]["search"]["samples"] = samples
        t["config"]["rollout_environments"] = capped
        t["baselines"]["force_pi"] = {"force_rmse_n": 0.11}
        dirs.append(_study(tmp_path / name, t))
    page = tmp_path / "results.md"
    page.write_text("# Measured results\n")
    assert _run("--gain-search", *dirs, "--out", page).returncode == 0
    text = page.read_text()
    assert "| loop gain | linear | runs/scaling, 8, 6 x 1 | 0.40 | 0.40 |" in text and "| 0.11 |" in text
    assert "| loop gain | linear | runs/scaling, 8, 12 x 1 | 0.30 | 0.30 |" in text
    assert "| loop gain | linear | runs/scaling, 8, 6 x 1, 2 rollout environments | 0.50 | 0.50 |" in text
    assert text.count("--rollout-environments 2 --seed 0`") == 1 and "--rollout-environments 0" not in text
    assert _run("--overview", *dirs, "--out", page).returncode == 0
    assert "| runs/scaling, 8 | linear | loop gain | 6 x 1, 2 rollout environments | 0.50 |" in page.read_text()
    again = _study(tmp_path / "s0_again", json.loads((dirs[0] / "gain_search.json").read_text()))
    r = _run("--gain-search", dirs[0], again, "--out", page)
    assert r.returncode == 2 and "s0_again" in r.stderr and "training seed 0" in r.stderr and str(dirs[0]) in r.stderr


def test_the_loop_pi_section_has_its_own_header_and_the_rates(tmp_path):
    table = _gain_table(0, 0.3)
    table["method"] = "pi2_pi"
    table["config"]["search"]["samples"] = 12
    for row, rates in zip(table["archs"]["linear"]["iterations"], ([0.0] * 3, [0.1, 0.0, 1.25])):
        row["integral_rates_per_s"] = rates
    d = _study(tmp_path / "pi_s0", table)
    page = tmp_path / "results.md"
    page.write_text("# Measured results\n\n## Learning in the loop: the loop gain\n\nkept\n")
    assert _run("--loop-pi", d, "--out", page).returncode == 0
    text = page.read_text()
    assert text.startswith("# Measured results\n\n## Learning in the loop: the loop gain\n\nkept\n")
    assert "\n## Learning in the loop: the loop PI\n" in text and "--samples 12 --integral --episodes 8" in text
    assert "| linear | 1.50 / 1.60 | 0.30 / 0.50 | 1 | 2.00, 3.00, 9.50 | 0.10, 0.00, 1.25 | 40 |" in text


def _ceiling(tmp_path, name, residual, last):
    out = tmp_path / name
    out.mkdir()
    curve = [{"force_rmse_n": v, "force_rmse_first_half_n": v + 0.05} for v in (1.9, last)]
    out.joinpath("ilc_ceiling.json").write_text(
        json.dumps(
            {
                "run": "scaling",
                "config": {"iterations": 1, "gain": 0.8, "residual": residual},
                "environments": {"env_00": curve, "env_01": curve},
                "mean": [dict(c, trial=j) for j, c in enumerate(curve)],
            }
        )
    )
    return out


def test_the_ilc_section_goes_before_dagger_s_and_names_the_structure(tmp_path):
    page = tmp_path / "results.md"
    head, dagger = "# Measured results\n\n## Scaling\n\nkept\n", "## Learning in the loop: DAgger\n\nalso kept\n"
    page.write_text(head + "\n" + dagger)
    alone, residual = _ceiling(tmp_path, "alone", False, 0.114), _ceiling(tmp_path, "res", True, 0.077)
    assert _run("--ilc", alone, residual, "--out", page).returncode == 0
    text = page.read_text()
    assert text.startswith(head) and text.endswith(dagger)
    assert text.index("## Learning in the loop: the ILC ceiling") < text.index(dagger)
    assert f"--iterations 1 --out {alone}` (the DMP + coupling, gain 0.8)" in text
    assert f"--iterations 1 --residual --out {residual}` (the DMP + coupling + feed-forward residual" in text
    assert "| 1 | 0.114 | 0.114 | 0.114 | 0.164 |" in text and "| 1 | 0.077 | 0.077 | 0.077 | 0.127 |" in text
    assert _run("--ilc", residual, "--out", page).returncode == 0  # replaced in place
    again = page.read_text()
    assert again.count("ILC ceiling") == 1 and "0.114" not in again and again.endswith(dagger)
    r = _run("--ilc", tmp_path / "nothing", "--out", page)
    assert r.returncode == 2 and "ilc_ceiling.json" in r.stderr


def _spread(v):
    return {"mean": v, "min": v, "max": v}


def test_the_scaling_section_with_a_closed_loop_column(tmp_path):
    """A closed-loop column: its cells (a '-' where its searches are still to finish), no
    validation column of its own, the command with its options."""
    open_row = {m: _spread(1.5) for m in ("force_rmse_n", "force_rmse_first_half_n", "train_error", "val_error")}
    closed_row = {"force_rmse_n": _spread(0.4), "force_rmse_first_half_n": _spread(0.5), "rollouts_used": _spread(120)}
    table = {
        "dataset": "dataset1",
        "sizes": [6, 19],
        "planned_sizes": [6, 19],
        "seeds": [0],
        "epochs": 300,
        "environments": ["env_00"],
        "archs": {"linear": {"6": open_row, "19": open_row}, "linear_pi2_fi": {"6": closed_row}},
        "baselines": {c: {"force_rmse_n": 1.0, "force_rmse_first_half_n": 1.1} for c in ("none", "force_pi")},
        "closed_loop": {
            "methods": ["pi2_fi"],
            "columns": ["linear_pi2_fi"],
            "archs": ["linear"],
            "iterations": 3,
            "samples": None,
            "environments": 6,
        },
    }
    study = tmp_path / "scaling"
    study.mkdir()
    (study / "scaling.json").write_text(json.dumps(table))
    page = tmp_path / "results.md"
    page.write_text("# Measured results\n")
    r = _run("--scaling", study, "--out", page)
    assert r.returncode == 0, r.stderr
    text = page.read_text()
    assert "--closed-loop pi2_fi --closed-loop-environments 6 --closed-loop-archs linear" in text
    assert (
        "| episodes | linear | linear_pi2_fi | linear, first half | linear_pi2_fi, first half | linear, validation |"
        in text
    )
    assert (
        "| 6 | 1.50 [1.50, 1.50] | 0.40 [0.40, 0.40] | 1.50 [1.50, 1.50] | 0.50 [0.50, 0.50] | 1.50 [1.50, 1.50] |"
        in text
    )
    assert "| 19 | 1.50 [1.50, 1.50] | - | 1.50 [1.50, 1.50] | - | 1.50 [1.50, 1.50] |" in text
    assert "a search still to finish (linear_pi2_fi)" in text
    # the command names the study's --closed-loop-archs, not the columns' archs: a static map's
    # column is linear whatever they are
    table["closed_loop"].update(methods=["pi2_np"], columns=["linear_pi2_np"], archs=["pmnn", "pmdrnn"])
    table["archs"]["linear_pi2_np"] = table["archs"].pop("linear_pi2_fi")
    (study / "scaling.json").write_text(json.dumps(table))
    assert _run("--scaling", study, "--out", page).returncode == 0
    assert "--closed-loop pi2_np --closed-loop-environments 6 --closed-loop-archs pmnn pmdrnn" in page.read_text()


def test_the_overview_of_every_closed_loop_study(tmp_path):
    """Gain searches and DAgger in one table: the paper's method from their iteration 0 (not
    from the static map's, which starts elsewhere), the seeds as columns, one experiment per
    run and size; a method's seed given twice is refused by name."""
    dirs = [_study(tmp_path / f"gains_s{seed}", _gain_table(seed, rmse)) for seed, rmse in ((0, 0.4), (1, 0.6))]
    static = _gain_table(0, 0.2)
    static["method"] = "pi2_np"
    static["config"]["search"]["samples"] = 8
    static["archs"]["linear"]["iterations"][0]["held_out_force_rmse_n"] = 1.3  # the static map's start
    dirs.append(_study(tmp_path / "np_s0", static))
    dagger = _gain_table(0, 1.2)
    dagger["config"] = {"labels": "ilc", "iterations": 3, "dataset": "dataset1", "episodes": 19, "seed": 0}
    dagger["baselines"]["force_pi"] = {"force_rmse_n": 0.11}
    dagger["expert_passes"] = 76  # ILC's trials: 19 environments x 4
    (tmp_path / "dagger_19").mkdir()
    (tmp_path / "dagger_19" / "dagger.json").write_text(json.dumps(dagger))
    dirs.append(tmp_path / "dagger_19")
    page = tmp_path / "results.md"
    page.write_text("# Measured results\n\n## Learning in the loop: the ILC ceiling\n\nkept\n")
    r = _run("--overview", *dirs, "--out", page)
    assert r.returncode == 0, r.stderr
    text = page.read_text()
    assert text.index("## Learning in the loop: overview") < text.index("## Learning in the loop: the ILC ceiling")
    rows = [line for line in text.splitlines() if line.startswith("| runs/")]
    assert rows == [
        "| runs/scaling, 8 | linear | the paper's method | open-loop | 1.50 | 1.50 | 1.50 [1.50, 1.50] | 1.60 | 0 | - |",
        "| runs/scaling, 8 | linear | loop gain | 6 x 1 | 0.40 | 0.60 | 0.50 [0.40, 0.60] | 0.50 | 40 | - |",
        "| runs/scaling, 8 | linear | normal-force PI, static map | 8 x 1 | 0.20 | - | 0.20 | 0.50 | 40 | - |",
        "| runs/scaling, 19 | linear | the paper's method | open-loop | 1.50 | - | 1.50 | 1.60 | 0 | 0.11 |",
        "| runs/scaling, 19 | linear | DAgger, ILC labels | 3 iterations | 1.20 | - | 1.20 | 0.50 | 40 + 76 | 0.11 |",
    ]
    page.write_text("# Measured results\n")
    assert _run("--dagger", tmp_path / "dagger_19", "--out", page).returncode == 0
    assert "The labels took 76 closed-loop passes more" in page.read_text()
    again = _study(tmp_path / "gains_s0_again", _gain_table(0, 0.4))
    r = _run("--overview", dirs[0], again, "--out", page)
    assert r.returncode == 2 and "gains_s0_again" in r.stderr and "training seed 0 twice" in r.stderr
    r = _run("--overview", tmp_path / "nothing", "--out", page)
    assert r.returncode == 2 and "dagger.json" in r.stderr
