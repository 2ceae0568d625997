"""Training variants in closed loop: retrain a reproduction's feedback models with other data,
settings or seeds and run them on its held-out environments, exactly as its evaluation does
(reproduce.evaluate_one). The command line is analysis/ablation.py; the sweep
(study/sweep.py) runs the seeds through `run_ablation`.

OUT/seed_<k>/<arch>.pt, <arch>_history.json, eval/<env>/<arch>/{log.npz, metrics.json}, and
OUT/ablation.json, OUT/ablation.md: per arch and seed the training errors and the mean
closed-loop force RMSE (whole pass, first half), then the spread over seeds. Finished
trainings and evaluations are kept on a re-run, so OUT holds one variant:
OUT/ablation_config.json records what they were made with (the training data, the training
and scenario overrides, the epochs), and a re-run with other ones is refused (more seeds or
archs of the same variant are welcome).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from drake_polish.data.datasets import load_episodes
from drake_polish.errors import InputError
from drake_polish.feedback.config import TrainingConfig, load_training_config, validate_training_config
from drake_polish.fileio import read_json, write_json, write_text
from drake_polish.scenario import load_scenario, save_scenario
from drake_polish.study.jobs import EvalJob, TrainJob, evaluate_one, paper_training_config, train_one
from drake_polish.study.layout import RunLayout
from drake_polish.study.reproduce import _run_jobs
from drake_polish.study.tasks import Backend

CONFIG_FILE = "ablation_config.json"  # what OUT's variant was made with (check_variant)


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr)


def run_ablation(
    run,
    out,
    data=None,
    archs=("pmnn", "pmdrnn"),
    seeds=(0,),
    overrides: str = "",
    scenario_overrides: str = "",
    workers: int = 2,
    log=_stderr,
    scheduler=None,
) -> dict:
    """Trains every arch on the episodes of `data` (episode directories; default the run's
    closed-loop dataset) once per training seed (the seed of the split, the initialisation and
    the batches), as the run trained them (the paper's settings and the run's epochs) with
    `overrides` (TrainingConfig keys as YAML) over them, and evaluates each model on each of the
    run's held-out environments; `scenario_overrides` (scenario YAML) applies over every
    environment's scenario for the evaluation only (OUT/scenarios/<env>.yaml). The jobs run in
    `workers` local processes or on the Dask `scheduler` (study/tasks.py). Returns
    {"meta", "summary"} as written to OUT/ablation.json."""
    run, out = Path(run), Path(out)
    layout = RunLayout(run)
    data = [str(d) for d in (data or [layout.dataset(layout.closed_loop_dataset())])]
    envs = layout.held_out_scenarios()
    episodes = sum(len(load_episodes(d)) for d in data)  # also checks every directory
    scenario = load_scenario(run / "scenario.yaml")
    run_epochs = int(layout.read_config().get("epochs", TrainingConfig().epochs))
    # the run's training (the paper's settings, its epochs, the skill's kernels) with the
    # overrides over it; bad overrides fail here, before any work
    base = load_training_config(data=overrides, defaults=paper_training_config(scenario, "pmdrnn", run_epochs, 0))
    check_variant(out, run, data, overrides, scenario_overrides, base.epochs)
    env_files = {e.parent.name: e for e in envs}  # the scenario each environment is evaluated in
    if scenario_overrides:
        for name, env in env_files.items():
            path = out / "scenarios" / f"{name}.yaml"
            save_scenario(load_scenario(env, data=scenario_overrides), path)  # bad overrides fail here
            env_files[name] = path
    train_jobs, eval_jobs = [], []
    for seed in seeds:
        d = out / f"seed_{seed}"
        for arch in archs:
            model, history = d / f"{arch}.pt", d / f"{arch}_history.json"
            if not (model.is_file() and history.is_file()):
                config = dataclasses.replace(base, seed=seed, model=dataclasses.replace(base.model, arch=arch))
                validate_training_config(config, "--set")
                train_jobs.append(
                    TrainJob(
                        config,
                        tuple(str(Path(p).resolve()) for p in data),
                        str(model.resolve()),
                        str(history.resolve()),
                        f"{arch} seed {seed}",
                    )
                )
            for env in envs:
                e = d / "eval" / env.parent.name / arch
                if not (e / "metrics.json").is_file():
                    eval_jobs.append(
                        EvalJob(
                            env_id=env.parent.name,
                            controller=arch,
                            scenario=str(env_files[env.parent.name].resolve()),
                            skill=str((run / "skill").resolve()),
                            model=str(model.resolve()),
                            log=str((e / "log.npz").resolve()),
                            metrics=str((e / "metrics.json").resolve()),
                        )
                    )
    backend = Backend(workers, scheduler)
    _run_jobs(train_one, train_jobs, backend, log, lambda j: f"trained {j.label}", "train")
    _run_jobs(
        evaluate_one,
        eval_jobs,
        backend,
        log,
        lambda j: f"evaluated {Path(j.model).relative_to(out.resolve())} on {j.env_id}",
        "evaluate",
    )
    results: dict = {}
    for seed in seeds:
        d = out / f"seed_{seed}"
        for arch in archs:
            final = read_json(d / f"{arch}_history.json")["final"]
            metrics = [read_json(d / "eval" / env.parent.name / arch / "metrics.json") for env in envs]
            results.setdefault(arch, {})[seed] = {
                "train_error": final.get("train_error_teacher"),
                "val_error": final.get("val_error"),
                "force_rmse_n": float(np.mean([m["force_rmse_n"] for m in metrics])),
                "force_rmse_first_half_n": float(np.mean([m["force_rmse_first_half_n"] for m in metrics])),
                "per_environment": [m["force_rmse_n"] for m in metrics],
            }
    summary = summarise(results)
    meta = {
        "run": str(run),
        "data": data,
        "episodes": episodes,
        "epochs": base.epochs,
        "overrides": overrides,
        "scenario_overrides": scenario_overrides,
        "archs": list(archs),
        "seeds": list(seeds),
        "environments": [e.parent.name for e in envs],
    }
    result = {"meta": meta, "summary": summary}
    write_json(out / "ablation.json", result)
    write_text(out / "ablation.md", markdown(summary, meta))
    return result


def check_variant(out: Path, run: Path, data, overrides: str, scenario_overrides: str, epochs: int) -> None:
    """Writes OUT/ablation_config.json on the first run; on a re-run refuses (InputError naming
    it) one whose data, overrides, scenario overrides or epochs differ, before any file of the
    directory is touched: its finished trainings and evaluations would be kept as if they
    were the new variant's. Data inside the run directory is recorded relative to it (a run
    moved with its ablations stays the same variant)."""

    def where(d) -> str:
        d = Path(d).resolve()
        return str(d.relative_to(run.resolve())) if d.is_relative_to(run.resolve()) else str(d)

    config = {
        "data": [where(d) for d in data],
        "overrides": overrides,
        "scenario_overrides": scenario_overrides,
        "epochs": int(epochs),
    }
    path = out / CONFIG_FILE
    if path.is_file():
        before = read_json(path)
        differ = [key for key in config if not isinstance(before, dict) or before.get(key) != config[key]]
        if differ:
            raise InputError(
                path, f"this ablation directory holds another variant (other {', '.join(differ)}); use another --out"
            )
        return
    write_json(path, config)


def summarise(results: dict) -> dict:
    """{arch: {"seeds": {seed: row}, "force_rmse_n": {mean, min, max}, ...}} from per-run rows."""
    out = {}
    for arch, seeds in results.items():
        rows = list(seeds.values())
        spread = {}
        for key in ("force_rmse_n", "force_rmse_first_half_n", "train_error", "val_error"):
            v = np.array([r[key] for r in rows if r.get(key) is not None], dtype=float)
            spread[key] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())} if v.size else None
        out[arch] = {"seeds": seeds, **spread}
    return out


def markdown(summary: dict, meta: dict) -> str:
    L = [
        "# Training variants in closed loop\n",
        f"Run `{meta['run']}`; data: {', '.join(f'`{d}`' for d in meta['data'])} "
        f"({meta['episodes']} episodes, {meta.get('epochs', '?')} epochs); "
        f"overrides: `{meta['overrides'] or 'none (the defaults)'}`; scenario overrides in the evaluation: "
        f"`{meta.get('scenario_overrides') or 'none'}`; held-out environments: "
        f"{', '.join(meta['environments'])}. Errors: the trainer's normalised MSE (training teacher-forced, "
        "validation free-running); force RMSE: mean over the environments [N].\n",
        "| arch | seed | training error | validation error | force RMSE [N] | first half [N] | per environment [N] |",
        "|---|---|---|---|---|---|---|",
    ]

    def f(v, spec=".3g"):
        return "-" if v is None else format(v, spec)

    for arch, s in summary.items():
        for seed, r in s["seeds"].items():
            L.append(
                f"| {arch} | {seed} | {f(r['train_error'], '.4f')} | {f(r['val_error'])} | "
                f"{f(r['force_rmse_n'], '.2f')} | {f(r['force_rmse_first_half_n'], '.2f')} | "
                + " / ".join(f(x, ".2f") for x in r["per_environment"])
                + " |"
            )
    L += [
        "",
        "Over seeds (mean [min, max]):",
        "",
        "| arch | force RMSE [N] | first half [N] | validation error |",
        "|---|---|---|---|",
    ]
    for arch, s in summary.items():

        def mm(key, spec=".2f"):
            x = s[key]
            return "-" if x is None else f"{x['mean']:{spec}} [{x['min']:{spec}}, {x['max']:{spec}}]"

        L.append(f"| {arch} | {mm('force_rmse_n')} | {mm('force_rmse_first_half_n')} | {mm('val_error', '.3g')} |")
    return "\n".join(L) + "\n"
