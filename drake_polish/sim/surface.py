"""Workpiece surfaces (numpy, and Drake's OBJ reader): the shipped curved workpieces as
closed triangle meshes, the checks a mesh must pass to be a workpiece, and its top surface as
the height field the tool presses on.

Frame S is the plate's surface frame, kept for every workpiece: the origin on the top
surface, z the outward normal there, x and y the plate's. A workpiece mesh is given in S, in
metres; scenario.workpiece poses S in base as it poses the plate. The top surface is what a
ray along -z_S meets first: the surface a tool pressing from above touches.

The shipped meshes (models/workpiece/*.obj, written by `python -m drake_polish.sim.surface`)
are slabs: a top surface z = h(x, y) over the plate's 300 x 200 mm footprint, flat sides and a
flat bottom `thickness` below the top's lowest point, so each is a closed, outward-oriented
solid (what Drake's rigid hydroelastic mesh and the removal map's volume identity rely on).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_polish.errors import InputError
from drake_polish.scenario import package_path

# The plate's footprint (x, y), scenario.WorkpieceConfig.size.
FOOTPRINT = (0.30, 0.20)
# The slab's bottom below the top's lowest point. 40 mm, not the plate's 12: the bottom's
# long triangles within ~12 mm of the felt slowed a press 7x (the concave trough, lowest at
# the wheel), at 40 mm the contact costs what it does on the convex slab.
THICKNESS = 0.040


# -- the shipped surfaces: h(x, y) in S, h(0, 0) = 0 and grad h(0, 0) = 0 --------------------
def cylinder_height(radius: float, convex: bool = True):
    """A cylinder's section with its axis along S x: curving across y (the strokes' direction),
    convex (bulging up) or concave (a trough)."""
    sign = 1.0 if convex else -1.0

    def h(x, y):
        return sign * (np.sqrt(radius * radius - np.asarray(y) ** 2) - radius) + 0.0 * np.asarray(x)

    return h


def saddle_height(radius_x: float, radius_y: float):
    """A doubly curved patch: concave along x with radius radius_x, convex along y with
    radius_y at the origin (principal curvatures of opposite sign)."""

    def h(x, y):
        x, y = np.asarray(x), np.asarray(y)
        return x * x / (2.0 * radius_x) - y * y / (2.0 * radius_y)

    return h


# The shipped workpieces: name -> (height, spacing (dx, dy) of the top grid in m). The chord
# error of a grid step s on radius R is s^2 / (8 R): 2.5 um at 2 mm on 200 mm, 3 um at 3 mm
# on 400 mm, against the felt's 1.25 mm indentation.
SHIPPED = {
    "curved_convex": (cylinder_height(0.200, convex=True), (0.010, 0.002)),
    "curved_concave": (cylinder_height(0.300, convex=False), (0.010, 0.002)),
    "freeform": (saddle_height(0.400, 0.250), (0.003, 0.003)),
}


def slab_mesh(height, footprint=FOOTPRINT, thickness=THICKNESS, spacing=(0.005, 0.005)):
    """A closed slab: the top z = height(x, y) on a grid over the footprint (centred on the
    origin), vertical sides and a flat bottom `thickness` below the top's lowest point.
    Returns (vertices (N, 3), triangles (M, 3) int), outward-facing (counter-clockwise seen
    from outside)."""
    nx = int(round(footprint[0] / spacing[0])) + 1
    ny = int(round(footprint[1] / spacing[1])) + 1
    x = np.linspace(-footprint[0] / 2, footprint[0] / 2, nx)
    y = np.linspace(-footprint[1] / 2, footprint[1] / 2, ny)
    X, Y = np.meshgrid(x, y, indexing="ij")
    Z = np.asarray(height(X, Y), float) * np.ones_like(X)
    top = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(nx * ny).reshape(nx, ny)
    v00, v10, v01, v11 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()
    tris = [np.column_stack([v00, v10, v11]), np.column_stack([v00, v11, v01])]
    # The top's boundary, counter-clockwise seen from above.
    ring = np.concatenate([idx[:, 0], idx[-1, 1:], idx[-2::-1, -1], idx[0, -2:0:-1]])
    z_bottom = Z.min() - thickness
    bottom = top[ring].copy()
    bottom[:, 2] = z_bottom
    n_top, n_ring = len(top), len(ring)
    centre = n_top + n_ring
    i, j = ring, np.roll(ring, -1)
    ib = n_top + np.arange(n_ring)
    jb = np.roll(ib, -1)
    tris += [np.column_stack([i, ib, j]), np.column_stack([j, ib, jb])]  # sides
    tris.append(np.column_stack([np.full(n_ring, centre), jb, ib]))  # bottom, facing down
    vertices = np.vstack([top, bottom, [[0.0, 0.0, z_bottom]]])
    return vertices, np.vstack(tris).astype(np.int64)


def write_obj(path, vertices, triangles, header: str = "") -> None:
    """A Wavefront OBJ of the mesh (positions to 1e-7 m; faces 1-based)."""
    lines = [f"# {line}" for line in header.splitlines()]
    lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles]
    Path(path).write_text("\n".join(lines) + "\n")


# -- what a workpiece mesh must be -----------------------------------------------------------
def mesh_problem(vertices, triangles) -> str | None:
    """Why the mesh cannot be a workpiece, or None: every edge shared by exactly two
    triangles (closed and manifold), every edge walked once in each direction (consistently
    oriented), a positive enclosed volume (outward-facing), no degenerate triangle."""
    V = np.asarray(vertices, float)
    T = np.asarray(triangles, np.int64)
    if len(T) == 0:
        return "has no triangles"
    e = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    undirected, counts = np.unique(np.sort(e, axis=1), axis=0, return_counts=True)
    if (counts == 1).any():
        return f"is not closed: {int((counts == 1).sum())} edges belong to one triangle only"
    if (counts > 2).any():
        return f"is not manifold: {int((counts > 2).sum())} edges belong to more than two triangles"
    _, directed_counts = np.unique(e, axis=0, return_counts=True)
    if (directed_counts > 1).any():
        return "is not consistently oriented: neighbouring triangles wind in the same direction along an edge"
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    cross = np.cross(b - a, c - a)
    if (np.linalg.norm(cross, axis=1) < 1e-18).any():
        return "has degenerate (zero-area) triangles"
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    if volume <= 0.0:
        return f"faces inward (enclosed volume {volume:.3g} m^3 < 0): reverse its triangles' winding"
    return None


def load_workpiece_mesh(mesh: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3), triangles (M, 3)) of workpiece.mesh (a package URL or a path; the
    scenario checked that it is an .obj file), read by Drake's OBJ reader as Drake reads it
    for the station. Raises InputError naming the file and the problem: not readable, or not
    a closed, manifold, outward-facing mesh (mesh_problem)."""
    path = package_path(mesh)
    stat = path.stat()
    return _read_mesh(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _read_mesh(path: str, mtime_ns: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    from pydrake.geometry import ReadObjToTriangleSurfaceMesh

    try:
        surface = ReadObjToTriangleSurfaceMesh(Path(path), 1.0)
    except Exception as err:
        raise InputError(path, f"not a readable OBJ mesh: {' '.join(str(err).split())}") from None
    vertices = np.array(surface.vertices(), float).reshape(-1, 3)
    triangles = np.array([[e.vertex(k) for k in range(3)] for e in surface.triangles()], np.int64)
    problem = mesh_problem(vertices, triangles)
    if problem is not None:
        hint = " (an OBJ exported with split vertices needs them welded)" if "not closed" in problem else ""
        raise InputError(path, f"the workpiece mesh {problem}{hint}")
    vertices.setflags(write=False)
    triangles.setflags(write=False)
    return vertices, triangles


# -- the top surface -------------------------------------------------------------------------
@dataclass
class Projection:
    """Points of the top surface under query xy (K, 2) in S: p (K, 3), unit outward normal n
    (K, 3), and `inside` (K,) False where the ray along -z_S misses the mesh (p, n NaN)."""

    p: np.ndarray
    n: np.ndarray
    inside: np.ndarray


class TopSurface:
    """The top surface of a closed mesh in S, as seen from +z_S: `project(xy)` gives the
    point a ray along -z_S meets first, and the surface normal there, interpolated
    barycentrically from area-weighted vertex normals (a smooth surface's normal to O(h^2)
    on a grid of step h, where the faces' own normals are only O(h)).

    Triangles are binned on a grid of `bin_size` in xy, so a query costs the few triangles
    of its bin."""

    def __init__(self, vertices, triangles, bin_size: float = 0.005):
        V = np.asarray(vertices, float)
        T = np.asarray(triangles, np.int64)
        a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        face_n = np.cross(b - a, c - a)  # length 2 x area
        up = face_n[:, 2] > 1e-12 * np.linalg.norm(face_n, axis=1)
        self.V = V
        self.T = T[up]
        vertex_n = np.zeros_like(V)
        for k in range(3):
            np.add.at(vertex_n, self.T[:, k], face_n[up])
        norms = np.linalg.norm(vertex_n, axis=1, keepdims=True)
        self.vertex_n = np.divide(vertex_n, norms, out=np.zeros_like(vertex_n), where=norms > 0)
        self.bin_size = float(bin_size)
        xy = V[self.T][:, :, :2]  # (M, 3, 2)
        lo, hi = xy.min(axis=1), xy.max(axis=1)
        self.origin = lo.min(axis=0)
        self.extent_xy = (lo.min(axis=0), hi.max(axis=0))
        i0 = np.floor((lo - self.origin) / self.bin_size).astype(int)
        i1 = np.floor((hi - self.origin) / self.bin_size).astype(int)
        self.shape = tuple(i1.max(axis=0) + 1)
        bins: dict[int, list] = {}
        for m in range(len(self.T)):
            for bx in range(i0[m, 0], i1[m, 0] + 1):
                for by in range(i0[m, 1], i1[m, 1] + 1):
                    bins.setdefault(bx * self.shape[1] + by, []).append(m)
        self._bins = {k: np.asarray(v, np.int64) for k, v in bins.items()}

    def project(self, xy) -> Projection:
        q = np.atleast_2d(np.asarray(xy, float))
        K = len(q)
        p = np.full((K, 3), np.nan)
        n = np.full((K, 3), np.nan)
        best_z = np.full(K, -np.inf)
        b = np.floor((q - self.origin) / self.bin_size).astype(int)
        valid = (b >= 0).all(axis=1) & (b[:, 0] < self.shape[0]) & (b[:, 1] < self.shape[1])
        key = np.where(valid, b[:, 0] * self.shape[1] + b[:, 1], -1)
        for k in np.unique(key[valid]):
            cand = self._bins.get(int(k))
            if cand is None:
                continue
            rows = np.flatnonzero(key == k)
            tri = self.V[self.T[cand]]  # (C, 3, 3)
            w = _barycentric(q[rows], tri[:, :, :2])  # (R, C, 3)
            hit = (w >= -1e-12).all(axis=2)
            z = np.einsum("rck,ck->rc", w, tri[:, :, 2])
            z = np.where(hit, z, -np.inf)
            c_best = np.argmax(z, axis=1)
            z_best = z[np.arange(len(rows)), c_best]
            better = z_best > best_z[rows]
            r = rows[better]
            if len(r) == 0:
                continue
            wb = w[better, c_best[better]]  # (R', 3)
            verts = self.T[cand[c_best[better]]]  # (R', 3)
            best_z[r] = z_best[better]
            p[r] = np.column_stack([q[r], z_best[better]])
            nn = np.einsum("rk,rkj->rj", wb, self.vertex_n[verts])
            n[r] = nn / np.linalg.norm(nn, axis=1, keepdims=True)
        return Projection(p=p, n=n, inside=np.isfinite(best_z))


def tool_rotations(n) -> np.ndarray:
    """(K, 3, 3) tool orientations pressing along the outward normals n (K, 3): tool z = -n
    (into the part), tool x the frame's x made tangent, y = z x x. On the plate (n = z) this is
    the pose of the flat station, R_x(pi): x along the plate's x, y and z flipped."""
    n = np.atleast_2d(np.asarray(n, float))
    z = -n / np.linalg.norm(n, axis=1, keepdims=True)
    x = np.array([1.0, 0.0, 0.0]) - z[:, :1] * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)


def _barycentric(q, tri_xy):
    """Barycentric coordinates (R, C, 3) of points q (R, 2) in triangles tri_xy (C, 3, 2)."""
    a, b, c = tri_xy[:, 0], tri_xy[:, 1], tri_xy[:, 2]
    v0, v1 = b - a, c - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]  # > 0 for an upward face
    d = q[:, None, :] - a[None, :, :]
    w1 = (d[..., 0] * v1[:, 1] - d[..., 1] * v1[:, 0]) / det
    w2 = (v0[:, 0] * d[..., 1] - v0[:, 1] * d[..., 0]) / det
    return np.stack([1.0 - w1 - w2, w1, w2], axis=-1)


def write_shipped_meshes(directory) -> list[Path]:
    """Writes SHIPPED's meshes as directory/<name>.obj; returns their paths."""
    out = []
    for name, (height, spacing) in SHIPPED.items():
        vertices, triangles = slab_mesh(height, spacing=spacing)
        problem = mesh_problem(vertices, triangles)
        assert problem is None, f"{name}: {problem}"
        path = Path(directory) / f"{name}.obj"
        write_obj(
            path,
            vertices,
            triangles,
            header=f"drake_polish workpiece '{name}' in its surface frame S (m); "
            "written by `python -m drake_polish.sim.surface`",
        )
        out.append(path)
    return out


if __name__ == "__main__":
    for written in write_shipped_meshes(Path(__file__).resolve().parents[1] / "models" / "workpiece"):
        print(written)
