"""Benchmark of the feedback models' training and inference (issue 5's performance goal).

Training: PMDRNN and PMNN at the paper's settings (lr 0.02, batch 8, 20 neurons, 5 layers,
SSE loss) on synthetic episodes of the default dataset's size (24 episodes x 25 s x 50 Hz,
feedback/synthetic.py, dynamic target), `--epochs` epochs (3000 = the paper's); with fewer
epochs the 3000-epoch time is extrapolated as fixed cost + 3000 x time per epoch and marked
so. Wall and process CPU time are both reported: on a shared machine the wall time includes
waiting for other processes.

Inference: one 50 Hz step of the numpy models (what FeedbackCoupling calls), median us.

The PMDRNN's fused backend runs on the C lockstep kernel where `pip install -e .` built it
("kernel": "lanes"), else on the numba kernel ("numba"); DRAKE_POLISH_NUMBA_KERNEL=1 forces
the latter, DRAKE_POLISH_KERNEL_THREADS=2 the C kernel's two-thread pipeline. The load
average before and after each run is recorded: the machine is shared, and wall times include
waiting for the other processes.

    .venv/bin/python drake_polish/bench/training.py                    # 3000 epochs, both models
    .venv/bin/python drake_polish/bench/training.py --epochs 100 --backends fused,torch
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

from drake_polish.feedback.config import FeedbackConfig, TrainingConfig
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.pmdrnn_kernel import kernel_threads, lanes_available
from drake_polish.feedback.synthetic import synthetic_episodes
from drake_polish.feedback.training import train
from drake_polish.fileio import write_json

PAPER_EPOCHS = 3000


def bench_train(arch: str, backend: str, epochs: int, episodes) -> dict:
    warm = TrainingConfig(model=FeedbackConfig(arch=arch), epochs=1, backend=backend)
    t0 = time.perf_counter()
    train(warm, episodes, progress=False)  # one-time costs: imports, numba cache loading
    first_call = time.perf_counter() - t0
    cfg = TrainingConfig(model=FeedbackConfig(arch=arch), epochs=epochs, backend=backend)
    load_before = os.getloadavg()[0]
    w0, c0 = time.perf_counter(), time.process_time()
    model, history = train(cfg, episodes, progress=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    kernel = None
    if arch == "pmdrnn" and backend == "fused":
        kernel = f"lanes, {kernel_threads()} thread(s)" if lanes_available() else "numba"
    per_epoch = history["epoch_time_s"]
    fixed = max(wall - per_epoch * epochs, 0.0)
    return {
        "arch": arch,
        "backend": backend,
        "epochs_run": epochs,
        "wall_s": wall,
        "cpu_s": cpu,
        "epoch_ms": 1e3 * per_epoch,
        "cpu_epoch_ms": 1e3 * cpu / max(epochs, 1),
        "first_call_s": first_call,
        "fixed_s": fixed,
        "train_s_3000": fixed + PAPER_EPOCHS * per_epoch,
        "cpu_s_3000": cpu / max(epochs, 1) * PAPER_EPOCHS,
        "extrapolated": epochs != PAPER_EPOCHS,
        "final": history["final"],
        "n_parameters": history["n_parameters"],
        "kernel": kernel,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "train_episodes": len(history["train_episodes"]),
        "val_episodes": len(history["val_episodes"]),
        "model": model,
    }


def bench_inference(model, steps: int = 2000, repeats: int = 7) -> tuple[float, float]:
    """Median (wall, CPU) us of one numpy step (no batch dimension)."""
    npm = numpy_from_torch(model)
    rng = np.random.default_rng(0)
    dF = rng.normal(size=(steps, 6))
    state = npm.initial_state()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(steps):
            _, state = npm.step(dF[k], 0.5, 0.5, state)
        wall.append(1e6 * (time.perf_counter() - t0) / steps)
        cpu.append(1e6 * (time.process_time() - c0) / steps)
    return statistics.median(wall), statistics.median(cpu)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--epochs", type=int, default=PAPER_EPOCHS)
    p.add_argument("--archs", default="pmdrnn,pmnn")
    p.add_argument("--backends", default="fused", help="PMDRNN backends: fused,torch,reference")
    p.add_argument("--episodes", type=int, default=24)
    p.add_argument("--duration", type=float, default=25.0)
    p.add_argument("--out", default="runs/bench_training.json")
    args = p.parse_args(argv)
    episodes = synthetic_episodes(args.episodes, duration=args.duration, target="dynamic", seed=0)
    results = []
    for arch in args.archs.split(","):
        for backend in args.backends.split(",") if arch == "pmdrnn" else ["torch"]:
            r = bench_train(arch, backend, args.epochs, episodes)
            r["inference_us_per_step"], r["inference_cpu_us_per_step"] = bench_inference(r.pop("model"))
            results.append(r)
            print(
                f"{arch:7s} {backend:9s} {r['epochs_run']} epochs"
                f"{' [' + r['kernel'] + ']' if r['kernel'] else ''}: {r['wall_s']:.1f} s wall "
                f"({r['cpu_s']:.1f} s CPU), {r['epoch_ms']:.1f} ms/epoch; 3000 epochs "
                f"{'~' if r['extrapolated'] else ''}{r['train_s_3000']:.0f} s wall, "
                f"{r['cpu_s_3000']:.0f} s CPU; first call {r['first_call_s']:.1f} s; "
                f"val error {r['final'].get('val_error', float('nan')):.3g}; "
                f"numpy step {r['inference_us_per_step']:.1f} us wall, "
                f"{r['inference_cpu_us_per_step']:.1f} us CPU; load {r['load_before']:.1f} -> "
                f"{r['load_after']:.1f}",
                flush=True,
            )
    load = os.getloadavg()
    write_json(
        args.out,
        {
            "results": results,
            "episodes": args.episodes,
            "duration_s": args.duration,
            "load_average": load,
            "cpus": os.cpu_count(),
            "note": "measured under shared load" if load[0] > 1.0 else "",
        },
    )
    print(f"load average {load[0]:.2f} on {os.cpu_count()} CPUs; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
