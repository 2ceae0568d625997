"""DAgger of the feedback models on a run's training environments (feedback/dagger.py holds
the pairs and the why).

    drake-polish dagger --run RUN --out DIR [--iterations 3] [--labels demonstrator|ilc]

RUN is a reproduction's (or a scaling study's) directory: its skill, the episodes of one
dataset (the first --episodes of them) and its held-out environments. Per arch:

    iteration 0   the paper's training on the open-loop pairs (the reproduction's model)
    iteration k   model k-1 rolled out in closed loop in every dataset environment; the
                  aggregate of the open-loop pairs and the rollouts of models 0..k-1, each
                  labelled by the expert, trains model k (from scratch, the same settings)

The environments are split into training and validation by the paper's rule (whole
episodes, the training seed): a model trains on the training environments' pairs only, and
the iteration kept (`<arch>_dagger`) is the one whose rollouts leave the lowest mean force
RMSE on the validation environments. Only after that choice are the held-out environments
touched: every iteration's model is evaluated there once (the learning curve) and the kept
one is the controller `<arch>_dagger`. Layout of OUT:

    dagger_run.json                               the settings (a re-run must match)
    labels/episode_NNNN/                          the expert's trials, expert.npz (labels "ilc", "pi2")
    <arch>/iter_KK/model.pt, history.json         model k
    <arch>/iter_KK/rollouts/episode_NNNN.{npz,json}   its closed-loop passes (feedback/dagger.py)
    <arch>_dagger.pt                              the kept iteration's checkpoint
    eval/<env>/<arch>/iter_KK/{log.npz,metrics.json}  the held-out curve
    dagger.json, dagger.md, dagger.png            the table and the learning curves

The expert ("labels"): "demonstrator" labels the rollouts with the paper's own target, the
coupling of the corrected demonstration (free: every episode has it); "ilc" with the
coupling ILC converges to in that environment (IlcConfig.iterations trials each), which is
consistent with the closed loop where the demonstrator's is not (its replay leaves the
DMP's lag: docs/experiments.md Part E); "pi2" with the coupling PI2 finds there, model-free
over 10 phase-kernel weights of a normal path offset (feedback/pi2.py; Pi2Config's passes
each): with it the whole method is Sutanto et al.'s, reinforcement learning per
environment distilled into the network by supervised learning on the rollouts. Every task is one of the study's runner (study/
tasks.py): rollouts and trainings in parallel across archs and environments, on the local
pool or a Dask scheduler; a finished artefact is never recomputed, so a stopped run resumes.
"""

from __future__ import annotations

import copy
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.data import datasets as ds
from drake_polish.data.target import plate_offset_B, translated_skill
from drake_polish.dmp import load_skill
from drake_polish.errors import InputError
from drake_polish.feedback.dagger import (
    label,
    load_rollout,
    rollout_finished,
    rollout_of_log,
    save_rollout,
)
from drake_polish.feedback.ilc import IlcConfig, PhaseCoupling
from drake_polish.feedback.inference import load_feedback
from drake_polish.feedback.pi2 import Pi2Config
from drake_polish.feedback.training import split_episodes
from drake_polish.fileio import read_json, to_jsonable, write_json, write_npz, write_text
from drake_polish.scenario import load_scenario
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.study.ilc import run_ilc, trial_paths
from drake_polish.study.jobs import EvalJob, evaluate_one, paper_training_config, train_and_save
from drake_polish.study.layout import ARCHS, DATASETS, RunLayout, load_config
from drake_polish.study.pi2 import run_pi2
from drake_polish.study.report_figures import pyplot, save_figure
from drake_polish.study.tasks import Backend, Task, run_tasks

LABELS = ("demonstrator", "ilc", "pi2")
METRICS = ("force_rmse_n", "force_rmse_first_half_n")
BASELINES = ("none", "force_pi")


def check_study_selection(config, check) -> None:
    """What every closed-loop study of a run selects (DaggerConfig, GainStudyConfig): its
    models, the dataset, how many of its episodes, the training seed and the epochs;
    check(ok, key, problem) raises the study's InputError."""
    bad = [a for a in config.archs if a not in ARCHS]
    check(config.archs and not bad, "archs", f"known: {', '.join(ARCHS)} (got {config.archs})")
    check(config.dataset in DATASETS, "dataset", f"one of {', '.join(DATASETS)} (got {config.dataset!r})")
    check(int(config.episodes) == 0 or int(config.episodes) >= 2, "episodes", "0 (all) or >= 2")
    check(int(config.seed) >= 0, "seed", "must be >= 0")
    check(int(config.epochs) >= 0, "epochs", "must be >= 0 (0: the run's)")


@dataclass
class DaggerConfig:
    iterations: int = 3  # DAgger iterations after the paper's model (iteration 0)
    labels: str = "demonstrator"  # the expert: see the module docstring
    archs: list = field(default_factory=lambda: list(ARCHS))
    dataset: str = "dataset1"
    episodes: int = 0  # the dataset's first N episodes (0: all)
    seed: int = 0  # the training seed (split and initialisation), as the paper's training
    epochs: int = 0  # per training (0: the run's own, reproduce.yaml)
    ilc: IlcConfig = field(default_factory=lambda: IlcConfig(iterations=3))
    pi2: Pi2Config = field(default_factory=Pi2Config)

    def validate(self, source="dagger config") -> None:
        def check(ok, key, problem):
            if not ok:
                raise InputError(source, problem, key=key)

        check(int(self.iterations) >= 1, "iterations", f"must be >= 1 (got {self.iterations})")
        check(self.labels in LABELS, "labels", f"one of {', '.join(LABELS)} (got {self.labels!r})")
        check_study_selection(self, check)
        self.ilc.validate(source)
        self.pi2.validate(source)

    def expert_passes(self, environments: int) -> int:
        """The closed-loop passes the expert's labels take in `environments` training and
        validation environments, a cost beside the models' rollouts: none for the
        demonstrator's; per environment ILC's nominal trial and one trial an update, or PI2's
        nominal pass, its sampled passes and the pass of its final weights (study/pi2.py)."""
        per = {
            "demonstrator": 0,
            "ilc": int(self.ilc.iterations) + 1,
            "pi2": int(self.pi2.iterations) * int(self.pi2.samples) + 2,
        }[self.labels]
        return per * int(environments)


# ---------------------------------------------------------------------------------------
# The tasks (picklable jobs, absolute paths: a worker's cwd is not the driver's)


@dataclass(frozen=True)
class RolloutJob:
    episode: str  # the open-loop episode whose environment (and path offset) the pass runs in
    arch: str
    model: str
    out: str  # the rollout's .npz


@dataclass(frozen=True)
class LabelJob:
    episode: str
    labels: str  # "ilc" or "pi2"
    config: object  # its IlcConfig or Pi2Config
    out: str  # its trials' directory, and expert.{npz,json}


@dataclass(frozen=True)
class TrainIterationJob:
    config: object  # a TrainingConfig
    train: tuple  # (episode, (rollout, ...)) per training environment
    val: tuple  # the same per validation environment
    labels: str  # "demonstrator" or the labels' directory (ILC)
    model: str
    history: str


def episode_setting(ep: ds.TrainingEpisode):
    """(environment, skill, duration) the episode was collected in: its scenario, the skill
    translated by its path offset, its length."""
    env = load_scenario(data=ep.scenario)
    skill = translated_skill(load_skill(ep.skill_dir), plate_offset_B(env, ep.extra.get("path_offset", (0.0, 0.0))))
    duration = ep.extra.get("duration")
    return env, skill, float(skill.dmp.tau if duration is None else min(duration, skill.dmp.tau))


def rollout_one(job: RolloutJob) -> float:
    """The model in closed loop in the episode's environment; writes the Rollout; returns its
    force RMSE [N]."""
    return rollout_model(job.episode, load_feedback(job.model, arch=job.arch), job.out)


def rollout_model(episode: str, model, out: str) -> float:
    """`model` (a numpy feedback model) in closed loop in the episode's environment; writes
    the Rollout to `out` (.npz, and its metrics .json last); returns its force RMSE [N]."""
    env, skill, duration = episode_setting(ds.load_episode(episode))
    log, metrics = simulate_polishing(env, skill, feedback=model, duration=duration, progress=False)
    keep = {k: v for k, v in to_jsonable(metrics).items() if k.startswith("force_") or k == "contact_lost_s"}
    save_rollout(out, rollout_of_log(log, model, keep))
    return float(metrics["force_rmse_n"])


def label_one(job: LabelJob) -> float:
    """The expert's trials in the episode's environment (ILC's or PI2's), then its coupling
    as OUT/expert.npz (s, C: ILC's last trial's, PI2's final weights') and the force RMSE
    that coupling gave as OUT/expert.json (written last: marks the job done)."""
    env, skill, duration = episode_setting(ds.load_episode(job.episode))
    out = Path(job.out)
    if job.labels == "ilc":
        result = run_ilc(env, skill, job.config, out, duration=duration)
        npz, rmse = trial_paths(out, int(job.config.iterations))[0], result["curve"][-1]["force_rmse_n"]
    else:
        result = run_pi2(env, skill, job.config, out, duration=duration)
        npz, rmse = out / "final.npz", result["final"]["force_rmse_n"]
    with np.load(npz) as d:
        write_npz(out / "expert.npz", {"s": d["s"], "C": d["C"]})
    write_json(out / "expert.json", {"labels": job.labels, "force_rmse_n": rmse})
    return float(rmse)


def expert(episode: ds.TrainingEpisode, labels: str) -> PhaseCoupling:
    """The expert's coupling of the episode's environment: the corrected demonstration's
    (the episode's own target) or ILC's / PI2's (labels/<episode>/expert.npz)."""
    if labels == "demonstrator":
        return PhaseCoupling(episode.s, episode.C)
    path = Path(labels, Path(episode.path).stem, "expert.npz")
    if not path.is_file():
        raise InputError(path, "no expert coupling here: the labels' task has not run")
    with np.load(path) as d:
        return PhaseCoupling(d["s"], d["C"])


def _pairs(entries, labels: str) -> list:
    """The open-loop episodes and their environments' labelled rollouts."""
    out = []
    for episode_path, rollouts in entries:
        ep = ds.load_episode(episode_path)
        out.append(ep)
        C_star = expert(ep, labels) if rollouts else None
        out += [label(load_rollout(r), C_star, path=Path(r)) for r in rollouts]
    return out


def train_iteration(job: TrainIterationJob) -> float:
    train_and_save(
        job.config, _pairs(job.train, job.labels), job.model, job.history, validation=_pairs(job.val, job.labels)
    )
    return 0.0


# ---------------------------------------------------------------------------------------
# The study


class _Layout:
    def __init__(self, out: Path):
        self.out = out

    def iteration(self, arch: str, k: int) -> Path:
        return self.out / arch / f"iter_{k:02d}"

    def model(self, arch, k):
        return self.iteration(arch, k) / "model.pt"

    def rollout(self, arch, k, episode: Path) -> Path:
        return self.iteration(arch, k) / "rollouts" / episode.name

    def held_out(self, env: str, arch: str, k: int) -> Path:
        return self.out / "eval" / env / arch / f"iter_{k:02d}"

    def kept(self, arch: str) -> Path:
        return self.out / f"{arch}_dagger.pt"


def dataset_episodes(run: Path, config: DaggerConfig) -> list[Path]:
    paths = [p.resolve() for p in ds.episode_paths(run / config.dataset)]
    if config.episodes:
        if len(paths) < config.episodes:
            raise InputError(
                run / config.dataset, f"holds {len(paths)} finished episodes, --episodes asks {config.episodes}"
            )
        paths = paths[: config.episodes]
    if len(paths) < 2:
        raise InputError(run / config.dataset, "needs >= 2 episodes (a training and a validation environment)")
    return paths


def build_training_tasks(config: DaggerConfig, out: Path, scenario, episodes: list[Path], epochs: int):
    """The graph before the choice: labels -> (train k -> rollouts of k) for k = 0..I, the
    last model's rollouts on the validation environments only. Nothing here reads a held-out
    environment (tests/study/test_dagger.py)."""
    L = _Layout(out)
    fraction = paper_training_config(scenario, config.archs[0], epochs, config.seed).validation_fraction
    train_idx, val_idx = split_episodes(len(episodes), fraction, config.seed)  # the paper's split
    tasks = []
    labels = "demonstrator"
    label_keys = ()
    if config.labels != "demonstrator":
        labels = str(out / "labels")
        settings = config.ilc if config.labels == "ilc" else config.pi2
        for p in episodes:
            j = LabelJob(str(p), config.labels, settings, str(out / "labels" / p.stem))
            tasks.append(Task(f"label {p.stem}", label_one, j, finished=(Path(j.out) / "expert.json").is_file()))
        label_keys = tuple(t.key for t in tasks)
    for arch in config.archs:
        tc = paper_training_config(scenario, arch, epochs, config.seed)
        for k in range(int(config.iterations) + 1):
            model = L.model(arch, k)

            def entries(idx):
                return tuple(
                    (str(episodes[i]), tuple(str(L.rollout(arch, j, episodes[i])) for j in range(k))) for i in idx
                )

            job = TrainIterationJob(
                tc, entries(train_idx), entries(val_idx), labels, str(model), str(model.with_name("history.json"))
            )
            before = tuple(f"rollout {arch} {j} {episodes[i].stem}" for j in range(k) for i in train_idx + val_idx)
            key = f"train {arch} {k}"
            done = model.is_file() and Path(job.history).is_file()
            tasks.append(Task(key, train_iteration, job, after=before + (label_keys if k else ()), finished=done))
            where = train_idx + val_idx if k < int(config.iterations) else val_idx
            for i in where:
                r = L.rollout(arch, k, episodes[i])
                rj = RolloutJob(str(episodes[i]), arch, str(model), str(r))
                tasks.append(
                    Task(
                        f"rollout {arch} {k} {episodes[i].stem}",
                        rollout_one,
                        rj,
                        after=(key,),
                        finished=rollout_finished(r),
                    )
                )
    return tasks, train_idx, val_idx


def select(config: DaggerConfig, out: Path, episodes: list[Path], train_idx, val_idx) -> dict:
    """Per arch: each iteration's mean rollout force RMSE on the training and validation
    environments, and the kept one (lowest on validation; the earliest of equals), copied to
    OUT/<arch>_dagger.pt."""
    L = _Layout(out)
    result = {}
    for arch in config.archs:
        rows = []
        for k in range(int(config.iterations) + 1):
            row = {"iteration": k, "rollouts_used": k * len(episodes)}
            for name, idx in (("train", train_idx), ("val", val_idx)):
                paths = [L.rollout(arch, k, episodes[i]).with_suffix(".json") for i in idx]
                if all(p.is_file() for p in paths):
                    for m in METRICS:
                        row[f"{name}_{m}"] = float(np.mean([read_json(p)[m] for p in paths]))
            rows.append(row)
        kept = min(range(len(rows)), key=lambda k: (rows[k]["val_force_rmse_n"], k))
        copy_if_changed(L.model(arch, kept), L.kept(arch))
        result[arch] = {"iterations": rows, "kept": kept}
    return result


def run_dagger(run, out, config: DaggerConfig, backend: Backend, log=print) -> dict:
    """The whole study (resumed where it stopped); returns dagger.json's dict."""
    run, out, rc, scenario, epochs, episodes, envs = open_study(run, out, config, "dagger_run.json", "a DAgger study")

    tasks, train_idx, val_idx = build_training_tasks(config, out, scenario, episodes, epochs)
    run_study_tasks(tasks, backend, "dagger", log)
    selection = select(config, out, episodes, train_idx, val_idx)

    # Only now the held-out environments: every iteration's model once (the curve).
    L = _Layout(out)
    evals = []
    for arch in config.archs:
        for k in range(int(config.iterations) + 1):
            for env in envs:
                d = L.held_out(env.parent.name, arch, k)
                job = EvalJob(
                    env.parent.name,
                    arch,
                    str(env),
                    str(run / "skill"),
                    str(L.model(arch, k)),
                    str(d / "log.npz"),
                    str(d / "metrics.json"),
                    rc.duration,
                )
                evals.append(
                    Task(
                        f"held-out {arch} {k} {env.parent.name}",
                        evaluate_one,
                        job,
                        finished=(d / "metrics.json").is_file(),
                    )
                )
    run_study_tasks(evals, backend, "dagger held-out", log)
    table = dagger_table(config, out, run, envs, selection, episodes, train_idx, val_idx)
    write_json(out / "dagger.json", table)
    write_text(out / "dagger.md", dagger_markdown(table))
    dagger_figure(table, out / "dagger.png")
    return table


METHOD_LABELS = {"dagger": "demonstrator", "dagger_ilc": "ilc", "dagger_pi2": "pi2"}


def run_in_reproduction(config, layout: RunLayout, backend: Backend, log=print, method: str = "dagger") -> bool:
    """`reproduce --closed-loop METHOD` (dagger, dagger_ilc, dagger_pi2: the expert's
    labels): the study on the run's closed_loop_dataset (all its episodes, the run's epochs
    and seed) in closed_loop/<method>/, then per arch the kept model as
    models/<dataset>/<arch>_<method>.pt and its held-out passes as the controller
    <arch>_<method> (eval/<env>/<arch>_<method>/, metrics naming it). True if it wrote anything."""
    out = layout.closed_loop_dir(method)
    dc = DaggerConfig(
        labels=METHOD_LABELS[method],
        iterations=config.closed_loop_iterations,
        dataset=config.closed_loop_dataset,
        seed=config.seed,
        epochs=config.epochs,
        archs=list(ARCHS),
    )
    had = (out / "dagger.json").is_file()
    table = run_dagger(layout.root, out, dc, backend, log)
    L = _Layout(out.resolve())
    publish_controllers(layout, config.closed_loop_dataset, method, table, L.kept, L.held_out, out / "dagger.png")
    return not had


def publish_controllers(layout: RunLayout, dataset: str, method: str, table: dict, kept, held_out, figure) -> None:
    """A closed-loop study's kept models as a reproduction's controllers <arch>_<method>:
    models/<dataset>/<arch>_<method>.pt (from kept(arch)), the kept iteration's held-out
    passes (held_out(env, arch, k)) as eval/<env>/<arch>_<method>/ with metrics naming them,
    and the study's figure as figures/closed_loop_<method>.png. A resume writes nothing."""
    for arch, a in table["archs"].items():
        name = f"{arch}_{method}"
        target = layout.model(dataset, name)
        target.parent.mkdir(parents=True, exist_ok=True)
        copy_if_changed(kept(arch), target)
        for env in table["environments"]["held_out"]:
            source = held_out(env, arch, a["kept"])
            layout.eval_dir(env, name).mkdir(parents=True, exist_ok=True)
            copy_if_changed(source / "log.npz", layout.eval_log(env, name))
            metrics = dict(read_json(source / "metrics.json"), controller=name)
            metrics["model"] = os.path.relpath(target, layout.eval_dir(env, name))
            if not layout.eval_metrics(env, name).is_file() or read_json(layout.eval_metrics(env, name)) != metrics:
                write_json(layout.eval_metrics(env, name), metrics)
    layout.figure(f"closed_loop_{method}").parent.mkdir(parents=True, exist_ok=True)
    copy_if_changed(figure, layout.figure(f"closed_loop_{method}"))


def copy_if_changed(source: Path, target: Path) -> None:
    """A resume writes nothing: the file is copied only when it differs."""
    if not target.is_file() or target.read_bytes() != source.read_bytes():
        shutil.copyfile(source, target)


def run_study_tasks(tasks, backend: Backend, desc: str, log, tag: str = "dagger") -> None:
    """Runs the tasks, logging each as it finishes ("[tag]   key"); raises on a failure (an
    InputError as itself) once all have run."""
    failures = []
    summary = run_tasks(
        tasks,
        backend.capped(max(1, len(tasks))),
        desc=desc,
        on_result=lambda task, value: log(f"[{tag}]   {task.key}"),
        on_failure=lambda task, err: failures.append((task.key, err)),
        progress=False,
    )
    for key, err in failures:
        log(f"[{tag}]   FAILED {key}: {type(err).__name__}: {err}")
    if failures:
        key, err = failures[0]
        if isinstance(err, InputError):
            raise err
        raise RuntimeError(f"{len(failures)} task(s) failed (re-run to retry): {key}: {err}")
    log(f"[{tag}] {desc}: {len(summary.completed)} tasks run, {summary.skipped} already there")


def open_study(run, out, config, identity_file: str, what: str, growable: tuple = ()) -> tuple:
    """A closed-loop study's start on run RUN into OUT (config: its settings, with dataset,
    episodes and epochs): (run, out) resolved, the run's ReproduceConfig and scenario, the
    epochs, the dataset's episodes and the held-out environments; OUT/identity_file records
    the settings, and a directory holding `what` of other settings is refused. A setting the
    file does not name (it was written before the setting existed) counts as that setting's
    default, so a directory of an earlier method resumes under the settings it ran with.
    `growable`: the path of an integer setting in the file (e.g. ("config", "search",
    "iterations")) that may grow on a resume, where the study's earlier steps do not depend
    on it: the directory is then extended, its passes kept; a smaller value is refused like
    any other change."""
    config.validate()
    run, out = Path(run).resolve(), Path(out).resolve()
    rc = load_config(run / "reproduce.yaml")
    scenario = load_scenario(run / "scenario.yaml")
    epochs = int(config.epochs) or rc.epochs
    episodes = dataset_episodes(run, config)
    envs = RunLayout(run).held_out_scenarios()
    identity = to_jsonable({"config": config, "episodes": [p.name for p in episodes], "epochs": epochs})
    path = out / identity_file
    if path.is_file():
        stored = read_json(path)
        defaults = {**identity, "config": to_jsonable(type(config)())}
        stored = _with_defaults(stored, defaults)
        if growable and _grown(stored, identity, growable):
            stored = identity
        if stored != identity:
            raise InputError(path, f"this directory holds {what} of other settings; use another --out")
    out.mkdir(parents=True, exist_ok=True)  # only once the run's inputs are read: a bad --run leaves nothing
    write_json(path, identity)
    return run, out, rc, scenario, epochs, episodes, envs


def _grown(stored: dict, new: dict, path: tuple) -> bool:
    """Whether `new` is `stored` with the integer at `path` larger, every other setting equal."""

    def at(d):
        for key in path[:-1]:
            d = d.get(key) if isinstance(d, dict) else None
        return d if isinstance(d, dict) else {}

    before, after = at(stored).get(path[-1]), at(new).get(path[-1])
    if not (isinstance(before, int) and isinstance(after, int) and after > before):
        return False
    same = copy.deepcopy(stored)
    at(same)[path[-1]] = after
    return same == new


def _with_defaults(stored, defaults):
    """`stored` (JSON) with the keys it lacks taken from `defaults`, at every depth."""
    if not (isinstance(stored, dict) and isinstance(defaults, dict)):
        return stored
    return {k: _with_defaults(stored[k], defaults[k]) if k in stored else v for k, v in defaults.items()} | {
        k: v for k, v in stored.items() if k not in defaults
    }


def _baselines(run: Path, envs: list[Path], controllers) -> dict:
    """The run's own held-out results (a reproduction's eval/<env>/<c>/ or a scaling
    study's baselines/eval/<env>/<c>/), where it has all environments of a controller."""
    out = {}
    for c in controllers:
        for base in (run / "eval", run / "baselines" / "eval"):
            paths = [base / e.parent.name / c / "metrics.json" for e in envs]
            if all(p.is_file() for p in paths):
                out[c] = {m: float(np.mean([read_json(p)[m] for p in paths])) for m in METRICS}
                break
    return out


def dagger_table(config, out, run, envs, selection, episodes, train_idx, val_idx) -> dict:
    train, val = [episodes[i] for i in train_idx], [episodes[i] for i in val_idx]
    table = study_table(config, run, envs, selection, train, val, _Layout(out).held_out)
    return {**table, "expert_passes": config.expert_passes(len(train) + len(val))}


def study_table(config, run, envs, selection, train, val, held_out) -> dict:
    """A closed-loop study's table: per arch its iterations' rows (selection) with their
    held-out means (held_out(env, arch, k)/metrics.json) and the kept one's, the
    environments, and the run's own controllers on the held-out ones."""
    archs = {}
    for arch, sel in selection.items():
        rows = []
        for row in sel["iterations"]:
            paths = [held_out(e.parent.name, arch, row["iteration"]) / "metrics.json" for e in envs]
            held = {f"held_out_{m}": float(np.mean([read_json(p)[m] for p in paths])) for m in METRICS}
            rows.append({**row, **held})
        archs[arch] = {
            "iterations": rows,
            "kept": sel["kept"],
            **{m: rows[sel["kept"]][f"held_out_{m}"] for m in METRICS},
        }
    return {
        "run": run.name,
        "config": to_jsonable(config),
        "environments": {
            "train": [e.stem for e in train],
            "val": [e.stem for e in val],
            "held_out": [e.parent.name for e in envs],
        },
        "archs": archs,
        "baselines": _baselines(run, envs, BASELINES + tuple(config.archs)),
    }


def dagger_markdown(table: dict) -> str:
    e = table["environments"]
    c = table["config"]
    head = [
        f"# DAgger of the feedback models on {table['run']} ({c['dataset']}, labels: {c['labels']})",
        "",
        f"{len(e['train'])} training and {len(e['val'])} validation environments; held out: {', '.join(e['held_out'])}.",
        "Force RMSE [N], means over environments; iteration 0 is the paper's training. The kept iteration",
        "(lowest on validation) is the controller `<arch>_dagger`.",
        "",
    ]
    if table.get("expert_passes"):
        head[-1:-1] = [f"The labels took {table['expert_passes']} closed-loop passes before the rollouts below."]
    columns = [("train envs", "train_force_rmse_n"), ("validation envs", "val_force_rmse_n")]
    return study_markdown(table, head, columns)


# The held-out end of every closed-loop study's table: (header, row key).
STUDY_COLUMNS = [
    ("held out", "held_out_force_rmse_n"),
    ("held out, first half", "held_out_force_rmse_first_half_n"),
]


# The searched parameters a closed-loop study's rows may hold (the gain search's): (header, row key).
PARAMETER_COLUMNS = [
    ("gains x, y, z", "gains"),
    ("integral rates x, y, z [1/s]", "integral_rates_per_s"),
    ("normal-force integral rate [1/s]", "normal_force_rate_per_s"),
    ("input gains f, tau", "input_gains"),
]


def parameter_columns(rows) -> list:
    """Those of PARAMETER_COLUMNS that any of `rows` holds."""
    return [(h, key) for h, key in PARAMETER_COLUMNS if any(key in r for r in rows)]


def parameter_cell(row: dict, key: str) -> str:
    return ", ".join(f"{v:.2f}" for v in row[key])


def study_markdown(table: dict, head: list[str], columns: list) -> str:
    """A closed-loop study's page: `head`, then a row per arch and iteration (the kept one
    marked): iteration, its searched parameters (parameter_columns), rollouts used, `columns`
    ((header, row key) of force RMSEs), then STUDY_COLUMNS; then the run's own controllers."""
    columns = list(columns) + STUDY_COLUMNS
    parameters = parameter_columns([r for a in table["archs"].values() for r in a["iterations"]])
    names = ["arch", "iteration"] + [h for h, _ in parameters] + ["rollouts used"] + [h for h, _ in columns]
    L = head + ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]

    def f(row, key):
        v = row.get(key)
        return "-" if v is None else f"{v:.3f}"

    for arch, a in table["archs"].items():
        for row in a["iterations"]:
            cells = [arch, f"{row['iteration']}{' (kept)' if row['iteration'] == a['kept'] else ''}"]
            cells += [parameter_cell(row, key) for _, key in parameters]
            cells += [str(row["rollouts_used"])] + [f(row, key) for _, key in columns]
            L.append("| " + " | ".join(cells) + " |")
    return "\n".join(L + baselines_lines(table)) + "\n"


def baselines_lines(table: dict) -> list[str]:
    """The markdown lines naming the run's own controllers on the same held-out environments."""
    if not table["baselines"]:
        return []
    return [
        "",
        "The run's own controllers on the same held-out environments: "
        + ", ".join(
            f"{k} {v['force_rmse_n']:.3f} (first half {v['force_rmse_first_half_n']:.3f})"
            for k, v in table["baselines"].items()
        ),
    ]


def dagger_figure(table: dict, path: Path, method: str = "dagger") -> None:
    """Held-out force RMSE of each arch's iterations against the rollouts used (`method`
    names the controllers: <arch>_<method>), beside the baselines."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for ax, m, title in zip(axes, METRICS, ("whole pass", "first half")):
        for arch, a in table["archs"].items():
            rows = a["iterations"]
            ax.plot(
                [r["rollouts_used"] for r in rows], [r[f"held_out_{m}"] for r in rows], "o-", label=f"{arch}_{method}"
            )
        for name, v in table["baselines"].items():
            if name in BASELINES:
                ax.axhline(v[m], ls="--", lw=1, color="k" if name == "none" else "g", label=name)
        ax.set(xlabel="closed-loop rollouts used", title=f"held out, {title}", yscale="log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("force RMSE [N]")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
