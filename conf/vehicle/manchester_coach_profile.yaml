# The Manchester coach with the real-profile contact: S1002 wheels on UIC60 rails
# inclined 1:40 (conf/profiles/s1002_uic60.yaml), contact geometry from tables, Hertz per patch,
# FASTSIM creep forces (tabulated, normalised), the flange force from the second contact patch
# against a laterally elastic rail. Only what differs from manchester_coach is stated here;
# docs/vehicle.md ("Contact from real profiles") explains each value. The linear contact stays the
# default (vehicle=manchester_coach).
defaults:
  - manchester_coach
  - _self_
name: manchester_coach_profile

contact:
  model: profile                          # linear (the default entry) or profile
  profiles: s1002_uic60                   # conf/profiles/<name>.yaml: files, gauge, flange-back distance
  # lateral stiffness of one rail with its fastenings under the flange force [N/m]: OWN, the
  # value of the linear model's flange spring (Cooperrider's rail/flange stiffness, True & Jensen)
  rail_lateral_stiffness_N_m: 18.23e6
  # amplitude of the quasi-linearisation used for the linear part of the integrator and for
  # the eigenvalues (EN 15302's reference amplitude: conicity 0.185)
  linearisation_amplitude_m: 0.003
  table_y_max_m: 0.012                   # contact table +-12 mm
  table_step_m: 1.0e-4                   # at 0.1 mm (damperml.sim.contact_geometry.contact_table)
  creep_table_nodes: 33                  # normalised FASTSIM table: nodes per creepage axis (odd)
  fastsim_grid: [20, 20]                 # FASTSIM elements behind each table node
