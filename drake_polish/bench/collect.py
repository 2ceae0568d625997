"""Collection throughput: episodes per minute with 1 and 2 local workers (and optionally a
Dask LocalCluster), real simulations, fresh output directories.

    python drake_polish/bench/collect.py --skill DIR [--episodes 4] [--duration 25] [--workers 1 2]
                                     [--dask] [--out runs/bench_collect] [--json FILE]

Times are wall clock and include starting the worker processes. On a shared machine they
are contaminated by the other load: report them as measured under that load (the table
prints the 1-minute load average after each run, and the CPU seconds each episode took in
its worker, which the load does not inflate as much).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from drake_polish.data.datasets import DatasetConfig
from drake_polish.errors import InputError
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.study import collect


def bench(
    skill: str,
    episodes: int,
    duration: float | None,
    workers: int,
    scheduler=None,
    dataset: int = 1,
    out: Path | None = None,
    scenario_file: str = NOMINAL_SCENARIO,
    scenario_overrides: str = "",
) -> dict:
    scenario = load_scenario(filename=scenario_file, data=scenario_overrides or None)
    # Half nominal, half perturbed: both kinds of episode are timed.
    config = DatasetConfig(
        dataset=dataset, episodes=episodes, nominal_episodes=episodes // 2, seed=1000, duration=duration
    )
    tmp = Path(tempfile.mkdtemp(prefix="bench_collect_", dir=out))
    try:
        specs = collect.make_specs(config, scenario, skill, tmp)
        start = time.perf_counter()
        summary = collect.run_collection(specs, workers=workers, scheduler=scheduler, progress=False)
        wall = time.perf_counter() - start
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        "workers": workers,
        "backend": summary.backend,
        "episodes": episodes,
        "duration_s": duration,
        "written": summary.written,
        "failed": len(summary.failures),
        "wall_s": wall,
        "episodes_per_min": 60.0 * summary.written / wall if wall > 0 else 0.0,
        "mean_episode_wall_s": (
            sum(summary.episode_wall_s) / len(summary.episode_wall_s) if summary.episode_wall_s else None
        ),
        "mean_episode_cpu_s": (
            sum(summary.episode_cpu_s) / len(summary.episode_cpu_s) if summary.episode_cpu_s else None
        ),
        "scenario": str(scenario_file),
        "scenario_overrides": scenario_overrides,
        "load_average": os.getloadavg(),
        "failures": [f["error"] for f in summary.failures],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skill", required=True, help="nominal skill directory")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--duration", type=float, default=None, help="s of skill per episode (default: whole skill)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--dask", action="store_true", help="also time a Dask LocalCluster with 2 worker processes")
    parser.add_argument("--out", type=Path, default=None, help="scratch directory (default: system temp)")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)
    try:
        rows = [bench(args.skill, args.episodes, args.duration, w, out=args.out) for w in args.workers]
        if args.dask:
            from distributed import LocalCluster

            with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
                rows.append(
                    bench(
                        args.skill, args.episodes, args.duration, 2, scheduler=cluster.scheduler_address, out=args.out
                    )
                )
    except InputError as err:
        print(f"bench_collect: error: {err}", file=sys.stderr)
        return 2
    print(
        f"{'backend':28s} {'episodes':>8s} {'wall s':>8s} {'ep/min':>7s} {'wall s/ep':>10s} {'CPU s/ep':>9s} {'load':>5s}"
    )
    for r in rows:
        wall = f"{r['mean_episode_wall_s']:.1f}" if r["mean_episode_wall_s"] is not None else "-"
        cpu = f"{r['mean_episode_cpu_s']:.1f}" if r["mean_episode_cpu_s"] is not None else "-"
        print(
            f"{r['backend']:28s} {r['written']:>8d} {r['wall_s']:>8.1f} {r['episodes_per_min']:>7.2f} "
            f"{wall:>10s} {cpu:>9s} {r['load_average'][0]:>5.1f}"
        )
        for e in r["failures"]:
            print(f"  failed: {e}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
