"""The Preston removal map as a Drake system: samples the wheel-plate contact surface and
accumulates dh/dt = k_p p v onto the plate's grid (the numpy core: sim/removal.py).

At each sample (period 1 / rate, at the middle of each interval: t_k = (k + 1/2) period
stands for [k period, (k + 1) period], clipped to [0, t_end]):

- p: the hydroelastic contact surface's pressure at its vertices (the elastic pressure
  e_MN; polygon or triangle surfaces), linear over each face (faces fanned into triangles),
  rescaled so that its integral over the surface equals the normal part (along the plate's
  normal) of the contact's F_Ac_W: the force the plant applied, dissipation included;
- v: the slip speed of the felt over the plate at each vertex, the tangential part (in the
  plate's plane) of the felt's velocity relative to the plate, from
  wheel_friction.felt_slip_velocity (the spindle's spin plus the wheel's and the plate's own
  motion: the friction's kinematics, one statement of it);
- the triangles, in the plate's frame, with the rate k_p p v at their corners, go to
  RemovalGrid.deposit_triangles.

The record (a RemovalRecord in the system's abstract state, mutated in place by the publish
event, as a logger's) also keeps per sample the normal force, the slip speed at the contact
centroid and the pressure-weighted centroid in the plate frame: Preston's integral
k_p * integral(F_n v dt) and the track's centreline.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from drake_polish.sim.removal import RemovalGrid, RemovalRecord
from drake_polish.sim.systems.wheel_friction import felt_slip_velocity


@njit(cache=True)
def _tangential_slip_speeds(points_W, n_W, X_WW, V_W, X_WP, V_P, omega, out):
    """|v - (v . n) n| at each point (k, 3), v the felt's velocity relative to the plate."""
    v = np.empty(3)
    for k in range(points_W.shape[0]):
        felt_slip_velocity(points_W[k], X_WW, V_W, X_WP, V_P, omega, v)
        vn = v[0] * n_W[0] + v[1] * n_W[1] + v[2] * n_W[2]
        out[k] = math.sqrt((v[0] - vn * n_W[0]) ** 2 + (v[1] - vn * n_W[1]) ** 2 + (v[2] - vn * n_W[2]) ** 2)


class _State:
    """The run's record and the end of the accumulation (set by the simulation)."""

    def __init__(self, record: RemovalRecord):
        self.record = record
        self.t_end = math.inf


class RemovalMap(LeafSystem):
    """Accumulates the Preston removal of the felt on the plate.

    .. pydrake_system::

        name: RemovalMap
        input_ports:
        - contact_results
        - body_poses
        - body_spatial_velocities

    Inputs as WheelFriction's (the plant's contact results, body poses and spatial
    velocities). No outputs: `record(context)` is the RemovalRecord (grid and per-sample
    trace), `set_end_time(context, t)` stops the accumulation at t (the pass's end).
    k_p m^2/N, cell m, rate_hz the accumulation rate; grid over the plate's outline
    (`plate_size` x, y, centred on the plate frame's origin, the top surface's centre).
    """

    def __init__(self, station, k_p: float, cell: float, rate_hz: float, plate_size):
        super().__init__()
        plant = station.plant
        self._omega = station.spindle_rpm * 2.0 * np.pi / 60.0
        self._wheel = station.wheel_body.index()
        self._plate = station.plate_body.index()
        self._wheel_geometries = set(station.wheel_geometry_ids)
        self.k_p = float(k_p)
        self.period = 1.0 / float(rate_hz)
        self.rate_hz = float(rate_hz)
        hx, hy = 0.5 * float(plate_size[0]), 0.5 * float(plate_size[1])
        grid = RemovalGrid.covering((-hx, hx), (-hy, hy), cell=cell, k_p=k_p)
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(_State(RemovalRecord(grid, self.rate_hz))))
        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._poses_port = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities_port = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate()
        )
        self.DeclarePeriodicPublishEvent(self.period, 0.5 * self.period, self.sample)

    # -- access ----------------------------------------------------------------------------
    def _state(self, context) -> _State:
        return context.get_abstract_state(self._state_index).get_value()

    def record(self, context) -> RemovalRecord:
        return self._state(context).record

    def set_end_time(self, context, t_end: float) -> None:
        self._state(context).t_end = float(t_end)

    # -- the sample --------------------------------------------------------------------------
    def sample(self, context):
        """One accumulation sample at the context's time (the periodic event's handler)."""
        state = self._state(context)
        rec = state.record
        t = context.get_time()
        dt = min(t + 0.5 * self.period, state.t_end) - max(t - 0.5 * self.period, 0.0)
        if dt <= 1e-12:
            return
        poses = self._poses_port.Eval(context)
        X_WW, X_WP = poses[self._wheel], poses[self._plate]
        velocities = self._velocities_port.Eval(context)
        V_W, V_P = velocities[self._wheel].get_coeffs(), velocities[self._plate].get_coeffs()
        R_WP = X_WP.rotation().matrix()
        p_WP = X_WP.translation()
        n_W = R_WP[:, 2].copy()  # the plate's outward normal
        M_WW, M_WP = X_WW.GetAsMatrix34(), X_WP.GetAsMatrix34()
        results = self._contact_port.Eval(context)
        F_n_total, Fv, centre_num, weight = 0.0, 0.0, np.zeros(2), 0.0
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            sign = (
                1.0
                if surface.id_M() in self._wheel_geometries
                else (-1.0 if surface.id_N() in self._wheel_geometries else 0.0)
            )
            if sign == 0.0:
                continue
            F_n = float(sign * info.F_Ac_W().translational() @ n_W)  # pressing the wheel off the plate
            if not F_n > 0.0:
                continue
            tri_W, p = _surface_triangles(surface)
            if tri_W.shape[0] == 0:
                continue
            xy = ((tri_W.reshape(-1, 3) - p_WP) @ R_WP)[:, :2].reshape(-1, 3, 2)
            e = xy[:, 1:] - xy[:, :1]
            area = 0.5 * np.abs(e[:, 0, 0] * e[:, 1, 1] - e[:, 0, 1] * e[:, 1, 0])
            p_mean = p.mean(axis=1)
            integral = float(area @ p_mean)
            if not integral > 0.0:
                continue
            speed = np.empty(tri_W.shape[0] * 3)
            _tangential_slip_speeds(
                np.ascontiguousarray(tri_W.reshape(-1, 3)), n_W, M_WW, V_W, M_WP, V_P, self._omega, speed
            )
            rate = (self.k_p * F_n / integral) * p * speed.reshape(-1, 3)
            rec.grid.deposit_triangles(xy, rate, dt)
            v_c = np.empty(1)
            _tangential_slip_speeds(
                np.ascontiguousarray(surface.centroid().reshape(1, 3)), n_W, M_WW, V_W, M_WP, V_P, self._omega, v_c
            )
            F_n_total += F_n
            Fv += F_n * float(v_c[0])
            w = area * p_mean
            centre_num += w @ xy.mean(axis=1)
            weight += float(w.sum())
        if results.num_point_pair_contacts():
            rec.point_contact_samples += 1
        rec.t.append(t)
        rec.dt.append(dt)
        rec.F_n.append(F_n_total)
        rec.v.append(Fv / F_n_total if F_n_total > 0 else 0.0)
        rec.centre.append(centre_num / weight if weight > 0 else np.full(2, np.nan))


def _surface_triangles(surface) -> tuple[np.ndarray, np.ndarray]:
    """The contact surface as triangles in world (m, 3, 3) and the elastic pressure at their
    corners (m, 3): polygon faces fanned from their first vertex (the field is linear on
    each face, its vertex values shared; removal.polygon_fan for one face), triangle
    surfaces as they are."""
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
        faces = [[mesh.element(f).vertex(j) for j in range(3)] for f in range(mesh.num_elements())]
    else:
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
        data = mesh.face_data()
        faces, k = [], 0
        while k < len(data):
            n = data[k]
            faces.append(data[k + 1 : k + 1 + n])
            k += n + 1
    nv = mesh.num_vertices()
    verts = np.array([mesh.vertex(v) for v in range(nv)]).reshape(nv, 3)
    pv = np.array([field.EvaluateAtVertex(v) for v in range(nv)], float)
    idx = []  # each face fanned from its first vertex
    for face in faces:
        for j in range(1, len(face) - 1):
            idx.append((face[0], face[j], face[j + 1]))
    if not idx:
        return np.zeros((0, 3, 3)), np.zeros((0, 3))
    idx = np.asarray(idx, dtype=np.int64)
    return verts[idx], pv[idx]
