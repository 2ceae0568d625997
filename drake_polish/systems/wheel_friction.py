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
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ContactResults, ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_polish.wrench import _cross

# Below this sliding speed the friction grows linearly (a regularised Coulomb law); the
# spindle's surface speed (2.6 m/s at 2000 rpm) is 4 orders of magnitude above it.
SLIP_TOLERANCE = 1e-4  # m/s


def felt_friction_force(Fn: float, v_slip_W, n_W, mu: float) -> np.ndarray:
    """Sliding friction (3,) on the felt: magnitude mu * Fn, opposite the tangential part of
    the felt's velocity relative to the plate (v_slip_W), n_W the unit contact normal."""
    v = np.asarray(v_slip_W, float)
    v_t = v - (v @ n_W) * n_W
    speed = np.sqrt(v_t @ v_t)
    return -mu * Fn * v_t / max(speed, SLIP_TOLERANCE)


class WheelFriction(LeafSystem):
    """The felt wheel's sliding friction and the spindle's load torque.

    .. pydrake_system::

        name: WheelFriction
        input_ports:
        - contact_results
        - body_poses
        - body_spatial_velocities
        output_ports:
        - applied_spatial_force
        - spindle_load_torque
        - friction_force_W

    Inputs (connect to the station's plant): contact_results
    (plant.get_contact_results_output_port()), body_poses
    (plant.get_body_poses_output_port()), body_spatial_velocities
    (plant.get_body_spatial_velocities_output_port()).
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

    def __init__(self, station, friction_coefficient: float | None = None,
                 spindle_rpm: float | None = None):
        super().__init__()
        plant = station.plant
        self._mu = station.friction_coefficient if friction_coefficient is None else float(friction_coefficient)
        rpm = station.spindle_rpm if spindle_rpm is None else float(spindle_rpm)
        self._omega = rpm * 2.0 * np.pi / 60.0  # rad/s about the wheel's x axis
        self._wheel = station.wheel_body.index()
        self._plate = station.plate_body.index()
        self._wheel_geometries = set(station.wheel_geometry_ids)
        # A plate welded to the world cannot move: its reaction force would be dropped anyway.
        welded = plant.GetBodiesWeldedTo(plant.world_body()) if plant.is_finalized() else []
        self._plate_moves = station.plate_body.index() not in {b.index() for b in welded}

        self._contact_port = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults()))
        self._poses_port = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities_port = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate())

        # (friction_force_W, spindle_load_torque, applied forces): computed once per step.
        self._forces_cache = self.DeclareCacheEntry(
            "friction", ValueProducer(allocate=lambda: AbstractValue.Make((np.zeros(3), 0.0, [])),
                                      calc=self._calc_friction),
            {self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort(
            "applied_spatial_force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc_applied_forces, prerequisites_of_calc={self._forces_cache.ticket()})
        self.DeclareVectorOutputPort(
            "spindle_load_torque", 1,
            lambda c, o: o.SetAtIndex(0, self._forces_cache.Eval(c)[1]),
            prerequisites_of_calc={self._forces_cache.ticket()})
        self.DeclareVectorOutputPort(
            "friction_force_W", 3, lambda c, o: o.SetFromVector(self._forces_cache.Eval(c)[0]),
            prerequisites_of_calc={self._forces_cache.ticket()})

    def _wheel_contacts(self, results: ContactResults):
        """(centroid c_W, force on the wheel f_W) for each contact involving the wheel."""
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            # F_Ac_W acts on the body of geometry M, at the centroid.
            if surface.id_M() in self._wheel_geometries:
                yield surface.centroid(), info.F_Ac_W().translational()
            elif surface.id_N() in self._wheel_geometries:
                yield surface.centroid(), -info.F_Ac_W().translational()
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pair = info.point_pair()
            # contact_force() is the force on body B at the contact point.
            if pair.id_B in self._wheel_geometries:
                yield info.contact_point(), info.contact_force()
            elif pair.id_A in self._wheel_geometries:
                yield info.contact_point(), -info.contact_force()

    def _calc_friction(self, context, cache):
        results = self._contact_port.Eval(context)
        total = np.zeros(3)
        torque = 0.0
        applied = []
        contacts = list(self._wheel_contacts(results))
        if contacts:
            poses = self._poses_port.Eval(context)
            velocities = self._velocities_port.Eval(context)
            X_WW = poses[self._wheel]
            p_WWo = X_WW.translation()
            axis_W = X_WW.rotation().col(0)
            V_W, V_P = velocities[self._wheel], velocities[self._plate]
            X_WP = poses[self._plate]
            for c_W, f_W in contacts:
                Fn = float(np.sqrt(f_W @ f_W))
                if Fn <= 0.0:
                    continue
                n_W = f_W / Fn  # from the plate into the wheel
                r = c_W - p_WWo
                v_felt = V_W.translational() + _cross(V_W.rotational() + self._omega * axis_W, r)
                v_plate = V_P.translational() + _cross(V_P.rotational(), c_W - X_WP.translation())
                f = felt_friction_force(Fn, v_felt - v_plate, n_W, self._mu)
                total = total + f
                torque -= axis_W @ _cross(r, f)
                applied.append(self._force(self._wheel, X_WW, c_W, f))
                if self._plate_moves:
                    applied.append(self._force(self._plate, X_WP, c_W, -f))
        cache.set_value((total, torque, applied))

    @staticmethod
    def _force(body_index, X_WB, p_WQ, f_W):
        force = ExternallyAppliedSpatialForce()
        force.body_index = body_index
        force.p_BoBq_B = X_WB.rotation().matrix().T @ (p_WQ - X_WB.translation())
        force.F_Bq_W = SpatialForce(tau=np.zeros(3), f=f_W)
        return force

    def _calc_applied_forces(self, context, output):
        output.set_value(self._forces_cache.Eval(context)[2])
