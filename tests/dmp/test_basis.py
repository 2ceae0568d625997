import numpy as np
import pytest

from drake_polish.dmp.basis import PhaseKernels, phase, phase_velocity


def test_centres_evenly_spaced_in_time_and_widths_from_spacing():
    k = PhaseKernels.evenly_in_time(10, alpha_s=2.0)
    t_centres = -np.log(k.centres) / 2.0  # invert s = exp(-alpha_s t / tau), tau = 1
    np.testing.assert_allclose(np.diff(t_centres), 1.0 / 9.0)
    np.testing.assert_allclose(k.widths[:-1], 1.0 / (2.0 * np.diff(k.centres) ** 2))
    assert k.widths[-1] == k.widths[-2]


@pytest.mark.parametrize("t_over_tau", [0.0, 0.3, 1.0, 3.0, 20.0, 1e3])
def test_normalized_is_a_partition_of_unity_even_past_tau(t_over_tau):
    k = PhaseKernels.evenly_in_time(50, alpha_s=1.0)
    s = phase(t_over_tau, 1.0, 1.0)
    n = k.normalized(s)
    assert np.all(n >= 0)
    np.testing.assert_allclose(n.sum(), 1.0)
    # Where the plain quotient is finite, the softmax form equals it.
    psi = k.activations(s)
    if psi.sum() > 1e-200:
        np.testing.assert_allclose(n, psi / psi.sum(), rtol=1e-9, atol=1e-300)


def test_phase_modulation_scales_with_u_and_vanishes_at_u_zero():
    k = PhaseKernels.evenly_in_time(20, alpha_s=1.0)
    s = np.linspace(1.0, 0.2, 7)
    u = phase_velocity(s, 1.0)
    g = k.phase_modulation(s, u)
    assert g.shape == (7, 20)
    np.testing.assert_allclose(g.sum(axis=-1), u)
    assert np.all(k.phase_modulation(s, np.zeros_like(s)) == 0)
