"""What the closed-loop figures run on: the nominal scenario, the skill (given or freshly
demonstrated) and the feedback (a checkpoint or the zero-output stand-in PMDRNN)."""

from __future__ import annotations

import time
from pathlib import Path

import torch

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import need
from drake_polish.feedback import inference
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario


def nominal_scenario():
    return load_scenario(filename=NOMINAL_SCENARIO)


def prepare_skill(config: BenchConfig, scratch: Path, scenario=None) -> tuple[str, dict]:
    """(skill directory, how it was made): the given one, or a fresh demonstration."""
    if config.skill is not None:
        return str(config.skill), {"source": str(config.skill)}
    demonstrate = need("drake_polish.sim.demonstrator", "demonstrate_skill")
    scenario = scenario or nominal_scenario()
    out = scratch / "skill"
    start = time.perf_counter()
    summary = demonstrate(scenario, out, duration=config.skill_duration, progress=False)
    return str(out), {
        "source": "demonstrated by the benchmark",
        "duration_s": summary["duration_s"],
        "demonstration_wall_s": time.perf_counter() - start,
    }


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
