"""The report and figure code over a synthetic run directory (no simulation, no training).

The synthetic run follows drake_polish.study.reproduce.RunLayout; its numbers are chosen so that
each claim of the paper holds or fails on purpose, to check that the generated text says so.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_polish.fileio import write_json
from drake_polish.study.layout import CONTROLLERS, DATASETS, ReproduceConfig, RunLayout, save_config
from drake_polish.study.report import build_report, write_report
from drake_polish.study.report_data import PAPER, force_rmse, read_force_log, read_history

REPO = Path(__file__).resolve().parents[2]

# Controllers' force error amplitude in the synthetic logs [N]: the paper's ordering.
GOOD_ORDER = {"none": 4.0, "linear": 2.5, "pmnn": 1.8, "pmdrnn": 1.4, "force_pi": 0.5}


def write_synthetic_run(root: Path, errors=None, amplitude=None, n_env=2, epochs=40) -> RunLayout:
    """A run directory as `drake-polish reproduce` would leave it before the report."""
    errors = errors or {
        "dataset1": {"pmnn": 0.2, "pmdrnn": 0.05, "linear": 0.5},
        "dataset2": {"pmnn": 0.3, "pmdrnn": 0.06, "linear": 0.6},
    }
    amplitude = amplitude or GOOD_ORDER
    layout = RunLayout(root)
    save_config(ReproduceConfig(quick=True, epochs=epochs, dataset1_episodes=2, dataset2_episodes=2), layout.config)
    for d in DATASETS:
        for arch, final in errors[d].items():
            # drake_polish.feedback.training's history format; linear: least squares, no epochs.
            e = np.arange(1, epochs + 1) if arch != "linear" else np.zeros(0)
            train = final * (1 + 9 * np.exp(-e / 8.0))
            val = [float(v) if i % 10 == 9 else None for i, v in enumerate(1.3 * train)]
            write_json(
                layout.history(d, arch),
                {
                    "epoch": e.tolist(),
                    "train_error": train.tolist(),
                    "val_error_teacher": (1.2 * train).tolist(),
                    "val_error": val,
                    "error_measure": "normalised MSE",
                    "arch": arch,
                    "final": {
                        "train_error_teacher": final,
                        "train_error": 1.1 * final,
                        "val_error_teacher": 1.2 * final,
                        "val_error": 1.3 * final,
                    },
                },
            )
    envs = [
        {
            "id": f"env_{k:02d}",
            "seed": 1_000_000 + k,
            "perturbation": {"normal_offset": 0.001 * (k + 1), "tilt": [0.0, 0.01]},
        }
        for k in range(n_env)
    ]
    write_json(
        layout.environments,
        {
            "environments": envs,
            "closed_loop_dataset": "dataset1",
            "training_seeds": {"dataset1": [0, 1], "dataset2": [0, 1]},
        },
    )
    t = np.arange(0, 10.0, 0.02)
    desired = np.where((t > 1.0) & (t < 9.0), 22.5 + 2.5 * np.sin(t), 0.0)
    rng = np.random.default_rng(0)
    for k, env in enumerate(envs):
        for c in CONTROLLERS:
            # Larger error in the first half, as the paper's transient.
            err = amplitude[c] * np.where(t < 5.0, 1.3, 0.7) * np.sign(np.sin(3 * t + k))
            actual = desired + err + 0.01 * rng.standard_normal(t.size)
            path = layout.eval_log(env["id"], c)
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, t=t, F_n_expected=desired, F_n=actual)
            write_json(layout.eval_metrics(env["id"], c), {"force_max_n": float(actual.max()), "real_time_factor": 1.0})
    layout.record_timing("collect", 1.0)
    return layout


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def test_force_rmse_halves():
    # t = 0 is skipped (exactly zero: no reading yet, a loop without an approach); the pass is then
    # the samples 0.5 .. 4.0 s (a period each) with the middle at 2.5 s.
    t = np.arange(0, 4.5, 0.5)
    desired = np.full(9, 10.0)
    actual = desired + np.array([-10, 1, 1, 1, 1, 3, 3, 3, 3.0])
    r = force_rmse(t, desired, actual)
    assert r["force_rmse_first_half_n"] == pytest.approx(1.0)
    assert r["force_rmse_n"] == pytest.approx(math.sqrt(5.0))
    assert r["first_half_end_s"] == pytest.approx(2.5)


def test_report_has_every_section_figure_and_key(tmp_path):
    layout = write_synthetic_run(tmp_path / "run")
    report = write_report(layout.root)
    data = json.loads(layout.report_json.read_text())
    assert data["format"] == "drake_polish.report" and data["version"] == 1
    assert data["force_rmse_n"] == pytest.approx(report["force_rmse_n"])
    for d in DATASETS:
        for a in ("pmnn", "pmdrnn"):
            assert _finite(data["training_error"][d][a])
    for key in ("force_rmse_n", "force_rmse_first_half_n"):
        assert set(data[key]) == set(CONTROLLERS)
        assert all(_finite(v) for v in data[key].values())
    assert [e["id"] for e in data["held_out_environments"]] == ["env_00", "env_01"]
    assert data["training_error"]["dataset1"]["pmdrnn"] == pytest.approx(0.05)
    assert data["validation_error"]["dataset2"]["pmnn"] == pytest.approx(1.3 * 0.3)
    for name in ("training_curves", "force_tracking_env_00", "force_tracking_env_01"):
        png = layout.root / data["figures"][name]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = layout.report_md.read_text()
    for section in (
        "## Training error",
        "## Closed-loop force tracking",
        "## Held-out environments",
        "## What differs from the paper and why",
        "figures/training_curves.png",
        "figures/force_tracking_env_00.png",
        "0.160",
        "1.83",
        "2.14",
    ):
        assert section in md, section
    assert all(v is True for k, v in data["checks"].items() if k != "pmdrnn_beats_pmnn_environments")
    assert data["checks"]["pmdrnn_beats_pmnn_environments"] == "2/2"
    assert "NOT" not in md


def test_report_says_when_the_paper_is_not_reproduced(tmp_path):
    bad_errors = {"dataset1": {"pmnn": 0.05, "pmdrnn": 0.2}, "dataset2": {"pmnn": 0.3, "pmdrnn": 0.06}}
    bad_order = dict(GOOD_ORDER, pmdrnn=2.0, pmnn=5.0)  # PMNN worse than no feedback
    layout = write_synthetic_run(tmp_path / "run", errors=bad_errors, amplitude=bad_order, n_env=1)
    report = write_report(layout.root, figures=False)
    assert report["checks"]["training_error_pmdrnn_below_pmnn_dataset1"] is False
    assert report["checks"]["training_error_pmdrnn_below_pmnn_dataset2"] is True
    assert report["checks"]["force_rmse_pmnn_below_none"] is False
    text = " ".join(report["differences"])
    assert "PMDRNN is NOT better than PMNN" in text
    assert "PMNN does NOT improve on the nominal skill" in text


@pytest.mark.slow  # three scripts, each in a fresh interpreter
def test_analysis_scripts_run_on_their_own(tmp_path):
    layout = write_synthetic_run(tmp_path / "run", n_env=1)
    for script, product in (
        ("training_curves.py", layout.figure("training_curves")),
        ("force_tracking.py", layout.figure("force_tracking_env_00")),
        ("report.py", layout.report_md),
    ):
        proc = subprocess.run(
            [sys.executable, str(REPO / "analysis" / script), str(layout.root)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        assert product.is_file()
    assert "pmdrnn" in proc.stdout or "report" in proc.stdout
    proc = subprocess.run(
        [sys.executable, str(REPO / "analysis" / "report.py"), str(tmp_path / "nope")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "environments.json" in proc.stderr


def test_bad_files_raise_input_errors(tmp_path):
    from drake_polish.errors import InputError

    (tmp_path / "h.json").write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        read_history(tmp_path / "h.json")
    np.savez(tmp_path / "log.npz", t=np.zeros(3))
    with pytest.raises(InputError, match="needs time, desired and actual"):
        read_force_log(tmp_path / "log.npz")
    with pytest.raises(InputError, match="no held-out environment list"):
        build_report(tmp_path)


def test_paper_values_are_the_papers():
    assert PAPER["training_error"]["dataset1"] == {"pmnn": 0.16, "pmdrnn": 0.025}
    assert PAPER["training_error"]["dataset2"] == {"pmnn": 0.202, "pmdrnn": 0.042}
    assert PAPER["force_rmse_n"] == {"pmnn": 1.83, "pmdrnn": 1.47}
    assert PAPER["force_rmse_first_half_n"] == {"pmnn": 2.14, "pmdrnn": 1.51}


def test_normal_coupling_fit_recovers_a_lead():
    """report.normal_coupling_fit: a target built as kp dF_z + kd dF_z' is recovered; the
    static fit of the same data explains less; the closed-loop map (experiments/coupling_dynamics.py) steps
    as that law with the rate from one 50 Hz step."""
    from drake_polish.study.report_data import normal_coupling_fit

    sys.path.insert(0, str(REPO / "experiments"))
    try:
        from coupling_dynamics import NormalLead
    finally:
        sys.path.pop(0)
    t = np.arange(0.0, 20.0, 0.02)
    times, dFs, Cs = [], [], []
    for k in range(3):
        dF = np.zeros((t.size, 6))
        dF[:, 2] = (k + 1) * np.sin(1.3 * t + k) + 0.5 * np.sin(0.4 * t)
        C = np.zeros((t.size, 3))
        C[:, 2] = 0.2 * dF[:, 2] + 0.4 * np.gradient(dF[:, 2], t)
        times.append(t), dFs.append(dF), Cs.append(C)
    fit = normal_coupling_fit(times, dFs, Cs)
    assert fit["lead"]["kp"] == pytest.approx(0.2, rel=1e-6) and fit["lead"]["kd"] == pytest.approx(0.4, rel=1e-6)
    assert fit["lead"]["r2"] > 0.999999 and fit["static"]["r2"] < 0.5
    model = NormalLead(0.2, 0.4, period=0.02)
    state = model.initial_state()
    C0, state = model.step(np.array([0, 0, 1.0, 0, 0, 0]), 1.0, 1.0, state)
    C1, state = model.step(np.array([0, 0, 1.5, 0, 0, 0]), 1.0, 1.0, state)
    np.testing.assert_allclose(C0, [0, 0, 0.2])  # no rate at the first step
    np.testing.assert_allclose(C1, [0, 0, 0.2 * 1.5 + 0.4 * 0.5 / 0.02])


def test_report_compares_the_training_variants(tmp_path):
    """A variant under RUN/ablation/NAME with PMDRNN better on average is named as such, with
    its seed count; one with PMNN better is named as not."""
    layout = write_synthetic_run(tmp_path / "run", n_env=1)

    def variant(name, pmdrnn, pmnn):
        def arch(v):
            seeds = {str(k): {"force_rmse_n": x} for k, x in enumerate(v)}
            return {"seeds": seeds, "force_rmse_n": {"mean": float(np.mean(v)), "min": min(v), "max": max(v)}}

        write_json(
            layout.root / "ablation" / name / "ablation.json",
            {"meta": {"episodes": 4, "epochs": 3}, "summary": {"pmdrnn": arch(pmdrnn), "pmnn": arch(pmnn)}},
        )

    variant("lower_lr", [1.5, 1.6, 1.2], [1.9, 1.5, 1.8])
    variant("paper", [2.5, 1.4], [1.6, 1.7])
    report = write_report(layout.root, figures=False)
    line = next(x for x in report["differences"] if x.startswith("Training variants"))
    assert "better than PMNN-DMP in lower_lr (1.43 vs 1.73 N, better on 2 of 3 seeds)" in line
    assert "not in paper (1.95 vs 1.65 N, better on 1 of 2 seeds)" in line
    assert "| lower_lr | 4 | 3 |" in layout.report_md.read_text()


def test_station_effects_name_what_the_scenario_switches_on():
    """The report's scenario line: nothing for the ideal station, every realistic effect for
    realistic.yaml."""
    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
    from drake_polish.study.report_data import station_effects

    assert station_effects(load_scenario(NOMINAL_SCENARIO)) == []
    effects = station_effects(load_scenario(NOMINAL_SCENARIO.parent / "realistic.yaml"))
    assert [e.split(" (")[0] for e in effects] == [
        "viscoelastic felt",
        "wheel runout 0.05 mm",
        "F/T noise",
        "F/T quantisation",
        "F/T low-pass",
        "command latency 2 control cycles",
    ]
