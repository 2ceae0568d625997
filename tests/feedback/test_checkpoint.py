"""Model files: round trip, metadata, and a clear InputError for bad files (never code)."""

import json
import os

import numpy as np
import pytest
import torch

from drake_polish.errors import InputError
from drake_polish.feedback.checkpoint import FORMAT, load_checkpoint, read_checkpoint, save_checkpoint
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.models import build_model


def _model(arch="pmdrnn", **kw):
    torch.manual_seed(1)
    m = build_model(FeedbackConfig(arch=arch, n_basis=12, alpha_s=2.0, **kw))
    m.set_normalization(np.arange(6.0), np.arange(1.0, 7.0), [1.0, 2.0, 3.0])
    return m


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_round_trip(tmp_path, arch):
    m = _model(arch)
    path = save_checkpoint(tmp_path / "sub" / "model.pt", m, training={"epochs": 3})
    back = load_checkpoint(path)
    assert type(back) is type(m) and back.config == m.config
    for (k, a), (k2, b) in zip(m.state_dict().items(), back.state_dict().items()):
        assert k == k2 and torch.equal(a, b)
    meta = back.meta
    assert meta["format"] == FORMAT and meta["arch"] == arch
    assert meta["phase"] == {"n_basis": 12, "alpha_s": 2.0, "kernels": "PhaseKernels.evenly_in_time"}
    assert meta["normalization"]["C_scale"] == [1.0, 2.0, 3.0]
    assert meta["sizes"]["n_parameters"] == m.n_parameters() and meta["training"] == {"epochs": 3}
    assert np.allclose(back.kernels.centres, m.kernels.centres)
    assert not list(tmp_path.glob("sub/.*tmp*"))  # written atomically


def test_round_trip_keeps_the_recurrence(tmp_path):
    m = _model("pmdrnn", recurrence="diagonal")
    path = save_checkpoint(tmp_path / "model.pt", m)
    back = load_checkpoint(path)
    assert back.config.recurrence == "diagonal" and back.meta["config"]["recurrence"] == "diagonal"
    assert back.gru.U.shape == (3 * 20,) and torch.equal(back.gru.U, m.gru.U)
    assert back.meta["sizes"]["n_parameters"] == m.n_parameters() < _model("pmdrnn").n_parameters()


def test_files_without_recurrence_load_as_full(tmp_path):
    """Model files written before FeedbackConfig.recurrence existed have no such key."""
    m = _model("pmdrnn")
    path = save_checkpoint(tmp_path / "m.pt", m)
    obj = torch.load(path, weights_only=True)
    meta = json.loads(obj["meta"])
    assert meta["config"].pop("recurrence") == "full"
    obj["meta"] = json.dumps(meta)
    torch.save(obj, path)
    back = load_checkpoint(path)
    assert back.config.recurrence == "full" and torch.equal(back.gru.U, m.gru.U)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such model file") as err:
        load_checkpoint(tmp_path / "none.pt")
    assert str(tmp_path / "none.pt") in str(err.value)


def test_corrupt_file(tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", _model())
    data = path.read_bytes()
    for bad in (data[: len(data) // 2], b"not a model", os.urandom(256)):
        path.write_bytes(bad)
        with pytest.raises(InputError, match="not a readable model file") as err:
            load_checkpoint(path)
        assert str(path) in str(err.value)


class _Exploit:
    def __reduce__(self):
        return (os.system, ("touch pwned",))


def test_pickled_code_is_never_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    torch.save({"meta": "{}", "state_dict": {}, "x": _Exploit()}, tmp_path / "evil.pt")
    with pytest.raises(InputError, match="not a readable model file"):
        load_checkpoint(tmp_path / "evil.pt")
    assert not (tmp_path / "pwned").exists()


def test_wrong_architecture(tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", _model("pmnn"))
    with pytest.raises(InputError, match="is a pmnn model, expected pmdrnn"):
        load_checkpoint(path, arch="pmdrnn")


def _rewrite_meta(path, **changes):
    obj = torch.load(path, weights_only=True)
    meta = json.loads(obj["meta"])
    for key, value in changes.items():
        target = meta
        *parents, last = key.split(".")
        for p in parents:
            target = target[p]
        target[last] = value
    obj["meta"] = json.dumps(meta)
    torch.save(obj, path)


@pytest.mark.parametrize(
    "changes,match",
    [
        ({"arch": "pmnn", "config.arch": "pmnn"}, "weights do not fit a pmnn"),
        ({"config.hidden_size": 21}, "weights do not fit a pmdrnn"),
        ({"config.recurrence": "diagonal"}, "weights do not fit a pmdrnn"),
        ({"config.recurrence": "sparse"}, "unknown recurrence 'sparse'"),
        ({"arch": "pmnn"}, "config says pmdrnn, file says pmnn"),
        ({"arch": "transformer"}, "unknown architecture"),
        ({"format": "something.else"}, "not a drake_polish model file"),
        ({"version": 99}, "unsupported model file version"),
    ],
)
def test_mismatched_metadata(tmp_path, changes, match):
    path = save_checkpoint(tmp_path / "m.pt", _model("pmdrnn"))
    _rewrite_meta(path, **changes)
    with pytest.raises(InputError, match=match) as err:
        load_checkpoint(path)
    assert str(path) in str(err.value)


def test_not_a_model_dict(tmp_path):
    torch.save({"weights": torch.zeros(3)}, tmp_path / "x.pt")
    with pytest.raises(InputError, match="no meta / state_dict"):
        read_checkpoint(tmp_path / "x.pt")
