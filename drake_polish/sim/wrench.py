"""Wrench conversions: the ONLY place where Drake's SpatialForce [tau; f] meets the project's
wrench vectors [fx, fy, fz, tx, ty, tz] (F/T sensor and RTDE order).

A wrench vector w = [f; tau] is always "the force f and the moment tau about a point P",
both expressed in one frame E; the names say which (w_P_E). Shifting moves the reference
point, re-expressing changes the frame; neither changes the physical action.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.math import SpatialForce


def _cross(a, b) -> np.ndarray:
    # Written out: np.cross costs ~20 us on 3-vectors, and this runs every control step.
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def spatial_force_to_wrench(F: SpatialForce) -> np.ndarray:
    """Drake SpatialForce (tau; f) -> wrench vector [fx, fy, fz, tx, ty, tz]."""
    return np.concatenate([F.translational(), F.rotational()])


def wrench_to_spatial_force(w) -> SpatialForce:
    """Wrench vector [fx, fy, fz, tx, ty, tz] -> Drake SpatialForce(tau, f)."""
    w = np.asarray(w, dtype=float)
    if w.shape != (6,):
        raise ValueError(f"a wrench has 6 components [f; tau], got shape {w.shape}")
    return SpatialForce(tau=w[3:], f=w[:3])


def spatial_force_vector_to_wrench(v) -> np.ndarray:
    """A SpatialForce's 6-vector (tau; f), e.g. from F.get_coeffs(), -> [f; tau]."""
    v = np.asarray(v, dtype=float)
    return np.concatenate([v[..., 3:], v[..., :3]], axis=-1)


def wrench_to_spatial_force_vector(w) -> np.ndarray:
    """[f; tau] -> Drake's (tau; f) 6-vector order. Works on (..., 6) arrays."""
    w = np.asarray(w, dtype=float)
    return np.concatenate([w[..., 3:], w[..., :3]], axis=-1)


def shift_wrench(w_P, p_PQ) -> np.ndarray:
    """The same wrench about point Q instead of P: tau_Q = tau_P + p_QP x f = tau_P - p_PQ x f.

    p_PQ is the position of Q relative to P, in the wrench's frame.
    """
    w_P = np.asarray(w_P, dtype=float)
    f = w_P[:3]
    return np.concatenate([f, w_P[3:] - _cross(p_PQ, f)])


def reexpress_wrench(R_AE, w_E) -> np.ndarray:
    """Re-expresses a wrench from frame E in frame A (R_AE a RotationMatrix or 3x3 array)."""
    R = R_AE.matrix() if hasattr(R_AE, "matrix") else np.asarray(R_AE, dtype=float)
    w_E = np.asarray(w_E, dtype=float)
    return np.concatenate([R @ w_E[:3], R @ w_E[3:]])


def wrench_of_force_at_point(f, p_PQ) -> np.ndarray:
    """The wrench about P of a pure force f applied at point Q (p_PQ from P to Q)."""
    f = np.asarray(f, dtype=float)
    return np.concatenate([f, _cross(p_PQ, f)])
