"""WheelFriction: mu * Fn opposite the felt's surface velocity, checked against a physically
spinning wheel simulated at a 0.2 ms step.

The reference wheel spins on a revolute joint with real hydroelastic friction, and has no
Hunt-Crossley dissipation: on a body whose material sweeps through the contact at 2.6 m/s,
that normal-velocity damping law makes the pressure asymmetric (up to 7x on the entering
half, clamped to zero on the leaving half), which at 5 s/m cuts the penetration from 1.25 mm
to 0.83 mm at 22 N and, in the SAP-family solvers, the sliding friction to 0.41 Fn — an
artefact, not felt physics (measured here, see models/tool/README.md). The carriage's
joint damping settles both rigs instead. The model under test runs as production does: still
wheel, 1 ms step, `lagged`, dissipation 5 s/m.
"""

from types import SimpleNamespace

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Cylinder,
    HalfSpace,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_polish.sim.systems.wheel_friction import WheelFriction, felt_friction_force

RADIUS, WIDTH = 0.0125, 0.026
MODULUS = 1.25e6
MU = 0.5
RPM = 2000.0
OMEGA = RPM * 2 * np.pi / 60
PRESS_MASS = 2.24  # kg: carriage + wheel weigh 22 N
G = 9.81
LIFT_DAMPING = 40.0  # N s/m on the carriage, so both rigs settle the same way


def _rig(spinning: bool, time_step: float, approximation: str = "lagged", dissipation: float = 0.0):
    """A wheel (spin axis world x) on a carriage sliding along world z, pressed onto a rigid
    half space by its weight. spinning: the wheel turns on a revolute joint at RPM with real
    hydroelastic friction; otherwise it is welded still, with zero contact friction, and
    WheelFriction applies the felt's friction."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(
            time_step=time_step,
            discrete_contact_approximation=approximation,
            contact_model="hydroelastic_with_fallback",
        ),
        builder,
    )
    plate = plant.AddRigidBody("plate", SpatialInertia.SolidBoxWithMass(1.0, 0.3, 0.2, 0.01))
    plant.WeldFrames(plant.world_frame(), plate.body_frame())
    props = ProximityProperties()
    AddRigidHydroelasticProperties(properties=props)
    AddContactMaterial(friction=CoulombFriction(MU, MU), properties=props)
    plant.RegisterCollisionGeometry(plate, RigidTransform(), HalfSpace(), "plate", props)

    carriage = plant.AddRigidBody("carriage", SpatialInertia.SolidBoxWithMass(PRESS_MASS - 0.01, 0.05, 0.05, 0.05))
    plant.AddJoint(PrismaticJoint("lift", plant.world_frame(), carriage.body_frame(), [0, 0, 1], damping=LIFT_DAMPING))
    # The spinning wheel keeps its speed: a flywheel-like inertia about the spin axis (the
    # friction torque, 0.14 N m, changes 209 rad/s by < 0.1 rad/s in the test).
    inertia = (
        SpatialInertia(0.01, np.zeros(3), UnitInertia(100.0, 100.0, 100.0))
        if spinning
        else SpatialInertia.SolidCylinderWithMass(0.01, RADIUS, WIDTH, [1, 0, 0])
    )
    wheel = plant.AddRigidBody("wheel", inertia)
    if spinning:
        plant.AddJoint(RevoluteJoint("spin", carriage.body_frame(), wheel.body_frame(), [1, 0, 0]))
    else:
        plant.WeldFrames(carriage.body_frame(), wheel.body_frame())
    felt = ProximityProperties()
    AddCompliantHydroelasticProperties(resolution_hint=0.001, hydroelastic_modulus=MODULUS, properties=felt)
    mu_felt = MU if spinning else 0.0
    AddContactMaterial(dissipation=dissipation, friction=CoulombFriction(mu_felt, mu_felt), properties=felt)
    gid = plant.RegisterCollisionGeometry(
        wheel, RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2)), Cylinder(RADIUS, WIDTH), "felt", felt
    )
    plant.Finalize()
    friction = None
    if not spinning:
        handle = SimpleNamespace(
            plant=plant,
            wheel_body=wheel,
            plate_body=plate,
            wheel_geometry_ids=[gid],
            friction_coefficient=MU,
            spindle_rpm=RPM,
        )
        friction = builder.AddSystem(WheelFriction(handle))
        builder.Connect(plant.get_contact_results_output_port(), friction.GetInputPort("contact_results"))
        builder.Connect(plant.get_body_poses_output_port(), friction.GetInputPort("body_poses"))
        builder.Connect(
            plant.get_body_spatial_velocities_output_port(), friction.GetInputPort("body_spatial_velocities")
        )
        builder.Connect(friction.GetOutputPort("applied_spatial_force"), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    pc = plant.GetMyContextFromRoot(context)
    # Start near the equilibrium depth (1.25 mm) at rest.
    plant.GetJointByName("lift").set_translation(pc, RADIUS - 0.00125)
    if spinning:
        plant.GetJointByName("spin").set_angular_rate(pc, OMEGA)
    return SimpleNamespace(
        simulator=simulator, plant=plant, context=context, pc=pc, wheel=wheel, friction=friction, gid=gid
    )


def _wheel_contact_force(rig):
    results = rig.plant.get_contact_results_output_port().Eval(rig.pc)
    f = np.zeros(3)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        sign = 1.0 if info.contact_surface().id_M() == rig.gid else -1.0
        f += sign * info.F_Ac_W().translational()
    return f


def _wheel_contact_moment_about_centre(rig):
    results = rig.plant.get_contact_results_output_port().Eval(rig.pc)
    p_WWo = rig.plant.EvalBodyPoseInWorld(rig.pc, rig.wheel).translation()
    tau = np.zeros(3)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        sign = 1.0 if info.contact_surface().id_M() == rig.gid else -1.0
        F = info.F_Ac_W()
        tau += sign * (F.rotational() + np.cross(info.contact_surface().centroid() - p_WWo, F.translational()))
    return tau


def _settle_and_average(rig, t_settle=0.15, t_end=0.25, dt=0.005):
    """Advance past the transient, then average force, depth and spindle torque (the
    spinning wheel's tessellated pressure field ripples by ~1 % as it turns)."""
    rig.simulator.AdvanceTo(t_settle)
    samples = []
    for t in np.arange(t_settle + dt, t_end + 1e-9, dt):
        rig.simulator.AdvanceTo(t)
        f = _wheel_contact_force(rig)
        if rig.friction is not None:
            fc = rig.friction.GetMyContextFromRoot(rig.context)
            f = f + rig.friction.GetOutputPort("friction_force_W").Eval(fc)
            torque = rig.friction.GetOutputPort("spindle_load_torque").Eval(fc)[0]
        else:
            torque = -_wheel_contact_moment_about_centre(rig)[0]  # the motor balances the brake
        depth = RADIUS - rig.plant.GetJointByName("lift").get_translation(rig.pc)
        samples.append(np.concatenate([f, [depth, torque]]))
    rig.mean = np.mean(samples, axis=0)
    return rig


@pytest.fixture(scope="module")
def spinning():
    return _settle_and_average(_rig(spinning=True, time_step=2e-4, dissipation=0.0))


@pytest.fixture(scope="module")
def spinning_fine():
    return _settle_and_average(_rig(spinning=True, time_step=1e-4, dissipation=0.0))


@pytest.fixture(scope="module")
def applied():
    return _settle_and_average(_rig(spinning=False, time_step=1e-3, dissipation=5.0))


def test_applied_friction_is_mu_fn_opposite_surface_velocity(applied):
    f_contact = _wheel_contact_force(applied)
    Fn = np.linalg.norm(f_contact)
    assert Fn == pytest.approx(PRESS_MASS * G, rel=1e-3)  # static: the weight
    np.testing.assert_allclose(f_contact[:2], 0.0, atol=1e-6 * Fn)  # the contact itself is frictionless
    fc = applied.friction.GetMyContextFromRoot(applied.context)
    f = applied.friction.GetOutputPort("friction_force_W").Eval(fc)
    # Spin +x: the rim's lowest point moves along +y, so the plate drags the felt along -y.
    np.testing.assert_allclose(f, [0.0, -MU * Fn, 0.0], atol=1e-6 * Fn)
    centroid_height = (
        applied.plant.get_contact_results_output_port()
        .Eval(applied.pc)
        .hydroelastic_contact_info(0)
        .contact_surface()
        .centroid()[2]
    )
    wheel_z = applied.plant.EvalBodyPoseInWorld(applied.pc, applied.wheel).translation()[2]
    torque = applied.friction.GetOutputPort("spindle_load_torque").Eval(fc)[0]
    assert torque == pytest.approx(MU * Fn * (wheel_z - centroid_height), rel=1e-9)
    assert torque > 0  # the motor works against the felt


def test_agrees_with_physically_spinning_wheel(spinning, spinning_fine, applied):
    assert spinning.plant.GetJointByName("spin").get_angular_rate(spinning.pc) == pytest.approx(OMEGA, rel=1e-3)
    f_spin, f_model = spinning.mean[:3], applied.mean[:3]
    # The whole contact force (normal + friction) within 5 %, and each part on its own.
    assert np.linalg.norm(f_model - f_spin) < 0.05 * np.linalg.norm(f_spin)
    assert f_model[1] == pytest.approx(f_spin[1], rel=0.05)  # friction
    assert f_model[2] == pytest.approx(f_spin[2], rel=0.05)  # normal
    assert applied.mean[3] == pytest.approx(spinning.mean[3], rel=0.05)  # penetration
    # The spindle load torque of the discretely stepped spinning wheel carries an O(dt)
    # error (the rim turns 0.5 mm per 0.2 ms step: the lever is 12.2 mm at 0.2 ms, 11.7 mm
    # at 0.1 ms, 11.5 mm at 0.05 ms); its dt -> 0 limit (Richardson, from 0.2 and 0.1 ms) is
    # the lever of the contact surface, radius - depth, which WheelFriction uses.
    torque_limit = 2.0 * spinning_fine.mean[4] - spinning.mean[4]
    assert spinning.mean[4] > spinning_fine.mean[4] > torque_limit
    assert applied.mean[4] == pytest.approx(torque_limit, rel=0.05)
    assert applied.mean[4] == pytest.approx(MU * applied.mean[2] * (RADIUS - applied.mean[3]), rel=0.01)


def test_friction_law():
    n = np.array([0.0, 0.0, 1.0])
    # The normal part of the slip is ignored; the magnitude is mu * Fn at any sliding speed.
    f = felt_friction_force(20.0, [3.0, 4.0, 7.0], n, 0.5)
    np.testing.assert_allclose(f, [-6.0, -8.0, 0.0])
    f_slow = felt_friction_force(20.0, [3e-3, 4e-3, 0.0], n, 0.5)
    np.testing.assert_allclose(f_slow, [-6.0, -8.0, 0.0])
    # Regularised below the slip tolerance, zero at zero slip.
    np.testing.assert_allclose(felt_friction_force(20.0, [0.0, 0.0, 0.0], n, 0.5), 0.0)
    assert np.linalg.norm(felt_friction_force(20.0, [1e-6, 0.0, 0.0], n, 0.5)) < 10.0
