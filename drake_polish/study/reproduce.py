"""The paper's whole study in one call: demonstrate, run the nominal skill in the nominal
environment (the reference removal), collect datasets 1 and 2, train PMNN, PMDRNN (and
linear) on each, evaluate five controllers in closed loop on held-out perturbed
environments, draw the figures, write the report.

    from drake_polish.study.layout import ReproduceConfig
    from drake_polish.study.reproduce import reproduce
    reproduce(ReproduceConfig.quick_settings(), "runs/demo")

or `drake-polish reproduce [--quick] --out runs/NAME`.

The run directory and its configuration are study/layout.py's (RunLayout, ReproduceConfig).
Each stage skips work whose artefact already exists (a re-run resumes), except the report.
The closed loop uses the models trained on `closed_loop_dataset` (dataset 1 by default: its
varied start and end points cover more of the plate than dataset 2's fixed path).
"""

# No `from __future__ import annotations`: yaml_load_typed reads ReproduceConfig's types.

import importlib.util
import sys
import time
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed

from drake_polish.dmp.skill import ARRAYS_FILE, META_FILE
from drake_polish.errors import InputError
from drake_polish.feedback.gain_search import METHODS as GAIN_METHODS
from drake_polish.feedback.ilc import IlcConfig
from drake_polish.fileio import write_json
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario, save_scenario, scenario_to_yaml
from drake_polish.sim import demonstrator
from drake_polish.study import collect, dagger, gain_search
from drake_polish.study.ilc import run_ilc_ceiling
from drake_polish.study.jobs import EvalJob, TrainJob, evaluate_one, paper_training_config, train_one
from drake_polish.study.layout import (
    ARCHS,
    DATASETS,
    ReproduceConfig,
    RunLayout,
    dataset_config,
    env_scenario,
    held_out_environments,
    load_config,
    save_config,
    training_seeds,
    validate_config,
)
from drake_polish.study.report import write_report
from drake_polish.study.tasks import Backend, Task, run_tasks

# ---------------------------------------------------------------------------------------
# Orchestration


class _Stage:
    """Times one stage and records it in timings.json (only if it did work)."""

    def __init__(self, layout: RunLayout, name: str, log):
        self.layout, self.name, self.log = layout, name, log
        self.did_work = False

    def __enter__(self):
        self.start = time.perf_counter()
        self.log(f"[reproduce] {self.name} ...")
        return self

    def __exit__(self, exc_type, exc, tb):
        elapsed = time.perf_counter() - self.start
        if exc_type is None:
            if self.did_work:
                self.layout.record_timing(self.name, elapsed)
            self.log(f"[reproduce] {self.name}: {'done' if self.did_work else 'already there'} ({elapsed:.1f} s)")
        return False


def _print(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def prepare(config: ReproduceConfig, out) -> tuple:
    """Validates the config, checks that `out` is empty or holds the same reproduction
    (resume), writes reproduce.yaml and scenario.yaml; returns (layout, nominal scenario)."""
    validate_config(config)
    layout = RunLayout(out)
    scenario = load_scenario(filename=config.scenario or NOMINAL_SCENARIO)
    for data in config.scenario_overrides:
        scenario = load_scenario(data=data, defaults=scenario)
    if layout.config.is_file() and not _same_reproduction(layout, config, scenario):
        raise InputError(
            layout.config,
            "this run directory holds a different reproduction (other settings); use another --out or the same options",
        )
    layout.root.mkdir(parents=True, exist_ok=True)
    save_config(config, layout.config)
    save_scenario(scenario, layout.scenario)
    return layout, scenario


def _same_reproduction(layout: RunLayout, config: ReproduceConfig, scenario) -> bool:
    """True if the run directory's reproduce.yaml is `config`, but perhaps for where the
    scenario file was found (another checkout or working directory) and the number of
    workers, and the scenario itself, overrides applied, is the run's scenario.yaml (a
    scenario file edited between two runs is another reproduction). The closed-loop methods
    may differ: adding one extends a finished run (the paper's stages stay as they are)."""
    before = load_config(layout.config)
    before.scenario, before.workers = config.scenario, config.workers
    before.closed_loop, before.closed_loop_iterations = config.closed_loop, config.closed_loop_iterations
    before.closed_loop_samples = config.closed_loop_samples
    same_scenario = not layout.scenario.is_file() or layout.scenario.read_text() == scenario_to_yaml(scenario)
    return yaml_dump_typed(before) == yaml_dump_typed(config) and same_scenario


def stage_demonstrate(config: ReproduceConfig, layout: RunLayout, scenario, log=_print):
    """The nominal demonstration and the fitted skill (DMP + F_expected) in skill/."""
    with _Stage(layout, "demonstrate", log) as st:
        if not _skill_exists(layout.skill):
            demonstrator.demonstrate_skill(scenario, layout.skill, duration=config.duration)
            st.did_work = True
    return layout.skill


def stage_nominal(config: ReproduceConfig, layout: RunLayout, log=_print) -> None:
    """The nominal skill without feedback in the nominal environment (the run's scenario),
    evaluated as the held-out environments are (evaluate_one): nominal/{log.npz,
    metrics.json} and, with the removal map on, removal.npz, the removal the report measures
    each controller's depth error against (report.REMOVAL_REFERENCES). Skipped when there."""
    out = layout.nominal
    with _Stage(layout, "nominal", log) as st:
        if not ((out / "metrics.json").is_file() and (out / "log.npz").is_file()):
            evaluate_one(
                EvalJob(
                    env_id="nominal",
                    controller="none",
                    scenario=str(layout.scenario),
                    skill=str(layout.skill),
                    model="",
                    log=str(out / "log.npz"),
                    metrics=str(out / "metrics.json"),
                    duration=config.duration,
                )
            )
            st.did_work = True


def _skill_exists(skill_dir: Path) -> bool:
    return (skill_dir / ARRAYS_FILE).is_file() and (skill_dir / META_FILE).is_file()


def stage_collect(config: ReproduceConfig, layout: RunLayout, scenario, log=_print, scheduler=None) -> None:
    """Datasets 1 and 2 under <run>/dataset1, <run>/dataset2 (drake_polish.study.collect), all
    episodes of both in one pool of `workers` processes; finished episodes are skipped."""
    specs = []
    for dataset in DATASETS:
        dc = dataset_config(config, dataset)
        out = layout.dataset(dataset)
        specs += collect.make_specs(dc, scenario, layout.skill, out)
        collect.write_collection_info(out / collect.COLLECTION_FILE, dc, scenario, layout.skill)
    with _Stage(layout, "collect", log) as st:
        summary = collect.run_collection(
            specs, workers=config.workers, scheduler=scheduler, summary_path=layout.root / collect.SUMMARY_FILE
        )
        st.did_work = summary.written > 0
        if summary.failures:
            raise RuntimeError(f"{len(summary.failures)} episode(s) failed:\n{summary.text()}")


def stage_train(config: ReproduceConfig, layout: RunLayout, log=_print, scheduler=None) -> None:
    """PMNN, PMDRNN and linear trained on each dataset with the paper's settings (epochs from
    the config): models/<dataset>/<arch>.pt (drake_polish.feedback.checkpoint) and
    <arch>_history.json (drake_polish.feedback.training's history), and with the tensorboard
    package installed their TensorBoard event files, tensorboard/<dataset>/<arch>[_seedK]
    (tensorboard_dir; `tensorboard --logdir <run>`). The six independent trainings run in
    `workers` processes; finished ones are skipped."""
    scenario = load_scenario(layout.scenario)
    board = importlib.util.find_spec("tensorboard") is not None
    at = _absolute(layout)
    jobs = [
        TrainJob(
            config=paper_training_config(scenario, a, config.epochs, config.seed),
            data=(str(at.dataset(d)),),
            model=str(at.model(d, a)),
            history=str(at.history(d, a)),
            label=f"{a} on {d}",
            tensorboard=str(tensorboard_dir(at, d, a, config.seed)) if board else "",
            # the closed loop's models must exist; the other dataset's report their training
            # error only, so a diverged one is recorded (and reported) instead
            diverged="" if d == config.closed_loop_dataset else str(at.diverged(d, a)),
        )
        for d in DATASETS
        for a in ARCHS
        if not (layout.model(d, a).is_file() and layout.history(d, a).is_file())
        and not (d != config.closed_loop_dataset and layout.diverged(d, a).is_file())
    ]
    if jobs and not board:
        log("[reproduce]   no TensorBoard event files (pip install 'drake_polish[tensorboard]')")
    # Slowest first (PMDRNN) so the pool's tail is short.
    jobs.sort(key=lambda j: ARCHS.index(j.config.model.arch), reverse=True)
    with _Stage(layout, "train", log) as st:
        _run_jobs(train_one, jobs, Backend(config.workers, scheduler), log, lambda j: f"trained {j.label}", "train")
        st.did_work = bool(jobs)


def _absolute(layout: RunLayout) -> RunLayout:
    """The run's layout by absolute paths: what a job names, so a worker finds it from any
    working directory (a Dask worker's is not the driver's)."""
    return RunLayout(layout.root.resolve())


def tensorboard_dir(layout: RunLayout, dataset: str, arch: str, seed: int = 0) -> Path:
    """<run>/tensorboard/<dataset>/<arch>, with _seed<K> for a run seed other than 0."""
    return layout.root / "tensorboard" / dataset / (arch if seed == 0 else f"{arch}_seed{seed}")


def _run_jobs(fn, jobs: list, backend: Backend, log, describe, desc: str) -> None:
    """fn(job) for every job on the task runner (in this process for one local worker), a
    line per finished job; every job runs even if one fails; then the first failure is
    raised (an InputError stays one)."""
    failures = []

    def done(task: Task, wall: float) -> None:
        if wall != wall:  # NaN: a training that diverged, recorded by its job (TrainJob.diverged)
            log(f"[reproduce]   DIVERGED {task.key}: recorded in {Path(task.arg.diverged).name}")
        else:
            log(f"[reproduce]   {task.key} ({wall:.1f} s)")

    def failed(task: Task, err: BaseException) -> None:
        log(f"[reproduce]   FAILED {task.key}: {type(err).__name__}: {err}")
        failures.append(err)

    tasks = [Task(describe(job), fn, job) for job in jobs]
    run_tasks(tasks, backend.capped(len(tasks)), desc=desc, on_result=done, on_failure=failed, progress=False)
    if failures:
        raise failures[0]


def write_environments(config: ReproduceConfig, layout: RunLayout, scenario, envs: list) -> None:
    """eval/environments.json and each held-out environment's eval/<env>/scenario.yaml."""
    write_json(
        layout.environments,
        {
            "environments": envs,
            "closed_loop_dataset": config.closed_loop_dataset,
            "training_seeds": training_seeds(config),
        },
    )
    for env in envs:
        save_scenario(env_scenario(scenario, env), layout.env_scenario(env["id"]))


def stage_evaluate(
    config: ReproduceConfig, layout: RunLayout, scenario, envs: list, meshcat_html=None, log=_print, scheduler=None
) -> None:
    """Every controller on every held-out environment: eval/<env>/<controller>/{log.npz,
    metrics.json}, in `workers` processes or on the Dask `scheduler`; finished ones are skipped. `meshcat_html`: also
    write a Meshcat replay of PMDRNN on the first environment to that file. The environments'
    scenarios are reproduce's, written before its first stage (write_environments)."""
    jobs, at = [], _absolute(layout)
    for k, env in enumerate(envs):
        env_id = env["id"]
        for controller in config.controllers:
            html = str(Path(meshcat_html).resolve()) if (meshcat_html and k == 0 and controller == "pmdrnn") else ""
            done = layout.eval_metrics(env_id, controller).is_file() and layout.eval_log(env_id, controller).is_file()
            if done and (not html or Path(html).is_file()):
                continue
            model = "" if controller in ("none", "force_pi") else str(at.model(config.closed_loop_dataset, controller))
            jobs.append(
                EvalJob(
                    env_id=env_id,
                    controller=controller,
                    scenario=str(at.env_scenario(env_id)),
                    skill=str(at.skill),
                    model=model,
                    log=str(at.eval_log(env_id, controller)),
                    metrics=str(at.eval_metrics(env_id, controller)),
                    duration=config.duration,
                    meshcat_html=html,
                )
            )
    with _Stage(layout, "evaluate", log) as st:
        _run_jobs(
            evaluate_one,
            jobs,
            Backend(config.workers, scheduler),
            log,
            lambda j: f"evaluated {j.controller} on {j.env_id}",
            "evaluate",
        )
        st.did_work = bool(jobs)


def stage_closed_loop(config: ReproduceConfig, layout: RunLayout, log=_print, scheduler=None) -> None:
    """Each closed-loop method (config.closed_loop) on closed_loop_dataset's environments:
    its own study in closed_loop/<method>/, its kept models as the controllers
    <arch>_<method> (models/<dataset>/<arch>_<method>.pt, eval/<env>/<arch>_<method>/), and
    with any method the ILC ceiling on the held-out environments (closed_loop/ilc_ceiling/)."""
    if not config.closed_loop:
        return
    backend = Backend(config.workers, scheduler)
    for method in config.closed_loop:
        with _Stage(layout, f"closed loop: {method}", log) as st:
            if method in GAIN_METHODS:
                st.did_work = gain_search.run_in_reproduction(config, layout, backend, log, method)
            else:
                st.did_work = dagger.run_in_reproduction(config, layout, backend, log, method)
    with _Stage(layout, "closed loop: ILC ceiling", log) as st:
        out = layout.closed_loop_dir("ilc_ceiling")
        st.did_work = not (out / "ilc_ceiling.json").is_file()
        run_ilc_ceiling(layout.root, out, IlcConfig(), backend, config.duration, log=log)


# The stages a reproduction may stop after (reproduce's `until`), in their order.
UNTIL = ("demonstrate", "collect", "train")


def reproduce(config: ReproduceConfig, out, meshcat_html=None, log=_print, scheduler=None, until=None) -> dict | None:
    """The whole study into run directory `out`; returns the report dict.

    Re-running with the same config resumes (finished artefacts are kept). The collection,
    the trainings and the evaluations run in `config.workers` local processes or, with
    `scheduler` (a Dask scheduler's address), on its cluster (study/tasks.py): how a run is
    computed is not part of it, so a run resumes on another back end or worker count.

    `until` (one of UNTIL) stops after that stage and returns None, no report written; the
    held-out environments are defined first, so a run stopped after its collection holds all
    that `gain-search`, `dagger` and `ilc` read, without the paper's trainings and
    evaluations (the hours of a full-size run they do not need). Re-running without `until`
    goes on from there."""
    if until is not None and until not in UNTIL:
        raise InputError("reproduce", f"one of {', '.join(UNTIL)} (got {until!r})", key="until")
    start = time.perf_counter()
    layout, scenario = prepare(config, out)
    envs = held_out_environments(config)
    write_environments(config, layout, scenario, envs)

    def stops_after(stage: str) -> bool:
        if stage != until:
            return False
        layout.record_timing("total (this invocation)", time.perf_counter() - start)
        return True

    stage_demonstrate(config, layout, scenario, log)
    if stops_after("demonstrate"):
        return None
    stage_nominal(config, layout, log)
    stage_collect(config, layout, scenario, log, scheduler)
    if stops_after("collect"):
        return None
    stage_train(config, layout, log, scheduler)
    if stops_after("train"):
        return None
    stage_evaluate(config, layout, scenario, envs, meshcat_html, log, scheduler)
    stage_closed_loop(config, layout, log, scheduler)
    with _Stage(layout, "report", log) as st:
        write_report(layout.root)
        st.did_work = True
    layout.record_timing("total (this invocation)", time.perf_counter() - start)
    return write_report(layout.root, figures=False)  # again, with the total time in it
