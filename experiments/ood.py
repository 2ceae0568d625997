"""Out-of-distribution environments: each controller on a plate 3x beyond the training range.

    .venv/bin/python experiments/ood.py runs/demo [--duration 4] [--dataset dataset1]
        [--out runs/demo/ood]

For a run directory of `drake-polish reproduce` (its skill/, scenario.yaml and the LEARNED
models in models/<dataset>/{linear,pmnn,pmdrnn}.pt), runs none / linear / PMNN / PMDRNN /
force PI for --duration s of the skill (after the approach, scenario.approach) in two
environments beyond the training ranges (datasets.PerturbationRanges, x3 by --factor):
  - raised: the plate's normal_offset 3 x the largest trained (+6 mm);
  - tilted: the tilt 3 x the largest trained about each axis (+3 deg, +3 deg), which raises
    the plate under the skill's start point by ~3 mm too;
  - lowered: the plate 6 mm lower (the approach reaches the start pose in free air);
and, for comparison, `none` with the approach disabled (the skill started at its start pose,
inside the raised plate). Per run: the true normal force's maximum, the watchdog (tripped,
cause, time on the skill's clock: negative = during the approach), the approach's touch-down
and end offset, and the force at the end (mean of the last 0.5 s) against the expected one.
Writes OUT/ood.json and OUT/ood.md. Small runs: 18 simulations of a few seconds each.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from drake_polish.data.datasets import PerturbationRanges
from drake_polish.dmp import load_skill
from drake_polish.feedback import load_feedback
from drake_polish.fileio import write_json, write_text
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import simulate_force_pi, simulate_polishing

CONTROLLERS = ("none", "linear", "pmnn", "pmdrnn", "force_pi")


def environments(factor: float) -> dict:
    r = PerturbationRanges()
    offset = factor * max(abs(v) for v in r.normal_offset)
    tilt = factor * r.tilt
    return {
        "raised": f"perturbation: {{normal_offset: {offset!r}}}",
        "tilted": f"perturbation: {{tilt: [{tilt!r}, {tilt!r}]}}",
        "lowered": f"perturbation: {{normal_offset: {-offset!r}}}",
    }


def run_one(scenario, skill, controller, model_dir: Path, duration: float) -> dict:
    start = time.perf_counter()
    if controller == "force_pi":
        log, m = simulate_force_pi(scenario, skill, duration=duration, progress=False)
    else:
        feedback = None if controller == "none" else load_feedback(model_dir / f"{controller}.pt")
        log, m = simulate_polishing(scenario, skill, feedback=feedback, duration=duration, progress=False)
    t = log["t"]
    end = t >= t[-1] - 0.5
    row = {
        "true_force_max_n": m.get("true_force_max_n"),
        "watchdog_tripped": m.get("watchdog_tripped"),
        "watchdog_cause": m.get("watchdog_cause"),
        "watchdog_trip_time_s": m.get("watchdog_trip_time_s"),
        "approach_touch_down": m.get("approach_touch_down"),
        "approach_end_offset_m": m.get("approach_end_offset_m"),
        "approach_max_normal_force_n": m.get("approach_max_normal_force_n"),
        "contact_lost_s": m.get("contact_lost_s"),
        "end_force_n": float(np.mean(log["F_n_true"][end])),
        "end_expected_force_n": float(np.mean(log["F_n_expected"][end])),
        "force_rmse_n": m.get("force_rmse_n"),
        "coupling_size_limited_updates": m.get("coupling_size_limited_updates"),
        "wall_s": time.perf_counter() - start,
    }
    return row


def fmt(v, spec=".1f"):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else format(v, spec)
    return str(v)


def markdown(results: dict, meta: dict) -> str:
    lines = [
        f"# Out-of-distribution runs ({meta['run']}, {meta['duration']} s of the skill, models {meta['dataset']})",
        "",
    ]
    for env, text in meta["environments"].items():
        lines += [
            f"## {env}: `{text}`",
            "",
            "| controller | max F_n (N) | watchdog | trip at (s) | touch-down | approach max F_n (N) "
            "| start offset (mm) | end F_n (N) | end expected (N) | RMSE (N) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, r in results[env].items():
            wd = f"{r['watchdog_cause']}" if r["watchdog_tripped"] else "no trip"
            off = r["approach_end_offset_m"]
            lines.append(
                f"| {name} | {fmt(r['true_force_max_n'])} | {wd} | {fmt(r['watchdog_trip_time_s'], '.2f')} "
                f"| {fmt(r['approach_touch_down'])} | {fmt(r['approach_max_normal_force_n'])} "
                f"| {fmt(None if off is None else 1e3 * off, '.2f')} "
                f"| {fmt(r['end_force_n'])} | {fmt(r['end_expected_force_n'])} | {fmt(r['force_rmse_n'], '.2f')} |"
            )
        lines.append("")
    lines.append(
        f"Watchdog limit {meta['max_normal_force']} N. max F_n: the true (noiseless) normal force "
        "over the skill's run; approach max: over the approach (direct reading). Trip times on the "
        "skill's clock (negative: during the approach). Start offset: the skill's start pose above "
        "the demonstrated one along the normal, where the approach touched down. End: the mean of "
        "the last 0.5 s. `none (no approach)`: the skill started at its start pose, as before the "
        "approach phase existed."
    )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="a reproduce run directory (skill/, models/, scenario.yaml)")
    p.add_argument("--dataset", default="dataset1", help="models/<dataset> to take the models from")
    p.add_argument("--duration", type=float, default=4.0, help="simulated s of the skill per run")
    p.add_argument("--factor", type=float, default=3.0, help="x the largest trained perturbation")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    p.add_argument("--out", type=Path, default=None, help="output directory (default RUN/ood)")
    args = p.parse_args(argv)
    run = args.run
    scenario_file = run / "scenario.yaml"
    base = load_scenario(scenario_file if scenario_file.is_file() else NOMINAL_SCENARIO)
    skill = load_skill(run / "skill")
    model_dir = run / "models" / args.dataset
    out = args.out or run / "ood"
    envs = environments(args.factor)
    results = {}
    for env, text in envs.items():
        scenario = load_scenario(data=text, defaults=base)
        results[env] = {}
        runs = [(c, scenario) for c in args.controllers]
        if "none" in args.controllers:
            runs.append(("none (no approach)", load_scenario(data="approach: {enabled: false}", defaults=scenario)))
        for name, sc in runs:
            controller = name.split()[0]
            if controller in ("linear", "pmnn", "pmdrnn") and not (model_dir / f"{controller}.pt").is_file():
                print(f"{env} {name}: no {model_dir / (controller + '.pt')}, skipped", file=sys.stderr)
                continue
            results[env][name] = row = run_one(sc, skill, controller, model_dir, args.duration)
            print(
                f"{env:7s} {name:20s} max {fmt(row['true_force_max_n'])} N  trip {fmt(row['watchdog_tripped'])} "
                f"({row['watchdog_cause']}, {fmt(row['watchdog_trip_time_s'], '.2f')} s)  end "
                f"{fmt(row['end_force_n'])} N  [{row['wall_s']:.0f} s]",
                file=sys.stderr,
            )
    meta = {
        "run": str(run),
        "dataset": args.dataset,
        "duration": args.duration,
        "factor": args.factor,
        "environments": envs,
        "max_normal_force": base.safety.max_normal_force,
        "approach": vars(base.approach) if hasattr(base.approach, "__dict__") else str(base.approach),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "ood.json", {"meta": meta, "results": results})
    write_text(out / "ood.md", markdown(results, meta))
    print(out / "ood.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
