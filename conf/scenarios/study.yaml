# Tab. 5 (faults) and Tab. 6 (condition categories) of the damper study.
# fraction = damping as a share of c_nom; dampers not listed are nominal.
Sc1: {category: 0, faults: {}, description: "All dampers nominal"}
Sc2: {category: 0, faults: {1L: 0.75}, description: "1L - 75% c_nom"}
Sc3: {category: 1, faults: {1L: 0.50}, description: "1L - 50% c_nom"}
Sc4: {category: 2, faults: {1L: 0.10}, description: "1L - 10% c_nom"}
Sc5: {category: 0, faults: {1L: 0.75, 1R: 0.75}, description: "1L, 1R - 75% c_nom"}
Sc6: {category: 1, faults: {1L: 0.50, 1R: 0.50}, description: "1L, 1R - 50% c_nom"}
Sc7: {category: 3, faults: {1L: 0.10, 1R: 0.10}, description: "1L, 1R - 10% c_nom"}
Sc8:
  category: 4
  description: "8 dampers degraded (arbitrary values of the study)"
  faults: {1L: 0.50, 1R: 0.75, 2L: 0.50, 2R: 0.10, 3L: 0.75, 3R: 0.50, 4L: 0.10, 4R: 0.10}
