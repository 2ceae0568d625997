"""Collecting a dataset of training episodes, in parallel, on one machine or a Dask cluster.

Per episode (one perturbed environment, paper section "Experiments"):
  1. run the nominal skill with no feedback in the perturbed environment: F_actual, and so
     dF = F_actual - F_expected(s) on the skill's own phase s;
  2. run the simulated demonstrator (force tracking) in the same environment along the same
     path: the corrected skill;
  3. the target coupling term of the corrected trajectory under the nominal skill, minus
     that of the nominal demonstration the skill was fitted to (the fit's own residual),
     so a nominal environment's target is about zero (drake_polish/data/target.py);
  4. write the training episode (and the corrected demonstration) atomically.

Dataset 1 moves the path over the plate: the demonstrator's start and end points move by
the episode's offset (in its scenario), and the nominal skill's start and goal with them
(translated_skill; a DMP's rollout translates with its start and goal).

The work of one episode is `compute_episode(spec) -> EpisodeResult`: no file IO, so it runs on
any Dask worker (which needs drake_polish installed, and the skill directory at the same path);
the driver writes each result as it arrives. `collect_episode(spec) -> Path` is the same plus
the write, for running a single episode by hand.

`run_collection` runs the episodes on the study's task runner (study/tasks.py): a local
process pool or a Dask cluster with a scheduler address. Finished episodes (npz + json
sidecar) are skipped on a re-run, so a crash, SIGTERM or Ctrl-C loses at most the episodes in
flight; a failing episode is reported with its seed and the others go on.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from tqdm import tqdm

from drake_polish.data import datasets as ds
from drake_polish.data.target import corrected_target, plate_offset_B, translated_skill
from drake_polish.dmp import load_skill
from drake_polish.errors import InputError
from drake_polish.fileio import to_jsonable, write_json
from drake_polish.scenario import Scenario, load_scenario, scenario_to_yaml
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.sim.demonstrator import run_demonstration, to_record
from drake_polish.study.tasks import Backend, Task, run_tasks

DEMONSTRATIONS_SUBDIR = "demonstrations"
SUMMARY_FILE = "collect_summary.json"
COLLECTION_FILE = "collection.json"


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything one episode needs, picklable and self-describing.

    `scenario_yaml` is the full scenario of the episode's environment (the perturbation
    already in its `perturbation` section); `path_offset` translates the nominal polishing
    path in the plate's x, y (m; zero in dataset 2).
    """

    index: int
    seed: int
    dataset: int
    nominal: bool
    perturbation: dict
    path_offset: tuple[float, float]
    scenario_yaml: str
    skill_dir: str
    out_dir: str
    duration: float | None = None

    @property
    def episode_path(self) -> Path:
        return Path(self.out_dir) / ds.episode_filename(self.index)

    @property
    def demonstration_path(self) -> Path:
        return Path(self.out_dir) / DEMONSTRATIONS_SUBDIR / ds.demonstration_filename(self.index)

    @property
    def skill_reference(self) -> str:
        """The skill as the episode records it: its path from the episode's directory, so that
        a run directory moved or checked out elsewhere with its skill still matches."""
        return os.path.relpath(self.skill_dir, self.out_dir)

    def with_perturbation(self, perturbation) -> "EpisodeSpec":
        """The same episode in another environment (a PerturbationConfig): for hand-picked
        environments such as "plate 1 mm higher"."""
        env = load_scenario(data=self.scenario_yaml)
        env = dataclasses.replace(env, perturbation=perturbation)
        return dataclasses.replace(
            self,
            perturbation=dataclasses.asdict(perturbation),
            nominal=perturbation == type(perturbation)(),
            scenario_yaml=scenario_to_yaml(env),
        )

    def sidecar_extra(self) -> dict:
        """Further sidecar keys that make the episode traceable and re-runnable."""
        return {
            "index": self.index,
            "nominal": self.nominal,
            "path_offset": [float(v) for v in self.path_offset],
            "duration": self.duration,
            "demonstration": f"{DEMONSTRATIONS_SUBDIR}/{ds.demonstration_filename(self.index)}",
        }


@dataclass
class EpisodeResult:
    """What a worker sends back: the episode, the corrected demonstration, its cost."""

    episode: ds.TrainingEpisode
    demonstration: ds.DemonstrationRecord | None = None
    wall_s: float = 0.0
    cpu_s: float = 0.0  # the worker process's CPU time: a cost measure a shared machine does not inflate


def make_specs(
    config: ds.DatasetConfig, scenario: Scenario, skill_dir: str | os.PathLike, out_dir: str | os.PathLike
) -> list[EpisodeSpec]:
    """The episodes of a dataset: environment and path of each drawn from its own seed.
    The configuration and the skill are checked here, before any episode runs (check_skill)."""
    config.validate()
    check_skill(skill_dir)
    _check_path_on_plate(config, scenario)
    specs = []
    for i in range(config.episodes):
        perturbation, offset = config.sample(i)
        # The demonstrator's path moves with the offset (plate frame); the skill's start and
        # goal move with it in compute_episode (translated_skill).
        demonstrator = dataclasses.replace(
            scenario.demonstrator,
            start=[float(scenario.demonstrator.start[k] + offset[k]) for k in range(2)],
            end=[float(scenario.demonstrator.end[k] + offset[k]) for k in range(2)],
        )
        env = dataclasses.replace(
            scenario, perturbation=perturbation, demonstrator=demonstrator, random_seed=config.episode_seed(i)
        )
        specs.append(
            EpisodeSpec(
                index=i,
                seed=config.episode_seed(i),
                dataset=config.dataset,
                nominal=config.is_nominal(i),
                perturbation=dataclasses.asdict(perturbation),
                path_offset=offset,
                scenario_yaml=scenario_to_yaml(env),
                skill_dir=str(Path(skill_dir).resolve()),
                out_dir=str(Path(out_dir).resolve()),
                duration=config.duration,
            )
        )
    return specs


def check_skill(skill_dir) -> None:
    """Reads the skill once, before any worker starts: a bad skill is one InputError naming
    the file and the problem (nothing written), not the same failure in every episode."""
    skill_dir = Path(skill_dir)
    if not skill_dir.is_dir():
        raise InputError(skill_dir, "no such skill directory (make one with drake-polish demonstrate)")
    skill = load_skill(skill_dir)
    if skill.expected_force is None:
        # Every episode's nominal run needs F_expected (its dF).
        raise InputError(
            skill_dir / "skill.npz",
            "the skill has no expected force profile (F_expected); refit it with drake-polish demonstrate",
        )
    if skill.meta.get("demonstration"):
        # Every episode's target is relative to it (nominal_target_coupling).
        ds.load_demonstration(skill_dir / skill.meta["demonstration"])


def _check_path_on_plate(config: ds.DatasetConfig, scenario: Scenario) -> None:
    """Dataset 1 moves the path by up to path_shift: the wheel (its radius along the path,
    half its width across it, whichever is larger) must stay on the plate, which itself may
    shift by up to ranges.lateral_shift."""
    d = scenario.demonstrator
    if config.dataset != 1:
        shift = np.zeros(2)
    else:
        shift = np.asarray(config.path_shift, dtype=float)
    start, end = np.asarray(d.start, float), np.asarray(d.end, float)
    line = end - start
    length = float(np.hypot(*line))
    perp = np.array([-line[1], line[0]]) / length if length > 1e-9 else np.array([0.0, 1.0])
    corners = np.array(
        [
            start + d.stroke_amplitude * perp,
            start - d.stroke_amplitude * perp,
            end + d.stroke_amplitude * perp,
            end - d.stroke_amplitude * perp,
        ]
    )
    reach = np.max(np.abs(corners), axis=0) + shift
    margin = max(scenario.wheel.radius, 0.5 * scenario.wheel.width) + config.ranges.lateral_shift
    half = 0.5 * np.asarray(scenario.workpiece.size[:2], dtype=float)
    if np.any(reach + margin > half):
        axis = "xy"[int(np.argmax(reach + margin - half))]
        raise InputError(
            "dataset",
            f"the polishing path reaches {1e3 * float(np.max(reach)):.0f} mm from the "
            f"plate centre (with the wheel {1e3 * margin:.0f} mm more) but the plate's "
            f"half size is {1e3 * half[0]:.0f} x {1e3 * half[1]:.0f} mm: lower path_shift "
            f"or the demonstrator's stroke ({axis})",
            key="path_shift",
        )


# ---------------------------------------------------------------------------------------
# One episode


def compute_episode(spec: EpisodeSpec) -> EpisodeResult:
    """Runs the nominal skill and the demonstrator in the episode's environment and returns
    the training episode (no file IO; safe on any worker).

    dF is the ForceError's output of the nominal run, exactly what a feedback model sees
    in closed loop (F_measured - F_expected(s) on the skill's phase, [f; tau]), and s, u are
    the skill's phase outputs at the same samples. C is the target position coupling of the
    demonstrator's (corrected) trajectory under the nominal skill, on the same 50 Hz grid.
    """
    start, cpu_start = time.perf_counter(), time.process_time()
    # Imported here: the simulation stack is heavy and only workers need it.
    env = load_scenario(data=spec.scenario_yaml)
    skill = translated_skill(load_skill(spec.skill_dir), plate_offset_B(env, spec.path_offset))
    # The demonstrator's path is timed over the skill's tau, so it always runs all of it;
    # `duration` shortens the nominal run and the episode.
    duration = float(skill.dmp.tau if spec.duration is None else min(spec.duration, skill.dmp.tau))

    log, nominal_metrics = simulate_polishing(env, skill, feedback=None, duration=duration, progress=False)
    demo = run_demonstration(env, duration=float(skill.dmp.tau), progress=False)
    t = np.asarray(log["t"], dtype=float)
    n = min(t.shape[0], demo.t.shape[0])
    t = t[:n]
    if not np.allclose(demo.t[:n], t, atol=1e-6):
        raise RuntimeError("the nominal run and the demonstration are not on the same 50 Hz grid")
    phase = np.asarray(log["phase"], dtype=float)[:n]
    smoothing = env.skill.target_coupling_smoothing or None
    C, reference = corrected_target(skill, spec.skill_dir, demo.t, demo.p, smoothing)
    C = C[:n]
    extra = spec.sidecar_extra()
    extra["target_reference"] = reference
    extra["nominal_run"] = _deterministic(nominal_metrics)
    extra["demonstrator"] = _deterministic(demo.metrics)
    episode = ds.TrainingEpisode(
        t=t,
        dF=np.asarray(log["dF"], dtype=float)[:n],
        s=phase[:, 0],
        u=phase[:, 1],
        C=C,
        seed=spec.seed,
        dataset=spec.dataset,
        perturbation=spec.perturbation,
        scenario=spec.scenario_yaml,
        skill=spec.skill_reference,
        extra=extra,
    )
    record = to_record(
        demo,
        env,
        seed=spec.seed,
        dataset=spec.dataset,
        index=spec.index,
        nominal=spec.nominal,
        role="corrected demonstration",
    )
    return EpisodeResult(
        episode=episode, demonstration=record, wall_s=time.perf_counter() - start, cpu_s=time.process_time() - cpu_start
    )


def _deterministic(metrics: dict) -> dict:
    """The physical metrics only (force errors, contact loss, sample counts): no wall-clock
    or CPU times, so the same seed gives the same sidecar bytes on any machine."""
    keep = {"contact_lost_s", "samples", "sim_s", "time_step", "resolution_hint"}
    return {k: v for k, v in to_jsonable(metrics).items() if k.startswith("force_") or k in keep}


def write_result(spec: EpisodeSpec, result: EpisodeResult) -> Path:
    """Writes the demonstration first and the episode last: the episode's sidecar, written
    after everything else, marks the episode finished."""
    if result.demonstration is not None:
        ds.save_demonstration(spec.demonstration_path, result.demonstration)
    return ds.save_episode(spec.episode_path, result.episode)


def collect_episode(spec: EpisodeSpec) -> Path:
    """compute_episode + write_result: one episode by hand."""
    return write_result(spec, compute_episode(spec))


def check_finished(spec: EpisodeSpec) -> bool:
    """True if the episode is already written by a run of the same collection.

    Raises InputError if the file there belongs to a different collection (other seed,
    dataset or environment): resuming must never mix two collections in one directory.
    """
    path = spec.episode_path
    if not ds.is_complete(path):
        return False
    side = ds.sidecar_path(path)
    try:
        meta = json.loads(side.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise InputError(
            side, f"unreadable sidecar of a finished episode ({err}); delete the pair to redo it"
        ) from None
    # Everything that determines the episode's numbers: a re-run with other options
    # (seed, dataset, --set, --skill, --duration) must not be mixed with these files.
    mine = {
        "seed": spec.seed,
        "dataset": spec.dataset,
        "perturbation": spec.perturbation,
        "path_offset": [float(v) for v in spec.path_offset],
        "duration": spec.duration,
        "skill": spec.skill_reference,
        "scenario": spec.scenario_yaml,
    }
    theirs = {k: meta.get(k) for k in mine}
    # An absolute path (episodes written before the skill was recorded relative) names the
    # same skill if it resolves to it.
    same_skill = Path(spec.out_dir, str(theirs["skill"])).resolve() == Path(spec.skill_dir).resolve()
    if theirs["skill"] is not None and same_skill:
        theirs["skill"] = mine["skill"]
    if theirs != json.loads(json.dumps(mine)):
        diff = [k for k in mine if theirs[k] != json.loads(json.dumps(mine[k]))]
        raise InputError(
            side,
            f"belongs to a different collection (other {', '.join(diff)}); "
            "use another --out directory or the same options as before",
        )
    return True


# ---------------------------------------------------------------------------------------
# Running a collection


@dataclass
class CollectSummary:
    requested: int = 0
    skipped: int = 0  # finished by an earlier run
    written: int = 0
    failures: list[dict] = field(default_factory=list)  # {"index", "seed", "error", "traceback"}
    elapsed_s: float = 0.0
    episode_wall_s: list[float] = field(default_factory=list)
    episode_cpu_s: list[float] = field(default_factory=list)
    interrupted: bool = False
    backend: str = ""

    @property
    def episodes_per_min(self) -> float:
        return 60.0 * self.written / self.elapsed_s if self.elapsed_s > 0 else 0.0

    @property
    def missing(self) -> int:
        return self.requested - self.skipped - self.written

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["episodes_per_min"] = self.episodes_per_min
        d["mean_episode_wall_s"] = float(np.mean(self.episode_wall_s)) if self.episode_wall_s else None
        d["mean_episode_cpu_s"] = float(np.mean(self.episode_cpu_s)) if self.episode_cpu_s else None
        return d

    def text(self) -> str:
        lines = [
            f"{self.written} written, {self.skipped} already there, {len(self.failures)} failed"
            f" of {self.requested} episodes in {self.elapsed_s:.1f} s"
            f" ({self.episodes_per_min:.2f} episodes/min, {self.backend})"
        ]
        if self.episode_wall_s:
            lines.append(
                f"per episode: {np.mean(self.episode_wall_s):.1f} s wall, "
                f"{np.mean(self.episode_cpu_s):.1f} s CPU in the worker"
            )
        for f in self.failures:
            lines.append(f"FAILED episode {f['index']} (seed {f['seed']}): {f['error']}")
        if self.interrupted:
            lines.append("interrupted: re-run the same command to finish the remaining episodes")
        elif self.failures:
            lines.append("re-run the same command to retry the failed episodes")
        return "\n".join(lines)


def run_collection(
    specs: Sequence[EpisodeSpec],
    *,
    compute: Callable[[EpisodeSpec], EpisodeResult] = compute_episode,
    workers: int = 1,
    scheduler=None,
    progress: bool = True,
    summary_path: str | os.PathLike | None = None,
    report: Callable[[str], None] | None = None,
) -> CollectSummary:
    """Runs `compute` for every unfinished spec on the chosen back end; writes each result
    as it arrives; returns (and writes to `summary_path`) the summary.

    `compute` must be picklable (a module-level function). A failed episode is recorded
    with its seed and traceback; the others continue. KeyboardInterrupt cancels what has
    not started, keeps everything written, writes the summary and re-raises. `report`, if
    given, receives the summary's text at the end (also after an interrupt).
    """
    backend = Backend(workers=workers, scheduler=scheduler)
    summary = CollectSummary(requested=len(specs), backend=backend.describe())
    tasks = []
    for spec in specs:
        finished = check_finished(spec)
        summary.skipped += finished
        tasks.append(Task(str(spec.episode_path), compute, spec, finished=finished))
    for out_dir in {Path(t.arg.out_dir) for t in tasks if not t.finished}:
        _remove_stale_temporaries(out_dir)

    def write(task: Task, result) -> None:
        if not isinstance(result, EpisodeResult):
            raise TypeError(f"episode function returned {type(result).__name__}, not EpisodeResult")
        write_result(task.arg, result)
        summary.written += 1
        summary.episode_wall_s.append(float(result.wall_s))
        summary.episode_cpu_s.append(float(result.cpu_s))

    def record_failure(task: Task, err: BaseException) -> None:
        spec = task.arg
        summary.failures.append(
            {
                "index": spec.index,
                "seed": spec.seed,
                "error": f"{type(err).__name__}: {err}",
                "traceback": "".join(traceback.format_exception(err)),
            }
        )
        tqdm.write(f"episode {spec.index} (seed {spec.seed}) failed: {type(err).__name__}: {err}", file=sys.stderr)

    start = time.perf_counter()
    try:
        run_tasks(
            tasks,
            backend.capped(len(tasks) - summary.skipped),
            desc="collect",
            unit="episode",
            on_result=write,
            on_failure=record_failure,
            progress=progress,
        )
    except KeyboardInterrupt:
        summary.interrupted = True
        raise
    finally:
        summary.elapsed_s = time.perf_counter() - start
        if summary_path is not None:
            write_json(summary_path, summary.as_dict())
        if report is not None:
            report(summary.text())
    return summary


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Half-written files a killed run left behind (atomic_path's hidden temporaries).
    One collection writes to a directory at a time."""
    for sub in (out_dir, out_dir / DEMONSTRATIONS_SUBDIR):
        if sub.is_dir():
            for tmp in list(sub.glob(".episode_*.tmp.*")) + list(sub.glob(".demo_*.tmp.*")):
                with contextlib.suppress(OSError):
                    tmp.unlink()


def write_collection_info(
    path: str | os.PathLike,
    config: ds.DatasetConfig,
    scenario: Scenario,
    skill_dir: str | os.PathLike,
    argv: Sequence[str] | None = None,
) -> None:
    """collection.json: how the directory's episodes were made (config, base scenario, skill)."""
    write_json(
        path,
        {
            "format": "drake_polish.collection",
            "version": 1,
            "config": to_jsonable(config),
            "scenario": scenario_to_yaml(scenario),
            "skill": os.path.relpath(skill_dir, Path(path).parent),
            "command": list(argv) if argv is not None else None,
        },
    )
