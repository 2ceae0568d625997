"""The report's data: what it reads from a run directory and measures there, and the paper's
values it compares with.

Everything here reads a run directory (layout in `drake_polish.study.layout.RunLayout`) and
nothing else, so the report can be rebuilt from the artefacts alone: the training histories
(the paper's Fig. 6), the closed-loop logs and their force RMSE (Fig. 7), the datasets, the
removal maps, the realistic station's effects and the analysis scripts' results under the
run. study/report_figures.py draws the figures from these, study/report_text.py writes the
prose, and study/report.py assembles report.json and report.md.

Units: forces in N, time in s. Training errors are the feedback models' own loss (see the
history file's "loss" entry), so only ratios compare with the paper's absolute values.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.fileio import read_json
from drake_polish.sim.closed_loop import polishing_metrics, sensor_reading_rows
from drake_polish.sim.removal import best_shift, load_removal, shift_rms
from drake_polish.study.layout import ARCHS, CLOSED_LOOP_METHODS, CONTROLLERS, DATASETS, RunLayout, split_controller

# The paper's values (real UR16e; see ../shared/paper.tex, section "Experiments").
PAPER = {
    "training_error": {
        "dataset1": {"pmnn": 0.16, "pmdrnn": 0.025},
        "dataset2": {"pmnn": 0.202, "pmdrnn": 0.042},
    },
    "force_rmse_n": {"pmnn": 1.83, "pmdrnn": 1.47},
    "force_rmse_first_half_n": {"pmnn": 2.14, "pmdrnn": 1.51},
    "epochs": 3000,
    "pass_s": 25.0,
}


CONTROLLER_LABELS = {
    "none": "nominal skill, no feedback",
    "linear": "linear feedback (C = K dF)",
    "pmnn": "PMNN-DMP",
    "pmdrnn": "PMDRNN-DMP",
    "force_pi": "force PI (the demonstrator's controller)",
}
ARCH_LABELS = {"pmnn": "PMNN", "pmdrnn": "PMDRNN", "linear": "linear"}


def controller_label(controller: str) -> str:
    """The paper's five by CONTROLLER_LABELS; <arch>_<method> as "PMDRNN-DMP, dagger-trained"."""
    if controller in CONTROLLER_LABELS:
        return CONTROLLER_LABELS[controller]
    arch, method = split_controller(controller)
    return f"{ARCH_LABELS.get(arch, arch)}{'-DMP' if arch != 'linear' else ' feedback'}, {method}-trained"


DATASET_LABELS = {"dataset1": "dataset 1 (different start/end points)", "dataset2": "dataset 2 (same start/end points)"}


# ---------------------------------------------------------------------------------------
# Training (Fig. 6)


def read_history(path: str | os.PathLike) -> dict:
    """A training history (drake_polish.feedback.training's JSON) as arrays:

    "epoch" (k,), "train" (k,) training error per epoch (teacher-forced, the loss curve),
    "validation" (k,) free-running validation error (NaN on epochs it was not evaluated),
    "validation_teacher" (k,), "final" {train_error_teacher, train_error, val_error_teacher,
    val_error} of the trained model, "loss" (the error measure's definition). A linear
    model (least squares) has no epochs, only "final".
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such training history")
    raw = read_json(path)
    if not isinstance(raw, dict):
        raise InputError(path, "must be a JSON object")
    train = _float_array(raw.get("train_error", []), path, "train_error")
    epoch = _float_array(raw.get("epoch", np.arange(1, train.size + 1)), path, "epoch")
    validation = _float_array(raw.get("val_error", []), path, "val_error")
    validation_teacher = _float_array(raw.get("val_error_teacher", []), path, "val_error_teacher")
    final = raw.get("final", {})
    if not isinstance(final, dict):
        raise InputError(path, "must be an object", key="final")
    final = {k: (None if v is None else float(v)) for k, v in final.items()}
    if "train_error_teacher" not in final and train.size == 0:
        raise InputError(path, "neither per-epoch errors nor final errors", key="final")
    if not (
        epoch.size == train.size and validation.size in (0, train.size) and validation_teacher.size in (0, train.size)
    ):
        raise InputError(
            path,
            f"per-epoch lists differ in length (epoch {epoch.size}, train_error {train.size}, "
            f"val_error {validation.size}, val_error_teacher {validation_teacher.size})",
        )
    return {
        "epoch": epoch,
        "train": train,
        "validation": validation,
        "validation_teacher": validation_teacher,
        "final": final,
        "loss": str(raw.get("error_measure", "")),
        "arch": raw.get("arch"),
        "wall_time_s": raw.get("wall_time_s"),
        "epoch_time_s": raw.get("epoch_time_s"),
        "n_train_episodes": len(raw.get("train_episodes") or []) or None,
        "n_parameters": raw.get("n_parameters"),
        "ridge": raw.get("ridge"),
    }


def _float_array(values, path, key) -> np.ndarray:
    try:
        a = np.asarray([np.nan if v is None else v for v in values], dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, "must be a list of numbers", key=key) from None
    if a.ndim != 1:
        raise InputError(path, "must be a list of numbers", key=key)
    return a


def _per_model(run_dir, path_of, read) -> dict:
    """{dataset: {arch: read(path)}} for every model whose file path_of(layout)(dataset, arch) is there."""
    where = path_of(RunLayout(run_dir))
    out: dict = {}
    for dataset in DATASETS:
        for arch in ARCHS:
            if where(dataset, arch).is_file():
                out.setdefault(dataset, {})[arch] = read(where(dataset, arch))
    return out


def training_curves(run_dir: str | os.PathLike) -> dict:
    """{dataset: {arch: history}} for every history present (PMNN, PMDRNN, linear)."""
    return _per_model(run_dir, lambda layout: layout.history, read_history)


def diverged_trainings(run_dir: str | os.PathLike) -> dict:
    """{dataset: {arch: {"epoch", "error"}}} of the trainings recorded as diverged (no model)."""
    return _per_model(run_dir, lambda layout: layout.diverged, read_json)


def training_errors(run_dir: str | os.PathLike) -> dict:
    """Final errors {dataset: {arch: {...}}} of the trained models:

    "train": the training error after the last epoch, teacher-forced (the end of the
    Fig. 6 curve, the paper's measure); "train_free_running": the same data with the
    model feeding back its own outputs, as deployed; "validation" (free-running) and
    "validation_teacher" on the held-out trajectories (None without a validation split).
    """
    out: dict = {}
    for dataset, archs in training_curves(run_dir).items():
        for arch, h in archs.items():
            f = h["final"]
            last_train = float(h["train"][-1]) if h["train"].size else None
            out.setdefault(dataset, {})[arch] = {
                "train": f.get("train_error_teacher", last_train),
                "train_free_running": f.get("train_error"),
                "validation": f.get("val_error"),
                "validation_teacher": f.get("val_error_teacher"),
                "epochs": int(h["train"].size),
                "loss": h["loss"],
                "wall_time_s": h["wall_time_s"],
                "n_train_episodes": h["n_train_episodes"],
                "n_parameters": h["n_parameters"],
                "ridge": h["ridge"],
            }
    return out


# ---------------------------------------------------------------------------------------
# Closed loop (Fig. 7)


def read_force_log(path: str | os.PathLike) -> dict:
    """The normal-force part of a closed-loop log: {"t", "desired", "actual"} (N, s).

    Reads the closed-loop log.npz (see drake_polish.sim.closed_loop): the expected normal force
    F_expected(s) and the measured normal contact force at the skill rate.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such closed-loop log")
    try:
        with np.load(path, allow_pickle=False) as data:
            files = set(data.files)
            t_key = _first(files, LOG_TIME_KEYS)
            d_key = _first(files, LOG_DESIRED_KEYS)
            a_key = _first(files, LOG_ACTUAL_KEYS)
            if t_key is None or d_key is None or a_key is None:
                raise InputError(
                    path, f"needs time, desired and actual normal force arrays (has {', '.join(sorted(files))})"
                )
            t = np.asarray(data[t_key], dtype=float).ravel()
            desired = np.asarray(data[d_key], dtype=float).ravel()
            actual = np.asarray(data[a_key], dtype=float).ravel()
    except InputError:
        raise
    except (OSError, ValueError, EOFError) as err:
        raise InputError(path, f"not a readable npz file ({' '.join(str(err).split())})") from None
    if not (t.shape == desired.shape == actual.shape) or t.size < 2:
        raise InputError(
            path,
            f"time, desired and actual force must have one equal length >= 2 "
            f"(got {t.shape}, {desired.shape}, {actual.shape})",
        )
    return {"t": t, "desired": desired, "actual": actual}


# Array names in log.npz (drake_polish.sim.closed_loop.LOG_KEYS).
LOG_TIME_KEYS = ("t",)
LOG_DESIRED_KEYS = ("F_n_expected",)
LOG_ACTUAL_KEYS = ("F_n",)


def _first(files, keys):
    return next((k for k in keys if k in files), None)


def force_rmse(t: np.ndarray, desired: np.ndarray, actual: np.ndarray) -> dict:
    """RMSE of the normal force against F_expected over the pass and over its first half
    (the paper's "first 12.5 s" of 25 s), N: drake_polish.sim.closed_loop.polishing_metrics, the
    one definition the closed loop's metrics.json uses (from the sensor's first reading on),
    plus the times of the window."""
    m = polishing_metrics({"t": t, "F_n": actual, "F_n_expected": desired})
    tv = t[sensor_reading_rows(actual)]
    dt = float(np.median(np.diff(tv))) if tv.size > 1 else 0.0
    m["pass_start_s"] = float(tv[0]) if tv.size else float("nan")
    m["first_half_end_s"] = float(tv[0] + 0.5 * (tv[-1] - tv[0] + dt)) if tv.size else float("nan")
    return m


def force_tracking(run_dir: str | os.PathLike) -> dict:
    """{env_id: {controller: {force_rmse_n, force_rmse_first_half_n, ...}}} from the logs,
    with the closed-loop metrics.json numbers (force_max_n, contact_lost_s,
    real_time_factor, ...) kept beside under "metrics"."""
    layout = RunLayout(run_dir)
    out: dict = {}
    for env in layout.read_environments()["environments"]:
        env_id = env["id"]
        for controller in layout.controllers():
            log = layout.eval_log(env_id, controller)
            if not log.is_file():
                continue
            f = read_force_log(log)
            row = force_rmse(f["t"], f["desired"], f["actual"])
            mpath = layout.eval_metrics(env_id, controller)
            row["metrics"] = json.loads(mpath.read_text()) if mpath.is_file() else {}
            out.setdefault(env_id, {})[controller] = row
    return out


def perturbation_text(p: dict) -> str:
    if not p:
        return "nominal"
    parts = []
    for k, v in p.items():
        if isinstance(v, (list, tuple)):
            parts.append(f"{k} [{', '.join(f'{x:.4g}' for x in v)}]")
        elif isinstance(v, float):
            parts.append(f"{k} {v:.4g}")
        else:
            parts.append(f"{k} {v}")
    return ", ".join(parts)


CLOSED_LOOP_EXTRA = ("force_mean_error_n", "force_max_error_n", "contact_lost_s", "real_time_factor")


def mean_metrics(tracking: dict, controllers=CONTROLLERS) -> dict:
    """{controller: {metric: mean over environments}} of metrics.json's other numbers."""
    out = {}
    for c in controllers:
        rows = [tracking[e][c]["metrics"] for e in tracking if c in tracking[e]]
        out[c] = {
            k: (float(np.mean([r[k] for r in rows if k in r])) if any(k in r for r in rows) else None)
            for k in CLOSED_LOOP_EXTRA
        }
    return out


# ---------------------------------------------------------------------------------------
# Data


def dataset_summary(run_dir: str | os.PathLike) -> dict:
    """{dataset: {episodes, nominal_episodes, seeds, nominal_run_force_rmse_n,
    demonstrator_force_rmse_n (means over the perturbed episodes)}} from the episodes'
    JSON sidecars: how hard the training environments are for the nominal skill, and how
    well the demonstrator (the source of the target coupling) tracked there."""
    layout = RunLayout(run_dir)
    out = {}
    for d in DATASETS:
        paths = sorted(layout.dataset(d).glob("episode_*.json"))
        if not paths:
            continue
        metas = []
        for p in paths:
            metas.append(read_json(p))
        perturbed = [m for m in metas if not m.get("nominal")]

        def mean(key, section):
            vals = [m.get(section, {}).get(key) for m in perturbed]
            vals = [v for v in vals if v is not None]
            return float(np.mean(vals)) if vals else None

        # Target coupling per channel: RMS, and roughness = RMS of the sample-to-sample
        # change over the RMS (about 1.4 for white noise, << 1 for a signal smooth at 50 Hz).
        # The same over the pass without its first and last second, and the share of C's energy
        # in the first second: a start transient looks like noise in the whole-pass roughness.
        C, T, DF = [], [], []
        for p, m in zip(paths, metas):
            if not m.get("nominal"):
                with np.load(p.with_suffix(".npz")) as ep:
                    C.append(ep["C"])
                    T.append(ep["t"])
                    DF.append(ep["dF"])
        nan3 = np.full(3, np.nan)
        rms, rough = _rms_and_roughness(C) if C else (nan3, nan3)
        inner = [c[(t >= t[0] + 1.0) & (t <= t[-1] - 1.0)] for c, t in zip(C, T)]
        inner = [c for c in inner if len(c) > 2]
        inner_rms, inner_rough = _rms_and_roughness(inner) if inner else (nan3, nan3)
        if C:
            total = sum(np.sum(c**2, axis=0) for c in C)
            first = sum(np.sum(c[t < t[0] + 1.0] ** 2, axis=0) for c, t in zip(C, T))
            start_share = first / np.maximum(total, 1e-300)
        else:
            start_share = nan3
        out[d] = {
            "episodes": len(metas),
            "nominal_episodes": len(metas) - len(perturbed),
            "target_coupling_rms": rms.tolist(),
            "target_coupling_roughness": rough.tolist(),
            "target_coupling_inner_rms": inner_rms.tolist(),
            "target_coupling_inner_roughness": inner_rough.tolist(),
            "target_coupling_first_second_share": start_share.tolist(),
            "normal_coupling_fit": normal_coupling_fit(T, DF, C) if C else None,
            "seeds": [m.get("seed") for m in metas],
            "nominal_run_force_rmse_n": mean("force_rmse_n", "nominal_run"),
            "demonstrator_force_rmse_n": mean("force_rmse_n", "demonstrator"),
        }
    return out


def normal_coupling_fit(times, dFs, Cs, margin_s: float = 1.0) -> dict:
    """How the normal target coupling C_z depends on the normal force error dF_z, pooled
    over episodes (without each one's first and last `margin_s`): least squares of
    C_z = kp dF_z + c ("static", what a memoryless map of dF can do) and of
    C_z = kp dF_z + kd d(dF_z)/dt + c ("lead", a map that also reads dF's history).
    Returns {"static": {"kp", "r2"}, "lead": {"kp", "kd", "r2"}, "samples"}.

    Why: the DMP's transformation system (tau^2 y'' = alpha (beta (g - y) - tau y') + ...)
    is a critically damped filter of ~1 s at tau = 25 s, so a correction that follows the
    force error must lead it: the target C contains tau^2 dy'' + alpha tau dy' besides
    alpha beta dy. A large gain in r2 from static to lead is the dynamics a recurrent model
    can represent and a feed-forward map of dF cannot.
    """
    rows, ys = [], []
    for t, dF, C in zip(times, dFs, Cs):
        t = np.asarray(t, float)
        keep = (t >= t[0] + margin_s) & (t <= t[-1] - margin_s)
        if keep.sum() < 3:
            continue
        f = np.asarray(dF, float)[:, 2]
        rows.append(np.column_stack([f, np.gradient(f, t), np.ones_like(f)])[keep])
        ys.append(np.asarray(C, float)[keep, 2])
    if not rows:
        return {"static": None, "lead": None, "samples": 0}
    X, y = np.vstack(rows), np.concatenate(ys)
    sst = float(np.sum((y - y.mean()) ** 2)) or 1e-300

    def fit(cols):
        w, *_ = np.linalg.lstsq(X[:, cols], y, rcond=None)
        return w, 1.0 - float(np.sum((y - X[:, cols] @ w) ** 2)) / sst

    (kp_s, _), r2_s = fit([0, 2])
    (kp_l, kd_l, _), r2_l = fit([0, 1, 2])
    return {
        "static": {"kp": float(kp_s), "r2": r2_s},
        "lead": {"kp": float(kp_l), "kd": float(kd_l), "r2": r2_l},
        "samples": int(y.size),
    }


def _rms_and_roughness(chunks) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel RMS of the stacked chunks, and roughness = RMS of the sample-to-sample
    change (within each chunk) over that RMS."""
    rms = np.sqrt(np.mean(np.concatenate(chunks) ** 2, axis=0))
    diff = np.concatenate([np.diff(c, axis=0) for c in chunks])
    return rms, np.sqrt(np.mean(diff**2, axis=0)) / np.maximum(rms, 1e-12)


# ---------------------------------------------------------------------------------------
# Material removal (issue 20): eval/<env>/<controller>/removal.npz


# The target removal: the nominal skill in the nominal environment (the reproduction's
# `nominal` stage writes it, as `drake-polish simulate --skill RUN/skill --out RUN/nominal`
# does), the first of these that exists.
REMOVAL_REFERENCES = ("nominal/removal.npz", "skill/removal.npz")


def _common_grid(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Two RemovalGrids of one cell size on the union of their boxes: (depth_a, depth_b)."""
    c = a.cell
    if abs(b.cell - c) > 1e-12 * c:
        raise ValueError(f"cell sizes differ ({a.cell}, {b.cell})")
    x0, y0 = min(a.x0, b.x0), min(a.y0, b.y0)
    x1, y1 = max(a.x0 + c * (a.nx - 1), b.x0 + c * (b.nx - 1)), max(a.y0 + c * (a.ny - 1), b.y0 + c * (b.ny - 1))
    nx, ny = int(round((x1 - x0) / c)) + 1, int(round((y1 - y0) / c)) + 1
    out = []
    for g in (a, b):
        d = np.zeros((ny, nx))
        i, j = int(round((g.y0 - y0) / c)), int(round((g.x0 - x0) / c))
        d[i : i + g.ny, j : j + g.nx] = g.depth_map()
        out.append(d)
    return out[0], out[1]


# The largest rigid shift of a removal map against the reference the shifted depth error
# searches (sim/removal.shift_rms): the held-out plates move by up to ~5 mm, and the
# force PI's lag along the path adds ~4 mm.
ALIGN_SHIFT_M = 0.01
# The controller whose best shift is the environment's (removal_summary): the nominal skill.
ENV_SHIFT_CONTROLLER = "none"


# The removal entries of each evaluation's metrics.json (sim/removal.py removal_metrics) the
# report's table shows, by their names there and in the report.
REMOVAL_METRICS = {
    "volume_m3": "removal_volume_m3",
    "depth_max_m": "removal_depth_max_m",
    "centreline_depth_mean_m": "removal_centreline_depth_mean_m",
    "centreline_cov": "removal_centreline_depth_cov",
}


def removal_summary(run_dir: str | os.PathLike) -> dict | None:
    """Per held-out environment and controller with an eval/<env>/<controller>/removal.npz:
    the removed volume, the maximum depth, the centreline's mean depth and coefficient of
    variation as the evaluation's metrics.json holds them (the closed loop computed them on
    the whole grid) and, when a reference removal exists (REMOVAL_REFERENCES), the depth
    error against it from the two maps: the RMS of (depth - reference) over the plate,
    relative to the reference's RMS. None without any removal.npz. A removal.npz whose
    metrics.json lacks the removal entries (an unfinished evaluation: metrics.json is
    written last) is an InputError naming it."""
    layout = RunLayout(run_dir)
    paths = sorted(layout.root.glob("eval/*/*/removal.npz"))
    if not paths:
        return None
    ref_path = next((layout.root / r for r in REMOVAL_REFERENCES if (layout.root / r).is_file()), None)
    ref = load_removal(ref_path) if ref_path is not None else None
    per_env: dict = {}
    maps: dict = {}  # (env, controller) -> (relative RMS by shift + k, its best shift, cell)
    for path in paths:
        env, controller = path.parent.parent.name, path.parent.name
        mpath = path.with_name("metrics.json")
        m = read_json(mpath) if mpath.is_file() else {}
        missing = [key for key in REMOVAL_METRICS.values() if key not in m]
        if missing:
            raise InputError(mpath, f"no {', '.join(missing)} beside {path.name} (an unfinished evaluation?)")
        row = {name: m[key] for name, key in REMOVAL_METRICS.items()}
        row.update(dict.fromkeys(("depth_error_rel", "depth_error_env_shifted_rel", "env_shift_mm")))
        row.update(dict.fromkeys(("depth_error_shifted_rel", "shift_mm")))
        if ref is not None:
            grid = load_removal(path).grid
            d, d_ref = _common_grid(grid, ref.grid)
            rms_ref = float(np.sqrt(np.mean(d_ref**2)))
            if rms_ref > 0:
                row["depth_error_rel"] = float(np.sqrt(np.mean((d - d_ref) ** 2)) / rms_ref)
                k = int(round(ALIGN_SHIFT_M / grid.cell))
                rms = shift_rms(d, d_ref, k) / rms_ref  # (2 k + 1, 2 k + 1), by shift + k
                row["depth_error_shifted_rel"], shift = best_shift(rms)
                row["shift_mm"] = [1e3 * grid.cell * v for v in shift]
                maps[env, controller] = (rms, shift, grid.cell)
        per_env.setdefault(env, {})[controller] = row
    # One shift per environment, the same for every controller: the one that fits the nominal
    # skill's ("none") track onto the reference, i.e. the plate's offset under the path. A
    # controller's own best shift (shift_mm) would also forgive its lag along the path.
    for env, rows in per_env.items():
        if (env, ENV_SHIFT_CONTROLLER) not in maps:
            continue
        _, (i, j), cell = maps[env, ENV_SHIFT_CONTROLLER]
        for controller, row in rows.items():
            if (env, controller) in maps:
                rms = maps[env, controller][0]
                k = rms.shape[0] // 2  # one grid, one k
                row["depth_error_env_shifted_rel"] = float(rms[i + k, j + k])
                row["env_shift_mm"] = [1e3 * cell * i, 1e3 * cell * j]
    mean = {}
    for c in layout.controllers():
        rows = [per_env[e][c] for e in per_env if c in per_env[e]]
        mean[c] = {
            k: (float(np.mean([r[k] for r in rows])) if rows and all(r[k] is not None for r in rows) else None)
            for k in (
                "volume_m3",
                "centreline_cov",
                "depth_error_rel",
                "depth_error_env_shifted_rel",
                "depth_error_shifted_rel",
            )
        }
    return {
        "reference": str(ref_path.relative_to(layout.root)) if ref_path is not None else None,
        "per_environment": per_env,
        "mean": mean,
    }


# ---------------------------------------------------------------------------------------
# The station, and the analyses run on this run


def read_closed_loop(layout: RunLayout) -> dict:
    """The closed-loop methods' studies (closed_loop/<method>/dagger.json, study/dagger.py, or
    gain_search.json, study/gain_search.py:
    per arch the kept iteration and the learning curve) and the ILC ceiling on the held-out
    environments (closed_loop/ilc_ceiling/ilc_ceiling.json: its mean curve), where present."""
    out = {}
    root = layout.root / "closed_loop"
    for path in sorted([*root.glob("*/dagger.json"), *root.glob("*/gain_search.json")]):
        if path.parent.name in CLOSED_LOOP_METHODS:
            table = read_json(path)
            out[path.parent.name] = {
                "labels": table["config"].get("labels"),  # DAgger's expert; none for the gain search
                "environments": table["environments"],
                "archs": table["archs"],
            }
    ceiling = root / "ilc_ceiling" / "ilc_ceiling.json"
    if ceiling.is_file():
        out["ilc_ceiling"] = {
            "mean": read_json(ceiling)["mean"],
            "iterations": read_json(ceiling)["config"]["iterations"],
        }
    return out


# What even the realistic station leaves out (docs/experiments.md Part D).
NOT_SIMULATED = (
    "felt wear and glazing (the modulus and the friction drifting over a pass), temperature, the "
    "compound's film, the wheel's dressing, the arm's joint flexibility and backlash (its "
    "compliance here is the impedance controller's, on rigid links), sensor drift over minutes; "
    "the runout is one sinusoid, without a worn wheel's harmonics; the felt relaxes by its mount "
    "creeping away, so at the same force its long-term contact is shallower (0.79 mm instead of "
    "1.25 mm) and its mean pressure ~26 % higher than a felt relaxing in place would give"
)


def station_effects(scenario) -> list[str]:
    """The realistic station's effects a scenario switches on (the felt mount, the F/T sensor's
    filter, noise and quantisation, the command delay), one phrase each; empty for the ideal
    station."""
    out = []
    f, r, se, c = scenario.felt, scenario.runout, scenario.sensor, scenario.controller
    if f.enabled:
        times = " and ".join(f"{t:g} s" for t in f.relaxation_times)
        out.append(f"viscoelastic felt (F(0+) / F(long) {f.modulus_ratio:g}, relaxation times {times})")
    if r.enabled:
        out.append(f"wheel runout {r.eccentricity * 1e3:g} mm")
    if any(se.noise_std):
        out.append("F/T noise (std " + ", ".join(f"{v:g}" for v in se.noise_std) + " N, N m)")
    if any(se.resolution):
        out.append("F/T quantisation (" + ", ".join(f"{v:g}" for v in se.resolution) + " N, N m)")
    if se.filter_order > 0:
        out.append(f"F/T low-pass (order {se.filter_order}, {se.filter_cutoff_hz:g} Hz)")
    if c.command_delay_cycles > 0:
        # The 500 Hz hold adds 0 or 1 plant step (physics.connect_torque).
        lo = c.command_delay_cycles / c.rate_hz * 1e3
        hi = lo + scenario.plant_config.time_step * 1e3
        out.append(f"command latency {c.command_delay_cycles} control cycles (the applied torque {lo:g}-{hi:g} ms old)")
    if scenario.skill.target_coupling_smoothing > 0:
        out.append(f"targets from the pose smoothed over {scenario.skill.target_coupling_smoothing:g} s")
    return out


def read_coupling_dynamics(layout: RunLayout) -> dict | None:
    """experiments/coupling_dynamics.py's results in this run, if it was run (None if not)."""
    path = layout.root / "coupling_dynamics" / "coupling_dynamics.json"
    return read_json(path) if path.is_file() else None


# analysis scripts whose markdown table (RUN/NAME/NAME.md) the report includes when present
DIAGNOSTICS = {
    "input_sensitivity": "Which force-error channels do the models act on? (experiments/input_sensitivity.py)",
    "surrogate_check": "The closed-loop surrogate against Drake (experiments/surrogate_check.py)",
}


def read_diagnostics(layout: RunLayout) -> dict:
    """{name: markdown} of the DIAGNOSTICS scripts run on this run."""
    out = {}
    for name in DIAGNOSTICS:
        path = layout.root / name / f"{name}.md"
        if path.is_file():
            out[name] = path.read_text()
    return out


def read_ablations(layout: RunLayout) -> dict:
    """{name: {"meta", "summary"}} of analysis/ablation.py's results under RUN/ablation/NAME."""
    return {path.parent.name: read_json(path) for path in sorted(layout.root.glob("ablation/*/ablation.json"))}
