"""A reproduction's run directory and its configuration: `ReproduceConfig` (the sizes of a
reproduction), `RunLayout` (where each artefact lives), the held-out environments and the
seeds, shared by the pipeline (reproduce.py), the report (report.py) and the tools run over a
run directory (analysis/, experiments/).

Run directory layout (`RunLayout`; every artefact with the configs that made it):

    runs/NAME/
      reproduce.yaml                 this ReproduceConfig
      scenario.yaml                  the nominal scenario
      timings.json                   wall time of each stage [s]
      skill/                         nominal demonstration + fitted skill (DMP, F_expected)
      nominal/{log.npz, metrics.json, removal.npz}   the nominal skill, no feedback, nominal environment
      dataset1/, dataset2/           episode_NNNN.{npz,json} (drake_polish.data.datasets)
      models/<dataset>/<arch>.pt     checkpoints (+ their JSON metadata), arch in pmnn|pmdrnn|linear
      models/<dataset>/<arch>_history.json   per-epoch training / validation error
      eval/environments.json         held-out environments: id, seed, perturbation; training seeds
      eval/<env_id>/scenario.yaml    the perturbed scenario of that environment
      eval/<env_id>/<controller>/{log.npz, metrics.json}   controller in none|linear|pmnn|pmdrnn|force_pi
      figures/training_curves.png    paper Fig. 6
      figures/force_tracking_<env_id>.png   paper Fig. 7, one per held-out environment
      report.json, report.md
"""

# No `from __future__ import annotations`: yaml_load_typed reads ReproduceConfig's types.

import dataclasses
import json
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load, yaml_load_typed

from drake_polish.data.datasets import DatasetConfig
from drake_polish.errors import InputError
from drake_polish.fileio import read_json, write_json, write_text
from drake_polish.scenario import PerturbationConfig

DATASETS = ("dataset1", "dataset2")


ARCHS = ("pmnn", "pmdrnn", "linear")


CONTROLLERS = ("none", "linear", "pmnn", "pmdrnn", "force_pi")

# Closed-loop training methods (reproduce --closed-loop): each adds a controller
# <arch>_<method> per arch beside the paper's five, whose columns do not change.
# dagger: DAgger labelled by the demonstrator's coupling; dagger_ilc, dagger_pi2: by ILC's / PI2's;
# pi2_gain: the paper's model with its output gains learned in the loop (study/gain_search.py);
# pi2_pi: the same with integral action on its output, gains and rates learned in the loop;
# pi2_io: and gains on its input channels; pi2_fi: the gains with an integrator on the
# normal-force error; pi2_i: that integrator alone (the map zeroed), pi2_fi's control; pi2_np:
# the static normal-force map in the linear map's place (a normal-force PI), its second control.
CLOSED_LOOP_METHODS = (
    "dagger",
    "dagger_ilc",
    "dagger_pi2",
    "pi2_gain",
    "pi2_pi",
    "pi2_io",
    "pi2_fi",
    "pi2_i",
    "pi2_np",
)


def split_controller(controller: str) -> tuple[str, str]:
    """(arch, method) of a closed-loop method's controller <arch>_<method>; (controller, "")
    for the paper's five."""
    arch, _, method = controller.partition("_")
    return (arch, method) if arch in ARCHS and method in CLOSED_LOOP_METHODS else (controller, "")


def run_controllers(closed_loop=()) -> tuple:
    """The paper's five controllers, then <arch>_<method> for each closed-loop method."""
    return CONTROLLERS + tuple(f"{a}_{m}" for m in closed_loop for a in ARCHS)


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
    # closed-loop training methods run after the evaluation (CLOSED_LOOP_METHODS; none by default)
    closed_loop: typing.List[str] = field(default_factory=list)
    closed_loop_iterations: int = 3  # each method's iterations after the paper's model
    # PI2 samples an iteration of each gain search (pi2_*); None: twice its dimension (6, 12, ...)
    closed_loop_samples: typing.Optional[int] = None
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
    check(c.closed_loop_iterations >= 1, "closed_loop_iterations", "must be >= 1")
    check(c.closed_loop_samples is None or c.closed_loop_samples >= 2, "closed_loop_samples", "must be >= 2 or null")
    bad = [x for x in c.closed_loop if x not in CLOSED_LOOP_METHODS]
    check(not bad, "closed_loop", f"unknown method(s) {', '.join(bad)} (known: {', '.join(CLOSED_LOOP_METHODS)})")
    check(c.duration is None or c.duration > 0, "duration", "must be > 0 or null")
    check(c.workers >= 1, "workers", "must be >= 1")


def load_config(filename=None, data=None, defaults=None) -> ReproduceConfig:
    """A ReproduceConfig from a YAML file and/or string (as load_scenario does)."""
    result = defaults if defaults is not None else ReproduceConfig()
    for source, text in (
        (filename, Path(filename).read_text() if filename and Path(filename).is_file() else None),
        ("--set", data),
    ):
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
    write_text(filename, yaml_dump_typed(config))


class RunLayout:
    """Where each artefact of a reproduction lives (see the module docstring)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    config = property(lambda self: self.root / "reproduce.yaml")
    scenario = property(lambda self: self.root / "scenario.yaml")
    timings = property(lambda self: self.root / "timings.json")
    skill = property(lambda self: self.root / "skill")
    # The nominal skill without feedback in the nominal environment: the reference removal.
    nominal = property(lambda self: self.root / "nominal")
    environments = property(lambda self: self.root / "eval" / "environments.json")
    report_json = property(lambda self: self.root / "report.json")
    report_md = property(lambda self: self.root / "report.md")

    def dataset(self, dataset: str) -> Path:
        return self.root / dataset

    def model(self, dataset: str, arch: str) -> Path:
        return self.root / "models" / dataset / f"{arch}.pt"

    def history(self, dataset: str, arch: str) -> Path:
        return self.root / "models" / dataset / f"{arch}_history.json"

    def diverged(self, dataset: str, arch: str) -> Path:
        """The record of a training whose loss became non-finite (study/jobs.py train_one)."""
        return self.root / "models" / dataset / f"{arch}_diverged.json"

    def env_dir(self, env_id: str) -> Path:
        return self.root / "eval" / env_id

    def env_scenario(self, env_id: str) -> Path:
        return self.env_dir(env_id) / "scenario.yaml"

    def held_out_scenarios(self) -> list[Path]:
        """Every held-out environment's eval/<env>/scenario.yaml, absolute (a worker's cwd is
        not the driver's), sorted by environment; InputError when the run has none yet."""
        envs = sorted(p.resolve() for p in self.root.glob("eval/*/scenario.yaml"))
        if not envs:
            raise InputError(
                self.root,
                "no held-out environments (eval/<env>/scenario.yaml): "
                "run `drake-polish reproduce` first (`--until collect` is enough)",
            )
        return envs

    def eval_dir(self, env_id: str, controller: str) -> Path:
        return self.env_dir(env_id) / controller

    def eval_log(self, env_id: str, controller: str) -> Path:
        return self.eval_dir(env_id, controller) / "log.npz"

    def eval_metrics(self, env_id: str, controller: str) -> Path:
        return self.eval_dir(env_id, controller) / "metrics.json"

    def closed_loop_dir(self, method: str) -> Path:
        """A closed-loop method's own study (its models, rollouts and curves), or the ILC
        ceiling's ("ilc_ceiling")."""
        return self.root / "closed_loop" / method

    def controllers(self) -> tuple:
        """The run's controllers: the paper's five and those of its closed-loop methods."""
        return run_controllers(self.read_config().get("closed_loop") or ())

    def figure(self, name: str) -> Path:
        return self.root / "figures" / f"{name}.png"

    def nominal_runs(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """{env_id: (dF (T, 6), phase (T, 2) [s, u])} of the held-out environments' runs without
        feedback (controller "none", eval/<env>/none/log.npz); InputError when there are none
        or a log lacks either record."""
        logs = sorted(self.root.glob("eval/*/none/log.npz"))
        if not logs:
            raise InputError(
                self.root,
                "no nominal runs of held-out environments (eval/<env>/none/log.npz): "
                "run `drake-polish reproduce` first",
            )
        runs = {}
        for path in logs:
            with np.load(path) as log:
                if "dF" not in log or "phase" not in log:
                    raise InputError(path, "has no dF or phase record")
                runs[path.parent.parent.name] = (
                    np.asarray(log["dF"], dtype=float),
                    np.asarray(log["phase"], dtype=float),
                )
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
        return yaml_load(filename=str(self.config))

    def read_timings(self) -> dict:
        if not self.timings.is_file():
            return {}
        return json.loads(self.timings.read_text())

    def record_timing(self, stage: str, seconds: float) -> None:
        t = self.read_timings()
        t[stage] = round(float(seconds), 3)
        write_json(self.timings, t)


def dataset_config(config: ReproduceConfig, dataset: str):
    """The collection settings of `dataset` (drake_polish.data.datasets.DatasetConfig).

    Seeds: dataset 1 uses seed + [0, n1), dataset 2 seed + 100000 + [0, n2); both stay below
    held_out_seed (checked), so no held-out environment is a training environment.
    """
    number = DATASETS.index(dataset) + 1
    base = int(config.seed) + (number - 1) * 100_000
    dc = DatasetConfig(
        dataset=number,
        episodes=config.episodes(dataset),
        seed=base,
        nominal_episodes=min(DatasetConfig().nominal_episodes, config.episodes(dataset) // 4),
        duration=config.duration,
    )
    if dc.episode_seed(dc.episodes - 1) >= config.held_out_seed:
        raise InputError(
            "reproduce config",
            f"{dataset}'s seeds reach held_out_seed {config.held_out_seed}; raise it",
            key="held_out_seed",
        )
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
    dc = DatasetConfig(dataset=2, episodes=config.held_out_environments, nominal_episodes=0, seed=config.held_out_seed)
    used = {s for seeds in training_seeds(config).values() for s in seeds}
    envs = []
    for k in range(config.held_out_environments):
        seed = dc.episode_seed(k)
        assert seed not in used, "held-out seed collides with a training seed"
        perturbation, _ = dc.sample(k)
        envs.append({"id": f"env_{k:02d}", "seed": seed, "perturbation": dataclasses.asdict(perturbation)})
    return envs


def env_scenario(scenario, env: dict):
    return dataclasses.replace(
        scenario, random_seed=int(env["seed"]), perturbation=PerturbationConfig(**env["perturbation"])
    )
