"""Force-tracking metrics of a polishing run (pure numpy).

The tracked quantity is the normal contact force F_n = n_B . f (n_B the plate's outward
normal in base, or a curved part's local one at each sample, f the force part of the F/T
sensor's `F_Tc_B`, > 0 in contact) against a reference, the skill's expected force F_expected(s) projected on the same normal (or the
demonstrator's desired force). The paper reports the RMSE over the whole pass and over its
first half (the first 12.5 s of 25 s).
"""

from __future__ import annotations

import numpy as np

from drake_polish.dmp import quaternion as quat

# Below this normal force (N) the wheel counts as out of contact.
CONTACT_THRESHOLD_N = 1.0


def normal_force(wrench: np.ndarray, n_B) -> np.ndarray:
    """F_n (n,) from wrenches (n, 6) [f; tau] and the outward normal n_B: (3,), the plate's,
    or (n, 3), a curved part's local normal at each sample (sim.physics.surface_normals)."""
    wrench = np.asarray(wrench, float)
    n_B = np.asarray(n_B, float)
    if n_B.ndim == 1:
        return wrench[..., :3] @ n_B
    return np.einsum("...i,...i->...", wrench[..., :3], n_B)


def pressing_directions(q: np.ndarray) -> np.ndarray:
    """(n, 3) the tool's pressing directions, minus the z axes of tcp orientations q (n, 4)."""
    return -np.array([quat.rotation_matrix_single(x)[:, 2] for x in np.asarray(q, float)]).reshape(-1, 3)


def tool_to_normal_deg(q: np.ndarray, n_B) -> np.ndarray:
    """(n,) deg: the angle between the tool's pressing direction (pressing_directions of the
    tcp orientations q (n, 4) [w, x, y, z]) and the outward normal n_B ((3,) or (n, 3))."""
    z = pressing_directions(q)
    n = np.broadcast_to(np.asarray(n_B, float), z.shape)
    return np.degrees(np.arccos(np.clip(np.einsum("ki,ki->k", z, n), -1.0, 1.0)))


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    d = np.asarray(a, float) - np.asarray(b, float)
    return float(np.sqrt(np.mean(d * d))) if d.size else float("nan")


def force_metrics(
    t: np.ndarray, F_n: np.ndarray, F_ref: np.ndarray, contact_threshold: float = CONTACT_THRESHOLD_N
) -> dict:
    """Tracking metrics of the normal force F_n against F_ref, both (n,) at the times t (n,).

    force_rmse_n, force_rmse_first_half_n, force_rmse_second_half_n: RMS of F_n - F_ref over
    the run and its halves (split at the middle of [t0, t_end + dt]); force_max_n: the
    largest F_n; force_max_error_n: the largest |F_n - F_ref|; force_mean_error_n: the mean
    signed error (> 0: pressing too hard); contact_lost_s: the time spent with
    F_n < contact_threshold (each sample counts one sample period).
    """
    t = np.asarray(t, float)
    F_n = np.asarray(F_n, float)
    F_ref = np.asarray(F_ref, float)
    if not (t.shape == F_n.shape == F_ref.shape) or t.ndim != 1:
        raise ValueError(
            f"force_metrics: t, F_n, F_ref must be (n,) arrays of one length "
            f"(got {t.shape}, {F_n.shape}, {F_ref.shape})"
        )
    if t.size == 0:
        raise ValueError("force_metrics: no samples")
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    t_mid = t[0] + 0.5 * (t[-1] - t[0] + dt)
    first = t < t_mid
    err = F_n - F_ref
    return {
        "force_rmse_n": rmse(F_n, F_ref),
        "force_rmse_first_half_n": rmse(F_n[first], F_ref[first]),
        "force_rmse_second_half_n": rmse(F_n[~first], F_ref[~first]),
        "force_mean_error_n": float(np.mean(err)),
        "force_max_error_n": float(np.max(np.abs(err))),
        "force_max_n": float(np.max(F_n)),
        "force_mean_n": float(np.mean(F_n)),
        "contact_lost_s": float(np.count_nonzero(F_n < contact_threshold) * dt),
        "samples": int(t.size),
    }


def timing_metrics(sim_s: float, wall_s: float, cpu_s: float | None = None) -> dict:
    """sim_s simulated seconds in wall_s seconds; real_time_factor = sim_s / wall_s.

    cpu_s (the process's CPU time) gives cpu_real_time_factor = sim_s / cpu_s, the speed the
    run would have on an idle core: on a shared machine the wall-clock factor is noisy."""
    out = {
        "sim_s": float(sim_s),
        "wall_s": float(wall_s),
        "real_time_factor": float(sim_s / wall_s) if wall_s > 0 else float("inf"),
    }
    if cpu_s is not None:
        out["cpu_s"] = float(cpu_s)
        out["cpu_real_time_factor"] = float(sim_s / cpu_s) if cpu_s > 0 else float("inf")
    return out
