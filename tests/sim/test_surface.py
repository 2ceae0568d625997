"""Workpiece surfaces (drake_polish.sim.surface): the shipped meshes are closed solids, the
checks reject what Drake and the removal map cannot use, and the top surface's heights and
normals match the analytic surfaces the meshes were made from."""

import numpy as np
import pytest

from drake_polish.errors import InputError
from drake_polish.scenario import MODELS_DIR, load_scenario, scenario_to_yaml
from drake_polish.sim import surface as sf


@pytest.mark.parametrize("name", sorted(sf.SHIPPED))
def test_the_shipped_meshes_are_what_the_generator_writes_and_closed_solids(name):
    vertices, triangles = sf.load_workpiece_mesh(f"package://drake_polish/workpiece/{name}.obj")
    height, spacing = sf.SHIPPED[name]
    V, T = sf.slab_mesh(height, spacing=spacing)
    np.testing.assert_allclose(vertices, V, atol=1e-7)  # the file's 1e-7 m rounding
    np.testing.assert_array_equal(triangles, T)
    assert sf.mesh_problem(vertices, triangles) is None
    # The enclosed volume of the slab: footprint x thickness + the volume between the top
    # and its lowest point, integrated on a fine grid independently of the mesh.
    a, b = sf.FOOTPRINT
    x, y = np.meshgrid(np.linspace(-a / 2, a / 2, 601), np.linspace(-b / 2, b / 2, 401), indexing="ij")
    z = height(x, y) * np.ones_like(x)
    expected = a * b * (sf.THICKNESS + (z - z.min()).mean())
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    volume = np.einsum("ij,ij->i", A, np.cross(B, C)).sum() / 6.0
    assert volume == pytest.approx(expected, rel=2e-3)


def _cube():
    V = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    # index = 4 x + 2 y + z; each face counter-clockwise from outside
    T = np.array(
        [
            [0, 1, 3], [0, 3, 2],  # x = 0
            [4, 6, 7], [4, 7, 5],  # x = 1
            [0, 4, 5], [0, 5, 1],  # y = 0
            [2, 3, 7], [2, 7, 6],  # y = 1
            [0, 2, 6], [0, 6, 4],  # z = 0
            [1, 5, 7], [1, 7, 3],  # z = 1
        ]
    )  # fmt: skip
    return V, T


def test_mesh_problem_names_each_defect():
    V, T = _cube()
    assert sf.mesh_problem(V, T) is None
    assert "not closed" in sf.mesh_problem(V, T[:-1])
    assert "not manifold" in sf.mesh_problem(V, np.vstack([T, T[:1]]))
    flipped = T.copy()
    flipped[0] = flipped[0, ::-1]
    assert "not consistently oriented" in sf.mesh_problem(V, flipped)
    assert "faces inward" in sf.mesh_problem(V, T[:, ::-1])
    assert sf.mesh_problem(V, T[:0]) == "has no triangles"


@pytest.mark.parametrize("radius, convex", [(0.2, True), (0.3, False)])
def test_the_top_surface_of_a_cylinder_against_its_analytic_heights_and_normals(radius, convex):
    V, T = sf.slab_mesh(sf.cylinder_height(radius, convex), spacing=(0.01, 0.002))
    top = sf.TopSurface(V, T)
    rng = np.random.default_rng(0)
    xy = rng.uniform([-0.14, -0.095], [0.14, 0.095], (3000, 2))
    proj = top.project(xy)
    assert proj.inside.all()
    y = xy[:, 1]
    root = np.sqrt(radius**2 - y**2)
    sign = 1.0 if convex else -1.0
    z = sign * (root - radius)
    n = np.column_stack([np.zeros_like(y), sign * y / radius, root / radius])
    # The chord error s^2 / (8 R) (2.5 um on 200 mm at s = 2 mm), with the chord s / cos and
    # the error vertical (1 / cos) where the surface slopes.
    cos = root / radius
    assert (np.abs(proj.p[:, 2] - z) < (0.002 / cos) ** 2 / (8 * radius) / cos * 1.01).all()
    np.testing.assert_allclose(proj.p[:, :2], xy)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", proj.n, n), -1.0, 1.0)))
    assert angle.max() < 0.01  # interpolated vertex normals: O(h^2); the faces' own: ~0.3 deg


def test_a_point_off_the_top_surface_is_reported_outside():
    V, T = sf.slab_mesh(sf.cylinder_height(0.2), spacing=(0.01, 0.002))
    proj = sf.TopSurface(V, T).project([[0.0, 0.0], [0.2, 0.0], [0.0, -0.11]])
    assert proj.inside.tolist() == [True, False, False]
    assert np.isnan(proj.p[1:]).all() and proj.p[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_the_top_surface_is_the_first_hit_from_above():
    V, T = _cube()  # the bottom face (z = 0) faces down: only z = 1 is the top
    proj = sf.TopSurface(V, T).project([[0.5, 0.25]])
    np.testing.assert_allclose(proj.p, [[0.5, 0.25, 1.0]])
    np.testing.assert_allclose(proj.n, [[0.0, 0.0, 1.0]])


def test_scenario_mesh_paths_resolve_against_the_naming_file(tmp_path):
    V, T = _cube()
    sf.write_obj(tmp_path / "part.obj", V * 0.1, T)
    (tmp_path / "s.yaml").write_text("workpiece: {mesh: part.obj}\n")
    scenario = load_scenario(tmp_path / "s.yaml")
    assert scenario.workpiece.mesh == str((tmp_path / "part.obj").resolve())
    packaged = load_scenario(MODELS_DIR / "scenarios" / "curved_convex.yaml")
    assert packaged.workpiece.mesh == "package://drake_polish/workpiece/curved_convex.obj"
    # The plate's scenario text has no mesh key (runs recorded before it existed still match).
    assert "mesh" not in scenario_to_yaml(load_scenario())
    assert load_scenario(data=scenario_to_yaml(packaged)).workpiece.mesh == packaged.workpiece.mesh


def test_a_missing_or_non_obj_mesh_is_a_scenario_error(tmp_path):
    (tmp_path / "s.yaml").write_text("workpiece: {mesh: part.obj}\n")
    with pytest.raises(InputError, match="workpiece.mesh: no such mesh file .*part.obj"):
        load_scenario(tmp_path / "s.yaml")
    with pytest.raises(InputError, match="not a Wavefront OBJ"):
        load_scenario(data=f"workpiece: {{mesh: {tmp_path / 's.yaml'}}}")


@pytest.mark.parametrize(
    "content, problem",
    [("hello\n", "not a readable OBJ mesh"), ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "is not closed")],
)
def test_a_bad_mesh_is_one_error_naming_the_file(tmp_path, content, problem):
    (tmp_path / "part.obj").write_text(content)
    with pytest.raises(InputError, match=problem) as err:
        sf.load_workpiece_mesh(str(tmp_path / "part.obj"))
    assert str(err.value).startswith(str(tmp_path / "part.obj")) and "\n" not in str(err.value)
