"""The polishing station: a UR arm (UR16e by default), wrist F/T sensor, spindle, felt wheel and
workpiece as one MultibodyPlant + SceneGraph, built from a Scenario.

Layout (models/scenarios/nominal.yaml): the scenario's `directives` add the robot and the
tool and weld them (`world` <- `ur16e::base` <- ... `ur16e::tool0` <- `tool::ft_sensor`);
`ur16e` is the arm's model instance whatever `station.robot` selects (ur16e, ur10e, ur5e):
the station loads that robot's URDF into it (select_robot), so every scenario file names
the same frames;
the workpiece is placed from the `workpiece` and `perturbation` sections, because its pose
is what a perturbed environment changes. The felt wheel's contact properties come from the
scenario's `wheel` section (scaled by `perturbation.modulus_scale`).

Frames: `base` (the UR controller's base frame, welded at the world origin, so B == W),
`tool0` (the flange), `tcp` (the wheel rim's lowest point; z from the wheel centre to the
contact point, x along the spin axis; R_tool0_tcp = I). The plate's top-surface frame S has
z along the outward normal.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    HalfSpace,
    Mesh,
    ProximityProperties,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import (
    AddModel,
    AddWeld,
    ModelDirective,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    FixedOffsetFrame,
    Frame,
    JacobianWrtVariable,
    JointActuatorIndex,
    ModelInstanceIndex,
    PdControllerGains,
    RigidBody,
    WeldJoint,
)
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder

from drake_polish.errors import InputError
from drake_polish.scenario import MODELS_DIR, ROBOTS, Scenario, package_path, robot_url
from drake_polish.sim.felt_mount import (
    MountParameters,
    add_felt_mount,
    connect_mount_set_point,
    mount_parameters,
)
from drake_polish.sim.surface import TopSurface, load_workpiece_mesh

PACKAGE_XML = MODELS_DIR / "package.xml"
# The arm's model instance, whichever robot station.robot selects (see select_robot).
ARM_MODEL = "ur16e"
TOOL_MODEL = "tool"
WORKPIECE_URL = "package://drake_polish/workpiece/workpiece.sdf"
ARM_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
# Height of the wheel above the plate centre in q_home.
HOME_CLEARANCE = 0.010
# A UR "elbow up, wrist down" posture reaching in front of the base (+x): the IK seed.
_HOME_SEED = np.array([np.pi, -1.3, 1.8, -2.07, -np.pi / 2, np.pi / 2])
ALUMINIUM_FRICTION = 0.5  # plate side; the wheel's own contact friction is zero

# Drake warns about every rigid HalfSpace when a context of the diagram is created, because
# its deformable-contact engine cannot use half spaces. The station has no deformable body,
# so no deformable contact is ever computed and the warning says nothing to a user of this
# project. Exactly that message is dropped (a filter on pydrake's "drake" logger, installed
# when a station with a half-space plate is built); every other Drake message still passes.
HALF_SPACE_DEFORMABLE_WARNING = (
    "Rigid (non-deformable) half spaces are not currently supported for "
    "deformable contact; registration is allowed, but no contact data will "
    "be reported."
)


class _HalfSpaceDeformableWarningFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.getMessage() != HALF_SPACE_DEFORMABLE_WARNING


_HALF_SPACE_FILTER = _HalfSpaceDeformableWarningFilter()


def silence_half_space_warning() -> None:
    """Installs the filter of HALF_SPACE_DEFORMABLE_WARNING on the "drake" logger (once)."""
    logger = logging.getLogger("drake")
    if _HALF_SPACE_FILTER not in logger.filters:
        logger.addFilter(_HALF_SPACE_FILTER)


@dataclass
class Station:
    """A handle on the built (finalized) station. All poses in `base` (== world)."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ModelInstanceIndex
    base_frame: Frame
    tool0_frame: Frame
    tcp_frame: Frame
    ft_joint: WeldJoint  # parent tool0, child the F/T sensor body
    wheel_body: RigidBody
    tool_bodies: list  # bodies carried by the sensor (its own included): gravity compensation
    X_BS: RigidTransform  # plate top surface after perturbation; z the outward normal
    q_home: np.ndarray  # (6,) the wheel HOME_CLEARANCE above the plate centre, tcp z = -n
    # Extras for the physics systems (FtSensor, WheelFriction) and reports.
    tool: ModelInstanceIndex = None
    workpiece: ModelInstanceIndex = None
    plate_body: RigidBody = None
    wheel_geometry_ids: list = field(default_factory=list)
    wheel_radius: float = 0.0125
    wheel_width: float = 0.026
    friction_coefficient: float = 0.5  # wheel.friction_coefficient * perturbation.friction_scale
    spindle_rpm: float = 2000.0
    hydroelastic_modulus: float = 1.25e6  # wheel modulus * perturbation.modulus_scale
    X_BS_nominal: RigidTransform = None
    # The viscoelastic felt mount / runout (scenario.felt, scenario.runout; None when off).
    # With a mount the felt body moves on prismatic stages; `wheel_frame` is the wheel
    # centre fixed to the hub (the felt's centre when the mount is undeformed), tcp_frame a
    # hub-fixed tcp, and the controller's model (control_plant, control_tcp_frame) is the
    # rigid tool a UR controller knows. Without a mount these are the plant's own.
    mount: MountParameters | None = None
    wheel_frame: Frame = None
    control_plant: MultibodyPlant = None
    control_tcp_frame: Frame = None
    builder: DiagramBuilder = None
    # The mount's set-point source (felt_mount.connect_mount_set_point); with runout the
    # spindle's angle is its state, which closed_loop.hand_over carries.
    mount_set_point: object = None
    # A mesh workpiece's top surface in S (sim.surface.TopSurface); None for the plate.
    surface: object = None

    @property
    def n_B(self) -> np.ndarray:
        """The plate's outward unit normal in base (a copy: col() is a view into the
        temporary RotationMatrix)."""
        return np.array(self.X_BS.rotation().col(2), float)

    def X_BT_home(self, clearance: float = HOME_CLEARANCE) -> RigidTransform:
        """The tcp pose `clearance` above the plate centre, tcp z = -n, tcp x = plate x."""
        return self.X_BS @ RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.0, 0.0, clearance])

    def depth(self, context_plant) -> float:
        """How far the wheel's lowest point is below the plate surface (> 0 in contact), from
        the kinematics. The lowest point of a cylinder (axis a, radius r, half width h) along
        -n lies h |a.n| + r sqrt(1 - (a.n)^2) below its centre: the rim's lowest point when
        the spin axis is parallel to the plate, an edge when it is tilted."""
        if self.mount is None:
            X_WW = self.plant.EvalBodyPoseInWorld(context_plant, self.wheel_body)
        else:  # the hub's nominal rim: the kinematic depth a press commands
            X_WW = self.wheel_frame.CalcPoseInWorld(context_plant)
        X_SW = self.X_BS.inverse() @ X_WW
        a_n = X_SW.rotation().matrix()[2, 0]  # the spin axis (wheel x) along the normal
        reach = 0.5 * self.wheel_width * abs(a_n) + self.wheel_radius * np.sqrt(max(0.0, 1.0 - a_n * a_n))
        return reach - X_SW.translation()[2]


def default_directives() -> list:
    """Robot at the world origin, tool on the flange (used when a scenario has none)."""
    return [
        ModelDirective(add_model=AddModel(name=ARM_MODEL, file=robot_url(ROBOTS[0]))),
        ModelDirective(add_weld=AddWeld(parent="world", child=f"{ARM_MODEL}::base")),
        ModelDirective(add_model=AddModel(name=TOOL_MODEL, file="package://drake_polish/tool/tool.sdf")),
        ModelDirective(add_weld=AddWeld(parent=f"{ARM_MODEL}::tool0", child=f"{TOOL_MODEL}::ft_sensor")),
    ]


def select_robot(directives: list, robot: str) -> list:
    """The directives with the arm (the model instance ARM_MODEL) loaded from `robot`'s URDF.

    The directive adding ARM_MODEL from the default robot's URDF (as every scenario file
    and default_directives do) gets `robot`'s; nothing else changes (the instance name, the
    welds). Directives that add the arm from any other file, or not at top level, are kept
    as they are for the default robot, and are an error (naming station.robot) for another
    robot unless they add that robot's own file. Returns new directives; the scenario's
    own are not modified.
    """
    default_url = robot_url(ROBOTS[0])
    out, found = [], False
    for directive in directives:
        add = directive.add_model
        if add is not None and add.name == ARM_MODEL:
            found = True
            if add.file != robot_url(robot) and robot != ROBOTS[0]:
                if add.file != default_url:
                    raise InputError(
                        "scenario",
                        f"{robot!r} cannot replace the arm the directives add from {add.file}"
                        f" (only the default {default_url})",
                        key="station.robot",
                    )
                directive = copy.deepcopy(directive)
                directive.add_model.file = robot_url(robot)
        out.append(directive)
    if not found and robot != ROBOTS[0]:
        raise InputError(
            "scenario",
            f"{robot!r} needs the directives to add the arm (model '{ARM_MODEL}') with add_model",
            key="station.robot",
        )
    return out


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves package://drake_polish/ to models/ (and nothing remote)."""
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
    return parser


def perturbed_surface_pose(scenario: Scenario) -> tuple[RigidTransform, RigidTransform]:
    """(X_BS_nominal, X_BS): the plate's top surface before and after the perturbation.

    The perturbation acts in the nominal surface frame: shift by lateral_shift in its x, y and
    by normal_offset along its normal, then tilt about the shifted point's x and y axes.
    """
    wp, pert = scenario.workpiece, scenario.perturbation
    X_nominal = RigidTransform(RollPitchYaw(wp.rpy_BS), np.asarray(wp.p_BS, float))
    shift = RigidTransform([pert.lateral_shift[0], pert.lateral_shift[1], pert.normal_offset])
    tilt = RigidTransform(RollPitchYaw(pert.tilt[0], pert.tilt[1], 0.0), np.zeros(3))
    return X_nominal, X_nominal @ shift @ tilt


def wheel_proximity_properties(scenario: Scenario, modulus: float | None = None) -> ProximityProperties:
    """Compliant hydroelastic felt with zero contact friction (WheelFriction applies it).
    modulus: the felt's modulus (Pa) when a felt mount sets it; None: the scenario's."""
    w = scenario.wheel
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(
        resolution_hint=w.resolution_hint,
        hydroelastic_modulus=(
            w.hydroelastic_modulus * scenario.perturbation.modulus_scale if modulus is None else modulus
        ),
        properties=props,
    )
    AddContactMaterial(dissipation=w.hunt_crossley_dissipation, friction=CoulombFriction(0.0, 0.0), properties=props)
    return props


def add_station(
    builder: DiagramBuilder, scenario: Scenario, *, joint_pd_gains: tuple | None = None, finalize: bool = True
) -> Station:
    """Adds the station's MultibodyPlant and SceneGraph to `builder`.

    joint_pd_gains: optional (kp[6], kd[6]) to make the arm's actuators PD-controlled by
    the plant (implicit in SAP-based approximations such as `lagged`); the plant then has a
    desired-state input port for the arm. None (default) leaves them torque actuated.
    finalize: False lets a caller add more before the plant is finalized (then call
    `finish_station`).
    """
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    parser = make_parser(plant)
    directives = select_robot(scenario.directives or default_directives(), scenario.station.robot)
    try:
        ProcessModelDirectives(ModelDirectives(directives=directives), plant, parser)
    except Exception as err:
        raise InputError("scenario", f"directives: {' '.join(str(err).split())}", key="directives") from None
    for name in (ARM_MODEL, TOOL_MODEL):
        if not plant.HasModelInstanceNamed(name):
            raise InputError("scenario", f"directives must add a model named '{name}'", key="directives")
    arm = plant.GetModelInstanceByName(ARM_MODEL)
    tool = plant.GetModelInstanceByName(TOOL_MODEL)

    wheel_body = plant.GetBodyByName("wheel", tool)
    wheel_geometry_ids = list(plant.GetCollisionGeometriesForBody(wheel_body))
    mount = mount_parameters(scenario)
    props = wheel_proximity_properties(scenario, modulus=None if mount is None else mount.modulus)
    for gid in wheel_geometry_ids:
        scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)

    X_BS_nominal, X_BS = perturbed_surface_pose(scenario)
    workpiece, surface = _add_workpiece(plant, parser, scenario, X_BS_nominal, X_BS)

    if joint_pd_gains is not None:
        kp, kd = (np.broadcast_to(np.asarray(g, float), (6,)) for g in joint_pd_gains)
        for i, name in enumerate(ARM_JOINTS):
            joint = plant.GetJointByName(name, arm)
            (actuator_index,) = [
                JointActuatorIndex(a)
                for a in range(plant.num_actuators())
                if plant.get_joint_actuator(JointActuatorIndex(a)).joint().index() == joint.index()
            ]
            plant.get_joint_actuator(actuator_index).set_controller_gains(PdControllerGains(p=kp[i], d=kd[i]))

    tcp_frame = plant.GetFrameByName("tcp", tool)
    wheel_frame = wheel_body.body_frame()
    if mount is not None:
        X_WT = tcp_frame.GetFixedPoseInBodyFrame()
        wheel_frame = add_felt_mount(plant, tool, wheel_body, mount)
        tcp_frame = plant.AddFrame(FixedOffsetFrame("tcp_nominal", wheel_frame, X_WT))
    station = Station(
        plant=plant,
        scene_graph=scene_graph,
        arm=arm,
        base_frame=plant.GetFrameByName("base", arm),
        tool0_frame=plant.GetFrameByName("tool0", arm),
        tcp_frame=tcp_frame,
        ft_joint=None,
        wheel_body=wheel_body,
        tool_bodies=[],
        X_BS=X_BS,
        q_home=None,
        tool=tool,
        workpiece=workpiece,
        plate_body=plant.GetBodyByName("plate", workpiece),
        wheel_geometry_ids=wheel_geometry_ids,
        wheel_radius=scenario.wheel.radius,
        wheel_width=scenario.wheel.width,
        friction_coefficient=scenario.wheel.friction_coefficient * scenario.perturbation.friction_scale,
        spindle_rpm=scenario.wheel.spindle_rpm,
        hydroelastic_modulus=scenario.wheel.hydroelastic_modulus * scenario.perturbation.modulus_scale,
        X_BS_nominal=X_BS_nominal,
        mount=mount,
        wheel_frame=wheel_frame,
        builder=builder,
        surface=surface,
    )
    if mount is not None:
        station.control_plant, station.control_tcp_frame = _rigid_tool_plant(scenario, directives)
        station.hydroelastic_modulus = mount.modulus
    else:
        station.control_plant, station.control_tcp_frame = plant, tcp_frame
    if finalize:
        finish_station(station)
    return station


def finish_station(station: Station) -> Station:
    """Finalizes the plant and fills in what needs a finalized plant (F/T weld, home pose)."""
    plant = station.plant
    if not plant.is_finalized():
        plant.Finalize()
    sensor_body = plant.GetBodyByName("ft_sensor", station.tool)
    (ft_joint,) = [
        plant.get_joint(j)
        for j in plant.GetJointIndices()
        if plant.get_joint(j).child_body().index() == sensor_body.index()
    ]
    if (
        not isinstance(ft_joint, WeldJoint)
        or ft_joint.frame_on_parent().body().index() != station.tool0_frame.body().index()
    ):
        raise InputError("scenario", "the F/T sensor must be welded to ur16e::tool0", key="directives")
    station.ft_joint = ft_joint
    station.tool_bodies = bodies_outboard_of(plant, ft_joint)
    X_BB = plant.CalcRelativeTransform(plant.CreateDefaultContext(), plant.world_frame(), station.base_frame)
    if not X_BB.IsNearlyIdentity(1e-12):
        raise InputError("scenario", "ur16e::base must be welded at the world origin (B == W)", key="directives")
    try:
        station.q_home = tcp_ik(station, station.X_BT_home(), _HOME_SEED)
    except RuntimeError as err:  # a workpiece placed beyond this arm's reach
        raise InputError(
            "scenario",
            f"the workpiece is out of the arm's reach (station.robot; the tcp above the part's centre): {err}",
            key="workpiece.p_BS",
        ) from None
    plant.SetDefaultPositions(station.arm, station.q_home)
    if station.mount is not None and station.builder is not None:
        station.mount_set_point = connect_mount_set_point(station.builder, plant, station.tool, station.mount)
    return station


def _rigid_tool_plant(scenario: Scenario, directives) -> tuple:
    """The robot with the rigid nominal tool (no felt mount, no workpiece): the model a UR
    controller computes with. Returns (finalized plant, its tcp frame)."""
    plant = MultibodyPlant(scenario.plant_config.time_step)
    ProcessModelDirectives(ModelDirectives(directives=directives), plant, make_parser(plant))
    plant.Finalize()
    return plant, plant.GetFrameByName("tcp", plant.GetModelInstanceByName(TOOL_MODEL))


def bodies_outboard_of(plant: MultibodyPlant, joint) -> list:
    """The bodies whose path to the world passes through `joint` (its child included): for
    the sensor weld, every body whose weight the F/T sensor carries."""
    parent_joint = {plant.get_joint(j).child_body().index(): plant.get_joint(j) for j in plant.GetJointIndices()}
    out = []
    for b in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(b))
        index = body.index()
        while index in parent_joint:
            j = parent_joint[index]
            if j.index() == joint.index():
                out.append(body)
                break
            index = j.parent_body().index()
    return out


def _add_workpiece(plant, parser, scenario, X_BS_nominal, X_BS) -> tuple[ModelInstanceIndex, TopSurface | None]:
    """The workpiece welded at X_BS on its table welded at X_BS_nominal: the plate (a half
    space or a box) or workpiece.mesh (a rigid hydroelastic Mesh, its top surface returned)."""
    (workpiece,) = parser.AddModels(url=WORKPIECE_URL)
    plate = plant.GetBodyByName("plate", workpiece)
    table = plant.GetBodyByName("table", workpiece)
    wp = scenario.workpiece
    size = np.asarray(wp.size, float)
    props = ProximityProperties()
    AddRigidHydroelasticProperties(properties=props)
    AddContactMaterial(friction=CoulombFriction(ALUMINIUM_FRICTION, ALUMINIUM_FRICTION), properties=props)
    colour = np.array([0.78, 0.8, 0.84, 1.0])
    if wp.mesh:
        vertices, triangles = load_workpiece_mesh(wp.mesh)
        path = str(package_path(wp.mesh))
        plant.RegisterVisualGeometry(plate, RigidTransform(), Mesh(path), "plate_visual", colour)
        plant.RegisterCollisionGeometry(plate, RigidTransform(), Mesh(path), "plate_collision", props)
        plant.WeldFrames(plant.world_frame(), plate.body_frame(), X_BS)
        plant.WeldFrames(
            plant.world_frame(), table.body_frame(), X_BS_nominal @ RigidTransform([0, 0, vertices[:, 2].min()])
        )
        return workpiece, TopSurface(vertices, triangles)
    # The plate is welded, so its inertia (nominal, in the SDF) plays no part.
    X_PG = RigidTransform([0.0, 0.0, -size[2] / 2])
    plant.RegisterVisualGeometry(plate, X_PG, Box(*size), "plate_visual", colour)
    if wp.use_half_space:
        # HalfSpace: outward normal +z through the frame origin, i.e. the top surface.
        silence_half_space_warning()
        plant.RegisterCollisionGeometry(plate, RigidTransform(), HalfSpace(), "plate_collision", props)
    else:
        plant.RegisterCollisionGeometry(plate, X_PG, Box(*size), "plate_collision", props)
    plant.WeldFrames(plant.world_frame(), plate.body_frame(), X_BS)
    plant.WeldFrames(plant.world_frame(), table.body_frame(), X_BS_nominal @ RigidTransform([0.0, 0.0, -size[2]]))
    return workpiece, None


def tcp_ik(
    station: Station,
    X_BT_desired: RigidTransform,
    q_guess,
    position_tolerance: float = 1e-7,
    angle_tolerance: float = 1e-7,
) -> np.ndarray:
    """Arm joint angles (6,) putting the tcp at X_BT_desired, near q_guess (each angle within
    pi of its guess, the branch a UR controller would pick).

    A nonlinear program (pydrake InverseKinematics) finds the branch; Newton steps on the
    tcp Jacobian then make it exact (the program's orientation constraint alone is only good
    to ~1e-4 rad). Raises RuntimeError if the pose is out of reach.
    """
    plant = station.plant
    q_guess = np.asarray(q_guess, float)
    context = plant.CreateDefaultContext()
    q_full = plant.GetPositions(context)
    plant.SetPositionsInArray(station.arm, q_guess, q_full)

    ik = InverseKinematics(plant, context)
    q = ik.q()
    tol = np.full(3, 1e-5)
    ik.AddPositionConstraint(
        station.tcp_frame,
        np.zeros(3),
        station.base_frame,
        X_BT_desired.translation() - tol,
        X_BT_desired.translation() + tol,
    )
    ik.AddOrientationConstraint(station.base_frame, X_BT_desired.rotation(), station.tcp_frame, RotationMatrix(), 1e-3)
    prog = ik.get_mutable_prog()
    prog.AddQuadraticErrorCost(np.eye(len(q_full)), q_full, q)
    result = Solve(prog, q_full)
    if result.is_success():
        q_arm = plant.GetPositionsFromArray(station.arm, result.GetSolution(q))
    else:
        q_arm = q_guess.copy()  # let Newton try from the guess
    q_arm = q_guess + np.mod(q_arm - q_guess + np.pi, 2 * np.pi) - np.pi
    arm_v = plant.GetVelocitiesFromArray(station.arm, np.arange(plant.num_velocities(), dtype=float)).astype(int)
    for _ in range(50):
        plant.SetPositions(context, station.arm, q_arm)
        X_BT = plant.CalcRelativeTransform(context, station.base_frame, station.tcp_frame)
        e_p = X_BT_desired.translation() - X_BT.translation()
        e_w = (X_BT_desired.rotation() @ X_BT.rotation().inverse()).ToAngleAxis()
        e_w = e_w.axis() * e_w.angle()
        if np.linalg.norm(e_p) < position_tolerance and np.linalg.norm(e_w) < angle_tolerance:
            return q_arm
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, station.tcp_frame, np.zeros(3), station.base_frame, station.base_frame
        )[:, arm_v]
        # Damped least squares: robust near singularities, exact (Newton) away from them.
        e = np.concatenate([e_w, e_p])
        q_arm = q_arm + J.T @ np.linalg.solve(J @ J.T + 1e-10 * np.eye(6), e)
    raise RuntimeError(
        f"tcp_ik: no joint solution for the tcp at {X_BT_desired.translation()} "
        f"(residual {np.linalg.norm(e_p):.2e} m, {np.linalg.norm(e_w):.2e} rad)"
    )


def arm_positions(station: Station, plant_context) -> np.ndarray:
    return station.plant.GetPositions(plant_context, station.arm)


def with_overrides(scenario: Scenario, **sections) -> Scenario:
    """A copy of `scenario` with some sections' fields replaced, e.g.
    with_overrides(s, wheel={"resolution_hint": 0.002})."""
    out = dataclasses.replace(scenario)
    for name, values in sections.items():
        setattr(out, name, dataclasses.replace(getattr(scenario, name), **values))
    return out
