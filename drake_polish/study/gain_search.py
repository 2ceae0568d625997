"""The loop gain of the feedback models, learned in closed loop on a run's training
environments (feedback/gain_search.py holds the parameterisation, the update and the why);
with --integral also the rates of integral action on their output (the method pi2_pi), with
--force-integral instead the rate of an integrator on the normal-force error (pi2_fi).

    drake-polish gain-search --run RUN --out DIR [--iterations 3] [--samples 6] [--integral]
                             [--input-gains | --force-integral]

RUN is a reproduction's (or a scaling study's) directory: its skill, the first --episodes of
one dataset and its held-out environments. The environments are split into training and
validation by the paper's rule (whole episodes, the training seed); --rollout-environments K
rolls out in the first K of each only (the paper's model still trains on all). Per arch:

    the paper's model   trained on the training environments' open-loop pairs (the same job
                        as DAgger's iteration 0), gain 1, rate 0 (theta_0 = 0)
    iteration j         `samples` thetas (log gains [, rates]) drawn around theta_j, each rolled out in every
                        training environment; their mean squared force errors update
                        theta_j -> theta_{j+1} (PI2-CMA); each theta_j (j = 0..I) is rolled
                        out in the validation environments

The kept theta (`<arch>_<method>`: pi2_gain, pi2_pi, pi2_io, pi2_fi, pi2_i, pi2_np) is the one lowest on validation (theta_0, the paper's
model, among them); only then are the held-out environments touched: every theta_j once
(the learning curve). Layout of OUT:

    gain_search_run.json                            the settings (a re-run must match, but for
                                                    more --iterations, which extend the study)
    <arch>/paper/model.pt, history.json             the paper's model
    <arch>/iter_JJ/sample_KK/rollouts/episode_NNNN.{npz,json}   a sample on a training env
    <arch>/iter_JJ/mean/rollouts/episode_NNNN.{npz,json}        theta_j on a validation env
    <arch>/iter_JJ/mean/model.pt                    theta_j's checkpoint (written before the held-out passes)
    <arch>_<method>.pt                              the kept one
    eval/<env>/<arch>/iter_JJ/{log.npz,metrics.json}  the held-out curve
    gain_search.json, gain_search.md, gain_search.png

Every pass is a task of the study's runner (study/tasks.py), in parallel across archs,
samples and environments, on the local pool or a Dask scheduler; a finished pass is never
recomputed (the driver re-derives every theta_j from the passes' files), so a stopped run
resumes and gives the serial run's result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_polish.dmp import load_skill
from drake_polish.errors import InputError
from drake_polish.feedback.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint
from drake_polish.feedback.dagger import rollout_finished
from drake_polish.feedback.gain_search import (
    LABELS,
    LAWS,
    GainSearchConfig,
    clip_log_gains,
    loop_model,
    normal_force_map,
    search_cost,
)
from drake_polish.feedback.ilc import IlcConfig, effective_stiffness
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.pi2 import draw_samples, pi2_cma_update
from drake_polish.feedback.training import split_episodes
from drake_polish.fileio import read_json, write_json, write_text
from drake_polish.sim.physics import surface_normal_of
from drake_polish.sim.station import perturbed_surface_pose
from drake_polish.study.dagger import (
    TrainIterationJob,
    check_study_selection,
    copy_if_changed,
    dagger_figure,
    open_study,
    publish_controllers,
    rollout_model,
    run_study_tasks,
    study_markdown,
    study_table,
    train_iteration,
)
from drake_polish.study.ilc import impedance_along
from drake_polish.study.jobs import EvalJob, evaluate_one, paper_training_config
from drake_polish.study.layout import ARCHS, RunLayout
from drake_polish.study.tasks import Backend, Task


@dataclass
class GainStudyConfig:
    search: GainSearchConfig = field(default_factory=GainSearchConfig)
    archs: list = field(default_factory=lambda: list(ARCHS))
    dataset: str = "dataset1"
    episodes: int = 0  # the dataset's first N episodes (0: all)
    seed: int = 0  # the training seed (split and initialisation), as the paper's training
    epochs: int = 0  # the paper's model's training (0: the run's own, reproduce.yaml)
    # The passes' environments: the first K of the training and of the validation environments
    # (0: all). The paper's model still trains on all of them; so a study on many episodes
    # (the data-scaling study's closed-loop column) costs the same rollouts at every size.
    rollout_environments: int = 0

    def validate(self, source="gain search config") -> None:
        def check(ok, key, problem):
            if not ok:
                raise InputError(source, problem, key=key)

        check_study_selection(self, check)
        check(int(self.rollout_environments) >= 0, "rollout_environments", "must be >= 0 (0: all)")
        check(
            not self.search.static_map or list(self.archs) == ["linear"],
            "archs",
            f"the static map takes the linear map's place: linear only (got {self.archs})",
        )
        self.search.validate(source)


@dataclass(frozen=True)
class GainRolloutJob:
    episode: str  # the open-loop episode whose environment the pass runs in
    model: str  # the paper's model (a checkpoint)
    method: str  # the gain search's method (METHODS): how theta is read (ThetaLayout)
    theta: tuple  # the method's searched parameters
    period_s: float  # the coupling's update period (the integral's dt)
    out: str  # the rollout's .npz
    force_map: tuple = ()  # the normal-force integral's map (3 rows of 6, normal_force_map); () for the others


def gain_rollout_one(job: GainRolloutJob) -> float:
    """The paper's model with theta's output gains (and integral action), in closed loop in
    the episode's environment; returns the pass's force RMSE [N]."""
    force_map = np.asarray(job.force_map, dtype=float) if job.force_map else None
    settings = GainSearchConfig.for_method(job.method)
    torch_model = loop_model(load_checkpoint(job.model), np.asarray(job.theta), settings, job.period_s, force_map)
    model = numpy_from_torch(torch_model)
    return rollout_model(job.episode, model, job.out)


def study_force_map(scenario, skill) -> np.ndarray:
    """pi2_fi's integrand map on this station: normal_force_map along the workpiece's nominal
    normal, with the DMP's gains and ILC's k_eff (the impedance along the normal in series with
    the felt's tangent stiffness, IlcConfig.contact_stiffness)."""
    n = surface_normal_of(perturbed_surface_pose(scenario)[0])  # the station's nominal_normal
    k_eff = effective_stiffness(impedance_along(scenario, n), IlcConfig().contact_stiffness)
    return normal_force_map(skill.dmp.alpha, skill.dmp.beta, n, k_eff)


class _Layout:
    def __init__(self, out: Path, method: str):
        self.out, self.method = out, method

    def paper(self, arch: str) -> Path:
        return self.out / arch / "paper" / "model.pt"

    def sample(self, arch: str, j: int, k: int, episode: Path) -> Path:
        return self.out / arch / f"iter_{j:02d}" / f"sample_{k:02d}" / "rollouts" / episode.name

    def mean(self, arch: str, j: int, episode: Path) -> Path:
        return self.out / arch / f"iter_{j:02d}" / "mean" / "rollouts" / episode.name

    def mean_model(self, arch: str, j: int) -> Path:
        return self.out / arch / f"iter_{j:02d}" / "mean" / "model.pt"

    def held_out(self, env: str, arch: str, j: int) -> Path:
        return self.out / "eval" / env / arch / f"iter_{j:02d}"

    def kept(self, arch: str) -> Path:
        return self.out / f"{arch}_{self.method}.pt"


def _rmse(path: Path) -> float:
    return float(read_json(path.with_suffix(".json"))["force_rmse_n"])


def search_states(config: GainStudyConfig, L: _Layout, arch: str, train: list[Path], upto: int) -> list[dict]:
    """theta_j, Sigma_j and iteration j's samples (j < iterations) for j = 0..upto, with their
    costs and weights for j < upto, re-derived from the passes on disk (those iterations'
    must all be there)."""
    c = config.search
    theta, Sigma = c.initial()
    states = []
    for j in range(upto + 1):
        state = {"iteration": j, "theta": theta, "Sigma": Sigma}
        states.append(state)
        if j == int(c.iterations):
            break
        state["samples"] = samples = clip_log_gains(draw_samples(theta, Sigma, c, j), c)
        if j == upto:
            break
        costs = np.array([search_cost([_rmse(L.sample(arch, j, k, e)) for e in train]) for k in range(len(samples))])
        theta, Sigma, w = pi2_cma_update(theta, Sigma, samples, costs, c.kl_bound, c.cov_rate, c.sigma_min)
        state.update(costs=costs, weights=w)
    return states


def iteration_tasks(
    config: GainStudyConfig, L: _Layout, j: int, thetas: dict, train, val, period_s, force_map=None
) -> list[Task]:
    """Iteration j's passes of every arch: its samples on the training environments (none at
    j = I) and theta_j on the validation environments; at j = 0 also the paper's models."""
    rows = () if force_map is None else tuple(tuple(r) for r in np.asarray(force_map, float).tolist())
    method = config.search.method
    tasks = []
    for arch in config.archs:
        paper = L.paper(arch)
        train_key = f"train {arch}"
        after = () if j else (train_key,)
        if j < int(config.search.iterations):
            for k, th in enumerate(thetas[arch]["samples"]):
                for e in train:
                    r = L.sample(arch, j, k, e)
                    job = GainRolloutJob(str(e), str(paper), method, tuple(th.tolist()), period_s, str(r), rows)
                    tasks.append(
                        Task(f"{arch} {j} sample {k} {e.stem}", gain_rollout_one, job, after, rollout_finished(r))
                    )
        for e in val:
            r = L.mean(arch, j, e)
            theta = tuple(thetas[arch]["theta"].tolist())
            job = GainRolloutJob(str(e), str(paper), method, theta, period_s, str(r), rows)
            tasks.append(Task(f"{arch} {j} mean {e.stem}", gain_rollout_one, job, after, rollout_finished(r)))
    return tasks


def run_gain_search(run, out, config: GainStudyConfig, backend: Backend, log=print) -> dict:
    """The whole study (resumed where it stopped); returns gain_search.json's dict."""
    method = config.search.method
    # More iterations extend a finished study: iteration j's samples are drawn per (seed, j)
    # and its update reads only training passes, so iterations 0..I are the same passes (the
    # held-out passes already there never feed the search or the choice).
    run, out, rc, scenario, epochs, episodes, envs = open_study(
        run, out, config, "gain_search_run.json", "a gain search", growable=("config", "search", "iterations")
    )
    L = _Layout(out, method)
    period_s = 1.0 / scenario.skill.rate_hz  # the FeedbackCoupling's update period
    force_map = (
        study_force_map(scenario, load_skill(run / "skill")) if config.search.integrand == "normal_force" else None
    )
    fraction = paper_training_config(scenario, config.archs[0], epochs, config.seed).validation_fraction
    train_idx, val_idx = split_episodes(len(episodes), fraction, config.seed)  # the paper's split
    train, val = [episodes[i] for i in train_idx], [episodes[i] for i in val_idx]

    # The paper's models: DAgger's iteration 0 (open-loop pairs of the training environments).
    trainings = []
    for arch in config.archs:
        tc = paper_training_config(scenario, arch, epochs, config.seed)
        m = L.paper(arch)
        entries = tuple((str(e), ()) for e in train), tuple((str(e), ()) for e in val)
        job = TrainIterationJob(tc, *entries, "demonstrator", str(m), str(m.with_name("history.json")))
        trainings.append(Task(f"train {arch}", train_iteration, job, finished=m.is_file()))
    k = int(config.rollout_environments)
    if k:  # the passes' environments (the search's and the choice's), the first k of each
        train, val = train[:k], val[:k]

    I = int(config.search.iterations)
    for j in range(I + 1):
        thetas = {a: search_states(config, L, a, train, j)[-1] for a in config.archs}
        tasks = iteration_tasks(config, L, j, thetas, train, val, period_s, force_map)
        run_study_tasks((trainings if j == 0 else []) + tasks, backend, f"iteration {j}", log, "gain search")
    states = {a: search_states(config, L, a, train, I) for a in config.archs}

    # The choice, on validation only; then every theta_j's checkpoint and held-out passes.
    selection, evals = {}, []
    rate_key = "integral_rates_per_s" if config.search.integrand == "output" else "normal_force_rate_per_s"
    layout = config.search.layout
    for arch in config.archs:
        rows = []
        for s in states[arch]:
            j = s["iteration"]
            row = {
                "iteration": j,
                "gains": layout.gains_of(s["theta"]).tolist(),
                **({rate_key: layout.searched_rates_of(s["theta"]).tolist()} if layout.n_rates else {}),
                **({"input_gains": layout.input_gains_of(s["theta"]).tolist()} if layout.input_gains else {}),
                "rollouts_used": j * int(config.search.samples) * len(train) + (j + 1) * len(val),
                "val_force_rmse_n": float(np.mean([_rmse(L.mean(arch, j, e)) for e in val])),
            }
            if "costs" in s:
                row["train_samples_force_rmse_n"] = float(np.sqrt(np.mean(s["costs"])))
                row["train_best_force_rmse_n"] = float(np.sqrt(np.min(s["costs"])))
                row["weights_max"] = float(np.max(s["weights"]))
            rows.append(row)
            model = L.mean_model(arch, j)
            if not model.is_file():
                training = read_checkpoint(L.paper(arch))[0]["training"]
                training["closed_loop"] = {"method": method, "iteration": j, "output_gain": row["gains"]}
                if config.search.integral:
                    training["closed_loop"][f"{config.search.integrand}_integral_rate_per_s"] = row[rate_key]
                if config.search.input_gains:
                    training["closed_loop"]["input_gain"] = row["input_gains"]
                gained = loop_model(load_checkpoint(L.paper(arch)), s["theta"], config.search, period_s, force_map)
                save_checkpoint(model, gained, training)
            for env in envs:
                d = L.held_out(env.parent.name, arch, j)
                job = EvalJob(
                    env.parent.name, arch, str(env), str(run / "skill"), str(model), str(d / "log.npz"),
                    str(d / "metrics.json"), rc.duration,
                )  # fmt: skip
                evals.append(
                    Task(
                        f"held-out {arch} {j} {env.parent.name}",
                        evaluate_one,
                        job,
                        finished=(d / "metrics.json").is_file(),
                    )
                )
        kept = min(range(len(rows)), key=lambda k: (rows[k]["val_force_rmse_n"], k))
        copy_if_changed(L.mean_model(arch, kept), L.kept(arch))
        selection[arch] = {"iterations": rows, "kept": kept}
    run_study_tasks(evals, backend, "held-out", log, "gain search")

    table = {"method": method, **study_table(config, run, envs, selection, train, val, L.held_out)}
    write_json(out / "gain_search.json", table)
    write_text(out / "gain_search.md", gain_search_markdown(table))
    dagger_figure(table, out / "gain_search.png", method)
    return table


def method_archs(search: GainSearchConfig, archs) -> list[str]:
    """The archs a search of these settings runs on: a static map's is linear only (the static
    map is a linear map; GainStudyConfig.validate refuses others)."""
    return ["linear"] if search.static_map else list(archs)


def run_in_reproduction(config, layout: RunLayout, backend: Backend, log=print, method: str = "pi2_gain") -> bool:
    """`reproduce --closed-loop pi2_gain | pi2_pi | pi2_io | pi2_fi | pi2_i | pi2_np`: the search on the run's closed_loop_dataset
    (all its episodes, the run's epochs and seed, closed_loop_iterations PI2 iterations of
    closed_loop_samples samples, by default twice the dimension) in closed_loop/<method>/, its kept models as the
    controllers <arch>_<method>. True if it wrote anything."""
    search = GainSearchConfig.for_method(
        method, iterations=config.closed_loop_iterations, seed=config.seed, samples=config.closed_loop_samples
    )
    out = layout.closed_loop_dir(method)
    gc = GainStudyConfig(
        search=search,
        dataset=config.closed_loop_dataset,
        seed=config.seed,
        epochs=config.epochs,
        archs=method_archs(search, ARCHS),
    )
    had = (out / "gain_search.json").is_file()
    table = run_gain_search(layout.root, out, gc, backend, log)
    L = _Layout(out.resolve(), method)
    publish_controllers(layout, config.closed_loop_dataset, method, table, L.kept, L.held_out, out / "gain_search.png")
    return not had


def gain_search_markdown(table: dict) -> str:
    e, c = table["environments"], table["config"]
    law = LAWS[table["method"]]
    head = [
        f"# The feedback models' {LABELS[table['method']]}, searched in closed loop on {table['run']} ({c['dataset']})",
        "",
        f"{len(e['train'])} training and {len(e['val'])} validation environments; held out: {', '.join(e['held_out'])}.",
        f"PI2 over {law}; iteration 0 is that model M.",
        "Force RMSE [N], means over environments; train: the iteration's samples (their mean squared error, and",
        f"the best sample's); the kept iteration (lowest on validation) is the controller `<arch>_{table['method']}`.",
        "",
    ]
    columns = [
        ("train samples", "train_samples_force_rmse_n"),
        ("train best", "train_best_force_rmse_n"),
        ("validation", "val_force_rmse_n"),
    ]
    return study_markdown(table, head, columns)
