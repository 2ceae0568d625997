"""The spinning felt's sliding friction, applied as an external force on a still wheel.

Spinning the wheel body physically at 2000 rpm breaks the discrete contact solver at 1 ms
steps (DESIGN.md). The wheel's geometry is axisymmetric, so the model keeps it still, gives
its contact zero friction, and applies the felt's Coulomb sliding friction here:

    f = -mu * Fn * v_t / |v_t|   at the contact centroid,

v_t the tangential velocity of the felt relative to the plate at that point: the spindle's
spin (about the wheel's x axis, positive rpm counter-clockwise about +x) plus the wheel's and
the plate's own rigid motion. The reaction -f goes to the plate's body.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ContactResults, ExternallyAppliedSpatialForce
from pydrake.systems.framework import ValueProducer

from drake_polish.sim.systems.leaf import LeafSystem

# Below this sliding speed the friction grows linearly (a regularised Coulomb law); the
# spindle's surface speed (2.6 m/s at 2000 rpm) is 4 orders of magnitude above it.
SLIP_TOLERANCE = 1e-4  # m/s


def felt_friction_force(Fn: float, v_slip_W, n_W, mu: float) -> np.ndarray:
    """Sliding friction (3,) on the felt: magnitude mu * Fn, opposite the tangential part of
    the felt's velocity relative to the plate (v_slip_W), n_W the unit contact normal."""
    f = np.empty(3)
    _slip_friction(
        float(Fn), np.ascontiguousarray(v_slip_W, dtype=float), np.ascontiguousarray(n_W, dtype=float), float(mu), f
    )
    return f


@njit(cache=True)
def _slip_friction(Fn, v, n, mu, out):
    """felt_friction_force into out[:3]."""
    vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    v_t = np.empty(3)
    for i in range(3):
        v_t[i] = v[i] - vn * n[i]
    speed = np.sqrt(v_t[0] * v_t[0] + v_t[1] * v_t[1] + v_t[2] * v_t[2])
    scale = max(speed, SLIP_TOLERANCE)
    for i in range(3):
        out[i] = -mu * Fn * v_t[i] / scale


@njit(cache=True)
def felt_slip_velocity(c_W, X_WW, V_W, X_WP, V_P, omega, v):
    """The felt's velocity relative to the plate at the point c_W (3,), into v (3,): the
    spindle's spin omega (rad/s about the wheel's x axis) plus the wheel's own rigid motion,
    minus the plate's (the arguments as _contact_friction's). The one statement of the
    spindle's kinematics: the friction and the removal map (systems/removal_map.py) use it."""
    r = np.empty(3)
    rP = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        r[i] = c_W[i] - X_WW[i, 3]
        rP[i] = c_W[i] - X_WP[i, 3]
        w[i] = V_W[i] + omega * X_WW[i, 0]
    _felt_velocity(w, r, rP, V_W, V_P, v)


@njit(cache=True)
def _felt_velocity(w, r, rP, V_W, V_P, v):
    """w x r + the wheel's translation, minus the plate's velocity at the point (rP from its origin)."""
    v[0] = (V_W[3] + (w[1] * r[2] - w[2] * r[1])) - (V_P[3] + (V_P[1] * rP[2] - V_P[2] * rP[1]))
    v[1] = (V_W[4] + (w[2] * r[0] - w[0] * r[2])) - (V_P[4] + (V_P[2] * rP[0] - V_P[0] * rP[2]))
    v[2] = (V_W[5] + (w[0] * r[1] - w[1] * r[0])) - (V_P[5] + (V_P[0] * rP[1] - V_P[1] * rP[0]))


@njit(cache=True)
def _contact_friction(c_W, F_W, sign, X_WW, V_W, X_WP, V_P, omega, mu, out, total) -> bool:
    """One contact's friction (WheelFriction's 500 Hz path, compiled: the plant's contact
    step leaves the caches cold, where each small numpy call costs several us).

    c_W the centroid, sign * F_W the contact force on the wheel (W), X_WW / X_WP the wheel's /
    the plate's pose as [R | p] (3, 4), V_W / V_P their spatial velocities [w; v] in W, omega
    the spin (rad/s about the wheel's x axis). Fills out (18,): [0:6] the friction f on the
    wheel as a SpatialForce vector [0; f] (felt_friction_force at the centroid), [6:9] /
    [9:12] the centroid in the wheel's / the plate's frame, [12:18] the reaction [0; -f] on
    the plate; adds f to total[:3] and the spindle's load torque -a . (r x f) to total[3].
    False (nothing filled) when Fn = 0.
    """
    f_W = np.empty(3)
    for i in range(3):
        f_W[i] = sign * F_W[i]
    Fn = np.sqrt(f_W[0] * f_W[0] + f_W[1] * f_W[1] + f_W[2] * f_W[2])
    if not Fn > 0.0:
        return False
    n = np.empty(3)  # from the plate into the wheel
    r = np.empty(3)  # wheel origin -> centroid
    rP = np.empty(3)  # plate origin -> centroid
    w = np.empty(3)  # the felt's angular velocity: the wheel's plus the spin
    for i in range(3):
        n[i] = f_W[i] / Fn
        r[i] = c_W[i] - X_WW[i, 3]
        rP[i] = c_W[i] - X_WP[i, 3]
        w[i] = V_W[i] + omega * X_WW[i, 0]
    v = np.empty(3)  # felt velocity relative to the plate at the centroid
    _felt_velocity(w, r, rP, V_W, V_P, v)
    f = np.empty(3)
    _slip_friction(Fn, v, n, mu, f)
    torque = -(
        X_WW[0, 0] * (r[1] * f[2] - r[2] * f[1])
        + X_WW[1, 0] * (r[2] * f[0] - r[0] * f[2])
        + X_WW[2, 0] * (r[0] * f[1] - r[1] * f[0])
    )
    for i in range(3):
        out[i] = 0.0
        out[3 + i] = f[i]
        # R^T (c_W - p): the centroid in the body frames
        out[6 + i] = X_WW[0, i] * r[0] + X_WW[1, i] * r[1] + X_WW[2, i] * r[2]
        out[9 + i] = X_WP[0, i] * rP[0] + X_WP[1, i] * rP[1] + X_WP[2, i] * rP[2]
        out[12 + i] = 0.0
        out[15 + i] = -f[i]
        total[i] += f[i]
    total[3] += torque
    return True


def _applied_force(body_index, p_BoBq_B, F_Bq_W) -> ExternallyAppliedSpatialForce:
    force = ExternallyAppliedSpatialForce()
    force.body_index = body_index
    force.p_BoBq_B = p_BoBq_B
    force.F_Bq_W = SpatialForce(F_Bq_W)
    return force


class WheelPlateKinematics:
    """The wheel's and the plate's pose and spatial velocity in world, in the form
    felt_slip_velocity takes them: X_WW, X_WP as [R | p] (3, 4), V_W, V_P as [w; v] (6,).
    The one place the felt's systems (WheelFriction, the removal map) read them.

    `from_state(x)`: from the plant's state vector through a plant context of its own, so
    only the two bodies reach Python (the body pose and velocity ports convert every body,
    ~70 us a tick in the loop); `from_body_values(poses, velocities)`: from those ports'
    values, for rigs that connect them. A plate welded to the world (the station's) is read
    once, here: its pose is fixed and its velocity exactly zero (`plate_moves` False).

    `wheel_side(id_a, id_b)`: +1 if geometry id_a is the wheel's, -1 if id_b is, 0 if
    neither, by the ids' integer values (a set lookup without hashing GeometryId objects
    through pybind); `surface_side(surface)`: the same for a contact surface's M and N.
    """

    def __init__(self, station):
        plant = station.plant
        self.plant = plant
        self.wheel_body, self.plate_body = station.wheel_body, station.plate_body
        self._wheel, self._plate = station.wheel_body.index(), station.plate_body.index()
        self._wheel_geometry_values = frozenset(g.get_value() for g in station.wheel_geometry_ids)
        self._context = plant.CreateDefaultContext()  # owned: the bodies' kinematics from the state
        welded = plant.GetBodiesWeldedTo(plant.world_body()) if plant.is_finalized() else []
        self.plate_moves = station.plate_body.index() not in {b.index() for b in welded}
        if not self.plate_moves:
            self.X_WP_welded = plant.EvalBodyPoseInWorld(self._context, station.plate_body).GetAsMatrix34()
        self._V_zero = np.zeros(6)

    def wheel_side(self, id_a, id_b) -> float:
        values = self._wheel_geometry_values
        if id_a.get_value() in values:
            return 1.0
        return -1.0 if id_b.get_value() in values else 0.0

    def surface_side(self, surface) -> float:
        """wheel_side(surface.id_M(), surface.id_N()) of a contact surface, reading id_N only
        when M is not the wheel's (each id is a pybind call and a GeometryId object)."""
        values = self._wheel_geometry_values
        if surface.id_M().get_value() in values:
            return 1.0
        return -1.0 if surface.id_N().get_value() in values else 0.0

    def from_state(self, x) -> tuple:
        """(X_WW, V_W, X_WP, V_P) at the plant's state vector x (its state output port's value)."""
        plant, kin = self.plant, self._context
        plant.SetPositionsAndVelocities(kin, x)
        X_WW = plant.EvalBodyPoseInWorld(kin, self.wheel_body).GetAsMatrix34()
        V_W = plant.EvalBodySpatialVelocityInWorld(kin, self.wheel_body).get_coeffs()
        if not self.plate_moves:
            return X_WW, V_W, self.X_WP_welded, self._V_zero
        X_WP = plant.EvalBodyPoseInWorld(kin, self.plate_body).GetAsMatrix34()
        V_P = plant.EvalBodySpatialVelocityInWorld(kin, self.plate_body).get_coeffs()
        return X_WW, V_W, X_WP, V_P

    def from_body_values(self, poses, velocities) -> tuple:
        """(X_WW, V_W, X_WP, V_P) from the plant's body pose and spatial velocity ports' values."""
        X_WW, V_W = poses[self._wheel].GetAsMatrix34(), velocities[self._wheel].get_coeffs()
        if not self.plate_moves:
            return X_WW, V_W, self.X_WP_welded, self._V_zero
        return X_WW, V_W, poses[self._plate].GetAsMatrix34(), velocities[self._plate].get_coeffs()


class WheelFriction(LeafSystem):
    """The felt wheel's sliding friction and the spindle's load torque.

    .. pydrake_system::

        name: WheelFriction
        input_ports:
        - contact_results
        - body_poses
        - body_spatial_velocities
        - state (optional)
        output_ports:
        - applied_spatial_force
        - spindle_load_torque
        - friction_force_W

    Inputs (connect to the station's plant, `connect_wheel_friction` does it): contact_results
    (plant.get_contact_results_output_port()) and either state (plant.get_state_output_port(),
    the plant's whole state vector: the wheel's and the plate's pose and velocity come from
    the system's own plant context, a few us) or body_poses (plant.get_body_poses_output_port())
    and body_spatial_velocities (plant.get_body_spatial_velocities_output_port()), which
    convert every body's pose and velocity to Python objects (~70 us a tick in the loop).
    With state connected the two body ports are not read.
    Outputs:
      applied_spatial_force: list of ExternallyAppliedSpatialForce (friction on the wheel at
        each contact centroid, its reaction on the plate); connect to
        plant.get_applied_spatial_force_input_port().
      spindle_load_torque (1): N m, the torque the spindle motor must supply to keep its
        speed against the friction (> 0 when the felt is braked), about the spin axis.
      friction_force_W (3): N, the total friction force on the wheel, in world (== base).

    Normal force Fn: the magnitude of each contact's force on the wheel (the wheel's contact
    friction is zero, so that force is normal). Hydroelastic contacts and point contacts
    (hydroelastic_with_fallback) are both handled. A discrete plant's contact results are
    sampled, so the friction lags the contact by one plant step.
    """

    def __init__(self, station, friction_coefficient: float | None = None, spindle_rpm: float | None = None):
        super().__init__()
        plant = station.plant
        self._mu = station.friction_coefficient if friction_coefficient is None else float(friction_coefficient)
        rpm = station.spindle_rpm if spindle_rpm is None else float(spindle_rpm)
        self._omega = rpm * 2.0 * np.pi / 60.0  # rad/s about the wheel's x axis
        self._wheel = station.wheel_body.index()
        self._plate = station.plate_body.index()
        self._bodies = WheelPlateKinematics(station)

        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._poses_port = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities_port = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate()
        )
        self._state_port = self.DeclareVectorInputPort("state", plant.get_state_output_port().size())

        # (friction_force_W, spindle_load_torque, applied forces): computed once per step.
        self._forces_cache = self.DeclareCacheEntry(
            "friction",
            ValueProducer(allocate=lambda: AbstractValue.Make((np.zeros(3), 0.0, [])), calc=self._calc_friction),
            {self.all_input_ports_ticket()},
        )
        # The plant's input, sampled every 2 ms by the friction hold, computes on its own: the
        # cache and its extra Python call per sample serve the other two outputs (rigs, tests).
        self.DeclareAbstractOutputPort(
            "applied_spatial_force",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_applied_forces,
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclareVectorOutputPort(
            "spindle_load_torque",
            1,
            lambda c, o: o.SetAtIndex(0, self._forces_cache.Eval(c)[1]),
            prerequisites_of_calc={self._forces_cache.ticket()},
        )
        self.DeclareVectorOutputPort(
            "friction_force_W",
            3,
            lambda c, o: o.SetFromVector(self._forces_cache.Eval(c)[0]),
            prerequisites_of_calc={self._forces_cache.ticket()},
        )

    def _wheel_contacts(self, results: ContactResults) -> list:
        """(point, force, sign) for each contact involving the wheel: sign * force acts on the
        wheel at the point (a hydroelastic contact's centroid, a point contact's point)."""
        out = []
        side = self._bodies.wheel_side
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            # F_Ac_W acts on the body of geometry M, at the centroid.
            sign = self._bodies.surface_side(surface)
            if sign:
                out.append((surface.centroid(), info.F_Ac_W().translational(), sign))
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pair = info.point_pair()
            # contact_force() is the force on body B at the contact point.
            sign = side(pair.id_B, pair.id_A)
            if sign:
                out.append((info.contact_point(), info.contact_force(), sign))
        return out

    def _calc_friction(self, context, cache):
        cache.set_value(self._friction(context))

    def _friction(self, context) -> tuple:
        """(friction_force_W (3,), spindle_load_torque, the applied forces) at the inputs."""
        contacts = self._wheel_contacts(self._contact_port.Eval(context))
        if not contacts:
            return np.zeros(3), 0.0, []
        bodies = self._bodies
        if self._state_port.HasValue(context):  # own kinematics: only the two bodies reach Python
            X_WW, V_W, X_WP, V_P = bodies.from_state(self._state_port.Eval(context))
        else:
            X_WW, V_W, X_WP, V_P = bodies.from_body_values(
                self._poses_port.Eval(context), self._velocities_port.Eval(context)
            )
        total = np.zeros(4)  # the friction force on the wheel (3), the spindle's load torque
        applied = []
        for c_W, F_W, sign in contacts:
            out = np.empty(18)
            if not _contact_friction(c_W, F_W, sign, X_WW, V_W, X_WP, V_P, self._omega, self._mu, out, total):
                continue  # no normal force
            applied.append(_applied_force(self._wheel, out[6:9], out[0:6]))
            if bodies.plate_moves:
                applied.append(_applied_force(self._plate, out[9:12], out[12:18]))
        return total[:3], float(total[3]), applied

    def _calc_applied_forces(self, context, output):
        output.set_value(self._friction(context)[2])


def connect_wheel_friction(builder, plant, friction: WheelFriction) -> None:
    """Connects a WheelFriction's inputs to the plant: contact results and the state vector
    (the cheap kinematics path; the body pose and velocity ports stay unconnected)."""
    builder.Connect(plant.get_contact_results_output_port(), friction.GetInputPort("contact_results"))
    builder.Connect(plant.get_state_output_port(), friction.GetInputPort("state"))
