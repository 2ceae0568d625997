"""The inference group: one 50 Hz step of the numpy models (and torch's for contrast)."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import torch

from drake_polish.bench.config import BenchConfig
from drake_polish.bench.figures import figure, need
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.models import build_model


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
