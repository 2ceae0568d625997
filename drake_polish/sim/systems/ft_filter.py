"""The F/T sensor's low-pass filter (issue 19; scenario.sensor.filter_order > 0, off by
default): the discrete Butterworth design, the 6-channel filter physics.add_sensor_filter
runs at the plant rate on the F/T weld's reaction, the same filter offline over a sequence
(lowpass), and the sensor's noise as it comes out of that filter (NoiseFilter, which the
FtSensor draws at its samples). Pure numpy (and Drake's Lyapunov solver); the Drake systems
are the FtSensor (ft_sensor.py) and the LinearSystem physics.add_sensor_filter builds."""

from __future__ import annotations

import math

import numpy as np
from pydrake.math import RealDiscreteLyapunovEquation


def butterworth(order: int, cutoff_hz: float, dt: float):
    """A discrete Butterworth low-pass (bilinear transform, pre-warped cut-off, unit DC gain)
    as a SISO state space (A, B, C, D) in controllable canonical form."""
    wc = 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)
    k = np.arange(order)
    p = wc * np.exp(1j * math.pi * (2 * k + order + 1) / (2 * order))
    z_poles = (1 + p * dt / 2) / (1 - p * dt / 2)
    a = np.real(np.poly(z_poles))  # denominator, a[0] = 1
    b = np.real(np.poly(-np.ones(order)))
    b = b * (a.sum() / b.sum())  # unit DC gain
    n = order
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (b[1:] - b[0] * a[1:]).reshape(1, n)
    D = np.array([[b[0]]])
    return A, B, C, D


def lowpass(u, order: int, cutoff_hz: float, dt: float, at_rest: bool = True) -> np.ndarray:
    """The samples u (n, ...) one per step dt through butterworth(order, cutoff_hz, dt), each
    column alone; at_rest: the filter starts at the steady state of u[0] (else at zero)."""
    A, B, C, D = butterworth(order, cutoff_hz, dt)
    u = np.asarray(u, float)
    flat = u.reshape(u.shape[0], -1)
    x = np.linalg.solve(np.eye(A.shape[0]) - A, B) @ flat[:1] if at_rest else np.zeros((A.shape[0], flat.shape[1]))
    y = np.empty_like(flat)
    for k, uk in enumerate(flat):
        y[k] = (C @ x)[0] + D[0, 0] * uk
        x = A @ x + B @ uk[None, :]
    return y.reshape(u.shape)


def mimo_filter(order: int, cutoff_hz: float, dt: float, channels: int):
    A, B, C, D = butterworth(order, cutoff_hz, dt)
    I = np.eye(channels)
    return np.kron(I, A), np.kron(I, B), np.kron(I, C), np.kron(I, D)


def reaction_filter(sensor, dt: float):
    """(A, B, C, D) of the sensor's low-pass on the F/T weld's reaction (6 channels, each
    butterworth(sensor.filter_order, sensor.filter_cutoff_hz, dt))."""
    return mimo_filter(sensor.filter_order, sensor.filter_cutoff_hz, dt, 6)


class NoiseFilter:
    """The sensor's noise as its filtered output carries it: white noise per plant step dt
    through the sensor's filter, sampled every N = period / dt steps, scaled so that the
    samples' standard deviation is sigma per channel whatever dt is (sigma is what the
    sensor's output shows, the value a data sheet or a rig's log gives; the filter only
    colours it). Generated exactly (in distribution) at the sample rate: with the unit-noise
    filter state x at a sample and that step's white value u0, the sample is
    (sigma / g) (C x + D u0) and the state N steps later A^N x + A^(N-1) B u0 + w,
    w ~ N(0, sum_{i=1}^{N-1} A^(N-1-i) B B^T (.)^T); g = sqrt(C P C^T + D^2) is the filter's
    stationary output std for unit white input (P = A P A^T + B B^T; the impulse response's
    energy, sqrt(sum h_i^2)).
    Channels independent; the initial state stationary."""

    def __init__(self, order: int, cutoff_hz: float, dt: float, period: float, sigma):
        A, B, C, D = butterworth(order, cutoff_hz, dt)
        N = int(round(period / dt))
        self.n = A.shape[0]
        self.C, self.D = C[0], float(D[0, 0])
        self.AN = np.linalg.matrix_power(A, N)
        self.G = (np.linalg.matrix_power(A, N - 1) @ B)[:, 0]
        # The noise the state gathers over the N - 1 steps after a sample, and the stationary
        # covariance P = A P A^T + B B^T (Drake's solver takes A^T X A - X + Q = 0).
        Q = sum(v @ v.T for v in (np.linalg.matrix_power(A, N - 1 - i) @ B for i in range(1, N)))
        P = RealDiscreteLyapunovEquation(A.T, B @ B.T)
        self.gain = math.sqrt(float(self.C @ P @ self.C) + self.D**2)
        self.sigma = np.asarray(sigma, float) / self.gain  # per plant step, before the filter
        self.LQ = np.linalg.cholesky(Q + 1e-15 * np.eye(self.n))
        self.LP = np.linalg.cholesky(P + 1e-15 * np.eye(self.n))

    def initial_state(self, rng) -> np.ndarray:
        return (self.LP @ rng.standard_normal((self.n, 6))).T.reshape(-1)  # (6 n,) unit-sigma states

    def step(self, x: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
        """(noise sample (6,), next state (6 n,)) from the state (6 n,)."""
        X = x.reshape(6, self.n)
        u0 = rng.standard_normal(6)
        y = self.sigma * (X @ self.C + self.D * u0)
        X_next = X @ self.AN.T + np.outer(u0, self.G) + (self.LQ @ rng.standard_normal((self.n, 6))).T
        return y, X_next.reshape(-1)
