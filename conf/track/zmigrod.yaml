# Experimental track in Zmigrod (Poland), Tab. 2 of the damper study: 7725 m.
# Transition curves vary curvature and cant linearly between their neighbours.
# Curve directions are not in Tab. 2 (Fig. 3 is an unlabeled plan). The Zmigrod track is a
# closed loop; R 600/800/900 m to the left and R 700 m to the right is the only choice of
# directions whose total turning is one full turn (+359.7 deg; see docs/track.md).
name: zmigrod
length_m: 7725.0
elements:
  - {type: tangent,    start_m: 0.0,      end_m: 56.595}
  - {type: transition, start_m: 56.595,   end_m: 186.595}
  - {type: curve,      start_m: 186.595,  end_m: 1754.47,  radius_m: 600.0, cant_m: 0.15,  direction: left}
  - {type: transition, start_m: 1754.47,  end_m: 1884.47}
  - {type: tangent,    start_m: 1884.47,  end_m: 1938.97}
  - {type: transition, start_m: 1938.97,  end_m: 2018.97}
  - {type: curve,      start_m: 2018.97,  end_m: 2052.53,  radius_m: 800.0, cant_m: 0.09,  direction: left}
  - {type: transition, start_m: 2052.53,  end_m: 2132.53}
  - {type: tangent,    start_m: 2132.53,  end_m: 2159.93}
  - {type: transition, start_m: 2159.93,  end_m: 2261.13}
  - {type: curve,      start_m: 2261.13,  end_m: 2410.02,  radius_m: 700.0, cant_m: 0.115, direction: right}
  - {type: transition, start_m: 2410.02,  end_m: 2511.22}
  - {type: tangent,    start_m: 2511.22,  end_m: 3045.863}
  - {type: transition, start_m: 3045.863, end_m: 3165.863}
  - {type: curve,      start_m: 3165.863, end_m: 6347.747, radius_m: 900.0, cant_m: 0.10,  direction: left}
  - {type: transition, start_m: 6347.747, end_m: 6467.747}
  - {type: tangent,    start_m: 6467.747, end_m: 7725.0}
# Analysis sections of section 6.2 (train: 1-4, validation: 6, test: 5). end_m is the
# printed end; each section effectively runs to the next start: [start_m, next start_m).
sections:
  - {number: 1, start_m: 0.0,    end_m: 1861.0}
  - {number: 2, start_m: 1862.0, end_m: 2141.0}
  - {number: 3, start_m: 2142.0, end_m: 2527.0}
  - {number: 4, start_m: 2528.0, end_m: 3031.0}
  - {number: 5, start_m: 3032.0, end_m: 6483.0}
  - {number: 6, start_m: 6484.0, end_m: 7725.0}
