"""A skill on a curved part: demonstrate on a shipped curved workpiece (or your own OBJ),
replay the skill without feedback, and report how it tracks the force along the turning
normal; optionally write the Meshcat replay and a screenshot of it.

    python examples/curved_part.py [--scenario models/scenarios/curved_convex.yaml]
        [--duration 8] [--html replay.html] [--png docs/curved_replay.png] [--at 4.0]

Your own part: a scenario file with `workpiece: {mesh: part.obj}` (the OBJ in the plate's
surface frame: origin on the top surface, z out of it; models/README.md).
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from drake_polish.dmp import load_skill
from drake_polish.scenario import load_scenario, package_path
from drake_polish.sim.closed_loop import simulate_polishing
from drake_polish.sim.demonstrator import demonstrate_skill
from drake_polish.sim.replay_browser import find_chromium, render


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(package_path("models/scenarios/curved_convex.yaml")))
    parser.add_argument("--duration", type=float, default=8.0, help="seconds of demonstration and pass")
    parser.add_argument("--html", default=None, help="write the pass's Meshcat replay here")
    parser.add_argument("--png", default=None, help="and a screenshot of it (needs chromium and playwright)")
    parser.add_argument("--at", type=float, default=4.0, help="the screenshot's replay time (s)")
    args = parser.parse_args()

    scenario = load_scenario(args.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        demo = demonstrate_skill(scenario, Path(tmp) / "skill", duration=args.duration, progress=False)
        skill = load_skill(Path(tmp) / "skill")
        html = Path(args.html) if args.html else (Path(tmp) / "replay.html" if args.png else None)
        log, m = simulate_polishing(scenario, skill, duration=args.duration, meshcat_html=html, progress=False)
        if args.png:
            chromium = find_chromium()
            if chromium is None:
                raise SystemExit("curved_part: error: --png needs chromium (apt-get install chromium)")
            shots, errors = render(html, [args.at], chromium)
            Path(args.png).write_bytes(shots[args.at])
            print(f"wrote {args.png}" + (f" (page errors: {errors})" if errors else ""))
    turn = np.degrees(np.arccos(np.clip(log["n_B"] @ log["n_B"][0], -1.0, 1.0)))
    print(
        f"demonstrator: normal force RMSE {demo['demonstrator']['force_rmse_n']:.3f} N against F_desired\n"
        f"skill, no feedback: {m['force_rmse_n']:.3f} N against F_expected along the local normal "
        f"(turning {turn.max():.1f} deg), the tool within {m['tool_to_normal_max_deg']:.2f} deg of it"
    )


if __name__ == "__main__":
    main()
