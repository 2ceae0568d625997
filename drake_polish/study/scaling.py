"""The data-scaling study: force tracking against the number of training episodes.

    drake-polish scaling --out runs/scaling [--episodes 6 19 48 96 192] [--seeds 0 1 2]

One collection of max(--episodes) episodes of one dataset (the reproduction's seeds for that
dataset, so its first N episodes are a reproduction's N-episode set); every size N trains on
the first N (nested: each set a superset of the smaller), linear / PMNN / PMDRNN at the
paper's settings with the run's epochs, once per training seed, and evaluates each model in
closed loop on the reproduction's held-out environments (the same for every size), beside
the nominal skill and the force PI once. Layout of OUT:

    scaling.yaml, scenario.yaml, skill/, eval/environments.json, eval/<env>/scenario.yaml
    <dataset>/episode_NNNN.{npz,json}          the collection (max N episodes)
    sets/n<N>/episode_NNNN.{npz,json}          relative links to the first N
    n<N>/seed_<k>/<arch>.pt, <arch>_history.json, eval/<env>/<arch>/{log.npz,metrics.json}
    baselines/eval/<env>/{none,force_pi}/...
    n<N>/seed_<k>/<method>/                     a closed-loop column's gain search (below)
    scaling.json, scaling.md, scaling.png      the table and the figure

With closed-loop methods (`--closed-loop pi2_fi`: the gain search's methods, base.closed_loop),
each size and training seed also runs that gain search (study/gain_search.py) on the first N
episodes with that seed: the paper's model trained on their training split, its gains searched
in closed loop, the kept one evaluated on the same held-out environments; column
`<arch>_<method>`. Its passes run in the first `closed_loop_environments` training and
validation environments only, at every size, so that what grows with N is the map's data, not
the search's rollouts (which would grow 30-fold from 6 to 192 episodes). Adding a method to a
finished study extends it.

All of it is one graph of tasks on the study's runner (study/tasks.py): a size's trainings
start as soon as its N episodes exist, its evaluations as soon as its model does, so the
small sizes train while the large collection still runs (the closed-loop columns follow it,
a gain search after another: their iterations are sequential). Every task's artefact is
checked before it is scheduled: a stopped run resumes, on any back end.
"""

# No `from __future__ import annotations`: yaml_load_typed reads ScalingConfig's types.

import dataclasses
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_polish.data import datasets as ds
from drake_polish.errors import InputError
from drake_polish.feedback.gain_search import METHODS as GAIN_SEARCH_METHODS
from drake_polish.feedback.gain_search import GainSearchConfig
from drake_polish.fileio import read_json, write_json, write_text
from drake_polish.study import collect
from drake_polish.study.gain_search import GainStudyConfig, method_archs, run_gain_search
from drake_polish.study.jobs import EvalJob, TrainJob, evaluate_one, paper_training_config, train_one
from drake_polish.study.layout import ARCHS, DATASETS, ReproduceConfig, RunLayout, dataset_config, held_out_environments
from drake_polish.study.report_figures import pyplot, save_figure
from drake_polish.study.reproduce import _print, prepare, stage_demonstrate, write_environments
from drake_polish.study.tasks import Backend, Task, run_tasks

BASELINES = ("none", "force_pi")
METRICS = ("force_rmse_n", "force_rmse_first_half_n")


@dataclass
class ScalingConfig:
    """The study's sizes. `base` holds what it shares with a reproduction (scenario, epochs,
    held-out environments, duration, seed); its dataset sizes are ignored."""

    episodes: typing.List[int] = field(default_factory=lambda: [6, 19, 48, 96, 192])
    seeds: typing.List[int] = field(default_factory=lambda: [0, 1, 2])
    dataset: str = "dataset1"
    archs: typing.List[str] = field(default_factory=lambda: list(ARCHS))
    base: ReproduceConfig = field(default_factory=ReproduceConfig.quick_settings)
    # The closed-loop columns: the methods, their iterations and samples are base's
    # (closed_loop, closed_loop_iterations, closed_loop_samples); these say for which archs
    # and in how many training (and validation) environments their passes run.
    closed_loop_archs: typing.List[str] = field(default_factory=lambda: ["linear"])
    closed_loop_environments: int = 6  # the quick study's 6 training environments (8 episodes)

    def reproduce_config(self) -> ReproduceConfig:
        """The reproduction whose first stages (skill, held-out environments) and dataset
        seeds this study shares: its `dataset` sized max(episodes)."""
        c = dataclasses.replace(self.base)
        setattr(c, f"{self.dataset}_episodes", max(self.episodes))
        return c


def validate_scaling(config: ScalingConfig) -> None:
    if not config.episodes or any(int(n) < 2 for n in config.episodes):
        raise InputError(
            "--episodes", f"sizes must be >= 2, a training and a validation episode (got {config.episodes})"
        )
    if sorted(set(config.episodes)) != list(config.episodes):
        raise InputError("--episodes", f"sizes must rise and differ (got {config.episodes})")
    if not config.seeds or any(int(s) < 0 for s in config.seeds):
        raise InputError("--seeds", f"training seeds must be >= 0 (got {config.seeds})")
    if config.dataset not in DATASETS:
        raise InputError("--dataset", f"one of {list(DATASETS)} (got {config.dataset!r})")
    unknown = [a for a in config.archs if a not in ARCHS]
    if unknown:
        raise InputError("--archs", f"unknown {unknown}; known: {list(ARCHS)}")
    other = [m for m in config.base.closed_loop if m not in GAIN_SEARCH_METHODS]
    if other:
        raise InputError(
            "--closed-loop",
            f"the scaling study runs the gain search's methods {list(GAIN_SEARCH_METHODS)} (got {other})",
        )
    unknown = [a for a in config.closed_loop_archs if a not in ARCHS]
    if not config.closed_loop_archs or unknown:
        raise InputError("--closed-loop-archs", f"one or more of {list(ARCHS)} (got {config.closed_loop_archs})")
    if int(config.closed_loop_environments) < 1:
        raise InputError("--closed-loop-environments", f"must be >= 1 (got {config.closed_loop_environments})")


def closed_loop_columns(config: ScalingConfig) -> list[tuple[str, str]]:
    """(method, arch) of every closed-loop column, the methods in the study's order (a static
    map's method is linear only: study.gain_search.method_archs)."""
    return [
        (m, a)
        for m in config.base.closed_loop
        for a in method_archs(GainSearchConfig.for_method(m), config.closed_loop_archs)
    ]


def gain_study_config(config: ScalingConfig, method: str, n: int, seed: int) -> GainStudyConfig:
    """The gain search of one closed-loop cell: the first n episodes, training seed `seed`."""
    b = config.base
    return GainStudyConfig(
        search=GainSearchConfig.for_method(
            method, iterations=b.closed_loop_iterations, seed=seed, samples=b.closed_loop_samples
        ),
        archs=sorted({a for m, a in closed_loop_columns(config) if m == method}),
        dataset=config.dataset,
        episodes=n,
        seed=seed,
        rollout_environments=int(config.closed_loop_environments),
    )


def closed_loop_dir(out: Path, n: int, seed: int, method: str) -> Path:
    return size_dir(out, n) / f"seed_{seed}" / method


def size_dir(out: Path, n: int) -> Path:
    return out / f"n{n:03d}"


def set_dir(out: Path, n: int) -> Path:
    return out / "sets" / f"n{n:03d}"


def link_set(out: Path, config: ScalingConfig, n: int, specs: list) -> Path:
    """sets/n<N>/: relative links to the collection's first N episodes (the links of episodes
    not written yet dangle until they are; a training of size N waits for all N)."""
    d = set_dir(out, n)
    d.mkdir(parents=True, exist_ok=True)
    for spec in specs[:n]:
        npz = spec.episode_path
        for target in (npz, ds.sidecar_path(npz)):
            link = d / target.name
            if not link.is_symlink():
                link.symlink_to(os.path.relpath(target, d))
    return d


def _done(*paths) -> bool:
    return all(Path(p).is_file() for p in paths)


def build_tasks(config: ScalingConfig, out: Path, scenario, envs: list) -> list[Task]:
    """The study's graph: episodes -> trainings of each size -> their evaluations; the
    baselines' evaluations after nothing. Listed smallest size first, the episodes last, so a
    size's trainings go ahead of the collection's remaining episodes once theirs exist."""
    layout = RunLayout(out.resolve())
    rc = config.reproduce_config()
    specs = collect.make_specs(
        dataset_config(rc, config.dataset), scenario, layout.skill, layout.dataset(config.dataset)
    )
    episodes = [
        Task(f"episode {s.index}", collect.compute_episode, s, finished=collect.check_finished(s)) for s in specs
    ]
    tasks = []  # the runner takes the earliest ready task first: models before episodes

    def evaluation(key, after, env_id, controller, model, where: Path) -> Task:
        job = EvalJob(
            env_id=env_id,
            controller=controller,
            scenario=str(layout.env_scenario(env_id)),
            skill=str(layout.skill),
            model=str(model) if model else "",
            log=str(where / "log.npz"),
            metrics=str(where / "metrics.json"),
            duration=rc.duration,
        )
        return Task(key, evaluate_one, job, after=after, finished=_done(job.metrics, job.log))

    baselines = [
        evaluation(f"{c} on {env['id']}", (), env["id"], c, "", layout.root / "baselines" / "eval" / env["id"] / c)
        for env in envs
        for c in BASELINES
    ]
    for n in config.episodes:
        data = link_set(out.resolve(), config, n, specs)
        for seed in config.seeds:
            d = size_dir(out.resolve(), n) / f"seed_{seed}"
            for arch in config.archs:
                model, history = d / f"{arch}.pt", d / f"{arch}_history.json"
                job = TrainJob(
                    paper_training_config(scenario, arch, rc.epochs, seed),
                    (str(data),),
                    str(model),
                    str(history),
                    label=f"{arch} n={n} seed {seed}",
                )
                train_key = f"train {job.label}"
                tasks.append(
                    Task(
                        train_key,
                        train_one,
                        job,
                        after=tuple(f"episode {k}" for k in range(n)),
                        finished=_done(model, history),
                    )
                )
                for env in envs:
                    tasks.append(
                        evaluation(
                            f"{arch} n={n} seed {seed} on {env['id']}",
                            (train_key,),
                            env["id"],
                            arch,
                            model,
                            d / "eval" / env["id"] / arch,
                        )
                    )
    return tasks + baselines + episodes


def run_scaling(config: ScalingConfig, out, backend: Backend, log=_print) -> dict:
    """The whole study into OUT (resumed where it stopped); returns scaling.json's table."""
    validate_scaling(config)
    out = Path(out)
    _check_same_study(out, config)
    rc = config.reproduce_config()
    layout, scenario = prepare(rc, out)  # reproduce.yaml, scenario.yaml (and its checks)
    write_text(out / "scaling.yaml", yaml_dump_typed(config))
    stage_demonstrate(rc, layout, scenario, log)
    envs = held_out_environments(rc)
    write_environments(rc, layout, scenario, envs)
    tasks = build_tasks(config, out, scenario, envs)
    failures = []

    def done(task: Task, result) -> None:
        if isinstance(result, collect.EpisodeResult):
            collect.write_result(task.arg, result)
        log(f"[scaling]   {task.key}")

    summary = run_tasks(
        tasks,
        backend,
        desc="scaling",
        on_result=done,
        on_failure=lambda task, err: failures.append((task.key, err)),
        progress=False,
    )
    for key, err in failures:
        log(f"[scaling]   FAILED {key}: {type(err).__name__}: {err}")
    if failures:
        raise RuntimeError(f"{len(failures)} task(s) failed (re-run to retry): {failures[0][0]}: {failures[0][1]}")
    log(f"[scaling] {len(summary.completed)} tasks run, {summary.skipped} already there")
    for method in config.base.closed_loop:  # smallest size first, then the next seed
        for n in config.episodes:
            for seed in config.seeds:
                log(f"[scaling] {method} n={n} seed {seed}")
                where = closed_loop_dir(out, n, seed, method)
                run_gain_search(out, where, gain_study_config(config, method, n, seed), backend, log)
    return write_table(config, out, envs)


def write_table(config: ScalingConfig, out: Path, envs: list, sizes=None) -> dict:
    """scaling.{json,md,png} for `sizes` (default: all the study's)."""
    part = dataclasses.replace(config, episodes=list(config.episodes if sizes is None else sizes))
    table = scaling_table(part, out, envs)
    table["planned_sizes"] = list(config.episodes)
    write_json(out / "scaling.json", table)
    write_text(out / "scaling.md", scaling_markdown(table))
    scaling_figure(table, out / "scaling.png")
    return table


def table_so_far(out) -> dict:
    """`scaling --table-only`: the table of a stopped or running study for the sizes whose
    every training seed and arch has all its held-out evaluations (and the baselines), from
    the directory's own scaling.yaml; nothing is computed."""
    out = Path(out)
    path = out / "scaling.yaml"
    if not path.is_file():
        raise InputError(path, "no scaling study here (scaling.yaml)")
    config = yaml_load_typed(schema=ScalingConfig, data=path.read_text(), defaults=ScalingConfig())
    envs = read_json(out / "eval" / "environments.json")["environments"]

    def evaluated(where: Path, name: str) -> bool:
        return all((where / "eval" / e["id"] / name / "metrics.json").is_file() for e in envs)

    if not all(evaluated(out / "baselines", c) for c in BASELINES):
        raise InputError(out / "baselines", "the baselines' evaluations are not finished yet")
    sizes = [
        n
        for n in config.episodes
        if all(evaluated(size_dir(out, n) / f"seed_{k}", a) for k in config.seeds for a in config.archs)
    ]
    if not sizes:
        raise InputError(out, "no training set size is fully evaluated yet")
    return write_table(config, out, envs, sizes)


def _take_closed_loop_settings(to: ScalingConfig, source: ScalingConfig) -> None:
    """The closed-loop columns' settings of `source` in `to` (all but the methods)."""
    to.base.closed_loop_iterations = source.base.closed_loop_iterations
    to.base.closed_loop_samples = source.base.closed_loop_samples
    to.closed_loop_archs = list(source.closed_loop_archs)
    to.closed_loop_environments = source.closed_loop_environments


def _check_same_study(out: Path, config: ScalingConfig) -> None:
    """Refuses a directory of other settings. Closed-loop methods may be added (they extend a
    finished study; those recorded stay: `config.base.closed_loop` becomes the union) and
    their iterations grow (the gain search extends); their other settings are those the study
    first ran them with. A rerun naming no method takes the study's closed-loop settings."""
    path = out / "scaling.yaml"
    if not path.is_file():
        return
    before = yaml_load_typed(schema=ScalingConfig, data=path.read_text(), defaults=ScalingConfig())
    before.base.workers = config.base.workers
    b, c = before.base, config.base
    if not c.closed_loop:
        _take_closed_loop_settings(config, before)
    elif not b.closed_loop:
        _take_closed_loop_settings(before, config)
    b.closed_loop_iterations = max(b.closed_loop_iterations, c.closed_loop_iterations)
    c.closed_loop = list(b.closed_loop) + [m for m in c.closed_loop if m not in b.closed_loop]
    b.closed_loop = c.closed_loop
    if yaml_dump_typed(before) != yaml_dump_typed(config):
        raise InputError(path, "this directory holds a scaling study of other settings; use another --out")


def scaling_table(config: ScalingConfig, out: Path, envs: list) -> dict:
    """{"sizes": [...], "archs": {arch: {N: {metric: {mean, min, max} over seeds of the mean
    over environments, train_error, val_error}}}, "baselines": {c: {metric: mean}},
    "closed_loop": its settings}; a closed-loop column `<arch>_<method>` holds per size the
    kept iteration's held-out metrics, rollouts used and kept iteration (no training errors),
    for the sizes whose every seed's search has finished."""

    def env_mean(where: Path, metric: str) -> float:
        return float(np.mean([read_json(where / "eval" / e["id"] / "metrics.json")[metric] for e in envs]))

    def spread(values) -> dict:
        return {"mean": float(np.mean(values)), "min": float(np.min(values)), "max": float(np.max(values))}

    archs = {}
    for arch in config.archs:
        rows = {}
        for n in config.episodes:
            per_seed = {m: [] for m in METRICS + ("train_error", "val_error")}
            for seed in config.seeds:
                d = size_dir(out, n) / f"seed_{seed}"
                for m in METRICS:
                    per_seed[m].append(
                        float(np.mean([read_json(d / "eval" / e["id"] / arch / "metrics.json")[m] for e in envs]))
                    )
                final = read_json(d / f"{arch}_history.json")["final"]
                per_seed["train_error"].append(final.get("train_error_teacher") or float("nan"))
                per_seed["val_error"].append(final.get("val_error") or float("nan"))
            rows[str(n)] = {m: spread(v) for m, v in per_seed.items()}
        archs[arch] = rows
    for method, arch in closed_loop_columns(config):
        rows = {}
        for n in config.episodes:
            tables = [closed_loop_dir(out, n, seed, method) / "gain_search.json" for seed in config.seeds]
            if not all(t.is_file() for t in tables):
                continue  # a size whose searches are not all finished has no cell (table_so_far)
            kept = [read_json(t)["archs"][arch] for t in tables]
            row = {m: spread([k[m] for k in kept]) for m in METRICS}
            row["rollouts_used"] = spread([k["iterations"][k["kept"]]["rollouts_used"] for k in kept])
            row["kept_iteration"] = spread([k["kept"] for k in kept])
            rows[str(n)] = row
        archs[f"{arch}_{method}"] = rows
    baselines = {
        c: {
            m: float(np.mean([read_json(out / "baselines" / "eval" / e["id"] / c / "metrics.json")[m] for e in envs]))
            for m in METRICS
        }
        for c in BASELINES
    }
    return {
        "dataset": config.dataset,
        "sizes": list(config.episodes),
        "seeds": list(config.seeds),
        "epochs": config.base.epochs,
        "environments": [e["id"] for e in envs],
        "archs": archs,
        "baselines": baselines,
        "closed_loop": {
            "methods": list(config.base.closed_loop),
            "columns": [f"{a}_{m}" for m, a in closed_loop_columns(config)],
            "archs": list(config.closed_loop_archs),  # --closed-loop-archs (a static map's column is linear)
            "iterations": config.base.closed_loop_iterations,
            "samples": config.base.closed_loop_samples,
            "environments": int(config.closed_loop_environments),
        },
    }


def scaling_markdown(table: dict) -> str:
    L = [
        f"# Force RMSE against training episodes ({table['dataset']}, {table['epochs']} epochs)",
        "",
        f"Mean over the held-out environments ({', '.join(table['environments'])}); mean [min, max] over"
        f" training seeds {' '.join(map(str, table['seeds']))}. Nested sets: each size holds the smaller.",
        "",
        "| episodes | "
        + " | ".join(table["archs"])
        + " | "
        + " | ".join(f"{a}, first half" for a in table["archs"])
        + " |",
        "|---|" + "---|" * (2 * len(table["archs"])),
    ]

    def cell(row, metric):
        if row is None:
            return "-"
        v = row[metric]
        return f"{v['mean']:.2f} [{v['min']:.2f}, {v['max']:.2f}]"

    for n in table["sizes"]:
        rows = [table["archs"][a].get(str(n)) for a in table["archs"]]
        L.append(
            f"| {n} | "
            + " | ".join(cell(r, "force_rmse_n") for r in rows)
            + " | "
            + " | ".join(cell(r, "force_rmse_first_half_n") for r in rows)
            + " |"
        )
    L += closed_loop_lines(table)
    b = table["baselines"]
    planned = table.get("planned_sizes") or table["sizes"]
    if list(planned) != list(table["sizes"]):
        later = [n for n in planned if n not in table["sizes"]]
        L += ["", f"Sizes still to run (the study stopped or continues): {', '.join(map(str, later))}."]
    L += [
        "",
        "Baselines (no training data): "
        + ", ".join(
            f"{c} {v['force_rmse_n']:.2f} N (first half {v['force_rmse_first_half_n']:.2f})" for c, v in b.items()
        ),
    ]
    return "\n".join(L) + "\n"


def closed_loop_lines(table: dict) -> list[str]:
    """The closed-loop columns' settings in words (none without them), and the sizes whose
    searches are still to finish."""
    c = table.get("closed_loop") or {}
    if not c.get("columns"):
        return []
    samples = c["samples"] if c["samples"] is not None else "twice the dimension"
    text = (
        f"Closed-loop columns ({', '.join(c['columns'])}): the gain search of that method per size and seed, its"
        f" model trained on the size's training split, {c['iterations']} PI2 iterations of {samples} samples rolled"
        f" out in the first {c['environments']} training and validation environments at every size."
    )
    missing = [col for col in c["columns"] if len(table["archs"][col]) < len(table["sizes"])]
    if missing:
        text += f" '-': a search still to finish ({', '.join(missing)})."
    return ["", text]


def scaling_figure(table: dict, path: Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for arch, rows in table["archs"].items():
        sizes = np.array([n for n in table["sizes"] if str(n) in rows])
        if not len(sizes):
            continue
        # a closed-loop column has no open-loop validation error: the left panel only
        for ax, key in ((axes[0], "force_rmse_n"), (axes[1], "val_error")):
            if key not in rows[str(sizes[0])]:
                continue
            mean = np.array([rows[str(n)][key]["mean"] for n in sizes])
            lo = np.array([rows[str(n)][key]["min"] for n in sizes])
            hi = np.array([rows[str(n)][key]["max"] for n in sizes])
            line = ax.plot(sizes, mean, "o-", label=arch)[0]
            ax.fill_between(sizes, lo, hi, alpha=0.2, color=line.get_color())
    for c, v in table["baselines"].items():
        axes[0].axhline(v["force_rmse_n"], ls="--", lw=1, color="k" if c == "none" else "g", label=c)
    axes[0].set(xscale="log", xlabel="training episodes", ylabel="held-out force RMSE [N]", title="closed loop")
    axes[1].set(xscale="log", yscale="log", xlabel="training episodes", ylabel="validation error", title="open loop")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
