"""The ILC of the coupling (feedback/ilc.py) on a linear surrogate of the loop: the DMP's own
rollout under the coupling and a static contact in series with the impedance, so that the
error map is the one the module's stability argument analyses. It converges by the factor
it predicts where Q passes, leaves what Q stops, and diverges past gain 2."""

import numpy as np
import pytest

from drake_polish.dmp.cartesian import CartesianDmp
from drake_polish.errors import InputError
from drake_polish.feedback.ilc import (
    IlcConfig,
    PhaseCoupling,
    coupling_of_offset,
    effective_stiffness,
    feedforward_share,
    force_error,
    ilc_update,
    residual_update,
    start_ramp,
    triangular_smoothing,
)

DT, TAU = 0.02, 10.0
N_B = np.array([0.0, 0.0, 1.0])
K_EFF = effective_stiffness(3000.0, 28_000.0)
SHARE = feedforward_share(3000.0, 28_000.0)


@pytest.fixture(scope="module")
def dmp():
    t = np.arange(0.0, TAU + DT / 2, DT)
    x = 0.1 * (1 - np.cos(np.pi * t / TAU))  # a stroke from rest to rest
    p = np.column_stack([x, 0.02 * np.sin(2 * np.pi * t / TAU), 0 * t])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
    return CartesianDmp.fit(t, p, q, n_basis=30)


def surrogate_error(dmp, C, e0, R=None):
    """The loop to first order: the commanded path's offset along n against the contact, and
    the feed-forward residual R's share of the push."""
    nominal = dmp.rollout(DT).p
    moved = dmp.rollout(DT, coupling=C).p
    pushed = 0.0 if R is None else SHARE * R @ N_B
    return e0 - K_EFF * (moved - nominal) @ N_B + pushed


def trials(dmp, e0, config, n):
    t = np.arange(e0.size) * DT
    C, R, errors = np.zeros((e0.size, 3)), np.zeros((e0.size, 3)), []
    for _ in range(n):
        e = surrogate_error(dmp, C, e0, R)
        errors.append(e)
        C = ilc_update(dmp, t, C, e, N_B, K_EFF, config)
        if config.residual:
            R = residual_update(t, R, e, N_B, SHARE, config)
    return t, errors


def test_the_offset_s_coupling_moves_the_dmp_path_by_the_offset(dmp):
    t = np.arange(0.0, TAU + DT / 2, DT)
    dy = (1e-3 * start_ramp(t, 0.5) * np.sin(0.5 * t))[:, None] * N_B
    moved = dmp.rollout(DT, coupling=coupling_of_offset(dmp, t, dy)).p - dmp.rollout(DT).p
    assert np.max(np.abs(moved - dy)) < 1e-9


def test_converges_by_the_predicted_factor_in_q_s_pass_band(dmp):
    t = np.arange(0.0, TAU + DT / 2, DT)
    slow = 1.5 + 1.0 * np.sin(2 * np.pi * 0.13 * t)  # N: an offset and a slow force wave
    config = IlcConfig(gain=0.8)
    _, errors = trials(dmp, slow * start_ramp(t, 1.0), config, 4)
    inner = t > 1.5  # past the ramps and the window's ends
    rms = [float(np.sqrt(np.mean(e[inner] ** 2))) for e in errors]
    ratios = np.array(rms[1:]) / np.array(rms[:-1])
    # 1 - gain Q(w) with Q ~ 1 at 0.13 Hz: 0.2 per trial (measured 0.2005-0.205)
    assert np.all(np.abs(ratios - 0.2) < 0.015), ratios
    assert rms[-1] < 0.01 * rms[0]


def test_the_residual_takes_the_start_the_ramp_withholds_from_the_coupling(dmp):
    """An error present from the skill's first sample (a hand-over's offset): the coupling
    alone leaves it in the first ramp_s (the DMP starts at rest); with the residual the
    whole pass, start included, falls by the same 1 - gamma per trial."""
    t = np.arange(0.0, TAU + DT / 2, DT)
    step = 1.5 + 0.5 * np.sin(2 * np.pi * 0.13 * t)  # N, from t = 0 on, no ramp
    start = t < 0.25
    _, alone = trials(dmp, step, IlcConfig(gain=0.8), 4)
    _, both = trials(dmp, step, IlcConfig(gain=0.8, residual=True), 4)
    rms = lambda e, where: float(np.sqrt(np.mean(e[where] ** 2)))  # noqa: E731
    assert rms(alone[-1], start) > 0.5 * rms(step, start)  # the coupling cannot reach it
    ratios = np.array([rms(b, start) for b in both[1:]]) / np.array([rms(b, start) for b in both[:-1]])
    assert np.all(ratios < 0.25), ratios  # ~0.2 a trial there too
    inner = t > 1.5
    for a, b in zip(alone, both):  # past the ramp the residual is zero: the coupling's own curve
        np.testing.assert_allclose(b[inner], a[inner], atol=1e-3 * rms(step, inner))
    assert rms(both[-1], slice(None)) < 0.01 * rms(step, slice(None))


def test_what_q_stops_is_left_and_gain_above_2_diverges(dmp):
    t = np.arange(0.0, TAU + DT / 2, DT)
    fast = 0.5 * np.sin(2 * np.pi * 4.0 * t)  # N, 4 Hz: the triangle's first null
    _, errors = trials(dmp, fast, IlcConfig(gain=0.8), 3)
    inner = (t > 1.5) & (t < TAU - 1.0)
    change = np.sqrt(np.mean((errors[-1][inner] - fast[inner]) ** 2))
    assert change < 0.05 * np.sqrt(np.mean(fast[inner] ** 2))
    unstable = IlcConfig(gain=0.8)
    unstable.gain = 2.4  # past the bound validate() enforces
    slow = (1.0 + 0 * t) * start_ramp(t, 1.0)
    _, errors = trials(dmp, slow, unstable, 4)
    rms = np.array([np.sqrt(np.mean(e[t > 1.5] ** 2)) for e in errors])
    assert np.allclose(rms[1:] / rms[:-1], 1.4, atol=0.02), rms  # |1 - 2.4|: growing
    with pytest.raises(InputError, match="gain"):
        unstable.validate()


def test_q_is_a_zero_phase_non_negative_low_pass():
    t = np.arange(0.0, 40.0, DT)
    for f, gain in ((0.1, 1.0), (1.0, None), (4.0, 0.0)):
        x = np.sin(2 * np.pi * f * t)
        y = triangular_smoothing(x, DT, 0.5)
        inner = slice(100, -100)
        # zero phase: y is x scaled (least squares), no quadrature part
        scale = float(np.dot(y[inner], x[inner]) / np.dot(x[inner], x[inner]))
        assert np.max(np.abs(y[inner] - scale * x[inner])) < 1e-3 + 0.02 * abs(scale)
        assert scale >= -1e-3
        if gain is not None:
            assert abs(scale - gain) < 0.03, (f, scale)


def test_force_error_and_phase_coupling():
    assert np.array_equal(force_error([0.0, 23.0, 21.0], [22.5, 22.5, 22.5]), [0.0, 0.5, -1.5])
    s = np.exp(-np.linspace(0, 1, 5))
    C = np.arange(15.0).reshape(5, 3)
    replay = PhaseCoupling(s, C)
    for k in range(5):
        out, _ = replay.step(None, s[k], 1.0, replay.initial_state())
        assert np.allclose(out, C[k])
    with pytest.raises(ValueError):
        PhaseCoupling(s, C[:, :2])


def test_on_a_curved_part_the_update_moves_the_path_along_each_sample_s_own_normal(dmp):
    """n_B (n, 3): a curved part's local normals. The same normal at every sample gives the
    plate's update exactly; turning normals move the path along each sample's own normal."""
    t = np.arange(0.0, TAU + DT / 2, DT)
    e = 2.0 * np.sin(0.3 * t)
    C = np.zeros((t.size, 3))
    config = IlcConfig()
    np.testing.assert_array_equal(
        ilc_update(dmp, t, C, e, np.tile(N_B, (t.size, 1)), K_EFF, config), ilc_update(dmp, t, C, e, N_B, K_EFF, config)
    )
    angle = 0.3 * np.sin(0.5 * t)
    normals = np.column_stack([np.zeros_like(t), np.sin(angle), np.cos(angle)])
    C_next = ilc_update(dmp, t, C, e, normals, K_EFF, config)
    moved = dmp.rollout(DT, coupling=C_next).p - dmp.rollout(DT).p
    along = np.einsum("ki,ki->k", moved, normals)
    np.testing.assert_allclose(moved, along[:, None] * normals, atol=1e-9)  # no tangential part
    assert np.abs(along).max() > 1e-5
