"""The feedback models follow the paper's equations (section IV): shapes, phase modulation,
history dependence, parameter counts; the compiled GRU recurrence has torch's gradients."""

import numpy as np
import pytest
import torch

from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.gru_kernel import GruRecurrence
from drake_polish.feedback.layers import diagonal_as_full, gru_reference
from drake_polish.feedback.models import PMDRNN, PMNN, LinearFeedback, build_model, expected_parameter_count

B, T = 3, 40


def _model(arch, seed=0, **kw):
    torch.manual_seed(seed)
    m = build_model(FeedbackConfig(arch=arch, **kw)).double()
    m.set_normalization([1.0, -2.0, 0.5, 0.0, 0.1, 0.0], [5.0, 5.0, 8.0, 0.2, 0.2, 0.05], [10.0, 5.0, 20.0])
    return m


def _inputs(seed=1, batch=B, steps=T):
    rng = np.random.default_rng(seed)
    dF = torch.tensor(rng.normal(size=(batch, steps, 6)) * [5, 5, 8, 0.2, 0.2, 0.05])
    s = np.exp(-np.linspace(0.0, 1.0, steps))[None].repeat(batch, 0)
    return dF, s, s.copy(), torch.tensor(rng.normal(size=(batch, steps, 3)) * [10, 5, 20])


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_shapes_sequence_and_step(arch):
    m = _model(arch)
    dF, s, u, C = _inputs()
    assert m(dF, s, u).shape == (B, T, 3)
    assert m(dF, s, u, C_teacher=C).shape == (B, T, 3)
    state = m.initial_state((B,))
    assert state.shape == (B, m.state_size)
    c, state = m.step(dF[:, 0], s[:, 0], u[:, 0], state)
    assert c.shape == (B, 3) and state.shape == (B, m.state_size)
    c1, _ = m.step(dF[0, 0], s[0, 0], u[0, 0], m.initial_state())  # no batch dimension
    assert c1.shape == (3,)


@pytest.mark.parametrize("arch", ["pmnn", "pmdrnn"])
def test_zero_phase_velocity_gives_zero_coupling(arch):
    m = _model(arch)
    dF, s, _, C = _inputs()
    u0 = np.zeros_like(s)
    assert torch.all(m(dF, s, u0) == 0.0)
    assert torch.all(m(dF, s, u0, C_teacher=C) == 0.0)
    assert torch.any(m(dF, s, s).abs() > 1e-6)


def test_pmdrnn_output_depends_on_input_history():
    m = _model("pmdrnn")
    dF, s, u, _ = _inputs(batch=2)
    dF[1, :-1] = -dF[1, :-1]  # another history, the same last dF
    dF[1, -1] = dF[0, -1]
    C = m(dF, s, u)
    assert (C[0, -1] - C[1, -1]).abs().max() > 1e-4
    pmnn = _model("pmnn")
    Cp = pmnn(dF, s, u)  # the feed-forward baseline only sees the present dF
    assert torch.allclose(Cp[0, -1], Cp[1, -1], atol=1e-14)


def test_pmdrnn_reads_previous_two_outputs():
    """Teacher forcing with the model's own free-running outputs is free running."""
    m = _model("pmdrnn")
    dF, s, u, _ = _inputs()
    C_free = m(dF, s, u)
    C_tf = m(dF, s, u, C_teacher=C_free)
    assert torch.allclose(C_tf, C_free, atol=1e-12)
    # with W_C1 = 0, a change of C at step 10 reaches the output first at step 12 (as C_{t-2})
    with torch.no_grad():
        m.input_C1.weight.zero_()
    C_mod = C_free.clone()
    C_mod[:, 10] += 5.0
    diff = (m(dF, s, u, C_teacher=C_mod) - m(dF, s, u, C_teacher=C_free)).abs().amax(dim=(0, 2))
    assert diff[:12].max() == 0.0 and diff[12] > 1e-6


@pytest.mark.parametrize("recurrence", ["full", "diagonal"])
def test_step_equals_sequence(recurrence):
    m = _model("pmdrnn", recurrence=recurrence)
    dF, s, u, _ = _inputs()
    state = m.initial_state((B,))
    steps = []
    for t in range(T):
        c, state = m.step(dF[:, t], s[:, t], u[:, t], state)
        steps.append(c)
    assert torch.allclose(torch.stack(steps, 1), m(dF, s, u), atol=1e-13)
    H = m.config.hidden_size
    assert torch.allclose(state[:, H : H + 3], steps[-1]) and torch.allclose(state[:, H + 3 :], steps[-2])


@pytest.mark.parametrize("arch,count", [("pmdrnn", 4340), ("pmnn", 2180), ("linear", 18)])
def test_parameter_counts_as_documented(arch, count):
    config = FeedbackConfig(arch=arch)  # paper: 20 neurons, PMNN 3 / PMDRNN 1 hidden, N = 50
    assert build_model(config).n_parameters() == expected_parameter_count(config) == count
    other = FeedbackConfig(arch=arch, hidden_size=7, n_hidden=2, n_basis=11)
    assert build_model(other).n_parameters() == expected_parameter_count(other)


def test_diagonal_recurrence_parameter_count():
    """recurrence "diagonal": U_r, U_z, U_h are H-vectors, 3 (H^2 - H) = 1140 fewer numbers at
    the paper's sizes; the memoryless archs have no recurrence and do not change."""
    config = FeedbackConfig(arch="pmdrnn", recurrence="diagonal")
    assert build_model(config).n_parameters() == expected_parameter_count(config) == 3200 == 4340 - 3 * (400 - 20)
    other = FeedbackConfig(arch="pmdrnn", hidden_size=7, n_hidden=2, n_basis=11, recurrence="diagonal")
    assert build_model(other).n_parameters() == expected_parameter_count(other)
    for arch in ("pmnn", "linear"):
        c = FeedbackConfig(arch=arch, recurrence="diagonal")
        assert (
            build_model(c).n_parameters()
            == expected_parameter_count(c)
            == build_model(FeedbackConfig(arch=arch)).n_parameters()
        )


def test_diagonal_recurrence_is_the_full_one_on_diagonal_matrices():
    """Each unit feeds back only to itself: a diagonal PMDRNN computes what the full one does
    with U = [diag(u_r); diag(u_z); diag(u_h)] and the same other weights, in every form
    (free running, teacher forced, compiled or not, step by step)."""
    diag = _model("pmdrnn", recurrence="diagonal")
    assert diag.gru.U.shape == (60,)
    full = _model("pmdrnn")
    state = {k: v for k, v in diag.state_dict().items() if k != "gru.U"}
    full.load_state_dict({**state, "gru.U": diagonal_as_full(diag.gru.U.detach())})
    dF, s, u, C = _inputs()
    for kw in ({}, {"C_teacher": C}):
        for compiled in (True, False):
            diag.compiled = full.compiled = compiled
            assert torch.allclose(diag(dF, s, u, **kw), full(dF, s, u, **kw), rtol=0, atol=1e-13)
    c_d, st_d = diag.step(dF[:, 0], s[:, 0], u[:, 0], diag.initial_state((B,)))
    c_f, st_f = full.step(dF[:, 0], s[:, 0], u[:, 0], full.initial_state((B,)))
    assert torch.allclose(c_d, c_f, rtol=0, atol=1e-13) and torch.allclose(st_d, st_f, rtol=0, atol=1e-13)
    assert diag.state_size == full.state_size == 26


def test_layer_structure_is_the_papers():
    pmdrnn, pmnn = _model("pmdrnn"), _model("pmnn")
    assert len(pmdrnn.hidden) == 1 and len(pmnn.hidden) == 3
    assert pmdrnn.input_F.weight.shape == (20, 6) and pmdrnn.input_C1.weight.shape == (20, 3)
    assert pmdrnn.gru.U.shape == (60, 20) and pmdrnn.pm.linear.weight.shape == (50, 20)
    assert pmdrnn.out.weight.shape == (3, 50) and pmdrnn.out.bias is None


@pytest.mark.parametrize("recurrence", ["full", "diagonal"])
def test_compiled_gru_has_torch_autograd_gradients(recurrence):
    """The numba recurrence (diagonal: on diagonal_as_full(u), as layers.Gru runs it) against
    torch's autograd of the reference loop (diagonal: elementwise with u (3H,))."""
    rng = np.random.default_rng(3)
    xp = torch.tensor(rng.normal(size=(4, 30, 15)), requires_grad=True)
    h0 = torch.tensor(rng.normal(size=(4, 5)) * 0.3, requires_grad=True)
    diagonal = recurrence == "diagonal"
    U = torch.tensor(rng.normal(size=(15,) if diagonal else (15, 5)) * (1.5 if diagonal else 0.5), requires_grad=True)
    w = torch.tensor(rng.normal(size=(4, 30, 5)))
    compiled = (lambda x, h, u: GruRecurrence.apply(x, h, diagonal_as_full(u))) if diagonal else GruRecurrence.apply
    results = []
    for fn in (compiled, gru_reference):
        h = fn(xp, h0, U)
        grads = torch.autograd.grad((h * w).sum(), (xp, h0, U))
        results.append((h.detach(), grads))
    (h1, g1), (h2, g2) = results
    assert torch.allclose(h1, h2, atol=1e-13)
    for a, b in zip(g1, g2):
        assert torch.allclose(a, b, atol=1e-12, rtol=1e-10)


@pytest.mark.parametrize("recurrence", ["full", "diagonal"])
def test_compiled_and_reference_pmdrnn_gradients_equal(recurrence):
    m = _model("pmdrnn", recurrence=recurrence)
    dF, s, u, C = _inputs()
    grads = []
    for compiled in (True, False):
        m.compiled = compiled
        m.zero_grad()
        (m(dF, s, u, C_teacher=C) ** 2).sum().backward()
        grads.append([p.grad.clone() for p in m.parameters()])
    for a, b in zip(*grads):
        assert torch.allclose(a, b, atol=1e-12, rtol=1e-9)


def test_linear_least_squares_recovers_gain():
    rng = np.random.default_rng(0)
    K = rng.normal(size=(3, 6))
    dF = rng.normal(size=(500, 6))
    m = LinearFeedback(FeedbackConfig(arch="linear")).double()
    m.fit_least_squares(dF, dF @ K.T)
    assert np.allclose(m.K.detach().numpy(), K, atol=1e-6)
    assert torch.all(m(torch.zeros(2, 6)) == 0.0)


def test_models_registry():
    assert isinstance(build_model(FeedbackConfig(arch="pmnn")), PMNN)
    assert isinstance(build_model(FeedbackConfig(arch="pmdrnn")), PMDRNN)
