"""The reproduction report over a run directory: figures, report.json and report.md.

    python analysis/report.py runs/NAME [--no-figures]

Importable: `build_report(run_dir)` -> dict, `write_report(run_dir)` (from
drake_polish.study.report, where `drake-polish reproduce` calls them too), `render_markdown(report)`
(from drake_polish.study.report_text).
"""

from __future__ import annotations

import argparse
import sys

from drake_polish.errors import InputError
from drake_polish.study.layout import RunLayout
from drake_polish.study.report import build_report, write_report  # noqa: F401
from drake_polish.study.report_text import render_markdown  # noqa: F401


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--no-figures", action="store_true", help="do not redraw the figures")
    args = parser.parse_args(argv)
    try:
        report = write_report(args.run_dir, figures=not args.no_figures)
    except InputError as err:
        print(f"report: error: {err}", file=sys.stderr)
        return 2
    layout = RunLayout(args.run_dir)
    for d, row in report["training_error"].items():
        print(f"training error {d}: pmnn {row['pmnn']}, pmdrnn {row['pmdrnn']}")
    print("force RMSE [N]: " + ", ".join(f"{c} {v:.3f}" for c, v in report["force_rmse_n"].items() if v is not None))
    print(f"report: {layout.report_md} and {layout.report_json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
