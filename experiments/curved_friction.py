"""Why the force PI on a curved part feeds the measured tangential force forward: the
demonstration on a curved part with the shipped NormalForcePI(follow_tool_axis=True), and
with a variant whose feed-forward carries only F_cmd n (the plate's PI, turned with the tool).

    .venv/bin/python experiments/curved_friction.py [--scenario models/scenarios/curved_convex.yaml]
        [--duration 5] [--out runs/curved_friction.json]

Per variant: the normal-force RMSE and mean error against F_desired along the local normal
(the metric), the same along the actual tool axis (what the PI controls), the largest and
mean angle between the tool's pressing direction and the local normal, and the mean
tangential force (the felt's friction).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from drake_polish.errors import exit_code
from drake_polish.fileio import write_json
from drake_polish.scenario import load_scenario, package_path
from drake_polish.sim import demonstrator
from drake_polish.sim.metrics import pressing_directions, tool_to_normal_deg
from drake_polish.sim.systems.force_control import NormalForcePI


class NormalOnlyPI(NormalForcePI):
    """The variant: the feed-forward F_cmd n only, no tangential force."""

    def _calc_feedforward(self, context, output):
        x = context.get_discrete_state(self._state).value()
        out = np.zeros(6)
        out[:3] = x[1] * self._normal(context)
        output.SetFromVector(out)


def measure(scenario, duration: float) -> dict:
    demo = demonstrator.run_demonstration(scenario, duration=duration, progress=False)
    n, f = np.atleast_2d(demo.n_B), demo.wrench[:, :3]
    z = pressing_directions(demo.q)
    e_normal = demo.F_n - demo.F_desired
    e_tool = np.einsum("ki,ki->k", f, z) - demo.F_desired
    angle = tool_to_normal_deg(demo.q, n)
    tangential = f - np.einsum("ki,ki->k", f, n)[:, None] * n
    return {
        "force_rmse_n": float(np.sqrt(np.mean(e_normal**2))),
        "force_mean_error_n": float(e_normal.mean()),
        "force_rmse_along_tool_n": float(np.sqrt(np.mean(e_tool**2))),
        "tool_to_normal_max_deg": float(angle.max()),
        "tool_to_normal_mean_deg": float(angle.mean()),
        "tangential_force_mean_n": float(np.linalg.norm(tangential, axis=1).mean()),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(package_path("models/scenarios/curved_convex.yaml")))
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--out", type=Path, default=Path("runs/curved_friction.json"))
    args = p.parse_args(argv)
    scenario = load_scenario(args.scenario)
    result = {"scenario": str(args.scenario), "duration_s": args.duration}
    result["shipped"] = measure(scenario, args.duration)
    demonstrator.NormalForcePI = NormalOnlyPI  # the variant, for this process only
    try:
        result["normal_only"] = measure(scenario, args.duration)
    finally:
        demonstrator.NormalForcePI = NormalForcePI
    write_json(args.out, result)
    for k in ("shipped", "normal_only"):
        print(k, {m: round(v, 4) for m, v in result[k].items()})
    return 0


if __name__ == "__main__":
    sys.exit(exit_code("curved_friction.py", main))
