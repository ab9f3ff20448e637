# Manchester Benchmarks passenger coach (vehicle 1), as simulated by the damper study.
# Sources: T1 = Tab. 1 of Melnik et al. (wins where it differs from the benchmark);
# MB = benchmark values collected in ../shared/reference/manchester-coach.md;
# OWN = our choice, justified in docs/vehicle.md. Suspension values are per element as noted.
name: manchester_coach

geometry:
  bogie_pivot_half_spacing_m: 9.5        # T1: 19 m pivot spacing
  wheelbase_half_m: 1.28                 # T1: 2.56 m
  wheel_radius_m: 0.46                   # T1
  contact_half_distance_m: 0.75          # MB: b0, 2 b0 = 1.5 m (project convention)
  primary_lateral_half_spacing_m: 1.0    # MB
  secondary_lateral_half_spacing_m: 1.0  # MB
  carbody_cg_height_m: 1.8               # MB, above rail
  bogie_cg_height_m: 0.6                 # MB
  axle_height_m: 0.46                    # MB (= wheel radius)
  secondary_height_m: 0.8275             # MB (one of two sources; the other: 1.13 m). OWN choice
  traction_rod_height_m: 0.8275          # OWN: at the secondary level

mass:
  carbody_kg: 32000.0                    # T1
  bogie_kg: 2615.0                       # T1
  wheelset_kg: 1813.0                    # T1

inertia:
  carbody_roll_kgm2: 56800.0             # MB
  carbody_pitch_kgm2: 1970000.0          # MB
  carbody_yaw_kgm2: 1970000.0            # MB
  bogie_roll_kgm2: 1722.0                # MB
  bogie_pitch_kgm2: 1476.0               # MB
  bogie_yaw_kgm2: 3067.0                 # MB
  wheelset_roll_kgm2: 1120.0             # MB
  wheelset_yaw_kgm2: 1120.0              # MB

primary:                                  # per axlebox (8 in all), T1
  k_longitudinal_N_m: 31391.0e3
  k_lateral_N_m: 3884.0e3
  k_vertical_N_m: 1220.0e3
  c_longitudinal_Ns_m: 15.0e3
  c_lateral_Ns_m: 2.0e3
  c_vertical_Ns_m: 4.0e3                 # c_nom of the eight faulted dampers 1L ... 4R

secondary:
  k_longitudinal_N_m: 160.0e3            # T1, per bogie side
  k_lateral_N_m: 160.0e3                 # T1, per bogie side
  k_vertical_N_m: 430.0e3                # T1, per bogie side
  c_vertical_Ns_m: 20.0e3                # T1, per bogie side (OWN reading: one damper per side)
  c_lateral_Ns_m: 32.0e3                 # T1, one lateral damper per bogie, at the bogie centre (OWN reading)
  k_yaw_bending_Nm_rad: 10.5e3           # MB, per bogie side
  anti_roll_bar_Nm_rad: 940.0e3          # MB, per bogie (rad assumed)

traction_rod:                             # one per bogie, body-bogie longitudinal
  k_N_m: 5000.0e3                        # T1
  c_Ns_m: 25.0e3                         # T1 (secondary longitudinal damping)

bump_stop:                                # secondary lateral, body-bogie, one per bogie (MB)
  gap_m: 0.025                           # free play; force below is 0 inside +-gap
  displacement_mm: [25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0]
  force_N: [0.0, 600.0, 1760.0, 3730.0, 6870.0, 11580.0, 17170.0, 29200.0, 230000.0]
  # beyond the last point the last slope is continued

contact:
  conicity: 0.2                          # OWN: equivalent conicity, lambda (see docs/vehicle.md)
  friction_coefficient: 0.3              # MB contact cases
  flangeway_clearance_m: 0.008           # MB range 7-9 mm; middle value
  flange_stiffness_N_m: 18.23e6          # OWN: lateral rail/flange stiffness of the Cooperrider bogie model (True & Jensen), dead band beyond the clearance
  flange_damping_Ns_m: 0.0
  flange_blend_m: 1.0e-3                 # OWN: C1 onset of flange contact over clearance +- 1 mm (flange root)
  youngs_modulus_Pa: 210.0e9             # MB estimate
  poisson_ratio: 0.28
  shear_modulus_Pa: 82.0e9               # E / (2 (1 + nu))
  semi_axis_a_ref_m: 5.9e-3              # Hertz semi-axes at the reference load (MB note), scaled by (Q/Q_ref)^(1/3)
  semi_axis_b_ref_m: 4.4e-3
  reference_load_N: 54.5e3
  kalker_c11: 4.55                       # Kalker coefficients for a/b = 1.34 (MB note)
  kalker_c22: 4.14
  kalker_c23: 1.86
  saturation: shen_hedrick_elkins        # creep force saturation law at mu Q

gravity_m_s2: 9.81

sensors:                                  # the accelerometers (section 6.2 of the study; points OWN, docs/vehicle.md)
  # <name>: {body, point_m: [dx, y, z] (dx forward of body x_from's reference x, y left, z above rail),
  #          axis (x, y or z, track-following frame), x_from (default: body), tags}.
  # Axleboxes at the primary spring, axle height; frames directly above the wheel (the contact
  # point, 0.75 m) at bogie CG height; the carbody floor above the bogie centres. The order is
  # the channel order of every run file and feature tensor of this layout.
  axlebox_1L_z: {body: ws1, point_m: [0.0, 1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 1L}}
  axlebox_1L_y: {body: ws1, point_m: [0.0, 1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 1L}}
  axlebox_1R_z: {body: ws1, point_m: [0.0, -1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 1R}}
  axlebox_1R_y: {body: ws1, point_m: [0.0, -1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 1R}}
  axlebox_2L_z: {body: ws2, point_m: [0.0, 1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 2L}}
  axlebox_2L_y: {body: ws2, point_m: [0.0, 1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 2L}}
  axlebox_2R_z: {body: ws2, point_m: [0.0, -1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 2R}}
  axlebox_2R_y: {body: ws2, point_m: [0.0, -1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 2R}}
  axlebox_3L_z: {body: ws3, point_m: [0.0, 1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 3L}}
  axlebox_3L_y: {body: ws3, point_m: [0.0, 1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 3L}}
  axlebox_3R_z: {body: ws3, point_m: [0.0, -1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 3R}}
  axlebox_3R_y: {body: ws3, point_m: [0.0, -1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 3R}}
  axlebox_4L_z: {body: ws4, point_m: [0.0, 1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 4L}}
  axlebox_4L_y: {body: ws4, point_m: [0.0, 1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 4L}}
  axlebox_4R_z: {body: ws4, point_m: [0.0, -1.0, 0.46], axis: z, tags: {kind: axlebox, corner: 4R}}
  axlebox_4R_y: {body: ws4, point_m: [0.0, -1.0, 0.46], axis: y, tags: {kind: axlebox, corner: 4R}}
  frame_1L_z: {body: bogie1, x_from: ws1, point_m: [0.0, 0.75, 0.6], axis: z, tags: {kind: frame, corner: 1L}}
  frame_1L_y: {body: bogie1, x_from: ws1, point_m: [0.0, 0.75, 0.6], axis: y, tags: {kind: frame, corner: 1L}}
  frame_1R_z: {body: bogie1, x_from: ws1, point_m: [0.0, -0.75, 0.6], axis: z, tags: {kind: frame, corner: 1R}}
  frame_1R_y: {body: bogie1, x_from: ws1, point_m: [0.0, -0.75, 0.6], axis: y, tags: {kind: frame, corner: 1R}}
  frame_2L_z: {body: bogie1, x_from: ws2, point_m: [0.0, 0.75, 0.6], axis: z, tags: {kind: frame, corner: 2L}}
  frame_2L_y: {body: bogie1, x_from: ws2, point_m: [0.0, 0.75, 0.6], axis: y, tags: {kind: frame, corner: 2L}}
  frame_2R_z: {body: bogie1, x_from: ws2, point_m: [0.0, -0.75, 0.6], axis: z, tags: {kind: frame, corner: 2R}}
  frame_2R_y: {body: bogie1, x_from: ws2, point_m: [0.0, -0.75, 0.6], axis: y, tags: {kind: frame, corner: 2R}}
  frame_3L_z: {body: bogie2, x_from: ws3, point_m: [0.0, 0.75, 0.6], axis: z, tags: {kind: frame, corner: 3L}}
  frame_3L_y: {body: bogie2, x_from: ws3, point_m: [0.0, 0.75, 0.6], axis: y, tags: {kind: frame, corner: 3L}}
  frame_3R_z: {body: bogie2, x_from: ws3, point_m: [0.0, -0.75, 0.6], axis: z, tags: {kind: frame, corner: 3R}}
  frame_3R_y: {body: bogie2, x_from: ws3, point_m: [0.0, -0.75, 0.6], axis: y, tags: {kind: frame, corner: 3R}}
  frame_4L_z: {body: bogie2, x_from: ws4, point_m: [0.0, 0.75, 0.6], axis: z, tags: {kind: frame, corner: 4L}}
  frame_4L_y: {body: bogie2, x_from: ws4, point_m: [0.0, 0.75, 0.6], axis: y, tags: {kind: frame, corner: 4L}}
  frame_4R_z: {body: bogie2, x_from: ws4, point_m: [0.0, -0.75, 0.6], axis: z, tags: {kind: frame, corner: 4R}}
  frame_4R_y: {body: bogie2, x_from: ws4, point_m: [0.0, -0.75, 0.6], axis: y, tags: {kind: frame, corner: 4R}}
  carbody_1_z: {body: carbody, x_from: bogie1, point_m: [0.0, 0.0, 1.2], axis: z, tags: {kind: carbody, bogie: '1'}}
  carbody_1_y: {body: carbody, x_from: bogie1, point_m: [0.0, 0.0, 1.2], axis: y, tags: {kind: carbody, bogie: '1'}}
  carbody_2_z: {body: carbody, x_from: bogie2, point_m: [0.0, 0.0, 1.2], axis: z, tags: {kind: carbody, bogie: '2'}}
  carbody_2_y: {body: carbody, x_from: bogie2, point_m: [0.0, 0.0, 1.2], axis: y, tags: {kind: carbody, bogie: '2'}}
