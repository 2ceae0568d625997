"""Cartesian DMP (paper eqs. 1-11): position + quaternion orientation, one 6-D linear core.

Coordinates. The transformation system acts on y = [p, e] (6,): p the position (m) and
e = 2 log(q * conj(q_g)) the rotation vector (rad) of the orientation relative to the goal
orientation q_g, expressed in the base frame (q = exp(e/2) * q_g). This is the paper's
orientation DMP (eqs. 3-5, error coordinates e_Q = 2 log(q_g * conj(q)) = -e), with the sign
chosen so that a positive orientation coupling rotates the tool positively about a base axis,
as a positive position coupling moves it along that axis. Both parts obey

    tau^2 ydd = alpha * (beta * (g - y) - tau yd) + f(s) + C,     beta = alpha / 4,

with g = [g_p, 0] and f(s) = sum_i w_i psi_i(s) / sum_j psi_j(s) * s (eqs. 6-10, kernels from
basis.PhaseKernels). The position part is eqs. 1-2 (z = tau yd) with eq. 11's coupling C.
The paper's diag(2 log(q_g conj(q_0))) spatial scaling of f_q is the identity for the
demonstrated start and goal and is not applied (it diverges when a component of the start
offset is near zero); new starts and goals are reached through the spring term.

Integration: the one discretisation every part of the project shares (dmp/scheme.py:
`leapfrog`, `kick`, `scheme_derivatives`), f and C at the step's start phase, so a rollout
with coupling C(t) gives back C(t) to rounding error through target_coupling.

Phase: s(t) = exp(-alpha_s t / tau) (basis.phase), u = alpha_s s. With the default alpha_s = 1
the phase modulation u keeps 37 % of its start value at t = tau (scenario.SkillConfig). The
last kernels then reach past tau, so fit() adds zero-forcing rows beyond tau ("hold at goal"),
which keeps the skill within 0.01 mm of its goal after tau instead of 0.8 mm.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.basis import PhaseKernels, phase, phase_velocity
from drake_polish.dmp.checks import (
    QUATERNION_TOLERANCE,
    check_array,
    check_quaternions,
    check_times,
    check_unit_quaternion,
    check_vector,
)
from drake_polish.dmp.scheme import leapfrog, scheme_derivatives, smooth
from drake_polish.errors import InputError
from drake_polish.fileio import write_npz

FORMAT = "drake_polish.cartesian_dmp"
VERSION = 1


# ---------------------------------------------------------------------------------------------
# Results and state


class Rollout(NamedTuple):
    """What `CartesianDmp.rollout` returns: t (n,) s, p (n, 3) m, q (n, 4) [w, x, y, z]."""

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray


@dataclass(frozen=True)
class DmpTrajectory:
    """A full rollout: samples k = 0..n-1 at t (n,).

    y, yd, ydd (n, 6): DMP coordinates [p, e] and their derivatives at t_k (the last sample's
    yd, ydd use the last coupling row); p (n, 3), q (n, 4); twist (n, 6) [w; v] and
    acceleration (n, 6) [alpha; a] of the tcp in base, Drake order; s, u (n,) phase and
    phase velocity; coupling (n, 6) the coupling used.
    """

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray
    p: np.ndarray
    q: np.ndarray
    twist: np.ndarray
    acceleration: np.ndarray
    coupling: np.ndarray


@dataclass(frozen=True)
class DmpState:
    """The online state at time t (DMP clock, 0 at reset): phase s, phase velocity u,
    DMP coordinates y (6,) = [p, e], the velocity yd (6,) dy/dt before the coupling at t acts
    (the velocity the system arrives with), and the goal orientation; the pose p (3,) m and
    q (4,) [w, x, y, z] are computed from them on access."""

    t: float
    s: float
    u: float
    y: np.ndarray
    yd: np.ndarray
    goal_q: np.ndarray

    @property
    def p(self) -> np.ndarray:
        return self.y[:3].copy()

    @property
    def q(self) -> np.ndarray:
        return quat.product(quat.from_rotation_vector(self.y[3:]), self.goal_q)


# ---------------------------------------------------------------------------------------------


def fit_parameters(config) -> dict:
    """fit() keyword arguments from a scenario.SkillConfig (duck-typed: no Drake import here)."""
    return dict(
        n_basis=int(config.n_basis),
        alpha_s=float(config.alpha_s),
        alpha_p=float(config.alpha_p),
        alpha_e=float(config.alpha_e),
        regularization=float(config.regularization),
    )


class CartesianDmp:
    """A fitted Cartesian DMP skill (see the module docstring for the equations).

    Build with `CartesianDmp.fit(t, p, q)` or `CartesianDmp.load(path)`. Offline:
    `rollout(dt, coupling=...)`, `target_coupling(t, p, q)`. Online: `reset(...)`, then
    `step(dt, coupling)` repeatedly; `state` is the current DmpState.
    """

    def __init__(
        self,
        *,
        kernels: PhaseKernels,
        weights: np.ndarray,
        tau: float,
        alpha_s: float,
        alpha_p: float,
        alpha_e: float,
        start_p,
        start_q,
        goal_p,
        goal_q,
        start_y,
        regularization: float = 0.0,
    ):
        self.kernels = kernels
        self.weights = np.asarray(weights, dtype=float)  # (M, 6)
        self.tau = float(tau)
        self.alpha_s = float(alpha_s)
        self.alpha_p = float(alpha_p)
        self.alpha_e = float(alpha_e)
        self.regularization = float(regularization)
        self.start_p = np.asarray(start_p, dtype=float)
        self.start_q = np.asarray(start_q, dtype=float)
        self.goal_p = np.asarray(goal_p, dtype=float)
        self.goal_q = np.asarray(goal_q, dtype=float)
        self.start_y = np.asarray(start_y, dtype=float)  # demo start in DMP coordinates
        self.alpha = np.array([alpha_p] * 3 + [alpha_e] * 3, dtype=float)
        self.beta = self.alpha / 4.0
        self.ab = self.alpha * self.beta
        self.reset()

    @property
    def n_basis(self) -> int:
        return self.kernels.n_basis

    # ---- fitting --------------------------------------------------------------------------

    @classmethod
    def fit(
        cls,
        t,
        p,
        q,
        n_basis: int = 50,
        *,
        alpha_s: float = 1.0,
        alpha_p: float = 48.0,
        alpha_e: float = 48.0,
        regularization: float = 1e-8,
        quaternion_tolerance: float = QUATERNION_TOLERANCE,
        hold_at_goal: bool = True,
        source: str = "demonstration",
    ) -> "CartesianDmp":
        """Fits the forcing terms to a demonstration by ridge regression.

        t (n,) s strictly increasing (tau = t[-1] - t[0]); p (n, 3) m; q (n, 4) [w, x, y, z]
        unit within `quaternion_tolerance` (sign flips between samples are fine). The
        demonstration is taken to start at rest; with `hold_at_goal` (default) also to stay at
        rest at its goal after t[-1] (zero-forcing rows beyond tau). `regularization` is the
        ridge parameter relative to the mean diagonal of the normal matrix. No smoothing: the
        regression averages measurement noise (20 um of noise on p gives 19 um RMS error), and a
        Gaussian pre-filter only adds bias (39 um at sigma = 0.05 s). Raises InputError (a ValueError)
        naming the problem for bad input.
        """
        t = check_times(t, source, min_samples=4)
        n = t.shape[0]
        p = check_array(p, (3,), n, "p", source)
        q = check_quaternions(q, n, "q", source, quaternion_tolerance)
        if int(n_basis) != n_basis or n_basis < 2:
            raise InputError(source, f"must be an integer >= 2 (got {n_basis})", key="n_basis")
        for key, v in (("alpha_s", alpha_s), ("alpha_p", alpha_p), ("alpha_e", alpha_e)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(source, f"must be > 0 (got {v})", key=key)
        if not (math.isfinite(regularization) and regularization >= 0):
            raise InputError(source, f"must be >= 0 (got {regularization})", key="regularization")

        q = quat.make_continuous(q)
        goal_q = q[-1]
        e = _orientation_coordinates_sequence(q, goal_q)
        y = np.concatenate([p, e], axis=1)
        tau = float(t[-1] - t[0])
        kernels = PhaseKernels.evenly_in_time(int(n_basis), alpha_s)
        alpha = np.array([alpha_p] * 3 + [alpha_e] * 3)
        ab = alpha * alpha / 4.0
        g = y[-1] * np.array([1.0] * 3 + [0.0] * 3)
        v, a = scheme_derivatives(t, y, 0.0)
        target = tau * tau * a - ab * (g - y) + alpha * tau * v
        s = phase(t - t[0], tau, alpha_s)
        X = kernels.forcing_features(s)[:-1]  # the last sample's derivatives are not determined
        F = target[:-1]
        if hold_at_goal:
            # The last kernels reach past tau (f = w_M s there until the normalisation's epsilon
            # takes over, ~7 kernel spacings later): rows of zero forcing at rest at the goal
            # keep the skill on the goal after the demonstration ends.
            dt_mean = tau / (n - 1)
            t_hold = tau + dt_mean * np.arange(1, int(math.ceil(12.0 * tau / (n_basis - 1) / dt_mean)) + 1)
            X = np.concatenate([X, kernels.forcing_features(phase(t_hold, tau, alpha_s))])
            F = np.concatenate([F, np.zeros((t_hold.shape[0], 6))])
        A = X.T @ X
        lam = regularization * float(np.trace(A)) / A.shape[0]
        weights = np.linalg.solve(A + lam * np.eye(A.shape[0]), X.T @ F)
        return cls(
            kernels=kernels,
            weights=weights,
            tau=tau,
            alpha_s=alpha_s,
            alpha_p=alpha_p,
            alpha_e=alpha_e,
            start_p=y[0, :3],
            start_q=quat.product(quat.from_rotation_vector(y[0, 3:]), goal_q),
            goal_p=y[-1, :3],
            goal_q=goal_q,
            start_y=y[0],
            regularization=regularization,
        )

    def forcing_term(self, s) -> np.ndarray:
        """f(s) (..., 6) in transformation-system units (m and rad, tau^2-scaled acceleration)."""
        return self.kernels.forcing_features(s) @ self.weights

    # ---- coordinates ----------------------------------------------------------------------

    def coordinates(self, p, q, goal_q=None, reference=None) -> np.ndarray:
        """y = [p, 2 log(q conj(q_g))] (6,) for one pose; of q and -q (which give rotation
        vectors 2 pi apart along the axis) the one nearest `reference` (default: the
        demonstration's start coordinates, when the goal is the demonstrated one)."""
        goal_q = self.goal_q if goal_q is None else np.asarray(goal_q, dtype=float)
        r = quat.product(q, quat.conjugate(goal_q))
        e1 = quat.rotation_vector(r, shortest=False)
        e2 = quat.rotation_vector(-r, shortest=False)
        if reference is None:
            same_goal = quat.angle_between(goal_q, self.goal_q) < 1e-9
            reference = self.start_y[3:] if same_goal else np.zeros(3)
        e = e1 if np.sum((e1 - reference) ** 2) <= np.sum((e2 - reference) ** 2) else e2
        return np.concatenate([np.asarray(p, dtype=float), e])

    @staticmethod
    def pose(y, goal_q):
        """(p, q) from DMP coordinates y (..., 6)."""
        y = np.asarray(y, dtype=float)
        return y[..., :3].copy(), quat.product(quat.from_rotation_vector(y[..., 3:]), goal_q)

    # ---- online ---------------------------------------------------------------------------

    def reset(self, *, p=None, q=None, goal_p=None, goal_q=None, tau: float | None = None) -> DmpState:
        """Restarts the online DMP at rest at pose (p, q) (default: the demonstrated start),
        with goal (goal_p, goal_q) (default: demonstrated) and duration tau (default: fitted)."""
        src = "CartesianDmp.reset"
        self._tau = self.check_tau(tau, src)
        self._goal_q = self.goal_q.copy() if goal_q is None else check_unit_quaternion(goal_q, "goal_q", src)
        gp = self.goal_p if goal_p is None else check_vector(goal_p, 3, "goal_p", src)
        self._g = np.concatenate([gp, np.zeros(3)])
        if p is None and q is None and goal_q is None:
            y0 = self.start_y.copy()
        else:
            p0 = self.start_p if p is None else check_vector(p, 3, "p", src)
            q0 = self.start_q if q is None else check_unit_quaternion(q, "q", src)
            y0 = self.coordinates(p0, q0, self._goal_q)
        self._t = 0.0
        self._y = y0
        self._v_minus = np.zeros(6)
        self._y.flags.writeable = False
        self._v_minus.flags.writeable = False
        self._h = 0.0
        return self.state

    @property
    def state(self) -> DmpState:
        s = float(phase(self._t, self._tau, self.alpha_s))
        return DmpState(
            t=self._t, s=s, u=float(phase_velocity(s, self.alpha_s)), y=self._y, yd=self._v_minus, goal_q=self._goal_q
        )

    def step(self, dt: float = 0.02, coupling=None) -> DmpState:
        """Advances the online DMP by dt with coupling C (3,) or (6,) held over the step
        (evaluated, like the forcing term, at the step's start phase). Returns the new state."""
        self.check_dt(dt, self._tau)
        c = self._coupling_vector(coupling)
        f = self.forcing_term(phase(self._t, self._tau, self.alpha_s))
        self._y, self._v_minus, _, _ = leapfrog(
            self._y, self._v_minus, self._h, f, c, self._g, self.alpha, self.ab, self._tau, dt
        )
        self._y.flags.writeable = False  # shared with the DmpState handed out, never mutated
        self._v_minus.flags.writeable = False
        self._h = 0.5 * dt
        self._t += dt
        return self.state

    # ---- offline --------------------------------------------------------------------------

    def rollout(
        self,
        dt: float = 0.02,
        coupling=None,
        *,
        duration: float | None = None,
        tau: float | None = None,
        start_p=None,
        start_q=None,
        goal_p=None,
        goal_q=None,
    ) -> Rollout:
        """The whole trajectory from rest: (t, p, q) at t = 0, dt, ..., duration (default tau).

        coupling: None, an array (n, 3) or (n, 6) (row k acts over [t_k, t_k + dt)), or a
        callable coupling(t, s, state: DmpState) -> (3,) or (6,) called once per step.
        """
        tr = self.rollout_trajectory(
            dt, coupling, duration=duration, tau=tau, start_p=start_p, start_q=start_q, goal_p=goal_p, goal_q=goal_q
        )
        return Rollout(tr.t, tr.p, tr.q)

    def rollout_trajectory(
        self,
        dt: float = 0.02,
        coupling=None,
        *,
        duration: float | None = None,
        tau: float | None = None,
        start_p=None,
        start_q=None,
        goal_p=None,
        goal_q=None,
    ) -> DmpTrajectory:
        """`rollout` with velocities, accelerations, twist, phase and the coupling used."""
        src = "CartesianDmp.rollout"
        tau_r = self.check_tau(tau, src)
        duration = tau_r if duration is None else float(duration)
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(src, f"must be > 0 (got {duration})", key="duration")
        self.check_dt(dt, tau_r)
        n = int(round(duration / dt)) + 1
        t = np.arange(n) * dt
        s = phase(t, tau_r, self.alpha_s)
        f = self.forcing_term(s)
        gq = self.goal_q.copy() if goal_q is None else check_unit_quaternion(goal_q, "goal_q", src)
        gp = self.goal_p if goal_p is None else check_vector(goal_p, 3, "goal_p", src)
        g = np.concatenate([gp, np.zeros(3)])
        if start_p is None and start_q is None and goal_q is None:
            y0 = self.start_y.copy()
        else:
            p0 = self.start_p if start_p is None else check_vector(start_p, 3, "start_p", src)
            q0 = self.start_q if start_q is None else check_unit_quaternion(start_q, "start_q", src)
            y0 = self.coordinates(p0, q0, gq)

        callable_coupling = callable(coupling)
        C = np.zeros((n, 6))
        if coupling is not None and not callable_coupling:
            c = np.asarray(coupling, dtype=float)
            if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 6):
                raise InputError(
                    src, f"must have shape ({n}, 3) or ({n}, 6) for {n} samples, got {c.shape}", key="coupling"
                )
            if not np.all(np.isfinite(c)):
                raise InputError(src, "contains NaN or inf", key="coupling")
            C[:, : c.shape[1]] = c

        Y = np.empty((n, 6))
        V = np.empty((n, 6))
        A = np.empty((n, 6))
        y, v_minus, h = y0, np.zeros(6), 0.0
        alpha, ab = self.alpha, self.ab
        for k in range(n):
            if callable_coupling:
                state = DmpState(t=float(t[k]), s=float(s[k]), u=float(self.alpha_s * s[k]), y=y, yd=v_minus, goal_q=gq)
                C[k] = self._coupling_vector(coupling(float(t[k]), float(s[k]), state))
            y_next, v_minus, V[k], A[k] = leapfrog(y, v_minus, h, f[k], C[k], g, alpha, ab, tau_r, dt)
            Y[k], y = y, y_next
            h = 0.5 * dt
        p, q = self.pose(Y, gq)
        twist, acc = _tcp_motion(Y, V, A)
        return DmpTrajectory(
            t=t,
            s=s,
            u=phase_velocity(s, self.alpha_s),
            y=Y,
            yd=V,
            ydd=A,
            p=p,
            q=q,
            twist=twist,
            acceleration=acc,
            coupling=C,
        )

    def target_coupling(
        self,
        t,
        p,
        q=None,
        *,
        smoothing: float | None = None,
        tau: float | None = None,
        goal_p=None,
        goal_q=None,
        source: str = "corrected demonstration",
    ) -> np.ndarray:
        """Target coupling term of a (corrected) demonstration under this nominal skill.

        C_k = tau^2 a_k - alpha (beta (g - y_k) - tau v_k) - f(s_k) with the nominal weights,
        goal and tau, on the demonstration's own phase s_k = s(t_k - t_0), and (v_k, a_k) the
        derivatives the integrator implies (scheme_derivatives; rest start). Returns (n, 3)
        for positions only, (n, 6) [position, orientation] with q. `smoothing`: half window (s)
        of a cubic Savitzky-Golay filter applied to the coordinates before differentiating
        (`smooth`; for noisy measured data; None/0 keeps the exact inverse of the rollout). The last row repeats the one before
        (the last sample's coupling has no effect within the samples).
        """
        t = check_times(t, source)
        n = t.shape[0]
        p = check_array(p, (3,), n, "p", source)
        tau_r = self.check_tau(tau, source)
        gp = self.goal_p if goal_p is None else check_vector(goal_p, 3, "goal_p", source)
        if q is None:
            y, g, alpha, ab = p, gp, self.alpha[:3], self.ab[:3]
            cols = slice(0, 3)
        else:
            qs = quat.make_continuous(check_quaternions(q, n, "q", source))
            gq = self.goal_q if goal_q is None else check_unit_quaternion(goal_q, "goal_q", source)
            e = _orientation_coordinates_sequence(qs, gq)
            y = np.concatenate([p, e], axis=1)
            g = np.concatenate([gp, np.zeros(3)])
            alpha, ab = self.alpha, self.ab
            cols = slice(0, 6)
        y = smooth(t, y, smoothing or 0.0)
        v, a = scheme_derivatives(t, y, 0.0)
        s = phase(t - t[0], tau_r, self.alpha_s)
        f = self.forcing_term(s)[:, cols]
        C = tau_r * tau_r * a - ab * (g - y) + alpha * tau_r * v - f
        C[-1] = C[-2]
        return C

    # ---- persistence ----------------------------------------------------------------------

    def to_arrays(self) -> dict:
        return dict(
            weights=self.weights,
            centres=self.kernels.centres,
            widths=self.kernels.widths,
            tau=np.float64(self.tau),
            alpha_s=np.float64(self.alpha_s),
            alpha_p=np.float64(self.alpha_p),
            alpha_e=np.float64(self.alpha_e),
            regularization=np.float64(self.regularization),
            start_p=self.start_p,
            start_q=self.start_q,
            goal_p=self.goal_p,
            goal_q=self.goal_q,
            start_y=self.start_y,
        )

    @classmethod
    def from_arrays(cls, arrays, source="skill") -> "CartesianDmp":
        def get(key, shape=None):
            if key not in arrays:
                raise InputError(source, f"missing array '{key}'")
            x = np.asarray(arrays[key], dtype=float)
            if shape is not None and x.shape != shape:
                raise InputError(source, f"array '{key}' has shape {x.shape}, expected {shape}")
            if not np.all(np.isfinite(x)):
                raise InputError(source, f"array '{key}' contains NaN or inf")
            return x

        centres = get("centres")
        if centres.ndim != 1 or centres.shape[0] < 2:
            raise InputError(source, f"array 'centres' has shape {centres.shape}, expected (M,) with M >= 2")
        M = centres.shape[0]
        kernels = PhaseKernels(centres=centres, widths=get("widths", (M,)))
        scalars = {k: float(get(k, ())) for k in ("tau", "alpha_s", "alpha_p", "alpha_e", "regularization")}
        for k in ("tau", "alpha_s", "alpha_p", "alpha_e"):
            if scalars[k] <= 0:
                raise InputError(source, f"'{k}' must be > 0 (got {scalars[k]})")
        for k in ("start_q", "goal_q"):
            if abs(np.linalg.norm(get(k, (4,))) - 1.0) > 1e-6:
                raise InputError(source, f"'{k}' is not a unit quaternion")
        return cls(
            kernels=kernels,
            weights=get("weights", (M, 6)),
            start_p=get("start_p", (3,)),
            start_q=get("start_q", (4,)),
            goal_p=get("goal_p", (3,)),
            goal_q=get("goal_q", (4,)),
            start_y=get("start_y", (6,)),
            **scalars,
        )

    def save(self, path: str | os.PathLike) -> None:
        """Writes the skill as a versioned .npz (atomically)."""
        write_npz(path, dict(format=np.array(FORMAT), version=np.array(VERSION), **self.to_arrays()))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "CartesianDmp":
        """Reads a file written by save(); InputError naming the file and the problem otherwise."""
        arrays = read_npz(path, FORMAT, VERSION)
        return cls.from_arrays(arrays, source=str(path))

    # ---- helpers --------------------------------------------------------------------------

    def check_tau(self, tau, source) -> float:
        if tau is None:
            return self.tau
        tau = float(tau)
        if not (math.isfinite(tau) and tau > 0):
            raise InputError(source, f"must be > 0 (got {tau})", key="tau")
        return tau

    def check_dt(self, dt, tau):
        if (dt, tau) == getattr(self, "_dt_checked", None):
            return
        if not (math.isfinite(dt) and dt > 0):
            raise InputError("CartesianDmp", f"must be > 0 (got {dt})", key="dt")
        # Accuracy (and stability, which needs < 2) of the central-difference scheme.
        omega_dt = dt * math.sqrt(float(np.max(self.ab))) / tau
        if omega_dt > 0.5:
            raise InputError(
                "CartesianDmp",
                f"dt = {dt} s is too large for tau = {tau} s "
                f"(need dt * sqrt(alpha beta) / tau <= 0.5, got {omega_dt:.3g})",
                key="dt",
            )
        self._dt_checked = (dt, tau)

    @staticmethod
    def _coupling_vector(c) -> np.ndarray:
        out = np.zeros(6)
        if c is None:
            return out
        c = np.asarray(c, dtype=float).reshape(-1)
        if c.shape[0] not in (3, 6):
            raise InputError("CartesianDmp", f"must have 3 or 6 entries, got {c.shape[0]}", key="coupling")
        out[: c.shape[0]] = c
        return out


def _orientation_coordinates_sequence(q: np.ndarray, goal_q: np.ndarray) -> np.ndarray:
    """e_k = 2 log(q_k conj(q_g)) (n, 3) for a sign-continuous q, continuous along the sequence
    (beyond pi if the path goes there) and anchored at the end sample's shortest branch."""
    r = quat.product(q, quat.conjugate(goal_q))
    if r[-1, 0] < 0.0:
        r = -r
    return quat.rotation_vector(r, shortest=False)


def _tcp_motion(y, yd, ydd):
    """Twist [w; v] and acceleration [alpha; a] (..., 6) in base from DMP coordinates."""
    e, ed, edd = y[..., 3:], yd[..., 3:], ydd[..., 3:]
    w = quat.angular_velocity(e, ed)
    wd = quat.angular_acceleration(e, ed, edd)
    return (np.concatenate([w, yd[..., :3]], axis=-1), np.concatenate([wd, ydd[..., :3]], axis=-1))


def tcp_motion(y, yd, ydd):
    """Public alias of the map from DMP coordinates to the tcp twist and acceleration."""
    return _tcp_motion(np.asarray(y, float), np.asarray(yd, float), np.asarray(ydd, float))


def read_npz(path, fmt: str, version: int) -> dict:
    """Loads a versioned npz (no pickles) as a dict; InputError naming file and problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as err:
        raise InputError(
            path, f"not a readable .npz file ({type(err).__name__}: {' '.join(str(err).split())})"
        ) from None
    if "format" not in arrays or str(arrays["format"]) != fmt:
        got = str(arrays["format"]) if "format" in arrays else "none"
        raise InputError(path, f"format is '{got}', expected '{fmt}'")
    if "version" not in arrays:
        raise InputError(path, "no format version")
    v = int(arrays["version"])
    if v != version:
        raise InputError(path, f"format version {v} is not supported (this code reads version {version})")
    return arrays
