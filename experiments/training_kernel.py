"""Does a PMDRNN's training depend on the compiled kernel that runs it? Retrains one model
of a data-scaling study (`drake-polish scaling`) on the C lockstep kernel and on the numba
one, from the same data, settings and seed, and compares both with the study's stored
history.

    .venv/bin/python experiments/training_kernel.py --study runs/scaling [--size n019] [--seed 0]
        [--out runs/training_kernel.json]

Why: the study's PMDRNN numbers differed between two machines from 19 episodes on while
everything else agreed to the digit. The C kernel and numba sum in different orders (8
sequences in lockstep against one at a time), so their float32 results differ in the last
bits; over 300 epochs the training may amplify that. Each retraining runs in its own process
(the kernel is chosen per process: DRAKE_POLISH_NUMBA_KERNEL=1 forces numba).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from drake_polish.errors import InputError, exit_code
from drake_polish.fileio import read_json, write_json

KEYS = ("train_error", "train_error_teacher", "val_error", "val_error_teacher")


def retrain(study: Path, size: str, seed: int, out: Path) -> None:
    """One training of the study's `size`/`seed_K` PMDRNN into out/ (history.json)."""
    from drake_polish.data.datasets import load_episodes
    from drake_polish.scenario import load_scenario
    from drake_polish.study.jobs import paper_training_config, train_and_save
    from drake_polish.study.layout import load_config

    epochs = load_config(study / "reproduce.yaml").epochs
    config = paper_training_config(load_scenario(study / "scenario.yaml"), "pmdrnn", epochs, seed)
    train_and_save(config, load_episodes(study / "sets" / size), out / "pmdrnn.pt", out / "history.json")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--study", type=Path, required=True, help="a drake-polish scaling directory")
    p.add_argument("--size", default="n019", help="its training set (sets/<size>, default n019)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="the comparison as JSON")
    p.add_argument("--retrain-into", type=Path, default=None, help=argparse.SUPPRESS)  # the child process
    args = p.parse_args(argv)
    if args.retrain_into is not None:
        retrain(args.study, args.size, args.seed, args.retrain_into)
        return 0
    stored = args.study / args.size / f"seed_{args.seed}" / "pmdrnn_history.json"
    if not stored.is_file():
        raise InputError(stored, "no such training history in the study")
    ref = read_json(stored)
    result = {"study": str(args.study), "size": args.size, "seed": args.seed, "stored": ref["final"]}
    for kernel, env in (("lanes", {"DRAKE_POLISH_NUMBA_KERNEL": "0"}), ("numba", {"DRAKE_POLISH_NUMBA_KERNEL": "1"})):
        with tempfile.TemporaryDirectory() as tmp:
            cmd = [sys.executable, __file__, "--study", str(args.study), "--size", args.size, "--seed", str(args.seed)]
            subprocess.run(cmd + ["--retrain-into", tmp], check=True, env={**os.environ, **env})
            h = read_json(Path(tmp) / "history.json")
        same = sum(a == b for a, b in zip(h["train_error"], ref["train_error"]))
        result[kernel] = {
            "ran": h.get("kernel"),
            "final": h["final"],
            "epochs_equal_to_stored": same,
            "epochs": len(ref["train_error"]),
        }
        print(f"{kernel} ({h.get('kernel')}): {json.dumps({k: round(h['final'][k], 5) for k in KEYS})}; "
              f"{same} of {len(ref['train_error'])} epochs equal to the stored history")  # fmt: skip
    print(
        f"stored: {json.dumps({k: round(ref['final'][k], 5) for k in KEYS})} (kernel {ref.get('kernel', 'not recorded')})"
    )
    if args.out is not None:
        write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(exit_code("training_kernel.py", main))
