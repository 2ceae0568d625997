"""The wrist F/T sensor: the external wrench on the tool from the F/T weld's reaction force."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_polish.scenario import SENSOR_FAULT_KINDS, SensorConfig
from drake_polish.sim.contact_realism import NoiseFilter, reaction_filter
from drake_polish.sim.systems.sampling import sample_due, sample_index
from drake_polish.sim.wrench import (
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


# Layout of the sampled sensor's discrete state (one vector, so a context clone carries it).
_OUT = slice(0, 6)  # the output F_Tc_B: the last good sample
_INVALID = 6  # fault_count: invalid (held) samples so far
_VALID = 7  # sample_valid of the current output
_K = 8  # index of the next sample
_RAW = slice(9, 15)  # the last raw reading (what a frozen sensor repeats)
_COUNTS = slice(15, 15 + len(SENSOR_FAULT_KINDS))  # injected faulty samples, per kind
_REJECTIONS = 15 + len(SENSOR_FAULT_KINDS)  # spike rejections in a row
_HAS_GOOD = _REJECTIONS + 1  # 1 once a good sample exists (the spike check's reference)
_FIRST = slice(_HAS_GOOD + 1, _HAS_GOOD + 1 + len(SENSOR_FAULT_KINDS))  # first faulty sample time, per kind
_LAST = slice(_FIRST.stop, _FIRST.stop + len(SENSOR_FAULT_KINDS))  # last faulty sample time, per kind
_FIRST_INVALID = _LAST.stop  # time of the first invalid sample
STATE_SIZE = _FIRST_INVALID + 1


class SensorFaults:
    """The scenario's injected faults and the sensor's plausibility check, as a pure numpy
    map from (sample index k, the true wrench, the state vector) to the next state vector.

    Sample k is taken at t_k = k * period (k = 0 at the skill's start). A fault with span [start, start + duration)
    acts on the samples whose t_k lies in it (a tolerance of 1e-9 s absorbs rounding). The
    counts per kind (`SENSOR_FAULT_KINDS` order) are the samples each kind was injected in,
    whether or not the check caught it; `fault_count` is the samples flagged invalid (held).
    """

    def __init__(self, config: SensorConfig, period: float, seed: int):
        self._period = float(period)
        self._seed = int(seed)
        self._noise_std = np.asarray(config.noise_std, float)
        self._resolution = np.asarray(getattr(config, "resolution", [0.0] * 6), float)
        self._quantise = bool(np.any(self._resolution > 0))
        self._bias = np.asarray(config.bias, float)
        self._dropout = float(config.dropout_probability)
        # A noiseless sensor without random dropout draws nothing (a keyed generator costs
        # ~30 us a sample, and the draws would be multiplied by zero).
        self._random = bool(np.any(self._noise_std != 0.0) or self._dropout > 0.0)
        self._spike_threshold = float(config.spike_threshold)
        self._max_rejections = int(config.spike_max_rejections)
        self._spans = []  # (kind index, k_first, k_end, magnitude, fault)
        self._spikes = {}  # k -> summed spike wrench
        for fault in config.faults:
            kind = SENSOR_FAULT_KINDS.index(fault.kind)
            k0, k1 = self.first_sample_at(fault.start), self.first_sample_at(fault.start + fault.duration)
            magnitude = np.asarray(fault.magnitude, float)
            if fault.kind == "spike":
                ks = {k0}
                if fault.interval > 0:
                    n = int(math.floor(fault.duration / fault.interval + 1e-9))
                    ks |= {k0 + int(round(j * fault.interval / self._period)) for j in range(n + 1)}
                    ks = {k for k in ks if k < max(k1, k0 + 1)}
                for k in ks:
                    self._spikes[k] = self._spikes.get(k, 0.0) + magnitude
            else:
                self._spans.append((kind, k0, k1, magnitude, fault))

    def first_sample_at(self, t: float) -> int:
        """The index of the first sample taken at or after t."""
        return max(0, int(math.ceil(t / self._period - 1e-9)))

    def injected_counts(self, n_samples: int) -> np.ndarray:
        """The per-kind counts after n_samples samples, from the configuration alone (what a
        test compares the sensor's `fault_counts` with; random dropout not included)."""
        hit = [set() for _ in SENSOR_FAULT_KINDS]
        hit[SENSOR_FAULT_KINDS.index("spike")] = {k for k in self._spikes if k < n_samples}
        for kind, k0, k1, _, _ in self._spans:
            hit[kind] |= set(range(k0, min(k1, n_samples)))
        return np.array([len(h) for h in hit], float)

    def initial_state(self) -> np.ndarray:
        x = np.zeros(STATE_SIZE)
        x[_FIRST] = x[_LAST] = x[_FIRST_INVALID] = np.nan
        return x

    @staticmethod
    def metrics(x: np.ndarray) -> dict:
        """The fault counts of a state as JSON-able run metrics: sensor_invalid_samples
        (held), sensor_first_invalid_s, and per kind {samples, first_s, last_s} (times of the
        samples in s, None if the kind never acted)."""

        def time(v):
            return None if math.isnan(v) else float(v)

        return {
            "sensor_invalid_samples": int(x[_INVALID]),
            "sensor_first_invalid_s": time(x[_FIRST_INVALID]),
            "sensor_faults": {
                kind: {"samples": int(x[_COUNTS][i]), "first_s": time(x[_FIRST][i]), "last_s": time(x[_LAST][i])}
                for i, kind in enumerate(SENSOR_FAULT_KINDS)
            },
        }

    def update(self, x: np.ndarray, true_wrench: np.ndarray | None) -> np.ndarray:
        """The state after the sample x[_K] is taken, given the noiseless wrench.

        true_wrench None: there is no reading yet (the plant has not taken its first step):
        the output stays as it is, flagged not valid, and no fault is counted."""
        x = x.copy()
        k = int(x[_K])
        t_k = k * self._period
        if true_wrench is None:
            x[_K] = k + 1
            x[_VALID] = 0.0
            return x
        # One generator per sample, keyed by (seed, k): the same seed gives the same numbers
        # whatever else is simulated, and contexts can be cloned freely.
        if self._random:
            rng = np.random.default_rng([self._seed, k])
            noise = rng.standard_normal(6)
            missing = rng.random() < self._dropout
        else:
            noise, missing = np.zeros(6), False
        bias = self._bias.copy()
        extra_std = np.zeros(6)
        frozen = False
        active_kinds = np.zeros(len(SENSOR_FAULT_KINDS), bool)
        active_kinds[0] = missing
        for kind, k0, k1, magnitude, fault in self._spans:
            active = k0 <= k < k1
            name = SENSOR_FAULT_KINDS[kind]
            if name == "bias_drift" and k >= k0:
                bias += magnitude * min(max(t_k - fault.start, 0.0), fault.duration)
            if not active:
                continue
            active_kinds[kind] = True
            if name == "dropout":
                missing = True
            elif name == "noise":
                extra_std = np.maximum(extra_std, magnitude)
            elif name == "frozen":
                frozen = True
        spike = self._spikes.get(k)
        active_kinds[1] = spike is not None
        x[_COUNTS] += active_kinds  # each kind counts a sample once, however many faults overlap
        if active_kinds.any():
            first = x[_FIRST]
            x[_FIRST] = np.where(active_kinds & np.isnan(first), t_k, first)
            x[_LAST] = np.where(active_kinds, t_k, x[_LAST])
        x[_K] = k + 1
        if missing:
            return self._hold(x)
        if frozen:  # the reading repeats; the sensor's sample counter stops
            return self._hold(x)
        raw = true_wrench + bias + self._noise_std * noise
        if np.any(extra_std):
            raw = raw + extra_std * np.random.default_rng([self._seed, k, 1]).standard_normal(6)
        if spike is not None:
            raw = raw + spike
        if self._quantise:  # the sensor's resolution per channel
            res = self._resolution
            raw = np.where(res > 0, np.round(raw / np.where(res > 0, res, 1.0)) * res, raw)
        x[_RAW] = raw
        if not np.all(np.isfinite(raw)):
            return self._hold(x)
        if x[_HAS_GOOD] and np.linalg.norm(raw[:3] - x[_OUT][:3]) > self._spike_threshold:
            if x[_REJECTIONS] < self._max_rejections:
                x[_REJECTIONS] += 1
                return self._hold(x)
            # Rejected max times in a row: a real step of the force, not a spike.
        x[_OUT] = raw
        x[_VALID] = 1.0
        x[_REJECTIONS] = 0.0
        x[_HAS_GOOD] = 1.0
        return x

    def _hold(self, x: np.ndarray) -> np.ndarray:
        x[_INVALID] += 1.0
        x[_VALID] = 0.0
        if math.isnan(x[_FIRST_INVALID]):
            x[_FIRST_INVALID] = (x[_K] - 1) * self._period  # x[_K] is already this sample's k + 1
        return x


class WeldReaction(LeafSystem):
    """The F/T weld's reaction force as a vector, for Drake's C++ filters (the plant gives the
    reaction forces as one abstract port).

    .. pydrake_system::

        name: WeldReaction
        input_ports:
        - reaction_forces
        output_ports:
        - F_CJc_Jc

    F_CJc_Jc (6): the reaction's SpatialForce coefficients [tau; f] (N m, N), on the sensor
    body, at and expressed in the weld's child frame Jc (FtSensor's reaction_forces entry),
    minus static_reaction.
    """

    def __init__(self, station):
        super().__init__()
        plant = station.plant
        self._joint_index = ft_joint_ordinal(station)
        self._offset = static_reaction(station)
        self._reaction_port = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self.DeclareVectorOutputPort("F_CJc_Jc", 6, self._calc_reaction)

    def _calc_reaction(self, context, output):
        output.SetFromVector(self._reaction_port.Eval(context)[self._joint_index].get_coeffs() - self._offset)


def static_reaction(station) -> np.ndarray:
    """The weld's reaction F_CJc_Jc coefficients [tau; f] (6,) holding the tool at rest in its
    polishing orientation (tcp z into the nominal plate): the constant the sensor's low-pass
    runs around (it filters reaction - static_reaction and adds it back, the same at unit DC
    gain), so that a filter starting from rest does not read the tool's weight as a force."""
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    X_WJc = station.ft_joint.frame_on_child().CalcPoseInWorld(ctx)
    X_WTc = station.tcp_frame.CalcPoseInWorld(ctx)
    X_WB = station.base_frame.CalcPoseInWorld(ctx)
    R_WTc = X_WB.rotation() @ station.X_BS_nominal.rotation() @ RotationMatrix.MakeXRotation(np.pi)
    R_WJc = (R_WTc @ (X_WTc.rotation().inverse() @ X_WJc.rotation())).matrix()
    g_Jc = R_WJc.T @ plant.gravity_field().gravity_vector()
    weight = np.zeros(6)  # [f; tau] about Jc, in Jc
    for body in station.tool_bodies:
        M = body.default_spatial_inertia()
        weight += wrench_of_force_at_point(
            M.get_mass() * g_Jc, X_WJc.inverse() @ (body.EvalPoseInWorld(ctx) @ M.get_com())
        )
    return -np.concatenate([weight[3:], weight[:3]])  # the weld holds it: -weight, as [tau; f]


def ft_joint_ordinal(station) -> int:
    """The F/T weld's entry in the plant's reaction_forces, indexed by the joint's ordinal (==
    its index unless a joint was removed, as the felt mount removes the wheel's weld)."""
    return [int(j) for j in station.plant.GetJointIndices()].index(int(station.ft_joint.index()))


class FtSensor(LeafSystem):
    """The tared, tool-gravity-compensated wrist F/T sensor, read at the tcp in base.

    .. pydrake_system::

        name: FtSensor
        input_ports:
        - reaction_forces
        - state
        - filter_state (filtered only)
        output_ports:
        - F_Tc_B
        - fault_count
        - sample_valid
        - fault_counts

    Inputs (connect to the station's plant):
      reaction_forces: plant.get_reaction_forces_output_port() (list of SpatialForce by
        JointIndex, each F_CJc_Jc: on the child, at and expressed in the joint's child frame);
        the F/T weld's entry is used. A discrete plant's port is sampled: it is
        zero before the first plant step.
      state: plant.get_state_output_port(), the plant's state vector; the sensor's few
        bodies' poses come from a plant context of its own (the body poses port would convert
        every body to Python, ~70 us a read).
      filter_state (filtered=True): the state of the plant-rate low-pass on the weld's
        reaction (physics.add_sensor_filter); each sample reads the filtered reaction.
    Outputs:
      F_Tc_B (6): the external wrench applied TO the tool by the environment, about the tcp,
        expressed in base, [fx, fy, fz, tx, ty, tz] in N and N m, plus the configured bias
        and seeded Gaussian noise. Pressing down on a flat plate gives fz > 0.
        Sampled every `period` seconds from t = 0, each sample read, processed and output in
        its own tick (systems/sampling.py: at t_k the output is already sample k); an
        invalid sample (dropped, frozen, not finite, or rejected as a spike) holds the last
        good value. Before the plant's first step its reaction forces are not yet computed
        (all zero, which a weld carrying the tool never reads): such a sample reads nothing
        (zero, not valid, not a fault). A loop that starts in contact installs its first
        sample with `carry_sample` (the approach's last reading, diagram.hand_over).
      fault_count (1): the number of invalid (held) samples so far.
      sample_valid (1): 1.0 if the current output is a fresh sample, 0.0 if held or before
        the first sample.
      fault_counts (5): the samples each injected fault kind acted on so far, in the order
        of scenario.SENSOR_FAULT_KINDS (dropout, spike, bias_drift, noise, frozen); random
        dropout (dropout_probability) counts as dropout.

    Faults (config.faults, scenario.SensorFaultConfig) and the spike plausibility check
    (config.spike_threshold) are applied by `SensorFaults`, a pure numpy core.

    "Tared" means that with no contact and the arm at rest the output is zero (up to noise
    and bias): the tool's weight is removed using the model's masses and centres of mass, as
    a UR controller does with its payload setting.

    period: sample period in s; None for 1 / config.rate_hz; 0.0 for a direct-feedthrough,
    noiseless, fault-free variant (evaluated whenever read, i.e. at the plant's step rate)
    for a fast force loop (it keeps the bias).
    """

    def __init__(
        self,
        station,
        config: SensorConfig | None = None,
        seed: int = 0,
        period: float | None = None,
        filtered: bool = False,
    ):
        super().__init__()
        config = config or SensorConfig()
        config_in = config
        self._filtered = bool(filtered) and (period is None or period > 0)
        if self._filtered:  # the noise comes filtered from the plant-rate chain
            config = dataclasses.replace(config, noise_std=[0.0] * 6)
        self._plant = plant = station.plant
        self._period = 1.0 / config.rate_hz if period is None else float(period)
        if self._period < 0:
            raise ValueError(f"period must be >= 0, got {self._period}")
        self._bias = np.asarray(config.bias, float)
        self._seed = int(seed)
        self._faults = SensorFaults(config, self._period, seed) if self._period > 0 else None

        joint = station.ft_joint
        self._joint_index = ft_joint_ordinal(station)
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
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self._plant_state_port = self.DeclareVectorInputPort("state", plant.get_state_output_port().size())
        self._kinematics = plant.CreateDefaultContext()  # owned: the poses from the state port
        indices = {self._child_index, self._tcp_body, self._base_body, *self._tool}
        self._pose_bodies = [(i, plant.get_body(BodyIndex(i))) for i in sorted(indices)]

        if self._filtered:
            # The plant-rate low-pass's state (physics.add_sensor_filter), from which each
            # sample takes the filtered reaction (filtered_reaction).
            A, B, C, D = reaction_filter(config_in, plant.time_step())
            self._filter = (np.linalg.inv(A), B, C, D)
            self._filter_offset = static_reaction(station)  # WeldReaction's
            self._filter_state_port = self.DeclareVectorInputPort("filter_state", A.shape[0])
            self._noise = NoiseFilter(
                config_in.filter_order, config_in.filter_cutoff_hz, plant.time_step(), self._period, config_in.noise_std
            )

        n_kinds = len(SENSOR_FAULT_KINDS)
        if self._period > 0:
            # State: SensorFaults' vector (output, counts, last raw reading, sample index).
            self._state = self.DeclareDiscreteState(self._faults.initial_state())
            x0 = self._faults.initial_state()
            if self._filtered:  # the filtered noise's state rides behind SensorFaults' vector
                self._noise_state = self.DeclareDiscreteState(
                    self._noise.initial_state(np.random.default_rng([self._seed, 2**31]))
                )
                x0 = np.concatenate([x0, np.zeros(6 * self._noise.n)])
            # An unrestricted update, as the plant's own step (a discrete plant with sampled
            # output ports steps in an unrestricted update, which Drake applies before the
            # discrete updates of the same instant): the sensor reads the plant at t_k, with
            # the reaction forces of the step that ended there, before the plant steps on;
            # the 50 Hz discrete systems (force error, coupling, DMP, watchdog) then see
            # sample k in their updates at t_k, and the loggers publishing at t_k log it.
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update_sample)
            # The state after the latest due sample, computed once per tick: the four outputs
            # and the update read it (at t_k, before the update, it takes sample k).
            self._sample_cache = self.DeclareCacheEntry(
                "latest sample",
                ValueProducer(allocate=lambda: AbstractValue.Make(x0.copy()), calc=self._calc_latest_sample),
                prerequisites_of_calc={self.time_ticket(), self.xd_ticket(), self.all_input_ports_ticket()},
            )
            deps = {self._sample_cache.ticket()}
            self.DeclareVectorOutputPort("F_Tc_B", 6, self._calc_sampled_wrench, prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort(
                "fault_count", 1, lambda c, o: o.SetAtIndex(0, self._latest(c)[_INVALID]), prerequisites_of_calc=deps
            )
            self.DeclareVectorOutputPort(
                "sample_valid", 1, lambda c, o: o.SetAtIndex(0, self._latest(c)[_VALID]), prerequisites_of_calc=deps
            )
            self.DeclareVectorOutputPort(
                "fault_counts",
                n_kinds,
                lambda c, o: o.SetFromVector(self._latest(c)[_COUNTS]),
                prerequisites_of_calc=deps,
            )
        else:
            self.DeclareVectorOutputPort("F_Tc_B", 6, self._calc_direct_wrench)
            self.DeclareVectorOutputPort(
                "fault_count", 1, lambda c, o: o.SetAtIndex(0, 0.0), prerequisites_of_calc={self.nothing_ticket()}
            )
            self.DeclareVectorOutputPort(
                "sample_valid", 1, lambda c, o: o.SetAtIndex(0, 1.0), prerequisites_of_calc={self.nothing_ticket()}
            )
            self.DeclareVectorOutputPort(
                "fault_counts",
                n_kinds,
                lambda c, o: o.SetFromVector(np.zeros(n_kinds)),
                prerequisites_of_calc={self.nothing_ticket()},
            )

    @property
    def period(self) -> float:
        return self._period

    @property
    def faults(self) -> SensorFaults | None:
        """The fault model (None for the direct variant)."""
        return self._faults

    def fault_metrics(self, context) -> dict:
        """SensorFaults.metrics of this sensor's (sub)context; zeros for the direct variant."""
        if self._faults is None:
            return SensorFaults.metrics(SensorFaults(SensorConfig(), 1.0, 0).initial_state())
        return SensorFaults.metrics(context.get_discrete_state(self._state).value())

    def true_wrench(self, context) -> np.ndarray | None:
        """The noiseless, unbiased wrench from the current inputs (for tests and logging);
        None before the plant's first step (its reaction forces not yet computed)."""
        F = self._reaction(context)
        return None if F is None else self._wrench_at_tcp(context, F)

    def signal(self, context) -> np.ndarray | None:
        """The wrench the sensor samples (6,), before noise and faults: the true wrench, or,
        when filtered, the wrench of the filtered reaction; None before the plant's first
        step."""
        F = self._reaction(context)
        if F is None:
            return None
        if self._filtered:
            F = self.filtered_reaction(context, F)
        return self._wrench_at_tcp(context, F)

    def filtered_reaction(self, context, F_CJc_Jc: SpatialForce) -> SpatialForce:
        """The low-passed reaction at the current step from the filter's state. The filter
        updates after the plant's step of the same instant (the plant steps in an unrestricted
        update, applied first), so its state x~ has already taken the current reaction s:
        x~ = A x + B s; the output is C x + D s with x = A^-1 (x~ - B s) (s less
        static_reaction, as WeldReaction gives it)."""
        A_inv, B, C, D = self._filter
        s = F_CJc_Jc.get_coeffs() - self._filter_offset
        x = A_inv @ (self._filter_state_port.Eval(context) - B @ s)
        y = C @ x + D @ s + self._filter_offset
        return SpatialForce(y[:3], y[3:])

    def _reaction(self, context) -> SpatialForce | None:
        F = self._reaction_port.Eval(context)[self._joint_index]
        return F if np.any(F.get_coeffs()) else None

    def _wrench_at_tcp(self, context, F_CJc_Jc: SpatialForce) -> np.ndarray:
        """external_wrench_at_tcp at the current body poses. The gravity compensation and the
        frames move with the arm, slowly next to the filter: applied to the filtered reaction
        as to the raw one."""
        poses = self._body_poses(context)
        X_WJc = poses[self._child_index] @ self._X_CJc
        p_WTc = (poses[self._tcp_body] @ self._X_BodyTc).translation()
        R_WB = poses[self._base_body].rotation().matrix() @ self._R_BodyB
        p_WCm = [poses[b] @ p for b, p in zip(self._tool, self._p_BoCm)]
        return external_wrench_at_tcp(F_CJc_Jc, X_WJc, R_WB, p_WTc, self._masses, p_WCm, self._g_W)

    def _body_poses(self, context):
        """The sensor's bodies' poses in world by body index, from the state port through the
        owned context."""
        plant, kin = self._plant, self._kinematics
        plant.SetPositionsAndVelocities(kin, self._plant_state_port.Eval(context))
        return {i: plant.EvalBodyPoseInWorld(kin, body) for i, body in self._pose_bodies}

    def carry_sample(self, context, signal) -> None:
        """Takes the sample due at the context's time from `signal` (6,, another sensor's
        `signal`) instead of the plant: a loop started in contact (diagram.hand_over) carries
        the reading its predecessor ended on, which the fresh plant cannot give before its first
        step. The sample gets this sensor's own noise and faults, as any other."""
        x, xn = self._sample(self._states(context), context.get_time(), np.asarray(signal, float))
        context.get_mutable_discrete_state(self._state).SetFromVector(x)
        if self._filtered:
            context.get_mutable_discrete_state(self._noise_state).SetFromVector(xn)

    def _calc_direct_wrench(self, context, output):
        w = self.true_wrench(context)
        output.SetFromVector((np.zeros(6) if w is None else w) + self._bias)

    def _latest(self, context) -> np.ndarray:
        return self._sample_cache.Eval(context)

    def _states(self, context) -> tuple[np.ndarray, np.ndarray]:
        """(SensorFaults' vector, the filtered noise's state; empty when not filtered)."""
        x = context.get_discrete_state(self._state).value()
        xn = context.get_discrete_state(self._noise_state).value() if self._filtered else np.zeros(0)
        return x, xn

    def _sample(self, states, t: float, signal: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """The states after the sample due at t reads `signal` (None: no reading yet)."""
        x, xn = states
        x = x.copy()
        k = sample_index(t, self._period)
        x[_K] = k
        if self._filtered and signal is not None:
            noise, xn = self._noise.step(xn, np.random.default_rng([self._seed, k, 2]))
            signal = signal + noise
        return self._faults.update(x, signal), xn

    def _calc_latest_sample(self, context, value):
        x, xn = self._states(context)
        t = context.get_time()
        if sample_due(t, self._period, x[_K]):
            x, xn = self._sample((x, xn), t, self.signal(context))
        value.set_value(np.concatenate([x, xn]))

    def _calc_sampled_wrench(self, context, output):
        output.SetFromVector(self._latest(context)[_OUT])

    def _update_sample(self, context, state):
        latest = self._latest(context)
        if self._filtered:
            state.get_mutable_discrete_state().get_mutable_vector(self._noise_state).SetFromVector(latest[STATE_SIZE:])
            latest = latest[:STATE_SIZE]
        state.get_mutable_discrete_state().get_mutable_vector(self._state).SetFromVector(latest)
