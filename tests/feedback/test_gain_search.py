"""The gain search's parameterisation (feedback/gain_search.py): a gained model's coupling is
the original's times the gains at every step, the PMDRNN's fed-back outputs included; with
integral rates the coupling is that plus the rates times its running sum, step by step as in
the free-running rollout, through a checkpoint too; the update finds a known best gain on a
cost of the same shape as the loop's, and a known best integral rate on a loop with a steady
error; the normal-force integral (pi2_fi) adds its rate times the summed, mapped force error,
and its map cancels a normal-force error statically, the integrator alone (pi2_i) is that
integral on a zeroed map; bad settings and bad checkpoints are
refused by name."""

import numpy as np
import pytest
import torch

from drake_polish.errors import InputError
from drake_polish.feedback.checkpoint import load_checkpoint, save_checkpoint
from drake_polish.feedback.config import FeedbackConfig
from drake_polish.feedback.gain_search import (
    ARGUMENTS,
    GainSearchConfig,
    ThetaLayout,
    clip_log_gains,
    loop_model,
    normal_force_map,
    search_cost,
    with_input_gain,
    with_output_gain,
    with_output_integral,
    with_static_map,
    without_map,
)
from drake_polish.feedback.inference import load_feedback, numpy_from_torch
from drake_polish.feedback.models import build_model
from drake_polish.feedback.pi2 import draw_samples, pi2_cma_update

PI, IO, FI, ALONE, NP = (GainSearchConfig.for_method(m) for m in ("pi2_pi", "pi2_io", "pi2_fi", "pi2_i", "pi2_np"))


def _model(arch):
    torch.manual_seed(7)
    m = build_model(FeedbackConfig(arch=arch)).double()
    with torch.no_grad():
        if arch == "linear":
            m.K.normal_()
        else:  # weights large enough that the recurrence's inputs C_{t-1}, C_{t-2} matter
            for p in m.parameters():
                p.mul_(3.0)
    m.set_normalization([1.0, -2.0, 0.5, 0.0, 0.1, 0.0], [5.0, 5.0, 8.0, 0.2, 0.2, 0.05], [10.0, 5.0, 20.0])
    return m


def _inputs(steps=120):
    rng = np.random.default_rng(3)
    dF = rng.normal(size=(steps, 6)) * [5, 5, 8, 0.2, 0.2, 0.05]
    s = np.exp(-np.linspace(0.0, 1.0, steps))
    return dF, s, s.copy()


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_a_gained_model_is_the_original_times_its_gains(arch, tmp_path):
    m, g = _model(arch), np.array([0.5, 2.0, 7.0])
    dF, s, u = _inputs()
    C = numpy_from_torch(m).rollout(dF, s, u)
    gained = with_output_gain(m, g)
    np.testing.assert_allclose(numpy_from_torch(gained).rollout(dF, s, u), C * g, rtol=1e-10, atol=1e-12)
    with torch.no_grad():  # the torch model too, and the original is left as it was
        np.testing.assert_allclose(gained(torch.tensor(dF[None]), s[None], u[None]).numpy()[0], C * g, rtol=1e-10)
    np.testing.assert_allclose(numpy_from_torch(m).rollout(dF, s, u), C, rtol=0, atol=0)
    # a gained model is an ordinary checkpoint, which `simulate --feedback` loads
    save_checkpoint(tmp_path / "g.pt", gained, {"closed_loop": {"output_gain": g.tolist()}})
    np.testing.assert_allclose(load_feedback(tmp_path / "g.pt", arch=arch).rollout(dF, s, u), C * g, rtol=1e-6)
    assert load_checkpoint(tmp_path / "g.pt").arch == arch


def test_the_pmdrnn_reads_its_own_outputs_back():
    """Why the gain goes through C_scale: scaling the output layer alone would change what the
    network reads back, and so its trajectory (the check above would fail for it)."""
    m, g = _model("pmdrnn"), np.array([3.0, 3.0, 3.0])
    dF, s, u = _inputs()
    C = numpy_from_torch(m).rollout(dF, s, u)
    wrong = with_output_gain(m, np.ones(3))
    with torch.no_grad():
        wrong.out.weight.mul_(torch.tensor(g)[:, None])
    assert np.abs(numpy_from_torch(wrong).rollout(dF, s, u) - C * g).max() > 1e-3 * np.abs(C * g).max()


def test_the_update_finds_the_loop_gain_of_a_first_order_loop():
    """A static loop e = e0 / (1 + g L_i) per environment i (the open-loop gain L_i differing
    2x between environments), cost = the mean of e^2 + a price on gain (a stand-in for the
    noise a high gain feeds through, minimum at a known g*): the search's settings reach it."""
    config = GainSearchConfig(iterations=12)
    L, e0, price = np.array([0.5, 1.0]), np.array([2.0, 1.0]), 1e-3

    def costs_of(theta):
        g = np.exp(theta[:, 2])
        e = e0[None] / (1.0 + g[:, None] * L[None])
        return np.mean(e**2, axis=1) + price * g**2 + 0.01 * np.sum(theta[:, :2] ** 2, axis=1)

    grid = np.linspace(-2, 4, 60001)
    best = grid[np.argmin(costs_of(np.stack([0 * grid, 0 * grid, grid], axis=1)))]
    theta, Sigma = np.zeros(3), config.sigma**2 * np.eye(3)
    for j in range(config.iterations):
        samples = clip_log_gains(draw_samples(theta, Sigma, config, j), config)
        theta, Sigma, _ = pi2_cma_update(
            theta, Sigma, samples, costs_of(samples), config.kl_bound, config.cov_rate, config.sigma_min
        )
    assert abs(theta[2] - best) < 0.25, (theta, best)


def test_helpers_and_settings():
    np.testing.assert_allclose(GainSearchConfig().layout.gains_of([0.0, np.log(2.0), -np.log(4.0)]), [1.0, 2.0, 0.25])
    assert search_cost([3.0, 4.0]) == pytest.approx(12.5)
    assert clip_log_gains([[9.0, -9.0, 1.0]], GainSearchConfig()).tolist() == [[4.0, -4.0, 1.0]]
    with pytest.raises(ValueError, match="3 positive"):
        with_output_gain(_model("linear"), [1.0, 0.0, 1.0])
    for key, value in (("iterations", 0), ("samples", 1), ("sigma", 0.0), ("cov_rate", 1.5), ("seed", -1)):
        with pytest.raises(InputError, match=key):
            GainSearchConfig(**{key: value}).validate()


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_integral_action_adds_the_rates_times_the_running_sum(arch, tmp_path):
    m, period = _model(arch), 0.02
    theta = np.array([np.log(2.0), 0.0, np.log(0.5), 0.3, 0.0, 1.5])
    dF, s, u = _inputs()
    M = numpy_from_torch(with_output_gain(m, PI.layout.gains_of(theta))).rollout(dF, s, u)
    expected = M + PI.layout.rates_of(theta) * period * np.cumsum(M, axis=0)
    pi = numpy_from_torch(loop_model(m, theta, PI, period))
    np.testing.assert_allclose(pi.rollout(dF, s, u), expected, rtol=1e-10, atol=1e-12)
    state, stepped = pi.initial_state(), []  # the loop's way (FeedbackCoupling steps it)
    for k in range(len(s)):
        C, state = pi.step(dF[k], s[k], u[k], state)
        stepped.append(C)
    np.testing.assert_allclose(np.array(stepped), expected, rtol=1e-10, atol=1e-12)
    assert pi.state_size == numpy_from_torch(m).state_size + 3 and pi.period_s == period
    # through a checkpoint, which `simulate --feedback` loads
    save_checkpoint(tmp_path / "pi.pt", loop_model(m, theta, PI, period))
    loaded = load_feedback(tmp_path / "pi.pt", arch=arch)
    np.testing.assert_allclose(loaded.rollout(dF, s, u), expected, rtol=1e-6)
    # rates 0: the gained model itself, no integrator and an ordinary file
    plain = loop_model(m, np.r_[theta[:3], 0.0, 0.0, 0.0], PI, period)
    assert plain.output_integral is None and getattr(m, "output_integral", None) is None
    save_checkpoint(tmp_path / "plain.pt", plain)
    assert "output_integral" not in load_checkpoint(tmp_path / "plain.pt").meta


def test_a_bad_output_integral_in_a_checkpoint_is_refused_by_name(tmp_path):
    path = save_checkpoint(
        tmp_path / "pi.pt", loop_model(_model("linear"), np.r_[np.zeros(3), 1.0, 1.0, 1.0], PI, 0.02)
    )
    obj = torch.load(path, weights_only=True)
    for bad in ({"rate_per_s": [1.0, 2.0], "period_s": 0.02}, {"rate_per_s": [1, 1, 1], "period_s": 0}, [1, 2]):
        meta = __import__("json").loads(obj["meta"])
        meta["output_integral"] = bad
        torch.save({"meta": __import__("json").dumps(meta), "state_dict": obj["state_dict"]}, tmp_path / "bad.pt")
        with pytest.raises(InputError, match="bad.pt.*output_integral"):
            load_checkpoint(tmp_path / "bad.pt")


def test_the_update_finds_the_integral_rate_of_a_loop_with_a_steady_error():
    """A discrete loop (two lags of 0.1 a step and a step's delay, the DMP's critically damped
    response in miniature) driven to a step reference r = 1 by u = e + k dt sum e: without
    integral action the error settles at 1/2, too much rate oscillates; the cost (mean
    squared error over 200 steps) has an interior minimum, which the search's settings find
    from rate 0 (the gains held at 1, the rate of z alone searched)."""
    config = GainSearchConfig(iterations=8, samples=12, integral=True)
    dt = 0.1

    def cost_of(k):
        x1 = x2 = integral = u_prev = 0.0
        errors = []
        for _ in range(200):
            e = 1.0 - x2
            integral += dt * e
            x1 += 0.1 * (u_prev - x1)
            x2 += 0.1 * (x1 - x2)
            u_prev = e + k * integral
            errors.append(e)
        return float(np.mean(np.square(errors))) if np.isfinite(x2) else 1e6

    grid = np.linspace(0.0, config.max_integral_rate, 501)
    best = grid[np.argmin([cost_of(k) for k in grid])]
    assert 0.2 < best < config.max_integral_rate - 0.5  # an interior optimum, away from the clip
    theta, Sigma = config.initial()
    assert theta.shape == (6,) and np.allclose(theta, 0.0)  # iteration 0: the paper's model
    for j in range(config.iterations):
        samples = clip_log_gains(draw_samples(theta, Sigma, config, j), config)
        samples[:, :3] = 0.0  # the gains held at 1: the rate of z alone is searched
        samples[:, 3:5] = 0.0
        costs = np.array([cost_of(k) for k in samples[:, 5]])
        theta, Sigma, _ = pi2_cma_update(
            theta, Sigma, samples, costs, config.kl_bound, config.cov_rate, config.sigma_min
        )
    assert cost_of(theta[5]) < 1.1 * cost_of(best) < 0.5 * cost_of(0.0), (theta[5], best)


def test_integral_settings_and_helpers():
    config = GainSearchConfig(integral=True)
    assert config.method == "pi2_pi" and config.dimension == 6 and GainSearchConfig().method == "pi2_gain"
    np.testing.assert_allclose(np.diag(config.initial()[1]), [1.0] * 3 + [0.25] * 3)
    assert clip_log_gains([[9.0, 0.0, 0.0, -1.0, 2.0, 9.0]], config).tolist() == [[4.0, 0.0, 0.0, 0.0, 2.0, 5.0]]
    np.testing.assert_allclose(GainSearchConfig().layout.rates_of([0.0, 0.0, 0.0]), np.zeros(3))
    np.testing.assert_allclose(config.layout.rates_of([0.0] * 3 + [1.0, 2.0, 3.0]), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=">= 0"):
        with_output_integral(_model("linear"), [1.0, -1.0, 0.0], 0.02)
    for key, value in (("integral_sigma", 0.0), ("max_integral_rate", -1.0)):
        with pytest.raises(InputError, match=key):
            GainSearchConfig(integral=True, **{key: value}).validate()


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_input_gains_make_the_model_read_the_scaled_error(arch, tmp_path):
    m, g = _model(arch), np.array([0.5, 1.0, 3.0, 0.02, 1.0, 10.0])
    dF, s, u = _inputs()
    np.testing.assert_allclose(
        numpy_from_torch(with_input_gain(m, g)).rollout(dF, s, u),
        numpy_from_torch(m).rollout(dF * g, s, u),
        rtol=1e-9,
        atol=1e-12,
    )
    theta = np.r_[np.log([2.0, 1.0, 0.5]), 0.0, 0.0, 1.0, np.log(g)]  # the method pi2_io's 12
    np.testing.assert_allclose(IO.layout.input_gains_of(theta), g)
    M = numpy_from_torch(m).rollout(dF * g, s, u) * IO.layout.gains_of(theta)
    expected = M + IO.layout.rates_of(theta) * 0.02 * np.cumsum(M, axis=0)
    save_checkpoint(tmp_path / "io.pt", loop_model(m, theta, IO, 0.02))
    np.testing.assert_allclose(load_feedback(tmp_path / "io.pt").rollout(dF, s, u), expected, rtol=1e-6, atol=1e-12)


def test_input_gain_settings():
    config = GainSearchConfig(integral=True, input_gains=True)
    assert config.method == "pi2_io" and config.dimension == 12
    theta, Sigma = config.initial()
    assert np.allclose(theta, 0.0) and np.allclose(np.diag(Sigma), [1.0] * 3 + [0.25] * 3 + [1.0] * 6)
    clipped = clip_log_gains([[0.0] * 3 + [-1.0] * 3 + [-9.0, 9.0, 0.0, 0.0, 0.0, -1.0]], config)
    assert clipped.tolist() == [[0.0] * 6 + [-4.0, 4.0, 0.0, 0.0, 0.0, -1.0]]
    np.testing.assert_allclose(PI.layout.input_gains_of(np.zeros(6)), np.ones(6))
    with pytest.raises(InputError, match="input_gains"):
        GainSearchConfig(input_gains=True).validate()
    with pytest.raises(ValueError, match="6 positive"):
        with_input_gain(_model("pmnn"), [1.0] * 5)
    with pytest.raises(ValueError, match="12 numbers"):
        config.layout.gains_of(np.zeros(7))


def test_the_normal_force_map_cancels_a_normal_force_error_statically():
    """N dF is the coupling whose static offset of the DMP, C / (alpha beta), is e / k_eff
    along n away from the part, e = n . f; the torques and the tangential force do not enter."""
    alpha, beta, k_eff = np.full(6, 48.0), np.full(6, 12.0), 2710.0
    n = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    N = normal_force_map(alpha, beta, n, k_eff)
    assert N.shape == (3, 6) and np.all(N[:, 3:] == 0.0)
    dF = np.array([3.0, -1.0, 2.0, 0.5, 0.4, -0.3])
    offset = (N @ dF) / (alpha[:3] * beta[:3])
    np.testing.assert_allclose(offset, (n @ dF[:3]) / k_eff * n, rtol=1e-12)
    tangential = np.cross(n, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(N @ np.r_[tangential, 0.0, 0.0, 0.0], 0.0, atol=1e-15)
    np.testing.assert_allclose(normal_force_map(alpha, beta, 3.0 * n, k_eff), N)  # n's length does not matter
    with pytest.raises(ValueError, match="k_eff"):
        normal_force_map(alpha, beta, n, 0.0)


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_the_normal_force_integral_adds_the_rate_times_the_summed_force_error(arch, tmp_path):
    """pi2_fi: C = G M + k sum N dF dt, stepped and free-running, through a checkpoint; the
    model inside is the gained one, unchanged."""
    m, period = _model(arch), 0.02
    N = normal_force_map(np.full(6, 48.0), np.full(6, 12.0), [0.0, 0.0, 1.0], 2710.0)
    theta = np.array([np.log(2.0), 0.0, np.log(0.5), 1.5])
    dF, s, u = _inputs()
    M = numpy_from_torch(with_output_gain(m, FI.layout.gains_of(theta))).rollout(dF, s, u)
    expected = M + 1.5 * period * np.cumsum(dF @ N.T, axis=0)
    fi = numpy_from_torch(loop_model(m, theta, FI, period, N))
    np.testing.assert_allclose(fi.rollout(dF, s, u), expected, rtol=1e-10, atol=1e-12)
    state, stepped = fi.initial_state(), []
    for k in range(len(s)):
        C, state = fi.step(dF[k], s[k], u[k], state)
        stepped.append(C)
    np.testing.assert_allclose(np.array(stepped), expected, rtol=1e-10, atol=1e-12)
    save_checkpoint(tmp_path / "fi.pt", loop_model(m, theta, FI, period, N))
    assert load_checkpoint(tmp_path / "fi.pt").output_integral["force_map"] == N.tolist()
    np.testing.assert_allclose(load_feedback(tmp_path / "fi.pt").rollout(dF, s, u), expected, rtol=1e-6, atol=1e-12)
    with pytest.raises(ValueError, match="force_map"):
        loop_model(m, theta, FI, period)  # a pi2_fi theta without its map
    with pytest.raises(ValueError, match="3 x 6"):
        with_output_integral(m, [1.0] * 3, period, np.zeros((3, 3)))


def test_normal_force_integral_settings(tmp_path):
    config = GainSearchConfig.for_method("pi2_fi")
    assert config.method == "pi2_fi" and config.dimension == 4 and config.samples == 8 and config.n_rates == 1
    theta, Sigma = config.initial()
    assert np.allclose(theta, 0.0) and np.allclose(np.diag(Sigma), [1.0] * 3 + [0.25])
    assert clip_log_gains([[9.0, 0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 9.0]], config).tolist() == [
        [4.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 5.0],
    ]
    np.testing.assert_allclose(config.layout.rates_of([0.0, 0.0, 0.0, 0.7]), [0.7] * 3)
    np.testing.assert_allclose(config.layout.input_gains_of([0.0, 0.0, 0.0, 0.7]), np.ones(6))
    assert {m: GainSearchConfig.for_method(m).method for m in ARGUMENTS} == {m: m for m in ARGUMENTS}
    for bad in ({"integrand": "normal_force"}, {"integral": True, "input_gains": True, "integrand": "normal_force"}):
        with pytest.raises(InputError, match="integrand"):
            GainSearchConfig(**bad).validate()
    with pytest.raises(InputError, match="integrand"):
        GainSearchConfig(integral=True, integrand="torque").validate()
    # a checkpoint's force_map of the wrong shape is refused with the file's name
    path = save_checkpoint(
        tmp_path / "fi.pt", loop_model(_model("linear"), [0.0] * 3 + [1.0], config, 0.02, np.ones((3, 6)))
    )
    obj = torch.load(path, weights_only=True)
    meta = __import__("json").loads(obj["meta"])
    meta["output_integral"]["force_map"] = [[1.0] * 6] * 2
    torch.save({"meta": __import__("json").dumps(meta), "state_dict": obj["state_dict"]}, tmp_path / "bad.pt")
    with pytest.raises(InputError, match="bad.pt.*force_map"):
        load_checkpoint(tmp_path / "bad.pt")


@pytest.mark.parametrize("arch", ["linear", "pmnn", "pmdrnn"])
def test_the_integrator_alone_is_the_rate_times_the_summed_force_error(arch):
    """pi2_i (pi2_fi's control): theta = [k], the model's map zeroed, C = k sum N dF dt."""
    m, period = _model(arch), 0.02
    N = normal_force_map(np.full(6, 48.0), np.full(6, 12.0), [0.0, 0.0, 1.0], 2710.0)
    dF, s, u = _inputs()
    np.testing.assert_allclose(numpy_from_torch(without_map(m)).rollout(dF, s, u), 0.0, atol=0.0)
    alone = numpy_from_torch(loop_model(m, [0.8], ALONE, period, N))
    np.testing.assert_allclose(alone.rollout(dF, s, u), 0.8 * period * np.cumsum(dF @ N.T, axis=0), rtol=1e-12)
    np.testing.assert_allclose(numpy_from_torch(m).rollout(dF, s, u), numpy_from_torch(_model(arch)).rollout(dF, s, u))


def test_integrator_alone_settings():
    config = GainSearchConfig.for_method("pi2_i")
    assert config.method == "pi2_i" and config.dimension == 1 and config.samples == 2
    assert np.allclose(np.diag(config.initial()[1]), [0.25])
    assert clip_log_gains([[-1.0], [9.0], [0.5]], config).tolist() == [[0.0], [5.0], [0.5]]
    np.testing.assert_allclose(config.layout.gains_of([0.5]), np.zeros(3))
    np.testing.assert_allclose(config.layout.rates_of([0.5]), [0.5] * 3)
    with pytest.raises(InputError, match="zero_map"):
        GainSearchConfig(integral=True, zero_map=True).validate()  # a zero map needs the normal-force integral


def test_the_static_map_in_the_linear_maps_place_is_a_normal_force_pi():
    """pi2_np (pi2_fi's second control): K = N, so C = G N dF + k sum N dF dt, a proportional
    and an integral gain on the normal-force error; only a linear model takes it."""
    m, period = _model("linear"), 0.02
    N = normal_force_map(np.full(6, 48.0), np.full(6, 12.0), [0.0, 0.0, 1.0], 2710.0)
    theta = np.array([0.3, -0.2, np.log(20.0), 0.9])
    dF, s, u = _inputs()
    e = dF @ N.T
    expected = NP.layout.gains_of(theta) * e + 0.9 * period * np.cumsum(e, axis=0)
    np_model = numpy_from_torch(loop_model(m, theta, NP, period, N))
    np.testing.assert_allclose(np_model.rollout(dF, s, u), expected, rtol=1e-12)
    np.testing.assert_allclose(expected[:, :2], 0.0)  # the normal is z: nothing on x, y
    config = GainSearchConfig.for_method("pi2_np")
    assert config.method == "pi2_np" and config.dimension == 4 and config.samples == 8
    with pytest.raises(ValueError, match="linear"):
        with_static_map(_model("pmnn"), N)
    with pytest.raises(ValueError, match="4 numbers"):
        loop_model(m, [0.5], NP, period, N)
    with pytest.raises(InputError, match="static_map"):
        GainSearchConfig(integral=True, static_map=True).validate()


def test_every_method_reads_theta_by_its_own_layout():
    """theta is read by the method, never by its length: each method's layout has its
    dimension, puts its parts where its law says, and refuses another method's theta."""
    sizes = {m: GainSearchConfig.for_method(m).layout.size for m in ARGUMENTS}
    assert sizes == {"pi2_gain": 3, "pi2_pi": 6, "pi2_io": 12, "pi2_fi": 4, "pi2_i": 1, "pi2_np": 4}
    assert FI.layout == NP.layout  # the same parameters; the map differs (loop_model reads the method)
    theta = np.arange(1.0, 13.0) / 10.0
    gains, rates, inputs = IO.layout.parts
    assert theta[gains].tolist() == [0.1, 0.2, 0.3] and theta[rates].tolist() == [0.4, 0.5, 0.6]
    assert theta[inputs].shape == (6,) and theta[inputs][0] == 0.7
    for m, config in {"pi2_pi": PI, "pi2_fi": FI, "pi2_i": ALONE}.items():
        other = np.zeros(IO.layout.size)
        with pytest.raises(ValueError, match=f"{config.layout.size} numbers"):
            config.layout.rates_of(other)
    with pytest.raises(ValueError, match="n_rates"):
        ThetaLayout(n_rates=2)
