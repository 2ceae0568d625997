"""The wrist F/T sensor: the external wrench on the tool from the F/T weld's reaction force."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import ValueProducer

from drake_polish.scenario import SENSOR_FAULT_KINDS, SensorConfig
from drake_polish.sim.systems.ft_filter import NoiseFilter, reaction_filter
from drake_polish.sim.systems.leaf import LeafSystem
from drake_polish.sim.systems.sampling import sample_due, sample_index
from drake_polish.sim.wrench import (
    spatial_force_to_wrench,
    wrench_to_spatial_force_vector,
)


def raw_reading(F_CJc_Jc: SpatialForce) -> np.ndarray:
    """What the sensor's strain gauges carry, w_So_S = [f; tau] (6,): the wrench of everything
    outboard of it (the tool's weight and inertia, the environment's push) on the sensor, about
    its origin So, in its frame S. S is the F/T weld's child frame Jc (the sensor's mounting
    face, axes as tool0: z out of the flange, along the tool towards the wheel).

    F_CJc_Jc: the weld's reaction, the spatial force the parent (flange) exerts on the sensor
    body at and expressed in Jc (Drake's reaction_forces entry); the sensor carries its
    opposite."""
    return -spatial_force_to_wrench(F_CJc_Jc)


def tool_weight_at_sensor(tool_masses, p_SCm, g_S) -> np.ndarray:
    """The tool's weight as the sensor carries it, [f; tau] (6,) about So in S: what taring
    and the payload's gravity compensation remove (as a UR controller does with its payload
    setting), and what the weld holds at rest (static_reaction). tool_masses (n,); p_SCm
    (n, 3) the tool bodies' centres of mass from So, in S; g_S (3,) gravity in S."""
    masses = np.asarray(tool_masses, float)
    return _tool_weight(masses, np.asarray(p_SCm, float).reshape(masses.shape[0], 3), np.asarray(g_S, float))


def sensor_reading_at_tcp(w_So_S, R_WS, p_WS, R_WB, p_WTc) -> np.ndarray:
    """A tared sensor-frame reading w_So_S (6,) as the wrench about the tcp in base, F_Tc_B:
    re-expressed in W, shifted from So to the tcp, re-expressed in B. Tool inertial forces
    when the arm accelerates stay in the measurement, as on the real sensor."""
    out = np.empty(6)
    _at_tcp(*(np.asarray(a, float) for a in (w_So_S, R_WS, p_WS, R_WB, p_WTc)), out)
    return out


# The two maps above, compiled: the sensor applies both at 50 Hz, twice a sample with the
# logged true wrench, after the plant's contact step, where each of the ~30 small numpy calls
# they would take costs several us. They are wrench.py's force-at-point, re-expression and
# shift written out (numba cannot call those), with numpy's rounding: the matrix products by
# np.dot (BLAS, as numpy's matmul), the cross products and sums in wrench.py's order.
@njit(cache=True)
def _tool_weight(masses, p_SCm, g_S):
    w = np.zeros(6)
    for k in range(masses.shape[0]):
        p, f = p_SCm[k], masses[k] * g_S
        w[0] += f[0]
        w[1] += f[1]
        w[2] += f[2]
        w[3] += p[1] * f[2] - p[2] * f[1]
        w[4] += p[2] * f[0] - p[0] * f[2]
        w[5] += p[0] * f[1] - p[1] * f[0]
    return w


@njit(cache=True)
def _at_tcp(w_So_S, R_WS, p_WS, R_WB, p_WTc, out):
    fW = np.dot(R_WS, w_So_S[:3])  # re-expressed in W
    tW = np.dot(R_WS, w_So_S[3:])
    d = p_WTc - p_WS
    t = np.empty(3)  # shifted to the tcp
    t[0] = tW[0] - (d[1] * fW[2] - d[2] * fW[1])
    t[1] = tW[1] - (d[2] * fW[0] - d[0] * fW[2])
    t[2] = tW[2] - (d[0] * fW[1] - d[1] * fW[0])
    R_BW = R_WB.T
    out[:3] = np.dot(R_BW, fW)  # re-expressed in B
    out[3:6] = np.dot(R_BW, t)


@njit(cache=True)
def _reading_at_tcp(raw, R_WS, p_WS, R_WB, p_WTc, p_WCm, masses, g_W, out):
    """FtSensor.reading_at_tcp into out (12,): [F_Tc_B; the tared F_So_S] of a raw reading,
    the tool bodies' centres of mass p_WCm (n, 3) in W."""
    R_SW = R_WS.T
    p_SCm = np.empty_like(p_WCm)
    for k in range(p_WCm.shape[0]):
        p_SCm[k] = np.dot(R_SW, p_WCm[k] - p_WS)
    w_S = raw - _tool_weight(masses, p_SCm, np.dot(R_SW, g_W))
    _at_tcp(w_S, R_WS, p_WS, R_WB, p_WTc, out)
    out[6:] = w_S


# Layout of the sampled sensor's discrete state (one vector, so a context clone carries it).
_OUT = slice(0, 6)  # the last good sample: the raw sensor-frame reading (raw_reading + bias, noise)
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
    """The scenario's bias, noise, resolution and injected faults and the sensor's
    plausibility check, as a pure numpy map from (sample index k, the sensor-frame reading,
    the state vector) to the next state vector. Everything here acts where a data sheet
    states it: on the sensor's own reading (raw_reading: at its origin, in its frame,
    before taring), so a spike or a bias drift [0, 0, m, ...] is along the tool axis.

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
        """The state after the sample x[_K] is taken, given the noiseless sensor-frame reading
        (raw_reading, or the filtered one with its filtered noise added).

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
    inertias = [body.default_spatial_inertia() for body in station.tool_bodies]
    p_JcCm = [X_WJc.inverse() @ (b.EvalPoseInWorld(ctx) @ M.get_com()) for b, M in zip(station.tool_bodies, inertias)]
    weight = tool_weight_at_sensor([M.get_mass() for M in inertias], p_JcCm, g_Jc)
    return -wrench_to_spatial_force_vector(weight)  # the weld holds it: -weight, as [tau; f]


def ft_joint_ordinal(station) -> int:
    """The F/T weld's entry in the plant's reaction_forces, indexed by the joint's ordinal (==
    its index unless a joint was removed, as the felt mount removes the wheel's weld)."""
    return [int(j) for j in station.plant.GetJointIndices()].index(int(station.ft_joint.index()))


class FtSensor(LeafSystem):
    """The wrist F/T sensor: its own reading (sensor frame) and the tared,
    tool-gravity-compensated wrench at the tcp in base that the skill loop uses.

    .. pydrake_system::

        name: FtSensor
        input_ports:
        - reaction_forces
        - state
        - filter_state (filtered only)
        output_ports:
        - F_Tc_B
        - F_So_S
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
        expressed in base, [fx, fy, fz, tx, ty, tz] in N and N m. Pressing down on a flat
        plate gives fz > 0. It is F_So_S shifted to the tcp and re-expressed in base with the
        poses at the sample (sensor_reading_at_tcp), as the rig's software does, so the
        sensor's noise, resolution and bias reach it through the 183 mm lever arm.
      F_So_S (6): the sensor's own tared reading: the same external wrench about the sensor's
        origin So, in its frame S (raw_reading), with the configured bias and seeded noise
        and quantised to the configured resolution, all in S (where a data sheet gives them);
        the tool's weight removed after the quantisation. Pressing down gives fz < 0 here (S's
        z points from the flange towards the wheel).
        Both are sampled every `period` seconds from t = 0, each sample read, processed and
        output in its own tick (systems/sampling.py: at t_k the output is already sample k);
        an invalid sample (dropped, frozen, not finite, or rejected as a spike) holds the last
        good values. Before the plant's first step its reaction forces are not yet computed
        (all zero, which a weld carrying the tool never reads): such a sample reads nothing
        (zero, not valid, not a fault). A loop that starts in contact installs its first
        sample with `carry_sample` (the approach's last reading, closed_loop.hand_over).
      fault_count (1): the number of invalid (held) samples so far.
      sample_valid (1): 1.0 if the current output is a fresh sample, 0.0 if held or before
        the first sample.
      fault_counts (5): the samples each injected fault kind acted on so far, in the order
        of scenario.SENSOR_FAULT_KINDS (dropout, spike, bias_drift, noise, frozen); random
        dropout (dropout_probability) counts as dropout.

    Noise: config.noise_std is the standard deviation of F_So_S's samples per channel, the
    sensor's output as a data sheet quotes it, independent of the plant step. Unfiltered it
    is white at the sample rate; filtered, it is white noise per plant step through the
    sensor's low-pass (coloured as the rig's filtered output is), its per-step std scaled so
    that the filtered samples carry noise_std (ft_filter.NoiseFilter).

    Faults (config.faults, scenario.SensorFaultConfig) and the spike plausibility check
    (config.spike_threshold) are applied by `SensorFaults`, a pure numpy core, in S.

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
        self._masses = np.array([M.get_mass() for M in inertias], float)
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
            # State: SensorFaults' vector (counts, last raw reading, sample index), the two
            # outputs [F_Tc_B; F_So_S] of the last good sample (the tcp wrench converted with
            # the poses of its sample instant, so that a held sample holds both), and, when
            # filtered, the filtered noise's state.
            x0 = [self._faults.initial_state(), np.zeros(12)]
            self._state = self.DeclareDiscreteState(x0[0])
            self._reading_state = self.DeclareDiscreteState(x0[1])
            if self._filtered:
                x0.append(self._noise.initial_state(np.random.default_rng([self._seed, 2**31])))
                self._noise_state = self.DeclareDiscreteState(x0[2])
            self._state_groups = [self._state, self._reading_state] + ([self._noise_state] if self._filtered else [])
            x0 = np.concatenate(x0)
            # An unrestricted update, as the plant's own step (a discrete plant with sampled
            # output ports steps in an unrestricted update, which Drake applies before the
            # discrete updates of the same instant): the sensor reads the plant at t_k, with
            # the reaction forces of the step that ended there, before the plant steps on;
            # the 50 Hz discrete systems (force error, coupling, DMP, watchdog) then see
            # sample k in their updates at t_k, and the loggers publishing at t_k log it.
            self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update_sample)
            # The state after the latest due sample, computed once per tick: the outputs and
            # the update read it (at t_k, before the update, it takes sample k).
            self._sample_cache = self.DeclareCacheEntry(
                "latest sample",
                ValueProducer(allocate=lambda: AbstractValue.Make(x0.copy()), calc=self._calc_latest_sample),
                prerequisites_of_calc={self.time_ticket(), self.xd_ticket(), self.all_input_ports_ticket()},
            )
            deps = {self._sample_cache.ticket()}
            reading = slice(STATE_SIZE, STATE_SIZE + 12)
            self.DeclareVectorOutputPort(
                "F_Tc_B", 6, lambda c, o: o.SetFromVector(self._latest(c)[reading][:6]), prerequisites_of_calc=deps
            )
            self.DeclareVectorOutputPort(
                "F_So_S", 6, lambda c, o: o.SetFromVector(self._latest(c)[reading][6:]), prerequisites_of_calc=deps
            )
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
            self.DeclareVectorOutputPort("F_Tc_B", 6, lambda c, o: o.SetFromVector(self._direct(c)[:6]))
            self.DeclareVectorOutputPort("F_So_S", 6, lambda c, o: o.SetFromVector(self._direct(c)[6:]))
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
        """The noiseless, unbiased, unfiltered F_Tc_B from the current inputs (for tests and
        logging); None before the plant's first step (its reaction forces not yet computed)."""
        F = self._reaction(context)
        return None if F is None else self.reading_at_tcp(context, raw_reading(F))[:6]

    def signal(self, context) -> np.ndarray | None:
        """The sensor-frame reading the sensor samples (6,), before bias, noise and faults:
        raw_reading of the reaction, or, when filtered, of the filtered reaction (the tool's
        weight still in it); None before the plant's first step."""
        F = self._reaction(context)
        if F is None:
            return None
        if self._filtered:
            F = self.filtered_reaction(context, F)
        return raw_reading(F)

    def reading_at_tcp(self, context, raw_So_S) -> np.ndarray:
        """[F_Tc_B; F_So_S] (12,) of a raw sensor-frame reading (raw_reading, with whatever
        bias and noise it carries) at the current body poses: the tool's weight removed, then
        shifted to the tcp and re-expressed in base. The gravity compensation and the frames
        move with the arm, slowly next to the filter: applied to the filtered reading as to
        the raw one."""
        R_WS, p_WS, R_WB, p_WTc, p_WCm = self._frames(context)
        out = np.empty(12)
        _reading_at_tcp(
            np.asarray(raw_So_S, float),
            R_WS,
            p_WS,
            R_WB,
            p_WTc,
            np.array(p_WCm, float).reshape(-1, 3),
            self._masses,
            self._g_W,
            out,
        )
        return out

    def _frames(self, context):
        """(R_WS, p_WS, R_WB, p_WTc, p_WCm) at the current body poses, from the state port
        through the owned context."""
        plant, kin = self._plant, self._kinematics
        plant.SetPositionsAndVelocities(kin, self._plant_state_port.Eval(context))
        poses = {i: plant.EvalBodyPoseInWorld(kin, body) for i, body in self._pose_bodies}
        X_WS = poses[self._child_index] @ self._X_CJc
        p_WTc = (poses[self._tcp_body] @ self._X_BodyTc).translation()
        R_WB = poses[self._base_body].rotation().matrix() @ self._R_BodyB
        p_WCm = [poses[b] @ p for b, p in zip(self._tool, self._p_BoCm)]
        return X_WS.rotation().matrix(), X_WS.translation(), R_WB, p_WTc, p_WCm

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

    def carry_sample(self, context, signal) -> None:
        """Takes the sample due at the context's time from `signal` (6,, another sensor's
        `signal`) instead of the plant: a loop started in contact (closed_loop.hand_over) carries
        the reading its predecessor ended on, which the fresh plant cannot give before its first
        step. The sample gets this sensor's own noise and faults, as any other."""
        states = self._sample(self._states(context), context, np.asarray(signal, float))
        for index, x in zip(self._state_groups, states):
            context.get_mutable_discrete_state(index).SetFromVector(x)

    def _direct(self, context) -> np.ndarray:
        """[F_Tc_B; F_So_S] of the direct variant: the current reading with the bias; before
        the plant's first step the bias alone."""
        F = self._reaction(context)
        if F is not None:
            return self.reading_at_tcp(context, raw_reading(F) + self._bias)
        R_WS, p_WS, R_WB, p_WTc, _ = self._frames(context)
        return np.concatenate([sensor_reading_at_tcp(self._bias, R_WS, p_WS, R_WB, p_WTc), self._bias])

    def _latest(self, context) -> np.ndarray:
        return self._sample_cache.Eval(context)

    def _states(self, context) -> list:
        """[SensorFaults' vector, the last good [F_Tc_B; F_So_S], the filtered noise's state]."""
        return [context.get_discrete_state(i).value() for i in self._state_groups]

    def _sample(self, states, context, signal: np.ndarray | None) -> list:
        """The states after the sample due at the context's time reads `signal` (None: no
        reading yet)."""
        x, reading = states[0].copy(), states[1]
        k = sample_index(context.get_time(), self._period)
        x[_K] = k
        out = [None, reading]
        if self._filtered:
            out.append(states[2])
            if signal is not None:
                noise, out[2] = self._noise.step(states[2], np.random.default_rng([self._seed, k, 2]))
                signal = signal + noise
        out[0] = x = self._faults.update(x, signal)
        if x[_VALID]:
            out[1] = self.reading_at_tcp(context, x[_OUT])
        return out

    def _calc_latest_sample(self, context, value):
        states = self._states(context)
        if sample_due(context.get_time(), self._period, states[0][_K]):
            states = self._sample(states, context, self.signal(context))
        value.set_value(np.concatenate(states))

    def _update_sample(self, context, state):
        latest = self._latest(context)
        offset = 0
        for index in self._state_groups:
            v = state.get_mutable_discrete_state().get_mutable_vector(index)
            v.SetFromVector(latest[offset : offset + v.size()])
            offset += v.size()
