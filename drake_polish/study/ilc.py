"""ILC trials of the coupling in one environment, in the Drake loop (feedback/ilc.py holds the
learning law and its stability argument).

Trial 0 is the nominal skill (no coupling); trial j replays C_j(s), learnt from trial j-1's
normal-force error, through FeedbackCoupling's slot (PhaseCoupling), and with
IlcConfig.residual also the force residual R_j(s) in the controller's feed-forward
(ForceResidual). Each trial writes OUT/trial_JJ.npz (t, s, C applied, R applied, F_n,
F_n_expected, n_B) and OUT/trial_JJ.json (its metrics), atomically: a stopped run resumes
from its last finished trial. OUT/ilc.json holds the learning curve (force RMSE, whole pass
and first half, per trial), the settings and the scenario. A per-environment result: the
ceiling of the DMP + coupling (+ residual) structure in that environment, not a controller
that generalises.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_polish.dmp import load_skill
from drake_polish.errors import InputError
from drake_polish.feedback.ilc import (
    IlcConfig,
    PhaseCoupling,
    PhaseProfile,
    effective_stiffness,
    feedforward_share,
    force_error,
    ilc_update,
    residual_update,
)
from drake_polish.fileio import read_json, to_jsonable, write_json, write_npz, write_text
from drake_polish.scenario import load_scenario, scenario_to_yaml
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.study.layout import RunLayout
from drake_polish.study.report_figures import pyplot, save_figure
from drake_polish.study.tasks import Backend, Task, run_tasks

TRIAL_KEYS = ("t", "s", "C", "R", "F_n", "F_n_expected", "n_B")
CURVE_KEYS = ("force_rmse_n", "force_rmse_first_half_n", "force_rmse_second_half_n", "force_mean_error_n")


def trial_paths(out: Path, j: int) -> tuple[Path, Path]:
    return out / f"trial_{j:02d}.npz", out / f"trial_{j:02d}.json"


def impedance_along(scenario, n_B) -> float:
    """N/m: the impedance's translational stiffness along n (diagonal in base); along a
    curved part's normals (n, 3), its mean over the samples."""
    K = np.asarray(scenario.controller.translational_stiffness, dtype=float)
    n = np.atleast_2d(np.asarray(n_B, dtype=float))
    return float(np.mean(np.sum(K * n * n, axis=-1)))


def run_ilc(scenario, skill, config: IlcConfig, out, duration: float | None = None, log=None) -> dict:
    """config.iterations + 1 trials of `skill` in `scenario` into OUT (resumed where they
    stopped; a directory of other settings is refused); returns OUT/ilc.json's dict."""
    config.validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    identity = {"config": to_jsonable(config), "scenario": scenario_to_yaml(scenario), "duration": duration}
    _check_same_run(out, identity)
    write_json(out / "ilc_run.json", identity)
    curve, C_next, R_next = [], None, None
    for j in range(int(config.iterations) + 1):
        npz, meta = trial_paths(out, j)
        if npz.is_file() and meta.is_file():
            with np.load(npz) as d:
                trial = {k: d[k] for k in TRIAL_KEYS if k in d.files}
            trial.setdefault("R", np.zeros_like(trial["C"]))  # trials written before the residual
            metrics = read_json(meta)
        else:
            feedback = None if C_next is None else PhaseCoupling(*C_next)
            residual = None if R_next is None else PhaseProfile(*R_next)
            run_log, metrics = simulate_polishing(
                scenario, skill, feedback=feedback, duration=duration, progress=False, residual=residual
            )
            s = run_log["phase"][:, 0]  # [s, u]
            trial = {
                "t": run_log["t"],
                "s": s,
                "C": run_log["coupling"],
                "R": np.zeros((s.size, 3)) if residual is None else residual.at(s),
                "F_n": run_log["F_n"],
                "F_n_expected": run_log["F_n_expected"],
                "n_B": run_log["n_B"],
            }
            write_npz(npz, trial)
            write_json(meta, {k: metrics.get(k) for k in CURVE_KEYS + ("watchdog_tripped", "wall_s")})
        curve.append({"trial": j, **{k: metrics.get(k) for k in CURVE_KEYS}})
        if log is not None:
            log(f"[ilc] trial {j}: force RMSE {metrics['force_rmse_n']:.3f} N")
        K_n = impedance_along(scenario, trial["n_B"])
        e = force_error(trial["F_n"], trial["F_n_expected"])
        k_eff = effective_stiffness(K_n, config.contact_stiffness)
        C_next = (trial["s"], ilc_update(skill.dmp, trial["t"], trial["C"], e, trial["n_B"], k_eff, config))
        if config.residual:
            share = feedforward_share(K_n, config.contact_stiffness)
            R_next = (trial["s"], residual_update(trial["t"], trial["R"], e, trial["n_B"], share, config))
    result = {**identity, "curve": curve}
    write_json(out / "ilc.json", result)
    return result


def _check_same_run(out: Path, identity: dict) -> None:
    path = out / "ilc_run.json"
    if not path.is_file():
        return
    stored = read_json(path)
    stored.get("config", {}).setdefault("residual", False)  # written before the residual existed
    if stored != to_jsonable(identity):
        raise InputError(path, "this directory holds ILC trials of other settings; use another --out")


# ---------------------------------------------------------------------------------------
# The ceiling on a reproduction's held-out environments


@dataclass(frozen=True)
class IlcJob:
    """One environment's trials: picklable, paths absolute (a worker's cwd is not ours)."""

    env_id: str
    scenario: str
    skill: str
    config: IlcConfig
    out: str
    duration: float | None = None


def ilc_environment(job: IlcJob) -> dict:
    """run_ilc for one job (a task of the study's runner)."""
    return run_ilc(load_scenario(job.scenario), load_skill(job.skill), job.config, job.out, job.duration)


def run_ilc_ceiling(run, out, config: IlcConfig, backend: Backend, duration=None, log=print) -> dict:
    """ILC on every held-out environment of the reproduction RUN (RUN/eval/<env>/scenario.yaml,
    RUN/skill), one task per environment on `backend`: OUT/<env>/ (run_ilc's files) and
    OUT/ilc_ceiling.{json,md,png}, the learning curves and their mean."""
    run, out = Path(run), Path(out)
    envs = RunLayout(run).held_out_scenarios()
    config.validate()
    jobs = [
        IlcJob(
            env_id=e.parent.name,
            scenario=str(e),
            skill=str((run / "skill").resolve()),
            config=config,
            out=str((out / e.parent.name).resolve()),
            duration=duration,
        )
        for e in envs
    ]
    curves = {}

    def done(task: Task, result: dict) -> None:
        curves[task.arg.env_id] = result["curve"]
        log(f"[ilc] {task.key}: " + " -> ".join(f"{c['force_rmse_n']:.2f}" for c in result["curve"]) + " N")

    summary = run_tasks(
        [Task(j.env_id, ilc_environment, j) for j in jobs], backend.capped(len(jobs)), desc="ilc", on_result=done
    )
    if summary.failures:
        key, failure = next(iter(summary.failures.items()))
        raise RuntimeError(f"ILC on {key} failed: {failure['error']}\n{failure['traceback']}")
    table = ceiling_table({k: curves[k] for k in sorted(curves)})
    result = {"run": run.name, "config": to_jsonable(config), "duration": duration, **table}
    write_json(out / "ilc_ceiling.json", result)
    write_text(out / "ilc_ceiling.md", ceiling_markdown(result))
    plot_ceiling(result, out / "ilc_ceiling.png")
    return result


def ceiling_table(curves: dict) -> dict:
    """{"environments": {env: curve}, "mean": [{trial, force_rmse_n, ...}]} (means over the
    environments, trial by trial)."""
    n = min(len(c) for c in curves.values())
    mean = [
        {"trial": j, **{k: float(np.mean([curves[e][j][k] for e in curves])) for k in CURVE_KEYS}} for j in range(n)
    ]
    return {"environments": curves, "mean": mean}


def ceiling_structure(result: dict) -> str:
    """What a ceiling's trials learned: "coupling", or with the residual variant "coupling +
    feed-forward residual"."""
    return "coupling + feed-forward residual" if result["config"].get("residual") else "coupling"


def ceiling_table_lines(result: dict) -> list[str]:
    """The learning curves as a Markdown table: per trial, each environment's force RMSE [N],
    their mean and the mean of the first halves."""
    envs = result["environments"]
    lines = [
        "| trial | " + " | ".join(envs) + " | mean | mean, first half |",
        "|---|" + "---|" * (len(envs) + 2),
    ]
    for j, m in enumerate(result["mean"]):
        cells = [f"{envs[e][j]['force_rmse_n']:.3f}" for e in envs]
        lines.append(
            f"| {j} | " + " | ".join(cells) + f" | {m['force_rmse_n']:.3f} | {m['force_rmse_first_half_n']:.3f} |"
        )
    return lines


def ceiling_markdown(result: dict) -> str:
    lines = [
        f"# ILC ceiling on {result['run']}'s held-out environments",
        "",
        "Force RMSE [N] per trial (trial 0: the nominal skill). Per environment: the ceiling of the",
        f"DMP + {ceiling_structure(result)} structure there, not a controller that generalises.",
        "",
        *ceiling_table_lines(result),
    ]
    return "\n".join(lines) + "\n"


def plot_ceiling(result: dict, path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True)
    for ax, key, title in zip(axes, ("force_rmse_n", "force_rmse_first_half_n"), ("whole pass", "first half")):
        for env, curve in result["environments"].items():
            ax.plot([c["trial"] for c in curve], [c[key] for c in curve], "o-", lw=1, ms=3, alpha=0.6, label=env)
        ax.plot([c["trial"] for c in result["mean"]], [c[key] for c in result["mean"]], "k-", lw=2, label="mean")
        ax.set(xlabel="trial", title=title, yscale="log", xticks=[c["trial"] for c in result["mean"]])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("force RMSE [N]")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, Path(path))
    plt.close(fig)
