"""The gain search on a tiny run (study/gain_search.py, `drake-polish gain-search`): every
sample runs in every training environment and each theta_j in the validation ones before
any held-out pass, the update is the one the passes' costs give, the kept checkpoint is the
paper's model with the kept gains and runs as a controller, a rerun computes nothing, other
settings are refused."""

import json

import numpy as np
import pytest

from drake_polish.cli import main

pytestmark = pytest.mark.slow  # a collection, trainings and closed-loop passes


def test_gain_search_on_a_tiny_run(tiny_run, tmp_path, capsys, monkeypatch):
    from drake_polish.scenario import load_scenario, scenario_to_yaml
    from drake_polish.sim import closed_loop
    from drake_polish.study import dagger

    run = tiny_run
    held_out = scenario_to_yaml(load_scenario(next(run.glob("eval/*/scenario.yaml"))))
    out = tmp_path / "gains"
    calls = []  # (held out?, kept checkpoints written by then)
    simulate = closed_loop.simulate_polishing

    def recording(scenario, *args, **kwargs):
        calls.append((scenario_to_yaml(scenario) == held_out, sorted(p.name for p in out.glob("*_pi2_gain.pt"))))
        return simulate(scenario, *args, **kwargs)

    monkeypatch.setattr(dagger, "simulate_polishing", recording)
    monkeypatch.setattr(closed_loop, "simulate_polishing", recording)
    command = ["gain-search", "--run", str(run), "--out", str(out), "--archs", "linear", "pmdrnn"]
    command += ["--iterations", "1", "--samples", "2"]
    assert main(command + ["--workers", "1"]) == 0  # in this process, so the recording sees every pass

    table = json.loads((out / "gain_search.json").read_text())
    e = table["environments"]
    n_train, n_val = len(e["train"]), len(e["val"])
    assert e["held_out"] == ["env_00"] and n_val == 1 and n_train == 2
    # per arch: 2 samples x 2 training envs, theta_0 and theta_1 on the validation env; then held out
    searched = 2 * (2 * n_train + 2 * n_val)
    assert len(calls) == searched + 2 * 2
    assert not any(h for h, _ in calls[:searched]) and all(h for h, _ in calls[searched:])
    assert all(kept == ["linear_pi2_gain.pt", "pmdrnn_pi2_gain.pt"] for _, kept in calls[searched:])

    from drake_polish.feedback.checkpoint import read_checkpoint
    from drake_polish.feedback.gain_search import GainSearchConfig, clip_log_gains, search_cost
    from drake_polish.feedback.inference import load_feedback
    from drake_polish.feedback.pi2 import draw_samples, pi2_cma_update

    c = GainSearchConfig(iterations=1, samples=2)
    for arch in ("linear", "pmdrnn"):
        a = table["archs"][arch]
        rows = a["iterations"]
        assert [r["iteration"] for r in rows] == [0, 1] and rows[0]["gains"] == [1.0, 1.0, 1.0]
        assert rows[1]["rollouts_used"] == 2 * n_train + 2 * n_val
        # theta_1 is the update of theta_0 by the samples' costs read back from their passes
        samples = clip_log_gains(draw_samples(np.zeros(3), c.sigma**2 * np.eye(3), c, 0), c)
        rmse = [
            [
                json.loads((out / arch / "iter_00" / f"sample_{k:02d}" / "rollouts" / f"{ep}.json").read_text())[
                    "force_rmse_n"
                ]
                for ep in e["train"]
            ]
            for k in range(2)
        ]
        theta1, _, _ = pi2_cma_update(
            np.zeros(3),
            c.sigma**2 * np.eye(3),
            samples,
            [search_cost(r) for r in rmse],
            c.kl_bound,
            c.cov_rate,
            c.sigma_min,
        )
        np.testing.assert_allclose(rows[1]["gains"], np.exp(theta1), rtol=1e-12)
        # the kept checkpoint: the paper's model times the kept gains, and it says so
        kept = out / f"{arch}_pi2_gain.pt"
        meta = read_checkpoint(kept)[0]["training"]["closed_loop"]
        assert meta["iteration"] == a["kept"] and meta["output_gain"] == rows[a["kept"]]["gains"]
        rng = np.random.default_rng(0)
        dF, s = rng.normal(size=(50, 6)) * 3, np.linspace(1.0, 0.1, 50)
        paper = load_feedback(out / arch / "paper" / "model.pt").rollout(dF, s, s)
        np.testing.assert_allclose(
            load_feedback(kept).rollout(dF, s, s), paper * meta["output_gain"], rtol=1e-5, atol=1e-9
        )
        assert a["force_rmse_n"] == rows[a["kept"]]["held_out_force_rmse_n"] > 0
    assert (out / "gain_search.png").read_bytes()[:4] == b"\x89PNG"
    assert "| pmdrnn | 1" in (out / "gain_search.md").read_text()

    sim = ["simulate", "--skill", str(run / "skill"), "--feedback", str(out / "pmdrnn_pi2_gain.pt")]
    assert main(sim + ["--duration", "1", "--out", str(tmp_path / "sim"), "--no-progress"]) == 0

    models = {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")}
    capsys.readouterr()
    assert main(command + ["--workers", "2"]) == 0  # resumes: nothing recomputed
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")} == models
    stages = [line for line in capsys.readouterr().out.splitlines() if "tasks run" in line]
    assert len(stages) == 3 and all(": 0 tasks run" in line for line in stages), stages
    assert main(command[:-1] + ["3"]) == 2  # other settings in the same directory
    assert main(["gain-search", "--run", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert main(command + ["--rollout-environments", "1"]) == 2  # fewer rollout environments: other settings
    bad = ["gain-search", "--run", str(run), "--out", str(tmp_path / "y"), "--rollout-environments", "-1"]
    assert main(bad) == 2 and not (tmp_path / "y" / "gain_search_run.json").exists()


def test_the_integral_search_on_a_tiny_run(tiny_run, tmp_path):
    """`gain-search --integral` (the method pi2_pi): 6 parameters from the paper's model (gains
    1, rates 0), the kept checkpoint is that model with the kept gains and integral action
    and runs in `simulate --feedback`; a settings file written before a setting existed
    resumes where the setting's default is the study's, and only there; more iterations
    extend the study."""
    from drake_polish.feedback.checkpoint import read_checkpoint
    from drake_polish.feedback.inference import load_feedback

    run, out = tiny_run, tmp_path / "pi"
    command = ["gain-search", "--run", str(run), "--out", str(out), "--archs", "linear", "--integral"]
    assert main(command + ["--iterations", "1", "--samples", "3", "--workers", "2"]) == 0
    table = json.loads((out / "gain_search.json").read_text())
    assert table["method"] == "pi2_pi" and table["config"]["search"]["integral"] is True
    rows = table["archs"]["linear"]["iterations"]
    assert rows[0]["gains"] == [1.0] * 3 and rows[0]["integral_rates_per_s"] == [0.0] * 3
    assert all(k >= 0 for k in rows[1]["integral_rates_per_s"])
    sample_rates = []  # every sample's rates reached its passes (the train cost's spread shows it)
    for k in range(3):
        sample_rates.append(
            json.loads(
                (
                    out
                    / "linear"
                    / "iter_00"
                    / f"sample_{k:02d}"
                    / "rollouts"
                    / f"{table['environments']['train'][0]}.json"
                ).read_text()
            )["force_rmse_n"]
        )
    assert len(set(sample_rates)) == 3
    kept = out / "linear_pi2_pi.pt"
    a = table["archs"]["linear"]
    meta = read_checkpoint(kept)[0]
    row = rows[a["kept"]]
    assert meta["training"]["closed_loop"]["method"] == "pi2_pi"
    rng = np.random.default_rng(0)
    dF, s = rng.normal(size=(50, 6)) * 3, np.linspace(1.0, 0.1, 50)
    M = load_feedback(out / "linear" / "paper" / "model.pt").rollout(dF, s, s) * row["gains"]
    expected = M + np.asarray(row["integral_rates_per_s"]) * 0.02 * np.cumsum(M, axis=0)
    np.testing.assert_allclose(load_feedback(kept).rollout(dF, s, s), expected, rtol=1e-5, atol=1e-9)
    assert ("output_integral" in meta) == any(k > 0 for k in row["integral_rates_per_s"])
    assert "integral rates x, y, z [1/s]" in (out / "gain_search.md").read_text()
    sim = ["simulate", "--skill", str(run / "skill"), "--feedback", str(out / "linear_pi2_pi.pt")]
    assert main(sim + ["--duration", "1", "--out", str(tmp_path / "sim"), "--no-progress"]) == 0

    # A settings file written before a setting existed resumes: the missing key counts as its
    # default (input_gains: False, as this loop PI's), and the study recomputes nothing.
    settings = out / "gain_search_run.json"
    full = json.loads(settings.read_text())
    older = json.loads(settings.read_text())
    del older["config"]["search"]["input_gains"]
    settings.write_text(json.dumps(older))
    models = {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")}
    again = command + ["--iterations", "1", "--samples", "3", "--workers", "1"]
    assert main(again) == 0
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")} == models
    assert json.loads(settings.read_text()) == full
    # ...but a missing key whose default is not the study's setting is another study: a
    # gain-only file (no integral: False) does not resume as this loop PI.
    for key in ("integral", "integral_sigma", "max_integral_rate"):
        del older["config"]["search"][key]
    settings.write_text(json.dumps(older))
    assert main(again) == 2

    # More iterations extend the study: its passes so far are kept (iteration j's samples are
    # drawn per (seed, j)), the new iteration's are added, theta_0, theta_1 are unchanged;
    # fewer iterations than the directory holds are refused.
    settings.write_text(json.dumps(full))
    passes = {p: p.stat().st_mtime_ns for p in out.rglob("rollouts/*.npz")}
    assert main(command + ["--iterations", "2", "--samples", "3", "--workers", "1"]) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in passes.items())
    assert any((out / "linear" / "iter_01").glob("sample_*/rollouts/*.npz"))
    extended = json.loads((out / "gain_search.json").read_text())["archs"]["linear"]["iterations"]
    assert [r["iteration"] for r in extended] == [0, 1, 2]
    for before, after in zip(rows, extended):
        assert after["gains"] == before["gains"] and after["held_out_force_rmse_n"] == before["held_out_force_rmse_n"]
    assert json.loads(settings.read_text())["config"]["search"]["iterations"] == 2
    assert main(again) == 2


def test_the_input_gain_search_on_a_tiny_run(tiny_run, tmp_path):
    """`gain-search --integral --input-gains` (pi2_io): 12 parameters; the kept checkpoint reads
    the gained input channels."""
    from drake_polish.feedback.inference import load_feedback

    run, out = tiny_run, tmp_path / "io"
    command = ["gain-search", "--run", str(run), "--out", str(out), "--archs", "pmnn", "--integral", "--input-gains"]
    assert main(command + ["--iterations", "1", "--samples", "2", "--workers", "1"]) == 0
    table = json.loads((out / "gain_search.json").read_text())
    assert table["method"] == "pi2_io" and table["config"]["search"]["input_gains"] is True
    rows, kept = table["archs"]["pmnn"]["iterations"], table["archs"]["pmnn"]["kept"]
    assert rows[0]["input_gains"] == [1.0] * 6 and len(rows[1]["input_gains"]) == 6
    row = rows[kept]
    rng = np.random.default_rng(0)
    dF, s = rng.normal(size=(50, 6)) * 3, np.linspace(1.0, 0.1, 50)
    M = load_feedback(out / "pmnn" / "paper" / "model.pt").rollout(dF * row["input_gains"], s, s) * row["gains"]
    expected = M + np.asarray(row["integral_rates_per_s"]) * 0.02 * np.cumsum(M, axis=0)
    np.testing.assert_allclose(load_feedback(out / "pmnn_pi2_io.pt").rollout(dF, s, s), expected, rtol=1e-5, atol=1e-9)
    assert "input gains f, tau" in (out / "gain_search.md").read_text()


def test_the_normal_force_integral_search_on_a_tiny_run(tiny_run, tmp_path):
    """`gain-search --force-integral` (pi2_fi): 4 parameters (3 log gains, 1 rate); the kept
    checkpoint is the gained model plus the rate times the summed force error mapped by the
    station's normal_force_map, and runs in `simulate --feedback`."""
    from drake_polish.dmp import load_skill
    from drake_polish.feedback.checkpoint import read_checkpoint
    from drake_polish.feedback.inference import load_feedback
    from drake_polish.scenario import load_scenario
    from drake_polish.study.gain_search import study_force_map

    run, out = tiny_run, tmp_path / "fi"
    command = ["gain-search", "--run", str(run), "--out", str(out), "--archs", "linear", "--force-integral"]
    assert main(command + ["--iterations", "1", "--samples", "3", "--workers", "2"]) == 0
    table = json.loads((out / "gain_search.json").read_text())
    assert table["method"] == "pi2_fi" and table["config"]["search"]["integrand"] == "normal_force"
    rows, kept = table["archs"]["linear"]["iterations"], table["archs"]["linear"]["kept"]
    assert rows[0]["normal_force_rate_per_s"] == [0.0] and "integral_rates_per_s" not in rows[0]
    assert len(rows[1]["normal_force_rate_per_s"]) == 1 and rows[1]["normal_force_rate_per_s"][0] >= 0
    row = rows[kept]
    N = study_force_map(load_scenario(run / "scenario.yaml"), load_skill(run / "skill"))
    assert N[2, 2] > 0 and np.count_nonzero(N) == 1  # the plate's normal is the base's z
    rng = np.random.default_rng(0)
    dF, s = rng.normal(size=(50, 6)) * 3, np.linspace(1.0, 0.1, 50)
    M = load_feedback(out / "linear" / "paper" / "model.pt").rollout(dF, s, s) * row["gains"]
    expected = M + row["normal_force_rate_per_s"][0] * 0.02 * np.cumsum(dF @ N.T, axis=0)
    # the checkpoint holds float32 weights: an element near 0 differs by ~1e-8
    np.testing.assert_allclose(
        load_feedback(out / "linear_pi2_fi.pt").rollout(dF, s, s), expected, rtol=1e-5, atol=1e-6
    )
    meta = read_checkpoint(out / "linear_pi2_fi.pt")[0]
    assert meta["training"]["closed_loop"]["method"] == "pi2_fi"
    assert meta["training"]["closed_loop"]["normal_force_integral_rate_per_s"] == row["normal_force_rate_per_s"]
    assert "normal-force integral rate [1/s]" in (out / "gain_search.md").read_text()
    sim = ["simulate", "--skill", str(run / "skill"), "--feedback", str(out / "linear_pi2_fi.pt")]
    assert main(sim + ["--duration", "1", "--out", str(tmp_path / "sim"), "--no-progress"]) == 0

    # ...and its control, the integrator alone (pi2_i): 1 rate, the map zeroed, so its
    # iteration 0 is no feedback and every coupling is the rate times the summed force error.
    alone = tmp_path / "alone"
    command = ["gain-search", "--run", str(run), "--out", str(alone), "--archs", "linear", "--force-integral"]
    # (in this process: the pool's wiring is pi2_fi's above; here every pass reuses its approach)
    assert main(command + ["--zero-map", "--iterations", "1", "--samples", "2", "--workers", "1"]) == 0
    table = json.loads((alone / "gain_search.json").read_text())
    rows, kept = table["archs"]["linear"]["iterations"], table["archs"]["linear"]["kept"]
    assert table["method"] == "pi2_i" and rows[0]["gains"] == [0.0] * 3 and rows[0]["normal_force_rate_per_s"] == [0.0]
    k = rows[kept]["normal_force_rate_per_s"][0]
    expected = k * 0.02 * np.cumsum(dF @ N.T, axis=0)
    np.testing.assert_allclose(
        load_feedback(alone / "linear_pi2_i.pt").rollout(dF, s, s), expected, rtol=1e-5, atol=1e-6
    )
    assert "normal-force integrator alone" in (alone / "gain_search.md").read_text()

    # ...and the second control, the static map N in the linear map's place (pi2_np): a
    # normal-force PI in the coupling, linear only.
    static = tmp_path / "static"
    command = ["gain-search", "--run", str(run), "--out", str(static), "--force-integral", "--static-map"]
    assert main(command + ["--archs", "pmnn"]) == 2  # a network has no linear map to replace
    assert main(command + ["--archs", "linear", "--iterations", "1", "--samples", "2", "--workers", "1"]) == 0
    table = json.loads((static / "gain_search.json").read_text())
    rows, kept = table["archs"]["linear"]["iterations"], table["archs"]["linear"]["kept"]
    assert table["method"] == "pi2_np"
    e = dF @ N.T
    row = rows[kept]
    expected = np.asarray(row["gains"]) * e + row["normal_force_rate_per_s"][0] * 0.02 * np.cumsum(e, axis=0)
    np.testing.assert_allclose(
        load_feedback(static / "linear_pi2_np.pt").rollout(dF, s, s), expected, rtol=1e-5, atol=1e-6
    )
