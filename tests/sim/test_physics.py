"""sim/physics.py's wiring of the realistic options: off by default nothing is added; the
realistic scenario adds the felt mount, the runout, the sensor's filter and the command delay,
and the delay is the measured number of control cycles with the plant."""

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_polish.scenario import NOMINAL_SCENARIO, SCENARIOS_DIR, load_scenario
from drake_polish.sim.physics import add_polishing_physics

REALISTIC = SCENARIOS_DIR / "realistic.yaml"


def _names(builder):
    return {s.get_name() for s in builder.GetSystems()}


def test_options_off_add_nothing():
    b = DiagramBuilder()
    ph = add_polishing_physics(b, load_scenario(NOMINAL_SCENARIO))
    assert ph.station.mount is None and ph.sensor_filter is None
    assert ph.station.control_plant is ph.station.plant
    assert not _names(b) & {"runout", "felt_mount_set_point", "ft_filter", "command_delay"}


def test_mount_runout_and_filter_wiring():
    s = load_scenario(REALISTIC)
    b = DiagramBuilder()
    ph = add_polishing_physics(b, s)
    m = ph.station.mount
    assert len(m.stiffness) == 2 and m.runout == s.runout.eccentricity
    assert {"runout", "ft_filter", "ft_weld_reaction"} <= _names(b)
    assert ph.station.plant.num_velocities() == 8 and ph.station.control_plant.num_velocities() == 6


class _StateReadingController(LeafSystem):
    """A 500 Hz controller shaped as the impedance controller: at each cycle it reads the
    plant's state and stores its torque in a state output (tau = q, N per m)."""

    def __init__(self, period):
        super().__init__()
        self._x = self.DeclareVectorInputPort("x", 2)
        tau = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("tau", tau)

    def _update(self, context, state):
        state.set_value([self._x.Eval(context)[0]])


def test_command_delay_with_the_plant():
    """controller.command_delay_cycles = n, with a 1 ms plant and a 500 Hz controller that
    reads the plant's state: the force the plant applies over each step was computed from
    its state 2n or 2n + 1 ms before that step (the 500 Hz hold adds 0 or 1 ms), so
    realistic.yaml's n = 2 is a 4-5 ms old command; n = 0 is a direct connection."""
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.multibody.tree import PrismaticJoint, SpatialInertia
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import LogVectorOutput

    from drake_polish.sim.physics import connect_torque
    from drake_polish.sim.station import with_overrides

    def ages_ms(cycles):
        s = with_overrides(load_scenario(NOMINAL_SCENARIO), controller={"command_delay_cycles": cycles})
        dt = s.plant_config.time_step
        b = DiagramBuilder()
        plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=dt), b)
        body = plant.AddRigidBody("slider", SpatialInertia.SolidSphereWithMass(1.0, 0.01))
        plant.AddJointActuator(
            "slider", plant.AddJoint(PrismaticJoint("slider", plant.world_frame(), body.body_frame(), [1, 0, 0]))
        )
        plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
        plant.Finalize()
        controller = b.AddSystem(_StateReadingController(1.0 / s.controller.rate_hz))
        b.Connect(plant.get_state_output_port(), controller.get_input_port())
        delay = connect_torque(b, s, controller.get_output_port(), plant.get_actuation_input_port())
        assert (delay is None) == (cycles == 0)
        log = LogVectorOutput(plant.get_state_output_port(), b, dt)
        sim = Simulator(b.Build())
        plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), [0.0, 1.0])
        sim.AdvanceTo(0.04)
        data = log.FindLog(sim.get_context())
        q, v = data.data()
        applied = np.diff(v) / dt  # the force over the step from each logged instant (1 kg)
        ages = []
        for i in range(15, 35):  # past the start, where the delay line still holds zeros
            j = int(np.argmin(np.abs(q - applied[i])))
            assert abs(q[j] - applied[i]) < 1e-12  # read from the state at a logged instant
            ages.append(round((i - j) * dt * 1e3, 6))
        return ages

    for n in (0, 1, 2, 3):
        ages = ages_ms(n)
        assert set(ages) == {2.0 * n, 2.0 * n + 1.0}, (n, ages)
