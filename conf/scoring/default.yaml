# Scoring of condition assessments (section 8, Tab. 7-9 of the damper study); see damperml.scoring.
# Overest. = predicted MORE severe than true (false alarm); Underest. = LESS severe (missed fault).
cost:
  underest: 5.0            # a missed fault is unsafe: costs 5x a false alarm (section 8)
  overest: 1.0
  scale_with_distance: true  # cost x |predicted - true| categories
scenario_method: vote      # one result per scenario from its test samples: vote | mean_proba
by_speed: auto             # per-speed rows when 2-4 speeds are present (the study's 100/160 km/h)
multi_section:             # combine one vehicle's assessments over several track sections
  method: mean_proba       # vote | mean_proba
  group_by: [run_id]       # one simulated run = one vehicle passage over all sections
