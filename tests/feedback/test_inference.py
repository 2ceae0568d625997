"""Numpy inference equals the torch models (1e-6) and needs no torch."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from drake_polish.feedback.checkpoint import save_checkpoint
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.inference import NumpyPMDRNN, load_feedback, numpy_from_torch
from drake_polish.feedback.models import build_model


def _model(arch, dtype=torch.float32, recurrence="full"):
    torch.manual_seed(4)
    m = build_model(FeedbackConfig(arch=arch, recurrence=recurrence)).to(dtype)
    if arch == "linear":
        with torch.no_grad():
            m.K.normal_()
    m.set_normalization([1.0, -2.0, 0.5, 0.0, 0.1, 0.0], [5.0, 5.0, 8.0, 0.2, 0.2, 0.05], [10.0, 5.0, 20.0])
    return m


def _inputs(batch=2, steps=150):
    rng = np.random.default_rng(5)
    dF = rng.normal(size=(batch, steps, 6)) * [5, 5, 8, 0.2, 0.2, 0.05]
    s = np.exp(-np.linspace(0.0, 1.0, steps))[None].repeat(batch, 0)
    return dF, s, 1.0 * s


@pytest.mark.parametrize(
    "arch,recurrence", [("linear", "full"), ("pmnn", "full"), ("pmdrnn", "full"), ("pmdrnn", "diagonal")]
)
def test_numpy_rollout_equals_torch(arch, recurrence):
    m = _model(arch, recurrence=recurrence).double()  # same weights; compare the arithmetic, not float32 rounding
    dF, s, u = _inputs()
    with torch.no_grad():
        ref = m(torch.tensor(dF), s, u).numpy()
    npm = numpy_from_torch(m)
    assert np.abs(npm.rollout(dF, s, u) - ref).max() <= 1e-6 * max(1.0, np.abs(ref).max())
    # step by step, without batch dimension
    state = npm.initial_state()
    tstate = m.initial_state()
    for t in range(20):
        c, state = npm.step(dF[0, t], s[0, t], u[0, t], state)
        with torch.no_grad():
            ct, tstate = m.step(torch.tensor(dF[0, t]), s[0, t], u[0, t], tstate)
        assert np.abs(c - ct.numpy()).max() <= 1e-6
        assert state.shape == tstate.shape and np.allclose(state, tstate.numpy(), rtol=0, atol=1e-6)


def test_float32_model_numpy_within_1e_6():
    m = _model("pmdrnn", torch.float32)
    dF, s, u = _inputs()
    npm = numpy_from_torch(m)  # float64 arithmetic on the float32 weights
    with torch.no_grad():
        ref = m.double()(torch.tensor(dF), s, u).numpy()
    assert np.abs(npm.rollout(dF, s, u) - ref).max() <= 1e-6


@pytest.mark.parametrize("recurrence", ["full", "diagonal"])
def test_load_feedback_from_checkpoint(tmp_path, recurrence):
    m = _model("pmdrnn", recurrence=recurrence)
    path = save_checkpoint(tmp_path / "m.pt", m)
    a, b = load_feedback(path, arch="pmdrnn"), numpy_from_torch(m)
    assert isinstance(a, NumpyPMDRNN) and a.state_size == 26 and a.config.recurrence == recurrence
    dF, s, u = _inputs(batch=1, steps=30)
    assert np.array_equal(a.rollout(dF, s, u), b.rollout(dF, s, u))


def test_numpy_model_checks_the_recurrent_weights_shape():
    """A (3H, H) gru.U under a diagonal config (or the reverse) is refused, not misread."""
    from drake_polish.feedback.inference import numpy_model

    m = _model("pmdrnn").double()
    params = {k: v.numpy() for k, v in m.state_dict().items()}
    with pytest.raises(ValueError, match="not that of a diagonal recurrence"):
        numpy_model(FeedbackConfig(arch="pmdrnn", recurrence="diagonal"), params)


def test_an_unknown_recurrence_is_refused_by_the_model_and_its_numpy_twin():
    """config.recurrent_shape is the one check: the torch model and the numpy twin both raise."""
    from drake_polish.feedback.inference import numpy_model
    from drake_polish.feedback.models import build_model

    params = {k: v.numpy() for k, v in _model("pmdrnn").double().state_dict().items()}
    for make in (build_model, lambda config: numpy_model(config, params)):
        with pytest.raises(ValueError, match="recurrence must be one of full, diagonal"):
            make(FeedbackConfig(arch="pmdrnn", recurrence="sparse"))


def test_inference_module_imports_no_torch():
    code = (
        "import sys, drake_polish.feedback.inference, drake_polish.sim.systems.coupling; "
        "sys.exit(1 if 'torch' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


@pytest.mark.parametrize("arch", ["pmnn", "pmdrnn"])
def test_inputs_far_out_of_range_saturate_without_a_warning(arch):
    """A searched input gain (gain_search's pi2_io) can drive the sigmoids' arguments past
    -709, where 1 / (1 + exp(-x)) overflows: the twin saturates as torch does, silently."""
    m = _model(arch, torch.float64)
    dF, s, u = _inputs(batch=1, steps=20)
    dF = dF * 1e5
    with np.errstate(over="raise"):  # (the phase kernels underflow by design)
        C = numpy_from_torch(m).rollout(dF, s, u)
    with torch.no_grad():
        expected = m(torch.as_tensor(dF), torch.as_tensor(s), torch.as_tensor(u)).numpy()
    np.testing.assert_allclose(C, expected, rtol=1e-9, atol=1e-9)
