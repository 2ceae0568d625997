"""drake-polish reproduce: its config, the held-out environments, and a tiny reproduction end
to end (2 episodes per dataset, a few epochs, short passes) checking every report section,
figure and JSON key."""

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from drake_polish.errors import InputError
from drake_polish.scenario import NOMINAL_SCENARIO
from drake_polish.study.layout import (
    CONTROLLERS,
    DATASETS,
    ReproduceConfig,
    RunLayout,
    held_out_environments,
    load_config,
    save_config,
    training_seeds,
)
from drake_polish.study.reproduce import prepare

pytestmark = pytest.mark.slow  # the whole reproduction pipeline and its configs' runs


def test_quick_lowers_episodes_and_epochs_only():
    full, quick = ReproduceConfig.full_settings(), ReproduceConfig.quick_settings()
    changed = {f.name for f in dataclasses.fields(ReproduceConfig) if getattr(full, f.name) != getattr(quick, f.name)}
    # Training episodes of both datasets and epochs; the held-out environments stay.
    assert changed == {"quick", "dataset1_episodes", "dataset2_episodes", "epochs"}
    assert quick.epochs < full.epochs and quick.dataset1_episodes < full.dataset1_episodes
    assert full.epochs == 3000


def test_config_round_trip_and_errors(tmp_path):
    c = ReproduceConfig(epochs=7, duration=2.5, controllers=["none", "pmdrnn"])
    save_config(c, tmp_path / "r.yaml")
    back = load_config(tmp_path / "r.yaml")
    assert back == c
    assert load_config(data="{epochs: 9}", defaults=back).epochs == 9
    with pytest.raises(InputError, match="controllers"):
        load_config(data="{controllers: [none, magic]}")
    with pytest.raises(InputError, match="closed_loop_dataset"):
        load_config(data="{closed_loop_dataset: dataset3}")
    with pytest.raises(InputError, match="epochss"):
        load_config(data="{epochss: 1}")
    with pytest.raises(InputError, match="no such reproduce config"):
        load_config(tmp_path / "missing.yaml")


def test_held_out_seeds_are_disjoint_from_training_seeds():
    c = ReproduceConfig(held_out_environments=5)
    train = {s for seeds in training_seeds(c).values() for s in seeds}
    envs = held_out_environments(c)
    assert len(envs) == 5 and len({e["id"] for e in envs}) == 5
    assert not train & {e["seed"] for e in envs}
    # Perturbed (not nominal), and reproducible from the seed.
    assert all(e["perturbation"]["normal_offset"] != 0.0 for e in envs)
    assert held_out_environments(c) == envs
    with pytest.raises(InputError, match="held_out_seed"):
        training_seeds(ReproduceConfig(held_out_seed=10))


def test_prepare_refuses_a_different_run(tmp_path):
    prepare(ReproduceConfig(epochs=5), tmp_path / "run")
    prepare(ReproduceConfig(epochs=5), tmp_path / "run")  # the same: resume
    with pytest.raises(InputError, match="different reproduction"):
        prepare(ReproduceConfig(epochs=6), tmp_path / "run")
    assert (tmp_path / "run" / "scenario.yaml").is_file()


def test_prepare_resumes_a_run_whose_scenario_file_moved(tmp_path):
    """The same scenario found at another path (another checkout) resumes the run; another
    scenario there is another reproduction."""
    for name, text in (("a", NOMINAL_SCENARIO.read_text()), ("b", NOMINAL_SCENARIO.read_text())):
        (tmp_path / name).mkdir()
        (tmp_path / name / "nominal.yaml").write_text(text)
    prepare(ReproduceConfig(epochs=5, scenario=str(tmp_path / "a" / "nominal.yaml")), tmp_path / "run")
    prepare(ReproduceConfig(epochs=5, scenario=str(tmp_path / "b" / "nominal.yaml")), tmp_path / "run")
    assert load_config(tmp_path / "run" / "reproduce.yaml").scenario == str(tmp_path / "b" / "nominal.yaml")
    (tmp_path / "b" / "nominal.yaml").write_text((NOMINAL_SCENARIO.parent / "realistic.yaml").read_text())
    with pytest.raises(InputError, match="different reproduction"):
        prepare(ReproduceConfig(epochs=5, scenario=str(tmp_path / "b" / "nominal.yaml")), tmp_path / "run")
    with pytest.raises(InputError, match="different reproduction"):  # other settings, same scenario
        prepare(ReproduceConfig(epochs=6, scenario=str(tmp_path / "a" / "nominal.yaml")), tmp_path / "run")


def _pieces_missing():
    import importlib

    needs = {
        "drake_polish.sim.closed_loop": ("simulate_polishing", "simulate_force_pi", "save_log"),
        "drake_polish.sim.demonstrator": ("demonstrate_skill",),
        "drake_polish.feedback.training": ("train",),
        "drake_polish.feedback.inference": ("load_feedback",),
        "drake_polish.dmp": ("load_skill",),
        "drake_polish.study.collect": ("run_collection",),
        "drake_polish.study.reproduce": ("stage_nominal", "stage_collect", "stage_train", "stage_evaluate"),
    }
    missing = []
    for mod, names in needs.items():
        try:
            m = importlib.import_module(mod)
        except ImportError:
            missing.append(mod)
            continue
        missing += [f"{mod}.{n}" for n in names if not hasattr(m, n)]
    return missing


def test_the_reproduction_pieces_are_there():
    """What the reproduction (and the tests below) call: a rename fails here, fast, instead
    of turning the end-to-end test into a skip."""
    missing = _pieces_missing()
    assert not missing, f"pieces of the reproduction missing: {', '.join(missing)}"


@pytest.fixture(scope="module")
def tiny(tiny_reproduction):
    """The tiny reproduction (tests/study/conftest.py: built once a session, as the Dask
    test's reference too) and a copy of its run directory as it stood right after the
    collection; its report as written, before the tests add to the run (which only this
    module does)."""
    from types import SimpleNamespace

    missing = _pieces_missing()
    assert not missing, f"pieces of the reproduction missing: {', '.join(missing)}"
    r = tiny_reproduction
    return SimpleNamespace(**vars(r), report_md=(r.reference / "report.md").read_text())


@pytest.mark.slow
def test_tiny_reproduction_end_to_end(tiny, tmp_path):
    out, config = tiny.out, tiny.config
    layout = RunLayout(out)
    data = json.loads(layout.report_json.read_text())
    for d in DATASETS:
        for a in ("pmnn", "pmdrnn"):
            assert math.isfinite(data["training_error"][d][a])
            assert layout.model(d, a).is_file()
    for key in ("force_rmse_n", "force_rmse_first_half_n"):
        assert set(data[key]) == set(CONTROLLERS)
        assert all(math.isfinite(v) for v in data[key].values()), data[key]
    assert len(data["held_out_environments"]) == 1
    for name, rel in data["figures"].items():
        assert (out / rel).read_bytes()[:4] == b"\x89PNG"
    assert {"training_curves", "force_tracking_env_00"} <= set(data["figures"])
    md = layout.report_md.read_text()
    for section in (
        "## Data",
        "## Training error",
        "## Closed-loop force tracking",
        "## Held-out environments",
        "## Checks against the paper's claims",
        "## What differs from the paper and why",
        "## Timings",
    ):
        assert section in md, section
    assert data["datasets"]["dataset1"]["episodes"] == 2
    for artefact in (layout.config, layout.scenario, layout.env_scenario("env_00"), layout.timings):
        assert artefact.is_file()
    # The nominal reference run (the nominal skill, no feedback, nominal environment): the
    # removal table's depth errors are measured against its map.
    nominal = json.loads((layout.nominal / "metrics.json").read_text())
    assert nominal["controller"] == "none" and nominal["environment"] == "nominal"
    assert nominal["sim_s"] == config.duration and nominal["removal_volume_m3"] > 0
    assert "nominal" in json.loads(layout.timings.read_text())
    assert data["removal"]["reference"] == "nominal/removal.npz"
    assert all(math.isfinite(data["removal"]["mean"][c]["depth_error_rel"]) for c in CONTROLLERS)
    assert "## Material removal" in md and "`nominal/removal.npz`" in md

    import subprocess
    import sys

    # experiments/replay_target.py on a training episode: scale 0 is the nominal run itself
    replay = Path(__file__).resolve().parents[2] / "experiments" / "replay_target.py"
    episode = next(
        p
        for p in sorted(layout.dataset("dataset1").glob("episode_*.npz"))
        if not json.loads(p.with_suffix(".json").read_text())["nominal"]
    )  # a perturbed one
    proc = subprocess.run(
        [sys.executable, str(replay), str(episode), "--scales", "0", "1", "--out", str(tmp_path / "replay.json")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads((tmp_path / "replay.json").read_text())["rows"]
    assert [r["scale"] for r in rows] == [0.0, 1.0] and all(math.isfinite(r["force_rmse_n"]) for r in rows)
    assert rows[0]["force_rmse_n"] == pytest.approx(rows[0]["nominal_rmse_n"], rel=1e-6)
    assert rows[1]["force_rmse_n"] != pytest.approx(rows[0]["force_rmse_n"], rel=1e-3)

    # experiments/first_sample.py: the episodes start with a real reading (dF[0] was
    # -F_expected, ~26 N, before the sensor sampled at t = 0) and a held first target row
    proc = subprocess.run(
        [sys.executable, str(replay.parent / "first_sample.py"), str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    first = json.loads(proc.stdout)[str(out)]
    for stats in first.values():
        assert stats["first_target_row_equals_second"]
        assert stats["nominal_episodes"] == 0 or max(stats["nominal_dF0_norm_n"]) < 1.0

    # experiments/input_sensitivity.py: the closed-loop models' response to an offset per channel
    proc = subprocess.run(
        [sys.executable, str(replay.parent / "input_sensitivity.py"), str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    sens = json.loads((out / "input_sensitivity" / "input_sensitivity.json").read_text())["models"]
    assert set(sens) == {"linear", "pmnn", "pmdrnn"}
    assert all(len(m["mean"]) == 6 and all(math.isfinite(v) for v in m["mean"]) for m in sens.values())
    assert sens["linear"]["mean"][2] > 0  # C = K dF: an fz offset moves C_z

    # experiments/surrogate_check.py: the closed-loop surrogate against the run's Drake logs
    proc = subprocess.run(
        [sys.executable, str(replay.parent / "surrogate_check.py"), str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    check = json.loads((out / "surrogate_check" / "surrogate_check.json").read_text())
    assert [r["environment"] for r in check["rows"]] == ["env_00"] and np.shape(check["K_G"]) == (3, 6)
    assert all(math.isfinite(v) for a in ("linear", "pmnn", "pmdrnn") for v in check["rows"][0][a].values())

    # analysis/ablation.py over the same run: two seeds of a variant (here with the surrogate
    # fine-tune), evaluated as the run was
    script = Path(__file__).resolve().parents[2] / "analysis" / "ablation.py"
    abl = tmp_path / "ablation"
    proc = subprocess.run(
        [
            sys.executable,
            str(script),
            str(out),
            "--out",
            str(abl),
            "--archs",
            "pmnn",
            "--seeds",
            "0",
            "1",
            "--set",
            "{grad_clip: 0.0, experimental: {surrogate: {epochs: 1}}}",
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((abl / "ablation.json").read_text())
    seeds = result["summary"]["pmnn"]["seeds"]
    assert set(seeds) == {"0", "1"} and all(math.isfinite(r["force_rmse_n"]) for r in seeds.values())
    assert json.loads((abl / "seed_1" / "pmnn_history.json").read_text())["config"]["seed"] == 1
    history = json.loads((abl / "seed_1" / "pmnn_history.json").read_text())
    assert history["config"]["grad_clip"] == 0.0
    assert history["surrogate"]["epoch"] == [1] and math.isfinite(history["surrogate"]["final_rmse_n"]["train"])
    assert history["config"]["epochs"] == config.epochs  # the run's epochs, not the paper's 3000
    assert "| pmnn | 1 |" in (abl / "ablation.md").read_text()
    # the report shows the variants found under RUN/ablation/NAME
    (out / "ablation").mkdir()
    abl.rename(out / "ablation" / "two_seeds")
    proc = subprocess.run([sys.executable, str(script.parent / "report.py"), str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    md = layout.report_md.read_text()
    assert "## Training variants (analysis/ablation.py)" in md and "| two_seeds | 2 |" in md
    for heading in (
        "## Which force-error channels do the models act on?",
        "## The closed-loop surrogate against Drake",
    ):
        assert heading in md
    assert set(json.loads(layout.report_json.read_text())["diagnostics"]) == {"input_sensitivity", "surrogate_check"}
    assert "two_seeds" in json.loads(layout.report_json.read_text())["ablations"]


# Report entries that measure this machine's speed, not the reproduction.
WALL_CLOCK_KEYS = {"timings_s", "real_time_factor", "cpu_real_time_factor", "wall_s", "cpu_s", "wall_time_s"}


def _comparable_report(report: dict, run_dir: Path):
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if k not in WALL_CLOCK_KEYS}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x.replace(str(run_dir), "<run>") if isinstance(x, str) else x

    return strip(report)


def _comparable_markdown(md: str, run_dir: Path) -> list:
    """report.md's lines without the Timings section and the real-time factor column."""
    lines, skip, drop_last_cell = [], False, False
    for line in md.replace(str(run_dir), "<run>").splitlines():
        if line.startswith("## "):
            skip = line == "## Timings"
        if skip:
            continue
        if line.startswith("|") and line.rstrip().endswith("| real-time factor |"):
            drop_last_cell = True
        elif not line.startswith("|"):
            drop_last_cell = False
        lines.append(line.rstrip().rsplit("|", 2)[0] + "|" if drop_last_cell else line)
    return lines


@pytest.mark.slow
def test_a_reproduction_stopped_after_the_collection_resumes_to_the_same_report(tiny, tmp_path, capsys):
    """Resuming: the run directory as a reproduction stopped right after the collection
    left it, in its place (episodes name their skill by its absolute path: a run directory
    resumes where it was made). Rerun, stopped again (Ctrl-C) when the evaluation starts,
    then rerun to the end: the demonstration and the episodes are kept as they were (not
    redone), the models of the second invocation are kept by the third, and the report is
    the uninterrupted run's (but for wall-clock timings)."""
    import os

    finished = tmp_path / "finished"
    os.rename(tiny.out, finished)  # the uninterrupted run steps aside; put back below
    try:
        os.rename(tiny.after_collect, tiny.out)
        try:
            _stop_and_resume(tiny, capsys)
        finally:
            os.rename(tiny.out, tiny.after_collect)
    finally:
        os.rename(finished, tiny.out)


def _stop_and_resume(tiny, capsys):
    from drake_polish.cli import main
    from drake_polish.study import reproduce as rp

    out = tiny.out
    layout = RunLayout(out)
    assert not layout.report_json.exists() and not layout.model("dataset1", "pmnn").exists()

    def state(p):  # collection.json is rewritten (the same) on every run; the rest is not touched
        return p.read_bytes() if p.name == "collection.json" else (p.stat().st_mtime_ns, p.read_bytes())

    kept = {p: state(p) for d in ("skill", "dataset1", "dataset2") for p in sorted((out / d).rglob("*")) if p.is_file()}
    assert sum(p.suffix == ".npz" and p.parent.name.startswith("dataset") for p in kept) == 4
    argv = ["reproduce", "--config", str(tiny.config_file), "--out", str(out)]

    # Stopped after the collection on purpose: the held-out environments defined (what the
    # closed-loop commands read besides the skill and the datasets), nothing trained, no report.
    shutil.rmtree(out / "eval", ignore_errors=True)
    assert main(argv + ["--until", "collect"]) == 0
    captured = capsys.readouterr()
    assert "stopped after the collect stage" in captured.out, captured.err[-2000:]
    assert "[reproduce] collect: already there" in captured.err and "[reproduce] train" not in captured.err
    assert json.loads(layout.environments.read_text())["environments"] == held_out_environments(tiny.config)
    assert not layout.model("dataset1", "pmnn").exists() and not layout.report_json.exists()
    timings_before = layout.read_timings()

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rp, "stage_evaluate", interrupt)
        try:
            code = main(argv)
        except KeyboardInterrupt:
            pytest.fail("the command let Ctrl-C through")
    err = capsys.readouterr().err
    assert code == 130 and "interrupted" in err, err[-2000:]
    assert "[reproduce] demonstrate: already there" in err and "[reproduce] collect: already there" in err
    assert "[reproduce] nominal: already there" in err
    assert "[reproduce] train: done" in err
    models = {
        p: p.stat().st_mtime_ns
        for d in DATASETS
        for a in ("pmnn", "pmdrnn", "linear")
        for p in (layout.model(d, a), layout.history(d, a))
    }
    assert all(p.is_file() for p in models) and not layout.report_json.exists()

    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "[reproduce] train: already there" in err and "[reproduce] evaluate: done" in err, err[-2000:]
    assert {p: p.stat().st_mtime_ns for p in models} == models
    assert {p: state(p) for p in kept} == kept
    timings = layout.read_timings()
    for stage in ("demonstrate", "nominal", "collect"):  # recorded by the first invocation only
        assert timings[stage] == timings_before[stage]
    assert {"train", "evaluate", "report"} <= set(timings)

    resumed = json.loads(layout.report_json.read_text())
    assert _comparable_report(resumed, out) == _comparable_report(tiny.report, tiny.out)
    assert _comparable_markdown(layout.report_md.read_text(), out) == _comparable_markdown(tiny.report_md, tiny.out)


def test_cli_bad_config_exits_2(tmp_path, capsys):
    from drake_polish.cli import main
    from drake_polish.study.reproduce import reproduce

    with pytest.raises(InputError, match="until: one of demonstrate, collect, train"):
        reproduce(ReproduceConfig.quick_settings(), tmp_path / "r", until="evaluate")

    assert main(["reproduce", "--quick", "--out", str(tmp_path / "r"), "--config-set", "{epochs: 0}"]) == 2
    err = capsys.readouterr().err
    assert "epochs" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "r"), "--config-set", "{closed_loop_samples: 1}"]) == 2
    assert "closed_loop_samples" in capsys.readouterr().err and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_closed_loop_methods_extend_a_finished_run(tiny, tmp_path, capsys):
    """`reproduce --closed-loop dagger` on a finished run: the paper's five controllers keep
    their numbers, <arch>_dagger join them in report.json with checkpoints `simulate
    --feedback` runs, and the report gains the learning curve and the ILC ceiling."""

    from drake_polish.cli import main

    out = tmp_path / "tiny"
    shutil.copytree(tiny.out, out)
    command = ["reproduce", "--config", str(tiny.config_file), "--out", str(out), "--closed-loop", "dagger"]
    assert main(command + ["--config-set", "{closed_loop_iterations: 1}"]) == 0
    report = json.loads((out / "report.json").read_text())
    for c in CONTROLLERS:
        assert report["force_rmse_n"][c] == pytest.approx(tiny.report["force_rmse_n"][c], rel=1e-12)
    for arch in ("linear", "pmnn", "pmdrnn"):
        assert report["force_rmse_n"][f"{arch}_dagger"] > 0
        assert (out / "models" / "dataset1" / f"{arch}_dagger.pt").is_file()
    assert report["controllers"][-3:] == ["pmnn_dagger", "pmdrnn_dagger", "linear_dagger"]
    assert report["closed_loop"]["dagger"]["archs"]["pmdrnn"]["kept"] in (0, 1)
    assert len(report["closed_loop"]["ilc_ceiling"]["mean"]) == 5
    md = (out / "report.md").read_text()
    assert "## Learning in the loop" in md and "ILC ceiling" in md and "figures/closed_loop_dagger.png" in md
    assert (out / "figures" / "closed_loop_dagger.png").is_file()
    model = out / "models" / "dataset1" / "pmdrnn_dagger.pt"
    sim = ["simulate", "--skill", str(out / "skill"), "--feedback", str(model), "--duration", "1"]
    assert main(sim + ["--out", str(tmp_path / "sim"), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(command + ["--config-set", "{closed_loop_dataset: dataset2}"]) == 2  # another reproduction
    assert main(command[:-1] + ["ilc"]) == 2  # not a method


@pytest.mark.slow
def test_the_gain_searches_extend_a_finished_run(tiny, tmp_path):
    """`reproduce --closed-loop pi2_gain pi2_pi pi2_fi` in one call (pi2_pi: with integral
    action; pi2_fi: with an integrator on the normal-force error): <arch>_<method> beside the
    paper's five (whose numbers do not change), each checkpoint the paper's model with its
    method's kept gains (and rates). One call rather than one a method: the three searches are
    the same code with three settings (each searched on its own in test_gain_search_study.py),
    and the run's ILC ceiling and report are made once."""
    from drake_polish.cli import main
    from drake_polish.feedback.checkpoint import read_checkpoint

    methods = ["pi2_gain", "pi2_pi", "pi2_fi"]
    out = tmp_path / "tiny"
    shutil.copytree(tiny.out, out)
    command = ["reproduce", "--config", str(tiny.config_file), "--out", str(out), "--closed-loop", *methods]
    # 2 samples an iteration (closed_loop_samples) rather than each method's default of twice its
    # dimension (6, 12, 8; test_gain_search.py): the wiring is the same, at a third of the passes.
    settings = "{closed_loop_iterations: 1, closed_loop_samples: 2}"
    assert main(command + ["--config-set", settings, "--workers", "2"]) == 0
    report = json.loads((out / "report.json").read_text())
    for c in CONTROLLERS:
        assert report["force_rmse_n"][c] == pytest.approx(tiny.report["force_rmse_n"][c], rel=1e-12)
    assert report["controllers"][-9:] == [f"{a}_{m}" for m in methods for a in ("pmnn", "pmdrnn", "linear")]
    md = (out / "report.md").read_text()
    for method in methods:
        table = report["closed_loop"][method]
        for arch in ("linear", "pmnn", "pmdrnn"):
            a = table["archs"][arch]
            kept = a["iterations"][a["kept"]]
            assert report["force_rmse_n"][f"{arch}_{method}"] == pytest.approx(a["force_rmse_n"], rel=1e-12)
            path = out / "models" / "dataset1" / f"{arch}_{method}.pt"
            meta = read_checkpoint(path)[0]["training"]["closed_loop"]
            assert meta["output_gain"] == kept["gains"]
            assert meta.get("output_integral_rate_per_s") == kept.get("integral_rates_per_s")
            assert meta.get("normal_force_integral_rate_per_s") == kept.get("normal_force_rate_per_s")
            assert ("integral_rates_per_s" in kept) == (method == "pi2_pi")
            assert ("normal_force_rate_per_s" in kept) == (method == "pi2_fi")
        study = json.loads((out / "closed_loop" / method / "gain_search.json").read_text())
        assert study["config"]["search"]["samples"] == 2
        law = {"pi2_gain": "log output gains of", "pi2_pi": "integral rates", "pi2_fi": "normal-force error"}[method]
        assert f"{method}: PI2 over the log output gains" in md and law in md
        assert f"figures/closed_loop_{method}.png" in md


@pytest.mark.slow
def test_a_diverged_training_of_the_other_dataset_is_reported_not_fatal(tiny, tmp_path, monkeypatch, capsys):
    """A dataset-2 model whose loss turns non-finite (the paper's settings on realistic.yaml's
    noisy targets did) is recorded and reported; the study finishes, the closed loop's models
    and numbers unchanged. On the closed loop's dataset the same is a failure (exit 1)."""
    from drake_polish.cli import main
    from drake_polish.feedback.training import TrainingDiverged
    from drake_polish.study import jobs

    out = tmp_path / "tiny"
    shutil.copytree(tiny.out, out)
    for name in ("pmdrnn.pt", "pmdrnn_history.json"):
        (out / "models" / "dataset2" / name).unlink()

    def diverging(config, *args, **kwargs):
        raise TrainingDiverged("training diverged at epoch 7 (loss nan)", 7)

    monkeypatch.setattr(jobs, "train_and_save", diverging)
    command = ["reproduce", "--config", str(tiny.config_file), "--out", str(out), "--workers", "1"]
    assert main(command) == 0
    printed = capsys.readouterr()
    assert "DIVERGED trained pmdrnn on dataset2" in printed.err and "PMDRNN diverged (epoch 7)" in printed.out
    record = json.loads((out / "models" / "dataset2" / "pmdrnn_diverged.json").read_text())
    assert record == {"arch": "pmdrnn", "epoch": 7, "error": "training diverged at epoch 7 (loss nan)"}
    report = json.loads((out / "report.json").read_text())
    assert report["training_diverged"] == {"dataset2": {"pmdrnn": record}}
    assert report["force_rmse_n"] == tiny.report["force_rmse_n"]
    md = (out / "report.md").read_text()
    assert (
        "| PMDRNN | diverged at epoch 7 |" in md
        and "PMDRNN's training diverged at epoch 7 (loss nan), at the paper's settings" in md
    )
    assert main(command) == 0  # a rerun does not retrain it
    (out / "models" / "dataset1" / "pmnn.pt").unlink()
    capsys.readouterr()
    assert main(command) == 1  # the closed loop's model cannot be missing: one error line
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "drake-polish reproduce: error: training diverged at epoch 7 (loss nan)"
    )
    assert not (out / "models" / "dataset1" / "pmnn_diverged.json").exists()
