"""Does a run's training data start with a real measurement? (issue 16, finding 1)

    .venv/bin/python experiments/first_sample.py runs/demo [runs/full ...]

Question: before the fix, every episode's first row was dF[0] = -F_expected(s = 1) (~26 N,
the sensor had not sampled yet) and the target's first row a start-up spike. Per dataset
this prints |dF[0]| on the nominal-environment episodes (a real reading is ~0 there), the
F_z standard deviation of those episodes with and without row 0 (the fake row inflated it
from 0.027 to 0.661 N), whether every target's first row repeats the second
(data.target.first_row_held), and the dF standardisation each trained model stored.
Finding (docs/experiments.md): |dF[0]| 0.005-0.016 N and F_z std 0.018 N on the quick run.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_polish.data.datasets import load_episodes
from drake_polish.feedback.checkpoint import read_checkpoint


def stats(run: Path) -> dict:
    out = {}
    for ds in ("dataset1", "dataset2"):
        d = run / ds
        if not d.is_dir():
            continue
        eps = load_episodes(d)
        nominal = [e for e in eps if e.extra.get("nominal")]
        row = {"episodes": len(eps), "nominal_episodes": len(nominal)}
        if nominal:
            row["nominal_dF0_norm_n"] = [float(np.linalg.norm(e.dF[0])) for e in nominal]
            row["nominal_Fz_std_n"] = float(np.std(np.concatenate([e.dF[:, 2] for e in nominal])))
            row["nominal_Fz_std_without_row0_n"] = float(np.std(np.concatenate([e.dF[1:, 2] for e in nominal])))
        row["max_dF0_norm_n"] = float(max(np.linalg.norm(e.dF[0]) for e in eps))
        row["first_target_row_equals_second"] = all(np.array_equal(e.C[0], e.C[1]) for e in eps)
        for arch in ("pmnn", "pmdrnn", "linear"):
            path = run / "models" / ds / f"{arch}.pt"
            if path.is_file():
                meta, _ = read_checkpoint(path)
                row[f"{arch}_dF_std"] = [round(float(v), 5) for v in meta["normalization"]["dF_std"]]
        out[ds] = row
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, nargs="+")
    args = p.parse_args(argv)
    for run in args.runs:
        print(json.dumps({str(run): stats(run)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
