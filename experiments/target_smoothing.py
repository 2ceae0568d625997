"""How much smoothing does a realistic station's target coupling need? The dataset-1 targets of a
realistic run recomputed with the cubic Savitzky-Golay half windows of
skill.target_coupling_smoothing, against the ideal station's targets in the same environments
(the same episode seeds):

    .venv/bin/python experiments/target_smoothing.py --ideal runs/demo --realistic runs/sweep_quick/all \
        --episodes 2 5 [--windows 0 0.1 0.2 0.3 0.5]

Per episode and window: the target's RMS and roughness (RMS of the sample-to-sample change over
the RMS; a 16.7 Hz sinusoid sampled at 50 Hz gives 1.73) and its RMS difference to the ideal
station's target, per channel x, y, z, the first and last second left out.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from drake_polish.data.target import corrected_target, plate_offset_B, translated_skill
from drake_polish.dmp import load_skill
from drake_polish.scenario import load_scenario


def target(run: str, k: int, window: float) -> np.ndarray:
    side = json.load(open(f"{run}/dataset1/episode_{k:04d}.json"))
    env = load_scenario(data=side["scenario"])
    skill = translated_skill(load_skill(f"{run}/skill"), plate_offset_B(env, side["path_offset"]))
    demo = np.load(f"{run}/dataset1/demonstrations/demo_{k:04d}.npz")
    return corrected_target(skill, f"{run}/skill", demo["t"], demo["p"], window or None)[0]


def rms(x):
    return np.sqrt(np.mean(x**2, axis=0))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ideal", required=True)
    p.add_argument("--realistic", required=True)
    p.add_argument("--episodes", type=int, nargs="+", default=[2, 5])
    p.add_argument("--windows", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.3, 0.5])
    a = p.parse_args(argv)
    out = {}
    inner = slice(50, -50)
    for k in a.episodes:
        ideal = target(a.ideal, k, 0.0)[inner]
        rows = {"ideal_rms": rms(ideal).tolist()}
        for w in a.windows:
            C = target(a.realistic, k, w)[inner]
            rows[f"{w:g}"] = {
                "rms": rms(C).tolist(),
                "roughness": (rms(np.diff(C, axis=0)) / rms(C)).tolist(),
                "rms_diff_to_ideal": rms(C - ideal).tolist(),
            }
        out[f"episode_{k:04d}"] = rows
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
