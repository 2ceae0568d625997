"""The checks of a DMP's inputs (a demonstration's times, arrays and unit quaternions, a
start or goal): each returns the value as a float array, or raises an InputError naming the
source and the key (cartesian.CartesianDmp, expected_force.ExpectedForce)."""

from __future__ import annotations

import numpy as np

from drake_polish.errors import InputError

QUATERNION_TOLERANCE = 1e-3  # |1 - |q|| accepted (and renormalised) in a demonstration


def check_times(t, source: str = "demonstration", min_samples: int = 3) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise InputError(source, f"must be 1-D of shape (n,), got shape {t.shape}", key="t")
    if t.shape[0] < min_samples:
        raise InputError(source, f"needs at least {min_samples} samples, got {t.shape[0]}", key="t")
    if not np.all(np.isfinite(t)):
        raise InputError(source, f"contains NaN or inf at index {int(np.flatnonzero(~np.isfinite(t))[0])}", key="t")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        k = int(np.flatnonzero(dt <= 0.0)[0])
        raise InputError(
            source, f"must be strictly increasing (t[{k + 1}] = {t[k + 1]!r} <= t[{k}] = {t[k]!r})", key="t"
        )
    return t


def check_array(x, shape_tail: tuple, n: int | None, key: str, source: str = "demonstration") -> np.ndarray:
    x = np.asarray(x, dtype=float)
    want = ((n,) if n is not None else ("n",)) + shape_tail
    if x.ndim != 1 + len(shape_tail) or x.shape[1:] != shape_tail or (n is not None and x.shape[0] != n):
        raise InputError(source, f"must have shape {want}, got {x.shape}", key=key)
    bad = ~np.isfinite(x)
    if np.any(bad):
        raise InputError(source, f"contains NaN or inf at row {int(np.argwhere(bad)[0][0])}", key=key)
    return x


def check_quaternions(
    q, n: int | None, key: str = "q", source: str = "demonstration", tolerance: float = QUATERNION_TOLERANCE
) -> np.ndarray:
    q = check_array(q, (4,), n, key, source)
    norms = np.linalg.norm(q, axis=-1)
    off = np.abs(norms - 1.0)
    if np.any(off > tolerance):
        k = int(np.argmax(off))
        raise InputError(source, f"quaternion {k} has norm {norms[k]:.6g}, not unit within {tolerance:g}", key=key)
    return q / norms[:, None]


def check_vector(x, n: int, key: str, source: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (n,):
        raise InputError(source, f"must have shape ({n},), got {x.shape}", key=key)
    if not np.all(np.isfinite(x)):
        raise InputError(source, "contains NaN or inf", key=key)
    return x


def check_unit_quaternion(q, key: str, source: str) -> np.ndarray:
    return check_quaternions(np.asarray(q, dtype=float).reshape(1, -1) if np.ndim(q) == 1 else q, 1, key, source)[0]
