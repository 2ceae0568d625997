"""Scenario: every configuration of a run, as dataclasses loaded by pydrake's yaml_load_typed.

Follows the idiom of the manipulation course's `Scenario` (manipulation/station.py):
`random_seed`, `plant_config`, `simulator_config`, `directives` lay out the robot and tool;
the project's own sections follow. A file is loaded first and a YAML string second, so one
key can be overridden on the command line (`--set "sensor: {rate_hz: 100}"`).

Units are SI (m, rad, s, N, N m); poses are in the `base` frame unless a name says otherwise;
wrenches are [fx, fy, fz, tx, ty, tz].
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field types.

import dataclasses
import math
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.yaml import yaml_dump, yaml_dump_typed, yaml_load, yaml_load_typed
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig

from drake_polish.errors import InputError
from drake_polish.fileio import write_text

# The robot and scene models ship inside the package (drake_polish/models/, package data), so
# an installed drake_polish finds them wherever it runs; the checkout's top-level models/ is a
# link to the same directory.
MODELS_DIR = Path(__file__).resolve().parent / "models"
SCENARIOS_DIR = MODELS_DIR / "scenarios"
NOMINAL_SCENARIO = SCENARIOS_DIR / "nominal.yaml"
# A packaged scenario named by URL (as Drake names the package's models), so that a run
# directory recording it holds no path of the checkout it ran in and resumes from any other.
PACKAGE_URL = "package://drake_polish/"
# A short approach, as a scenario override, for smoke runs (tests, `bench --quick`): 4 mm above
# the skill's start pose (still above the datasets' highest plate, +2 mm) at 10 mm/s, 0.9 s with
# the settle instead of the default 2.5 s. Every new environment in a process simulates its
# approach, which at the default costs more than a smoke run's passes.
SHORT_APPROACH = "{approach: {clearance: 0.004, speed: 0.01}}"


def packaged_scenario_url(name: str) -> str:
    """The URL of the packaged scenario `name` (e.g. "realistic.yaml")."""
    return f"{PACKAGE_URL}{SCENARIOS_DIR.relative_to(MODELS_DIR).as_posix()}/{name}"


def package_path(filename: str | os.PathLike) -> Path:
    """The file of a package://drake_polish/ URL (a scenario, a workpiece mesh), or the path
    as given."""
    name = os.fspath(filename)
    if name.startswith(PACKAGE_URL):
        return MODELS_DIR / name[len(PACKAGE_URL) :]
    return Path(name)


# The arms the station can carry (station.robot), each a URDF models/<robot>/<robot>.urdf
# (see models/README.md). The first is the default.
ROBOTS = ("ur16e", "ur10e", "ur5e")


def robot_url(robot: str) -> str:
    """The package URL of `robot`'s URDF (one of ROBOTS)."""
    return f"{PACKAGE_URL}{robot}/{robot}.urdf"


@dataclass
class StationConfig:
    """The station's arm (issue 29 item 4).

    robot: one of ROBOTS. The directives add the arm as the model instance `ur16e` whatever
    the robot (that instance name is the arm's in every scenario file and recorded run, and
    the welds name `ur16e::base`, `ur16e::tool0`); the station loads this robot's URDF into
    that instance (drake_polish.sim.station.select_robot)."""

    robot: str = ROBOTS[0]


@dataclass
class WheelConfig:
    """The MiSUMi-like felt wheel: a compliant hydroelastic cylinder that does not spin
    physically; its sliding friction is applied by WheelFriction (see DESIGN.md)."""

    radius: float = 0.0125
    width: float = 0.026
    hydroelastic_modulus: float = 1.25e6  # Pa; calibrated in models/tool/README.md (22 N at 1.25 mm)
    resolution_hint: float = 0.001  # m
    hunt_crossley_dissipation: float = 5.0  # s/m
    friction_coefficient: float = 0.5  # felt on aluminium with paste, applied by WheelFriction
    spindle_rpm: float = 2000.0


@dataclass
class FeltConfig:
    """Viscoelastic felt (issue 19; drake_polish.sim.felt_mount): one or two Kelvin-Voigt
    stages in series with the hydroelastic felt, each a prismatic joint along the wheel's
    radial axis with implicit PD stiffness and damping. Their values are derived so that a
    step indentation to calibration_depth gives F(0+) / F(long) = modulus_ratio, relaxes with
    the given relaxation times and shares, and keeps the long-term force calibration_force
    (the felt's modulus rises to modulus_ratio x wheel.hydroelastic_modulus). Off by default."""

    enabled: bool = False
    modulus_ratio: float = 2.0  # instantaneous / long-term
    relaxation_times: typing.List[float] = field(default_factory=lambda: [0.15, 10.0])  # s, fast first
    relaxation_shares: typing.List[float] = field(default_factory=lambda: [0.5, 0.5])  # of F(0+) - F(long)
    calibration_depth: float = 0.00125  # m
    calibration_force: float = 21.86  # N: the ideal felt at calibration_depth (models/tool/README.md)
    stage_mass: float = 0.002  # kg, the body between two stages


@dataclass
class RunoutConfig:
    """Wheel runout (issue 19): an eccentricity rotating at the spindle frequency moves the
    felt's centre radially, e cos(2 pi f t + phase), as the felt mount's moving set point
    (Drake's Sine). Without the felt dynamics one stiff stage carries it. Off by default."""

    enabled: bool = False
    eccentricity: float = 5e-5  # m
    phase: float = 0.0  # rad
    mount_stiffness: float = 1e6  # N/m, the stage used when felt.enabled is false


@dataclass
class WorkpieceConfig:
    """The workpiece (rigid hydroelastic) on its table, posed in `base`: the aluminium plate,
    or a closed triangle mesh (`mesh`) given in the plate's surface frame S (drake_polish.sim.
    surface: origin on the top surface, z its outward normal there)."""

    # The surface frame S in `base`: the plate's top-surface centre, and its roll-pitch-yaw.
    p_BS: typing.List[float] = field(default_factory=lambda: [0.55, 0.0, 0.10])
    rpy_BS: typing.List[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    size: typing.List[float] = field(default_factory=lambda: [0.30, 0.20, 0.012])
    # A half space is about 3x cheaper than a box and identical for a wheel that stays
    # inside the plate's outline.
    use_half_space: bool = True
    # A Wavefront OBJ in S (m): a package://drake_polish/ URL (the shipped
    # workpiece/curved_convex.obj, curved_concave.obj, freeform.obj) or a path, relative to
    # the scenario file that names it. Empty: the plate (size, use_half_space).
    mesh: str = ""


@dataclass
class PerturbationConfig:
    """How this environment differs from the nominal one (the paper's uncertainty in the
    workpiece's pose relative to robot and tool)."""

    normal_offset: float = 0.0  # m, along the plate normal (+ raises the plate)
    tilt: typing.List[float] = field(default_factory=lambda: [0.0, 0.0])  # rad about x, y
    lateral_shift: typing.List[float] = field(default_factory=lambda: [0.0, 0.0])  # m in x, y
    modulus_scale: float = 1.0
    friction_scale: float = 1.0


# The kinds of injectable F/T sensor faults (SensorFaultConfig.kind), in the order of the
# FtSensor's `fault_counts` output.
SENSOR_FAULT_KINDS = ("dropout", "spike", "bias_drift", "noise", "frozen")


@dataclass
class SensorFaultConfig:
    """One injected F/T sensor fault, active for the samples taken in [start, start + duration).

    kind: dropout (samples missing: the output holds the last good value, flagged invalid),
      spike (`magnitude` added to one sample every `interval` s, the first at `start`; a
      spike the sensor's plausibility check catches is flagged and held), bias_drift (a bias
      growing at `magnitude` per s over the span; it stays at its end value afterwards, as a
      drifted sensor does until it is tared again), noise (extra Gaussian noise of standard
      deviation `magnitude`), frozen (the sensor repeats its last reading; its sample
      counter stops, so the samples are flagged invalid and the last good value held).
    magnitude: 6 values [fx, fy, fz, tx, ty, tz] (N, N m; bias_drift N/s, N m/s); unused by
      dropout and frozen.
    """

    kind: str = "dropout"
    start: float = 0.0  # s
    duration: float = 0.0  # s
    magnitude: typing.List[float] = field(default_factory=lambda: [0.0] * 6)
    interval: float = 0.0  # s between spikes; 0: a single spike at `start`


@dataclass
class SensorConfig:
    """The wrist F/T sensor as the skill loop sees it."""

    rate_hz: float = 50.0
    # noise_std, bias, resolution and the faults' magnitudes act in the sensor's own frame at
    # its origin (S: the F/T weld's child frame, z along the tool towards the wheel), where a
    # data sheet gives them; the tcp reading F_Tc_B carries them through the lever arm.
    # noise_std is the standard deviation of the samples the skill loop reads (N, N m).
    noise_std: typing.List[float] = field(default_factory=lambda: [0.0] * 6)
    bias: typing.List[float] = field(default_factory=lambda: [0.0] * 6)
    dropout_probability: float = 0.0
    # Injected faults (see SensorFaultConfig), e.g. --set "sensor: {faults: [{kind: dropout,
    # start: 1.0, duration: 0.2}]}".
    faults: typing.List[SensorFaultConfig] = field(default_factory=list)
    # Plausibility check: a sample whose force differs from the last good one by more than
    # this (N, norm) is flagged as a spike and the last good value held; after
    # `spike_max_rejections` rejections in a row the new level is accepted (a real step).
    spike_threshold: float = 40.0
    spike_max_rejections: int = 3
    # Quantisation step per channel (N, N m; 0 = none), applied to each sample.
    resolution: typing.List[float] = field(default_factory=lambda: [0.0] * 6)
    # The sensor's low-pass filter (Butterworth), evaluated at the plant step before the
    # sampling; order 0 = none (an unfiltered ripple aliases). With a filter the noise is
    # coloured by it, its samples' std still noise_std (sim.systems.ft_filter.NoiseFilter).
    filter_order: int = 0
    filter_cutoff_hz: float = 0.0


@dataclass
class SafetyConfig:
    """What stops a pass (the ForceWatchdog) and bounds the learned coupling (drake_polish.sim.safety).

    The watchdog trips when the normal force exceeds max_normal_force, or would exceed it at
    the next sample by linear extrapolation of the last two; when the contact, once made, is
    lost for longer than max_contact_loss_s; or when the sensor gives no valid sample for
    longer than max_sensor_invalid_s. Tripped, the commanded pose retracts along the plate
    normal by retract_distance at retract_speed, the force feed-forward and coupling are cut.
    """

    enabled: bool = True
    max_normal_force: float = 60.0  # N
    max_contact_loss_s: float = 1.0  # s
    contact_threshold: float = 1.0  # N, below it the wheel counts as out of contact
    max_sensor_invalid_s: float = 0.5  # s
    retract_distance: float = 0.03  # m along the plate normal
    retract_speed: float = 0.05  # m/s
    # Coupling term bounds (units of C, tau^2-scaled m/s^2): Euclidean norm and rate of change.
    # A backstop against a model running away, not a shaping of its output: above the largest
    # training targets measured (|C| 27, 1450 per s near a pass's start, in a quick dataset-1
    # collection). A constant C shifts the DMP's rest point by C / (alpha_p beta_p) = C / 576 m:
    # 40 is a ~70 mm shift.
    max_coupling_norm: float = 40.0
    max_coupling_rate: float = 2000.0  # per s


@dataclass
class ApproachConfig:
    """The approach before the skill (drake_polish.sim.systems.approach): the tcp starts at rest
    `clearance` above the skill's start pose along the plate's nominal normal and descends at
    `speed` while the force feed-forward ramps in with the descent; the descent ends at the
    start pose, or earlier at touch-down (the measured normal force reaches
    touch_down_force_ratio x the skill's expected normal force at s = 1, at least
    touch_down_min_force: the plate is higher than expected); then the tcp is held for
    `settle_time` (the first half ramps the rest of the feed-forward in and lifts the command
    onto the tool's pressed pose) and the skill starts from where the approach ended.
    Disabled: the skill starts at rest at its start pose (in contact), as before."""

    enabled: bool = True
    clearance: float = 0.010  # m above the skill's start pose (> the largest plate error expected)
    speed: float = 0.005  # m/s, the descent
    settle_time: float = 0.5  # s, held before the skill starts
    # Of the skill's expected normal force at s = 1; above 1 by a margin for the descent's
    # damping force (D v = 250 N s/m x 5 mm/s = 1.25 N) and the contact transient, so a plate
    # at its expected height is met at the start pose and only a higher one touches down.
    touch_down_force_ratio: float = 1.15
    touch_down_min_force: float = 2.0  # N


@dataclass
class ControllerConfig:
    """Cartesian impedance controller at the UR16e's 500 Hz control rate."""

    rate_hz: float = 500.0
    translational_stiffness: typing.List[float] = field(default_factory=lambda: [3000.0] * 3)
    # D = 250 N s/m: damping ratio ~0.8 for the tcp's ~5 kg apparent mass (a 5 mm step overshoots
    # ~6 %; 150 overshoots ~25 %); explicit-stable at 2 ms since D * max eig(J M^-1 J^T) * dt ~ 0.5.
    translational_damping: typing.List[float] = field(default_factory=lambda: [250.0] * 3)
    rotational_stiffness: typing.List[float] = field(default_factory=lambda: [150.0] * 3)
    rotational_damping: typing.List[float] = field(default_factory=lambda: [6.0] * 3)
    nullspace_stiffness: float = 20.0
    nullspace_damping: float = 2.0
    # Feed the skill's expected contact force F_expected(s) forward (force part only): the
    # skill's path is the tcp path measured in the demonstration, so without it the spring
    # would need a deflection of F/K (~7 mm) to press.
    force_feedforward: bool = True
    # Feed the desired tcp acceleration forward (M qdd_d) when the source provides one.
    acceleration_feedforward: bool = True
    # Control cycles (1 / rate_hz) the arm applies the controller's torque late (the UR's
    # command latency; physics.connect_torque); 0 = none.
    command_delay_cycles: int = 0


@dataclass
class DemonstratorConfig:
    """The simulated demonstrator: the paper's Fig. 5 pass, strokes across the plate with the
    orientation held constant, impedance in the tangent plane and in orientation, a force PI
    along the plate normal at a desired force that fluctuates within 20-25 N."""

    duration: float = 25.0  # s, the recorded pass
    # s, pressing at the start point before the recording starts. The arm's slow mode as the
    # friction comes on decays with ~0.3 s: after 0.5 s the tcp still crept 42 um per 20 ms
    # (2.1 mm/s) at t = 0, after 2 s 0.9 um. The target coupling assumes a rest start; that
    # creep became a spike of ~10 in C_x, C_y at the first sample (tau^2 a).
    settle_time: float = 2.0
    # Path in the plate's top-surface frame S (x, y in m from the plate centre): it advances
    # from `start` to `end` while stroking across that line with `stroke_amplitude`.
    start: typing.List[float] = field(default_factory=lambda: [-0.08, 0.0])
    end: typing.List[float] = field(default_factory=lambda: [0.08, 0.0])
    stroke_amplitude: float = 0.06  # m, half the stroke length
    n_strokes: int = 8  # strokes (half cycles) over the pass
    ramp_time: float = 1.5  # s, the pass starts and ends at rest
    # Desired normal force: mean + sum_i a_i sin(2 pi f_i t + phi_i), within 20-25 N.
    force_mean: float = 22.5
    force_amplitudes: typing.List[float] = field(default_factory=lambda: [1.5, 1.0])
    force_frequencies: typing.List[float] = field(default_factory=lambda: [0.13, 0.31])  # Hz
    force_phases: typing.List[float] = field(default_factory=lambda: [0.0, 1.0])  # rad
    # Force PI along the normal (direct force control: command = F_d + kp e + ki int e).
    force_kp: float = 0.2  # N/N
    force_ki: float = 6.0  # 1/s
    force_rate_hz: float = 500.0  # the PI's (and its force measurement's) rate
    normal_damping: float = 250.0  # N s/m along the normal (no stiffness there)
    initial_depth: float = 0.0013  # m, the wheel's starting depth in the plate


@dataclass
class SkillConfig:
    """The Cartesian DMP and its loop (drake_polish.dmp; `fit_parameters(config)` maps these
    onto CartesianDmp.fit)."""

    rate_hz: float = 50.0
    n_basis: int = 50
    # Canonical system tau ds/dt = -alpha_s s. 1.0 keeps u = alpha_s s at e^-1 = 0.37 of its
    # start value at t = tau, so a phase-modulated coupling still acts at 37 % gain at the end
    # of a 25 s pass (the common 25/3 would leave 2e-4). s(tau) = 0.37 does not leave the
    # forcing term acting past tau: fit() adds zero-forcing rows beyond tau (hold at goal).
    alpha_s: float = 1.0
    alpha_p: float = 48.0  # beta = alpha / 4 (critically damped)
    alpha_e: float = 48.0
    regularization: float = 1e-8  # ridge, relative to the mean diagonal of the normal matrix
    # Half window (s) of the cubic Savitzky-Golay filter applied to a corrected demonstration
    # before differentiating it for the target coupling (CartesianDmp.target_coupling(
    # smoothing=...)); 0 = none, the exact inverse of the rollout. Only for noisy data.
    target_coupling_smoothing: float = 0.0
    # Samples (at rate_hz) between the coupling model's output and the DMP that uses it.
    # 0: sensor read, coupling computed and DMP stepped in one tick, as a controller on the
    # rig does and as the training data pairs dF[k] with C[k] (systems/sampling.py); n > 0
    # applies C_{k-n} at step k (Drake's DiscreteTimeDelay), e.g. 2, the delay the loop's
    # chain of sampled systems once added.
    coupling_delay_samples: int = 0


@dataclass
class RemovalConfig:
    """The Preston removal map (drake_polish.sim.removal, systems/removal_map.py): dh/dt =
    k_p p v accumulated onto a grid over the plate's outline, in the plate's frame, during
    the skill's closed loop; written as removal.npz beside log.npz."""

    enabled: bool = True
    preston_coefficient: float = 1e-14  # m^2/N (metal polishing with compound: 1e-15 to 1e-13)
    cell_size: float = 0.00025  # m
    # Samples per s; 0: every plant step. 50 Hz agrees with the plant rate on the nominal
    # pass (tests/sim/test_removal_map.py).
    rate_hz: float = 50.0


@dataclass
class Scenario:
    random_seed: int = 0
    plant_config: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.001,
            discrete_contact_approximation="lagged",
            contact_model="hydroelastic_with_fallback",
        )
    )
    simulator_config: SimulatorConfig = field(default_factory=SimulatorConfig)
    directives: typing.List[ModelDirective] = field(default_factory=list)
    station: StationConfig = field(default_factory=StationConfig)
    wheel: WheelConfig = field(default_factory=WheelConfig)
    felt: FeltConfig = field(default_factory=FeltConfig)
    runout: RunoutConfig = field(default_factory=RunoutConfig)
    workpiece: WorkpieceConfig = field(default_factory=WorkpieceConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    skill: SkillConfig = field(default_factory=SkillConfig)
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    removal: RemovalConfig = field(default_factory=RemovalConfig)


def load_scenario(
    filename: str | os.PathLike | None = None, data: str | None = None, defaults: Scenario | None = None
) -> Scenario:
    """Loads a scenario from a YAML file, then overrides from a YAML string.

    Raises InputError naming the file (or "--set") and the problem for a missing file,
    an unknown key, a wrong type or an impossible value.
    """
    result = defaults if defaults is not None else Scenario()
    if filename is not None:
        path = package_path(filename)
        if not path.is_file():
            raise InputError(path, "no such scenario file")
        result = _resolve_mesh(_load_typed(path, path.read_text(), result), path.parent)
        validate_scenario(result, path)
    if data:
        result = _resolve_mesh(_load_typed("--set", data, result), Path.cwd())
        validate_scenario(result, "--set")
    return result


def _resolve_mesh(scenario: Scenario, directory: Path) -> Scenario:
    """A relative workpiece.mesh path made absolute against the directory of the file that
    named it (the working directory for --set), as a path in a file is read."""
    mesh = scenario.workpiece.mesh
    if not mesh or mesh.startswith(PACKAGE_URL) or os.path.isabs(mesh):
        return scenario
    workpiece = dataclasses.replace(scenario.workpiece, mesh=str((directory / mesh).resolve()))
    return dataclasses.replace(scenario, workpiece=workpiece)


def _load_typed(source, text: str, defaults: Scenario) -> Scenario:
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except Exception as err:  # yaml_load_typed raises RuntimeError / ValueError / TypeError
        try:
            raw = yaml_load(data=text)
        except Exception:
            raise InputError(source, f"not valid YAML: {_one_line(err)}") from None
        key = _failing_key(Scenario, raw) if isinstance(raw, dict) else None
        raise InputError(source, _one_line(err), key=key) from None


def _field_types(schema) -> dict:
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    if hasattr(schema, "__fields__"):  # Drake's bound config structs
        return {f.name: f.type for f in schema.__fields__}
    return {}


def _failing_key(schema, raw: dict, prefix: str = ""):
    """The dotted key whose value fails to load, for an error message that names it."""
    types = _field_types(schema)
    for name, value in raw.items():
        key = f"{prefix}{name}"
        if name not in types:
            return key
        sub = types[name]
        sub_fields = _field_types(sub)
        if sub_fields and isinstance(value, dict):
            found = _failing_key(sub, value, key + ".")
            if found:
                return found
            continue
        # A default, or yaml_load_typed cannot construct the probe and every key "fails".
        wrapper = dataclasses.make_dataclass("_Probe", [("v", sub, field(default=None))])
        try:
            yaml_load_typed(schema=wrapper, data=yaml_dump({"v": value}))
        except Exception:
            return key
    return None


def save_scenario(scenario: Scenario, filename: str | os.PathLike) -> None:
    """Writes the scenario as YAML (atomically), so every artefact says how it was made."""
    write_text(filename, scenario_to_yaml(scenario))


# Fields added after runs were recorded, left out of a scenario's YAML while they hold
# their default (scenario_to_yaml): the section `station`, and workpiece.mesh.
_LATE_SECTIONS = ("station",)
_LATE_FIELDS = {"workpiece": ("mesh",)}


def _without(schema, names) -> type:
    """A dataclass with schema's fields but `names`: a dump schema (yaml_dump_typed reads
    only its field names and types; it is never instantiated)."""
    return dataclasses.make_dataclass(
        schema.__name__, [(f.name, f.type) for f in dataclasses.fields(schema) if f.name not in names]
    )


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML, without the late fields (_LATE_SECTIONS, _LATE_FIELDS) that hold
    their defaults, so that the text of a scenario that does not use them is byte for byte
    what it was before they existed: the scenario files, cache identities and `reproduce`
    checks recorded then still match."""
    fields = []
    for f in dataclasses.fields(Scenario):
        value = getattr(scenario, f.name)
        if f.name in _LATE_SECTIONS and value == f.default_factory():
            continue
        late = [n for n in _LATE_FIELDS.get(f.name, ()) if getattr(value, n) == getattr(f.default_factory(), n)]
        fields.append((f.name, _without(f.type, late) if late else f.type))
    return yaml_dump_typed(scenario, schema=dataclasses.make_dataclass("Scenario", fields))


def _one_line(err: Exception) -> str:
    return " ".join(str(err).split())


def _check(cond: bool, source, key: str, problem: str) -> None:
    if not cond:
        raise InputError(source, problem, key=key)


def _finite_list(values, n: int) -> bool:
    return len(values) == n and all(math.isfinite(v) for v in values)


def validate_scenario(s: Scenario, source="scenario") -> None:
    """Physical sanity of the values (types are checked by yaml_load_typed)."""
    pc = s.plant_config
    _check(
        s.station.robot in ROBOTS,
        source,
        "station.robot",
        f"unknown robot {s.station.robot!r} (one of {', '.join(ROBOTS)})",
    )
    _check(pc.time_step > 0, source, "plant_config.time_step", f"must be > 0 (got {pc.time_step})")
    w = s.wheel
    for key in ("radius", "width", "hydroelastic_modulus", "resolution_hint"):
        v = getattr(w, key)
        _check(math.isfinite(v) and v > 0, source, f"wheel.{key}", f"must be > 0 (got {v})")
    _check(w.friction_coefficient >= 0, source, "wheel.friction_coefficient", "must be >= 0")
    _check(w.hunt_crossley_dissipation >= 0, source, "wheel.hunt_crossley_dissipation", "must be >= 0")
    fe = s.felt
    _check(fe.modulus_ratio > 1, source, "felt.modulus_ratio", "must be > 1")
    _check(
        len(fe.relaxation_times) in (1, 2) and min(fe.relaxation_times) > 0,
        source,
        "felt.relaxation_times",
        "must be 1 or 2 times > 0",
    )
    _check(
        len(fe.relaxation_shares) == len(fe.relaxation_times)
        and min(fe.relaxation_shares) > 0
        and abs(sum(fe.relaxation_shares) - 1) < 1e-9,
        source,
        "felt.relaxation_shares",
        "one share > 0 per stage, summing to 1",
    )
    _check(
        fe.calibration_depth > 0 and fe.calibration_force > 0 and fe.stage_mass > 0,
        source,
        "felt.calibration_depth",
        "calibration_depth, calibration_force, stage_mass must be > 0",
    )
    ro = s.runout
    _check(
        ro.eccentricity >= 0 and ro.mount_stiffness > 0,
        source,
        "runout.eccentricity",
        "eccentricity must be >= 0, mount_stiffness > 0",
    )
    wp = s.workpiece
    _check(_finite_list(wp.p_BS, 3), source, "workpiece.p_BS", "must be 3 finite numbers")
    _check(_finite_list(wp.rpy_BS, 3), source, "workpiece.rpy_BS", "must be 3 finite numbers")
    _check(_finite_list(wp.size, 3) and min(wp.size) > 0, source, "workpiece.size", "must be 3 positive numbers")
    if wp.mesh:
        # The file's contents are checked where the station reads it (sim.surface.
        # load_workpiece_mesh): the scenario layer does not import the simulator's.
        mesh = package_path(wp.mesh)
        _check(mesh.is_file(), source, "workpiece.mesh", f"no such mesh file {mesh}")
        _check(mesh.suffix.lower() == ".obj", source, "workpiece.mesh", f"{mesh} is not a Wavefront OBJ (.obj)")
    p = s.perturbation
    _check(_finite_list(p.tilt, 2), source, "perturbation.tilt", "must be 2 finite numbers")
    _check(_finite_list(p.lateral_shift, 2), source, "perturbation.lateral_shift", "must be 2 finite numbers")
    _check(p.modulus_scale > 0, source, "perturbation.modulus_scale", "must be > 0")
    _check(p.friction_scale >= 0, source, "perturbation.friction_scale", "must be >= 0")
    se = s.sensor
    _check(se.rate_hz > 0, source, "sensor.rate_hz", f"must be > 0 (got {se.rate_hz})")
    _check(
        _finite_list(se.noise_std, 6) and min(se.noise_std) >= 0, source, "sensor.noise_std", "must be 6 numbers >= 0"
    )
    _check(_finite_list(se.bias, 6), source, "sensor.bias", "must be 6 finite numbers")
    _check(0 <= se.dropout_probability < 1, source, "sensor.dropout_probability", "must be in [0, 1)")
    _check(
        math.isfinite(se.spike_threshold) and se.spike_threshold > 0, source, "sensor.spike_threshold", "must be > 0"
    )
    _check(se.spike_max_rejections >= 1, source, "sensor.spike_max_rejections", "must be >= 1")
    _check(
        _finite_list(se.resolution, 6) and min(se.resolution) >= 0,
        source,
        "sensor.resolution",
        "must be 6 numbers >= 0",
    )
    _check(se.filter_order >= 0, source, "sensor.filter_order", "must be >= 0")
    _check(
        se.filter_order == 0 or 0 < se.filter_cutoff_hz < 0.5 / pc.time_step,
        source,
        "sensor.filter_cutoff_hz",
        "must be in (0, the plant's Nyquist frequency)",
    )
    for i, fault in enumerate(se.faults):
        key = f"sensor.faults[{i}]"
        _check(
            fault.kind in SENSOR_FAULT_KINDS,
            source,
            f"{key}.kind",
            f"unknown fault kind {fault.kind!r} (one of {', '.join(SENSOR_FAULT_KINDS)})",
        )
        _check(math.isfinite(fault.start) and fault.start >= 0, source, f"{key}.start", "must be >= 0")
        _check(math.isfinite(fault.duration) and fault.duration >= 0, source, f"{key}.duration", "must be >= 0")
        _check(_finite_list(fault.magnitude, 6), source, f"{key}.magnitude", "must be 6 finite numbers")
        _check(math.isfinite(fault.interval) and fault.interval >= 0, source, f"{key}.interval", "must be >= 0")
        _check(
            fault.kind != "noise" or min(fault.magnitude) >= 0,
            source,
            f"{key}.magnitude",
            "a noise standard deviation must be >= 0",
        )
    sa = s.safety
    for key in (
        "max_normal_force",
        "max_contact_loss_s",
        "max_sensor_invalid_s",
        "retract_speed",
        "max_coupling_norm",
        "max_coupling_rate",
    ):
        v = getattr(sa, key)
        _check(not math.isnan(v) and v > 0, source, f"safety.{key}", f"must be > 0 (got {v})")
    _check(
        math.isfinite(sa.contact_threshold) and 0 <= sa.contact_threshold < sa.max_normal_force,
        source,
        "safety.contact_threshold",
        "must be in [0, max_normal_force)",
    )
    _check(
        math.isfinite(sa.retract_distance) and sa.retract_distance >= 0,
        source,
        "safety.retract_distance",
        "must be >= 0",
    )
    ap = s.approach
    for key in ("clearance", "settle_time", "touch_down_min_force"):
        v = getattr(ap, key)
        _check(math.isfinite(v) and v >= 0, source, f"approach.{key}", f"must be >= 0 (got {v})")
    _check(math.isfinite(ap.speed) and ap.speed > 0, source, "approach.speed", f"must be > 0 (got {ap.speed})")
    _check(
        ap.clearance / max(ap.speed, 1e-300) <= 60.0,
        source,
        "approach.clearance",
        f"a descent of {ap.clearance} m at {ap.speed} m/s takes over 60 s",
    )
    _check(
        math.isfinite(ap.touch_down_force_ratio) and ap.touch_down_force_ratio > 0,
        source,
        "approach.touch_down_force_ratio",
        f"must be > 0 (got {ap.touch_down_force_ratio})",
    )
    _check(
        ap.touch_down_min_force < sa.max_normal_force,
        source,
        "approach.touch_down_min_force",
        "must be below safety.max_normal_force",
    )
    c = s.controller
    _check(c.rate_hz > 0, source, "controller.rate_hz", "must be > 0")
    _check(c.command_delay_cycles >= 0, source, "controller.command_delay_cycles", "must be >= 0")
    for key in ("translational_stiffness", "translational_damping", "rotational_stiffness", "rotational_damping"):
        v = getattr(c, key)
        _check(_finite_list(v, 3) and min(v) >= 0, source, f"controller.{key}", "must be 3 numbers >= 0")
    d = s.demonstrator
    _check(d.duration > 0, source, "demonstrator.duration", "must be > 0")
    _check(d.settle_time >= 0, source, "demonstrator.settle_time", "must be >= 0")
    _check(_finite_list(d.start, 2), source, "demonstrator.start", "must be 2 finite numbers")
    _check(_finite_list(d.end, 2), source, "demonstrator.end", "must be 2 finite numbers")
    _check(d.stroke_amplitude >= 0, source, "demonstrator.stroke_amplitude", "must be >= 0")
    _check(d.n_strokes >= 0, source, "demonstrator.n_strokes", "must be >= 0")
    _check(0 <= 2 * d.ramp_time < d.duration, source, "demonstrator.ramp_time", "must be in [0, duration/2)")
    n_f = len(d.force_amplitudes)
    _check(
        len(d.force_frequencies) == n_f and len(d.force_phases) == n_f,
        source,
        "demonstrator.force_amplitudes",
        "force_amplitudes, force_frequencies, force_phases need one length",
    )
    _check(
        d.force_mean - sum(abs(a) for a in d.force_amplitudes) > 0,
        source,
        "demonstrator.force_mean",
        "the desired force must stay > 0",
    )
    _check(d.force_kp >= 0 and d.force_ki >= 0, source, "demonstrator.force_kp", "PI gains must be >= 0")
    _check(d.force_rate_hz > 0, source, "demonstrator.force_rate_hz", "must be > 0")
    _check(d.normal_damping > 0, source, "demonstrator.normal_damping", "must be > 0")
    _check(d.initial_depth >= 0, source, "demonstrator.initial_depth", "must be >= 0")
    k = s.skill
    _check(k.rate_hz > 0, source, "skill.rate_hz", "must be > 0")
    _check(k.n_basis >= 2, source, "skill.n_basis", "must be >= 2")
    _check(k.alpha_s > 0, source, "skill.alpha_s", "must be > 0")
    _check(k.alpha_p > 0, source, "skill.alpha_p", "must be > 0")
    _check(k.alpha_e > 0, source, "skill.alpha_e", "must be > 0")
    _check(k.regularization >= 0, source, "skill.regularization", "must be >= 0")
    _check(k.target_coupling_smoothing >= 0, source, "skill.target_coupling_smoothing", "must be >= 0")
    _check(k.coupling_delay_samples >= 0, source, "skill.coupling_delay_samples", "must be >= 0")
    rm = s.removal
    _check(
        math.isfinite(rm.preston_coefficient) and rm.preston_coefficient >= 0,
        source,
        "removal.preston_coefficient",
        f"must be >= 0 (got {rm.preston_coefficient})",
    )
    _check(
        math.isfinite(rm.cell_size) and 1e-6 <= rm.cell_size <= 0.01,
        source,
        "removal.cell_size",
        f"must be in [1e-6, 0.01] m (got {rm.cell_size})",
    )
    _check(
        math.isfinite(rm.rate_hz) and rm.rate_hz >= 0,
        source,
        "removal.rate_hz",
        f"must be >= 0 (0: every plant step; got {rm.rate_hz})",
    )
