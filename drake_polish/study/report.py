"""The reproduction's report: training errors, closed-loop force RMSE, figures, report.json/md.

Everything here reads a run directory (layout in `drake_polish.study.reproduce.RunLayout`) and
nothing else, so the report can be rebuilt from the artefacts alone
(`python analysis/report.py runs/NAME`). The analysis scripts in analysis/ are thin
command lines over these functions:

- `training_curves(run_dir)` / `plot_training_curves(run_dir, out)`: the paper's Fig. 6,
  training and validation error against epoch, PMNN and PMDRNN, dataset 1 and dataset 2;
- `force_tracking(run_dir)` / `plot_force_tracking(run_dir, env_id, out)`: the paper's
  Fig. 7, desired and actual normal force over time for each controller on a held-out
  environment, with the RMSE over the whole pass and before its middle (the paper's
  "first 12.5 s" of a 25 s pass);
- `build_report(run_dir)` -> dict, `write_report(run_dir)`: report.json and report.md, the
  measured values beside the paper's, the ratios, the figures, and a "what differs from
  the paper" section generated from the numbers.

Units: forces in N, time in s. Training errors are the feedback models' own loss (see the
history file's "loss" entry), so only ratios compare with the paper's absolute values.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.fileio import atomic_path, read_json, write_json, write_text
from drake_polish.scenario import load_scenario
from drake_polish.sim.closed_loop import polishing_metrics, sensor_reading_rows
from drake_polish.sim.removal import best_shift, centreline, load_removal, shift_rms
from drake_polish.study.layout import ARCHS, CONTROLLERS, DATASETS, RunLayout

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
DATASET_LABELS = {"dataset1": "dataset 1 (different start/end points)", "dataset2": "dataset 2 (same start/end points)"}

REPORT_FORMAT = "drake_polish.report"
REPORT_VERSION = 1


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


def training_curves(run_dir: str | os.PathLike) -> dict:
    """{dataset: {arch: history}} for every history present (PMNN, PMDRNN, linear)."""
    layout = RunLayout(run_dir)
    out: dict = {}
    for dataset in DATASETS:
        for arch in ARCHS:
            path = layout.history(dataset, arch)
            if path.is_file():
                out.setdefault(dataset, {})[arch] = read_history(path)
    return out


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


def plot_training_curves(run_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """The paper's Fig. 6: error against epoch, PMNN and PMDRNN (train solid, validation
    dashed, log scale), one panel per dataset. Returns the PNG's path."""
    plt = _pyplot()
    layout = RunLayout(run_dir)
    out = Path(out) if out is not None else layout.figure("training_curves")
    curves = training_curves(run_dir)
    fig, axes = plt.subplots(1, len(DATASETS), figsize=(11, 4), squeeze=False)
    colors = {"pmnn": "tab:blue", "pmdrnn": "tab:red", "linear": "tab:gray"}
    for ax, dataset in zip(axes[0], DATASETS):
        for arch in ("pmnn", "pmdrnn"):
            h = curves.get(dataset, {}).get(arch)
            if h is None:
                continue
            ax.plot(h["epoch"], h["train"], color=colors[arch], label=f"{ARCH_LABELS[arch]} training")
            ok = np.isfinite(h["validation"])
            if np.any(ok):
                ax.plot(
                    h["epoch"][ok],
                    h["validation"][ok],
                    color=colors[arch],
                    linestyle="--",
                    marker="." if ok.sum() < 30 else None,
                    label=f"{ARCH_LABELS[arch]} validation (free-running)",
                )
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_ylabel("error")
        ax.set_title(f"Training results on {DATASET_LABELS[dataset].split(' (')[0]}")
        ax.grid(True, which="both", alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    fig.suptitle("PMNN vs PMDRNN training (paper Fig. 6)")
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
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
        for controller in CONTROLLERS:
            log = layout.eval_log(env_id, controller)
            if not log.is_file():
                continue
            f = read_force_log(log)
            row = force_rmse(f["t"], f["desired"], f["actual"])
            mpath = layout.eval_metrics(env_id, controller)
            row["metrics"] = json.loads(mpath.read_text()) if mpath.is_file() else {}
            out.setdefault(env_id, {})[controller] = row
    return out


def plot_force_tracking(
    run_dir: str | os.PathLike, env_id: str | None = None, out: str | os.PathLike | None = None
) -> Path:
    """The paper's Fig. 7 on one held-out environment (the first one by default): desired
    and actual normal force against time for each controller, the first half shaded, the
    RMSEs in the legend. Returns the PNG's path."""
    plt = _pyplot()
    layout = RunLayout(run_dir)
    envs = layout.read_environments()["environments"]
    if not envs:
        raise InputError(layout.environments, "no held-out environments")
    env = envs[0] if env_id is None else next((e for e in envs if e["id"] == env_id), None)
    if env is None:
        raise InputError(layout.environments, f"no held-out environment {env_id!r}")
    env_id = env["id"]
    out = Path(out) if out is not None else layout.figure(f"force_tracking_{env_id}")
    styles = {
        "none": ("tab:gray", ":"),
        "linear": ("tab:green", "-."),
        "pmnn": ("tab:blue", "-."),
        "pmdrnn": ("tab:red", "--"),
        "force_pi": ("tab:purple", "-"),
    }
    fig, ax = plt.subplots(figsize=(11, 4.5))
    desired_drawn = False
    window = None
    for controller in CONTROLLERS:
        log = layout.eval_log(env_id, controller)
        if not log.is_file():
            continue
        f = read_force_log(log)
        r = force_rmse(f["t"], f["desired"], f["actual"])
        window = (r["pass_start_s"], r["first_half_end_s"])
        keep = f["t"] > 1e-9  # the F/T sensor reads zero before its first sample
        f = {k: v[keep] for k, v in f.items()}
        if not desired_drawn:
            ax.plot(f["t"], f["desired"], color="black", linewidth=2, label="desired (F_expected)")
            desired_drawn = True
        color, ls = styles[controller]
        ax.plot(
            f["t"],
            f["actual"],
            color=color,
            linestyle=ls,
            linewidth=1.2,
            label=f"{CONTROLLER_LABELS[controller]}: RMSE {r['force_rmse_n']:.2f} N, "
            f"first half {r['force_rmse_first_half_n']:.2f} N",
        )
    if window is not None:
        ax.axvspan(window[0], window[1], color="0.9", zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normal contact force [N]")
    ax.set_title(
        f"Force tracking on held-out environment {env_id} (paper Fig. 7; first half shaded)\n"
        f"{_perturbation_text(env.get('perturbation', {}))}",
        fontsize=9,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save_figure(fig, out)
    plt.close(fig)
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


# ---------------------------------------------------------------------------------------
# Report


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
    for c in CONTROLLERS:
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


def plot_removal_profiles(
    run_dir: str | os.PathLike, env_id: str | None = None, out: str | os.PathLike | None = None
) -> Path | None:
    """The depth along the track's centreline of each controller on one held-out
    environment (the first with removal maps by default). None without removal maps."""
    layout = RunLayout(run_dir)
    envs = sorted({p.parent.parent.name for p in layout.root.glob("eval/*/*/removal.npz")})
    if not envs:
        return None
    env_id = env_id or envs[0]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    for c in CONTROLLERS:
        path = layout.eval_dir(env_id, c) / "removal.npz"
        if not path.is_file():
            continue
        rec = load_removal(path)
        s, xy = centreline(rec.path(), rec.grid.cell)
        ax.plot(s * 1e3, rec.grid.sample(xy) * 1e9, lw=0.8, label=CONTROLLER_LABELS.get(c, c))
    ax.set_xlabel("arc length along the centreline (mm)")
    ax.set_ylabel("removed depth (nm)")
    ax.set_title(f"Preston removal along the track, {env_id}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out) if out is not None else layout.figure(f"removal_profiles_{env_id}")
    _save_figure(fig, out)
    plt.close(fig)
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


def build_report(run_dir: str | os.PathLike) -> dict:
    """The report as a JSON-able dict (see module docstring); figures must exist already
    or be made by `write_report`."""
    layout = RunLayout(run_dir)
    envs = layout.read_environments()
    config = layout.read_config()
    errors = training_errors(run_dir)
    tracking = force_tracking(run_dir)

    def mean_over_envs(key):
        out = {}
        for c in CONTROLLERS:
            vals = [tracking[e][c][key] for e in tracking if c in tracking[e]]
            out[c] = float(np.mean(vals)) if vals else None
        return out

    rmse = mean_over_envs("force_rmse_n")
    rmse_first = mean_over_envs("force_rmse_first_half_n")
    report = {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "run_dir": str(layout.root),
        "config": config,
        "config_yaml": layout.config.read_text() if layout.config.is_file() else "",
        "station_effects": station_effects(load_scenario(layout.scenario)) if layout.scenario.is_file() else None,
        "closed_loop_dataset": envs.get("closed_loop_dataset"),
        "training_error": {
            d: {a: errors.get(d, {}).get(a, {}).get("train") for a in ("pmnn", "pmdrnn", "linear")} for d in DATASETS
        },
        "validation_error": {
            d: {a: errors.get(d, {}).get(a, {}).get("validation") for a in ("pmnn", "pmdrnn", "linear")}
            for d in DATASETS
        },
        "training_details": errors,
        "training_error_ratio_pmdrnn_over_pmnn": {
            d: _ratio(errors.get(d, {}).get("pmdrnn", {}).get("train"), errors.get(d, {}).get("pmnn", {}).get("train"))
            for d in DATASETS
        },
        "force_rmse_n": rmse,
        "force_rmse_first_half_n": rmse_first,
        "force_rmse_ratio_pmdrnn_over_pmnn": {
            "whole": _ratio(rmse["pmdrnn"], rmse["pmnn"]),
            "first_half": _ratio(rmse_first["pmdrnn"], rmse_first["pmnn"]),
        },
        "datasets": dataset_summary(run_dir),
        "closed_loop_metrics_mean": _mean_metrics(tracking),
        "per_environment": {
            e: {c: {k: v for k, v in row.items()} for c, row in rows.items()} for e, rows in tracking.items()
        },
        "held_out_environments": envs["environments"],
        "training_seeds": envs.get("training_seeds", {}),
        "paper": {
            "training_error": PAPER["training_error"],
            "force_rmse_n": PAPER["force_rmse_n"],
            "force_rmse_first_half_n": PAPER["force_rmse_first_half_n"],
            "training_error_ratio_pmdrnn_over_pmnn": {
                d: PAPER["training_error"][d]["pmdrnn"] / PAPER["training_error"][d]["pmnn"] for d in DATASETS
            },
            "force_rmse_ratio_pmdrnn_over_pmnn": {
                "whole": PAPER["force_rmse_n"]["pmdrnn"] / PAPER["force_rmse_n"]["pmnn"],
                "first_half": PAPER["force_rmse_first_half_n"]["pmdrnn"] / PAPER["force_rmse_first_half_n"]["pmnn"],
            },
        },
        "figures": {
            name: str(p.relative_to(layout.root)) for name, p in _figure_paths(layout, envs).items() if p.is_file()
        },
        "timings_s": layout.read_timings(),
        "coupling_dynamics": _read_coupling_dynamics(layout),
        "ablations": _read_ablations(layout),
        "diagnostics": _read_diagnostics(layout),
        "removal": removal_summary(run_dir),
    }
    report["checks"] = _checks(report)
    report["differences"] = _differences(report)
    return report


def _read_coupling_dynamics(layout: RunLayout) -> dict | None:
    """experiments/coupling_dynamics.py's results in this run, if it was run (None if not)."""
    path = layout.root / "coupling_dynamics" / "coupling_dynamics.json"
    return read_json(path) if path.is_file() else None


# analysis scripts whose markdown table (RUN/NAME/NAME.md) the report includes when present
DIAGNOSTICS = {
    "input_sensitivity": "Which force-error channels do the models act on? (experiments/input_sensitivity.py)",
    "surrogate_check": "The closed-loop surrogate against Drake (experiments/surrogate_check.py)",
}


def _read_diagnostics(layout: RunLayout) -> dict:
    """{name: markdown} of the DIAGNOSTICS scripts run on this run."""
    out = {}
    for name in DIAGNOSTICS:
        path = layout.root / name / f"{name}.md"
        if path.is_file():
            out[name] = path.read_text()
    return out


def _read_ablations(layout: RunLayout) -> dict:
    """{name: {"meta", "summary"}} of analysis/ablation.py's results under RUN/ablation/NAME."""
    return {path.parent.name: read_json(path) for path in sorted(layout.root.glob("ablation/*/ablation.json"))}


CLOSED_LOOP_EXTRA = ("force_mean_error_n", "force_max_error_n", "contact_lost_s", "real_time_factor")


def _mean_metrics(tracking: dict) -> dict:
    """{controller: {metric: mean over environments}} of metrics.json's other numbers."""
    out = {}
    for c in CONTROLLERS:
        rows = [tracking[e][c]["metrics"] for e in tracking if c in tracking[e]]
        out[c] = {
            k: (float(np.mean([r[k] for r in rows if k in r])) if any(k in r for r in rows) else None)
            for k in CLOSED_LOOP_EXTRA
        }
    return out


def write_report(run_dir: str | os.PathLike, figures: bool = True) -> dict:
    """Makes the figures (unless figures=False), then writes report.json and report.md.
    Returns the report dict."""
    layout = RunLayout(run_dir)
    if figures:
        plot_training_curves(run_dir)
        envs = layout.read_environments()["environments"]
        for env in envs:
            plot_force_tracking(run_dir, env["id"])
        plot_removal_profiles(run_dir)
    report = build_report(run_dir)
    write_json(layout.report_json, report)
    write_text(layout.report_md, render_markdown(report))
    return report


def _figure_paths(layout: RunLayout, envs: dict) -> dict:
    paths = {"training_curves": layout.figure("training_curves")}
    for env in envs["environments"]:
        paths[f"force_tracking_{env['id']}"] = layout.figure(f"force_tracking_{env['id']}")
        paths[f"removal_profiles_{env['id']}"] = layout.figure(f"removal_profiles_{env['id']}")
    return paths


def _ratio(a, b):
    if a is None or b is None or not math.isfinite(a) or not math.isfinite(b) or b == 0:
        return None
    return float(a / b)


def _lt(a, b) -> bool | None:
    if a is None or b is None:
        return None
    return bool(a < b)


def _checks(r: dict) -> dict:
    """The paper's claims as booleans over the measured numbers (None: not measured)."""
    te, rm, rf = r["training_error"], r["force_rmse_n"], r["force_rmse_first_half_n"]
    checks = {f"training_error_pmdrnn_below_pmnn_{d}": _lt(te[d]["pmdrnn"], te[d]["pmnn"]) for d in DATASETS}
    checks["force_rmse_pmdrnn_below_pmnn"] = _lt(rm["pmdrnn"], rm["pmnn"])
    checks["force_rmse_pmnn_below_none"] = _lt(rm["pmnn"], rm["none"])
    checks["force_rmse_first_half_pmdrnn_below_pmnn"] = _lt(rf["pmdrnn"], rf["pmnn"])
    per_env = r["per_environment"]
    wins = [
        per_env[e]["pmdrnn"]["force_rmse_n"] < per_env[e]["pmnn"]["force_rmse_n"]
        for e in per_env
        if "pmdrnn" in per_env[e] and "pmnn" in per_env[e]
    ]
    checks["pmdrnn_beats_pmnn_environments"] = f"{sum(wins)}/{len(wins)}"
    return checks


def _pct_lower(ratio):
    return None if ratio is None else 100.0 * (1.0 - ratio)


def _differences(r: dict) -> list[str]:
    """What differs from the paper and why, one statement per finding, from the numbers."""
    out = []
    te, paper_te = r["training_error"], PAPER["training_error"]
    cfg = r.get("config") or {}
    for d in DATASETS:
        pm, pd = te[d]["pmnn"], te[d]["pmdrnn"]
        label = DATASET_LABELS[d].split(" (")[0]
        if pm is None or pd is None:
            out.append(
                f"Training on {label}: not measured (missing history files), so the paper's "
                f"training comparison cannot be checked here."
            )
            continue
        ratio = pd / pm if pm else float("nan")
        paper_ratio = paper_te[d]["pmdrnn"] / paper_te[d]["pmnn"]
        if pd < pm:
            out.append(
                f"Training on {label}: PMDRNN's final training error is below PMNN's, as in the paper "
                f"({pd:.4g} vs {pm:.4g}, {100 * (1 - ratio):.0f} % lower; paper {100 * (1 - paper_ratio):.0f} % "
                f"lower). "
                + (
                    "The difference is marginal (under 10 %), far from the paper's."
                    if ratio > 0.9
                    else "The reduction is smaller than the paper's."
                    if ratio > paper_ratio
                    else "The reduction is at least the paper's."
                )
            )
        else:
            out.append(
                f"Training on {label}: PMDRNN is NOT better than PMNN here: final training error "
                f"{pd:.4g} vs {pm:.4g} (ratio {ratio:.2f}; the paper reports {paper_ratio:.2f}). "
                f"The paper's claim is not reproduced on this data."
            )
    details = r.get("training_details", {})
    for d in DATASETS:
        pm, pd = details.get(d, {}).get("pmnn", {}), details.get(d, {}).get("pmdrnn", {})
        a, b = pd.get("train_free_running"), pm.get("train_free_running")
        va, vb = pd.get("validation"), pm.get("validation")
        if a is not None and b is not None:
            out.append(
                f"Free-running on {d} (as deployed): PMDRNN {a:.4g} vs PMNN {b:.4g} on the training "
                f"trajectories"
                + (f", {va:.4g} vs {vb:.4g} on validation" if va is not None and vb is not None else "")
                + (
                    ": PMDRNN stays better when it feeds back its own outputs."
                    if a < b and (va is None or vb is None or va < vb)
                    else ": PMDRNN is NOT better once it feeds back its own outputs (teacher forcing "
                    "hides the error its recurrence accumulates)."
                    if a >= b
                    else ": better on training trajectories but NOT on validation (overfitting the few episodes)."
                )
            )
    for d in DATASETS:
        out.extend(_generalisation(d, details.get(d, {})))
    for d, row in (r.get("datasets") or {}).items():
        share = row.get("target_coupling_first_second_share") or []
        spiky = [axis for axis, v in zip("xyz", share) if v is not None and math.isfinite(v) and v > 0.5]
        if spiky:
            out.append(
                f"Data ({d}): most of the target coupling's energy in {', '.join(spiky)} lies in the first "
                "second of the pass ("
                + ", ".join(f"{axis} {100 * v:.0f} %" for axis, v in zip("xyz", share) if axis in spiky)
                + "): a start transient, not the correction of the perturbation. The target formula "
                "assumes the corrected and nominal runs start at rest, and a few micrometres of "
                "difference in the first step, times tau^2/dt^2, give a spike that dominates the "
                "sum-of-squares loss and the normalising scale. A smoothing filter fitted over the "
                "first window keeps it; computing the target without the rest-start assumption, or "
                "leaving the first samples out of the loss and the scale, is the fix to try."
            )
        # Noise is judged away from the ends of the pass, where a start transient cannot pose as noise.
        rough = row.get("target_coupling_inner_roughness") or row.get("target_coupling_roughness") or []
        noisy = [axis for axis, v in zip("xyz", rough) if v is not None and math.isfinite(v) and v > 0.5]
        if noisy:
            out.append(
                f"Data ({d}): the target coupling's {', '.join(noisy)} channel(s) are noise-like (roughness "
                + ", ".join(f"{axis} {v:.2f}" for axis, v in zip("xyz", rough) if axis in noisy)
                + "; white noise is about 1.4): no feedback model can predict them from dF, and the error "
                f"measure weights each channel equally, so they put a floor of about {len(noisy)}/3 under "
                "the normalised training and validation errors (and a model fitting them injects noise "
                "into the closed loop). Its RMS away from the ends is "
                + ", ".join(
                    f"{axis} {v:.2f}"
                    for axis, v in zip("xyz", row.get("target_coupling_inner_rms") or [])
                    if axis in noisy
                )
                + ": with a per-channel scale (training's target_scale 'channel') such a channel's noise "
                "would weigh like the other channels' signal; the default common scale (the paper's plain "
                "sum of squares) weighs it by its size. The paper's targets (real demonstrations) are not "
                "published, so whether its data had this is unknown."
            )
        fit = row.get("normal_coupling_fit") or {}
        if fit.get("static") and fit.get("lead"):
            st, ld = fit["static"], fit["lead"]
            out.append(
                f"Data ({d}): the normal target coupling follows the force error with a lead: C_z = "
                f"{st['kp']:.3g} dF_z explains {100 * st['r2']:.0f} % of its variance, C_z = {ld['kp']:.3g} dF_z "
                f"+ {ld['kd']:.3g} s x d(dF_z)/dt {100 * ld['r2']:.0f} % (least squares over the perturbed "
                "episodes, ends left out). The DMP's transformation system lags a coupling by about a "
                "second at tau = 25 s, so the correction must lead the error: this is the temporal "
                "structure a recurrent model can represent and a feed-forward map of dF cannot "
                "(experiments/coupling_dynamics.py runs both hand-fitted maps in closed loop)."
            )
    epochs = sorted({a.get("epochs") for d in details.values() for a in d.values() if a.get("epochs")})
    if epochs and max(epochs) < PAPER["epochs"]:
        out.append(
            f"Training length: {', '.join(map(str, epochs))} epochs instead of the paper's "
            f"{PAPER['epochs']} (a reduced run); errors may not have converged."
        )
    losses = sorted({a.get("loss") for d in details.values() for a in d.values() if a.get("loss")})
    out.append(
        "Absolute training errors are not comparable with the paper's: the paper's error is a sum of "
        "squares over its own (unpublished) real-robot data and scaling; ours is "
        + (f"'{losses[0]}'" if len(losses) == 1 else "the trainer's loss")
        + " over simulated episodes. Compare the PMDRNN/PMNN ratios."
    )

    rm, rf = r["force_rmse_n"], r["force_rmse_first_half_n"]
    if rm.get("pmnn") is not None and rm.get("pmdrnn") is not None:
        n_env = len(r["held_out_environments"])
        order = sorted((c for c in CONTROLLERS if rm.get(c) is not None), key=lambda c: rm[c])
        out.append(
            "Closed loop, mean force RMSE over "
            f"{n_env} held-out environment(s), best first: " + ", ".join(f"{c} {rm[c]:.2f} N" for c in order) + "."
        )
        if rm["pmdrnn"] < rm["pmnn"]:
            out.append(
                f"PMDRNN-DMP tracks the force better than PMNN-DMP, as in the paper: {rm['pmdrnn']:.2f} vs "
                f"{rm['pmnn']:.2f} N ({_pct_lower(rm['pmdrnn'] / rm['pmnn']):.0f} % lower; paper 19.7 %); "
                f"PMDRNN won in {r['checks']['pmdrnn_beats_pmnn_environments']} environments."
            )
        else:
            out.append(
                f"PMDRNN-DMP does NOT track the force better than PMNN-DMP here: {rm['pmdrnn']:.2f} vs "
                f"{rm['pmnn']:.2f} N (paper: 1.47 vs 1.83 N); PMDRNN won in "
                f"{r['checks']['pmdrnn_beats_pmnn_environments']} environments."
            )
        if rf.get("pmdrnn") is not None and rf.get("pmnn") is not None:
            whole_gain = _pct_lower(rm["pmdrnn"] / rm["pmnn"])
            first_gain = _pct_lower(rf["pmdrnn"] / rf["pmnn"])
            out.append(
                f"First half of the pass: PMDRNN {rf['pmdrnn']:.2f} N vs PMNN {rf['pmnn']:.2f} N "
                f"({first_gain:.0f} % lower vs {whole_gain:.0f} % over the whole pass; the paper found "
                f"the advantage larger in the first half, 29.4 % vs 19.7 %): "
                + ("the same pattern." if first_gain > whole_gain and first_gain > 0 else "not the same pattern.")
            )
        if rm.get("none") is not None:
            if rm["pmnn"] < rm["none"] and rm["pmdrnn"] < rm["none"]:
                out.append(
                    f"Both learned feedback models improve on the nominal skill without feedback ({rm['none']:.2f} N)."
                )
            else:
                worse = [c for c in ("pmnn", "pmdrnn") if rm[c] >= rm["none"]]
                out.append(
                    f"{' and '.join(ARCH_LABELS[c] for c in worse)} {'do' if len(worse) > 1 else 'does'} NOT improve on the nominal skill "
                    f"without feedback ({rm['none']:.2f} N): the learned coupling does not correct the "
                    f"perturbation in closed loop."
                )
        if rm.get("linear") is not None:
            out.append(
                f"Linear feedback (not in the paper's comparison): {rm['linear']:.2f} N"
                + (", better than both networks." if rm["linear"] < min(rm["pmnn"], rm["pmdrnn"]) else ".")
            )
        if rm.get("force_pi") is not None:
            best = min(rm["pmnn"], rm["pmdrnn"])
            out.append(
                f"Direct force PI (the demonstrator's controller, not in the paper): {rm['force_pi']:.2f} N, "
                + (
                    "better than the learned feedback: in this simulation a force controller tracks the "
                    "desired force more closely than a learned DMP coupling."
                    if rm["force_pi"] < best
                    else "worse than the best learned feedback model."
                )
            )
        out.append(
            "Why a better fit need not track better: every model learns from open-loop pairs (the nominal "
            "run's dF, the demonstrator's C), while deployed its own coupling shrinks the dF it reads. "
            "Through the DMP's transformation system (C = alpha beta dy + alpha tau dy' + tau^2 dy'') a "
            "map exact on those pairs closes a loop of gain about 1 at low frequency, so it can at most "
            "halve the error; none of them has the integral action of the force PI. Training on "
            "closed-loop-consistent pairs (r dF, C) (TrainingConfig.experimental.closed_loop_residual r < 1, not the "
            "paper's) moves that fixed point to C*/(1 + r); fine-tuning in a linear surrogate of the "
            "loop (TrainingConfig.experimental.surrogate, BPTT of the normal force error the model leaves, not the "
            "paper's either) trains on the closed-loop objective itself; ablations with them are "
            "listed under Training variants when they were run."
        )
        out += _variant_comparison(r.get("ablations") or {})
        pm_abs = PAPER["force_rmse_n"]
        out.append(
            f"Absolute RMSEs differ from the paper's ({pm_abs['pmnn']} / {pm_abs['pmdrnn']} N) because the "
            f"environment is a simulated hydroelastic felt wheel with sampled workpiece perturbations, "
            f"not the paper's real UR16e and workpiece; the desired force profile is this run's "
            f"demonstration's F_expected."
        )
    else:
        out.append("Closed loop: PMNN/PMDRNN force RMSE not measured (missing logs).")
    q = cfg.get("quick")
    if q:
        out.append(
            "This is a --quick run: fewer episodes and epochs than the full reproduction; numbers are indicative only."
        )
    return out


def _variant_comparison(ablations: dict) -> list[str]:
    """Which training variants (analysis/ablation.py) have PMDRNN-DMP tracking better than
    PMNN-DMP, on average and seed by seed: the paper's closed-loop claim, variant by variant."""
    better, worse = [], []
    for name, a in ablations.items():
        s = a.get("summary") or {}
        pd, pm = s.get("pmdrnn") or {}, s.get("pmnn") or {}
        if not (pd.get("force_rmse_n") and pm.get("force_rmse_n")):
            continue
        seeds = sorted(set(pd.get("seeds", {})) & set(pm.get("seeds", {})))
        wins = sum(pd["seeds"][k]["force_rmse_n"] < pm["seeds"][k]["force_rmse_n"] for k in seeds)
        text = (
            f"{name} ({pd['force_rmse_n']['mean']:.2f} vs {pm['force_rmse_n']['mean']:.2f} N, "
            f"better on {wins} of {len(seeds)} seeds)"
        )
        (better if pd["force_rmse_n"]["mean"] < pm["force_rmse_n"]["mean"] else worse).append(text)
    if not (better or worse):
        return []
    return [
        f"Training variants (mean over training seeds): PMDRNN-DMP tracks better than PMNN-DMP in "
        f"{'; '.join(better) or 'none'}; not in {'; '.join(worse) or 'none'}."
    ]


def _generalisation(dataset: str, archs: dict) -> list[str]:
    """How far the networks' fit carries to trajectories they were not trained on."""
    nets = {a: archs[a] for a in ("pmnn", "pmdrnn") if archs.get(a, {}).get("validation") is not None}
    if not nets:
        return []
    parts = [
        f"{ARCH_LABELS[a]} {x['validation']:.3g} (training {x['train']:.3g}"
        + (f", {x['n_parameters']} parameters" if x.get("n_parameters") else "")
        + ")"
        for a, x in nets.items()
    ]
    n = next((x.get("n_train_episodes") for x in nets.values() if x.get("n_train_episodes")), None)
    lin = archs.get("linear", {})
    text = (
        f"Generalisation ({dataset}): free-running validation error "
        + ", ".join(parts)
        + (f" from {n} training episodes" if n else "")
    )
    if lin.get("validation") is not None:
        text += f"; linear feedback {lin['validation']:.3g}" + (
            f" (ridge {lin['ridge']:.0e}, chosen on the validation episodes)" if lin.get("ridge") else ""
        )
    worst = max(x["validation"] for x in nets.values())
    if worst > 1.0:
        text += (
            ". An error above 1 is worse than predicting C = 0: the networks fit their training "
            "environments almost exactly and do not carry that fit to new ones (too few environments "
            "for the parameters); in closed loop they apply a memorised, phase-keyed correction."
        )
    elif lin.get("validation") is not None and lin["validation"] < min(x["validation"] for x in nets.values()):
        text += ": the linear map generalises better than either network on this data."
    else:
        text += "."
    return [text]


def render_markdown(r: dict) -> str:
    """report.md from the report dict."""
    L = []
    cfg = r.get("config") or {}
    L.append("# Reproduction report: PMDRNN vs PMNN force-feedback polishing skills\n")
    L.append(
        f"Run directory `{r['run_dir']}`" + (" (quick run)" if cfg.get("quick") else "") + ". "
        'Paper: Wang et al., "Adaptive Tuning of Robotic Polishing Skills based on Force Feedback '
        'Model" (real UR16e). Here: Drake simulation (UR16e, hydroelastic felt wheel, aluminium plate).\n'
    )
    effects = r.get("station_effects")
    if effects is not None:
        scenario = cfg.get("scenario") or "models/scenarios/nominal.yaml"
        L.append(
            f"Scenario `{scenario}`"
            + (f" with `{'`, `'.join(cfg['scenario_overrides'])}`" if cfg.get("scenario_overrides") else "")
            + ": "
            + (
                "; ".join(effects) + f". Not simulated: {NOT_SIMULATED}."
                if effects
                else "the ideal station (quasi-static felt, round wheel, ideal F/T sensor, no latency)."
            )
            + "\n"
        )

    data = r.get("datasets") or {}
    if data:
        L.append("## Data\n")
        L.append(
            "Training episodes per dataset (each: the nominal skill without feedback and the force-tracking "
            "demonstrator in one perturbed environment; the target coupling is the demonstrator's "
            "correction under the nominal skill). Force RMSEs are means over the perturbed episodes.\n"
        )
        L.append(
            "Target coupling C per channel x, y, z: RMS and roughness (RMS of the sample-to-sample change "
            "over the RMS: about 1.4 for white noise, well below 1 for a signal smooth at 50 Hz).\n"
        )
        L.append(
            "| dataset | episodes | nominal-environment episodes | seeds | nominal skill's force RMSE [N] | demonstrator's force RMSE [N] | C RMS x, y, z | C roughness x, y, z | without first/last second: C RMS, roughness | share of C energy in the first second |"
        )
        L.append("|---|---|---|---|---|---|---|---|---|---|")
        for d, row in data.items():
            L.append(
                f"| {DATASET_LABELS[d]} | {row['episodes']} | {row['nominal_episodes']} | {_seed_range(row['seeds'])} | "
                f"{_fmt(row['nominal_run_force_rmse_n'], 2)} | {_fmt(row['demonstrator_force_rmse_n'], 2)} | "
                f"{', '.join(_fmt(v, 2) for v in row['target_coupling_rms'])} | "
                f"{', '.join(_fmt(v, 2) for v in row['target_coupling_roughness'])} | "
                f"{', '.join(_fmt(v, 2) for v in row.get('target_coupling_inner_rms', []))}; "
                f"{', '.join(_fmt(v, 2) for v in row.get('target_coupling_inner_roughness', []))} | "
                f"{', '.join(_fmt(100 * v, 0) + ' %' for v in row.get('target_coupling_first_second_share', []))} |"
            )
        L.append("")

    L.append("## Training error (paper Fig. 6)\n")
    L.append(
        'Errors after the last epoch, in the trainer\'s measure (below). "Training" is '
        "teacher-forced (PMDRNN reads the target C_{t-1}, C_{t-2}: the loss curve of Fig. 6, the "
        'paper\'s measure); "free-running" feeds the model its own outputs, as in closed loop. '
        "Validation: whole held-out training trajectories, free-running.\n"
    )
    L.append(
        "| dataset | model | training error | training, free-running | validation, free-running | epochs | paper |"
    )
    L.append("|---|---|---|---|---|---|---|")
    for d in DATASETS:
        for a in ("pmnn", "pmdrnn", "linear"):
            det = r["training_details"].get(d, {}).get(a)
            if det is None:
                continue
            paper = PAPER["training_error"][d].get(a)
            L.append(
                f"| {DATASET_LABELS[d]} | {ARCH_LABELS[a]} | {_fmt(det['train'], 4)} | "
                f"{_fmt(det['train_free_running'], 4)} | {_fmt(det['validation'], 4)} | {det['epochs']} | "
                f"{_fmt(paper, 3) if paper else '-'} |"
            )
    L.append("")
    L.append("| dataset | PMDRNN / PMNN measured | reduction measured | PMDRNN / PMNN paper | reduction paper |")
    L.append("|---|---|---|---|---|")
    for d in DATASETS:
        m = r["training_error_ratio_pmdrnn_over_pmnn"][d]
        p = r["paper"]["training_error_ratio_pmdrnn_over_pmnn"][d]
        L.append(f"| {d} | {_fmt(m, 3)} | {_fmt(_pct_lower(m), 0)} % | {p:.3f} | {100 * (1 - p):.0f} % |")
    losses = sorted({a.get("loss") for d in r["training_details"].values() for a in d.values() if a.get("loss")})
    if losses:
        L.append(f"\nError definition (from the trainer): {'; '.join(losses)}.")
    L.append("\n![training curves](figures/training_curves.png)\n")

    L.append("## Closed-loop force tracking (paper Fig. 7)\n")
    L.append(
        f"Normal contact force RMSE against the desired force F_expected, mean over the "
        f"{len(r['held_out_environments'])} held-out environment(s); the learned models are the ones "
        f'trained on {r.get("closed_loop_dataset")}. "First half": before the middle of the pass '
        f"(the paper's first 12.5 s of a 25 s pass).\n"
    )
    L.append("| controller | RMSE [N] | RMSE first half [N] | paper RMSE [N] | paper first 12.5 s [N] |")
    L.append("|---|---|---|---|---|")
    for c in CONTROLLERS:
        L.append(
            f"| {CONTROLLER_LABELS[c]} | {_fmt(r['force_rmse_n'].get(c), 3)} | "
            f"{_fmt(r['force_rmse_first_half_n'].get(c), 3)} | {_fmt(PAPER['force_rmse_n'].get(c), 2)} | "
            f"{_fmt(PAPER['force_rmse_first_half_n'].get(c), 2)} |"
        )
    rr, pr = r["force_rmse_ratio_pmdrnn_over_pmnn"], r["paper"]["force_rmse_ratio_pmdrnn_over_pmnn"]
    L.append("")
    L.append("| PMDRNN / PMNN | measured | reduction measured | paper | reduction paper |")
    L.append("|---|---|---|---|---|")
    for k, name in (("whole", "whole pass"), ("first_half", "first half")):
        L.append(
            f"| {name} | {_fmt(rr[k], 3)} | {_fmt(_pct_lower(rr[k]), 0)} % | {pr[k]:.3f} | {100 * (1 - pr[k]):.1f} % |"
        )
    L.append("\nPer held-out environment, RMSE whole pass / first half [N]:\n")
    L.append("| environment | " + " | ".join(CONTROLLERS) + " |")
    L.append("|---|" + "---|" * len(CONTROLLERS))
    for e, rows in r["per_environment"].items():
        cells = [
            f"{_fmt(rows[c]['force_rmse_n'], 2)} / {_fmt(rows[c]['force_rmse_first_half_n'], 2)}" if c in rows else "-"
            for c in CONTROLLERS
        ]
        L.append(f"| {e} | " + " | ".join(cells) + " |")
    extra = r.get("closed_loop_metrics_mean") or {}
    if extra:
        L.append(
            "\nOther closed-loop numbers (mean over the held-out environments): mean signed force error "
            "(> 0: pressing too hard), largest force error, time out of contact, real-time factor "
            "of the simulation.\n"
        )
        L.append("| controller | mean error [N] | max error [N] | contact lost [s] | real-time factor |")
        L.append("|---|---|---|---|---|")
        for c in CONTROLLERS:
            m = extra.get(c, {})
            L.append(
                f"| {CONTROLLER_LABELS[c]} | {_fmt(m.get('force_mean_error_n'), 2)} | "
                f"{_fmt(m.get('force_max_error_n'), 2)} | {_fmt(m.get('contact_lost_s'), 2)} | "
                f"{_fmt(m.get('real_time_factor'), 2)} |"
            )
    L.append("")
    for name, rel in r["figures"].items():
        if name.startswith("force_tracking"):
            L.append(f"![{name}]({rel})\n")

    cd = r.get("coupling_dynamics")
    if cd and cd.get("mean_force_rmse_n"):
        fit, mean = cd["fit"], cd["mean_force_rmse_n"]
        L.append("## Does the correction need dynamics? (experiments/coupling_dynamics.py)\n")
        L.append(
            f"Two hand-fitted normal couplings, least squares on {cd.get('dataset')}'s perturbed episodes: "
            f"static C_z = {fit['static']['kp']:.3g} dF_z (r2 {fit['static']['r2']:.2f}) and lead C_z = "
            f"{fit['lead']['kp']:.3g} dF_z + {fit['lead']['kd']:.3g} s d(dF_z)/dt (r2 {fit['lead']['r2']:.2f}), "
            "run in closed loop on the same held-out environments. Mean force RMSE [N]:\n"
        )
        names = [n for n in ("none", "static", "lead", "linear", "pmnn", "pmdrnn", "force_pi") if n in mean]
        L.append("| " + " | ".join(names) + " |")
        L.append("|" + "---|" * len(names))
        L.append("| " + " | ".join(_fmt(mean[n], 2) for n in names) + " |")
        L.append(
            "\nStatic stands for what a memoryless map of dF can do (PMNN's class), lead for what reading "
            "dF's history adds (within PMDRNN's class).\n"
        )

    ablations = r.get("ablations") or {}
    if ablations:
        L.append("## Training variants (analysis/ablation.py)\n")
        L.append(
            "The feedback models retrained with other data, settings or training seeds and run on the same "
            "held-out environments; mean over seeds [min, max]. Each variant's own table: "
            "ablation/NAME/ablation.md.\n"
        )
        L.append(
            "| variant | episodes | epochs | overrides | seeds | model | force RMSE [N] | first half [N] | validation error |"
        )
        L.append("|---|---|---|---|---|---|---|---|---|")

        def spread(x, digits):
            return "-" if not x else f"{x['mean']:.{digits}f} [{x['min']:.{digits}f}, {x['max']:.{digits}f}]"

        for name, a in ablations.items():
            meta = a.get("meta", {})
            for arch, row in (a.get("summary") or {}).items():
                L.append(
                    f"| {name} | {meta.get('episodes', '-')} | {meta.get('epochs', '-')} | `{meta.get('overrides') or '-'}` | "
                    f"{len(row.get('seeds', {}))} | {ARCH_LABELS.get(arch, arch)} | "
                    f"{spread(row.get('force_rmse_n'), 2)} | {spread(row.get('force_rmse_first_half_n'), 2)} | "
                    f"{spread(row.get('val_error'), 3)} |"
                )
        L.append("")

    for name, text in (r.get("diagnostics") or {}).items():
        L.append(f"## {DIAGNOSTICS[name]}\n")
        L.append(text.rstrip() + "\n")

    rm = r.get("removal")
    if rm:
        L.append("## Material removal (Preston, issue 20)\n")
        ref = rm.get("reference")
        L.append(
            "Preston removal dh/dt = k_p p v on the plate, per controller, mean over the held-out "
            "environments: the removed volume, the coefficient of variation of the depth along the "
            "track's centreline (lower is more even), and the depth error against the nominal skill's "
            "removal in the nominal environment "
            + (
                f"(`{ref}`)"
                if ref
                else "(absent: rerun `drake-polish reproduce` on this run: its `nominal` stage makes it)"
            )
            + ", the RMS of the depth difference over its RMS; the same after the environment's rigid "
            f"shift (within +-{ALIGN_SHIFT_M * 1e3:g} mm, the one that best fits the nominal skill's "
            "track there: the plate's offset under the path, the same for every controller); and "
            "after each map's own best shift (which also forgives a controller's lag along the path).\n"
        )
        L.append(
            "| controller | volume [mm^3] | centreline CoV | depth error | after the environment's shift "
            "| after its own best shift |"
        )
        L.append("|---|---|---|---|---|---|")
        for c, row in rm["mean"].items():
            vol = row["volume_m3"]
            L.append(
                f"| {CONTROLLER_LABELS.get(c, c)} | {_fmt(vol * 1e9 if vol is not None else None, 4)} | "
                f"{_fmt(row['centreline_cov'], 3)} | {_fmt(row['depth_error_rel'], 3)} | "
                f"{_fmt(row.get('depth_error_env_shifted_rel'), 3)} | {_fmt(row.get('depth_error_shifted_rel'), 3)} |"
            )
        L.append("")
        for name, rel in r["figures"].items():
            if name.startswith("removal_profiles"):
                L.append(f"![{name}]({rel})\n")

    L.append("## Held-out environments\n")
    L.append(
        "Perturbed environments no training episode used (their seeds are disjoint from every "
        "training episode's seed).\n"
    )
    L.append("| id | seed | perturbation |")
    L.append("|---|---|---|")
    for env in r["held_out_environments"]:
        L.append(f"| {env['id']} | {env.get('seed')} | {_perturbation_text(env.get('perturbation', {}))} |")
    seeds = r.get("training_seeds") or {}
    if seeds:
        L.append("\nTraining episode seeds: " + "; ".join(f"{d}: {_seed_range(s)}" for d, s in seeds.items()) + ".")
    L.append("")

    L.append("## Checks against the paper's claims\n")
    for k, v in r["checks"].items():
        L.append(f"- {k}: {v}")
    L.append("")

    L.append("## What differs from the paper and why\n")
    for line in r["differences"]:
        L.append(f"- {line}")
    L.append("")

    timings = r.get("timings_s") or {}
    if timings:
        L.append("## Timings\n")
        L.append("| stage | wall time [s] |")
        L.append("|---|---|")
        order = ["demonstrate", "collect", "train", "evaluate", "report"]
        for k in sorted(timings, key=lambda k: (order.index(k) if k in order else len(order), k)):
            L.append(f"| {k} | {_fmt(timings[k], 1)} |")
        L.append("")

    L.append("## How this was made\n")
    L.append(
        "The configuration of this run (`reproduce.yaml`) and the nominal scenario (`scenario.yaml`) "
        "are in the run directory, and every held-out environment's scenario is under `eval/<env>/`. "
        "Rebuild this report from the artefacts with `python analysis/report.py " + r["run_dir"] + "`.\n"
    )
    if r.get("config_yaml"):
        L.append("```yaml")
        L.append(r["config_yaml"].rstrip())
        L.append("```\n")
    return "\n".join(L)


def _seed_range(seeds) -> str:
    seeds = sorted(int(s) for s in seeds)
    if not seeds:
        return "none"
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])
    return ", ".join(map(str, seeds))


def _perturbation_text(p: dict) -> str:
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


def _rms_and_roughness(chunks) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel RMS of the stacked chunks, and roughness = RMS of the sample-to-sample
    change (within each chunk) over that RMS."""
    rms = np.sqrt(np.mean(np.concatenate(chunks) ** 2, axis=0))
    diff = np.concatenate([np.diff(c, axis=0) for c in chunks])
    return rms, np.sqrt(np.mean(diff**2, axis=0)) / np.maximum(rms, 1e-12)


def _fmt(v, digits) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}" if digits > 0 else f"{v:.0f}"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_figure(fig, out: Path) -> None:
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120)
