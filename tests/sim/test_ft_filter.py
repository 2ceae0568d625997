"""The F/T sensor's low-pass (sim/systems/ft_filter.py): the Butterworth against its closed
form, the filtered noise's std and colour, and in the realistic loop the filter on everything
the sensor reads, carried through the hand-over."""

import numpy as np
import pytest

from drake_polish.scenario import SCENARIOS_DIR, load_scenario
from drake_polish.sim.systems.ft_filter import NoiseFilter, butterworth, lowpass
from drake_polish.sim.systems.ft_sensor import raw_reading

REALISTIC = SCENARIOS_DIR / "realistic.yaml"


def test_butterworth_unit_dc_gain_and_noise_filter_std():
    """The noise's samples carry the configured std per channel whatever the plant step (the
    filter colours it: its lag-one correlation is the filter's), and the normalising gain is
    the impulse response's energy sqrt(sum h_i^2)."""
    A, B, C, D = butterworth(2, 15.0, 0.001)
    dc = C @ np.linalg.solve(np.eye(2) - A, B) + D
    assert abs(dc[0, 0] - 1.0) < 1e-12
    sigma = np.array([0.03, 0.03, 0.05, 0.002, 0.002, 0.003])
    for dt in (0.0005, 0.001, 0.002):
        nf = NoiseFilter(2, 18.0, dt, 0.02, sigma)
        h = lowpass(np.eye(1, 20000, 0)[0], 2, 18.0, dt, at_rest=False)  # the impulse response
        assert nf.gain == pytest.approx(np.sqrt(np.sum(h * h)), rel=1e-6)
        rng = np.random.default_rng(0)
        x = nf.initial_state(rng)
        ys = []
        for _ in range(20000):
            y, x = nf.step(x, rng)
            ys.append(y)
        ys = np.array(ys)
        np.testing.assert_allclose(ys.std(axis=0) / sigma, 1.0, atol=0.03)
        N = int(round(0.02 / dt))
        rho = np.sum(h[:-N] * h[N:]) / np.sum(h * h)
        z = ys / sigma
        assert np.mean(z[1:] * z[:-1]) == pytest.approx(rho, abs=0.02)


def _butterworth_response(order, cutoff_hz, dt, f):
    """|H(e^{j 2 pi f dt})| of butterworth()'s state space."""
    A, B, C, D = butterworth(order, cutoff_hz, dt)
    z = np.exp(2j * np.pi * f * dt)
    return abs((C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0])


def _analytic_butterworth(order, cutoff_hz, dt, f):
    """The bilinear-transform Butterworth's magnitude with its cut-off pre-warped, in closed
    form: 1 / sqrt(1 + (tan(pi f dt) / tan(pi f_c dt))^(2 n))."""
    return 1.0 / np.sqrt(1.0 + (np.tan(np.pi * f * dt) / np.tan(np.pi * cutoff_hz * dt)) ** (2 * order))


def test_butterworth_magnitude_against_its_closed_form():
    """The filter's gain at its cut-off (1/sqrt 2), at the runout's 33.3 Hz and near Nyquist,
    against the analytic Butterworth magnitude (an independent formula, not the pole
    construction)."""
    for order, fc, dt in ((2, 18.0, 1e-3), (2, 18.0, 2e-3), (4, 15.0, 5e-4)):
        assert _butterworth_response(order, fc, dt, fc) == pytest.approx(1 / np.sqrt(2), abs=1e-9)
        for f in (1.0, 100.0 / 3.0, 0.4 / dt):
            assert _butterworth_response(order, fc, dt, f) == pytest.approx(
                _analytic_butterworth(order, fc, dt, f), rel=1e-9
            )


QUIET = "sensor: {noise_std: [0, 0, 0, 0, 0, 0], resolution: [0, 0, 0, 0, 0, 0]}"


def _realistic_loop_in_contact(data=QUIET):
    """(scenario, approach, handles, simulator) of a realistic skill loop handed over from its
    approach."""
    from drake_polish.sim.closed_loop import drawing_skill, start_pass

    s = load_scenario(REALISTIC, data=data)
    sim, h, approach = start_pass(s, drawing_skill(s))
    return s, approach, h, sim


def test_hand_over_carries_the_filtered_reading():
    """A skill loop started in contact on the realistic station: its sample 0 is the approach's
    last reading through the sensor's filter, not the unfiltered wrench."""
    s, approach, h, sim = _realistic_loop_in_contact()
    assert not approach.tripped  # the filter starting from rest reads no weight as force
    ft_a = approach.handles.physics.ft_sensor
    ctx_a = ft_a.GetMyContextFromRoot(approach.context)
    filtered = ft_a.reading_at_tcp(ctx_a, ft_a.signal(ctx_a) + np.asarray(s.sensor.bias))[:6]
    assert np.max(np.abs(filtered - ft_a.true_wrench(ctx_a))) > 0.1  # the filter matters here (runout ripple)
    ft = h.physics.ft_sensor
    F0 = ft.GetOutputPort("F_Tc_B").Eval(ft.GetMyContextFromRoot(sim.get_context()))
    np.testing.assert_allclose(F0, filtered, atol=1e-9)


def test_the_sensor_filters_everything_it_reads():
    """In the loop, the sampled signal is the configured Butterworth of the wrench the weld
    carries (contact, friction and the tool's inertia alike): at the runout's frequency its
    ripple is the unfiltered one's times the analytic Butterworth gain (~0.29 at 33.3 Hz)."""
    s, _, h, sim = _realistic_loop_in_contact()
    ft = h.physics.ft_sensor
    raw, signal = [], []
    dt = s.plant_config.time_step
    for k in range(1, 901):
        sim.AdvanceTo(k * dt)
        c = ft.GetMyContextFromRoot(sim.get_context())
        raw.append(raw_reading(ft._reaction(c))[2])
        signal.append(ft.signal(c)[2])
    n = int(round(0.6 / dt))  # 20 spindle turns
    f_spindle = s.wheel.spindle_rpm / 60.0
    bin_ = int(round(f_spindle * n * dt))
    amp = [abs(np.fft.rfft(np.asarray(x[-n:]) - np.mean(x[-n:]))[bin_]) for x in (raw, signal)]
    assert amp[0] * 2 / n > 1.0  # the runout's ripple along the tool axis, N
    gain = _analytic_butterworth(s.sensor.filter_order, s.sensor.filter_cutoff_hz, dt, f_spindle)
    assert amp[1] / amp[0] == pytest.approx(gain, rel=0.03)
