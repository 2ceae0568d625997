"""Preston material removal on the plate: the numpy core (no Drake).

Preston's law: the removed depth grows at dh/dt = k_p p v at each point of the plate under
the contact patch, p the contact pressure (Pa), v the slip speed of the felt over the plate
(m/s), k_p the Preston coefficient (m^2/N). Summed over the plate, the removed volume grows
at k_p * integral(p v dA), which is k_p F_n v where the slip speed is uniform over the patch
(a wheel whose spin axis lies in the plate's plane: the tangential part of omega x r is the
same everywhere on the plane).

`RemovalGrid` holds the depth map on a regular grid of cell centres in the plate's frame
(x, y of the plate's top surface, from its centre; cell 0.25 mm by default) and adds to it
dt times the removal rate of a tiling of triangles (the contact surface's faces, fanned)
with a linearly varying rate: a point sample of dh/dt at each cell centre. Its volume is the
midpoint rule of Preston's integral; the pressure vanishes at the patch's edge, so it is
accurate to ~(cell / patch)^2, and every sample's exact integral is kept beside it
(RemovalRecord) for the identity check.

The drake side (systems/removal_map.py) turns each hydroelastic contact surface into these
triangles; `removal_metrics` reads the map along the path's centreline (the contact
centroid's track), `save_removal` / `load_removal` write removal.npz, `plot_removal` the PNG.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from drake_polish.fileio import atomic_path, write_npz

DEFAULT_PRESTON_COEFFICIENT = 1e-14  # m^2/N (metal polishing with compound: 1e-15 to 1e-13)
DEFAULT_CELL_SIZE = 0.00025  # m


@dataclass
class RemovalGrid:
    """A depth map (m) on cell centres x (nx,), y (ny,) in the plate's frame; depth[iy, ix].
    The array is allocated on the first deposit (a grid that never sees contact stays small)."""

    x0: float  # the first cell centre, m
    y0: float
    nx: int
    ny: int
    cell: float  # m
    k_p: float = DEFAULT_PRESTON_COEFFICIENT  # m^2/N, recorded with the map
    depth: np.ndarray = None
    lost_volume: float = 0.0  # m^3 of the removal beyond the grid's cells

    @classmethod
    def covering(
        cls, x_range, y_range, cell: float = DEFAULT_CELL_SIZE, k_p: float = DEFAULT_PRESTON_COEFFICIENT
    ) -> "RemovalGrid":
        """Cells of size `cell` covering [x_range] x [y_range] (m), e.g. the plate's outline."""
        if not (math.isfinite(cell) and cell > 0):
            raise ValueError(f"cell must be > 0 (got {cell})")
        nx = max(1, int(math.ceil((x_range[1] - x_range[0]) / cell - 1e-9)))
        ny = max(1, int(math.ceil((y_range[1] - y_range[0]) / cell - 1e-9)))
        cx, cy = 0.5 * (x_range[0] + x_range[1]), 0.5 * (y_range[0] + y_range[1])
        return cls(
            x0=cx - 0.5 * (nx - 1) * cell, y0=cy - 0.5 * (ny - 1) * cell, nx=nx, ny=ny, cell=float(cell), k_p=float(k_p)
        )

    @property
    def x(self) -> np.ndarray:
        return self.x0 + self.cell * np.arange(self.nx)

    @property
    def y(self) -> np.ndarray:
        return self.y0 + self.cell * np.arange(self.ny)

    def depth_map(self) -> np.ndarray:
        return np.zeros((self.ny, self.nx)) if self.depth is None else self.depth

    def volume(self) -> float:
        """The removed volume on the grid, m^3."""
        return 0.0 if self.depth is None else float(self.depth.sum() * self.cell * self.cell)

    def deposit_triangles(self, tri: np.ndarray, rate: np.ndarray, dt: float) -> float:
        """Adds dt times the removal rate dh/dt (m/s) of the triangles tri (m, 3, 2) (plate
        xy, m; a tiling, e.g. a contact surface's faces fanned) to the depth at each cell
        centre they cover, the rate (m, 3) given at their corners and linear in between.
        Returns the volume added (m^3: the sum over the cells, each cell's depth x its area).

        The depth rate is sampled at the cell centres: a point sample of dh/dt = k_p p v on
        the grid. Its volume is the midpoint rule of integral(k_p p v dA); the hydroelastic
        pressure falls to zero at the patch's edge, so the rule's error is of the order of
        (cell / patch size)^2 (tests/sim/test_removal_map.py measures it on the station)."""
        tri = np.ascontiguousarray(tri, dtype=float).reshape(-1, 3, 2)
        rate = np.ascontiguousarray(rate, dtype=float).reshape(-1, 3)
        m = tri.shape[0]
        return self.deposit_mesh(tri.reshape(-1, 2), rate.reshape(-1), np.arange(3 * m).reshape(m, 3), dt)

    def deposit_mesh(self, xy: np.ndarray, rate: np.ndarray, triangles: np.ndarray, dt: float) -> float:
        """deposit_triangles on an indexed mesh: vertices xy (n, 2) (plate xy, m), the rate
        dh/dt (m/s) at each vertex rate (n,), triangles (m, 3) vertex indices (a tiling). A
        contact surface's vertices are shared by several faces: what is computed per vertex
        (its position on the plate, its pressure and slip speed) is computed once."""
        xy = np.ascontiguousarray(xy, dtype=float).reshape(-1, 2)
        rate = np.ascontiguousarray(rate, dtype=float).reshape(-1)
        triangles = np.ascontiguousarray(triangles, dtype=np.int64).reshape(-1, 3)
        if triangles.shape[0] == 0 or dt <= 0:
            return 0.0
        if self.depth is None:
            self.depth = np.zeros((self.ny, self.nx))
        out = np.zeros(2)
        _rasterise(xy, rate, triangles, float(dt), self.x0, self.y0, self.cell, self.depth, out)
        self.lost_volume += float(out[1])
        return float(out[0])

    def sample(self, xy: np.ndarray) -> np.ndarray:
        """The depth bilinearly interpolated at points xy (k, 2) (0 off the grid)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        d = self.depth_map()
        fx = (xy[:, 0] - self.x0) / self.cell
        fy = (xy[:, 1] - self.y0) / self.cell
        ix = np.clip(np.floor(fx).astype(np.int64), 0, max(self.nx - 2, 0))
        iy = np.clip(np.floor(fy).astype(np.int64), 0, max(self.ny - 2, 0))
        tx, ty = fx - ix, fy - iy
        ok = (tx >= 0) & (tx <= 1) & (ty >= 0) & (ty <= 1) & (self.nx > 1) & (self.ny > 1)
        ix1, iy1 = np.minimum(ix + 1, self.nx - 1), np.minimum(iy + 1, self.ny - 1)
        out = (
            d[iy, ix] * (1 - tx) * (1 - ty)
            + d[iy, ix1] * tx * (1 - ty)
            + d[iy1, ix] * (1 - tx) * ty
            + d[iy1, ix1] * tx * ty
        )
        return np.where(ok, out, 0.0)


@njit(cache=True)
def _clipped_integral(px, py, pv, xlo, xhi, ylo, yhi):
    """The integral of a linear field over the part of a polygon (vertices px, py, values pv)
    inside the rectangle [xlo, xhi] x [ylo, yhi]: Sutherland-Hodgman clipping against each
    side (a linear field's value at a cut is the edge's interpolation), then the fan's
    triangles' areas times their mean values."""
    for side in range(4):
        n = px.size
        qx, qy, qv = np.empty(n + 4), np.empty(n + 4), np.empty(n + 4)
        m = 0
        for k in range(n):
            k1 = (k + 1) % n
            # signed distance inside the side's half-plane (>= 0 inside)
            if side == 0:
                s0, s1 = px[k] - xlo, px[k1] - xlo
            elif side == 1:
                s0, s1 = xhi - px[k], xhi - px[k1]
            elif side == 2:
                s0, s1 = py[k] - ylo, py[k1] - ylo
            else:
                s0, s1 = yhi - py[k], yhi - py[k1]
            if s0 >= 0.0:
                qx[m], qy[m], qv[m] = px[k], py[k], pv[k]
                m += 1
            if (s0 >= 0.0) != (s1 >= 0.0):
                t = s0 / (s0 - s1)
                qx[m] = px[k] + t * (px[k1] - px[k])
                qy[m] = py[k] + t * (py[k1] - py[k])
                qv[m] = pv[k] + t * (pv[k1] - pv[k])
                m += 1
        px, py, pv = qx[:m], qy[:m], qv[:m]
        if m < 3:
            return 0.0
    total = 0.0
    for k in range(1, px.size - 1):
        area = 0.5 * abs((px[k] - px[0]) * (py[k + 1] - py[0]) - (py[k] - py[0]) * (px[k + 1] - px[0]))
        total += area * (pv[0] + pv[k] + pv[k + 1]) / 3.0
    return total


@njit(cache=True)
def _rasterise(xy, rate, tri, dt, x0, y0, c, depth, out):
    """deposit_mesh's kernel (compiled: ~200 triangles over ~5000 cells, 50 times a
    simulated second). Adds dt * rate(centre) at each cell centre inside a triangle (corner
    j of triangle k is vertex tri[k, j]), once per cell (a centre on an edge two triangles
    share counts for the first); out[0] += the volume added, out[1] += the volume of the
    triangles' parts beyond the grid's cells (the exact integral of the linear rate there)."""
    ny, nx = depth.shape
    m = tri.shape[0]
    # The window of cells the triangles touch, and which of its cells got their sample.
    lo_x, lo_y, hi_x, hi_y = nx, ny, -1, -1
    for k in range(m):
        for j in range(3):
            ix = int(np.floor((xy[tri[k, j], 0] - x0) / c))
            iy = int(np.floor((xy[tri[k, j], 1] - y0) / c))
            lo_x, lo_y = min(lo_x, ix), min(lo_y, iy)
            hi_x, hi_y = max(hi_x, ix + 1), max(hi_y, iy + 1)
    lo_x, lo_y = max(lo_x, 0), max(lo_y, 0)
    hi_x, hi_y = min(hi_x, nx - 1), min(hi_y, ny - 1)
    if hi_x < lo_x or hi_y < lo_y:
        wx, wy = 1, 1
    else:
        wx, wy = hi_x - lo_x + 1, hi_y - lo_y + 1
    seen = np.zeros((wy, wx), dtype=np.bool_)
    area_cell = c * c
    for k in range(m):
        a, b, d = tri[k, 0], tri[k, 1], tri[k, 2]
        ra, rb, rd = rate[a], rate[b], rate[d]
        ax, ay = xy[a, 0], xy[a, 1]
        bx, by = xy[b, 0] - ax, xy[b, 1] - ay
        dx, dy = xy[d, 0] - ax, xy[d, 1] - ay
        det = bx * dy - by * dx
        xmin = min(ax, ax + bx, ax + dx)
        xmax = max(ax, ax + bx, ax + dx)
        ymin = min(ay, ay + by, ay + dy)
        ymax = max(ay, ay + by, ay + dy)
        i0 = int(np.ceil((xmin - x0) / c - 1e-12))
        i1 = int(np.floor((xmax - x0) / c + 1e-12))
        j0 = int(np.ceil((ymin - y0) / c - 1e-12))
        j1 = int(np.floor((ymax - y0) / c + 1e-12))
        if i0 < 0 or j0 < 0 or i1 > nx - 1 or j1 > ny - 1:
            # Only the part beyond the grid's cells is lost; the rest is deposited below.
            whole = 0.5 * abs(det) * (ra + rb + rd) / 3.0
            inside = _clipped_integral(
                np.array([ax, ax + bx, ax + dx]),
                np.array([ay, ay + by, ay + dy]),
                np.array([ra, rb, rd]),
                x0 - 0.5 * c,
                x0 + (nx - 0.5) * c,
                y0 - 0.5 * c,
                y0 + (ny - 0.5) * c,
            )
            out[1] += (whole - inside) * dt
            i0, j0 = max(i0, 0), max(j0, 0)
            i1, j1 = min(i1, nx - 1), min(j1, ny - 1)
        if det == 0.0:
            continue
        for j in range(j0, j1 + 1):
            py = y0 + c * j - ay
            for i in range(i0, i1 + 1):
                px = x0 + c * i - ax
                u = (px * dy - py * dx) / det
                v = (bx * py - by * px) / det
                if u < 0.0 or v < 0.0 or u + v > 1.0:
                    continue
                if seen[j - lo_y, i - lo_x]:
                    continue
                seen[j - lo_y, i - lo_x] = True
                dh = dt * (ra * (1.0 - u - v) + rb * u + rd * v)
                depth[j, i] += dh
                out[0] += dh * area_cell


def polygon_fan(vertices: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A convex polygon (k, 2) with a linear field's values (k,) at its corners as k - 2
    triangles (fan from the first corner) and their corner values: (tri, rate)."""
    k = len(vertices)
    idx = np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], axis=1)
    return np.asarray(vertices, float)[idx], np.asarray(values, float)[idx]


@njit(cache=True)
def fan_faces(face_data: np.ndarray) -> np.ndarray:
    """Polygon faces in Drake's PolygonSurfaceMesh.face_data() encoding (for each face its
    vertex count n, then its n vertex indices) as triangles (m, 3) of vertex indices, each
    face fanned from its first vertex, in face order (polygon_fan's fan, per face)."""
    m, k = 0, 0
    while k < face_data.shape[0]:
        m += max(face_data[k] - 2, 0)
        k += face_data[k] + 1
    out = np.empty((m, 3), dtype=np.int64)
    i, k = 0, 0
    while k < face_data.shape[0]:
        n = face_data[k]
        for j in range(1, n - 1):
            out[i, 0] = face_data[k + 1]
            out[i, 1] = face_data[k + 1 + j]
            out[i, 2] = face_data[k + 2 + j]
            i += 1
        k += n + 1
    return out


@njit(cache=True)
def field_moments(xy: np.ndarray, values: np.ndarray, triangles: np.ndarray, moment: np.ndarray) -> float:
    """A field linear on each triangle (values (n,) at the vertices xy (n, 2), triangles
    (m, 3) vertex indices): returns its integral over the triangles, sum of area_k times
    the mean of its corner values (exact for a linear field), and adds to moment (2,) the
    same sum weighted by each triangle's centroid (the field-weighted centre, at the faces'
    resolution, is moment / integral)."""
    total = 0.0
    for k in range(triangles.shape[0]):
        a, b, d = triangles[k, 0], triangles[k, 1], triangles[k, 2]
        e0x, e0y = xy[b, 0] - xy[a, 0], xy[b, 1] - xy[a, 1]
        e1x, e1y = xy[d, 0] - xy[a, 0], xy[d, 1] - xy[a, 1]
        w = 0.5 * abs(e0x * e1y - e0y * e1x) * ((values[a] + values[b] + values[d]) / 3.0)
        total += w
        moment[0] += w * ((xy[a, 0] + xy[b, 0] + xy[d, 0]) / 3.0)
        moment[1] += w * ((xy[a, 1] + xy[b, 1] + xy[d, 1]) / 3.0)
    return total


# -- the run's record ------------------------------------------------------------------------
@dataclass
class RemovalRecord:
    """What the removal map of a run holds: the grid, and per accumulation sample the time,
    the interval it stands for, the normal force, the slip speed at the contact centroid and
    the pressure-weighted centroid of the patch in the plate frame (the track's centreline)."""

    grid: RemovalGrid
    rate_hz: float
    t: list = field(default_factory=list)
    dt: list = field(default_factory=list)
    F_n: list = field(default_factory=list)
    v: list = field(default_factory=list)
    centre: list = field(default_factory=list)  # (2,) per sample in contact, else nan
    point_contact_samples: int = 0  # fallback point contacts (no surface, nothing deposited)

    def preston_integral(self) -> float:
        """k_p times the time integral of F_n v over the samples (m^3)."""
        return float(self.grid.k_p * np.sum(np.asarray(self.F_n) * np.asarray(self.v) * np.asarray(self.dt)))

    def path(self) -> np.ndarray:
        """The contact centroid's track in the plate frame (k, 2), samples in contact only."""
        c = np.asarray(self.centre, float).reshape(-1, 2)
        return c[np.isfinite(c).all(axis=1)]


def centreline(path_xy: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The path resampled at equal arc length `spacing`: (s (k,), xy (k, 2)); repeated points
    (the wheel at rest) dropped."""
    p = np.asarray(path_xy, float).reshape(-1, 2)
    if len(p) < 2:
        return np.zeros(len(p)), p
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-12])
    s, p = s[keep], p[keep]
    if s[-1] <= 0:
        return np.zeros(1), p[:1]
    s_new = np.arange(0.0, s[-1] + 1e-12, spacing)
    return s_new, np.stack([np.interp(s_new, s, p[:, 0]), np.interp(s_new, s, p[:, 1])], axis=1)


def track_width_at_half_depth(grid: RemovalGrid, xy: np.ndarray, reach: float = 0.05) -> np.ndarray:
    """At each centreline point (k, 2), the width (m) of the contiguous region across the
    local path direction where the depth is at least half the centreline's depth there
    (linear interpolation of the crossings; nan where the region reaches `reach` or the
    depth is zero)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(xy) < 2:
        return np.full(len(xy), np.nan)
    tangent = np.gradient(xy, axis=0)
    tangent /= np.maximum(np.hypot(*tangent.T), 1e-300)[:, None]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    step = 0.5 * grid.cell
    offs = np.arange(-reach, reach + 0.5 * step, step)
    pts = xy[:, None, :] + offs[None, :, None] * normal[:, None, :]
    prof = grid.sample(pts.reshape(-1, 2)).reshape(len(xy), len(offs))
    mid = len(offs) // 2
    width = np.full(len(xy), np.nan)
    for i in range(len(xy)):
        row = prof[i]
        half = 0.5 * row[mid]
        if not half > 0:
            continue
        below = row < half
        left = np.nonzero(below[:mid])[0]
        right = np.nonzero(below[mid:])[0]
        if not left.size or not right.size:
            continue
        l, r = left[-1], mid + right[0]
        # crossings between l and l + 1, r - 1 and r
        xl = offs[l] + (half - row[l]) / (row[l + 1] - row[l]) * step
        xr = offs[r - 1] + (row[r - 1] - half) / (row[r - 1] - row[r]) * step
        width[i] = xr - xl
    return width


def shift_rms(depth: np.ndarray, reference: np.ndarray, max_shift: int) -> np.ndarray:
    """The RMS of (depth shifted by (rows, columns)) - reference at every shift up to
    `max_shift` cells along each axis, (2 k + 1, 2 k + 1) indexed by shift + k: the depth at
    [y, x] compared with the reference at [y + rows, x + columns], zero outside the maps (depth
    shifted off the map counts against zero), over their ny nx cells as the unshifted
    difference's. From one FFT cross-correlation: |a - S b|^2 = |a|^2 + |b|^2 - 2 (a * b)(S),
    exact with the zero padding."""
    a, b = np.asarray(depth, float), np.asarray(reference, float)
    if a.shape != b.shape:
        raise ValueError(f"maps of different shapes {a.shape}, {b.shape}")
    k = int(max_shift)
    shape = (a.shape[0] + 2 * k, a.shape[1] + 2 * k)
    fa, fb = np.fft.rfft2(a, shape), np.fft.rfft2(b, shape)
    corr = np.fft.irfft2(fb * np.conj(fa), shape)  # corr[i, j] = sum a[y, x] b[y + i, x + j]
    shifts = np.arange(-k, k + 1)
    window = corr[np.ix_(shifts % shape[0], shifts % shape[1])]
    # a shifted by (i, j) keeps all of |a|^2 (the padding holds it)
    sse = np.sum(a * a) + np.sum(b * b) - 2.0 * window
    return np.sqrt(np.maximum(sse, 0.0) / a.size)


def best_shift(rms: np.ndarray) -> tuple[float, tuple[int, int]]:
    """The smallest entry of a shift_rms window and its shift (rows, columns)."""
    k = rms.shape[0] // 2
    i, j = np.unravel_index(int(np.argmin(rms)), rms.shape)
    return float(rms[i, j]), (int(i) - k, int(j) - k)


def shifted_difference(depth: np.ndarray, reference: np.ndarray, max_shift: int) -> tuple[float, tuple[int, int]]:
    """The smallest shift_rms over every shift of `depth` by up to `max_shift` cells along
    each axis, and that shift (rows, columns): the part of a depth difference that a rigid
    offset of the track (a plate moved under the path) does not explain."""
    return best_shift(shift_rms(depth, reference, max_shift))


def removal_metrics(record: RemovalRecord) -> dict:
    """metrics.json's removal entries: volume, maximum depth, the depth along the track's
    centreline (mean, std, coefficient of variation, on the centroid's path resampled at one
    cell of arc length), the median track width at half depth, and what went into them."""
    g = record.grid
    s, xy = centreline(record.path(), g.cell)
    depth = g.sample(xy) if len(xy) else np.zeros(0)
    width = track_width_at_half_depth(g, xy) if len(xy) else np.zeros(0)
    mean = float(depth.mean()) if depth.size else 0.0
    std = float(depth.std()) if depth.size else 0.0
    return {
        "removal_volume_m3": g.volume(),
        "removal_depth_max_m": float(g.depth_map().max()),
        "removal_centreline_depth_mean_m": mean,
        "removal_centreline_depth_std_m": std,
        "removal_centreline_depth_cov": std / mean if mean > 0 else None,
        "removal_track_width_m": float(np.nanmedian(width)) if np.isfinite(width).any() else None,
        "removal_centreline_length_m": float(s[-1]) if len(s) else 0.0,
        "removal_preston_integral_m3": record.preston_integral(),
        "removal_lost_volume_m3": g.lost_volume,
        "removal_preston_coefficient": g.k_p,
        "removal_cell_m": g.cell,
        "removal_rate_hz": record.rate_hz,
        "removal_point_contact_samples": record.point_contact_samples,
    }


# -- removal.npz -----------------------------------------------------------------------------
REMOVAL_KEYS = {
    "depth": "(ny, nx) m, removed depth, on the cell centres (cropped to where there is removal)",
    "x": "(nx,) m, cell centres along the plate frame's x (from the plate's centre)",
    "y": "(ny,) m, cell centres along the plate frame's y",
    "k_p": "() m^2/N, the Preston coefficient (the map is linear in it)",
    "cell": "() m, the cell size",
    "rate_hz": "() the accumulation rate",
    "t": "(k,) s, the accumulation samples' times",
    "dt": "(k,) s, the interval each sample stands for",
    "F_n": "(k,) N, the normal contact force",
    "v": "(k,) m/s, the slip speed at the contact centroid",
    "centre": "(k, 2) m, the pressure-weighted contact centroid in the plate frame (nan out of contact)",
    "lost_volume": "() m^3 deposited off the grid",
}


def save_removal(path, record: RemovalRecord, margin_cells: int = 4) -> None:
    """removal.npz (REMOVAL_KEYS), the map cropped to the cells with removal plus a margin."""
    g = record.grid
    d = g.depth_map()
    rows, cols = np.nonzero(d.any(axis=1))[0], np.nonzero(d.any(axis=0))[0]
    if rows.size:
        r0, r1 = max(rows[0] - margin_cells, 0), min(rows[-1] + margin_cells + 1, g.ny)
        c0, c1 = max(cols[0] - margin_cells, 0), min(cols[-1] + margin_cells + 1, g.nx)
    else:
        r0, r1, c0, c1 = 0, 0, 0, 0
    write_npz(
        path,
        {
            "depth": d[r0:r1, c0:c1],
            "x": g.x[c0:c1],
            "y": g.y[r0:r1],
            "k_p": np.float64(g.k_p),
            "cell": np.float64(g.cell),
            "rate_hz": np.float64(record.rate_hz),
            "t": np.asarray(record.t, float),
            "dt": np.asarray(record.dt, float),
            "F_n": np.asarray(record.F_n, float),
            "v": np.asarray(record.v, float),
            "centre": np.asarray(record.centre, float).reshape(-1, 2),
            "lost_volume": np.float64(g.lost_volume),
        },
    )


def load_removal(path) -> RemovalRecord:
    with np.load(path) as z:
        x, y, cell = z["x"], z["y"], float(z["cell"])
        grid = RemovalGrid(
            x0=float(x[0]) if x.size else 0.0,
            y0=float(y[0]) if y.size else 0.0,
            nx=int(x.size),
            ny=int(y.size),
            cell=cell,
            k_p=float(z["k_p"]),
            depth=np.array(z["depth"], float) if x.size and y.size else None,
            lost_volume=float(z["lost_volume"]),
        )
        return RemovalRecord(
            grid=grid,
            rate_hz=float(z["rate_hz"]),
            t=list(z["t"]),
            dt=list(z["dt"]),
            F_n=list(z["F_n"]),
            v=list(z["v"]),
            centre=list(z["centre"]),
        )


def plot_removal(record: RemovalRecord, path, title: str = "") -> None:
    """A PNG: the depth map (um) with the contact centroid's path drawn on it, and the depth
    along the centreline against arc length."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = record.grid
    d = g.depth_map() * 1e6
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [1.25, 1]})
    if g.nx and g.ny:
        half = 0.5 * g.cell * 1e3
        extent = [g.x[0] * 1e3 - half, g.x[-1] * 1e3 + half, g.y[0] * 1e3 - half, g.y[-1] * 1e3 + half]
        im = ax.imshow(d, origin="lower", extent=extent, cmap="magma", aspect="equal", interpolation="nearest")
        fig.colorbar(im, ax=ax, label="removed depth (um)")
    p = record.path()
    if len(p):
        ax.plot(p[:, 0] * 1e3, p[:, 1] * 1e3, color="cyan", lw=0.6, label="contact centroid")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel("plate x (mm)")
    ax.set_ylabel("plate y (mm)")
    ax.set_title(title or f"Preston removal, k_p = {g.k_p:.2g} m^2/N, cell {g.cell * 1e3:.3g} mm")
    s, xy = centreline(p, g.cell)
    if len(xy):
        bx.plot(s * 1e3, g.sample(xy) * 1e6, lw=0.8)
    bx.set_xlabel("arc length along the centreline (mm)")
    bx.set_ylabel("depth on the centreline (um)")
    bx.grid(alpha=0.3)
    m = removal_metrics(record)
    cov = m["removal_centreline_depth_cov"]
    bx.set_title(f"volume {m['removal_volume_m3'] * 1e9:.4g} mm^3, CoV {cov if cov is None else round(cov, 3)}")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
