"""WeldReaction (sim/systems/ft_sensor.py): the F/T weld's reaction as a vector, less the
tool's static reaction at the polishing pose, for the sensor's plant-rate filter."""

import numpy as np
from pydrake.multibody.math import SpatialForce
from pydrake.systems.framework import DiagramBuilder

from drake_polish.scenario import SCENARIOS_DIR, load_scenario
from drake_polish.sim.physics import add_polishing_physics
from drake_polish.sim.systems.ft_sensor import raw_reading

REALISTIC = SCENARIOS_DIR / "realistic.yaml"


def test_static_reaction_is_the_tools_weight_at_the_polishing_pose():
    """WeldReaction's offset (ft_sensor.static_reaction) is the reaction that holds the tool at
    rest in its polishing orientation: the sensor's tared reading of it there is zero, so a
    filter started from rest reads no weight; WeldReaction outputs the reaction less it."""
    from drake_polish.sim.station import tcp_ik
    from drake_polish.sim.systems.ft_sensor import static_reaction

    s = load_scenario(REALISTIC)
    b = DiagramBuilder()
    ph = add_polishing_physics(b, s)
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    st, ft = ph.station, ph.ft_sensor
    pc = st.plant.GetMyMutableContextFromRoot(ctx)
    st.plant.SetPositions(pc, st.arm, tcp_ik(st, st.X_BT_home(0.01), st.q_home))  # 10 mm above the plate
    F0 = static_reaction(st)
    assert abs(np.linalg.norm(F0[3:]) - 9.81 * sum(b.default_mass() for b in st.tool_bodies)) < 1e-6
    reading = ft.reading_at_tcp(ft.GetMyContextFromRoot(ctx), raw_reading(SpatialForce(F0[:3], F0[3:])))
    np.testing.assert_allclose(reading, np.zeros(12), atol=1e-6)
    weld = ph.sensor_filter.reaction
    rc = weld.GetMyMutableContextFromRoot(ctx)
    reactions = st.plant.get_reaction_forces_output_port().Eval(pc)
    weld.get_input_port().FixValue(rc, reactions)
    np.testing.assert_allclose(
        weld.get_output_port().Eval(rc), reactions[ft._joint_index].get_coeffs() - F0, atol=1e-12
    )


def test_ports_and_the_weld_entry_it_reads():
    """Its ports as declared; the output is the F/T weld's entry of reaction_forces less
    static_reaction, [tau; f] in N m and N. The realistic felt mount removes the wheel's weld,
    so the F/T weld's entry sits at its ordinal, one below its joint index: a distinct reaction
    per joint tells which entry was read."""
    from drake_polish.sim.station import add_station
    from drake_polish.sim.systems.ft_sensor import WeldReaction, static_reaction

    st = add_station(DiagramBuilder(), load_scenario(REALISTIC))
    weld = WeldReaction(st)
    assert weld.get_input_port().get_name() == "reaction_forces"
    assert (weld.get_output_port().get_name(), weld.get_output_port().size()) == ("F_CJc_Jc", 6)
    joints = [int(j) for j in st.plant.GetJointIndices()]
    k = joints.index(int(st.ft_joint.index()))
    assert k != int(st.ft_joint.index())  # the case an index instead of the ordinal gets wrong
    ctx = weld.CreateDefaultContext()
    weld.get_input_port().FixValue(ctx, [SpatialForce([i, 0, 0], [0, 0, 10.0 + i]) for i in range(len(joints))])
    expected = np.array([k, 0, 0, 0, 0, 10.0 + k]) - static_reaction(st)
    np.testing.assert_allclose(weld.get_output_port().Eval(ctx), expected, atol=1e-12)
