"""The removal group: the closed loop with the Preston removal map off and on."""

from __future__ import annotations

import statistics

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import figure, need, paired_ratio
from drake_polish.bench.inputs import bench_feedback, nominal_scenario
from drake_polish.dmp import load_skill
from drake_polish.sim.station import with_overrides


def bench_removal_map(config: BenchConfig, skill_dir: str, scenario=None) -> dict:
    """closed_loop_removal_map: the closed loop's time over the pass (simulate_polishing's
    AdvanceTo, wall clock and CPU time; the diagram's build and the approach not counted)
    with the Preston removal map (scenario.removal) off and on, in one run: the same skill,
    feedback (closed_loop_rtf's) and settings, only removal.enabled differing; the pairs
    interleaved (off then on, on then off, ...) so that a drift in the machine's load falls
    on both sides, after a short pass that takes the first-call costs (the map's compiled
    kernels included); and the ratio on / off, the median of the pairs' ratios."""
    simulate = need("drake_polish.sim.closed_loop", "simulate_polishing")
    warm_kernels = need("drake_polish.sim.systems.removal_map", "warm_kernels")
    scenario = scenario or nominal_scenario()
    skill = load_skill(skill_dir)
    model, model_note = bench_feedback(config, skill)
    duration = float(skill.dmp.tau if config.closed_loop_duration is None else config.closed_loop_duration)
    scenarios = {
        "off": with_overrides(scenario, removal={"enabled": False}),
        "on": with_overrides(scenario, removal={"enabled": True}),
    }
    warm_kernels()
    simulate(scenarios["on"], skill, feedback=model, duration=min(duration, 0.1), progress=False)
    wall: dict = {"off": [], "on": []}
    cpu: dict = {"off": [], "on": []}
    volume = []
    for r in range(config.repeats):
        for name in ("off", "on") if r % 2 == 0 else ("on", "off"):
            _log, m = simulate(scenarios[name], skill, feedback=model, duration=duration, progress=False)
            wall[name].append(m["wall_s"])
            cpu[name].append(m["cpu_s"])
            if name == "on":
                volume.append(m["removal_volume_m3"])
    figures = {
        name: figure(wall[name], "s", cpu_time=figure(cpu[name], "s (CPU time)"), sim_s=duration)
        for name in ("off", "on")
    }
    r = scenario.removal
    return {
        "closed_loop_removal_map": {
            "map_off_s": figures["off"],
            "map_on_s": figures["on"],
            "ratio_on_over_off": paired_ratio(wall["on"], wall["off"]),
            "ratio_on_over_off_cpu": paired_ratio(cpu["on"], cpu["off"]),
            "sim_s": duration,
            "time_step": float(scenario.plant_config.time_step),
            "rate_hz": float(r.rate_hz if r.rate_hz > 0 else 1.0 / scenario.plant_config.time_step),
            "cell_m": float(r.cell_size),
            "removal_volume_m3": statistics.median(volume),
            "feedback": model_note,
            "measured": "simulate_polishing's wall_s and cpu_s (AdvanceTo over the pass), map off and on "
            "interleaved in one run; the ratios are the medians of the pairs' ratios",
        }
    }
