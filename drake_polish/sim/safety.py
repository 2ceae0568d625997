"""Safety limits as pure functions: the learned coupling term's size and rate, and the
joint torque and speed limits checked on a run's log.

A learned model meets environments it was not trained on (a plate 3x farther off than any
training one): whatever it outputs, the skill must receive a coupling term of bounded size
that changes at a bounded rate. `limit_coupling` is what FeedbackCoupling applies each update
(SafetyConfig.max_coupling_norm, max_coupling_rate).
"""

from __future__ import annotations

import math

import numpy as np


def limit_coupling(C, C_prev, max_norm: float, max_rate: float, dt: float) -> np.ndarray:
    """The coupling term C (3,) bounded in rate, then in size.

    The step from C_prev is shortened (along its own direction) to at most max_rate * dt,
    then the result is scaled back into the ball |C| <= max_norm. The scaling is a
    projection onto a convex set, so for C_prev inside the ball the rate bound still holds
    after it. A non-finite C (a model that blew up) gives C_prev: the last safe value.

    C, C_prev: (3,) in the units of the coupling term (tau^2-scaled m/s^2).
    max_norm: > 0 (inf: no size bound); max_rate: > 0, per s (inf: no rate bound); dt: > 0 s.
    """
    if not (max_norm > 0 and max_rate > 0 and dt > 0):
        raise ValueError(f"limit_coupling: max_norm, max_rate, dt must be > 0 (got {max_norm}, {max_rate}, {dt})")
    C_prev = np.asarray(C_prev, float)
    C = np.asarray(C, float)
    if C.shape != C_prev.shape:
        raise ValueError(f"limit_coupling: C {C.shape} and C_prev {C_prev.shape} differ in shape")
    if not np.all(np.isfinite(C)):
        return C_prev.copy()
    step = C - C_prev
    max_step = max_rate * dt
    step_norm = float(np.sqrt(step @ step))
    if step_norm > max_step:
        C = C_prev + step * (max_step / step_norm)
    norm = float(np.sqrt(C @ C))
    if norm > max_norm:
        C = C * (max_norm / norm)
    return C


def coupling_limit_flags(
    C_raw, C_prev, C_limited, max_norm: float, max_rate: float, dt: float, rtol: float = 1e-9
) -> tuple[bool, bool]:
    """(size_limited, rate_limited): which bound acted on this update (for fault counts).

    size_limited: the model's C_raw was outside the ball |C| <= max_norm; rate_limited: the
    output differs from what the size bound alone gives (the rate bound held it back).
    A non-finite C_raw counts as both.
    """
    C_raw, C_prev, C_limited = (np.asarray(v, float) for v in (C_raw, C_prev, C_limited))
    if not np.all(np.isfinite(C_raw)):
        return True, True
    norm = float(np.linalg.norm(C_raw))
    size = norm > max_norm * (1 + rtol)
    sized = C_raw * (max_norm / norm) if size else C_raw
    scale = max(float(np.linalg.norm(sized)), max_rate * dt, 1e-300)
    rate = float(np.linalg.norm(C_limited - sized)) > rtol * scale
    return size, rate


def joint_limit_metrics(tau, joint_velocities, effort_limits, speed_limits) -> dict:
    """How close a run's joint torques (n, 6) N m and speeds (n, 6) rad/s came to the limits
    (6,) (published UR16e values; the controller saturates torques and brakes speeds).

    max_joint_torque_ratio, max_joint_speed_ratio: max over samples and joints of |x| / limit
    (1.0 = at the limit); joint_torque_saturated_samples, joint_speed_exceeded_samples: the
    samples with any joint at (>= 1 - 1e-9) its torque limit, or over its speed limit.
    """
    tau = np.atleast_2d(np.asarray(tau, float))
    qd = np.atleast_2d(np.asarray(joint_velocities, float))
    effort = np.asarray(effort_limits, float)
    speed = np.asarray(speed_limits, float)
    if tau.shape[-1] != effort.size or qd.shape[-1] != speed.size:
        raise ValueError(
            f"joint_limit_metrics: {tau.shape}, {qd.shape} do not match limits {effort.shape}, {speed.shape}"
        )
    if not (np.all(effort > 0) and np.all(speed > 0)):
        raise ValueError("joint_limit_metrics: limits must be > 0")
    torque_ratio = np.abs(tau) / effort
    speed_ratio = np.abs(qd) / speed
    return {
        "max_joint_torque_ratio": float(torque_ratio.max()) if tau.size else 0.0,
        "max_joint_speed_ratio": float(speed_ratio.max()) if qd.size else 0.0,
        "joint_torque_saturated_samples": int(np.count_nonzero(np.any(torque_ratio >= 1 - 1e-9, axis=1))),
        "joint_speed_exceeded_samples": int(np.count_nonzero(np.any(speed_ratio > 1, axis=1))),
    }


def within_force_limit(F_n, max_normal_force: float) -> bool:
    """True if every finite normal force sample (N) is at or under the limit."""
    F_n = np.asarray(F_n, float)
    return bool(np.all(np.isfinite(F_n)) and (F_n.size == 0 or float(F_n.max()) <= max_normal_force))


def finite_or_none(v):
    """A float for JSON, None for nan/inf (json.dumps would write NaN, not valid JSON)."""
    return float(v) if v is not None and math.isfinite(v) else None
