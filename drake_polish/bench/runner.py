"""The project's benchmarks (issue #8) as functions, measured side by side in one run.

Every figure is a dict

    {"median": x, "spread": {"min", "max", "rel"}, "unit": "...", "repeats": n,
     "samples": [...], ...}

(rel = (max - min) / median), or {"status": "unavailable", "why": "..."} when the piece
it measures is missing (an optional package, an analysis script, a trained model) so the
command stays useful while the project grows. A piece that exists is measured for real:
its failure is reported as {"status": "error", "why": ...}, never hidden.

The measurements reuse their authors' code: the DMP side by side with movement_primitives
is drake_polish/bench/dmp.py, the plant-only rig drake_polish/bench/station_contact.py, the
collection throughput drake_polish/bench/collect.py; the closed loop is
diagram.simulate_polishing and the training feedback.training.train.

    from drake_polish.bench.runner import BenchConfig, run_bench
    results = run_bench(BenchConfig.quick())     # or BenchConfig() for the full run

Timings are wall clock. On a shared machine they are contaminated by the other load:
results["machine"] records the load average before and after each figure.
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib.util
import inspect
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from pydrake.systems.analysis import Simulator

import drake_polish
from drake_polish.bench import GROUPS
from drake_polish.dmp import load_skill
from drake_polish.dmp.examples import rest_to_rest_demo
from drake_polish.feedback import inference
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.station import with_overrides

FORMAT = "drake_polish.bench"
VERSION = 1
REFERENCE_EPOCHS = 3000  # the paper's training length


# -- configuration ------------------------------------------------------------------------
@dataclass
class BenchConfig:
    """What to run and how long. The defaults are the full benchmark; quick() the seconds-
    long smoke run (tiny simulations, few epochs extrapolated, few repeats)."""

    quick_mode: bool = False
    repeats: int = 3  # repeats of each timing (closed loop, plant, DMP rounds)
    skill: str | None = None  # a skill directory; None: demonstrate one of skill_duration s
    skill_duration: float | None = None  # None: the scenario's demonstration (25 s nominal)
    feedback: str | None = None  # a PMDRNN checkpoint for the closed loop; None: stand-in
    closed_loop_duration: float | None = None  # None: the whole skill (the 25 s pass)
    profile_seconds: float = 5.0  # simulated seconds under the profile hook
    per_call_samples: int = 300  # timed calls per 500 Hz system (cold and warm), closed_loop_profile
    coarse_contact_repeats: int | None = None  # closed_loop_rtf_coarse_contact's repeats (None: repeats)
    plant_sim_time: float = 2.0
    dmp_rounds: int = 3  # rounds of drake_polish/bench/dmp.py (the figure's repeats)
    dmp_repeat: int = 5  # timings per round inside bench_dmp (its own median)
    train_episodes: int = 24  # datasets.DatasetConfig's default size
    train_episode_duration: float = 25.0
    train_epochs: int = REFERENCE_EPOCHS
    train_repeats: int = 1
    inference_steps: int = 2000
    collect_episodes: int = 4
    collect_duration: float | None = None  # None: the whole skill
    collect_workers: tuple[int, ...] = (1, 2)
    collect_repeats: int = 1
    only: tuple[str, ...] = ()  # names of the groups to run (empty: all)
    reproduction: str | None = None  # a run directory whose timings.json gives the reproduction's wall time
    scratch: str | None = None  # where skills and episodes go (default: a temp dir)

    @classmethod
    def quick(cls, **overrides) -> "BenchConfig":
        values = dict(
            quick_mode=True,
            repeats=2,
            skill_duration=1.0,
            closed_loop_duration=0.3,
            profile_seconds=0.1,
            per_call_samples=10,
            coarse_contact_repeats=1,
            plant_sim_time=0.1,
            dmp_rounds=1,
            dmp_repeat=1,
            train_episodes=24,
            train_epochs=10,
            inference_steps=200,
            collect_episodes=2,
            collect_duration=0.3,
        )
        values.update(overrides)
        return cls(**values)


# -- figures ------------------------------------------------------------------------------
class Unavailable(Exception):
    """A piece the figure needs is not there (yet)."""


def unavailable(why: str) -> dict:
    return {"status": "unavailable", "why": why}


def figure(samples, unit: str, **extra) -> dict:
    """Median and spread of repeated measurements."""
    xs = [float(x) for x in samples]
    if not xs:
        raise ValueError("no samples")
    med = statistics.median(xs)
    lo, hi = min(xs), max(xs)
    out = {
        "median": med,
        "spread": {"min": lo, "max": hi, "rel": (hi - lo) / med if med else float("nan")},
        "unit": unit,
        "repeats": len(xs),
        "samples": xs,
    }
    out.update(extra)
    return out


def is_figure(value) -> bool:
    return isinstance(value, dict) and "median" in value


def bench_module(name: str):
    """drake_polish.bench.<name>, imported when its group runs (runner.py is imported by some
    of them, and a benchmark that cannot import, e.g. for an optional package, makes its
    figures unavailable rather than the run fail), or Unavailable."""
    try:
        return importlib.import_module(f"drake_polish.bench.{name}")
    except ImportError as err:
        raise Unavailable(f"drake_polish.bench.{name} not importable ({err})") from None


def need(module: str, attr: str | None = None):
    """Imports module (and attr from it) or raises Unavailable naming what is missing."""
    try:
        mod = importlib.import_module(module)
    except ImportError as err:
        raise Unavailable(f"{module} not importable ({err})") from None
    if attr is None:
        return mod
    if not hasattr(mod, attr):
        raise Unavailable(f"{module}.{attr} does not exist yet")
    return getattr(mod, attr)


def _nominal_scenario():
    return load_scenario(filename=NOMINAL_SCENARIO)


# -- plant only ---------------------------------------------------------------------------
def bench_plant_only(config: BenchConfig, scenario=None) -> dict:
    """plant_only_rtf: the station (the scenario's plant step, hydroelastic geometry) holding
    the arm 10 mm above the plate with constant joint targets: no contact, no Python system.
    plant_only_rtf_pressed: the same hold with the felt pressed to the calibrated depth at the
    scenario's settings (plant step, resolution hint): the limit the closed loop is measured
    against (closed_loop_vs_plant)."""
    contact = bench_module("station_contact")
    depth = need("drake_polish.sim.press", "CALIBRATED_DEPTH")
    scenario = scenario or _nominal_scenario()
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


def rig_figure(runs, scenario, sim_s: float, rig: str) -> dict:
    """The figure of a plant-only rig's runs, each (wall-clock RTF, CPU-time RTF, contacts)."""
    return figure(
        [r[0] for r in runs],
        "x real time",
        cpu_time=figure([r[1] for r in runs], "x real time (CPU time)"),
        sim_s=sim_s,
        contacts=int(runs[0][2]),
        time_step=float(scenario.plant_config.time_step),
        resolution_hint_m=float(scenario.wheel.resolution_hint),
        rig=rig,
    )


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


def reproduction_wall_time(run_dir) -> dict:
    """The reproduction's wall time from a run directory's timings.json (study/reproduce.py's
    stages, s): the stages, their sum and the last invocation's total. Nothing is run."""
    path = Path(run_dir) / "timings.json"
    if not path.is_file():
        raise Unavailable(f"{path} does not exist (run `drake-polish reproduce` or `make demo` first)")
    import json

    timings = json.loads(path.read_text())
    stages = {k: float(v) for k, v in timings.items() if not k.startswith("total")}
    return {
        "stages_s": stages,
        "stages_sum_s": float(sum(stages.values())),
        "last_invocation_s": float(timings["total (this invocation)"])
        if "total (this invocation)" in timings
        else None,
        "unit": "s",
        "source": str(path),
        "note": "wall time per stage as recorded by the run (a resumed run records only the stages it redid)",
    }


# -- skill --------------------------------------------------------------------------------
def prepare_skill(config: BenchConfig, scratch: Path, scenario=None) -> tuple[str, dict]:
    """(skill directory, how it was made): the given one, or a fresh demonstration."""
    if config.skill is not None:
        return str(config.skill), {"source": str(config.skill)}
    demonstrate = need("drake_polish.sim.demonstrator", "demonstrate_skill")
    scenario = scenario or _nominal_scenario()
    out = scratch / "skill"
    start = time.perf_counter()
    summary = demonstrate(scenario, out, duration=config.skill_duration, progress=False)
    return str(out), {
        "source": "demonstrated by the benchmark",
        "duration_s": summary["duration_s"],
        "demonstration_wall_s": time.perf_counter() - start,
    }


# -- closed loop --------------------------------------------------------------------------
def standin_pmdrnn(skill):
    """A PMDRNN at the paper's size (20 units, 1 hidden layer, the skill's kernels) whose
    output layer is zero: every layer is computed each step, but C = 0, so the arm follows
    the nominal path and the run costs what a trained model's would on that path."""
    torch.manual_seed(0)
    model = build_model(FeedbackConfig(arch="pmdrnn", n_basis=int(skill.dmp.n_basis), alpha_s=float(skill.dmp.alpha_s)))
    with torch.no_grad():
        model.out.weight.zero_()
    return numpy_from_torch(model)


def bench_feedback(config: BenchConfig, skill) -> tuple:
    """(model, note): the closed-loop figures' feedback, the --feedback checkpoint or the stand-in."""
    if config.feedback is not None:
        return inference.load_feedback(config.feedback, arch="pmdrnn"), f"checkpoint {config.feedback}"
    return standin_pmdrnn(skill), (
        "stand-in PMDRNN at the paper's size with a zero output layer (C = 0: the "
        "nominal path, every layer computed); pass --feedback CKPT for a trained model"
    )


def _callback_owner_map(diagram) -> dict:
    """Source file of each Python LeafSystem class in the diagram -> a group name."""
    owners: dict[str, list[str]] = {}
    for system in diagram.GetSystems():
        cls = type(system)
        if cls.__module__.startswith("pydrake"):
            continue
        try:
            filename = inspect.getfile(cls)
        except TypeError:
            continue
        owners.setdefault(filename, [])
        label = f"{cls.__name__} ({system.get_name()})"
        if label not in owners[filename]:
            owners[filename].append(label)
    return {f: ", ".join(v) for f, v in owners.items()}


CPP = "C++ (plant step, hydroelastic contact, solver, framework)"
OTHER = "other Python callbacks"


def profile_systems(diagram, simulator, seconds: float) -> dict:
    """Share of wall time per system over the next `seconds` simulated seconds.

    A profile hook (sys.setprofile) keeps the innermost LeafSystem on the Python stack:
    each Python function defined in a system's source file makes that system current
    until it returns; helpers it calls (numpy, pydrake bindings, the wrench and quaternion
    modules) stay charged to it, and so does the C++ they run (the plant's kinematics and
    Jacobians a controller evaluates). A system evaluated through another's input port
    (the DMP's outputs pulled by the controller) is charged to itself, not to the caller.
    Time with no Python system on the stack is C++ in AdvanceTo: the discrete plant step,
    hydroelastic contact, the solver, the framework. The hook adds a little to every
    Python call, so the Python shares are upper bounds.
    """
    owners = _callback_owner_map(diagram)
    by_code: dict = {}
    totals: dict[str, float] = {}
    entries: dict[str, int] = {}
    stack: list[str] = []
    state = {"current": CPP, "last": 0.0}
    clock = time.perf_counter

    def hook(frame, event, _arg):
        if event == "call":
            now = clock()
            current = state["current"]
            totals[current] = totals.get(current, 0.0) + now - state["last"]
            state["last"] = now
            code = frame.f_code
            name = by_code.get(code, False)
            if name is False:
                name = by_code[code] = owners.get(code.co_filename)
            stack.append(current)
            if name is not None and name != current:
                state["current"] = name
                entries[name] = entries.get(name, 0) + 1
            elif name is None and current == CPP:
                state["current"] = OTHER
        elif event == "return":
            now = clock()
            current = state["current"]
            totals[current] = totals.get(current, 0.0) + now - state["last"]
            state["last"] = now
            state["current"] = stack.pop() if stack else CPP

    t0 = simulator.get_context().get_time()
    start = clock()
    state["last"] = start
    sys.setprofile(hook)
    try:
        simulator.AdvanceTo(t0 + seconds)
    finally:
        sys.setprofile(None)
    end = clock()
    current = state["current"]
    totals[current] = totals.get(current, 0.0) + end - state["last"]
    wall = end - start
    shares = {
        k: {"share": v / wall, "s_per_sim_s": v / seconds, "entries_per_sim_s": entries.get(k, 0) / seconds}
        for k, v in sorted(totals.items(), key=lambda kv: -kv[1])
    }
    return {
        "profiled_sim_s": seconds,
        "profiled_wall_s": wall,
        "method": "sys.setprofile: time charged to the innermost LeafSystem on the Python stack "
        "(its helpers and the C++ it calls included); the rest is C++ in AdvanceTo",
        "systems": shares,
    }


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
    scenario = scenario or _nominal_scenario()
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


# -- the removal map's cost -----------------------------------------------------------------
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
    scenario = scenario or _nominal_scenario()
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
            # The median of each pair's ratio: a pair shares the machine's state of the moment.
            "ratio_on_over_off": statistics.median(a / b for a, b in zip(wall["on"], wall["off"])),
            "ratio_on_over_off_cpu": statistics.median(a / b for a, b in zip(cpu["on"], cpu["off"])),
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


# -- DMP ----------------------------------------------------------------------------------
DMP_FIGURES = (
    ("dmp_fit_ms", "fit_s", 1e3, "ms"),
    ("dmp_rollout_ms", "rollout_500_s", 1e3, "ms"),
    ("dmp_step_us", "step_s", 1e6, "us"),
)


def bench_dmp(config: BenchConfig) -> dict:
    """dmp_fit_ms, dmp_rollout_ms (500 steps at 20 ms), dmp_step_us, ours and
    movement_primitives' on the same demonstration (drake_polish/bench/dmp.py). Each of the
    `dmp_rounds` samples is one bench_dmp round, itself the median of `dmp_repeat` timings."""
    dmp = bench_module("dmp")
    t, p, q = rest_to_rest_demo(10.0, 50.0)
    ours = [dmp.bench_ours(t, p, q, config.dmp_repeat) for _ in range(config.dmp_rounds)]
    try:
        theirs = [dmp.bench_movement_primitives(t, p, q, config.dmp_repeat) for _ in range(config.dmp_rounds)]
        import movement_primitives

        mp_version = getattr(movement_primitives, "__version__", "?")
    except ImportError as err:
        theirs, why = None, (f"movement_primitives not installed ({err}): pip install -e '.[bench]' for the comparison")
    out = {}
    for name, key, scale, unit in DMP_FIGURES:
        fig = figure(
            [r[key] * scale for r in ours],
            unit,
            accuracy=ours[0]["accuracy"],
            demonstration="dmp.examples.rest_to_rest_demo(10 s, 50 Hz), 50 kernels",
        )
        if theirs is None:
            fig["movement_primitives"] = unavailable(why)
        else:
            mp = figure([r[key] * scale for r in theirs], unit, version=mp_version, settings=theirs[0]["settings"])
            fig["movement_primitives"] = mp
            fig["ratio_movement_primitives_over_ours"] = mp["median"] / fig["median"]
        out[name] = fig
    return out


# -- training -----------------------------------------------------------------------------
def training_episodes(config: BenchConfig):
    """The default dataset size (24 episodes of 25 s at 50 Hz) as synthetic episodes: the
    same shapes as collected ones, so the same cost per epoch."""
    synthetic = need("drake_polish.feedback.synthetic", "synthetic_episodes")
    return synthetic(config.train_episodes, duration=config.train_episode_duration, target="dynamic", seed=0)


def bench_training(config: BenchConfig) -> dict:
    """pmnn_train_s, pmdrnn_train_s (3000 epochs at the paper's settings) and *_epoch_ms,
    by drake_polish/bench/training.py's bench_train (the feedback engineer's): a 1-epoch
    warm-up takes the process's one-time costs (imports, numba's kernel cache), reported as
    first_call_s; with fewer epochs than 3000 (quick mode, --train-epochs) the 3000-epoch
    time is extrapolated as fixed cost + 3000 x the time per epoch, and the figure says so.
    PMDRNN trains on the fused (numba BPTT) backend, PMNN on torch, as that script does."""
    trainer = bench_module("training")
    if not hasattr(trainer, "bench_train"):
        raise Unavailable("drake_polish/bench/training.py has no bench_train function")
    episodes = training_episodes(config)
    out = {}
    for arch, backend in (("pmnn", "torch"), ("pmdrnn", "fused")):
        runs = [trainer.bench_train(arch, backend, config.train_epochs, episodes) for _ in range(config.train_repeats)]
        for r in runs:
            r.pop("model", None)
        r0 = runs[0]
        extrapolated = bool(r0["extrapolated"])
        settings = {
            "epochs_run": r0["epochs_run"],
            "backend": backend,
            "episodes": len(episodes),
            "train_episodes": r0.get("train_episodes"),
            "val_episodes": r0.get("val_episodes"),
            "samples_per_episode": int(np.shape(episodes[0].dF)[0]),
            "n_parameters": r0.get("n_parameters"),
            "paper_settings": "lr 0.02, batch 8, 20 neurons, 5 layers, SSE (TrainingConfig defaults)",
            "data": "feedback.synthetic.synthetic_episodes (the default dataset's size)",
        }
        out[f"{arch}_train_s"] = figure(
            [r["train_s_3000"] for r in runs],
            "s",
            epochs=REFERENCE_EPOCHS,
            extrapolated=extrapolated,
            note=(
                f"extrapolated from {r0['epochs_run']} epochs: fixed cost + {REFERENCE_EPOCHS} x time per epoch"
                if extrapolated
                else f"{REFERENCE_EPOCHS} epochs run"
            ),
            cpu_time=figure([r["cpu_s_3000"] for r in runs], "s (CPU time)"),
            first_call_s=statistics.median(r["first_call_s"] for r in runs),
            fixed_s=statistics.median(r["fixed_s"] for r in runs),
            final_errors=r0.get("final"),
            settings=settings,
            measured="drake_polish/bench/training.py bench_train",
        )
        out[f"{arch}_epoch_ms"] = figure(
            [r["epoch_ms"] for r in runs],
            "ms",
            epochs_run=r0["epochs_run"],
            cpu_time=figure([r["cpu_epoch_ms"] for r in runs], "ms (CPU time)"),
            note="history['epoch_time_s'] (free-running evaluations included)",
        )
    return out


# -- inference ----------------------------------------------------------------------------
def _per_step_us(step: Callable[[], None], steps: int, repeats: int) -> tuple[list[float], list[float]]:
    """(wall, CPU) microseconds per call, one sample per repeat."""
    step()  # warm caches
    wall, cpu = [], []
    for _ in range(repeats):
        start, cpu0 = time.perf_counter(), time.process_time()
        for _ in range(steps):
            step()
        wall.append(1e6 * (time.perf_counter() - start) / steps)
        cpu.append(1e6 * (time.process_time() - cpu0) / steps)
    return wall, cpu


def bench_inference(config: BenchConfig) -> dict:
    """inference_us_per_step: one 50 Hz step of the numpy PMDRNN and PMNN (what the
    FeedbackCoupling system calls), and of the torch models for contrast."""
    need("drake_polish.feedback.inference", "numpy_from_torch")
    rng = np.random.default_rng(0)
    dF = rng.normal(size=6) * np.array([5, 5, 8, 0.2, 0.2, 0.05])
    s, u = 0.6, 0.6
    repeats = max(config.repeats, 3)
    out = {}
    torch_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for arch in ("pmdrnn", "pmnn"):
            torch.manual_seed(0)
            model = build_model(FeedbackConfig(arch=arch)).double().eval()
            npm = numpy_from_torch(model)
            state = [npm.initial_state()]

            def np_step():
                C, state[0] = npm.step(dF, s, u, state[0])

            tstate = [model.initial_state()]
            tdF = torch.as_tensor(dF)

            def torch_step():
                with torch.no_grad():
                    C, tstate[0] = model.step(tdF, s, u, tstate[0])

            wall, cpu = _per_step_us(np_step, config.inference_steps, repeats)
            out[arch] = figure(
                wall, "us", cpu_time=figure(cpu, "us (CPU time)"), implementation="numpy (feedback.inference)"
            )
            wall, cpu = _per_step_us(torch_step, max(config.inference_steps // 4, 50), repeats)
            out[f"torch_{arch}"] = figure(
                wall,
                "us",
                cpu_time=figure(cpu, "us (CPU time)"),
                implementation="torch (feedback.models, float64, 1 thread, no_grad)",
            )
    finally:
        torch.set_num_threads(torch_threads)
    return {"inference_us_per_step": out}


# -- collection ---------------------------------------------------------------------------
def bench_collect(config: BenchConfig, skill_dir: str, scratch: Path) -> dict:
    """collect_episodes_per_min with 1 and 2 local worker processes (analysis/
    bench_collect.py: fresh directories, worker start-up included)."""
    collect = bench_module("collect")
    need("drake_polish.study.collect", "run_collection")
    rows = {}
    for workers in config.collect_workers:
        runs = [
            collect.bench(skill_dir, config.collect_episodes, config.collect_duration, workers, out=scratch)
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
    return out


# -- goals --------------------------------------------------------------------------------
def _median(results: dict, *path):
    node = results.get("figures", {})
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    if is_figure(node):
        return node["median"]
    return node if isinstance(node, (int, float)) else None


def evaluate_goals(results: dict) -> list[dict]:
    """The issue's goals, each with the measured value and met (True/False, None: not measured)."""
    goals = []

    def goal(name, figure_path, op, target, text, value=None):
        v = _median(results, *figure_path) if value is None else value
        met = None if v is None or not math.isfinite(v) else bool(op(v, target))
        entry = {"goal": name, "figure": ".".join(figure_path), "target": text, "value": v, "met": met}
        # the same goal on the CPU-time figure, where there is one: what an idle machine would give
        cpu = _median(results, *figure_path, "cpu_time")
        if cpu is not None and math.isfinite(cpu):
            entry["cpu_time_value"], entry["met_on_cpu_time"] = cpu, bool(op(cpu, target))
        goals.append(entry)

    ge, le = (lambda a, b: a >= b), (lambda a, b: a <= b)
    goal("closed loop real-time factor", ("closed_loop_rtf",), ge, 3.0, ">= 3")
    goal("closed loop real-time factor (stretch)", ("closed_loop_rtf",), ge, 5.0, ">= 5")
    ratio = results.get("figures", {}).get("closed_loop_vs_plant") or {}
    goal(
        "closed loop (feedback) / plant-only limit, CPU time",
        ("closed_loop_vs_plant", "with_feedback_over_plant_cpu"),
        ge,
        0.6,
        ">= 0.6",
        value=ratio.get("with_feedback_over_plant_cpu"),
    )
    goal("closed loop (feedback), CPU time real-time factor", ("closed_loop_rtf", "cpu_time"), ge, 3.0, ">= 3")
    removal = results.get("figures", {}).get("closed_loop_removal_map") or {}
    goal(
        "closed loop with the removal map / without, CPU time",
        ("closed_loop_removal_map", "ratio_on_over_off_cpu"),
        le,
        1.10,
        "<= 1.10",
        value=removal.get("ratio_on_over_off_cpu"),
    )
    goal("PMDRNN training, 3000 epochs", ("pmdrnn_train_s",), le, 120.0, "<= 120 s")
    goal("numpy PMDRNN inference", ("inference_us_per_step", "pmdrnn"), le, 50.0, "<= 50 us")
    goal("numpy PMNN inference", ("inference_us_per_step", "pmnn"), le, 50.0, "<= 50 us")
    for name, _key, _scale, _unit in DMP_FIGURES:
        goal(
            f"{name} faster than movement_primitives",
            (name, "ratio_movement_primitives_over_ours"),
            ge,
            1.0,
            "ratio movement_primitives / ours > 1",
        )
    goal("collection, 2 workers vs 1", ("collect_episodes_per_min", "speedup_2_over_1"), ge, 1.7, ">= 1.7x")
    return goals


# -- the whole run ------------------------------------------------------------------------
def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")]
        if names:
            cpu = names[0]
    except OSError:
        pass
    commit = None
    try:
        commit = (
            subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"],
                cwd=Path(__file__).parent,
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "load_average_start": list(os.getloadavg()),
        "git_commit": commit,
        "versions": {
            "python": platform.python_version(),
            "drake": _version("drake"),
            "torch": _version("torch"),
            "numpy": _version("numpy"),
            "numba": _version("numba"),
            "movement_primitives": _version("movement_primitives"),
            "drake_polish": drake_polish.__version__,
        },
    }


def run_bench(config: BenchConfig, log: Callable[[str], None] | None = None) -> dict:
    """Runs the selected groups; returns the results dict (format drake_polish.bench v1)."""
    log = log or (lambda msg: None)
    selected = config.only or GROUPS
    for name in selected:
        if name not in GROUPS:
            raise ValueError(f"unknown benchmark group {name!r} (one of {', '.join(GROUPS)})")
    results = {
        "format": FORMAT,
        "version": VERSION,
        "quick": config.quick_mode,
        "config": dataclasses.asdict(config),
        "machine": machine_info(),
        "figures": {},
        "runs": {},
    }
    figures = results["figures"]
    own_scratch = config.scratch is None
    scratch = Path(tempfile.mkdtemp(prefix="drake_polish_bench_") if own_scratch else config.scratch)
    scratch.mkdir(parents=True, exist_ok=True)
    skill: dict = {}

    def get_skill():
        if "dir" not in skill:
            skill["dir"], skill["info"] = prepare_skill(config, scratch)
            results["skill"] = skill["info"]
        return skill["dir"]

    plan = {
        "plant": (("plant_only_rtf", "plant_only_rtf_pressed"), lambda: bench_plant_only(config)),
        "closed_loop": (
            (
                "closed_loop_rtf",
                "closed_loop_rtf_no_feedback",
                "closed_loop_rtf_coarse_contact",
                "plant_only_rtf_following",
                "plant_only_rtf_pressed_paired",
                "closed_loop_pairs",
                "closed_loop_profile",
            ),
            lambda: bench_closed_loop(config, get_skill()),
        ),
        "removal": (("closed_loop_removal_map",), lambda: bench_removal_map(config, get_skill())),
        "dmp": (tuple(n for n, *_ in DMP_FIGURES), lambda: bench_dmp(config)),
        "training": (
            ("pmnn_train_s", "pmnn_epoch_ms", "pmdrnn_train_s", "pmdrnn_epoch_ms"),
            lambda: bench_training(config),
        ),
        "inference": (("inference_us_per_step",), lambda: bench_inference(config)),
        "collect": (("collect_episodes_per_min",), lambda: bench_collect(config, get_skill(), scratch)),
    }
    try:
        for name in GROUPS:
            if name not in selected:
                continue
            keys, fn = plan[name]
            log(f"bench {name} ...")
            start = time.perf_counter()
            load0 = os.getloadavg()
            try:
                figures.update(fn())
                status = "ok"
            except Unavailable as err:
                for k in keys:
                    figures[k] = unavailable(str(err))
                status = "unavailable"
            except Exception as err:  # a piece that exists but fails: visible, not fatal
                why = f"{type(err).__name__}: {err}"
                for k in keys:
                    figures[k] = {"status": "error", "why": why}
                results["runs"].setdefault("tracebacks", {})[name] = traceback.format_exc()
                status = "error"
            results["runs"][name] = {
                "status": status,
                "wall_s": time.perf_counter() - start,
                "load_average_before": list(load0),
                "load_average_after": list(os.getloadavg()),
            }
            log(f"bench {name}: {status} in {results['runs'][name]['wall_s']:.1f} s")
    finally:
        if own_scratch:
            shutil.rmtree(scratch, ignore_errors=True)
    ratio = closed_loop_vs_plant(figures)
    if ratio is not None:
        figures["closed_loop_vs_plant"] = ratio
    if config.reproduction is not None:
        try:
            figures["reproduction_wall_s"] = reproduction_wall_time(config.reproduction)
        except Unavailable as err:
            figures["reproduction_wall_s"] = unavailable(str(err))
    results["machine"]["load_average_end"] = list(os.getloadavg())
    results["goals"] = evaluate_goals(results)
    return results


def summary_lines(results: dict) -> list[str]:
    """A short text summary: one line per figure (median [min, max]) and per goal."""
    lines = []

    def fmt(name, fig):
        if not is_figure(fig):
            return f"{name}: {fig.get('status')} ({fig.get('why')})"
        sp = fig["spread"]
        return f"{name}: {fig['median']:.4g} {fig['unit']} [{sp['min']:.4g}, {sp['max']:.4g}] (n={fig['repeats']})"

    for name, fig in results["figures"].items():
        if name == "closed_loop_profile":
            if isinstance(fig, dict) and "systems" in fig:
                for sys_name, v in fig["systems"].items():
                    lines.append(f"  profile: {100 * v['share']:5.1f} %  {sys_name}")
            continue
        if name in ("closed_loop_vs_plant", "reproduction_wall_s", "closed_loop_pairs"):
            continue  # in the side-by-side block
        if name == "inference_us_per_step" and isinstance(fig, dict) and not fig.get("status"):
            lines += [fmt(f"{name}.{k}", v) for k, v in fig.items()]
            continue
        if name == "closed_loop_removal_map" and isinstance(fig, dict) and not fig.get("status"):
            lines += [fmt(f"{name}.{k}", fig[k]) for k in ("map_off_s", "map_on_s")]
            lines.append(
                f"{name}: on / off {fig['ratio_on_over_off']:.3g} wall, {fig['ratio_on_over_off_cpu']:.3g} CPU time "
                f"({fig['sim_s']:.3g} s simulated)"
            )
            continue
        if name == "collect_episodes_per_min" and isinstance(fig, dict) and not fig.get("status"):
            lines += [fmt(f"{name}.{k}_workers", v) for k, v in fig.items() if is_figure(v)]
            if "speedup_2_over_1" in fig:
                lines.append(f"{name}.speedup_2_over_1: {fig['speedup_2_over_1']:.3g}")
            continue
        lines.append(fmt(name, fig))
        if is_figure(fig) and is_figure(fig.get("movement_primitives")):
            lines.append(
                f"  movement_primitives: {fig['movement_primitives']['median']:.4g} {fig['unit']}, "
                f"ratio {fig['ratio_movement_primitives_over_ours']:.3g}"
            )
    side = side_by_side_lines(results)
    if side:
        lines += side
    for g in results.get("goals", []):
        state = {True: "met", False: "MISSED", None: "not measured"}[g["met"]]
        value = "-" if g["value"] is None else f"{g['value']:.4g}"
        lines.append(f"goal {g['goal']} ({g['target']}): {value} -> {state}")
    return lines


def side_by_side_lines(results: dict) -> list[str]:
    """The loop against its limit, one run: plant only (pressed), closed loop with and without
    feedback, their ratios (CPU time and wall clock), and the reproduction's wall time."""
    figures = results.get("figures", {})
    lines = []

    def rtf(key):
        f = figures.get(key)
        if not is_figure(f):
            return None
        cpu = f["cpu_time"]["median"] if is_figure(f.get("cpu_time")) else float("nan")
        return f["median"], cpu

    rows = [
        ("plant only, felt pressed", "plant_only_rtf_pressed"),
        ("  ... beside the loops", "plant_only_rtf_pressed_paired"),
        ("plant only, following", "plant_only_rtf_following"),
        ("closed loop, feedback", "closed_loop_rtf"),
        ("closed loop, no feedback", "closed_loop_rtf_no_feedback"),
    ]
    measured = [(label, rtf(key)) for label, key in rows]
    if any(v is not None for _l, v in measured):
        lines.append("side by side (x real time: wall clock / CPU time):")
        for label, v in measured:
            lines.append(f"  {label:28s} " + ("not measured" if v is None else f"{v[0]:.3g} / {v[1]:.3g}"))
    ratio = figures.get("closed_loop_vs_plant")
    if isinstance(ratio, dict):
        for name in ("with_feedback", "no_feedback"):
            if f"{name}_over_plant_cpu" in ratio:
                lines.append(
                    f"  {name.replace('_', ' ')} / plant only: {ratio[name + '_over_plant']:.3g} wall, "
                    f"{ratio[name + '_over_plant_cpu']:.3g} CPU time"
                    + (
                        f"; / plant following: {ratio[name + '_over_following_cpu']:.3g} CPU time"
                        if name + "_over_following_cpu" in ratio
                        else ""
                    )
                )
    rep = figures.get("reproduction_wall_s")
    if isinstance(rep, dict):
        if "stages_sum_s" in rep:
            lines.append(f"  reproduction wall time: {rep['stages_sum_s']:.4g} s (sum of stages, {rep['source']})")
        else:
            lines.append(f"  reproduction wall time: {rep.get('status')} ({rep.get('why')})")
    return lines
