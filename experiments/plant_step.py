"""Plant step: the closed loop at 1 ms and 2 ms plant steps against a 0.5 ms reference
(issue 18 item 2), with and without feedback.

    .venv/bin/python experiments/plant_step.py --skill runs/demo/skill \
        --feedback runs/demo/models/dataset1/linear.pt --duration 5 --out runs/plant_step.json \
        [--scenarios runs/full/eval/env_*/scenario.yaml] [--variant LABEL YAML ...]

For each environment (the nominal scenario, or each of --scenarios, e.g. a reproduction's
held-out environments), feedback (none, the checkpoint) and setting (each plant step of
--steps, then each --variant: a label and a YAML override of the scenario, e.g. a coarser
resolution hint with its recalibrated modulus): the pass (approach included), the normal
force at the sensor rate against the first setting's (the 0.5 ms reference; RMS and max
difference, N), the force RMSE against F_expected, the CPU real-time
factor of the skill's pass, the watchdog's verdict and the largest joint-torque ratio (a
controller that goes unstable saturates). Prints a Markdown table. The machine is shared:
the CPU-time figures compare within one run only.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from drake_polish.dmp import load_skill
from drake_polish.feedback import load_feedback
from drake_polish.fileio import write_json
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import simulate_polishing


def settings(steps, variants) -> list:
    """(label, YAML override) per setting: one per plant step, then each --variant."""
    return [(f"{1e3 * dt:g} ms", f"plant_config: {{time_step: {dt!r}}}") for dt in steps] + [tuple(v) for v in variants]


def run(skill, feedback, setting_list, duration, scenario=None):
    scenario = scenario or load_scenario(NOMINAL_SCENARIO)
    rows, ref = [], None
    for label, override in setting_list:
        s = load_scenario(data=override, defaults=scenario)  # a copy (yaml_load_typed deep-copies defaults)
        log, m = simulate_polishing(s, skill, feedback, duration=duration, progress=False)
        F = np.asarray(log["F_n"], float)
        row = {
            "setting": label,
            "override": override,
            "time_step_s": s.plant_config.time_step,
            "resolution_hint_m": s.wheel.resolution_hint,
            "hydroelastic_modulus_pa": s.wheel.hydroelastic_modulus,
            "cpu_real_time_factor": m["cpu_real_time_factor"],
            "real_time_factor": m["real_time_factor"],
            "force_rmse_n": m["force_rmse_n"],
            "force_mean_n": float(F[1:].mean()),
            "watchdog_tripped": m.get("watchdog_tripped"),
            "max_joint_torque_ratio": m.get("max_joint_torque_ratio"),
            "load_average_1min": os.getloadavg()[0],
        }
        if ref is None:
            ref = F
        else:
            n = min(F.size, ref.size)
            d = F[1:n] - ref[1:n]  # from the first sample on (row 0 is the carried-over reading)
            row["force_rms_diff_to_ref_n"] = float(np.sqrt(np.mean(d * d)))
            row["force_max_diff_to_ref_n"] = float(np.abs(d).max())
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def table(results) -> str:
    lines = [
        "| environment / feedback | setting | normal force RMS diff. to the first (N) | max diff. (N) "
        "| force RMSE vs F_expected (N) | CPU real-time factor | watchdog tripped |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, rows in results.items():
        for r in rows:
            rms = r.get("force_rms_diff_to_ref_n")
            lines.append(
                f"| {name} | {r['setting']} | {'(reference)' if rms is None else f'{rms:.4f}'} "
                f"| {'' if rms is None else format(r['force_max_diff_to_ref_n'], '.3f')} "
                f"| {r['force_rmse_n']:.4f} | {r['cpu_real_time_factor']:.2f} | {r['watchdog_tripped']} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skill", required=True)
    ap.add_argument("--feedback", default=None, help="a checkpoint (e.g. a linear model); also run without")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s of the skill's pass")
    ap.add_argument(
        "--steps",
        type=float,
        nargs="+",
        default=[0.0005, 0.001, 0.002],
        help="plant steps (s), the first is the reference",
    )
    ap.add_argument(
        "--variant",
        nargs=2,
        action="append",
        default=[],
        metavar=("LABEL", "YAML"),
        help='a further setting after the steps, e.g. "2 ms, 2 mm hint" '
        '"{plant_config: {time_step: 0.002}, wheel: {resolution_hint: 0.002, hydroelastic_modulus: 1.278e6}}"',
    )
    ap.add_argument("--scenarios", nargs="+", default=None, help="environments' scenario files (default: nominal)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    skill = load_skill(args.skill)
    variants = {"none": None}
    if args.feedback:
        variants[os.path.basename(args.feedback)] = load_feedback(args.feedback)
    envs = {"nominal": None} if not args.scenarios else {f: load_scenario(f) for f in args.scenarios}
    results = {}
    for env, scenario in envs.items():
        # a reproduction's env_NN/scenario.yaml by its folder, any other file by its name
        name = os.path.basename(env)
        label = (
            ""
            if scenario is None
            else (os.path.basename(os.path.dirname(env)) if name == "scenario.yaml" else os.path.splitext(name)[0])
            + " / "
        )
        for name, fb in variants.items():
            results[label + name] = run(skill, fb, settings(args.steps, args.variant), args.duration, scenario)
    print(table(results))
    if args.out:
        write_json(
            args.out,
            {
                "duration_s": args.duration,
                "skill": args.skill,
                "feedback": args.feedback,
                "cpu_count": os.cpu_count(),
                "results": results,
                "table": table(results),
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
