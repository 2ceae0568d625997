"""The closed loop in a few lines: demonstrate a skill in simulation, then run it in a
perturbed plate's environment without feedback (or with a trained feedback model).

    python examples/closed_loop.py [--duration 3] [--feedback runs/demo/models/dataset1/pmdrnn.pt]
"""

import argparse
import dataclasses
import tempfile

from drake_polish.dmp import load_skill
from drake_polish.scenario import NOMINAL_SCENARIO, PerturbationConfig, load_scenario
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.sim.demonstrator import demonstrate_skill


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="seconds of demonstration and pass")
    parser.add_argument("--feedback", default=None, help="a feedback model checkpoint (default: none)")
    args = parser.parse_args()

    scenario = load_scenario(filename=NOMINAL_SCENARIO)
    with tempfile.TemporaryDirectory() as skill_dir:
        demonstrate_skill(scenario, skill_dir, duration=args.duration)
        skill = load_skill(skill_dir)
    raised = dataclasses.replace(scenario, perturbation=PerturbationConfig(normal_offset=0.0005))
    log, metrics = simulate_polishing(raised, skill, feedback=args.feedback, duration=args.duration)
    print(
        f"{log['t'].size} samples; normal force RMSE {metrics['force_rmse_n']:.3f} N, "
        f"max {metrics['force_max_n']:.2f} N, real-time factor {metrics['real_time_factor']:.2f}"
    )


if __name__ == "__main__":
    main()
