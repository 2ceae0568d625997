"""Are the training targets right? Replay an episode's target coupling C in its environment.

    .venv/bin/python experiments/replay_target.py runs/full/dataset2/episode_0005.npz [more.npz ...]
        [--scales 1 0.5 0] [--duration S] [--out replay.json]

For each training episode (drake-polish collect's npz + json sidecar): runs the nominal skill
in the episode's own environment (its sidecar's scenario; dataset 1's path offset applied as
in collection) with the coupling term fed from the episode's target, k C(s) for each scale k,
looked up by the skill's phase s (no force feedback at all). Scale 1 should remove most of
the nominal run's force error if the target is the demonstrator's correction; scale 0 is the
nominal run itself (its RMSE must equal the sidecar's nominal_run); scale 1/2 tests the
linear response that TrainingConfig.experimental.closed_loop_residual's argument assumes
(about half the error left). Prints a table; --out writes the rows as JSON.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_polish.errors import InputError, exit_code
from drake_polish.fileio import read_json, write_json


def replay(path: str, scales, duration=None) -> list[dict]:
    """One row per scale: {episode, scale, force_rmse_n, force_mean_error_n, nominal_rmse_n}."""
    from drake_polish.data.datasets import load_episode
    from drake_polish.data.target import plate_offset_B, translated_skill
    from drake_polish.dmp import load_skill
    from drake_polish.feedback.ilc import PhaseCoupling
    from drake_polish.scenario import load_scenario
    from drake_polish.sim.closed_loop import simulate_polishing

    episode = load_episode(path)
    sidecar = read_json(Path(path).with_suffix(".json"))
    for key in ("scenario", "skill"):
        if not sidecar.get(key):
            raise InputError(Path(path).with_suffix(".json"), f"has no '{key}': not a simulated episode")
    env = load_scenario(data=sidecar["scenario"])
    skill = translated_skill(load_skill(episode.skill_dir), plate_offset_B(env, sidecar.get("path_offset") or (0, 0)))
    if duration is None:
        duration = sidecar.get("duration")
    rows = []
    for k in scales:
        _, m = simulate_polishing(
            env, skill, feedback=PhaseCoupling(episode.s, k * episode.C), duration=duration, progress=False
        )
        rows.append(
            {
                "episode": str(path),
                "scale": float(k),
                "force_rmse_n": m["force_rmse_n"],
                "force_mean_error_n": m["force_mean_error_n"],
                "nominal_rmse_n": (sidecar.get("nominal_run") or {}).get("force_rmse_n"),
            }
        )
    return rows


def main(argv=None) -> int:
    return exit_code("replay_target", _main, argv)


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("episodes", nargs="+", help="training episodes (episode_NNNN.npz with their .json)")
    p.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.5, 0.0])
    p.add_argument("--duration", type=float, default=None, help="pass length [s] (default: the episode's)")
    p.add_argument("--out", type=Path, default=None, help="write the rows as JSON")
    args = p.parse_args(argv)
    rows = [r for path in args.episodes for r in replay(path, args.scales, args.duration)]
    print("| episode | scale k of C | force RMSE [N] | mean error [N] | nominal run (no coupling) [N] |")
    print("|---|---|---|---|---|")
    for r in rows:
        nominal = "-" if r["nominal_rmse_n"] is None else f"{r['nominal_rmse_n']:.3f}"
        print(
            f"| {Path(r['episode']).name} | {r['scale']:g} | {r['force_rmse_n']:.3f} | "
            f"{r['force_mean_error_n']:.3f} | {nominal} |"
        )
    if args.out:
        write_json(args.out, {"rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
