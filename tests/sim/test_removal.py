"""The Preston removal core (drake_polish.sim.removal) against hand-computed cases: a
rectangle of known pressure moved at known speed, and volume conservation."""

import numpy as np
import pytest

from drake_polish.sim.removal import (
    RemovalGrid,
    RemovalRecord,
    centreline,
    fan_faces,
    field_moments,
    load_removal,
    polygon_fan,
    removal_metrics,
    save_removal,
    track_width_at_half_depth,
)

K_P, P, V = 1e-14, 8e4, 2.4  # m^2/N, Pa, m/s: dh/dt = 1.92e-9 m/s under the patch
L, W = 0.011, 0.026  # m, the patch's length along the motion (x) and its width (y)
U = 0.02  # m/s, the tool's speed along x


def _moving_rectangle(cell, dt=0.002, T=2.0, x_start=-0.02):
    """The rectangle's print: centre from x_start along +x at U for T s, rate k_p p v."""
    grid = RemovalGrid.covering((-0.05, 0.05), (-0.03, 0.03), cell=cell, k_p=K_P)
    record = RemovalRecord(grid=grid, rate_hz=1.0 / dt)
    rate = K_P * P * V
    for k in range(int(round(T / dt))):
        t = (k + 0.5) * dt  # midpoint of the interval
        cx = x_start + U * t
        corners = np.array([[cx - L / 2, -W / 2], [cx + L / 2, -W / 2], [cx + L / 2, W / 2], [cx - L / 2, W / 2]])
        tri, r = polygon_fan(corners, np.full(4, rate))
        grid.deposit_triangles(tri, r, dt)
        record.t.append(t)
        record.dt.append(dt)
        record.F_n.append(P * L * W)
        record.v.append(V)
        record.centre.append([cx, 0.0])
    return record


def test_moving_rectangle_matches_the_hand_computed_print():
    record = _moving_rectangle(cell=0.00025)
    g = record.grid
    # Volume: k_p p v (w l) T; the same as k_p * integral F_n v dt.
    expected_volume = K_P * P * V * L * W * 2.0
    assert g.volume() == pytest.approx(expected_volume, rel=1e-12)
    assert record.preston_integral() == pytest.approx(expected_volume, rel=1e-12)
    assert g.lost_volume == 0.0
    # A point swept by the whole rectangle spent l / u under it: h = k_p p v l / u.
    h = K_P * P * V * L / U  # 1.056e-9 m
    interior = g.sample(np.array([[x, y] for x in (-0.005, 0.0, 0.005, 0.01) for y in (-0.01, 0.0, 0.01)]))
    np.testing.assert_allclose(interior, h, rtol=0.01)
    # Outside the swept band nothing; the maximum is the interior depth.
    assert g.sample(np.array([[0.0, 0.016], [0.03, 0.0], [-0.04, 0.0]])).max() == 0.0
    assert g.depth_map().max() == pytest.approx(h, rel=0.01)
    # The centreline (y = 0) from the first to the last centre: the end ramps (each l long
    # over a path of U T = 40 mm) at half depth on average; the width at half depth is w.
    m = removal_metrics(record)
    assert m["removal_centreline_length_m"] == pytest.approx(U * (2.0 - 0.002), abs=g.cell)  # resampled per cell
    s, xy = centreline(record.path(), g.cell)
    d = g.sample(xy)
    full = (s > L / 2 + 1e-3) & (s < s[-1] - L / 2 - 1e-3)
    np.testing.assert_allclose(d[full], h, rtol=0.01)
    assert m["removal_track_width_m"] == pytest.approx(W, abs=g.cell)
    assert m["removal_depth_max_m"] == pytest.approx(h, rel=0.01)


def test_a_linear_rate_is_sampled_at_the_cell_centres():
    g = RemovalGrid.covering((-0.01, 0.01), (-0.01, 0.01), cell=0.0005)
    tri = np.array([[[-0.004, -0.003], [0.005, -0.001], [0.0, 0.006]]])
    rate = np.array([[1.0, 2.0, 4.0]])
    area = 0.5 * abs(
        (tri[0, 1, 0] - tri[0, 0, 0]) * (tri[0, 2, 1] - tri[0, 0, 1])
        - (tri[0, 1, 1] - tri[0, 0, 1]) * (tri[0, 2, 0] - tri[0, 0, 0])
    )
    added = g.deposit_triangles(tri, rate, 0.5)
    assert added == pytest.approx(g.volume(), rel=1e-12)
    # The midpoint rule of a rate that does not vanish at the edge: ~cell / size.
    assert g.volume() == pytest.approx(area * 7.0 / 3.0 * 0.5, rel=0.05)
    # At a cell centre inside, exactly dt times the linear rate there.
    ix, iy = 20, 20  # the centre (0.00025, 0.00025)
    assert (g.x[ix], g.y[iy]) == pytest.approx((0.00025, 0.00025))
    M = np.array([tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0]]).T
    u, v = np.linalg.solve(M, np.array([g.x[ix], g.y[iy]]) - tri[0, 0])
    assert g.depth[iy, ix] == pytest.approx(0.5 * (1.0 * (1 - u - v) + 2.0 * u + 4.0 * v), rel=1e-12)
    # Nothing outside the triangle's cells; two triangles sharing an edge count a centre once.
    assert g.sample(np.array([[0.008, 0.008], [-0.008, -0.008]])).max() == 0.0
    g2 = RemovalGrid.covering((-0.01, 0.01), (-0.01, 0.01), cell=0.001)
    square = np.array([[-0.0045, -0.0045], [0.0045, -0.0045], [0.0045, 0.0045], [-0.0045, 0.0045]])
    g2.deposit_triangles(*polygon_fan(square, np.ones(4)), 1.0)
    d = g2.depth[g2.depth > 0]
    np.testing.assert_allclose(d, 1.0, rtol=1e-12)  # the diagonal's centres once
    assert d.size == 81
    assert g2.volume() == pytest.approx(81e-6, rel=1e-12)
    # Reaching off the grid: the part beyond its last cells is counted lost, not the whole
    # triangle (its on-grid part is deposited). The right triangle's height at x is
    # 1 mm (1 - (x - 9 mm) / 11 mm); beyond the edge x_e its area is (20 mm - x_e) h(x_e) / 2.
    x_e = g2.x[-1] + 0.5 * g2.cell
    assert 0.009 < x_e < 0.02
    g2.deposit_triangles(np.array([[[0.009, 0.0], [0.02, 0.0], [0.009, 0.001]]]), np.ones((1, 3)), 1.0)
    h_e = 0.001 * (1 - (x_e - 0.009) / 0.011)
    assert g2.lost_volume == pytest.approx(0.5 * (0.02 - x_e) * h_e, rel=1e-9)
    # A triangle wholly off the grid is lost whole.
    g2.deposit_triangles(np.array([[[0.03, 0.0], [0.04, 0.0], [0.03, 0.001]]]), np.ones((1, 3)), 1.0)
    assert g2.lost_volume == pytest.approx(0.5 * (0.02 - x_e) * h_e + 0.5 * 0.01 * 0.001, rel=1e-9)


def test_grid_convergence_of_the_rectangle():
    coarse = removal_metrics(_moving_rectangle(cell=0.0005))
    fine = removal_metrics(_moving_rectangle(cell=0.00025))
    assert fine["removal_volume_m3"] == pytest.approx(coarse["removal_volume_m3"], rel=1e-9)
    assert fine["removal_centreline_depth_cov"] == pytest.approx(coarse["removal_centreline_depth_cov"], rel=0.05)


def test_removal_npz_round_trip(tmp_path):
    record = _moving_rectangle(cell=0.0005, T=0.5)
    save_removal(tmp_path / "removal.npz", record)
    back = load_removal(tmp_path / "removal.npz")
    assert back.grid.volume() == pytest.approx(record.grid.volume(), rel=1e-12)
    assert back.grid.k_p == K_P and back.grid.cell == 0.0005
    np.testing.assert_allclose(back.grid.sample(record.path()), record.grid.sample(record.path()), rtol=1e-12)
    assert removal_metrics(back)["removal_centreline_depth_cov"] == pytest.approx(
        removal_metrics(record)["removal_centreline_depth_cov"], rel=1e-12
    )
    # cropped: smaller than the plate's grid
    assert back.grid.nx < record.grid.nx


def test_width_is_nan_without_a_track():
    g = RemovalGrid.covering((-0.01, 0.01), (-0.01, 0.01), cell=0.001)
    assert np.isnan(track_width_at_half_depth(g, np.array([[0.0, 0.0], [0.001, 0.0]]))).all()


def test_an_indexed_mesh_deposits_what_its_triangles_do():
    """deposit_mesh (vertices shared by faces, values per vertex) against deposit_triangles
    of the same triangles with the values copied to their corners: the same depth, bit for bit."""
    rng = np.random.default_rng(1)
    # A hexagon and a quadrilateral sharing an edge, in Drake's face_data encoding.
    angles = np.linspace(0.0, 2 * np.pi, 7)[:-1]
    xy = np.concatenate(
        [0.004 * np.stack([np.cos(angles), np.sin(angles)], axis=1), [[0.008, 0.0035], [0.009, -0.003]]]
    )
    xy += rng.normal(scale=1e-4, size=xy.shape)
    rate = rng.uniform(0.5, 2.0, size=len(xy))
    face_data = np.array([6, 0, 1, 2, 3, 4, 5, 4, 0, 5, 7, 6], dtype=np.int64)
    triangles = fan_faces(face_data)
    assert triangles.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5], [0, 5, 7], [0, 7, 6]]
    a = RemovalGrid.covering((-0.01, 0.01), (-0.01, 0.01), cell=0.00025)
    b = RemovalGrid.covering((-0.01, 0.01), (-0.01, 0.01), cell=0.00025)
    added = a.deposit_mesh(xy, rate, triangles, 0.02)
    assert added == b.deposit_triangles(xy[triangles], rate[triangles], 0.02)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert a.lost_volume == b.lost_volume == 0.0
    # polygon_fan of one face: the same fan
    tri, r = polygon_fan(xy[[0, 1, 2, 3, 4, 5]], rate[[0, 1, 2, 3, 4, 5]])
    np.testing.assert_array_equal(tri, xy[triangles[:4]])
    np.testing.assert_array_equal(r, rate[triangles[:4]])
    assert fan_faces(np.zeros(0, dtype=np.int64)).shape == (0, 3)


def test_field_moments_of_a_linear_field():
    """The integral of a linear field over a fanned square is exact; its centre (face
    centroids weighted by each face's integral) of a constant field is the square's centre."""
    square = np.array([[0.0, 0.0], [0.002, 0.0], [0.002, 0.001], [0.0, 0.001]]) + [0.003, -0.001]
    triangles = fan_faces(np.array([4, 0, 1, 2, 3], dtype=np.int64))
    moment = np.zeros(2)
    # f = 1 + 1000 x' along the square's x (x' from its corner): mean over the square 2
    f = 1.0 + 1000.0 * (square[:, 0] - 0.003)
    assert field_moments(square, f, triangles, moment) == pytest.approx(2.0 * 0.002 * 0.001, rel=1e-12)
    moment = np.zeros(2)
    total = field_moments(square, np.full(4, 3.0), triangles, moment)
    assert total == pytest.approx(3.0 * 0.002 * 0.001, rel=1e-12)
    np.testing.assert_allclose(moment / total, [0.004, -0.0005], rtol=1e-12)


def test_shifted_difference_against_every_shift():
    """sim.removal.shifted_difference (one FFT correlation) against the brute-force search over
    every shift of the zero-padded map: the same smallest RMS and shift; a rigidly moved track
    differs by nothing once shifted back."""
    from drake_polish.sim.removal import shifted_difference

    rng = np.random.default_rng(3)
    ref = np.zeros((40, 50))
    ref[12:20, 5:45] = 1.0 + 0.2 * rng.random((8, 40))
    moved = np.roll(np.roll(ref, 3, axis=0), -4, axis=1)
    rms, shift = shifted_difference(moved, ref, 6)
    assert shift == (-3, 4) and rms < 1e-6
    noisy = moved + 0.05 * rng.standard_normal(moved.shape)
    k = 6
    a, b = np.pad(noisy, k), np.pad(ref, k)  # zero outside the maps

    def moved_by(i, j):
        return np.roll(np.roll(a, i, axis=0), j, axis=1)  # no wrap: the padding is k wide

    brute = min(
        (float(np.sqrt(np.sum((moved_by(i, j) - b) ** 2) / noisy.size)), (i, j))
        for i in range(-k, k + 1)
        for j in range(-k, k + 1)
    )
    rms, shift = shifted_difference(noisy, ref, k)
    assert shift == brute[1] and abs(rms - brute[0]) < 1e-9


def test_shift_rms_is_the_brute_force_rms_at_each_shift():
    """shift_rms against shifting the zero-padded map by hand, at shifts of either sign; at
    shifted_difference's own shift it gives shifted_difference's RMS."""
    from drake_polish.sim.removal import shift_rms, shifted_difference

    rng = np.random.default_rng(5)
    ref = rng.random((30, 40))
    depth = rng.random((30, 40))
    k = 5
    a, b = np.pad(depth, k), np.pad(ref, k)
    rms = shift_rms(depth, ref, k)
    for i, j in ((0, 0), (2, -3), (-4, 1), (5, 5)):
        moved = np.roll(np.roll(a, i, axis=0), j, axis=1)
        expected = float(np.sqrt(np.sum((moved - b) ** 2) / depth.size))
        assert rms[i + k, j + k] == pytest.approx(expected, rel=1e-12)
    best, shift = shifted_difference(depth, ref, k)
    assert rms[shift[0] + k, shift[1] + k] == pytest.approx(best, rel=1e-9)
