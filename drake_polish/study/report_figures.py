"""The report's figures, drawn from its data (study/report_data.py): the paper's Fig. 6
(training curves), Fig. 7 (force tracking on a held-out environment) and the removal
profiles along the track, as PNGs under RUN/figures/."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.fileio import atomic_path
from drake_polish.sim.removal import centreline, load_removal
from drake_polish.study.layout import CLOSED_LOOP_METHODS, DATASETS, RunLayout, split_controller
from drake_polish.study.report_data import (
    ARCH_LABELS,
    DATASET_LABELS,
    controller_label,
    force_rmse,
    perturbation_text,
    read_force_log,
    training_curves,
)


def plot_training_curves(run_dir: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """The paper's Fig. 6: error against epoch, PMNN and PMDRNN (train solid, validation
    dashed, log scale), one panel per dataset. Returns the PNG's path."""
    plt = pyplot()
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
    save_figure(fig, out)
    plt.close(fig)
    return out


def plot_force_tracking(
    run_dir: str | os.PathLike, env_id: str | None = None, out: str | os.PathLike | None = None
) -> Path:
    """The paper's Fig. 7 on one held-out environment (the first one by default): desired
    and actual normal force against time for each controller, the first half shaded, the
    RMSEs in the legend. Returns the PNG's path."""
    plt = pyplot()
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
    for controller in layout.controllers():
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
        # <arch>_<method>: its arch's colour, a solid line
        color, ls = styles.get(controller) or (styles.get(split_controller(controller)[0], (None, "-"))[0], "-")
        ax.plot(
            f["t"],
            f["actual"],
            color=color,
            linestyle=ls,
            linewidth=1.2,
            label=f"{controller_label(controller)}: RMSE {r['force_rmse_n']:.2f} N, "
            f"first half {r['force_rmse_first_half_n']:.2f} N",
        )
    if window is not None:
        ax.axvspan(window[0], window[1], color="0.9", zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normal contact force [N]")
    ax.set_title(
        f"Force tracking on held-out environment {env_id} (paper Fig. 7; first half shaded)\n"
        f"{perturbation_text(env.get('perturbation', {}))}",
        fontsize=9,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    save_figure(fig, out)
    plt.close(fig)
    return out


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
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    for c in layout.controllers():
        path = layout.eval_dir(env_id, c) / "removal.npz"
        if not path.is_file():
            continue
        rec = load_removal(path)
        s, xy = centreline(rec.path(), rec.grid.cell)
        ax.plot(s * 1e3, rec.grid.sample(xy) * 1e9, lw=0.8, label=controller_label(c))
    ax.set_xlabel("arc length along the centreline (mm)")
    ax.set_ylabel("removed depth (nm)")
    ax.set_title(f"Preston removal along the track, {env_id}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out) if out is not None else layout.figure(f"removal_profiles_{env_id}")
    save_figure(fig, out)
    plt.close(fig)
    return out


def figure_paths(layout: RunLayout, envs: dict) -> dict:
    paths = {"training_curves": layout.figure("training_curves")}
    for env in envs["environments"]:
        paths[f"force_tracking_{env['id']}"] = layout.figure(f"force_tracking_{env['id']}")
        paths[f"removal_profiles_{env['id']}"] = layout.figure(f"removal_profiles_{env['id']}")
    for method in CLOSED_LOOP_METHODS:  # the closed-loop stage's learning curves, where run
        paths[f"closed_loop_{method}"] = layout.figure(f"closed_loop_{method}")
    return paths


def pyplot():
    """matplotlib.pyplot on the Agg back end (no display here): every figure of a study."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out: Path) -> None:
    """The figure as a PNG at 120 dpi, written atomically."""
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=120)
