"""TensorBoard event files of a training (feedback/tensorboard.py's TensorBoardLog), read back with
tensorboard's own EventAccumulator: the per-epoch scalars are the history's, the learning rate
the config's, the hparams the config with the final errors as metrics; and a training with
event files gives the same model and history, bit for bit, as one without."""

import json
import math

import numpy as np
import pytest
import torch

pytest.importorskip("tensorboard")

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402
from tensorboard.plugins.hparams import plugin_data_pb2  # noqa: E402

from drake_polish import cli  # noqa: E402
from drake_polish.data.datasets import episode_filename, save_episode  # noqa: E402
from drake_polish.feedback.config import (  # noqa: E402
    ExperimentalTrainingConfig,
    FeedbackConfig,
    SurrogateConfig,
    TrainingConfig,
)
from drake_polish.feedback.synthetic import synthetic_episodes  # noqa: E402
from drake_polish.feedback.training import train  # noqa: E402


def _events(log_dir):
    acc = EventAccumulator(str(log_dir), size_guidance={"scalars": 0, "tensors": 0})
    acc.Reload()
    return acc


def _scalars(acc, tag):
    return [(e.step, e.value) for e in acc.Scalars(tag)]


def _f32(values):
    """What an event file holds: float32 (the Summary proto's simple_value)."""
    return [float(np.float32(v)) for v in values]


def _hparams(acc):
    """{name: value} of the session-start hparams summary in the run's event files."""
    content = acc.SummaryMetadata("_hparams_/session_start_info").plugin_data.content
    data = plugin_data_pb2.HParamsPluginData.FromString(content)
    out = {}
    for k, v in data.session_start_info.hparams.items():
        kind = v.WhichOneof("kind")
        out[k] = getattr(v, kind)
    return out


def _config(arch, **kw):
    return TrainingConfig(model=FeedbackConfig(arch=arch, n_basis=8), epochs=6, eval_every=2, learning_rate=0.01, **kw)


@pytest.mark.parametrize("arch", ["pmdrnn", "pmnn"])
def test_event_files_hold_the_history(tmp_path, arch):
    episodes = synthetic_episodes(6, duration=2.0, seed=3)
    finetune = ExperimentalTrainingConfig(finetune_epochs=2 if arch == "pmdrnn" else 0, finetune_learning_rate=0.002)
    config = _config(arch, experimental=finetune)
    model, history = train(config, episodes, progress=False, tensorboard=tmp_path / "tb")
    acc = _events(tmp_path / "tb")
    epochs = history["epoch"]
    assert len(epochs) == (8 if arch == "pmdrnn" else 6)
    assert _scalars(acc, "error/train") == list(zip(epochs, _f32(history["train_error"])))
    assert _scalars(acc, "error/val_teacher") == list(zip(epochs, _f32(history["val_error_teacher"])))
    assert _scalars(acc, "grad_norm/max") == list(zip(epochs, _f32(history["grad_norm"])))
    # free-running validation only where the training evaluated it (every 2nd epoch for PMDRNN)
    evaluated = [(e, v) for e, v in zip(epochs, history["val_error"]) if v is not None]
    assert _scalars(acc, "error/val") == [(e, float(np.float32(v))) for e, v in evaluated]
    if arch == "pmdrnn":
        assert [e for e, _ in evaluated] == [2, 4, 6, 8]
    lr = [config.learning_rate if p == "teacher" else finetune.finetune_learning_rate for p in history["phase"]]
    assert _scalars(acc, "learning_rate") == list(zip(epochs, _f32(lr)))
    # final errors as scalars and as the hparams' metrics; the config as hparams
    for key, value in history["final"].items():
        assert _scalars(acc, f"final/{key}") == [(epochs[-1], float(np.float32(value)))]
    hp = _hparams(acc)
    assert hp["model.arch"] == arch and hp["epochs"] == 6 and hp["learning_rate"] == pytest.approx(0.01)
    assert hp["model.n_basis"] == 8 and hp["n_parameters"] == history["n_parameters"]
    assert hp["experimental.surrogate.delay_samples"] == 0
    assert json.loads(json.dumps(history))  # the history itself stays plain JSON


def test_linear_and_surrogate_write_their_events(tmp_path):
    episodes = synthetic_episodes(6, duration=2.0, seed=3)
    _, history = train(_config("linear"), episodes, progress=False, tensorboard=tmp_path / "lin")
    acc = _events(tmp_path / "lin")
    assert sorted(t for t in acc.Tags()["scalars"]) == sorted(f"final/{k}" for k in history["final"])
    assert _hparams(acc)["model.arch"] == "linear"
    config = _config("pmnn", experimental=ExperimentalTrainingConfig(surrogate=SurrogateConfig(epochs=3, alpha=25.0)))
    _, history = train(config, episodes, progress=False, tensorboard=tmp_path / "sur")
    acc = _events(tmp_path / "sur")
    record = history["surrogate"]
    assert _scalars(acc, "surrogate/train_rmse_n") == list(zip(record["epoch"], _f32(record["train_rmse_n"])))


def _without_times(history):
    return {k: v for k, v in history.items() if k not in ("wall_time_s", "epoch_time_s")}


@pytest.mark.parametrize("arch", ["pmdrnn", "pmnn"])
def test_training_is_bit_identical_with_or_without_event_files(tmp_path, arch):
    episodes = synthetic_episodes(6, duration=2.0, seed=5)
    config = _config(arch)
    plain, h_plain = train(config, episodes, progress=False)
    logged, h_logged = train(config, episodes, progress=False, tensorboard=tmp_path / "tb")
    a, b = plain.state_dict(), logged.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert _without_times(h_plain) == _without_times(h_logged)
    assert all(math.isfinite(v) for v in h_plain["train_error"])


def test_train_command_writes_event_files_only_when_asked(tmp_path):
    data = tmp_path / "data"
    for i, ep in enumerate(synthetic_episodes(5, duration=2.0, seed=4)):
        save_episode(data / episode_filename(i), ep)

    def train(out, *extra):
        args = ["train", "--arch", "pmnn", "--data", str(data), "--out", str(out), "--epochs", "3"]
        return cli.main(args + ["--n-basis", "8", "--no-progress", *extra])

    assert train(tmp_path / "a.pt") == 0
    assert not list(tmp_path.rglob("events.out.tfevents.*"))  # off by default
    tb = tmp_path / "tb"
    assert train(tmp_path / "b.pt", "--tensorboard", str(tb)) == 0
    history = json.loads((tmp_path / "b.history.json").read_text())
    assert _scalars(_events(tb), "error/train") == list(zip(history["epoch"], _f32(history["train_error"])))


def test_the_reproduction_writes_one_training_per_directory(tmp_path):
    from drake_polish.study.jobs import train_and_save
    from drake_polish.study.layout import RunLayout
    from drake_polish.study.reproduce import tensorboard_dir

    layout = RunLayout(tmp_path / "run")
    assert tensorboard_dir(layout, "dataset1", "pmdrnn") == tmp_path / "run" / "tensorboard" / "dataset1" / "pmdrnn"
    assert tensorboard_dir(layout, "dataset2", "pmnn", seed=3).name == "pmnn_seed3"
    episodes = synthetic_episodes(5, duration=2.0, seed=4)
    tb = tensorboard_dir(layout, "dataset1", "pmnn")
    for _ in range(2):  # a training redone (after an interrupt) replaces the earlier event files
        train_and_save(_config("pmnn"), episodes, tmp_path / "m.pt", tmp_path / "h.json", tensorboard=str(tb))
    assert len(list(tb.glob("events.out.tfevents.*"))) == 1
    history = json.loads((tmp_path / "h.json").read_text())
    assert _scalars(_events(tb), "error/train") == list(zip(history["epoch"], _f32(history["train_error"])))
