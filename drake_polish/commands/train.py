"""drake-polish train: fit a force-feedback model (PMDRNN, PMNN or linear) to training episodes."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from drake_polish.errors import InputError

HELP = "train a feedback model (pmdrnn | pmnn | linear) on a directory of training episodes"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--arch",
        choices=("pmdrnn", "pmnn", "linear"),
        default=None,
        help="model architecture (default: the config's, pmdrnn)",
    )
    parser.add_argument("--data", required=True, help="directory of episode_NNNN.npz + .json files")
    parser.add_argument("--out", required=True, help="model file to write (.pt)")
    parser.add_argument(
        "--history", default=None, help="loss history JSON (default: <out stem>.history.json beside --out)"
    )
    parser.add_argument("--config", default=None, help="TrainingConfig YAML (feedback/config.py)")
    parser.add_argument("--epochs", type=int, help="epochs (paper: 3000)")
    parser.add_argument("--lr", type=float, dest="learning_rate", help="learning rate (paper: 0.02)")
    parser.add_argument("--batch-size", type=int, help="episodes per gradient step (paper: 8)")
    parser.add_argument("--hidden-size", type=int, help="neurons per hidden layer (paper: 20)")
    parser.add_argument(
        "--hidden-layers", type=int, dest="n_hidden", help="regular sigmoid hidden layers (paper: PMNN 3, PMDRNN 1)"
    )
    parser.add_argument("--n-basis", type=int, help="phase-layer kernels (default: the episodes' skill.n_basis)")
    parser.add_argument(
        "--alpha-s", type=float, help="canonical-system constant (default: the episodes' skill.alpha_s)"
    )
    parser.add_argument(
        "--val-fraction",
        type=float,
        dest="validation_fraction",
        help="share of whole episodes held out for validation (default 0.2)",
    )
    parser.add_argument("--seed", type=int, help="seed of the split, initialisation and batches")
    parser.add_argument("--eval-every", type=int, help="free-running validation every k epochs")
    parser.add_argument(
        "--teacher-noise",
        type=float,
        help="noise std on teacher-forced C_{t-1}, C_{t-2} (units of C scale; default 1.0)",
    )
    parser.add_argument(
        "--finetune-epochs",
        type=int,
        help="experimental.finetune_epochs: free-running fine-tune epochs (PMDRNN; slow; not adopted)",
    )
    parser.add_argument(
        "--finetune-lr",
        type=float,
        dest="finetune_learning_rate",
        help="experimental.finetune_learning_rate (default 0.002)",
    )
    parser.add_argument("--threads", type=int, help="torch threads (default 1)")
    parser.add_argument(
        "--backend",
        choices=("fused", "torch", "reference"),
        help="PMDRNN training backend (default fused: the compiled kernel)",
    )
    parser.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="also write TensorBoard event files to DIR (per epoch errors, gradient norm, "
        "learning rate; the config as hparams): tensorboard --logdir DIR",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def phase_parameters(episodes, source) -> tuple[int, float] | None:
    """(n_basis, alpha_s) of the skill the episodes were made with, from their scenario."""
    from drake_polish.scenario import load_scenario

    found = set()
    for ep in episodes:
        if getattr(ep, "scenario", ""):
            skill = load_scenario(data=ep.scenario).skill
            found.add((int(skill.n_basis), float(skill.alpha_s)))
    if len(found) > 1:
        raise InputError(
            source,
            f"episodes come from skills with different phase kernels {sorted(found)}; pass --n-basis and --alpha-s",
        )
    return found.pop() if found else None


def build_config(args, episodes):
    from drake_polish.feedback.config import load_training_config, validate_training_config

    config = load_training_config(args.config or None)
    top = {
        k: getattr(args, k)
        for k in (
            "epochs",
            "learning_rate",
            "batch_size",
            "validation_fraction",
            "seed",
            "eval_every",
            "teacher_noise",
            "threads",
            "backend",
        )
    }
    config = dataclasses.replace(config, **{k: v for k, v in top.items() if v is not None})
    experimental = {k: getattr(args, k) for k in ("finetune_epochs", "finetune_learning_rate")}
    config.experimental = dataclasses.replace(
        config.experimental, **{k: v for k, v in experimental.items() if v is not None}
    )
    model = {
        "arch": args.arch,
        "hidden_size": args.hidden_size,
        "n_hidden": args.n_hidden,
        "n_basis": args.n_basis,
        "alpha_s": args.alpha_s,
    }
    if args.n_basis is None or args.alpha_s is None:
        phase = phase_parameters(episodes, args.data)
        if phase is not None:
            model["n_basis"] = args.n_basis if args.n_basis is not None else phase[0]
            model["alpha_s"] = args.alpha_s if args.alpha_s is not None else phase[1]
    config.model = dataclasses.replace(config.model, **{k: v for k, v in model.items() if v is not None})
    validate_training_config(config, args.config or "command line")
    return config


def run(args: argparse.Namespace) -> int:
    from drake_polish.data.datasets import load_episodes
    from drake_polish.feedback.checkpoint import save_checkpoint
    from drake_polish.feedback.training import train
    from drake_polish.fileio import write_json

    episodes = load_episodes(args.data)
    config = build_config(args, episodes)
    out = Path(args.out)
    history_path = Path(args.history) if args.history else out.with_name(out.stem + ".history.json")
    model, history = train(config, episodes, progress=not args.no_progress, tensorboard=args.tensorboard)
    history["data"] = str(args.data)
    summary = {
        "config": history["config"],
        "final": history["final"],
        "data": str(args.data),
        "train_episodes": history["train_episodes"],
        "val_episodes": history["val_episodes"],
        "error_measure": history["error_measure"],
        "wall_time_s": history["wall_time_s"],
    }
    save_checkpoint(out, model, training=summary)
    write_json(history_path, history)
    final = history["final"]
    line = ", ".join(f"{k} {v:.4g}" for k, v in final.items())
    print(f"{model.arch}: {len(episodes)} episodes, {history['wall_time_s']:.1f} s; {line}")
    print(f"wrote {out} and {history_path}" + (f"; TensorBoard: {args.tensorboard}" if args.tensorboard else ""))
    return 0
