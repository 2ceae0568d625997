"""Unit quaternions [w, x, y, z]: the one place for product, conjugate, log/exp and the q/-q
ambiguity. Every function is vectorised over leading dimensions (shape (..., 4) / (..., 3)).

Conventions (Ude et al. 2014, as the paper uses them):
- log(q) = arccos-like half-angle vector: for q = [cos(a), sin(a) n], log(q) = a n, so
  2 log(q) is the rotation vector (angle * axis) of q; exp is its inverse.
- q and -q are the same rotation. `canonical` picks w >= 0, `make_continuous` flips samples so
  that consecutive ones lie in the same hemisphere (a recorded sequence may flip sign sample to
  sample; derivatives and fits need a continuous one).
- Angular velocity from rotation-vector coordinates: for R(t) = Exp(phi(t)) R_0 the angular
  velocity in the fixed (base) frame is w = J_l(phi) dphi/dt with the SO(3) left Jacobian.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SMALL = 1e-2  # below this angle (rad) the Jacobian coefficients use their Taylor series


def _as(q):
    return np.asarray(q, dtype=float)


def conjugate(q):
    """[w, -x, -y, -z]."""
    q = _as(q)
    out = -q
    out[..., 0] = q[..., 0]
    return out


def product(q1, q2):
    """Hamilton product q1 * q2 (rotation q2 first, then q1)."""
    q1, q2 = _as(q1), _as(q2)
    w1, x1, y1, z1 = q1[..., 0], q1[..., 1], q1[..., 2], q1[..., 3]
    w2, x2, y2, z2 = q2[..., 0], q2[..., 1], q2[..., 2], q2[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def normalize(q):
    q = _as(q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def canonical(q):
    """The representative with w >= 0 (the shortest rotation)."""
    q = _as(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def make_continuous(q):
    """(n, 4): flips samples so that q_k . q_{k-1} >= 0 for every k (first sample kept)."""
    q = _as(q).copy()
    if q.shape[0] < 2:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    # A flip at k flips everything after it relative to the original: cumulative parity.
    flips = np.cumprod(np.where(dots < 0.0, -1.0, 1.0))
    q[1:] *= flips[:, None]
    return q


def log(q, shortest: bool = True):
    """Half-angle vector a*n of q = [cos a, sin a n], shape (..., 3).

    shortest=True maps q and -q to the same value (|log| <= pi/2, the shortest rotation);
    shortest=False uses q as given (|log| <= pi), so a sign-continuous sequence gives a
    continuous log even through rotations of more than pi.
    Stable for small angles (atan2 keeps full relative precision; no arccos near 1).
    """
    q = _as(q)
    if shortest:
        q = canonical(q)
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1)
    # Below ~1e-154 the squares underflow to subnormals and the norm loses its digits (8
    # left at 1e-159: exp(log(q)) then misses q by 5e-8); hypot scales instead. Only
    # there, so every other value stays as it was, bit for bit.
    tiny = n < 1e-150
    if np.any(tiny):
        n = np.where(tiny, np.hypot(np.hypot(v[..., 0], v[..., 1]), v[..., 2]), n)
    half = np.arctan2(n, q[..., 0])
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        factor = np.where(n > 0.0, half / np.where(n > 0.0, n, 1.0), 1.0)
    out = v * factor[..., None]
    if np.any(tiny):
        # Near a rotation by 2 pi (w ~ -1, shortest=False) half / n overflows for a subnormal
        # n (pi / 4e-313): there the unit axis first, then the angle. Only there. The axis
        # from v scaled by 2**600 (exact): a subnormal n holds ~11 digits, and v / n was a
        # unit vector only to ~1e-11, which exp(log(q)) showed at pi (1.2e-12 from q).
        scaled = v * 2.0**600
        with np.errstate(invalid="ignore", divide="ignore"):
            axis = scaled / np.where(n > 0.0, np.linalg.norm(scaled, axis=-1), 1.0)[..., None]
        out = np.where((tiny & (n > 0.0))[..., None], axis * half[..., None], out)
    return out


def exp(r):
    """Inverse of log: [cos|r|, sin|r| r/|r|] for r of shape (..., 3)."""
    r = _as(r)
    a = np.linalg.norm(r, axis=-1)
    out = np.empty(r.shape[:-1] + (4,))
    out[..., 0] = np.cos(a)
    out[..., 1:] = r * np.sinc(a / np.pi)[..., None]  # np.sinc(x) = sin(pi x)/(pi x)
    return out


def rotation_vector(q, shortest: bool = True):
    """2 log(q): angle * axis (rad)."""
    return 2.0 * log(q, shortest=shortest)


def from_rotation_vector(phi):
    return exp(0.5 * _as(phi))


def angle_between(q1, q2):
    """Rotation angle (rad, in [0, pi]) between two orientations, independent of sign."""
    # 2 atan2(|v|, |w|) of q1^-1 q2 is accurate for tiny angles, unlike 2 arccos(|q1 . q2|).
    rel = product(conjugate(normalize(q1)), normalize(q2))
    return 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))


def _cross(a, b):
    # Written out: np.cross on 3-vectors is slow in hot loops (DESIGN.md).
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def _jacobian_coefficients(theta):
    """A = (1-cos)/th^2, B = (th-sin)/th^3, A1 = A'/th, B1 = B'/th, series near 0."""
    th = _as(theta)
    t2 = th * th
    small = th < _SMALL
    ts = np.where(small, 1.0, th)  # avoid 0/0 in the branch not taken
    c, s = np.cos(ts), np.sin(ts)
    A = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - c) / ts**2)
    B = np.where(small, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0, (ts - s) / ts**3)
    A1 = np.where(small, -1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0, (ts * s - 2.0 * (1.0 - c)) / ts**4)
    B1 = np.where(small, -1.0 / 60.0 + t2 / 1260.0 - t2 * t2 / 60480.0, (ts * (1.0 - c) - 3.0 * (ts - s)) / ts**5)
    return A, B, A1, B1


def angular_velocity(phi, dphi):
    """w = J_l(phi) dphi for R = Exp(phi) R_0 (w in the frame phi is expressed in)."""
    phi, dphi = _as(phi), _as(dphi)
    th = np.linalg.norm(phi, axis=-1)
    A, B, _, _ = _jacobian_coefficients(th)
    pxd = _cross(phi, dphi)
    return dphi + A[..., None] * pxd + B[..., None] * _cross(phi, pxd)


def angular_acceleration(phi, dphi, ddphi):
    """dw/dt = J_l(phi) ddphi + (d/dt J_l(phi)) dphi."""
    phi, dphi, ddphi = _as(phi), _as(dphi), _as(ddphi)
    th = np.linalg.norm(phi, axis=-1)
    A, B, A1, B1 = _jacobian_coefficients(th)
    pdd = _cross(phi, ddphi)
    pxd = _cross(phi, dphi)
    pd = np.sum(phi * dphi, axis=-1)  # theta * dtheta/dt
    jdd = ddphi + A[..., None] * pdd + B[..., None] * _cross(phi, pdd)
    jdot = (A1 * pd)[..., None] * pxd + (B1 * pd)[..., None] * _cross(phi, pxd) + B[..., None] * _cross(dphi, pxd)
    return jdd + jdot


# ---- single-sample fast paths (compiled, plain floats: the DMP's 500 Hz motion kernel calls
# them, and so can Python) --------------------------------------------------------------------


@njit(cache=True)
def _coefficients_scalar(th: float):
    t2 = th * th
    if th < _SMALL:
        return (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
            -1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0,
            -1.0 / 60.0 + t2 / 1260.0 - t2 * t2 / 60480.0,
        )
    c, s = math.cos(th), math.sin(th)
    return (
        (1.0 - c) / t2,
        (th - s) / (t2 * th),
        (th * s - 2.0 * (1.0 - c)) / (t2 * t2),
        (th * (1.0 - c) - 3.0 * (th - s)) / (t2 * t2 * th),
    )


@njit(cache=True)
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def rotation_rates_single(phi, dphi, ddphi):
    """(w, dw/dt) as two (3,) arrays for one sample: the same maps as angular_velocity and
    angular_acceleration, with plain floats (a few times faster for single vectors)."""
    p0, p1, p2 = float(phi[0]), float(phi[1]), float(phi[2])
    d0, d1, d2 = float(dphi[0]), float(dphi[1]), float(dphi[2])
    a0, a1, a2 = float(ddphi[0]), float(ddphi[1]), float(ddphi[2])
    A, B, A1, B1 = _coefficients_scalar(math.sqrt(p0 * p0 + p1 * p1 + p2 * p2))
    x0, x1, x2 = _cross3(p0, p1, p2, d0, d1, d2)  # phi x dphi
    xx0, xx1, xx2 = _cross3(p0, p1, p2, x0, x1, x2)  # phi x (phi x dphi)
    w = np.array([d0 + A * x0 + B * xx0, d1 + A * x1 + B * xx1, d2 + A * x2 + B * xx2])
    y0, y1, y2 = _cross3(p0, p1, p2, a0, a1, a2)
    yy0, yy1, yy2 = _cross3(p0, p1, p2, y0, y1, y2)
    z0, z1, z2 = _cross3(d0, d1, d2, x0, x1, x2)  # dphi x (phi x dphi)
    pd = p0 * d0 + p1 * d1 + p2 * d2
    ca, cb = A1 * pd, B1 * pd
    wd = np.array(
        [
            a0 + A * y0 + B * yy0 + ca * x0 + cb * xx0 + B * z0,
            a1 + A * y1 + B * yy1 + ca * x1 + cb * xx1 + B * z1,
            a2 + A * y2 + B * yy2 + ca * x2 + cb * xx2 + B * z2,
        ]
    )
    return w, wd


@njit(cache=True)
def exp_rotation_vector_times_single(phi, q):
    """exp(phi / 2) * q for one rotation vector phi (3,) and quaternion q (4,), plain floats."""
    p0, p1, p2 = float(phi[0]), float(phi[1]), float(phi[2])
    th = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    k = 0.5 - th * th / 48.0 if th < 1e-4 else math.sin(0.5 * th) / th
    w1, x1, y1, z1 = math.cos(0.5 * th), k * p0, k * p1, k * p2
    w2, x2, y2, z2 = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


@njit(cache=True)
def rotation_matrix_single(q):
    """The rotation matrix (3, 3) of one quaternion q (4,), normalised first (Eigen's
    toRotationMatrix on q / |q|, as Drake's RotationMatrix(Quaternion) gives it)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    R[1, 0], R[1, 1], R[1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    R[2, 0], R[2, 1], R[2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)
    return R
