"""The simulated demonstrator: a force-tracking polishing pass that stands in for the human
demonstration of the paper (its Fig. 5: strokes across the workpiece, orientation constant).

Control: the CartesianImpedanceController with its stiffness along the plate normal set to
zero (damping kept) holds the path in the tangent plane and the orientation; along the normal
a force PI (NormalForcePI, direct force control) presses with the desired force F_d(t), which
fluctuates within 20-25 N. Direct force control makes the pressing independent of where the
plate actually is, so the same demonstrator run in a perturbed scenario (plate raised,
tilted, softer felt) yields the corrected trajectory the dataset pipeline needs.

Timeline: the arm starts (tcp_ik) at the path's start point with the wheel
`initial_depth` into the plate, presses for `settle_time` s at rest, then the recorded pass
of `duration` s runs. The record's t = 0 is the start of the pass, so the skill's first
sample is already in contact at the desired force.

The record (`Demonstration`): t (n,) s at the sensor rate (50 Hz), p (n, 3) m tcp position in
base, q (n, 4) [w, x, y, z] tcp orientation in base, wrench (n, 6) [fx, fy, fz, tx, ty, tz]
the F/T sensor's F_Tc_B, F_desired (n,) N the demonstrator's desired normal force, n_B (3,)
the normal it pressed along; plus `metrics` (force tracking of F_desired) and `path_start`,
`path_end` (plate-frame xy, m).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from drake_polish.data.datasets import RATE_TOLERANCE, SAMPLE_RATE_HZ, DemonstrationRecord, save_demonstration
from drake_polish.dmp import CartesianDmp, ExpectedForce, fit_parameters, phase, save_skill
from drake_polish.dmp import quaternion as quat
from drake_polish.dmp.scheme import smooth
from drake_polish.errors import InputError
from drake_polish.fileio import write_json
from drake_polish.scenario import DemonstratorConfig, Scenario, save_scenario, scenario_to_yaml
from drake_polish.sim.metrics import force_metrics, normal_force, timing_metrics
from drake_polish.sim.physics import (
    add_ft_sensor,
    add_impedance_controller,
    add_polishing_physics,
    advance_with_progress,
    nominal_normal,
    sampled_log_rows,
    surface_normals,
    tcp_poses,
)
from drake_polish.sim.station import tcp_ik
from drake_polish.sim.surface import tool_rotations
from drake_polish.sim.systems.force_control import NormalForcePI
from drake_polish.sim.systems.impedance import CartesianImpedanceController
from drake_polish.sim.systems.path_source import PathSource


# -- the path and the desired force (pure numpy) -------------------------------------------
class PolishingPath:
    """The Fig. 5 pass in the plate frame S: advancing from `start` to `end` (xy in S) while
    stroking across that line, n_strokes half-cycles of amplitude `stroke_amplitude`, at the
    depth -`initial_depth` below the surface (the demonstrator has no stiffness along the
    normal, so this depth only sets the starting pose). Rest to rest: a time warp tau(t) with
    (1 - cos) velocity ramps over `ramp_time` at both ends gives zero velocity and acceleration
    at t = 0 and t = duration.
    """

    def __init__(self, config: DemonstratorConfig, X_BS, start=None, end=None):
        self.config = config
        self.T = float(config.duration)
        self.Tr = float(config.ramp_time)
        self.start = np.asarray(config.start if start is None else start, float)
        self.end = np.asarray(config.end if end is None else end, float)
        d = self.end - self.start
        L = float(np.hypot(d[0], d[1]))
        # Strokes run across the start->end line (across plate y if start == end).
        self.perp = np.array([-d[1], d[0]]) / L if L > 1e-9 else np.array([0.0, 1.0])
        self.R_BS = np.asarray(X_BS.rotation().matrix(), float)
        self.p_BS = np.asarray(X_BS.translation(), float)
        self.n_B = self.R_BS[:, 2].copy()
        self._area = self.T - self.Tr  # integral of the unit velocity profile

    def _warp(self, t):
        """tau, dtau/dt, d2tau/dt2 for t (n,) clipped to [0, T]."""
        t = np.clip(np.asarray(t, float), 0.0, self.T)
        T, Tr, A = self.T, self.Tr, self._area
        tau = np.empty_like(t)
        dtau = np.ones_like(t)
        ddtau = np.zeros_like(t)
        if Tr > 0:
            a = t < Tr
            b = t > T - Tr
            w = np.pi / Tr
            tau[a] = 0.5 * t[a] - np.sin(w * t[a]) / (2 * w)
            dtau[a] = 0.5 * (1 - np.cos(w * t[a]))
            ddtau[a] = 0.5 * w * np.sin(w * t[a])
            r = T - t[b]
            tau[b] = A - (0.5 * r - np.sin(w * r) / (2 * w))
            dtau[b] = 0.5 * (1 - np.cos(w * r))
            ddtau[b] = -0.5 * w * np.sin(w * r)
            m = ~(a | b)
        else:
            m = np.ones_like(t, bool)
        tau[m] = 0.5 * Tr + (t[m] - Tr)
        return tau / A, dtau / A, ddtau / A

    def positions_S(self, t):
        """xy (n, 2), dxy, ddxy in the plate frame."""
        tau, dtau, ddtau = self._warp(t)
        k = np.pi * self.config.n_strokes
        a = self.config.stroke_amplitude
        d = self.end - self.start
        s, c = np.sin(k * tau), np.cos(k * tau)
        xy = self.start + np.outer(tau, d) + np.outer(a * s, self.perp)
        dxy = np.outer(dtau, d) + np.outer(a * k * c * dtau, self.perp)
        ddxy = np.outer(ddtau, d) + np.outer(a * (k * c * ddtau - k * k * s * dtau**2), self.perp)
        return xy, dxy, ddxy

    def sample(self, t):
        """p (n, 3), v (n, 3), a (n, 3) of the tcp in base at the pass times t (n,)."""
        t = np.atleast_1d(np.asarray(t, float))
        xy, dxy, ddxy = self.positions_S(t)
        z = np.full(t.shape, -float(self.config.initial_depth))
        p_S = np.column_stack([xy, z])
        v_S = np.column_stack([dxy, np.zeros_like(z)])
        a_S = np.column_stack([ddxy, np.zeros_like(z)])
        return p_S @ self.R_BS.T + self.p_BS, v_S @ self.R_BS.T, a_S @ self.R_BS.T


class SurfacePath(PolishingPath):
    """The Fig. 5 pass mapped onto a curved workpiece's top surface (surface.TopSurface, in
    S): the stroke pattern's xy projected along S's z onto the surface, `initial_depth` below
    it along the local normal, the tool pressing along that normal (surface.tool_rotations).

    Sampled once on a `grid` s grid over the pass (the controller's 500 Hz: its queries fall
    on the grid), the positions and normals smoothed by a cubic Savitzky-Golay filter over
    +-`smoothing` s: the mesh's interpolated normals are continuous but kink at every
    triangle edge (2-3 mm apart, ~20-60 ms at the stroke speed), and the orientation's second
    derivative, the controller's acceleration feed-forward, would carry those kinks as spikes.
    Velocities and accelerations are the grid's central differences (angular velocity in
    base from consecutive orientations), linearly interpolated between grid points.
    """

    def __init__(self, config, X_BS, surface, start=None, end=None, grid: float = 0.002, smoothing: float = 0.05):
        super().__init__(config, X_BS, start=start, end=end)
        self._dt = float(grid)
        t = np.arange(int(np.ceil(self.T / self._dt)) + 1) * self._dt
        xy = self.positions_S(t)[0]
        proj = surface.project(xy)
        if not proj.inside.all():
            k = int(np.flatnonzero(~proj.inside)[0])
            raise InputError(
                "scenario",
                f"the pass leaves the workpiece's top surface at S xy {np.round(xy[k], 4).tolist()} m "
                "(demonstrator.start / end / stroke_amplitude against the mesh)",
                key="workpiece.mesh",
            )
        n = smooth(t, proj.n, smoothing)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        p_S = smooth(t, proj.p, smoothing) - float(config.initial_depth) * n
        self.n_S = n
        self.p_grid = p_S @ self.R_BS.T + self.p_BS
        self.v_grid = np.gradient(self.p_grid, self._dt, axis=0)
        self.a_grid = np.gradient(self.v_grid, self._dt, axis=0)
        self.R_grid = np.einsum("ij,kjl->kil", self.R_BS, tool_rotations(n))
        q = quat.make_continuous(np.array([RotationMatrix(R).ToQuaternion().wxyz() for R in self.R_grid]))
        w = np.zeros((len(t), 3))  # base frame: R_{k+1} = Exp(2 dt w_k) R_{k-1}
        w[1:-1] = quat.rotation_vector(quat.product(q[2:], quat.conjugate(q[:-2]))) / (2.0 * self._dt)
        self.w_grid = w
        self.alpha_grid = np.gradient(w, self._dt, axis=0)
        self.n_B_start = self.R_BS @ n[0]

    def _interpolate(self, t, *grids):
        u = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.T) / self._dt
        i = np.minimum(np.floor(u).astype(int), len(self.p_grid) - 2)
        f = (u - i)[:, None]
        return [g[i] * (1.0 - f) + g[i + 1] * f for g in grids]

    def sample(self, t):
        """p (n, 3), v (n, 3), a (n, 3) of the tcp in base at the pass times t (n,)."""
        return tuple(self._interpolate(t, self.p_grid, self.v_grid, self.a_grid))

    def rotations(self, t):
        """R_BT (n, 3, 3), its angular velocity w and acceleration alpha (n, 3) in base."""
        u = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.T) / self._dt
        k = np.minimum(np.round(u).astype(int), len(self.R_grid) - 1)
        w, alpha = self._interpolate(t, self.w_grid, self.alpha_grid)
        return self.R_grid[k], w, alpha


def desired_force_profile(config: DemonstratorConfig):
    """F_d(t) = mean + sum_i a_i sin(2 pi f_i t + phi_i), a callable of the pass time (s)."""
    mean = float(config.force_mean)
    terms = [
        (float(a), 2 * np.pi * float(f), float(ph))
        for a, f, ph in zip(config.force_amplitudes, config.force_frequencies, config.force_phases)
    ]

    def F_d(t):
        t = np.asarray(t, float)
        out = np.full(t.shape, mean)
        for a, w, ph in terms:
            out = out + a * np.sin(w * t + ph)
        return out if out.ndim else float(out)

    return F_d


# -- the demonstrator as Drake systems -----------------------------------------------------


@dataclass
class Demonstration:
    """A recorded pass: arrays at the sensor rate (see the module docstring)."""

    t: np.ndarray  # (n,) s, 0 at the start of the pass
    p: np.ndarray  # (n, 3) m
    q: np.ndarray  # (n, 4) [w, x, y, z]
    wrench: np.ndarray  # (n, 6) [fx, fy, fz, tx, ty, tz]
    F_desired: np.ndarray  # (n,) N
    n_B: np.ndarray  # (3,), or (n, 3) on a curved part (the local normal under the tcp)
    joint_positions: np.ndarray  # (n, 6) rad
    path_start: list = field(default_factory=list)  # plate-frame xy, m
    path_end: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)

    @property
    def F_n(self) -> np.ndarray:
        return normal_force(self.wrench, self.n_B)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("t", "p", "q", "wrench", "F_desired", "n_B", "joint_positions")}


@dataclass
class DemonstratorHandles:
    physics: object
    path: PolishingPath
    path_source: PathSource
    force_pi: NormalForcePI
    controller: CartesianImpedanceController
    force_sensor_fast: object
    loggers: dict
    X_BT_start: RigidTransform
    q_start: np.ndarray
    t_start: float


def build_demonstrator_diagram(scenario: Scenario, start=None, end=None, duration=None):
    """The demonstrator's closed loop; returns (diagram, DemonstratorHandles).

    start, end: the path's plate-frame xy (m) instead of the scenario's; duration: the pass
    length instead of demonstrator.duration.
    """
    d = scenario.demonstrator
    if duration is not None and float(duration) != d.duration:
        # A shorter (longer) pass keeps the stroke speed: fewer (more) strokes.
        scale = float(duration) / d.duration
        d = dataclasses.replace(
            d,
            duration=float(duration),
            n_strokes=max(1, int(round(d.n_strokes * scale))),
            ramp_time=min(d.ramp_time, 0.25 * float(duration)),
        )
    builder = DiagramBuilder()
    physics = add_polishing_physics(builder, scenario)
    st = physics.station
    plant = st.plant
    # The path lies in the nominal plate frame: the demonstrator strokes where the plate is
    # expected to be and presses along the nominal normal until it meets the actual one.
    X_BS_nom = st.X_BS_nominal
    t_start = float(d.settle_time)
    F_d = desired_force_profile(d)
    curved = st.surface is not None
    if curved:  # the pass on the nominal surface, the tool along its normal
        path = SurfacePath(d, X_BS_nom, st.surface, start=start, end=end)
        n_B = path.n_B_start
        R_BT = RotationMatrix(path.R_grid[0])
    else:
        path = PolishingPath(d, X_BS_nom, start=start, end=end)
        n_B = nominal_normal(st)
        R_BT = (X_BS_nom @ RigidTransform(RotationMatrix.MakeXRotation(np.pi), np.zeros(3))).rotation()

    source = builder.AddSystem(PathSource(path, R_BT, t_start=t_start))
    source.set_name("path")
    force_pi = builder.AddSystem(
        NormalForcePI(
            n_B,
            (lambda t, n: F_d(t)) if curved else F_d,
            d.force_kp,
            d.force_ki,
            d.force_rate_hz,
            t_start=t_start,
            follow_tool_axis=curved,
        )
    )
    force_pi.set_name("force_pi")
    if curved:
        builder.Connect(source.GetOutputPort("X_BT_desired"), force_pi.GetInputPort("X_BT_desired"))
    fast = add_ft_sensor(builder, st, scenario, name="ft_sensor_fast", period=0.0)
    builder.Connect(fast.GetOutputPort("F_Tc_B"), force_pi.GetInputPort("F_Tc_B"))

    ctrl, _ = add_impedance_controller(
        builder, scenario, physics, source, force_pi.GetOutputPort("F_Tc_B_feedforward"), force_pi=True
    )

    period = 1.0 / scenario.sensor.rate_hz
    loggers = {
        "wrench": LogVectorOutput(physics.ft_sensor.GetOutputPort("F_Tc_B"), builder, period),
        "state": LogVectorOutput(plant.get_state_output_port(st.arm), builder, period),
        "F_desired": LogVectorOutput(force_pi.GetOutputPort("F_desired"), builder, period),
    }
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    diagram = builder.Build()
    diagram.set_name("polishing_demonstrator")

    # Start: the path's first point, `initial_depth` into the ACTUAL workpiece along n_B.
    p0 = path.sample(0.0)[0][0]
    if curved:
        p0 = p0 + float(d.initial_depth) * n_B  # on the nominal surface
    X0 = RigidTransform(R_BT, p0 + _depth_along(st, p0, n_B, d.initial_depth) * n_B)
    try:
        q0 = tcp_ik(st, X0, st.q_home)
    except RuntimeError as err:
        raise InputError("scenario", f"the pass's start is out of the arm's reach (station.robot): {err}") from None
    ctrl.set_q_posture(q0)
    return diagram, DemonstratorHandles(
        physics=physics,
        path=path,
        path_source=source,
        force_pi=force_pi,
        controller=ctrl,
        force_sensor_fast=fast,
        loggers=loggers,
        X_BT_start=X0,
        q_start=q0,
        t_start=t_start,
    )


def _depth_along(station, p0, n_B, depth: float) -> float:
    """lam such that p0 + lam n_B lies `depth` below the ACTUAL workpiece's surface: on the
    plate (a plane through X_BS with normal n_a) in closed form; on a mesh by Newton steps on
    its top surface, the depth along its local normal n_a (the height gap along S's z times
    n_a's z: exact on the tangent plane)."""
    X_BS = station.X_BS
    if station.surface is None:
        n_a = X_BS.rotation().col(2)
        return (-depth - n_a @ (p0 - X_BS.translation())) / (n_a @ n_B)
    R = X_BS.rotation().matrix()
    lam = 0.0
    for _ in range(20):
        p_S = R.T @ (p0 + lam * n_B - X_BS.translation())
        proj = station.surface.project(p_S[:2])
        if not proj.inside[0]:
            raise InputError("scenario", "the pass's start is off the perturbed workpiece", key="perturbation")
        error = (p_S[2] - proj.p[0, 2]) * proj.n[0, 2] + depth  # > 0: not deep enough
        step = error / float((R @ proj.n[0]) @ n_B)
        lam -= step
        if abs(step) < 1e-12:
            break
    return lam


def run_demonstration(
    scenario: Scenario, start=None, end=None, duration=None, progress: bool | None = None
) -> Demonstration:
    """Runs the demonstrator in `scenario` (nominal or perturbed) and returns the record.

    start, end: plate-frame xy (m) of the path's ends (default: demonstrator.start/end);
    duration: the pass length in s (default demonstrator.duration). The record covers the
    pass only (t from 0 to duration at the sensor rate), after `settle_time` s of pressing at
    the start point.
    """
    diagram, h = build_demonstrator_diagram(scenario, start, end, duration)
    st = h.physics.station
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    st.plant.SetPositions(st.plant.GetMyMutableContextFromRoot(ctx), st.arm, h.q_start)
    sim.Initialize()
    T = h.path.T
    period = 1.0 / scenario.sensor.rate_hz
    wall, cpu = advance_with_progress(sim, h.t_start + T + 0.5 * period, progress, label="demonstration")

    logs = {k: v.FindLog(ctx) for k, v in h.loggers.items()}
    times = logs["wrench"].sample_times()
    n = sampled_log_rows(times, h.t_start + T)
    times, wrench = times[:n], logs["wrench"].data().T[:n]
    keep = times >= h.t_start - 0.25 * period
    t = times[keep] - h.t_start
    t = np.round(t / period) * period  # the 50 Hz grid exactly
    x = logs["state"].data().T[:n][keep]
    nq = st.plant.num_positions(st.arm)
    joint_positions = x[:, :nq]
    p, q = tcp_poses(st, joint_positions)
    wrench = wrench[keep]
    F_des = logs["F_desired"].data()[0][:n][keep]
    n_B = surface_normals(st, p)
    m = force_metrics(t, normal_force(wrench, n_B), F_des)
    m.update(timing_metrics(h.t_start + T, wall, cpu))
    return Demonstration(
        t=t,
        p=p,
        q=q,
        wrench=wrench,
        F_desired=F_des,
        n_B=n_B,
        joint_positions=joint_positions,
        path_start=[float(v) for v in h.path.start],
        path_end=[float(v) for v in h.path.end],
        metrics=m,
    )


# -- from a demonstration to a skill -------------------------------------------------------
def fit_skill(demo: Demonstration, scenario: Scenario):
    """The nominal skill of a demonstration: CartesianDmp (scenario.skill's settings) and its
    expected force F_expected(s) from the recorded wrench."""
    dmp = CartesianDmp.fit(demo.t, demo.p, demo.q, **fit_parameters(scenario.skill))
    expected = ExpectedForce.for_skill(dmp, demo.t, demo.wrench)
    return dmp, expected


def to_record(demo: Demonstration, scenario: Scenario, seed: int | None = None, **extra):
    """The demonstration as a datasets.DemonstrationRecord (the dataset engineer's format)."""
    meta = dict(
        path_start=demo.path_start, path_end=demo.path_end, demonstrator_force_rmse_n=demo.metrics.get("force_rmse_n")
    )
    meta.update(extra)
    return DemonstrationRecord(
        t=demo.t,
        p=demo.p,
        q=demo.q,
        wrench=demo.wrench,
        seed=scenario.random_seed if seed is None else seed,
        perturbation=dataclasses.asdict(scenario.perturbation),
        scenario=scenario_to_yaml(scenario),
        source="simulation",
        extra=meta,
    )


DEMONSTRATION_FILE = "demonstration.npz"


def check_sample_rate(scenario: Scenario, source="scenario") -> None:
    """The demonstration is saved in the dataset format, sampled at datasets.SAMPLE_RATE_HZ:
    another sensor.rate_hz is an InputError naming `source` (where the scenario came from),
    before the simulation (after it, scenario.yaml would already be written)."""
    rate = float(scenario.sensor.rate_hz)
    if abs(rate - SAMPLE_RATE_HZ) > RATE_TOLERANCE * SAMPLE_RATE_HZ:
        raise InputError(
            source,
            f"must be {SAMPLE_RATE_HZ:g} Hz, the rate demonstrations and datasets are recorded at (got {rate:g})",
            key="sensor.rate_hz",
        )


def demonstrate_skill(
    scenario: Scenario,
    out_dir,
    duration: float | None = None,
    progress: bool | None = None,
    source="scenario",
) -> dict:
    """Records the demonstration in `scenario`, fits the skill (DMP + F_expected) and writes
    OUT/skill.npz + skill.json (dmp.save_skill), OUT/demonstration.npz + .json
    (datasets.save_demonstration) and OUT/scenario.yaml. Returns a summary dict (the
    demonstrator's force tracking and the fit's reproduction error). The scenario is checked
    first (check_sample_rate; `source` names it in the error)."""
    check_sample_rate(scenario, source)
    out = Path(out_dir)
    demo = run_demonstration(scenario, duration=duration, progress=progress)
    dmp, expected = fit_skill(demo, scenario)
    _, p_fit, q_fit = dmp.rollout(dt=float(np.median(np.diff(demo.t))), duration=float(demo.t[-1] - demo.t[0]))
    n = min(len(p_fit), len(demo.t))
    fit = {
        "position_rms_mm": float(1e3 * np.sqrt(np.mean(np.sum((p_fit[:n] - demo.p[:n]) ** 2, axis=1)))),
        "orientation_rms_deg": float(np.degrees(np.sqrt(np.mean(quat.angle_between(q_fit[:n], demo.q[:n]) ** 2)))),
        "expected_force_rms_n": float(np.sqrt(np.mean((expected(dmp_phase(dmp, demo.t)) - demo.wrench) ** 2))),
    }
    summary = {
        "demonstrator": demo.metrics,
        "fit": fit,
        "samples": int(demo.t.size),
        "duration_s": float(demo.t[-1] - demo.t[0]),
    }
    out.mkdir(parents=True, exist_ok=True)
    save_scenario(scenario, out / "scenario.yaml")
    save_demonstration(out / DEMONSTRATION_FILE, to_record(demo, scenario))
    save_skill(
        out,
        dmp,
        expected,
        meta={"scenario": scenario_to_yaml(scenario), "demonstration": DEMONSTRATION_FILE, "summary": summary},
    )
    write_json(out / "demonstration_summary.json", summary)
    return summary


def dmp_phase(dmp, t) -> np.ndarray:
    t = np.asarray(t, float)
    return phase(t - t[0], dmp.tau, dmp.alpha_s)
