"""The wrist F/T sensor: the external wrench on the tool from the F/T weld's reaction force."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import LeafSystem

from drake_polish.scenario import SensorConfig
from drake_polish.wrench import (
    reexpress_wrench,
    shift_wrench,
    spatial_force_to_wrench,
    wrench_of_force_at_point,
)


def external_wrench_at_tcp(F_CJc_Jc: SpatialForce, X_WJc, R_WB, p_WTc, tool_masses, p_WCm, g_W) -> np.ndarray:
    """The environment's wrench on the tool at the tcp, in base: [f; tau] (6,).

    F_CJc_Jc: the weld's reaction, the spatial force the parent (flange) exerts on the sensor
    body at the joint's child frame Jc, expressed in Jc (Drake's reaction_forces entry; note
    the frame: Jc, not W).
    The tool (sensor body and everything on it) is in equilibrium with that force, its
    weight and the external wrench, so  F_ext = -F_CJc - sum_b m_b g  (about Jc), then shifted
    to the tcp and re-expressed in base. Tool inertial forces when the arm accelerates stay in
    the measurement, as on the real sensor.

    X_WJc: pose of the joint's child frame; p_WTc: (3,) the tcp in W; R_WB: (3, 3) base orientation;
    tool_masses: (n,); p_WCm: (n, 3) tool body centres of mass in W; g_W: (3,).
    """
    p_WJc = X_WJc.translation()
    w_Jc_W = -reexpress_wrench(X_WJc.rotation().matrix(), spatial_force_to_wrench(F_CJc_Jc))
    for m, p_WCm_b in zip(tool_masses, p_WCm):
        w_Jc_W -= wrench_of_force_at_point(m * g_W, p_WCm_b - p_WJc)
    return reexpress_wrench(np.asarray(R_WB).T, shift_wrench(w_Jc_W, p_WTc - p_WJc))


class FtSensor(LeafSystem):
    """The tared, tool-gravity-compensated wrist F/T sensor, read at the tcp in base.

    .. pydrake_system::

        name: FtSensor
        input_ports:
        - reaction_forces
        - body_poses
        output_ports:
        - F_Tc_B
        - fault_count
        - sample_valid

    Inputs (connect to the station's plant):
      reaction_forces: plant.get_reaction_forces_output_port() (list of SpatialForce by
        JointIndex, each F_CJc_Jc: on the child, at and expressed in the joint's child frame);
        the F/T weld's entry is used. A discrete plant's port is sampled: it is
        zero before the first plant step.
      body_poses: plant.get_body_poses_output_port() (list of RigidTransform by BodyIndex).
    Outputs:
      F_Tc_B (6): the external wrench applied TO the tool by the environment, about the tcp,
        expressed in base, [fx, fy, fz, tx, ty, tz] in N and N m, plus the configured bias
        and seeded Gaussian noise. Pressing down on a flat plate gives fz > 0.
        Sampled every `period` seconds (first sample at t = period, zero before); a dropped
        sample holds the previous value.
      fault_count (1): the number of dropped samples so far.
      sample_valid (1): 1.0 if the current output is a fresh sample, 0.0 if held (dropped)
        or before the first sample.

    "Tared" means that with no contact and the arm at rest the output is zero (up to noise
    and bias): the tool's weight is removed using the model's masses and centres of mass, as
    a UR controller does with its payload setting.

    period: sample period in s; None for 1 / config.rate_hz; 0.0 for a direct-feedthrough,
    noiseless variant (evaluated whenever read, i.e. at the plant's step rate) for a fast
    force loop.
    """

    def __init__(self, station, config: SensorConfig | None = None, seed: int = 0,
                 period: float | None = None):
        super().__init__()
        config = config or SensorConfig()
        self._plant = plant = station.plant
        self._period = 1.0 / config.rate_hz if period is None else float(period)
        if self._period < 0:
            raise ValueError(f"period must be >= 0, got {self._period}")
        self._noise_std = np.asarray(config.noise_std, float)
        self._bias = np.asarray(config.bias, float)
        self._dropout = float(config.dropout_probability)
        self._seed = int(seed)

        joint = station.ft_joint
        self._joint_index = int(joint.index())
        self._child_index = int(joint.child_body().index())
        self._X_CJc = joint.frame_on_child().GetFixedPoseInBodyFrame()
        self._tcp_body = int(station.tcp_frame.body().index())
        self._X_BodyTc = station.tcp_frame.GetFixedPoseInBodyFrame()
        self._base_body = int(station.base_frame.body().index())
        self._R_BodyB = station.base_frame.GetFixedPoseInBodyFrame().rotation().matrix()
        self._tool = [int(b.index()) for b in station.tool_bodies]
        inertias = [b.default_spatial_inertia() for b in station.tool_bodies]
        self._masses = np.array([M.get_mass() for M in inertias])
        self._p_BoCm = [M.get_com() for M in inertias]
        self._g_W = plant.gravity_field().gravity_vector()

        self._reaction_port = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate())
        self._poses_port = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())

        if self._period > 0:
            # State: [F_Tc_B (6), fault_count, sample_valid, sample index k].
            self._state = self.DeclareDiscreteState(9)
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, self._period, self._update_sample)
            self.DeclareVectorOutputPort("F_Tc_B", 6, self._calc_sampled_wrench,
                                         prerequisites_of_calc={self.xd_ticket()})
            self.DeclareVectorOutputPort("fault_count", 1, lambda c, o: o.SetAtIndex(
                0, c.get_discrete_state(self._state).GetAtIndex(6)), prerequisites_of_calc={self.xd_ticket()})
            self.DeclareVectorOutputPort("sample_valid", 1, lambda c, o: o.SetAtIndex(
                0, c.get_discrete_state(self._state).GetAtIndex(7)), prerequisites_of_calc={self.xd_ticket()})
        else:
            self.DeclareVectorOutputPort("F_Tc_B", 6, self._calc_direct_wrench)
            self.DeclareVectorOutputPort("fault_count", 1, lambda c, o: o.SetAtIndex(0, 0.0),
                                         prerequisites_of_calc={self.nothing_ticket()})
            self.DeclareVectorOutputPort("sample_valid", 1, lambda c, o: o.SetAtIndex(0, 1.0),
                                         prerequisites_of_calc={self.nothing_ticket()})

    @property
    def period(self) -> float:
        return self._period

    def true_wrench(self, context) -> np.ndarray:
        """The noiseless, unbiased wrench from the current inputs (for tests and logging)."""
        reactions = self._reaction_port.Eval(context)
        poses = self._poses_port.Eval(context)
        X_WJc = poses[self._child_index] @ self._X_CJc
        p_WTc = (poses[self._tcp_body] @ self._X_BodyTc).translation()
        R_WB = poses[self._base_body].rotation().matrix() @ self._R_BodyB
        p_WCm = [poses[b] @ p for b, p in zip(self._tool, self._p_BoCm)]
        return external_wrench_at_tcp(reactions[self._joint_index], X_WJc, R_WB,
                                      p_WTc, self._masses, p_WCm, self._g_W)

    def _calc_direct_wrench(self, context, output):
        output.SetFromVector(self.true_wrench(context) + self._bias)

    def _calc_sampled_wrench(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).value()[:6])

    def _update_sample(self, context, discrete_state):
        x = context.get_discrete_state(self._state).value().copy()
        k = int(x[8])
        # One generator per sample, keyed by (seed, k): the same seed gives the same numbers
        # whatever else is simulated, and contexts can be cloned freely.
        rng = np.random.default_rng([self._seed, k])
        noise = rng.standard_normal(6)
        dropped = rng.random() < self._dropout
        if dropped:
            x[6] += 1.0
            x[7] = 0.0
        else:
            x[:6] = self.true_wrench(context) + self._bias + self._noise_std * noise
            x[7] = 1.0
        x[8] = k + 1
        discrete_state.set_value(self._state, x)

