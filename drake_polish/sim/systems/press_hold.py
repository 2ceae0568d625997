"""PressHold: the press's hold of the tcp at a depth or a normal force (drake_polish.sim.press
builds its rig). The arm holds the tcp over the plate centre with the plant's implicit joint
PD (SAP) plus gravity feed-forward; this system's slow integral loop on the tcp pose moves the
joint targets until the *measured* tcp pose (so the depth, from the kinematics) or, along the
normal, the measured normal force reaches the target, so joint compliance biases neither
depth nor tilt.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from drake_polish.sim.station import Station, tcp_ik
from drake_polish.sim.systems.leaf import LeafSystem

# Integral gains of the outer loop (time constant ~20 ms with the felt's ~26 N/mm).
DEPTH_GAIN = 50.0  # 1/s
FORCE_GAIN = 2e-3  # m/(N s)
CALIBRATED_DEPTH = 0.00125  # m: 22 N with the calibrated felt (models/tool/README.md)


class PressHold(LeafSystem):
    """The press's hold: joint targets q_d = q0 + J0^-1 xi, with xi a small tcp twist offset
    [w; v] (base) integrated until the measured tcp pose equals the target (depth mode) or
    until, along the plate normal, the measured normal force equals the target (force mode),
    the other five directions still holding the pose. q0 and the tcp Jacobian J0 are taken
    at the target pose (force mode: at the calibrated depth); offsets are ~0.1 mm, so the
    linearisation error is negligible and the integral removes it anyway.

    .. pydrake_system::

        name: PressHold
        input_ports:
        - plant_state
        - F_Tc_B
        output_ports:
        - desired_state

    plant_state: the plant's [q; v]; F_Tc_B: the F/T wrench [f; tau] (N, N m) in base;
    desired_state: the arm's [q_d (6); v_d = 0 (6)] for the plant's PD actuators.
    """

    def __init__(self, station: Station, period: float, depth: float | None, force: float | None):
        super().__init__()
        self._station = station
        self._depth, self._force = depth, force
        plant = station.plant
        self._context = plant.CreateDefaultContext()
        self._d0 = CALIBRATED_DEPTH if depth is None else depth
        self._X_BT_target = station.X_BT_home(-self._d0)
        self._q0 = tcp_ik(station, self._X_BT_target, station.q_home)
        plant.SetPositions(self._context, station.arm, self._q0)
        self._arm_v = plant.GetVelocitiesFromArray(station.arm, np.arange(plant.num_velocities(), dtype=float)).astype(
            int
        )
        self._J0 = self._tcp_jacobian()
        self._n = station.n_B
        self._state_port = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        self._wrench_port = self.DeclareVectorInputPort("F_Tc_B", 6)
        self._xi = self.DeclareDiscreteState(6)
        self._period = period
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_offset)
        self.DeclareVectorOutputPort(
            "desired_state", 12, self._calc_desired_state, prerequisites_of_calc={self.xd_ticket()}
        )

    def _tcp_jacobian(self) -> np.ndarray:
        st = self._station
        return st.plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, st.tcp_frame, np.zeros(3), st.base_frame, st.base_frame
        )[:, self._arm_v]

    @property
    def q_start(self) -> np.ndarray:
        return self._q0

    def q_command(self, xi) -> np.ndarray:
        return self._q0 + np.linalg.solve(self._J0, xi)

    def gravity_feedforward(self) -> np.ndarray:
        plant = self._station.plant
        plant.SetPositions(self._context, self._station.arm, self._q0)
        tau_g = plant.CalcGravityGeneralizedForces(self._context)
        return -plant.GetVelocitiesFromArray(self._station.arm, tau_g)

    def _pose_error(self, context) -> np.ndarray:
        """[e_w; e_p] (base): the rotation vector and translation from the measured tcp pose
        to the target."""
        st = self._station
        st.plant.SetPositionsAndVelocities(self._context, self._state_port.Eval(context))
        X = st.plant.CalcRelativeTransform(self._context, st.base_frame, st.tcp_frame)
        aa = (self._X_BT_target.rotation() @ X.rotation().inverse()).ToAngleAxis()
        return np.concatenate([aa.axis() * aa.angle(), self._X_BT_target.translation() - X.translation()])

    def _update_offset(self, context, discrete_state):
        xi = context.get_discrete_state(self._xi).value().copy()
        rate = DEPTH_GAIN * self._pose_error(context)
        if self._force is not None:
            # Along the normal, press deeper (-n) while the force is short of the target.
            Fn = float(self._n @ self._wrench_port.Eval(context)[:3])
            rate[3:] -= self._n * (self._n @ rate[3:])
            rate[3:] -= self._n * FORCE_GAIN * (self._force - Fn)
        discrete_state.set_value(self._xi, xi + self._period * rate)

    def _calc_desired_state(self, context, output):
        xi = context.get_discrete_state(self._xi).value()
        output.SetFromVector(np.concatenate([self.q_command(xi), np.zeros(6)]))
