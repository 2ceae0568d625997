"""The paper's whole study in one call: demonstrate, collect datasets 1 and 2, train PMNN,
PMDRNN (and linear) on each, evaluate five controllers in closed loop on held-out perturbed
environments, draw the figures, write the report.

    from drake_polish.reproduce import ReproduceConfig, reproduce
    reproduce(ReproduceConfig.quick_settings(), "runs/demo")

or `drake-polish reproduce [--quick] --out runs/NAME`.

Run directory layout (`RunLayout`; every artefact with the configs that made it):

    runs/NAME/
      reproduce.yaml                 this ReproduceConfig
      scenario.yaml                  the nominal scenario
      timings.json                   wall time of each stage [s]
      skill/                         nominal demonstration + fitted skill (DMP, F_expected)
      dataset1/, dataset2/           episode_NNNN.{npz,json} (drake_polish.datasets)
      models/<dataset>/<arch>.pt     checkpoints (+ their JSON metadata), arch in pmnn|pmdrnn|linear
      models/<dataset>/<arch>_history.json   per-epoch training / validation error
      eval/environments.json         held-out environments: id, seed, perturbation; training seeds
      eval/<env_id>/scenario.yaml    the perturbed scenario of that environment
      eval/<env_id>/<controller>/{log.npz, metrics.json}   controller in none|linear|pmnn|pmdrnn|force_pi
      figures/training_curves.png    paper Fig. 6
      figures/force_tracking_<env_id>.png   paper Fig. 7, one per held-out environment
      report.json, report.md

Each stage skips work whose artefact already exists (a re-run resumes), except the report.
The closed loop uses the models trained on `closed_loop_dataset` (dataset 1 by default: its
varied start and end points cover more of the plate than dataset 2's fixed path).
"""

# No `from __future__ import annotations`: yaml_load_typed reads ReproduceConfig's types.

import dataclasses
import json
import os
import time
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.fileio import read_json

DATASETS = ("dataset1", "dataset2")
ARCHS = ("pmnn", "pmdrnn", "linear")
CONTROLLERS = ("none", "linear", "pmnn", "pmdrnn", "force_pi")


@dataclass
class ReproduceConfig:
    """Sizes of a reproduction. `quick_settings()` lowers episodes and epochs only."""

    scenario: str = ""  # nominal scenario YAML; "" = models/scenarios/nominal.yaml
    scenario_overrides: typing.List[str] = field(default_factory=list)  # YAML strings, applied in order
    quick: bool = False
    dataset1_episodes: int = 24
    dataset2_episodes: int = 24
    epochs: int = 3000  # the paper's
    held_out_environments: int = 4
    # Held-out environment k uses seed held_out_seed + k; collection seeds must not reach it.
    held_out_seed: int = 1_000_000
    closed_loop_dataset: str = "dataset1"
    controllers: typing.List[str] = field(default_factory=lambda: list(CONTROLLERS))
    # Length of every simulated pass [s] (demonstration, collection, evaluation); None = the
    # scenario's own. Tests shorten it; a real reproduction leaves it None.
    duration: typing.Optional[float] = None
    workers: int = 2
    seed: int = 0

    @staticmethod
    def full_settings() -> "ReproduceConfig":
        return ReproduceConfig()

    @staticmethod
    def quick_settings() -> "ReproduceConfig":
        """The `make demo` sizes: fewer training episodes and epochs, nothing else changed
        (the same 4 held-out environments as the full run). Sized for `make demo` within 15
        minutes on 2 cores: one 25 s pass (plus its 2.5 s approach) costs about 20-25 s of
        CPU at a 1 ms plant step, and the quick run simulates 1 + 2 x 16 + 5 x 4 = 53
        passes (measured on a quiet machine: 629 s, of which collection 358 s and evaluation
        227 s)."""
        return ReproduceConfig(quick=True, dataset1_episodes=8, dataset2_episodes=8, epochs=300)

    def episodes(self, dataset: str) -> int:
        return {"dataset1": self.dataset1_episodes, "dataset2": self.dataset2_episodes}[dataset]


def validate_config(c: ReproduceConfig, source="reproduce config") -> None:
    def check(cond, key, problem):
        if not cond:
            raise InputError(source, problem, key=key)

    check(c.dataset1_episodes >= 2, "dataset1_episodes", "must be >= 2 (train/validation split by episode)")
    check(c.dataset2_episodes >= 2, "dataset2_episodes", "must be >= 2 (train/validation split by episode)")
    check(c.epochs >= 1, "epochs", "must be >= 1")
    check(c.held_out_environments >= 1, "held_out_environments", "must be >= 1")
    check(c.held_out_seed >= 0, "held_out_seed", "must be >= 0")
    check(c.closed_loop_dataset in DATASETS, "closed_loop_dataset", f"must be one of {', '.join(DATASETS)}")
    bad = [x for x in c.controllers if x not in CONTROLLERS]
    check(not bad, "controllers", f"unknown controller(s) {', '.join(bad)} (known: {', '.join(CONTROLLERS)})")
    check(c.duration is None or c.duration > 0, "duration", "must be > 0 or null")
    check(c.workers >= 1, "workers", "must be >= 1")


def load_config(filename=None, data=None, defaults=None) -> ReproduceConfig:
    """A ReproduceConfig from a YAML file and/or string (as load_scenario does)."""
    from pydrake.common.yaml import yaml_load_typed

    result = defaults if defaults is not None else ReproduceConfig()
    for source, text in ((filename, Path(filename).read_text() if filename and Path(filename).is_file() else None),
                         ("--set", data)):
        if source is filename and filename is not None and text is None:
            raise InputError(filename, "no such reproduce config file")
        if text is None:
            continue
        try:
            result = yaml_load_typed(schema=ReproduceConfig, data=text, defaults=result)
        except Exception as err:
            raise InputError(source, " ".join(str(err).split())) from None
        validate_config(result, source)
    return result


def save_config(config: ReproduceConfig, filename) -> None:
    from pydrake.common.yaml import yaml_dump_typed

    from drake_polish.fileio import write_text

    write_text(filename, yaml_dump_typed(config))


class RunLayout:
    """Where each artefact of a reproduction lives (see the module docstring)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    config = property(lambda self: self.root / "reproduce.yaml")
    scenario = property(lambda self: self.root / "scenario.yaml")
    timings = property(lambda self: self.root / "timings.json")
    skill = property(lambda self: self.root / "skill")
    environments = property(lambda self: self.root / "eval" / "environments.json")
    report_json = property(lambda self: self.root / "report.json")
    report_md = property(lambda self: self.root / "report.md")

    def dataset(self, dataset: str) -> Path:
        return self.root / dataset

    def model(self, dataset: str, arch: str) -> Path:
        return self.root / "models" / dataset / f"{arch}.pt"

    def history(self, dataset: str, arch: str) -> Path:
        return self.root / "models" / dataset / f"{arch}_history.json"

    def env_dir(self, env_id: str) -> Path:
        return self.root / "eval" / env_id

    def env_scenario(self, env_id: str) -> Path:
        return self.env_dir(env_id) / "scenario.yaml"

    def eval_dir(self, env_id: str, controller: str) -> Path:
        return self.env_dir(env_id) / controller

    def eval_log(self, env_id: str, controller: str) -> Path:
        return self.eval_dir(env_id, controller) / "log.npz"

    def eval_metrics(self, env_id: str, controller: str) -> Path:
        return self.eval_dir(env_id, controller) / "metrics.json"

    def figure(self, name: str) -> Path:
        return self.root / "figures" / f"{name}.png"

    def nominal_runs(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """{env_id: (dF (T, 6), phase (T, 2) [s, u])} of the held-out environments' runs without
        feedback (controller "none", eval/<env>/none/log.npz); InputError when there are none
        or a log lacks either record."""
        logs = sorted(self.root.glob("eval/*/none/log.npz"))
        if not logs:
            raise InputError(self.root, "no nominal runs of held-out environments (eval/<env>/none/log.npz): "
                                        "run `drake-polish reproduce` first")
        runs = {}
        for path in logs:
            with np.load(path) as log:
                if "dF" not in log or "phase" not in log:
                    raise InputError(path, "has no dF or phase record")
                runs[path.parent.parent.name] = (np.asarray(log["dF"], dtype=float),
                                                 np.asarray(log["phase"], dtype=float))
        return runs

    def closed_loop_dataset(self) -> str:
        """The dataset whose models ran in the held-out environments: the evaluation's record,
        else the run's configuration (ReproduceConfig.closed_loop_dataset)."""
        if self.environments.is_file():
            name = self.read_environments().get("closed_loop_dataset")
            if name:
                return str(name)
        return str(self.read_config().get("closed_loop_dataset", ReproduceConfig.closed_loop_dataset))

    def read_environments(self) -> dict:
        """{"environments": [{"id", "seed", "perturbation"}...], "closed_loop_dataset",
        "training_seeds": {dataset: [seeds]}}."""
        if not self.environments.is_file():
            raise InputError(self.environments, "no held-out environment list (has the evaluation run?)")
        data = read_json(self.environments)
        if not isinstance(data, dict) or not isinstance(data.get("environments"), list):
            raise InputError(self.environments, "must be an object with an 'environments' list")
        return data

    def read_config(self) -> dict:
        """reproduce.yaml as a plain dict ({} when absent)."""
        if not self.config.is_file():
            return {}
        from pydrake.common.yaml import yaml_load

        return yaml_load(filename=str(self.config))

    def read_timings(self) -> dict:
        if not self.timings.is_file():
            return {}
        return json.loads(self.timings.read_text())

    def record_timing(self, stage: str, seconds: float) -> None:
        from drake_polish.fileio import write_json

        t = self.read_timings()
        t[stage] = round(float(seconds), 3)
        write_json(self.timings, t)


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
            self.log(f"[reproduce] {self.name}: {'done' if self.did_work else 'already there'} "
                     f"({elapsed:.1f} s)")
        return False


def _print(msg: str) -> None:
    import sys

    print(msg, file=sys.stderr, flush=True)


def prepare(config: ReproduceConfig, out) -> tuple:
    """Validates the config, checks that `out` is empty or holds the same reproduction
    (resume), writes reproduce.yaml and scenario.yaml; returns (layout, nominal scenario)."""
    from pydrake.common.yaml import yaml_dump_typed

    from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario, save_scenario

    validate_config(config)
    layout = RunLayout(out)
    scenario = load_scenario(filename=config.scenario or NOMINAL_SCENARIO)
    for data in config.scenario_overrides:
        scenario = load_scenario(data=data, defaults=scenario)
    if layout.config.is_file():
        before = layout.config.read_text()
        if before != yaml_dump_typed(config):
            raise InputError(layout.config, "this run directory holds a different reproduction "
                                            "(other settings); use another --out or the same options")
    layout.root.mkdir(parents=True, exist_ok=True)
    save_config(config, layout.config)
    save_scenario(scenario, layout.scenario)
    return layout, scenario


def dataset_config(config: ReproduceConfig, dataset: str):
    """The collection settings of `dataset` (drake_polish.datasets.DatasetConfig).

    Seeds: dataset 1 uses seed + [0, n1), dataset 2 seed + 100000 + [0, n2); both stay below
    held_out_seed (checked), so no held-out environment is a training environment.
    """
    from drake_polish.datasets import DatasetConfig

    number = DATASETS.index(dataset) + 1
    base = int(config.seed) + (number - 1) * 100_000
    dc = DatasetConfig(dataset=number, episodes=config.episodes(dataset), seed=base,
                       nominal_episodes=min(DatasetConfig().nominal_episodes, config.episodes(dataset) // 4),
                       duration=config.duration)
    if dc.episode_seed(dc.episodes - 1) >= config.held_out_seed:
        raise InputError("reproduce config", f"{dataset}'s seeds reach held_out_seed "
                                             f"{config.held_out_seed}; raise it", key="held_out_seed")
    return dc


def training_seeds(config: ReproduceConfig) -> dict:
    out = {}
    for d in DATASETS:
        dc = dataset_config(config, d)
        out[d] = [dc.episode_seed(i) for i in range(dc.episodes)]
    return out


def held_out_environments(config: ReproduceConfig) -> list:
    """[{"id", "seed", "perturbation"}]: perturbed environments drawn like the training ones
    (same ranges) from seeds held_out_seed + k, disjoint from every training seed."""
    from drake_polish.datasets import DatasetConfig

    dc = DatasetConfig(dataset=2, episodes=config.held_out_environments, nominal_episodes=0,
                       seed=config.held_out_seed)
    used = {s for seeds in training_seeds(config).values() for s in seeds}
    envs = []
    for k in range(config.held_out_environments):
        seed = dc.episode_seed(k)
        assert seed not in used, "held-out seed collides with a training seed"
        perturbation, _ = dc.sample(k)
        envs.append({"id": f"env_{k:02d}", "seed": seed, "perturbation": dataclasses.asdict(perturbation)})
    return envs


def env_scenario(scenario, env: dict):
    from drake_polish.scenario import PerturbationConfig

    return dataclasses.replace(scenario, random_seed=int(env["seed"]),
                               perturbation=PerturbationConfig(**env["perturbation"]))


def stage_demonstrate(config: ReproduceConfig, layout: RunLayout, scenario, log=_print):
    """The nominal demonstration and the fitted skill (DMP + F_expected) in skill/."""
    from drake_polish import demonstration

    with _Stage(layout, "demonstrate", log) as st:
        if not _skill_exists(layout.skill):
            demonstration.demonstrate_skill(scenario, layout.skill, duration=config.duration)
            st.did_work = True
    return layout.skill


def _skill_exists(skill_dir: Path) -> bool:
    from drake_polish.dmp.skill import ARRAYS_FILE, META_FILE

    return (skill_dir / ARRAYS_FILE).is_file() and (skill_dir / META_FILE).is_file()


def stage_collect(config: ReproduceConfig, layout: RunLayout, scenario, log=_print) -> None:
    """Datasets 1 and 2 under <run>/dataset1, <run>/dataset2 (drake_polish.collect), all
    episodes of both in one pool of `workers` processes; finished episodes are skipped."""
    from drake_polish import collect

    specs = []
    for dataset in DATASETS:
        dc = dataset_config(config, dataset)
        out = layout.dataset(dataset)
        specs += collect.make_specs(dc, scenario, layout.skill, out)
        collect.write_collection_info(out / collect.COLLECTION_FILE, dc, scenario, layout.skill)
    with _Stage(layout, "collect", log) as st:
        summary = collect.run_collection(specs, workers=config.workers,
                                         summary_path=layout.root / collect.SUMMARY_FILE)
        st.did_work = summary.written > 0
        if summary.failures:
            raise RuntimeError(f"{len(summary.failures)} episode(s) failed:\n{summary.text()}")


def stage_train(config: ReproduceConfig, layout: RunLayout, log=_print) -> None:
    """PMNN, PMDRNN and linear trained on each dataset with the paper's settings (epochs from
    the config): models/<dataset>/<arch>.pt (drake_polish.feedback.checkpoint) and
    <arch>_history.json (drake_polish.feedback.training's history). The six independent
    trainings run in `workers` processes; finished ones are skipped."""
    from drake_polish.scenario import load_scenario

    scenario = load_scenario(layout.scenario)
    jobs = [TrainJob(config=paper_training_config(scenario, a, config.epochs, config.seed),
                     data=(str(layout.dataset(d)),), model=str(layout.model(d, a)),
                     history=str(layout.history(d, a)), label=f"{a} on {d}")
            for d in DATASETS for a in ARCHS
            if not (layout.model(d, a).is_file() and layout.history(d, a).is_file())]
    # Slowest first (PMDRNN) so the pool's tail is short.
    jobs.sort(key=lambda j: ARCHS.index(j.config.model.arch), reverse=True)
    with _Stage(layout, "train", log) as st:
        _run_jobs(train_one, jobs, config.workers, log, lambda j: f"trained {j.label}")
        st.did_work = bool(jobs)


def paper_training_config(scenario, arch: str, epochs: int, seed: int):
    """TrainingConfig with the paper's settings (its defaults) for `arch`, the phase layer's
    kernels being the skill's own (scenario.skill.n_basis, alpha_s), and so the surrogate's
    DMP gain (scenario.skill.alpha_p; the surrogate fine-tune itself is off)."""
    from drake_polish.feedback.config import FeedbackConfig, SurrogateConfig, TrainingConfig

    return TrainingConfig(model=FeedbackConfig(arch=arch, n_basis=scenario.skill.n_basis,
                                               alpha_s=scenario.skill.alpha_s), epochs=epochs, seed=seed,
                          surrogate=SurrogateConfig(alpha=scenario.skill.alpha_p))


@dataclass(frozen=True)
class TrainJob:
    """One training: `config` (a feedback.config.TrainingConfig) on the episodes of the
    directories `data`, written to `model` and `history`."""

    config: typing.Any
    data: tuple
    model: str
    history: str
    label: str = ""  # for the progress log


def train_one(job: TrainJob) -> float:
    """Trains one model and writes its history and checkpoint; returns the wall time [s]."""
    from drake_polish.datasets import load_episodes

    start = time.perf_counter()
    train_and_save(job.config, [ep for d in job.data for ep in load_episodes(d)], job.model, job.history)
    return time.perf_counter() - start


def train_and_save(config, episodes, model_path, history_path) -> None:
    """Trains config on episodes; writes the history (JSON) and the checkpoint (with the
    training's config, final errors, episode split and error measure)."""
    from drake_polish.feedback.checkpoint import save_checkpoint
    from drake_polish.feedback.training import train
    from drake_polish.fileio import to_jsonable, write_json

    model, history = train(config, episodes, progress=False)
    write_json(history_path, history)
    save_checkpoint(model_path, model, training=to_jsonable({k: history.get(k) for k in
                                                           ("config", "final", "train_episodes", "val_episodes",
                                                            "error_measure")}))


def _run_jobs(fn, jobs: list, workers: int, log, describe) -> None:
    """fn(job) for every job in a local process pool (in this process for one worker);
    every job runs even if one fails; then the first failure is raised."""
    if not jobs:
        return
    failures = []
    if workers <= 1 or len(jobs) == 1:
        for job in jobs:
            try:
                wall = fn(job)
                log(f"[reproduce]   {describe(job)} ({wall:.1f} s)")
            except Exception as err:  # noqa: BLE001 - report all, raise after
                failures.append((job, err))
    else:
        import concurrent.futures as cf

        from drake_polish.collect import open_executor

        with open_executor(min(workers, len(jobs))) as executor:
            futures = {executor.submit(fn, job): job for job in jobs}
            for future in cf.as_completed(futures):
                job = futures[future]
                try:
                    log(f"[reproduce]   {describe(job)} ({future.result():.1f} s)")
                except Exception as err:  # noqa: BLE001
                    failures.append((job, err))
    for job, err in failures:
        log(f"[reproduce]   FAILED {describe(job)}: {type(err).__name__}: {err}")
    if failures:
        raise failures[0][1]


@dataclass(frozen=True)
class EvalJob:
    env_id: str
    controller: str
    scenario: str  # the environment's scenario.yaml
    skill: str
    model: str  # checkpoint, "" for none / force_pi
    log: str
    metrics: str
    duration: typing.Optional[float] = None
    meshcat_html: str = ""


def evaluate_one(job: EvalJob) -> float:
    """One controller on one held-out environment: writes log.npz and metrics.json;
    returns the wall time [s]."""
    from drake_polish import diagram
    from drake_polish.dmp import load_skill
    from drake_polish.fileio import write_json
    from drake_polish.scenario import load_scenario

    start = time.perf_counter()
    scenario = load_scenario(job.scenario)
    skill = load_skill(job.skill)
    html = job.meshcat_html or None
    if job.controller == "force_pi":
        log, metrics = diagram.simulate_force_pi(scenario, skill, duration=job.duration, meshcat_html=html,
                                                 progress=False)
    else:
        feedback = None
        if job.model:
            from drake_polish.feedback.inference import load_feedback

            feedback = load_feedback(job.model, arch=job.controller)
        log, metrics = diagram.simulate_polishing(scenario, skill, feedback=feedback, duration=job.duration,
                                                  meshcat_html=html, progress=False)
    metrics = dict(metrics, controller=job.controller, environment=job.env_id, model=job.model or None)
    diagram.save_log(job.log, log)
    write_json(job.metrics, metrics)  # last: marks the job done
    return time.perf_counter() - start


def stage_evaluate(config: ReproduceConfig, layout: RunLayout, scenario, envs: list,
                   meshcat_html=None, log=_print) -> None:
    """Every controller on every held-out environment: eval/<env>/<controller>/{log.npz,
    metrics.json}, in `workers` processes; finished ones are skipped. `meshcat_html`: also
    write a Meshcat replay of PMDRNN on the first environment to that file."""
    from drake_polish.fileio import write_json
    from drake_polish.scenario import save_scenario

    write_json(layout.environments, {"environments": envs, "closed_loop_dataset": config.closed_loop_dataset,
                                     "training_seeds": training_seeds(config)})
    jobs = []
    for k, env in enumerate(envs):
        env_id = env["id"]
        save_scenario(env_scenario(scenario, env), layout.env_scenario(env_id))
        for controller in config.controllers:
            html = str(Path(meshcat_html).resolve()) if (meshcat_html and k == 0 and controller == "pmdrnn") else ""
            done = layout.eval_metrics(env_id, controller).is_file() and layout.eval_log(env_id, controller).is_file()
            if done and (not html or Path(html).is_file()):
                continue
            model = "" if controller in ("none", "force_pi") else str(layout.model(config.closed_loop_dataset, controller))
            jobs.append(EvalJob(env_id=env_id, controller=controller, scenario=str(layout.env_scenario(env_id)),
                                skill=str(layout.skill), model=model, log=str(layout.eval_log(env_id, controller)),
                                metrics=str(layout.eval_metrics(env_id, controller)), duration=config.duration,
                                meshcat_html=html))
    with _Stage(layout, "evaluate", log) as st:
        _run_jobs(evaluate_one, jobs, config.workers, log, lambda j: f"evaluated {j.controller} on {j.env_id}")
        st.did_work = bool(jobs)


def reproduce(config: ReproduceConfig, out, meshcat_html=None, log=_print) -> dict:
    """The whole study into run directory `out`; returns the report dict.

    Re-running with the same config resumes (finished artefacts are kept)."""
    from drake_polish.report import write_report

    start = time.perf_counter()
    layout, scenario = prepare(config, out)
    stage_demonstrate(config, layout, scenario, log)
    stage_collect(config, layout, scenario, log)
    stage_train(config, layout, log)
    envs = held_out_environments(config)
    stage_evaluate(config, layout, scenario, envs, meshcat_html, log)
    with _Stage(layout, "report", log) as st:
        write_report(layout.root)
        st.did_work = True
    layout.record_timing("total (this invocation)", time.perf_counter() - start)
    return write_report(layout.root, figures=False)  # again, with the total time in it
