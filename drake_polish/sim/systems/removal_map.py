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
  motion: the friction's kinematics, one statement of it), the bodies' kinematics read as
  WheelFriction reads them (wheel_friction.WheelPlateKinematics: the wheel's from the
  plant's state vector, a welded plate's once);
- the mesh in the plate's frame, with the rate k_p p v at its vertices, goes to
  RemovalGrid.deposit_mesh.

On a curved workpiece (a mesh: station.surface) the normal is its top surface's at each
vertex (TopSurface's interpolated normals under the vertex's S xy): the normal force and
the slip speed are the local ones, the pressure's integral is over the surface itself
(dA = dx dy / n_z), and the grid, a height field over S's xy, holds the removal's vertical
depth dh / n_z, so that its volume is still the removed volume (depth along the normal:
depth x n_z).

Everything per vertex (position on the plate, pressure, slip speed, rate) is computed once
per vertex, not per face corner: a vertex of the surface is a corner of several fanned triangles.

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
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults

from drake_polish.sim.removal import RemovalGrid, RemovalRecord, fan_faces, field_moments
from drake_polish.sim.systems.leaf import LeafSystem
from drake_polish.sim.systems.wheel_friction import WheelPlateKinematics, felt_slip_velocity


@njit(cache=True)
def _plate_points(points_W, X_WP, X_WW, V_W, V_P, omega, n_W, xy, speed):
    """For each point (k, 3) in world: its x, y in the plate's frame into xy (k, 2), and into
    speed (k,) the felt's slip speed over the plate there, |v - (v . n) n|, v the felt's
    velocity relative to the plate, n the workpiece's outward normal there: n_W (1, 3) the
    plate's (its frame's z axis) for every point, or (k, 3) a curved part's at each point."""
    v = np.empty(3)
    one = n_W.shape[0] == 1
    for k in range(points_W.shape[0]):
        d0, d1, d2 = points_W[k, 0] - X_WP[0, 3], points_W[k, 1] - X_WP[1, 3], points_W[k, 2] - X_WP[2, 3]
        xy[k, 0] = d0 * X_WP[0, 0] + d1 * X_WP[1, 0] + d2 * X_WP[2, 0]
        xy[k, 1] = d0 * X_WP[0, 1] + d1 * X_WP[1, 1] + d2 * X_WP[2, 1]
        felt_slip_velocity(points_W[k], X_WW, V_W, X_WP, V_P, omega, v)
        n = n_W[0] if one else n_W[k]
        vn = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
        speed[k] = math.sqrt((v[0] - vn * n[0]) ** 2 + (v[1] - vn * n[1]) ** 2 + (v[2] - vn * n[2]) ** 2)


def warm_kernels() -> None:
    """Calls the compiled kernels once on a tiny case with the argument types of the loop
    (poses as Drake returns them, column-major): a first call after a source change
    compiles them (~1 s), which a timing should not count."""
    grid = RemovalGrid.covering((-0.01, 0.01), (-0.01, 0.01))
    xy, speed = np.zeros((3, 2)), np.zeros(3)
    X = RigidTransform().GetAsMatrix34()
    _plate_points(np.zeros((3, 3)), X, X, np.zeros(6), np.zeros(6), 1.0, np.array([[0.0, 0.0, 1.0]]), xy, speed)
    triangles = fan_faces(np.array([3, 0, 1, 2], dtype=np.int64))
    field_moments(xy, speed, triangles, np.zeros(2))
    grid.deposit_mesh(xy, speed, triangles, 1.0)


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
        - state

    Inputs: the plant's contact results (plant.get_contact_results_output_port()) and state
    vector (plant.get_state_output_port()); closed_loop.add_removal_map connects them. No
    outputs: `record(context)` is the RemovalRecord (grid and per-sample trace),
    `set_end_time(context, t)` stops the accumulation at t (the pass's end). k_p m^2/N, cell
    m, rate_hz the accumulation rate; grid over the plate's outline (`plate_size` x, y,
    centred on the plate frame's origin, the top surface's centre).
    """

    def __init__(self, station, k_p: float, cell: float, rate_hz: float, plate_size):
        super().__init__()
        plant = station.plant
        self._omega = station.spindle_rpm * 2.0 * np.pi / 60.0
        self._bodies = WheelPlateKinematics(station)
        self._surface = station.surface  # None: the plate
        self.k_p = float(k_p)
        self.period = 1.0 / float(rate_hz)
        self.rate_hz = float(rate_hz)
        hx, hy = 0.5 * float(plate_size[0]), 0.5 * float(plate_size[1])
        grid = RemovalGrid.covering((-hx, hx), (-hy, hy), cell=cell, k_p=k_p)
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(_State(RemovalRecord(grid, self.rate_hz))))
        self._contact_port = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._state_port = self.DeclareVectorInputPort("state", plant.get_state_output_port().size())
        self.DeclarePeriodicPublishEvent(self.period, 0.5 * self.period, self.sample)

    def _surface_normals(self, points_W, X_WP):
        """A curved part's outward normals in world (k, 3) under points (k, 3) and their
        cosines to S's z, n_z (k,): its top surface's interpolated normals (TopSurface) at the
        points' S xy; a point off the top (a contact over the slab's edge) takes the nearest
        interpolated normal of the centroid's."""
        R = X_WP[:, :3]
        xy = (points_W - X_WP[:, 3]) @ R[:, :2]
        proj = self._surface.project(xy)
        n_S = proj.n
        if not proj.inside.all():
            n_S = np.where(proj.inside[:, None], n_S, n_S[-1] if proj.inside[-1] else np.array([0.0, 0.0, 1.0]))
        return n_S @ R.T, n_S[:, 2].copy()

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
        results = self._contact_port.Eval(context)
        surface_side = self._bodies.surface_side
        kinematics = None  # read at the first contact with the wheel
        F_n_total, Fv, centre_num, weight = 0.0, 0.0, np.zeros(2), 0.0
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            sign = surface_side(surface)
            if not sign:
                continue
            if kinematics is None:
                kinematics = self._bodies.from_state(self._state_port.Eval(context))
                X_WW, V_W, X_WP, V_P = kinematics
                n_W = X_WP[:, 2].copy()  # the plate's outward normal
            points_W, p, triangles = _surface_mesh(surface)
            if triangles.shape[0] == 0:
                continue
            nv = p.shape[0]
            if self._surface is None:
                normals, slope = n_W[None, :], None
            else:  # a curved part: its own normal at each vertex (the centroid's last)
                normals, slope = self._surface_normals(points_W, X_WP)
            F_n = float(sign * info.F_Ac_W().translational() @ normals[-1])  # pressing the wheel off the part
            if not F_n > 0.0:
                continue
            xy, speed = np.empty((nv + 1, 2)), np.empty(nv + 1)  # the vertices, then the centroid
            _plate_points(points_W, X_WP, X_WW, V_W, V_P, self._omega, normals, xy, speed)
            moment = np.zeros(2)
            # The pressure's integral over the surface itself: dA = dx dy / n_z on a curved part.
            integral = field_moments(xy, p if slope is None else p / slope[:nv], triangles, moment)
            if not integral > 0.0:
                continue
            rate = (self.k_p * F_n / integral) * p * speed[:nv]  # dh/dt along the normal
            if slope is not None:  # the height field lowers by dh / n_z along S's z
                rate = rate / slope[:nv]
            rec.grid.deposit_mesh(xy[:nv], rate, triangles, dt)
            F_n_total += F_n
            if slope is None:  # a uniform slip speed over the plane: the centroid's
                Fv += F_n * float(speed[nv])
            else:  # the pressure-weighted mean over the curved patch, where it varies
                Fv += F_n * field_moments(xy, p * speed[:nv] / slope[:nv], triangles, np.zeros(2)) / integral
            centre_num += moment
            weight += integral
        if results.num_point_pair_contacts():
            rec.point_contact_samples += 1
        rec.t.append(t)
        rec.dt.append(dt)
        rec.F_n.append(F_n_total)
        rec.v.append(Fv / F_n_total if F_n_total > 0 else 0.0)
        rec.centre.append(centre_num / weight if weight > 0 else np.full(2, np.nan))


def _surface_mesh(surface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact surface's vertices in world followed by its centroid (n + 1, 3), the
    elastic pressure at the vertices (n,), and its faces as triangles of vertex indices
    (m, 3): polygon faces fanned from their first vertex (the field is linear on each face,
    its vertex values shared; removal.fan_faces), triangle surfaces as they are."""
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
        triangles = np.array(
            [[t.vertex(0), t.vertex(1), t.vertex(2)] for t in mesh.triangles()], dtype=np.int64
        ).reshape(-1, 3)
    else:
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
        triangles = fan_faces(np.asarray(mesh.face_data(), dtype=np.int64))
    nv = mesh.num_vertices()
    points = np.empty((nv + 1, 3))
    points[:nv] = np.array(list(map(mesh.vertex, range(nv)))).reshape(nv, 3)
    points[nv] = surface.centroid()
    pressure = np.fromiter(map(field.EvaluateAtVertex, range(nv)), dtype=float, count=nv)
    return points, pressure, triangles
