"""Training variants in closed loop: retrain the feedback models with other data, settings or
seeds and run them on a reproduction's held-out environments.

    .venv/bin/python analysis/ablation.py runs/full --out runs/full/ablation/seeds \
        [--data runs/full/dataset1 [more episode directories ...]] [--archs pmnn pmdrnn] \
        [--seeds 0 1 2] [--set "{grad_clip: 0.0}"] [--scenario-set "skill: {coupling_delay_samples: 2}"] \
        [--workers 2]

For a `drake-polish reproduce` run directory (its skill/, scenario.yaml, eval/<env>/
scenario.yaml): trains every arch on the episodes of --data (default RUN/dataset1, the
closed-loop dataset) once per training seed (the seed of the split, the initialisation and
the batches), as the run trained them (TrainingConfig's defaults, the paper's settings,
the run's epochs from RUN/reproduce.yaml: 300 for a --quick run) unless --set overrides
keys (YAML, as `drake-polish train --config`), then runs each model on each of
the run's held-out environments exactly as the reproduction's evaluation does
(reproduce.evaluate_one). Writes OUT/seed_<k>/<arch>.pt, <arch>_history.json,
eval/<env>/<arch>/{log.npz, metrics.json}, and OUT/ablation.json, OUT/ablation.md: per arch
and seed the training errors and the mean closed-loop force RMSE (whole pass, first half),
then the spread over seeds. Finished trainings and evaluations are kept on a re-run.
--scenario-set: scenario keys (YAML) applied over every held-out environment's scenario for
the evaluation only (OUT/scenarios/<env>.yaml), e.g. a loop delay; training is unchanged.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError, exit_code
from drake_polish.feedback.config import TrainingConfig, load_training_config, validate_training_config
from drake_polish.fileio import read_json, write_json, write_text
from drake_polish.study.layout import ARCHS, RunLayout
from drake_polish.study.reproduce import EvalJob, TrainJob, _run_jobs, evaluate_one, paper_training_config, train_one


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


def main(argv=None) -> int:
    return exit_code("ablation", _main, argv)


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="a reproduce run directory (skill/, scenario.yaml, eval/)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--data",
        type=Path,
        nargs="+",
        default=None,
        help="episode directories to train on (default: the run's closed-loop dataset, RUN/dataset1)",
    )
    p.add_argument("--archs", nargs="+", default=["pmnn", "pmdrnn"], choices=ARCHS)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--set", dest="overrides", default="", help='TrainingConfig keys as YAML, e.g. "{epochs: 300}"')
    p.add_argument(
        "--scenario-set",
        dest="scenario_overrides",
        default="",
        help="scenario keys as YAML over every held-out environment's scenario, for the evaluation only",
    )
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    from drake_polish.data.datasets import load_episodes
    from drake_polish.scenario import load_scenario

    run = args.run
    layout = RunLayout(run)
    data = [str(d) for d in (args.data or [layout.dataset(layout.closed_loop_dataset())])]
    envs = sorted(run.glob("eval/*/scenario.yaml"))
    if not envs:
        raise InputError(run, "no held-out environments (eval/<env>/scenario.yaml): run `drake-polish reproduce` first")
    episodes = sum(len(load_episodes(d)) for d in data)  # also checks every directory
    scenario = load_scenario(run / "scenario.yaml")
    run_epochs = int(layout.read_config().get("epochs", TrainingConfig().epochs))
    # the run's training (the paper's settings, its epochs, the skill's kernels) with --set
    # over it; a bad --set fails here, before any work
    base = load_training_config(data=args.overrides, defaults=paper_training_config(scenario, "pmdrnn", run_epochs, 0))
    log = lambda msg: print(msg, file=sys.stderr)  # noqa: E731
    env_files = {e.parent.name: e for e in envs}  # the scenario each environment is evaluated in
    if args.scenario_overrides:
        from drake_polish.scenario import save_scenario

        for name, env in env_files.items():
            path = args.out / "scenarios" / f"{name}.yaml"
            save_scenario(load_scenario(env, data=args.scenario_overrides), path)  # a bad --scenario-set fails here
            env_files[name] = path
    train_jobs, eval_jobs = [], []
    for seed in args.seeds:
        d = args.out / f"seed_{seed}"
        for arch in args.archs:
            model, history = d / f"{arch}.pt", d / f"{arch}_history.json"
            if not (model.is_file() and history.is_file()):
                config = dataclasses.replace(base, seed=seed, model=dataclasses.replace(base.model, arch=arch))
                validate_training_config(config, "--set")
                train_jobs.append(TrainJob(config, tuple(data), str(model), str(history), f"{arch} seed {seed}"))
            for env in envs:
                e = d / "eval" / env.parent.name / arch
                if not (e / "metrics.json").is_file():
                    eval_jobs.append(
                        EvalJob(
                            env_id=env.parent.name,
                            controller=arch,
                            scenario=str(env_files[env.parent.name]),
                            skill=str(run / "skill"),
                            model=str(model),
                            log=str(e / "log.npz"),
                            metrics=str(e / "metrics.json"),
                        )
                    )
    _run_jobs(train_one, train_jobs, args.workers, log, lambda j: f"trained {j.label}")
    _run_jobs(evaluate_one, eval_jobs, args.workers, log, lambda j: f"evaluated {j.model} on {j.env_id}")
    results: dict = {}
    for seed in args.seeds:
        d = args.out / f"seed_{seed}"
        for arch in args.archs:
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
        "overrides": args.overrides,
        "scenario_overrides": args.scenario_overrides,
        "archs": args.archs,
        "seeds": args.seeds,
        "environments": [e.parent.name for e in envs],
    }
    write_json(args.out / "ablation.json", {"meta": meta, "summary": summary})
    write_text(args.out / "ablation.md", markdown(summary, meta))
    print(args.out / "ablation.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
