"""The closed-loop group: the loop's real-time factor with and without feedback and at a coarser
contact, the plant-only rigs run beside it, their paired ratios (closed_loop_vs_plant) and the
profile."""

from __future__ import annotations

import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import Unavailable, bench_module, figure, is_figure, need, rig_figure, unavailable
from drake_polish.bench.inputs import bench_feedback, nominal_scenario
from drake_polish.bench.system_profile import profile_systems
from drake_polish.dmp import load_skill
from drake_polish.sim.station import with_overrides


def bench_closed_loop(config: BenchConfig, skill_dir: str, scenario=None) -> dict:
    """closed_loop_rtf (PMDRNN feedback), closed_loop_rtf_no_feedback,
    closed_loop_rtf_coarse_contact (feedback, the felt's resolution hint doubled, with its
    force deviation from closed_loop_rtf's run), plant_only_rtf_following (the plant alone
    following the no-feedback run's joint path: its own cost under the loop's motion and
    contact) and the profile (shares per system, and the 500 Hz systems' cost per call, cold
    and warm)."""
    simulate = need("drake_polish.sim.closed_loop", "simulate_polishing")
    build = need("drake_polish.sim.closed_loop", "build_polishing_diagram")
    need("drake_polish.sim.systems.coupling", "FeedbackCoupling")
    scenario = scenario or nominal_scenario()
    skill = load_skill(skill_dir)
    model, model_note = bench_feedback(config, skill)
    duration = float(skill.dmp.tau if config.closed_loop_duration is None else config.closed_loop_duration)
    out = {}
    # The same loop with the felt's resolution hint at 2 mm (the scenario's default is the
    # calibrated 1 mm): fewer contact polygons, a cheaper plant step; its normal force is
    # compared with the 1 mm run's (a figure for choosing the hint, not a default).
    coarse = with_overrides(scenario, wheel={"resolution_hint": 2.0 * float(scenario.wheel.resolution_hint)})
    loops = (
        ("closed_loop_rtf", model, scenario),
        ("closed_loop_rtf_no_feedback", None, scenario),
        ("closed_loop_rtf_coarse_contact", model, coarse),
    )
    samples = {key: {"rtf": [], "cpu": [], "wall": [], "rmse": []} for key, _, _ in loops}
    force_logs = {}
    contact = bench_module("station_contact")
    depth = need("drake_polish.sim.press", "CALIBRATED_DEPTH")
    limits = {"pressed": [], "following": []}  # (wall RTF, CPU RTF, contacts) per repeat
    # Repeat by repeat: the loops, then the plant-only rigs right after them, so each ratio
    # pairs figures taken under the same conditions (this machine's speed drifts by up to 2x
    # over a bench run).
    for i in range(config.repeats):
        for key, fb, sc in loops:
            if key == "closed_loop_rtf_coarse_contact" and config.coarse_contact_repeats is not None:
                if i >= config.coarse_contact_repeats:
                    continue
            start = time.perf_counter()
            log, m = simulate(sc, skill, feedback=fb, duration=duration, progress=False)
            force_logs.setdefault(key, np.asarray(log["F_n"], float))
            if key == "closed_loop_rtf_no_feedback":
                path = (np.asarray(log["t"], float), np.asarray(log["joint_positions"], float))
            got = samples[key]
            got["wall"].append(time.perf_counter() - start)
            got["rtf"].append(m["real_time_factor"])
            got["cpu"].append(m.get("cpu_real_time_factor", float("nan")))
            got["rmse"].append(m.get("force_rmse_n", float("nan")))
        limits["following"].append(contact.plant_only_following_real_time_factor(scenario, *path))
        limits["pressed"].append(contact.plant_only_real_time_factor(scenario, depth, config.plant_sim_time))
    for key, fb, sc in loops:
        got = samples[key]
        out[key] = figure(
            got["rtf"],
            "x real time",
            sim_s=duration,
            time_step=float(scenario.plant_config.time_step),
            resolution_hint_m=float(sc.wheel.resolution_hint),
            wall_s_with_build=figure(got["wall"], "s"),
            force_rmse_n=statistics.median(got["rmse"]),
            feedback=model_note if fb is not None else "none (zero coupling)",
            measured="simulate_polishing's real_time_factor (AdvanceTo only)",
            cpu_time=figure(got["cpu"], "x real time (CPU time)"),
        )
    F_fine, F_coarse = force_logs["closed_loop_rtf"], force_logs["closed_loop_rtf_coarse_contact"]
    n = min(F_fine.size, F_coarse.size)
    d = F_coarse[:n] - F_fine[:n]
    mean = float(np.mean(F_fine[:n])) if n else float("nan")
    out["closed_loop_rtf_coarse_contact"]["force_vs_default_hint"] = {
        "max_abs_dev_n": float(np.abs(d).max()) if n else float("nan"),
        "rms_dev_n": float(np.sqrt(np.mean(d * d))) if n else float("nan"),
        "mean_dev_n": float(d.mean()) if n else float("nan"),
        "mean_force_n": mean,
        "note": "normal force at the sensor rate, this hint minus the scenario's, same skill and feedback",
    }
    rigs = {
        "following": (
            "plant_only_rtf_following",
            float(path[0][-1] - path[0][0]) - 0.05,
            "drake_polish/bench/station_contact.py plant_only_following_real_time_factor: the plant's joint PD "
            "following closed_loop_rtf_no_feedback's joint path, no Python system, no felt friction",
        ),
        "pressed": (
            "plant_only_rtf_pressed_paired",
            config.plant_sim_time,
            f"drake_polish/bench/station_contact.py plant_only_real_time_factor, felt pressed {1e3 * depth:g} mm, "
            "run right after each repeat's loops",
        ),
    }
    for name, (key, sim_s, rig) in rigs.items():
        out[key] = rig_figure(limits[name], scenario, sim_s, rig)
    # The loop's fraction of each limit, repeat by repeat (CPU time), and their medians.
    pairs = {}
    for loop_key, name in (("closed_loop_rtf", "with_feedback"), ("closed_loop_rtf_no_feedback", "no_feedback")):
        for limit, suffix in (("pressed", "over_plant_cpu"), ("following", "over_following_cpu")):
            ratios = [c / r[1] for c, r in zip(samples[loop_key]["cpu"], limits[limit])]
            pairs[f"{name}_{suffix}"] = figure(ratios, "fraction (CPU time)")
    pairs["note"] = "each repeat: the loops, then the plant-only rigs right after; the loop's CPU-time RTF / the rig's"
    out["closed_loop_pairs"] = pairs
    # The profile: the same loop with feedback, no loggers, a window after start-up.
    diagram, h = build(scenario, skill, model, loggers=False)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    h.plant.SetPositions(h.plant.GetMyMutableContextFromRoot(ctx), h.station.arm, h.q_start)
    sim.Initialize()
    sim.AdvanceTo(min(0.05, 0.1 * duration))
    seconds = min(config.profile_seconds, max(duration - 0.1, 0.05))
    out["closed_loop_profile"] = profile_systems(diagram, sim, seconds)
    # The 500 Hz Python systems' cost per call as in the loop (right after a plant step with
    # contact, cold caches) and back-to-back (warm): drake_polish/bench/closed_loop_speed.py.
    try:
        speed = bench_module("closed_loop_speed")
        out["closed_loop_profile"]["per_call_us"] = speed.per_call_costs(
            diagram, h, sim.get_context(), scenario, calls=config.per_call_samples
        )
    except Unavailable as err:
        out["closed_loop_profile"]["per_call_us"] = unavailable(str(err))
    return out


def closed_loop_vs_plant(figures: dict) -> dict | None:
    """The closed loop's real-time factor as a fraction of the pressed plant's, measured in the
    same run at the same settings (CPU time: steadier on a shared machine; and wall clock).
    None when either side is missing. Without the plant group (`--only closed_loop`) the
    pressed hold run beside the loops stands in for it."""
    plant = figures.get("plant_only_rtf_pressed")
    if not is_figure(plant):
        plant = figures.get("plant_only_rtf_pressed_paired")
    if not is_figure(plant):
        return None
    out = {"plant_only_rtf_pressed_cpu": plant["cpu_time"]["median"], "plant_only_rtf_pressed": plant["median"]}
    for key, name in (("closed_loop_rtf", "with_feedback"), ("closed_loop_rtf_no_feedback", "no_feedback")):
        loop = figures.get(key)
        if not is_figure(loop):
            continue
        out[f"{name}_rtf_cpu"] = loop["cpu_time"]["median"] if is_figure(loop.get("cpu_time")) else float("nan")
        out[f"{name}_rtf"] = loop["median"]
        out[f"{name}_over_plant"] = loop["median"] / plant["median"]
    if len(out) == 2:
        return None
    following = figures.get("plant_only_rtf_following")
    if is_figure(following) and is_figure(following.get("cpu_time")):
        out["plant_only_rtf_following_cpu"] = following["cpu_time"]["median"]
    # The CPU-time fractions: the closed-loop group's repeat-by-repeat pairs (loop and rig
    # under the same conditions; the wall-clock ones above are the ratios of the medians).
    pairs = figures.get("closed_loop_pairs") or {}
    for key, value in pairs.items():
        if is_figure(value):
            out[key] = value["median"]
    out["note"] = (
        "closed loop real-time factor / plant-only (felt pressed, no Python system) real-time factor, "
        "same run, same plant step and resolution hint; *_cpu on CPU time, from closed_loop_pairs (each "
        "repeat's loop against the rigs run right after it); *_over_following_cpu: against "
        "the plant alone following the loop's joint path (plant_only_rtf_following)"
    )
    return out
