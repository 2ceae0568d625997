"""The linear closed-loop surrogate (feedback/surrogate.py) and the fine-tune through it
(TrainingConfig.experimental.surrogate)."""

import dataclasses

import numpy as np
import pytest
import torch

from drake_polish.data.datasets import TrainingEpisode
from drake_polish.dmp import CartesianDmp
from drake_polish.dmp.examples import rest_to_rest_demo
from drake_polish.errors import InputError
from drake_polish.feedback import surrogate as sg
from drake_polish.feedback.config import ExperimentalTrainingConfig, FeedbackConfig, SurrogateConfig, TrainingConfig
from drake_polish.feedback.models import build_model
from drake_polish.feedback.synthetic import synthetic_episodes
from drake_polish.feedback.training import train

DT = 0.02
K_TRUE = np.zeros((3, 6))
K_TRUE[2, 2] = -2700.0  # pressing deeper (C_z < 0) raises F_z: the sign the plant has
K_TRUE[2, 0] = -400.0  # friction follows the normal force
K_TRUE[1, 1] = -3000.0


def test_dmp_response_is_the_skills_own_rollout_deviation():
    t, p, q = rest_to_rest_demo(6.0)
    dmp = CartesianDmp.fit(t, p, q, n_basis=20)
    rng = np.random.default_rng(0)
    C = np.cumsum(rng.normal(size=(t.size, 3)), axis=0)  # a rough coupling
    deviation = dmp.rollout(DT, coupling=C, duration=t[-1]).p - dmp.rollout(DT, duration=t[-1]).p
    y = sg.dmp_response(C, dmp.tau, dmp.alpha_p, DT)
    assert np.abs(deviation).max() > 1e-4
    np.testing.assert_allclose(y, deviation, atol=1e-12 + 1e-9 * np.abs(deviation).max())
    assert np.all(y[0] == 0.0)  # y_k depends on C before k only


def test_phase_time_constant():
    ep = synthetic_episodes(1, duration=3.0, alpha_s=2.0)[0]
    assert sg.phase_time_constant(ep.t, ep.s, 2.0) == pytest.approx(3.0, rel=1e-9)
    with pytest.raises(InputError, match="does not decay"):
        sg.phase_time_constant(ep.t, np.ones_like(ep.s), 1.0, "ep.npz")


def _linear_world(n, duration=4.0, seed=0):
    """Episodes where the demonstrator's C removes dF exactly through K_TRUE: dF = -D(C) K."""
    out = []
    for ep in synthetic_episodes(n, duration=duration, target="static", seed=seed):
        C = 0.1 * ep.C  # dF of a few N, as in the polishing episodes
        dF = -sg.dmp_response(C, duration, 48.0, DT) @ K_TRUE
        out.append(dataclasses.replace(ep, C=C, dF=dF))
    return out


def test_identification_recovers_the_force_response():
    eps = _linear_world(4)
    C = np.stack([e.C for e in eps])
    dF = np.stack([e.dF for e in eps])
    K_G, r2 = sg.identify_force_response(C, dF, np.ones(C.shape[:2]), 4.0, 48.0, DT)
    np.testing.assert_allclose(K_G, K_TRUE, atol=1e-6 * np.abs(K_TRUE).max())
    assert r2[[0, 1, 2]] == pytest.approx(1.0)


@pytest.mark.parametrize("arch, delay", [("linear", 0), ("pmnn", 2), ("pmdrnn", 0), ("pmdrnn", 2)])
def test_closed_loop_is_the_step_by_step_loop_and_differentiable(arch, delay):
    torch.manual_seed(0)
    model = build_model(FeedbackConfig(arch=arch, n_basis=10)).double()
    with torch.no_grad():
        for p in model.parameters():
            p.normal_(0.0, 0.3)
    eps = _linear_world(2, duration=1.0)
    dF_nom = torch.as_tensor(np.stack([e.dF for e in eps]))
    s, u = np.stack([e.s for e in eps]), np.stack([e.u for e in eps])
    G = model.phase_modulation(s, u)
    K = torch.as_tensor(K_TRUE)
    dF, C = sg.closed_loop(model, dF_nom, G, K, 1.0, 48.0, DT, delay)
    # the same loop by hand: the model's own step, the numpy DMP response, outputs queued
    D = sg.DmpResponse(1.0, 48.0, DT, np.zeros((2, 3)))
    state = model.initial_state((2,))
    outputs = [torch.zeros(2, 3, dtype=torch.float64)] * delay
    with torch.no_grad():
        for k in range(dF_nom.shape[1]):
            dF_k = dF_nom[:, k] + torch.as_tensor(D.y) @ K
            out, state = model.step(dF_k, s[:, k], u[:, k], state)
            outputs.append(out)
            C_k = outputs[k]
            np.testing.assert_allclose(dF[:, k].detach(), dF_k, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(C[:, k].detach(), C_k, rtol=1e-9, atol=1e-12)
            D.advance(C_k.numpy())
    assert delay == 0 or float(C[:, :delay].detach().abs().max()) == 0.0
    sg.normal_force_sse(dF, torch.ones(dF.shape[:2], dtype=dF.dtype), 1.0).backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())
    assert sum(float(p.grad.abs().sum()) for p in model.parameters()) > 0


def test_fine_tune_lowers_the_surrogate_force_error():
    eps = _linear_world(6)
    config = TrainingConfig(
        model=FeedbackConfig(arch="linear", n_basis=10),
        validation_fraction=0.34,
        experimental=ExperimentalTrainingConfig(surrogate=SurrogateConfig(epochs=30, learning_rate=0.02)),
        eval_every=5,
    )
    model, history = train(config, eps, progress=False)
    rec = history["surrogate"]
    np.testing.assert_allclose(rec["K_G"], K_TRUE, atol=1e-6 * np.abs(K_TRUE).max())
    assert rec["tau"] == pytest.approx(4.0) and rec["dt"] == pytest.approx(DT)
    assert len(rec["epoch"]) == 30 and rec["val_rmse_n"][-1] is not None and rec["val_rmse_n"][0] is None
    # the least-squares K leaves some error in closed loop; the fine-tune removes more of it
    for name in ("train", "val"):
        assert rec["final_rmse_n"][name] < 0.9 * rec["start_rmse_n"][name] < rec["nominal_rmse_n"][name]
    # the model the fine-tune leaves is the deployed one (its final errors, its weights)
    plain, plain_history = train(
        dataclasses.replace(config, experimental=ExperimentalTrainingConfig()), eps, progress=False
    )
    assert not torch.allclose(model.K, plain.K)
    assert "surrogate" not in plain_history


def test_bad_surrogate_config_and_mixed_skills():
    eps = _linear_world(3, duration=1.0)
    for key, value in (("epochs", -1), ("learning_rate", 0.0), ("alpha", -1.0), ("delay_samples", -1)):
        bad = SurrogateConfig(**{key: value})
        config = TrainingConfig(
            model=FeedbackConfig(arch="linear"), experimental=ExperimentalTrainingConfig(surrogate=bad)
        )
        with pytest.raises(InputError, match=f"experimental.surrogate.{key}"):
            train(config, eps, progress=False)
    other = _linear_world(1, duration=2.0)[0]
    other = dataclasses.replace(other, path="other.npz")
    assert isinstance(other, TrainingEpisode)
    with pytest.raises(InputError, match="other.npz.*one skill"):
        sg.episode_timing(eps + [other], 1.0)
