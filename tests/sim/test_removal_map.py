"""The removal map on the station (systems/removal_map.py): Preston's identity on a
constant-depth press and on a short nominal pass, the accumulation rate (50 Hz against every
plant step) and grid convergence. The map's cost in the closed loop (on against off) is a speed
goal, measured by `drake-polish bench` (group removal), not asserted here."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import NOMINAL_SCENARIO, load_scenario
from drake_polish.sim.closed_loop import add_removal_map
from drake_polish.sim.removal import removal_metrics
from drake_polish.sim.station import add_station, tcp_ik
from drake_polish.sim.systems.wheel_friction import felt_slip_velocity


def test_felt_slip_velocity_is_the_spindle_kinematics():
    rng = np.random.default_rng(0)
    v = np.empty(3)
    for _ in range(10):
        X_WW = RigidTransform(RollPitchYaw(rng.normal(size=3)), rng.normal(size=3))
        X_WP = RigidTransform(RollPitchYaw(rng.normal(size=3)), rng.normal(size=3))
        c = rng.normal(size=3)
        V_W, V_P, omega = rng.normal(size=6), rng.normal(size=6), 209.4
        felt_slip_velocity(c, X_WW.GetAsMatrix34(), V_W, X_WP.GetAsMatrix34(), V_P, omega, v)
        w = V_W[:3] + omega * X_WW.rotation().col(0)
        expected = (V_W[3:] + np.cross(w, c - X_WW.translation())) - (
            V_P[3:] + np.cross(V_P[:3], c - X_WP.translation())
        )
        np.testing.assert_allclose(v, expected, rtol=1e-12, atol=1e-12)


def _pressed(depth):
    """(scenario, station, removal map, root context, q): the wheel pressed `depth` into the
    plate after one plant step (a discrete plant's contact results are sampled at its step,
    its abstract state), the arm back at the pressed pose. The caller sets the velocities."""
    scenario = load_scenario(NOMINAL_SCENARIO)
    builder = DiagramBuilder()
    st = add_station(builder, scenario)
    removal = add_removal_map(builder, scenario, st)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = st.plant.GetMyMutableContextFromRoot(ctx)
    q = tcp_ik(st, st.X_BT_home(-depth), st.q_home)
    st.plant.SetPositions(pc, st.arm, q)
    st.plant.get_actuation_input_port(st.arm).FixValue(pc, np.zeros(st.plant.num_actuated_dofs(st.arm)))
    Simulator(diagram, ctx).AdvanceTo(scenario.plant_config.time_step)
    st.plant.SetPositions(pc, st.arm, q)
    return scenario, st, removal, ctx, q


@pytest.mark.parametrize("depth", [0.0010, 0.00125, 0.0014])
def test_preston_identity_on_a_constant_depth_press(depth):
    """The wheel held at a depth, the spindle at 2000 rpm: summed over the grid, the removal
    equals k_p F_n v t (F_n the normal part of F_Ac_W, v = omega (R - depth) the tangential
    slip speed of the felt on the plate), and the print lies under the wheel."""
    scenario, st, removal, ctx, q = _pressed(depth)
    pc = st.plant.GetMyMutableContextFromRoot(ctx)
    st.plant.SetVelocities(pc, st.arm, np.zeros(st.plant.num_velocities(st.arm)))
    rc = removal.GetMyMutableContextFromRoot(ctx)
    n = 10
    for k in range(n):
        ctx.SetTime((k + 0.5) * removal.period)
        removal.sample(rc)
    rec = removal.record(rc)
    m = removal_metrics(rec)
    omega = scenario.wheel.spindle_rpm * 2 * np.pi / 60
    v = omega * (scenario.wheel.radius - depth)
    np.testing.assert_allclose(rec.v, v, rtol=1e-6)
    F_n = rec.F_n[0]
    assert 10.0 < F_n < 40.0
    assert m["removal_preston_integral_m3"] > 0.0
    # The print: centred under the wheel (the plate's centre), as wide as the felt.
    g = rec.grid
    d = g.depth_map()
    X, Y = np.meshgrid(g.x, g.y)
    assert abs((d * X).sum() / d.sum()) < 1e-4 and abs((d * Y).sum() / d.sum()) < 1e-4
    across = d[np.argmin(np.abs(g.y)), :]
    assert np.ptp(g.x[across > 0]) == pytest.approx(scenario.wheel.width, abs=2e-3)


@pytest.mark.parametrize("depth", [0.0010, 0.00125, 0.0014])
def test_the_print_is_the_felt_pressure_of_the_press_geometry(depth):
    """One sample of a static press against the geometry alone: Drake's soft cylinder has
    the pressure field e = E (R - r) / R (r from the axis), so on the plate at depth d the
    pressure across the rolling direction is p(y) = E (R - sqrt(y^2 + (R - d)^2)) / R, its
    peak E d / R, the patch 2 sqrt(2 R d - d^2) long. The print's depth k_p p v dt along the
    wheel's middle: peak within 3 %, shape within 0.02 of the peak, length within a cell or
    two (the hydroelastic mesh is tessellated at the 1 mm resolution hint)."""
    scenario, st, removal, ctx, q = _pressed(depth)
    pc = st.plant.GetMyMutableContextFromRoot(ctx)
    st.plant.SetVelocities(pc, st.arm, np.zeros(st.plant.num_velocities(st.arm)))
    rc = removal.GetMyMutableContextFromRoot(ctx)
    ctx.SetTime(0.5 * removal.period)
    removal.sample(rc)
    rec = removal.record(rc)
    g, d = rec.grid, rec.grid.depth_map()
    R, E = scenario.wheel.radius, st.hydroelastic_modulus
    omega = scenario.wheel.spindle_rpm * 2 * np.pi / 60
    scale = scenario.removal.preston_coefficient * omega * (R - depth) * removal.period  # depth per Pa
    middle = d[:, np.argmin(np.abs(g.x))]
    assert middle.max() / scale == pytest.approx(E * depth / R, rel=0.03)
    r = np.sqrt(g.y**2 + (R - depth) ** 2)
    p = np.maximum(E * (R - r) / R, 0.0)
    np.testing.assert_allclose(middle / middle.max(), p / p.max(), atol=0.02)
    length = np.ptp(g.y[middle > 0]) + g.cell
    assert length == pytest.approx(2 * np.sqrt(2 * R * depth - depth**2), abs=2 * g.cell)


# -- the closed loop ---------------------------------------------------------------------------
DURATION = 3.0


@pytest.fixture(scope="module")
def skill():
    from drake_polish.dmp import Skill
    from drake_polish.sim.demonstrator import fit_skill, run_demonstration

    scenario = load_scenario(NOMINAL_SCENARIO)
    demo = run_demonstration(scenario, duration=DURATION, progress=False)
    dmp, expected = fit_skill(demo, scenario)
    return Skill(dmp=dmp, expected_force=expected)


def _run(skill, overrides: str):
    from drake_polish.sim.closed_loop import simulate_pass

    scenario = load_scenario(NOMINAL_SCENARIO, data=overrides)
    log, m, _ = simulate_pass(scenario, skill, progress=False)
    return log, m


@pytest.fixture(scope="module")
def runs(skill):
    """The short nominal pass: the map off and on, at every plant step, and at half the cell."""
    out = {}
    for name, overrides in (
        ("off", "removal: {enabled: false}"),
        ("on", "removal: {enabled: true}"),
        ("plant_rate", "removal: {rate_hz: 0}"),
        ("half_cell", "removal: {cell_size: 0.000125}"),
    ):
        out[name] = _run(skill, overrides)
    return out


@pytest.mark.slow
def test_preston_identity_and_rate_on_the_nominal_pass(runs):
    for name in ("on", "plant_rate", "half_cell"):
        m = runs[name][1]
        assert m["removal_volume_m3"] == pytest.approx(m["removal_preston_integral_m3"], rel=0.01), name
        assert m["removal_lost_volume_m3"] == 0.0 and m["removal_point_contact_samples"] == 0
    on, plant = runs["on"][1], runs["plant_rate"][1]
    assert plant["removal_rate_hz"] == 1000.0 and on["removal_rate_hz"] == 50.0
    # 50 Hz and every plant step agree on the pass: volume, depths, the track's evenness.
    assert on["removal_volume_m3"] == pytest.approx(plant["removal_volume_m3"], rel=0.01)
    assert on["removal_centreline_depth_mean_m"] == pytest.approx(plant["removal_centreline_depth_mean_m"], rel=0.02)
    assert on["removal_centreline_depth_cov"] == pytest.approx(plant["removal_centreline_depth_cov"], rel=0.05)
    d_on, d_plant = runs["on"][0].removal.grid.depth_map(), runs["plant_rate"][0].removal.grid.depth_map()
    assert np.abs(d_on - d_plant).max() < 0.05 * d_plant.max()
    # Off: no record, no metrics.
    assert runs["off"][0].removal is None and "removal_volume_m3" not in runs["off"][1]


@pytest.mark.slow
def test_grid_convergence_on_the_nominal_pass(runs):
    on, half = runs["on"][1], runs["half_cell"][1]
    assert half["removal_cell_m"] == 0.000125
    assert half["removal_volume_m3"] == pytest.approx(on["removal_volume_m3"], rel=0.01)
    assert half["removal_centreline_depth_cov"] == pytest.approx(on["removal_centreline_depth_cov"], rel=0.05)


@pytest.mark.slow
def test_simulate_writes_removal_npz_and_png(skill, tmp_path):
    from drake_polish.sim.closed_loop import save_log
    from drake_polish.sim.removal import load_removal, plot_removal

    log, m = _run(skill, "removal: {enabled: true}")
    save_log(tmp_path / "log.npz", log)
    plot_removal(log.removal, tmp_path / "removal.png")
    back = load_removal(tmp_path / "removal.npz")
    assert back.grid.volume() == pytest.approx(m["removal_volume_m3"], rel=1e-9)
    assert (tmp_path / "removal.png").stat().st_size > 10_000
    with np.load(tmp_path / "log.npz") as z:
        assert "removal" not in z.files
