"""DAgger's pairs (feedback/dagger.py) and how training reads them: a pair's C_{t-1},
C_{t-2} come from the model's own fed-back outputs (`C_fed_back`), not from the target, on
every backend; rollouts round-trip through their files; labels are the expert's coupling at
the rollout's phases."""

import numpy as np
import pytest
import torch

from drake_polish.errors import InputError
from drake_polish.feedback.config import FeedbackConfig, TrainingConfig
from drake_polish.feedback.dagger import LoopPairs, Rollout, label, load_rollout, rollout_of_log, save_rollout
from drake_polish.feedback.data import Padded
from drake_polish.feedback.ilc import PhaseCoupling
from drake_polish.feedback.inference import numpy_from_torch
from drake_polish.feedback.synthetic import synthetic_episodes
from drake_polish.feedback.training import normalized_error, train


def _pairs(seed=11, n=6):
    """Synthetic episodes as loop pairs whose fed-back sequence is not their target."""
    rng = np.random.default_rng(seed)
    out = []
    for ep in synthetic_episodes(n, duration=2.0, seed=seed):
        fed_back = 0.5 * ep.C + 0.3 * rng.normal(size=ep.C.shape) * np.abs(ep.C).mean()
        out.append(LoopPairs(ep.t, ep.dF, ep.s, ep.u, ep.C, fed_back))
    return out


def _config(backend, epochs=3):
    return TrainingConfig(
        model=FeedbackConfig(arch="pmdrnn", n_basis=10, hidden_size=8),
        epochs=epochs,
        backend=backend,
        teacher_noise=0.0,
        eval_every=1,
        seed=0,
    )


def _parameters(model):
    return torch.cat([p.detach().double().flatten() for p in model.parameters()])


def test_padded_takes_the_fed_back_sequence_or_the_target():
    pairs = _pairs()
    plain = synthetic_episodes(2, duration=2.0, seed=3)
    data = Padded.stack([pairs[0], plain[0]])
    n0, n1 = data.lengths
    np.testing.assert_array_equal(data.C_in[0, :n0], pairs[0].C_fed_back)
    np.testing.assert_array_equal(data.C_in[1, :n1], plain[0].C)  # teacher forcing
    np.testing.assert_array_equal(data.C[0, :n0], pairs[0].C)  # the loss stays on the label


def test_training_reads_the_fed_back_outputs_on_every_backend():
    """The same pairs give the same model on the fused kernel and on torch autograd, a
    different one once C_fed_back is dropped (so it is read), and the history's
    teacher-forced validation error is the model run on the validation pairs' C_fed_back."""
    pairs = _pairs()
    models = {}
    for backend in ("fused", "torch", "reference"):
        models[backend], history = train(_config(backend), pairs, progress=False)
    for backend in ("torch", "reference"):
        np.testing.assert_allclose(_parameters(models[backend]), _parameters(models["fused"]), rtol=2e-3, atol=2e-5)
    teacher_forced = [LoopPairs(p.t, p.dF, p.s, p.u, p.C, p.C) for p in pairs]
    other, _ = train(_config("fused"), teacher_forced, progress=False)
    assert float((_parameters(other) - _parameters(models["fused"])).abs().max()) > 1e-3

    model, history = train(_config("torch", epochs=2), pairs, progress=False)
    val = Padded.stack([pairs[int(i)] for i in history["val_episodes"]])
    with torch.no_grad():
        pred = model(torch.as_tensor(val.dF, dtype=model.dtype), val.s, val.u, C_teacher=torch.as_tensor(val.C_in))
    expected = normalized_error(pred.double().numpy(), val, model.C_scale.double().numpy())
    assert history["final"]["val_error_teacher"] == pytest.approx(expected, rel=1e-5)


def test_rollout_of_a_log_labels_and_round_trip(tmp_path):
    """C_fed_back is the model run over the logged dF; the label is the expert's C at the
    rollout's phases; the files give back what was written; a missing or broken one is an
    InputError naming it."""
    episodes = synthetic_episodes(4, duration=2.0, seed=2)
    torch_model, _ = train(_config("fused", epochs=2), episodes, progress=False)
    model = numpy_from_torch(torch_model)
    ep = episodes[0]
    log = {"t": ep.t, "dF": ep.dF, "phase": np.stack([ep.s, ep.u], axis=1)}
    r = rollout_of_log(log, model, {"force_rmse_n": 1.5})
    np.testing.assert_allclose(r.C_fed_back, model.rollout(ep.dF, ep.s, ep.u))
    expert = PhaseCoupling(ep.s[::-3], 2.0 * ep.C[::-3])  # coarser and in another order
    pairs = label(r, expert)
    xs, ys = ep.s[::-3], 2.0 * ep.C[::-3]
    order = np.argsort(xs)
    for j in range(3):
        ref = np.interp(ep.s, xs[order], ys[order, j])
        np.testing.assert_allclose(pairs.C[:, j], ref)
    np.testing.assert_array_equal(pairs.C_fed_back, r.C_fed_back)

    path = save_rollout(tmp_path / "r" / "episode_0000", r)
    back = load_rollout(path)
    for k in ("t", "dF", "s", "u", "C_fed_back"):
        np.testing.assert_array_equal(getattr(back, k), getattr(r, k))
    assert back.metrics == {"force_rmse_n": 1.5}
    with pytest.raises(InputError, match="episode_0001"):
        load_rollout(tmp_path / "r" / "episode_0001.npz")
    bad = tmp_path / "r" / "episode_0002.npz"
    bad.write_bytes(b"not a zip")
    bad.with_suffix(".json").write_text("{}")
    with pytest.raises(InputError, match="episode_0002"):
        load_rollout(bad)
    short = Rollout(r.t, r.dF, r.s, r.u, r.C_fed_back[:-1])
    save_rollout(tmp_path / "r" / "episode_0003", short)
    with pytest.raises(InputError, match="C_fed_back has shape"):
        load_rollout(tmp_path / "r" / "episode_0003.npz")
