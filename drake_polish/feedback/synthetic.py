"""Synthetic training episodes with a known ground truth, in the dataset's format.

dF: smooth random signals (sums of sinusoids, 0.05-1.5 Hz) of force-like (N) and
torque-like (N m) size. Phase of a skill lasting the episode (tau = duration). Targets,
all phase-modulated (C = u * y) as the models' outputs are:
- "static": y = K dF_n + 0.5 tanh(A dF_n), a memoryless map of the current dF;
- "dynamic": y driven by K dF_n through a second-order system (natural frequency
  `omega` rad/s, damping `zeta`), so C depends on the history of dF, as the paper argues
  the polishing contact does.
dF_n is dF divided by the channel amplitudes. Used by the tests and the training benchmark.
"""

from __future__ import annotations

import numpy as np

from drake_polish.data.datasets import TrainingEpisode
from drake_polish.dmp.basis import phase, phase_velocity

RATE_HZ = 50.0
AMPLITUDE = np.array([5.0, 5.0, 8.0, 0.2, 0.2, 0.05])  # N, N m


def _ground_truth(seed: int):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(3, 6)) / np.sqrt(6.0), rng.normal(size=(3, 6)) / np.sqrt(6.0)


def synthetic_episodes(
    n_episodes: int,
    duration: float = 25.0,
    target: str = "dynamic",
    seed: int = 0,
    alpha_s: float = 1.0,
    scale: float = 10.0,
    omega: float = 3.0,
    zeta: float = 0.3,
) -> list[TrainingEpisode]:
    """n_episodes episodes of `duration` s at 50 Hz; the target map is the same in all
    (drawn from `seed`), the dF signals differ per episode."""
    if target not in ("static", "dynamic"):
        raise ValueError(f"target must be 'static' or 'dynamic' (got {target!r})")
    K, A = _ground_truth(seed)
    rng = np.random.default_rng(seed + 1)
    n = int(round(duration * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    s = phase(t, duration, alpha_s)
    u = phase_velocity(s, alpha_s)
    dt = 1.0 / RATE_HZ
    episodes = []
    for _ in range(n_episodes):
        f = rng.uniform(0.05, 1.5, size=(4, 6))
        a = rng.normal(size=(4, 6)) / 2.0
        ph = rng.uniform(0, 2 * np.pi, size=(4, 6))
        dF_n = np.einsum("kc,tkc->tc", a, np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None]))
        dF = dF_n * AMPLITUDE
        drive = dF_n @ K.T
        if target == "static":
            y = drive + 0.5 * np.tanh(dF_n @ A.T)
        else:
            # x'' = omega^2 (drive - x) - 2 zeta omega x', semi-implicit Euler at 50 Hz
            y = np.zeros_like(drive)
            x = np.zeros(3)
            v = np.zeros(3)
            for i in range(n):
                v = v + dt * (omega**2 * (drive[i] - x) - 2 * zeta * omega * v)
                x = x + dt * v
                y[i] = x
        C = scale * u[:, None] * y
        episodes.append(TrainingEpisode(t=t, dF=dF, s=s, u=u, C=C, seed=seed, extra={"synthetic": target}))
    return episodes
