# S-shaped test track of the damper study (section 5): two reverse curves, R = 150 m,
# about 100 m in all (safety analysis of section 6.1 at 50 km/h). The paper gives no more
# detail; this layout is our choice (docs/track.md): no cant (as on propelling-test
# S-curves), 10 m transitions so curvature stays continuous, a 6 m tangent between the two
# curves, 7 m of tangent at each end. Each curve turns 0.2 rad (11.5 deg).
name: s_curve
length_m: 100.0
elements:
  - {type: tangent,    start_m: 0.0,  end_m: 7.0}
  - {type: transition, start_m: 7.0,  end_m: 17.0}
  - {type: curve,      start_m: 17.0, end_m: 37.0, radius_m: 150.0, cant_m: 0.0, direction: left}
  - {type: transition, start_m: 37.0, end_m: 47.0}
  - {type: tangent,    start_m: 47.0, end_m: 53.0}
  - {type: transition, start_m: 53.0, end_m: 63.0}
  - {type: curve,      start_m: 63.0, end_m: 83.0, radius_m: 150.0, cant_m: 0.0, direction: right}
  - {type: transition, start_m: 83.0, end_m: 93.0}
  - {type: tangent,    start_m: 93.0, end_m: 100.0}
sections:
  - {number: 1, start_m: 0.0, end_m: 100.0}
