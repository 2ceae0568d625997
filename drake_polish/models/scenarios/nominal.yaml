# The nominal polishing scenario: UR16e at the world origin, F/T sensor + spindle + felt
# wheel on the flange, aluminium plate on a table in front of the robot.
# Units SI; poses in `base` (== world). Every key here has a default in
# drake_polish/scenario.py; this file spells out the layout and the calibrated values.
random_seed: 0
plant_config:
  time_step: 0.001
  discrete_contact_approximation: lagged
  contact_model: hydroelastic_with_fallback
directives:
- add_model:
    name: ur16e
    file: package://drake_polish/ur16e/ur16e.urdf
- add_weld:
    parent: world
    child: ur16e::base
- add_model:
    name: tool
    file: package://drake_polish/tool/tool.sdf
- add_weld:
    parent: ur16e::tool0
    child: tool::ft_sensor
wheel:
  radius: 0.0125
  width: 0.026
  hydroelastic_modulus: 1.25e6  # Pa; calibrated: 22 N at 1.25 mm on aluminium (models/tool/README.md)
  resolution_hint: 0.001
  hunt_crossley_dissipation: 5.0
  friction_coefficient: 0.5
  spindle_rpm: 2000.0
workpiece:
  p_BS: [0.55, 0.0, 0.10]
  rpy_BS: [0.0, 0.0, 0.0]
  size: [0.30, 0.20, 0.012]
  use_half_space: true
perturbation:
  normal_offset: 0.0
  tilt: [0.0, 0.0]
  lateral_shift: [0.0, 0.0]
  modulus_scale: 1.0
  friction_scale: 1.0
sensor:
  rate_hz: 50.0
  noise_std: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  dropout_probability: 0.0
approach:  # start clear of the plate and descend onto it (drake_polish/sim/systems/approach.py)
  enabled: true
  clearance: 0.010  # m above the skill's start pose, along the plate normal
  speed: 0.005  # m/s
  settle_time: 0.5  # s held in contact before the skill starts
  touch_down_force_ratio: 1.15  # touch-down above this share of the skill's start force
  touch_down_min_force: 2.0  # N
