"""Which contact dynamics make recurrence pay off? The study over the realistic station's effects.

Each sweep point is a scenario: the ideal station (models/scenarios/nominal.yaml), or the
realistic one (models/scenarios/realistic.yaml) with some of its effects switched off. At each
point the whole reproduction runs (`reproduce`: demonstration, datasets, PMNN / PMDRNN / linear
trained at the paper's settings, the five controllers on the held-out environments), then the
learned models are retrained with more training seeds (`run_ablation`; seed 0 is the run's
own, copied) and run on the same environments. OUT/<point>/ is an ordinary run directory with
its report; OUT/sweep.json, sweep.md and sweep.png hold the table and the figure (force RMSE per
controller against the sweep point; the learned models' mean over seeds with their range as
error bars; none and force PI, which nothing trains, from the run).

Re-running resumes every point where it stopped (reproduce and run_ablation keep what is done).
The effects' values are realistic.yaml's, chosen before any study ran on them; a point only
switches effects off, never retunes one.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.fileio import read_json, write_json, write_text
from drake_polish.scenario import packaged_scenario_url
from drake_polish.study.ablation import run_ablation
from drake_polish.study.layout import ARCHS, CONTROLLERS, ReproduceConfig, RunLayout, load_config
from drake_polish.study.report_figures import pyplot, save_figure
from drake_polish.study.reproduce import _print, reproduce

_NO_SENSING = (
    "sensor: {noise_std: [0, 0, 0, 0, 0, 0], resolution: [0, 0, 0, 0, 0, 0], filter_order: 0}\n"
    "controller: {command_delay_cycles: 0}"
)


@dataclass(frozen=True)
class SweepPoint:
    """A scenario file and YAML overrides over it (applied in order), and what it models."""

    scenario: str  # a file of the package's models/scenarios/
    overrides: tuple = ()
    effects: str = ""


SWEEP_POINTS = {
    "ideal": SweepPoint("nominal.yaml", (), "quasi-static hydroelastic felt, round wheel, ideal F/T, no latency"),
    "felt": SweepPoint(
        "realistic.yaml",
        ("runout: {enabled: false}", _NO_SENSING),
        "viscoelastic felt only (two relaxation stages, 0.15 s and 10 s)",
    ),
    "sensing": SweepPoint(
        "realistic.yaml",
        ("felt: {enabled: false}",),
        "runout, F/T noise, quantisation and low-pass, 4-5 ms command latency; quasi-static felt",
    ),
    "all": SweepPoint("realistic.yaml", (), "realistic.yaml: every effect"),
    # The slow stage relaxing twice the force (share of F(0+) - F(long) 2/3 at modulus ratio
    # 2.5, against 1/2 at 2.0: 0.5 F(long) -> 1.0 F(long)), felt only.
    "felt_slow2x": SweepPoint(
        "realistic.yaml",
        (
            "runout: {enabled: false}",
            _NO_SENSING,
            "felt: {modulus_ratio: 2.5, relaxation_shares: [0.3333333333333333, 0.6666666666666667]}",
        ),
        "viscoelastic felt only, the slow stage relaxing twice the force",
    ),
    # A data-pipeline variant, not an effect: the runout's 33 Hz vibration of the arm (~11 um)
    # aliases to 16.7 Hz in the 50 Hz pose record, and the target coupling, tau^2 times its
    # second derivative, is then dominated by it (RMS 5-9 against 0.1-0.8 on the ideal
    # station). The cubic Savitzky-Golay half window (skill.target_coupling_smoothing) is
    # the one whose targets came closest to the ideal station's in the same environments
    # (0.5 s: 0.03-0.07 RMS apart, against 0.04-1.0 at 0.1-0.3 s; dataset-1 episodes 2 and 5 of
    # the quick run), chosen before any model was trained on it.
    "all_smoothed": SweepPoint(
        "realistic.yaml",
        ("skill: {target_coupling_smoothing: 0.5}",),
        "realistic.yaml, targets from the pose smoothed over 0.5 s (Savitzky-Golay)",
    ),
}
DEFAULT_POINTS = ("ideal", "felt", "sensing", "all")
LEARNED = ARCHS  # the models trained per seed


@dataclass
class SweepConfig:
    points: list = field(default_factory=lambda: list(DEFAULT_POINTS))
    seeds: list = field(default_factory=lambda: [0, 1, 2])
    quick: bool = True  # the quick run's sizes at every point (else the full run's)
    workers: int = 2
    scheduler: str | None = None  # a Dask scheduler's address: every point's tasks run there
    config_set: list = field(default_factory=list)  # ReproduceConfig YAML over the sizes (tests)


def point_config(point: SweepPoint, config: SweepConfig) -> ReproduceConfig:
    c = ReproduceConfig.quick_settings() if config.quick else ReproduceConfig.full_settings()
    for data in config.config_set:
        c = load_config(data=data, defaults=c)
    c.scenario = packaged_scenario_url(point.scenario)
    # the point's overrides, then config_set's own (e.g. a test's shorter approach)
    c.scenario_overrides = list(point.overrides) + list(c.scenario_overrides)
    c.workers = config.workers
    return c


def validate_sweep(config: SweepConfig) -> None:
    """An InputError naming the option for an unknown point, a negative training seed (a
    generator's seed) or no worker."""
    unknown = [p for p in config.points if p not in SWEEP_POINTS]
    if unknown:
        raise InputError("--points", f"unknown sweep point(s) {unknown}; known: {sorted(SWEEP_POINTS)}")
    if any(seed < 0 for seed in config.seeds):
        raise InputError("--seeds", f"training seeds must be >= 0 (got {' '.join(map(str, config.seeds))})")
    if config.workers < 1:
        raise InputError("--workers", f"must be >= 1 (got {config.workers})")


def run_sweep(config: SweepConfig, out, log=_print) -> dict:
    """Every point's reproduction and seeds, then OUT/sweep.{json,md,png}; returns the table."""
    out = Path(out)
    validate_sweep(config)
    for name in config.points:
        point = SWEEP_POINTS[name]
        run = out / name
        log(f"[sweep] {name}: {point.effects}")
        reproduce(point_config(point, config), run, log=log, scheduler=config.scheduler)
        seeds_dir = run / "ablation" / "seeds"
        if 0 in config.seeds:
            copy_run_models(run, seeds_dir / "seed_0")
        run_ablation(
            run,
            seeds_dir,
            archs=LEARNED,
            seeds=config.seeds,
            workers=config.workers,
            log=log,
            scheduler=config.scheduler,
        )
    table = sweep_table(out, config.points)
    write_json(out / "sweep.json", table)
    write_text(out / "sweep.md", sweep_markdown(table))
    sweep_figure(table, out / "sweep.png")
    return table


def copy_run_models(run: Path, seed_dir: Path) -> None:
    """The run's own models (training seed 0) and their evaluations as the ablation's seed 0,
    which would retrain them bit for bit."""
    layout = RunLayout(run)
    dataset = layout.closed_loop_dataset()
    envs = sorted(p.parent.name for p in run.glob("eval/*/scenario.yaml"))
    for arch in LEARNED:
        for src, dst in (
            (layout.model(dataset, arch), seed_dir / f"{arch}.pt"),
            (layout.history(dataset, arch), seed_dir / f"{arch}_history.json"),
        ):
            if not dst.is_file():
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst)
        for env in envs:
            src, dst = layout.eval_dir(env, arch), seed_dir / "eval" / env / arch
            if not (dst / "metrics.json").is_file():
                shutil.copytree(src, dst, dirs_exist_ok=True)


def sweep_table(out: Path, points) -> dict:
    """{point: {"effects", "scenario", "overrides", controller: {"mean", "min", "max", "n_seeds"}}}:
    the mean force RMSE over the held-out environments [N]; learned controllers over seeds."""
    table = {}
    for name in points:
        run = out / name
        layout = RunLayout(run)
        envs = sorted(p.parent.name for p in run.glob("eval/*/scenario.yaml"))
        row = {
            "effects": SWEEP_POINTS[name].effects,
            "scenario": SWEEP_POINTS[name].scenario,
            "overrides": list(SWEEP_POINTS[name].overrides),
        }
        for controller in CONTROLLERS:
            if controller in LEARNED:
                ablation = read_json(run / "ablation" / "seeds" / "ablation.json")["summary"][controller]
                spread = ablation["force_rmse_n"]
                row[controller] = {**spread, "n_seeds": len(ablation["seeds"])}
            else:
                rmse = float(np.mean([read_json(layout.eval_metrics(e, controller))["force_rmse_n"] for e in envs]))
                row[controller] = {"mean": rmse, "min": rmse, "max": rmse, "n_seeds": 1}
        table[name] = row
    return table


def sweep_markdown(table: dict) -> str:
    L = [
        "# Which dynamics make recurrence pay off?\n",
        "Force RMSE [N], mean over the held-out environments; PMNN, PMDRNN and linear as mean "
        "[min, max] over training seeds, none and force PI from the run.\n",
        "| point | effects | " + " | ".join(CONTROLLERS) + " |",
        "|---|---|" + "---|" * len(CONTROLLERS),
    ]
    for name, row in table.items():
        cells = []
        for c in CONTROLLERS:
            v = row[c]
            cells.append(
                f"{v['mean']:.2f}" if v["n_seeds"] == 1 else f"{v['mean']:.2f} [{v['min']:.2f}, {v['max']:.2f}]"
            )
        L.append(f"| {name} | {row['effects']} | " + " | ".join(cells) + " |")
    return "\n".join(L) + "\n"


def sweep_figure(table: dict, path: Path) -> None:
    plt = pyplot()
    names = list(table)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(7.5, 4.0))
    width = 0.8 / len(CONTROLLERS)
    for i, c in enumerate(CONTROLLERS):
        mean = np.array([table[n][c]["mean"] for n in names])
        err = np.array([[mean[j] - table[n][c]["min"], table[n][c]["max"] - mean[j]] for j, n in enumerate(names)]).T
        ax.bar(x + (i - (len(CONTROLLERS) - 1) / 2) * width, mean, width, yerr=err, capsize=3, label=c)
    ax.set_xticks(x, names)
    ax.set_ylabel("force RMSE [N]")
    ax.set_title("Closed-loop force RMSE per sweep point (error bars: training seeds)")
    ax.legend(ncol=len(CONTROLLERS), fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
