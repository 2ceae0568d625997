"""Which force-error channels do the feedback models act on? A small offset on one dF channel
at a time, and how much the normal coupling C_z changes.

    .venv/bin/python experiments/input_sensitivity.py runs/full [--models DIR]
        [--archs linear pmnn pmdrnn] [--offset 0.01 0.001] [--out DIR]

For a `drake-polish reproduce` run directory: each model DIR/ARCH.pt (default DIR: the
closed-loop models, RUN/models/dataset1 unless the run used another closed_loop_dataset; an
ablation's RUN/ablation/NAME/seed_K) runs open
loop (its numpy inference, as deployed) on the force error dF of every held-out environment's
nominal run (RUN/eval/<env>/none/log.npz), once as logged and once per channel with a constant
offset added (--offset: N on fx, fy, fz and N m on tx, ty, tz; default 0.01 N, 0.001 N m, a
few counts of a 6-axis F/T sensor). Reported per channel: the RMS change of C_z over the
pass, relative to the RMS of C_z, mean over the environments. A physically plausible map acts
mostly through fz (and the friction forces that follow it); in this simulation the tcp
torques barely vary (about 1e-3 N m), so a model that reacts strongly to a 1e-3 N m offset
is keyed on them, as on a fingerprint of its training episodes, and on a real sensor their
noise would drive its coupling. Writes OUT/input_sensitivity.json and .md (the table, which
the run's report includes) and prints the table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drake_polish.errors import exit_code
from drake_polish.fileio import write_json, write_text
from drake_polish.study.layout import RunLayout

CHANNELS = ("fx", "fy", "fz", "tx", "ty", "tz")


def relative_change(model, dF: np.ndarray, phase: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(6,): RMS of the change of C_z with offsets[j] added to channel j of dF (T, 6), over
    the RMS of C_z; phase (T, 2) [s, u]."""
    s, u = phase[None, :, 0], phase[None, :, 1]
    ref = model.rollout(dF[None], s, u)[0, :, 2]
    scale = max(float(np.sqrt(np.mean(ref**2))), 1e-12)
    out = np.empty(6)
    for j in range(6):
        shifted = dF.copy()
        shifted[:, j] += offsets[j]
        out[j] = np.sqrt(np.mean((model.rollout(shifted[None], s, u)[0, :, 2] - ref) ** 2)) / scale
    return out


def main(argv=None) -> int:
    return exit_code("input_sensitivity", _main, argv)


def _main(argv) -> int:
    from drake_polish.feedback.inference import load_feedback

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="a reproduce run directory (models/, eval/<env>/none/log.npz)")
    p.add_argument("--models", type=Path, default=None, help="directory of ARCH.pt (default: the closed-loop models)")
    p.add_argument("--archs", nargs="+", default=["linear", "pmnn", "pmdrnn"])
    p.add_argument(
        "--offset",
        type=float,
        nargs=2,
        default=[0.01, 0.001],
        metavar=("N", "NM"),
        help="offset on each force channel [N] and each torque channel [N m]",
    )
    p.add_argument("--out", type=Path, default=None, help="output directory (default RUN/input_sensitivity)")
    args = p.parse_args(argv)
    layout = RunLayout(args.run)
    runs = layout.nominal_runs()
    offsets = np.repeat(np.asarray(args.offset, dtype=float), 3)
    models = args.models or layout.root / "models" / layout.closed_loop_dataset()
    result = {"models_dir": str(models), "offsets": offsets.tolist(), "environments": list(runs), "models": {}}
    for arch in args.archs:
        model = load_feedback(models / f"{arch}.pt", arch=arch)
        per_env = np.array([relative_change(model, dF, phase, offsets) for dF, phase in runs.values()])
        result["models"][arch] = {"per_environment": per_env.tolist(), "mean": per_env.mean(axis=0).tolist()}
    lines = [
        f"Relative change of C_z for an offset of {args.offset[0]:g} N on a force channel or "
        f"{args.offset[1]:g} N m on a torque channel (models {models}, mean over "
        f"{len(runs)} held-out nominal runs):",
        "",
        "| model | " + " | ".join(CHANNELS) + " |",
        "|---" * 7 + "|",
    ]
    for arch, r in result["models"].items():
        lines.append(f"| {arch} | " + " | ".join(f"{v:.3f}" for v in r["mean"]) + " |")
    out = args.out or args.run / "input_sensitivity"
    write_json(out / "input_sensitivity.json", result)
    write_text(out / "input_sensitivity.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
