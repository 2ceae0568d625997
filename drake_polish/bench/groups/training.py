"""The training group: PMNN and PMDRNN over the paper's 3000 epochs, and per epoch."""

from __future__ import annotations

import statistics

import numpy as np

from drake_polish.bench.config import REFERENCE_EPOCHS, BenchConfig
from drake_polish.bench.figures import Unavailable, bench_module, figure, need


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
