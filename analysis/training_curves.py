"""The paper's Fig. 6 over a run directory: training and validation error against epoch for
PMNN and PMDRNN on dataset 1 and dataset 2.

    python analysis/training_curves.py runs/NAME [--out FILE.png]

Writes runs/NAME/figures/training_curves.png (or FILE.png) and prints the final errors.
Importable: `training_curves(run_dir)`, `training_errors(run_dir)`, `plot_training_curves(run_dir, out)`.
"""

from __future__ import annotations

import argparse
import sys

from drake_polish.errors import InputError
from drake_polish.study.report_data import training_curves, training_errors  # noqa: F401
from drake_polish.study.report_figures import plot_training_curves  # noqa: F401


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--out", default=None, help="PNG path (default: RUN_DIR/figures/training_curves.png)")
    args = parser.parse_args(argv)
    try:
        out = plot_training_curves(args.run_dir, args.out)
        errors = training_errors(args.run_dir)
    except InputError as err:
        print(f"training_curves: error: {err}", file=sys.stderr)
        return 2
    for dataset, archs in errors.items():
        for arch, e in archs.items():
            val = "-" if e["validation"] is None else f"{e['validation']:.4g}"
            print(f"{dataset} {arch}: final training error {e['train']:.4g}, validation {val}, {e['epochs']} epochs")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
