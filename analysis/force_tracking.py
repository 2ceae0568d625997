"""The paper's Fig. 7 over a run directory: desired and actual normal force against time for
each controller on a held-out environment, and the force RMSE over the whole pass and
before its middle (the paper's "first 12.5 s" of a 25 s pass).

    python analysis/force_tracking.py runs/NAME [--env ENV_ID] [--out FILE.png]

Writes runs/NAME/figures/force_tracking_<env>.png for the given (default: every) held-out
environment and prints the RMSE table.
Importable: `force_tracking(run_dir)`, `force_rmse(t, desired, actual)`,
`plot_force_tracking(run_dir, env_id, out)`.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from drake_polish.errors import InputError
from drake_polish.study.layout import CONTROLLERS, RunLayout
from drake_polish.study.report_data import force_rmse, force_tracking  # noqa: F401
from drake_polish.study.report_figures import plot_force_tracking  # noqa: F401


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--env", default=None, help="held-out environment id (default: all)")
    parser.add_argument("--out", default=None, help="PNG path (only with --env)")
    args = parser.parse_args(argv)
    try:
        envs = [e["id"] for e in RunLayout(args.run_dir).read_environments()["environments"]]
        chosen = [args.env] if args.env else envs
        for env_id in chosen:
            print(f"wrote {plot_force_tracking(args.run_dir, env_id, args.out if args.env else None)}")
        table = force_tracking(args.run_dir)
    except InputError as err:
        print(f"force_tracking: error: {err}", file=sys.stderr)
        return 2
    print(f"{'environment':<12}" + "".join(f"{c:>18}" for c in CONTROLLERS))
    for env_id, rows in table.items():
        cells = [
            f"{rows[c]['force_rmse_n']:7.3f} / {rows[c]['force_rmse_first_half_n']:6.3f}" if c in rows else "-"
            for c in CONTROLLERS
        ]
        print(f"{env_id:<12}" + "".join(f"{x:>18}" for x in cells))
    means = [
        np.mean([rows[c]["force_rmse_n"] for rows in table.values() if c in rows])
        if any(c in r for r in table.values())
        else float("nan")
        for c in CONTROLLERS
    ]
    print(f"{'mean':<12}" + "".join(f"{m:>18.3f}" for m in means))
    print("(RMSE of the normal force against F_expected [N]: whole pass / first half)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
