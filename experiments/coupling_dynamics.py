"""Does the correction need dynamics? Two hand-fitted normal couplings in closed loop.

    .venv/bin/python experiments/coupling_dynamics.py runs/demo [--dataset dataset1]
        [--envs 2] [--out runs/demo/coupling_dynamics]

From a `drake-polish reproduce` run directory: fits report.normal_coupling_fit on the
dataset's perturbed episodes (C_z against dF_z, least squares) and runs the skill on the
run's held-out environments (eval/environments.json) with

  - static: C_z = kp dF_z (the best memoryless map of the normal force error),
  - lead:   C_z = kp dF_z + kd d(dF_z)/dt (the same plus the error's rate, a backward
            difference over one 50 Hz step: what a model reading dF's history can add),

C_x = C_y = 0, beside the run's own closed-loop results (none, PMNN, PMDRNN, ...). If lead
beats static clearly, the correction the demonstrations ask for has temporal structure that
a feed-forward map of dF (PMNN) cannot represent and a recurrent one (PMDRNN) can; whether
the learned PMDRNN captures it is then a question of data and training, not of the model
class. Writes OUT/coupling_dynamics.json and OUT/coupling_dynamics.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_polish.dmp import load_skill
from drake_polish.fileio import write_json, write_text
from drake_polish.scenario import load_scenario
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.study.layout import RunLayout
from drake_polish.study.report_data import normal_coupling_fit


class NormalLead:
    """C = [0, 0, kp dF_z + kd (dF_z - dF_z,prev) / period]: the interface of the numpy
    feedback models (feedback.inference), so it fills FeedbackCoupling's slot.
    State [dF_z,prev, started]: the rate is 0 at the first step."""

    arch = "normal_lead"
    state_size = 2

    def __init__(self, kp: float, kd: float = 0.0, period: float = 0.02):
        self.kp, self.kd, self.period = float(kp), float(kd), float(period)

    def initial_state(self, batch_shape=()) -> np.ndarray:
        return np.zeros(tuple(batch_shape) + (2,))

    def step(self, dF, s, u, state):
        f = np.asarray(dF, dtype=float)[..., 2]
        rate = np.where(state[..., 1] > 0, (f - state[..., 0]) / self.period, 0.0)
        C = np.zeros(f.shape + (3,))
        C[..., 2] = self.kp * f + self.kd * rate
        return C, np.stack([f, np.ones_like(f)], axis=-1)


def _fit(layout: RunLayout, dataset: str) -> dict:
    times, dFs, Cs = [], [], []
    for path in sorted(layout.dataset(dataset).glob("episode_*.npz")):
        meta = json.loads(path.with_suffix(".json").read_text())
        if meta.get("nominal"):
            continue
        with np.load(path) as ep:
            times.append(ep["t"]), dFs.append(ep["dF"]), Cs.append(ep["C"])
    if not Cs:
        raise SystemExit(f"{layout.dataset(dataset)}: no perturbed episodes")
    return normal_coupling_fit(times, dFs, Cs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir")
    ap.add_argument("--dataset", default="dataset1", help="the episodes to fit the maps on")
    ap.add_argument("--envs", type=int, default=0, help="only the first N held-out environments (0: all)")
    ap.add_argument("--out", default=None, help="output directory (default RUN/coupling_dynamics)")
    args = ap.parse_args(argv)
    layout = RunLayout(args.run_dir)
    out = Path(args.out) if args.out else layout.root / "coupling_dynamics"
    fit = _fit(layout, args.dataset)
    maps = {"static": NormalLead(fit["static"]["kp"]), "lead": NormalLead(fit["lead"]["kp"], fit["lead"]["kd"])}
    envs = layout.read_environments()["environments"]
    if args.envs > 0:
        envs = envs[: args.envs]
    skill = load_skill(layout.skill)
    results = {}
    for env in envs:
        env_id = env["id"]
        scenario = load_scenario(layout.env_scenario(env_id))
        row = {}
        for name, model in maps.items():
            _, m = simulate_polishing(scenario, skill, feedback=model, progress=False)
            row[name] = {"force_rmse_n": m["force_rmse_n"], "force_rmse_first_half_n": m["force_rmse_first_half_n"]}
            print(f"{env_id} {name}: force RMSE {m['force_rmse_n']:.3f} N", file=sys.stderr, flush=True)
        for controller in ("none", "linear", "pmnn", "pmdrnn", "force_pi"):
            path = layout.eval_metrics(env_id, controller)
            if path.is_file():
                m = json.loads(path.read_text())
                row[controller] = {
                    "force_rmse_n": m.get("force_rmse_n"),
                    "force_rmse_first_half_n": m.get("force_rmse_first_half_n"),
                }
        results[env_id] = row
    names = ["none", "static", "lead", "linear", "pmnn", "pmdrnn", "force_pi"]
    mean = {}
    for n in names:
        vals = [r[n]["force_rmse_n"] for r in results.values() if n in r and r[n]["force_rmse_n"] is not None]
        if len(vals) == len(results):
            mean[n] = float(np.mean(vals))
    write_json(
        out / "coupling_dynamics.json",
        {"dataset": args.dataset, "fit": fit, "per_environment": results, "mean_force_rmse_n": mean},
    )
    lines = [
        f"# Hand-fitted normal couplings in closed loop ({layout.root})\n",
        f"Fitted on {args.dataset} ({fit['samples']} samples): static C_z = {fit['static']['kp']:.4g} dF_z "
        f"(r2 {fit['static']['r2']:.3f}); lead C_z = {fit['lead']['kp']:.4g} dF_z + {fit['lead']['kd']:.4g} s "
        f"d(dF_z)/dt (r2 {fit['lead']['r2']:.3f}).\n",
        "Force RMSE [N] over the whole pass:\n",
        "| environment | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for env_id, row in list(results.items()) + [("mean", {n: {"force_rmse_n": v} for n, v in mean.items()})]:
        cells = [
            f"{row[n]['force_rmse_n']:.3f}" if n in row and row[n]["force_rmse_n"] is not None else "-" for n in names
        ]
        lines.append(f"| {env_id} | " + " | ".join(cells) + " |")
    write_text(out / "coupling_dynamics.md", "\n".join(lines) + "\n")
    print(f"wrote {out / 'coupling_dynamics.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
