"""Training a feedback model on a dataset of episodes (a directory of episode_NNNN.npz
written by `drake-polish collect` or `reproduce`), without a simulator.

    python examples/train_on_dataset.py runs/demo/dataset1 [--arch pmdrnn] [--epochs 300] [--out model.pt]
"""

import argparse
import dataclasses

from drake_polish.data.datasets import load_episodes
from drake_polish.feedback.checkpoint import save_checkpoint
from drake_polish.feedback.config import TrainingConfig
from drake_polish.feedback.training import train
from drake_polish.scenario import load_scenario


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", help="a dataset directory")
    parser.add_argument("--arch", default="pmdrnn", choices=("pmnn", "pmdrnn", "linear"))
    parser.add_argument("--epochs", type=int, default=300)
    parser.add_argument("--out", default="model.pt")
    args = parser.parse_args()

    episodes = load_episodes(args.data)
    config = TrainingConfig(epochs=args.epochs)
    # The phase-modulated layer uses the skill's own kernels: read them from the scenario the
    # episodes were collected in.
    skill = load_scenario(data=episodes[0].scenario).skill
    config.model = dataclasses.replace(config.model, arch=args.arch, n_basis=skill.n_basis, alpha_s=skill.alpha_s)
    model, history = train(config, episodes)
    save_checkpoint(args.out, model, training={"final": history["final"], "data": args.data})
    print(f"{args.arch} on {len(episodes)} episodes: {history['final']}; wrote {args.out}")


if __name__ == "__main__":
    main()
