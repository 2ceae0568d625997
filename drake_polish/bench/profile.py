"""Profile and time the closed polishing loop (issue #4's performance goal).

    .venv/bin/python drake_polish/bench/profile.py --skill runs/skill [--duration 25]
        [--resolution 0.001 0.002] [--profile 5] [--out runs/profile.json]

For each wheel resolution hint: the real-time factor of the nominal pass (no feedback) at
the scenario's 1 ms plant step, and its normal-force trace against the 1 mm reference (max
and RMS deviation, % of the mean force). Then the same skill with the plate `--raised`
higher (the force error the feedback models must remove), and a cProfile of `--profile` simulated seconds at
the first resolution, grouped by where the time goes (plant + contact in C++, each Python
LeafSystem). Without --skill, a skill is recorded first (a demonstration of --duration s).
The machine is shared: timings are noisy; run it twice and compare.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import tempfile
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_polish.dmp import load_skill
from drake_polish.fileio import write_json
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import build_polishing_diagram, simulate_polishing
from drake_polish.sim.demonstrator import demonstrate_skill
from drake_polish.sim.station import with_overrides

CXX_GROUP = "plant + contact + framework (C++)"  # AdvanceTo's own time: everything not Python
GROUPS = {
    CXX_GROUP: ("AdvanceTo",),
    "WheelFriction": ("wheel_friction.py",),
    "FtSensor": ("ft_sensor.py",),
    "CartesianImpedanceController": ("impedance.py",),
    "CartesianDmpSystem": ("dmp_system.py", "dmp/cartesian.py", "quaternion.py"),
    "ForceError + F_expected": ("force_error.py", "expected_force.py", "basis.py"),
    "FeedbackCoupling": ("coupling.py", "inference.py"),
    "wrench helpers": ("wrench.py",),
}


def profile(scenario, skill, seconds: float) -> dict:
    """Self time (s) per group over `seconds` simulated seconds."""
    diagram, h = build_polishing_diagram(scenario, skill, loggers=False)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    h.plant.SetPositions(h.plant.GetMyMutableContextFromRoot(ctx), h.station.arm, h.q_start)
    sim.Initialize()
    sim.AdvanceTo(0.05)
    return profile_advance(sim, seconds)


def profile_advance(sim, seconds: float) -> dict:
    """profile's grouping of a cProfile of `sim` advanced by `seconds` from its time."""
    pr = cProfile.Profile()
    start = sim.get_context().get_time()
    pr.enable()
    sim.AdvanceTo(start + seconds)
    pr.disable()
    stats = pstats.Stats(pr)
    total = 0.0
    groups = {k: 0.0 for k in GROUPS}
    groups["other Python (numpy, pydrake bindings)"] = 0.0
    for (filename, _line, func), (_cc, _nc, tottime, _ct, _callers) in stats.stats.items():
        total += tottime
        for name, keys in GROUPS.items():
            if any(k in filename or k in func for k in keys):
                groups[name] += tottime
                break
        else:
            groups["other Python (numpy, pydrake bindings)"] += tottime
    return {
        "profiled_sim_s": seconds,
        "profiled_total_s": total,
        "per_sim_second": {k: v / seconds for k, v in sorted(groups.items(), key=lambda kv: -kv[1])},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skill", default=None)
    ap.add_argument("--duration", type=float, default=25.0)
    ap.add_argument("--resolution", type=float, nargs="+", default=[0.001, 0.002])
    ap.add_argument("--profile", type=float, default=5.0, help="simulated seconds to profile (0: none)")
    ap.add_argument(
        "--raised", type=float, default=0.001, help="also replay with the plate this much higher (m; 0: skip)"
    )
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    scenario = load_scenario(NOMINAL_SCENARIO)
    if args.skill is None:
        args.skill = tempfile.mkdtemp(prefix="skill_")
        demonstrate_skill(scenario, args.skill, duration=args.duration, progress=False)
    skill = load_skill(args.skill)
    report = {
        "machine": "shared 2-core machine (timings under load from other jobs)",
        "duration_s": args.duration,
        "runs": [],
    }
    reference = None
    for res in args.resolution:
        s = with_overrides(scenario, wheel={"resolution_hint": res})
        log, m = simulate_polishing(s, skill, duration=args.duration, progress=False)
        F = log["F_n"][1:]
        row = {
            "resolution_hint": res,
            "time_step": s.plant_config.time_step,
            "real_time_factor": m["real_time_factor"],
            "wall_s": m["wall_s"],
            "cpu_real_time_factor": m["cpu_real_time_factor"],
            "force_rmse_n": m["force_rmse_n"],
            "force_mean_n": m["force_mean_n"],
        }
        if reference is None:
            reference = F
        else:
            d = F - reference
            row["force_max_dev_pct"] = float(100 * np.abs(d).max() / reference.mean())
            row["force_rms_dev_pct"] = float(100 * np.sqrt(np.mean(d * d)) / reference.mean())
        report["runs"].append(row)
        print(json.dumps(row), flush=True)
    summary = Path(args.skill) / "demonstration_summary.json"
    if summary.is_file():
        report["demonstrator"] = json.loads(summary.read_text())["demonstrator"]
        print("demonstrator", json.dumps(report["demonstrator"]), flush=True)
    if args.raised:
        s = with_overrides(
            scenario, wheel={"resolution_hint": args.resolution[0]}, perturbation={"normal_offset": args.raised}
        )
        _, m = simulate_polishing(s, skill, duration=args.duration, progress=False)
        report["raised"] = {"normal_offset": args.raised, **m}
        print("raised", json.dumps(report["raised"]), flush=True)
    if args.profile > 0:
        s = with_overrides(scenario, wheel={"resolution_hint": args.resolution[0]})
        report["profile"] = profile(s, skill, args.profile)
        print(json.dumps(report["profile"], indent=2))
    if args.out:
        write_json(args.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
