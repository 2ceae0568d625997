"""Is the linear closed-loop surrogate (drake_polish/feedback/surrogate.py) right? Checked
against a reproduction's Drake closed-loop logs.

    .venv/bin/python experiments/surrogate_check.py runs/full [--models DIR]
        [--archs linear pmnn pmdrnn] [--out DIR]

For a `drake-polish reproduce` run directory: identifies the force response K_G from all the
episodes of the closed-loop dataset (RUN/dataset1 unless the run used another; the held-out
environments are none of them), with the skill's alpha_p and alpha_s (RUN/scenario.yaml) and
tau (the episodes' phase), then for every held-out environment and model DIR/ARCH.pt
(default: the closed-loop models, RUN/models/<that dataset>) compares the normal force error of the Drake
run (RUN/eval/<env>/<arch>/log.npz) with
- "replayed": the nominal run's dF (RUN/eval/<env>/none/log.npz) plus the surrogate's response
  to the coupling the Drake run logged: tests the response model alone, open loop;
- "surrogate loop": the model run in the surrogate loop on the nominal run's dF (with the
  fine-tune's default delay): what the surrogate fine-tune optimises.
All are RMS of dF_z over the pass [N]. Writes OUT/surrogate_check.json and .md (the table,
which the run's report includes) and prints the table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError, exit_code
from drake_polish.fileio import write_json, write_text
from drake_polish.study.layout import RunLayout


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def main(argv=None) -> int:
    return exit_code("surrogate_check", _main, argv)


def _main(argv) -> int:
    import torch

    from drake_polish.data.datasets import load_episodes
    from drake_polish.feedback import surrogate as sg
    from drake_polish.feedback.checkpoint import load_checkpoint
    from drake_polish.feedback.config import SurrogateConfig
    from drake_polish.scenario import load_scenario

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="a reproduce run directory (datasets, models/, eval/)")
    p.add_argument("--models", type=Path, default=None, help="directory of ARCH.pt (default: the closed-loop models)")
    p.add_argument("--archs", nargs="+", default=["linear", "pmnn", "pmdrnn"])
    p.add_argument("--out", type=Path, default=None, help="output directory (default RUN/surrogate_check)")
    args = p.parse_args(argv)
    layout = RunLayout(args.run)
    nominal_runs = layout.nominal_runs()
    closed_loop = layout.closed_loop_dataset()
    dataset = layout.dataset(closed_loop)
    models = args.models or layout.root / "models" / closed_loop
    episodes = load_episodes(dataset)
    skill = load_scenario(layout.scenario).skill
    delay = SurrogateConfig().delay_samples
    checkpoints = {arch: load_checkpoint(models / f"{arch}.pt", arch=arch).double() for arch in args.archs}
    fit = sg.identify_from_episodes(episodes, skill.alpha_p, skill.alpha_s)
    K_G, r2, tau, dt, alpha = fit["K_G"], fit["r2"], fit["tau"], fit["dt"], skill.alpha_p
    rows = []
    for env, (nominal, phase) in nominal_runs.items():
        row = {"environment": env, "none": _rms(nominal[:, 2])}
        for arch, model in checkpoints.items():
            path = layout.eval_log(env, arch)
            if not path.is_file():
                raise InputError(path, "no closed-loop log of this controller: run the reproduction's evaluation")
            with np.load(path) as log:
                dF, C = np.asarray(log["dF"], dtype=float), np.asarray(log["coupling"], dtype=float)
            n = min(len(dF), len(nominal))
            replayed = nominal[:n] + sg.dmp_response(C[:n], tau, alpha, dt) @ K_G
            G = model.phase_modulation(phase[None, :n, 0], phase[None, :n, 1])
            with torch.no_grad():
                loop, _ = sg.closed_loop(
                    model, torch.as_tensor(nominal[None, :n]), G, torch.as_tensor(K_G), tau, alpha, dt, delay
                )
            row[arch] = {
                "drake": _rms(dF[:n, 2]),
                "replayed": _rms(replayed[:, 2]),
                "replayed_error": _rms(replayed[:, 2] - dF[:n, 2]),
                "surrogate_loop": _rms(loop[0, :, 2].numpy()),
            }
        rows.append(row)
    result = {
        "K_G": K_G.tolist(),
        "r2": r2.tolist(),
        "tau": tau,
        "dt": dt,
        "alpha": alpha,
        "delay_samples": delay,
        "episodes": len(episodes),
        "models_dir": str(models),
        "rows": rows,
    }
    lines = [
        f"Force response identified from {len(episodes)} episodes of {dataset}: "
        f"K_G row z {np.round(K_G[2], 1).tolist()}, r2 per dF channel {np.round(r2, 3).tolist()}.",
        "",
        "RMS of dF_z [N] per held-out environment: Drake / replayed coupling through the surrogate "
        "(its error against Drake) / the model in the surrogate loop.",
        "",
        "| environment | none | " + " | ".join(checkpoints) + " |",
        "|---" * (2 + len(checkpoints)) + "|",
    ]
    for row in rows:
        cells = [
            f"{row[a]['drake']:.2f} / {row[a]['replayed']:.2f} ({row[a]['replayed_error']:.2f}) / "
            f"{row[a]['surrogate_loop']:.2f}"
            for a in checkpoints
        ]
        lines.append(f"| {row['environment']} | {row['none']:.2f} | " + " | ".join(cells) + " |")
    out = args.out or args.run / "surrogate_check"
    write_json(out / "surrogate_check.json", result)
    write_text(out / "surrogate_check.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
