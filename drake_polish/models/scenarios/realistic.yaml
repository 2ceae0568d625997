# The realistic station (issue 19): the nominal scenario plus the felt's viscoelasticity, the
# wheel's runout, the F/T sensor as on the rig and the UR's command latency. Every value lies
# inside its published range; sources in models/tool/README.md ("Realistic scenario").
# Chosen before any study was run on it; not to be changed to improve a model's result.
# The slow felt stage's 1e6 N s/m needs the reflected inertia felt_mount.add_felt_mount
# gives it (SAP's near-rigid clamp of PD gains; see the README); measured as configured.
felt:
  enabled: true
  modulus_ratio: 2.0  # instantaneous / long-term, range 1.5-3
  relaxation_times: [0.15, 10.0]  # s; fast 0.05-0.5, slow 5-60
  relaxation_shares: [0.5, 0.5]
runout:
  enabled: true
  eccentricity: 5.0e-5  # m, range 0.02-0.1 mm
  phase: 0.0
sensor:
  noise_std: [0.03, 0.03, 0.05, 0.002, 0.002, 0.002]  # Fx/Fy 0.02-0.05 N, Fz 0.03-0.08 N, 1-3 mN m
  resolution: [0.0125, 0.0125, 0.025, 0.0005, 0.0005, 0.0005]  # 1/80 N, 1/40 N (Gamma SI-65-5)
  filter_order: 2
  filter_cutoff_hz: 18.0  # a Net F/T low-pass setting below the 25 Hz Nyquist of the 50 Hz log
controller:
  command_delay_cycles: 2  # range 2-3 cycles (4-6 ms); the applied torque is then 4-5 ms old (500 Hz hold)
