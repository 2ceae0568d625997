"""The Drake side: the station (MultibodyPlant + SceneGraph), every LeafSystem (systems/),
the shared physics, the approach, the closed loop, the simulated demonstrator, and the logs'
metrics. Import the modules themselves (e.g. drake_polish.sim.closed_loop)."""
