"""DAgger on a tiny run (study/dagger.py, `drake-polish dagger`): the rollouts hold the
model's own outputs as the loop applied them, no held-out environment is simulated before
the kept iteration is chosen, the kept checkpoint runs as a controller, a rerun computes
nothing, other settings are refused."""

import json

import numpy as np
import pytest

from drake_polish.cli import main

pytestmark = pytest.mark.slow  # a collection, trainings and closed-loop passes


def test_dagger_on_a_tiny_run(tiny_run, tmp_path, capsys, monkeypatch):
    run = tiny_run
    from drake_polish.scenario import load_scenario, scenario_to_yaml
    from drake_polish.sim import closed_loop
    from drake_polish.study import dagger

    held_out = scenario_to_yaml(load_scenario(next(run.glob("eval/*/scenario.yaml"))))
    out = tmp_path / "dagger"
    calls = []  # (held out?, kept checkpoints written by then)
    simulate = closed_loop.simulate_polishing

    def recording(scenario, *args, **kwargs):
        kept = sorted(p.name for p in out.glob("*_dagger.pt"))
        calls.append((scenario_to_yaml(scenario) == held_out, kept))
        return simulate(scenario, *args, **kwargs)

    monkeypatch.setattr(dagger, "simulate_polishing", recording)
    monkeypatch.setattr(closed_loop, "simulate_polishing", recording)
    command = ["dagger", "--run", str(run), "--out", str(out), "--archs", "pmdrnn", "linear", "--iterations", "1"]
    assert main(command + ["--workers", "1"]) == 0  # in this process, so the recording sees every pass

    table = json.loads((out / "dagger.json").read_text())
    assert table["environments"]["held_out"] == ["env_00"] and len(table["environments"]["val"]) == 1
    # 2 archs: model 0 on 3 environments, model 1 on the validation one; then 2 x 2 held-out passes
    assert len(calls) == 2 * (3 + 1) + 4
    assert not any(h for h, _ in calls[:8]) and all(h for h, _ in calls[8:])
    assert all(kept == ["linear_dagger.pt", "pmdrnn_dagger.pt"] for _, kept in calls[8:])
    for arch in ("pmdrnn", "linear"):
        a = table["archs"][arch]
        assert [r["iteration"] for r in a["iterations"]] == [0, 1] and a["kept"] in (0, 1)
        assert all(r["held_out_force_rmse_n"] > 0 and r["val_force_rmse_n"] > 0 for r in a["iterations"])
        assert a["iterations"][1]["rollouts_used"] == 3
    assert table["expert_passes"] == 0  # the demonstrator's labels are the episodes' own targets
    assert (out / "dagger.png").read_bytes()[:4] == b"\x89PNG" and "| pmdrnn | 0" in (out / "dagger.md").read_text()
    # the trainings name their pairs by the path from the history: no absolute path in the run
    history = json.loads((out / "pmdrnn" / "iter_01" / "history.json").read_text())
    names = history["train_episodes"] + history["val_episodes"]
    assert len(names) == 3 + 2 + 1  # the open-loop episodes and the labelled rollouts of model 0
    assert all(not n.startswith("/") and (out / "pmdrnn" / "iter_01" / n).is_file() for n in names), names

    # the rollouts hold what the loop applied: the model's outputs are the logged coupling
    from drake_polish.data import datasets as ds
    from drake_polish.feedback.dagger import load_rollout, rollout_of_log
    from drake_polish.feedback.inference import load_feedback

    episode = ds.episode_paths(run / "dataset1")[0]
    model = load_feedback(out / "pmdrnn" / "iter_00" / "model.pt", arch="pmdrnn")
    env, skill, duration = dagger.episode_setting(ds.load_episode(episode))
    log, _ = simulate(env, skill, feedback=model, duration=duration, progress=False)
    r = rollout_of_log(log, model)
    assert np.abs(r.C_fed_back).max() > 0
    np.testing.assert_allclose(r.C_fed_back, log["coupling"], rtol=1e-9, atol=1e-12)
    stored = load_rollout(out / "pmdrnn" / "iter_00" / "rollouts" / episode.name)
    np.testing.assert_allclose(stored.C_fed_back, r.C_fed_back, rtol=1e-9, atol=1e-12)

    # the kept checkpoint is a controller of `simulate --feedback`
    assert (
        main(
            [
                "simulate",
                "--skill",
                str(run / "skill"),
                "--feedback",
                str(out / "pmdrnn_dagger.pt"),
                "--duration",
                "1",
                "--out",
                str(tmp_path / "sim"),
                "--no-progress",
            ]
        )
        == 0
    )

    models = {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")}
    capsys.readouterr()
    assert main(command + ["--workers", "2"]) == 0  # resumes: nothing recomputed
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")} == models
    assert "0 tasks run" in capsys.readouterr().out
    # parallel equals serial: PMDRNN's iteration 1 and its held-out pass, redone on 2 workers
    import shutil

    redo = [out / "pmdrnn" / "iter_01", out / "eval" / "env_00" / "pmdrnn" / "iter_01"]
    before = {p: p.read_bytes() for d in redo for p in sorted(d.rglob("*")) if p.suffix in (".pt", ".npz")}
    metrics = json.loads((redo[1] / "metrics.json").read_text())
    for d in redo:
        shutil.rmtree(d)
    assert main(command + ["--workers", "2"]) == 0
    assert {p: p.read_bytes() for p in before} == before
    again = json.loads((redo[1] / "metrics.json").read_text())
    assert (
        again["force_rmse_n"] == metrics["force_rmse_n"]
        and again["force_rmse_first_half_n"] == metrics["force_rmse_first_half_n"]
    )
    assert main(["dagger", "--run", str(run), "--out", str(out), "--archs", "pmdrnn", "linear"]) == 2
    assert main(["dagger", "--run", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2


def test_dagger_with_pi2_labels(tiny_run, tmp_path):
    """labels "pi2": one PI2 run per dataset environment (its trials and expert.npz), the
    rollouts labelled by the coupling it found there."""
    run = tiny_run
    from drake_polish.data import datasets as ds
    from drake_polish.feedback.pi2 import Pi2Config
    from drake_polish.study.dagger import DaggerConfig, expert, run_dagger
    from drake_polish.study.tasks import Backend

    config = DaggerConfig(
        iterations=1, labels="pi2", archs=["linear"], episodes=2, pi2=Pi2Config(iterations=1, samples=2, n_basis=4)
    )
    out = tmp_path / "dagger_pi2"
    table = run_dagger(run, out, config, Backend(2), log=lambda *a: None)
    episodes = ds.episode_paths(run / "dataset1")[:2]
    assert not (out / "labels" / "episode_0002").exists()
    for p in episodes:
        d = out / "labels" / p.stem
        assert len(list(d.glob("iter_00/sample_*.json"))) == 2 and (d / "expert.json").is_file()
        assert (d / "nominal.json").is_file() and (d / "final.json").is_file()
        ep = ds.load_episode(p)
        with np.load(d / "final.npz") as f:
            np.testing.assert_allclose(expert(ep, str(out / "labels")).at(f["s"]), f["C"], atol=1e-12)
    assert table["config"]["labels"] == "pi2" and table["archs"]["linear"]["iterations"][1]["held_out_force_rmse_n"] > 0
    assert table["expert_passes"] == 2 * (1 + 2 + 1)  # per environment: the nominal, 2 samples, the final weights'
