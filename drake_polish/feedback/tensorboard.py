"""A training's TensorBoard event files (train(..., tensorboard=DIR), off by default), written
from its history (feedback/training.py): the log reads the history and changes nothing of the
training. Needs the tensorboard package (the `tensorboard` extra)."""

from __future__ import annotations

from drake_polish.errors import InputError


def _hparam_value(v):
    """A TensorBoard hparam: numbers, strings and booleans as they are; None and lists as text."""
    return v if isinstance(v, (bool, int, float, str)) else str(v)


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = _hparam_value(v)
    return out


class TensorBoardLog:
    """The TensorBoard event files of one training (torch.utils.tensorboard), written from the
    history as each epoch ends (so `tensorboard --logdir` shows the curves live):

      error/train, error/val_teacher, error/val  the history's train_error, val_error_teacher
                                                 and val_error (free-running, only the epochs
                                                 it was evaluated), step = the history's epoch
      grad_norm/max                              the epoch's largest batch gradient norm
      learning_rate                              the optimiser's learning rate in the epoch
      surrogate/train_rmse_n, surrogate/val_rmse_n   the surrogate fine-tune's epochs
      hparams                                    the TrainingConfig (flattened: model.arch, ...)
                                                 with history["final"] as metrics final/<key>

    It only reads the history: the training's numbers are the same with or without it."""

    def __init__(self, log_dir):
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise InputError(
                str(log_dir),
                "TensorBoard logging needs the tensorboard package: pip install 'drake_polish[tensorboard]'",
            ) from None
        self.log_dir = str(log_dir)
        self.writer = SummaryWriter(log_dir=self.log_dir, flush_secs=5)

    def epoch(self, history: dict, learning_rate: float) -> None:
        w, step = self.writer, history["epoch"][-1]
        w.add_scalar("error/train", history["train_error"][-1], step)
        for key, tag in (("val_error_teacher", "error/val_teacher"), ("val_error", "error/val")):
            if history[key][-1] is not None:
                w.add_scalar(tag, history[key][-1], step)
        w.add_scalar("grad_norm/max", history["grad_norm"][-1], step)
        w.add_scalar("learning_rate", learning_rate, step)

    def surrogate_epoch(self, record: dict) -> None:
        step = record["epoch"][-1]
        self.writer.add_scalar("surrogate/train_rmse_n", record["train_rmse_n"][-1], step)
        if record["val_rmse_n"][-1] is not None:
            self.writer.add_scalar("surrogate/val_rmse_n", record["val_rmse_n"][-1], step)

    def finish(self, history: dict) -> None:
        """The config as hparams, the final errors as their metrics (and as scalars)."""
        from torch.utils.tensorboard.summary import hparams

        metrics = {f"final/{k}": float(v) for k, v in history["final"].items()}
        params = _flat(history["config"])
        params["n_parameters"] = int(history["n_parameters"])
        file_writer = self.writer._get_file_writer()
        for proto in hparams(params, metrics):
            file_writer.add_summary(proto)
        step = history["epoch"][-1] if history["epoch"] else 0
        for tag, value in metrics.items():
            self.writer.add_scalar(tag, value, step)

    def close(self) -> None:
        self.writer.close()
