"""A synthetic demonstration for tests, benchmarks and examples (no robot needed)."""

from __future__ import annotations

import numpy as np

from drake_polish.dmp import quaternion as quat


def _min_jerk(x):
    return 10 * x**3 - 15 * x**4 + 6 * x**5


def rest_to_rest_demo(duration: float = 10.0, rate: float = 50.0):
    """(t, p, q): a smooth rest-to-rest 3-D path (about 0.35 m long, with a lateral wave and
    an out-of-plane bump) and a rotation of about 74 degrees about a changing axis (60 deg
    about z, then 45 deg about x in the second half), sampled at `rate` Hz."""
    t = np.arange(int(round(duration * rate)) + 1) / rate
    x = t / duration
    sg = _min_jerk(x)
    bump = 64 * (x * (1 - x)) ** 3
    p = np.stack(
        [
            0.4 + 0.2 * sg + 0.03 * np.sin(2 * np.pi * sg),
            -0.1 + 0.25 * sg,
            0.3 - 0.1 * sg + 0.04 * bump * np.sin(3 * np.pi * x),
        ],
        axis=1,
    )
    a1 = np.deg2rad(60) * sg
    a2 = np.deg2rad(45) * _min_jerk(np.clip(1.6 * x - 0.3, 0, 1))
    qa = np.stack([np.cos(a1 / 2), 0 * a1, 0 * a1, np.sin(a1 / 2)], axis=1)  # about z
    qb = np.stack([np.cos(a2 / 2), np.sin(a2 / 2), 0 * a2, 0 * a2], axis=1)  # then about x
    q = quat.product(quat.product(qa, qb), np.array([0.0, 1.0, 0.0, 0.0]))  # tool pointing down
    return t, p, q
