"""Importing a real UR16e recording (an RTDE CSV with timestamp, actual_TCP_pose and
actual_TCP_force) as a 50 Hz demonstration record, the format a simulated demonstration has.

    python examples/import_rtde_log.py recording.csv [--out demos/] [--start 1.0] [--end 26.0]
"""

import argparse
from pathlib import Path

from drake_polish.data import rtde


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", help="the RTDE CSV")
    parser.add_argument("--out", default="demos", help="directory: the record is written as demo_NNNN there")
    parser.add_argument("--start", type=float, default=None, help="crop: keep from S s after the first sample")
    parser.add_argument("--end", type=float, default=None, help="crop: keep up to S s after the first sample")
    args = parser.parse_args()

    record = rtde.import_rtde(args.log, start=args.start, end=args.end)
    path, _ = rtde.write_imported(record, Path(args.out))
    print(f"{path}: {record.n} samples at 50 Hz, {record.t[-1]:.2f} s, mean f_z {record.wrench[:, 2].mean():.1f} N")


if __name__ == "__main__":
    main()
