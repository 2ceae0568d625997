"""The study's picklable jobs, shared by every stage that trains or evaluates (reproduce,
scaling, the ablation, DAgger): one training of the paper's settings, one closed-loop pass of
a controller on a held-out environment. Each names its files by absolute path (a worker's
cwd is not the driver's) and writes its artefact last, so a finished job is recognised by
it and never recomputed."""

# No `from __future__ import annotations`: dataclass fields keep their real types.

import os
import shutil
import time
import typing
from dataclasses import dataclass
from pathlib import Path

from drake_polish.data.datasets import load_episodes
from drake_polish.dmp import load_skill
from drake_polish.feedback.checkpoint import save_checkpoint
from drake_polish.feedback.config import ExperimentalTrainingConfig, FeedbackConfig, SurrogateConfig, TrainingConfig
from drake_polish.feedback.inference import load_feedback
from drake_polish.feedback.training import TrainingDiverged, train
from drake_polish.fileio import to_jsonable, write_json
from drake_polish.scenario import load_scenario
from drake_polish.sim import closed_loop


def paper_training_config(scenario, arch: str, epochs: int, seed: int):
    """TrainingConfig with the paper's settings (its defaults) for `arch`, the phase layer's
    kernels being the skill's own (scenario.skill.n_basis, alpha_s), and so the surrogate's
    DMP gain (scenario.skill.alpha_p; the surrogate fine-tune itself is off)."""
    return TrainingConfig(
        model=FeedbackConfig(arch=arch, n_basis=scenario.skill.n_basis, alpha_s=scenario.skill.alpha_s),
        epochs=epochs,
        seed=seed,
        experimental=ExperimentalTrainingConfig(surrogate=SurrogateConfig(alpha=scenario.skill.alpha_p)),
    )


@dataclass(frozen=True)
class TrainJob:
    """One training: `config` (a feedback.config.TrainingConfig) on the episodes of the
    directories `data`, written to `model` and `history`."""

    config: typing.Any
    data: tuple
    model: str
    history: str
    label: str = ""  # for the progress log
    tensorboard: str = ""  # TensorBoard event-file directory ("" for none)
    # "": a diverged training fails the job; else the file its record goes to, and the job
    # succeeds without a model (a dataset whose models only report their training error)
    diverged: str = ""


def train_one(job: TrainJob) -> float:
    """Trains one model and writes its history and checkpoint; returns the wall time [s].
    With `job.diverged`, a training whose loss becomes non-finite writes its record there
    instead ({"arch", "epoch", "error"}; no model, no history) and returns NaN."""
    start = time.perf_counter()
    try:
        _train_job(job)
    except TrainingDiverged as err:
        if not job.diverged:
            raise
        write_json(job.diverged, {"arch": job.config.model.arch, "epoch": err.epoch, "error": str(err)})
        return float("nan")
    return time.perf_counter() - start


def _train_job(job: TrainJob) -> None:
    train_and_save(
        job.config,
        [ep for d in job.data for ep in load_episodes(d)],
        job.model,
        job.history,
        tensorboard=job.tensorboard or None,
    )


def train_and_save(config, episodes, model_path, history_path, tensorboard=None, validation=None) -> None:
    """Trains config on episodes; writes the history (JSON) and the checkpoint (with the
    training's config, final errors, episode split and error measure); with `tensorboard`,
    its event files there (an interrupted training's earlier ones are removed first, so the
    directory holds one training). The episodes are named by their path from the history's
    directory: a run directory holds no path of the machine it ran on."""
    if tensorboard is not None and Path(tensorboard).is_dir():
        shutil.rmtree(tensorboard)
    model, history = train(config, episodes, progress=False, tensorboard=tensorboard, validation=validation)
    here = Path(history_path).resolve().parent
    for key in ("train_episodes", "val_episodes"):
        history[key] = [os.path.relpath(n, here) if os.path.isabs(n) else n for n in history[key]]
    write_json(history_path, history)
    save_checkpoint(
        model_path,
        model,
        training=to_jsonable(
            {k: history.get(k) for k in ("config", "final", "train_episodes", "val_episodes", "error_measure")}
        ),
    )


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
    start = time.perf_counter()
    scenario = load_scenario(job.scenario)
    skill = load_skill(job.skill)
    html = job.meshcat_html or None
    if job.controller == "force_pi":
        log, metrics = closed_loop.simulate_force_pi(
            scenario, skill, duration=job.duration, meshcat_html=html, progress=False
        )
    else:
        feedback = None
        if job.model:
            feedback = load_feedback(job.model, arch=job.controller)
        log, metrics = closed_loop.simulate_polishing(
            scenario, skill, feedback=feedback, duration=job.duration, meshcat_html=html, progress=False
        )
    # The model by its path from the metrics' directory: no path of the checkout in a run.
    model = os.path.relpath(job.model, Path(job.metrics).parent) if job.model else None
    metrics = dict(metrics, controller=job.controller, environment=job.env_id, model=model)
    closed_loop.save_log(job.log, log)
    write_json(job.metrics, metrics)  # last: marks the job done
    return time.perf_counter() - start
