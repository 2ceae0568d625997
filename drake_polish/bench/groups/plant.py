"""The plant group: the station alone, clear of the plate and pressed (plant_only_rtf*)."""

from __future__ import annotations

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import bench_module, need, rig_figure
from drake_polish.bench.inputs import nominal_scenario


def bench_plant_only(config: BenchConfig, scenario=None) -> dict:
    """plant_only_rtf: the station (the scenario's plant step, hydroelastic geometry) holding
    the arm 10 mm above the plate with constant joint targets: no contact, no Python system.
    plant_only_rtf_pressed: the same hold with the felt pressed to the calibrated depth at the
    scenario's settings (plant step, resolution hint): the limit the closed loop is measured
    against (closed_loop_vs_plant)."""
    contact = bench_module("station_contact")
    depth = need("drake_polish.sim.press", "CALIBRATED_DEPTH")
    scenario = scenario or nominal_scenario()
    out = {}
    for key, d, where in (
        ("plant_only_rtf", -0.010, "wheel 10 mm above the plate"),
        ("plant_only_rtf_pressed", depth, f"felt pressed {1e3 * depth:g} mm (calibrated depth)"),
    ):
        runs = [contact.plant_only_real_time_factor(scenario, d, config.plant_sim_time) for _ in range(config.repeats)]
        out[key] = rig_figure(
            runs,
            scenario,
            config.plant_sim_time,
            f"drake_polish/bench/station_contact.py plant_only_real_time_factor, {where}",
        )
    return out
