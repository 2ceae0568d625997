"""Nominal passes on the curved workpieces (issue 29's goals): for each arm and each shipped
curved part, the demonstration (the force PI along the local normal) and the skill fitted
to it replayed without feedback in the nominal environment.

    .venv/bin/python experiments/curved_passes.py --out runs/curved_passes \
        [--robots ur16e ur10e ur5e] [--parts curved_convex curved_concave freeform] [--duration 25]

Per pass: the demonstrator's normal-force RMSE against its F_desired, the skill's against
F_expected along the local normal (whole pass and first half), the largest angle between
the tool's pressing direction and the local normal in contact, how far the normal turns
over the pass, and the removal map's volume against Preston's integral. OUT/passes.json
(rewritten after each pass; a finished pass is not rerun; its table in docs/results.md:
analysis/results_md.py --curved-passes); the skills stay in OUT/<robot>/<part>/skill.
Goals: <= 0.1 N, <= 1 deg.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drake_polish.dmp import load_skill
from drake_polish.errors import exit_code
from drake_polish.fileio import read_json, write_json
from drake_polish.scenario import ROBOTS, load_scenario, package_path
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.sim.demonstrator import demonstrate_skill
from drake_polish.sim.station import with_overrides
from drake_polish.sim.surface import SHIPPED


def one_pass(robot: str, part: str, duration: float, out: Path) -> dict:
    scenario = with_overrides(load_scenario(package_path(f"models/scenarios/{part}.yaml")), station={"robot": robot})
    summary = demonstrate_skill(scenario, out / "skill", duration=duration, progress=False)
    log, m = simulate_polishing(scenario, load_skill(out / "skill"), duration=duration, progress=False)
    n = log["n_B"]
    return {
        "robot": robot,
        "part": part,
        "duration_s": duration,
        "demonstrator_force_rmse_n": summary["demonstrator"]["force_rmse_n"],
        "force_rmse_n": m["force_rmse_n"],
        "force_rmse_first_half_n": m["force_rmse_first_half_n"],
        "contact_lost_s": m["contact_lost_s"],
        "tool_to_normal_max_deg": m["tool_to_normal_max_deg"],
        "normal_turn_max_deg": float(np.degrees(np.arccos(np.clip(n @ n[0], -1.0, 1.0))).max()),
        "removal_volume_m3": m["removal_volume_m3"],
        "removal_preston_integral_m3": m["removal_preston_integral_m3"],
        "real_time_factor": m["real_time_factor"],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    p.add_argument("--parts", nargs="+", default=sorted(SHIPPED), choices=sorted(SHIPPED))
    p.add_argument("--duration", type=float, default=25.0)
    args = p.parse_args(argv)
    record = args.out / "passes.json"
    passes = read_json(record)["passes"] if record.exists() else []
    done = {(x["robot"], x["part"], x["duration_s"]) for x in passes}
    for robot in args.robots:
        for part in args.parts:
            if (robot, part, args.duration) in done:
                continue
            passes.append(one_pass(robot, part, args.duration, args.out / robot / part))
            write_json(record, {"passes": passes})
            print(f"{robot} {part}: {passes[-1]['force_rmse_n']:.3f} N", flush=True)
    print(f"{record}: {len(passes)} passes (docs/results.md: analysis/results_md.py --curved-passes {record})")
    return 0


if __name__ == "__main__":
    sys.exit(exit_code("curved_passes.py", main))
