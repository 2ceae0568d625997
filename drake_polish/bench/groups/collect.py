"""The collection group: episodes per minute with 1 and 2 local workers, episodes per
CPU-hour on the nominal and the realistic station, and a localhost Dask cluster of 1 and 2
workers against the local pool of as many (the scheduler's scaling efficiency)."""

from __future__ import annotations

import statistics
from pathlib import Path

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import bench_module, figure, need
from drake_polish.scenario import packaged_scenario_url


def bench_collect(config: BenchConfig, skill_dir: str, scratch: Path) -> dict:
    """collect_episodes_per_min with 1 and 2 local worker processes (analysis/
    bench_collect.py: fresh directories, worker start-up included)."""
    collect = bench_module("collect")
    need("drake_polish.study.collect", "run_collection")
    rows = {}
    for workers in config.collect_workers:
        runs = [
            collect.bench(
                skill_dir,
                config.collect_episodes,
                config.collect_duration,
                workers,
                out=scratch,
                scenario_overrides=config.collect_scenario_overrides,
            )
            for _ in range(config.collect_repeats)
        ]
        failures = [e for r in runs for e in r["failures"]]
        if failures:
            raise RuntimeError(f"collection with {workers} worker(s) failed: {failures[0]}")
        rows[str(workers)] = figure(
            [r["episodes_per_min"] for r in runs],
            "episodes/min",
            episodes=config.collect_episodes,
            backend=runs[0]["backend"],
            mean_episode_wall_s=statistics.median(r["mean_episode_wall_s"] for r in runs if r["mean_episode_wall_s"]),
            mean_episode_cpu_s=statistics.median(r.get("mean_episode_cpu_s") or float("nan") for r in runs),
            wall_s=figure([r["wall_s"] for r in runs], "s"),
        )
    out = {"collect_episodes_per_min": rows}
    if "1" in rows and "2" in rows:
        rows["speedup_2_over_1"] = rows["2"]["median"] / rows["1"]["median"]

    # episodes per CPU-hour: the workers' own CPU seconds, which other load inflates less
    cpu = {
        "nominal": figure(
            [3600.0 / rows[str(w)]["mean_episode_cpu_s"] for w in config.collect_workers], "episodes/CPU-h"
        )
    }
    if config.collect_realistic:
        r = collect.bench(
            skill_dir,
            config.collect_episodes,
            config.collect_duration,
            1,
            out=scratch,
            scenario_file=packaged_scenario_url("realistic.yaml"),
            scenario_overrides=config.collect_scenario_overrides,
        )
        if r["failures"]:
            raise RuntimeError(f"collection on the realistic station failed: {r['failures'][0]}")
        cpu["realistic"] = figure([3600.0 / r["mean_episode_cpu_s"]], "episodes/CPU-h")
    out["collect_episodes_per_cpu_hour"] = cpu

    if config.collect_dask:
        need("distributed", "LocalCluster")
        from distributed import LocalCluster

        dask = {}
        for workers in config.collect_workers:
            with LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                r = collect.bench(
                    skill_dir,
                    config.collect_episodes,
                    config.collect_duration,
                    workers,
                    scheduler=cluster.scheduler_address,
                    out=scratch,
                    scenario_overrides=config.collect_scenario_overrides,
                )
            if r["failures"]:
                raise RuntimeError(f"collection on a {workers}-worker Dask cluster failed: {r['failures'][0]}")
            dask[str(workers)] = figure(
                [r["episodes_per_min"]],
                "episodes/min",
                over_local_pool=r["episodes_per_min"] / rows[str(workers)]["median"],
                backend=r["backend"],
            )
        out["collect_dask_episodes_per_min"] = dask
    return out
