# The fleet set: every primary vertical damper alone at 75 / 50 / 10 % c_nom,
# both dampers of each wheelset, and multi-damper cases, so a model learns the fault at every
# corner, not only at wheelset 1 as in Tab. 5. Sc1-Sc8 are kept under their names so the study's
# table can be scored on a model trained on this set. Categories follow the study's rule, read
# off Tab. 6 (it reproduces Sc1-Sc8 exactly): per wheelset, both dampers <= 10 % -> 3, one <= 10 %
# -> 2, one <= 50 % -> 1, else 0; the vehicle takes the worst wheelset, and 4 (serious) when two
# or more wheelsets are at 2 or worse (Sc8). `damperml.scenarios.study_category` implements it.
# Use: damperml-simulate scenarios=fleet simulate.campaign=<name>
# the study's scenarios (Tab. 5)
Sc1: {category: 0, faults: {}, description: "All dampers nominal"}
Sc2: {category: 0, faults: {1L: 0.75}, description: "1L - 75% c_nom"}
Sc3: {category: 1, faults: {1L: 0.50}, description: "1L - 50% c_nom"}
Sc4: {category: 2, faults: {1L: 0.10}, description: "1L - 10% c_nom"}
Sc5: {category: 0, faults: {1L: 0.75, 1R: 0.75}, description: "1L, 1R - 75% c_nom"}
Sc6: {category: 1, faults: {1L: 0.50, 1R: 0.50}, description: "1L, 1R - 50% c_nom"}
Sc7: {category: 3, faults: {1L: 0.10, 1R: 0.10}, description: "1L, 1R - 10% c_nom"}
Sc8: {category: 4, faults: {1L: 0.50, 1R: 0.75, 2L: 0.50, 2R: 0.10, 3L: 0.75, 3R: 0.50, 4L: 0.10, 4R: 0.10}, description: "8 dampers degraded (the study's arbitrary values)"}
# one damper (those of 1L are Sc2-Sc4)
D1R_75: {category: 0, faults: {1R: 0.75}, description: "1R - 75% c_nom"}
D1R_50: {category: 1, faults: {1R: 0.50}, description: "1R - 50% c_nom"}
D1R_10: {category: 2, faults: {1R: 0.10}, description: "1R - 10% c_nom"}
D2L_75: {category: 0, faults: {2L: 0.75}, description: "2L - 75% c_nom"}
D2L_50: {category: 1, faults: {2L: 0.50}, description: "2L - 50% c_nom"}
D2L_10: {category: 2, faults: {2L: 0.10}, description: "2L - 10% c_nom"}
D2R_75: {category: 0, faults: {2R: 0.75}, description: "2R - 75% c_nom"}
D2R_50: {category: 1, faults: {2R: 0.50}, description: "2R - 50% c_nom"}
D2R_10: {category: 2, faults: {2R: 0.10}, description: "2R - 10% c_nom"}
D3L_75: {category: 0, faults: {3L: 0.75}, description: "3L - 75% c_nom"}
D3L_50: {category: 1, faults: {3L: 0.50}, description: "3L - 50% c_nom"}
D3L_10: {category: 2, faults: {3L: 0.10}, description: "3L - 10% c_nom"}
D3R_75: {category: 0, faults: {3R: 0.75}, description: "3R - 75% c_nom"}
D3R_50: {category: 1, faults: {3R: 0.50}, description: "3R - 50% c_nom"}
D3R_10: {category: 2, faults: {3R: 0.10}, description: "3R - 10% c_nom"}
D4L_75: {category: 0, faults: {4L: 0.75}, description: "4L - 75% c_nom"}
D4L_50: {category: 1, faults: {4L: 0.50}, description: "4L - 50% c_nom"}
D4L_10: {category: 2, faults: {4L: 0.10}, description: "4L - 10% c_nom"}
D4R_75: {category: 0, faults: {4R: 0.75}, description: "4R - 75% c_nom"}
D4R_50: {category: 1, faults: {4R: 0.50}, description: "4R - 50% c_nom"}
D4R_10: {category: 2, faults: {4R: 0.10}, description: "4R - 10% c_nom"}
# both dampers of a wheelset (wheelset 1: Sc5-Sc7)
WS2_75: {category: 0, faults: {2L: 0.75, 2R: 0.75}, description: "2L, 2R - 75% c_nom"}
WS2_50: {category: 1, faults: {2L: 0.50, 2R: 0.50}, description: "2L, 2R - 50% c_nom"}
WS2_10: {category: 3, faults: {2L: 0.10, 2R: 0.10}, description: "2L, 2R - 10% c_nom"}
WS3_75: {category: 0, faults: {3L: 0.75, 3R: 0.75}, description: "3L, 3R - 75% c_nom"}
WS3_50: {category: 1, faults: {3L: 0.50, 3R: 0.50}, description: "3L, 3R - 50% c_nom"}
WS3_10: {category: 3, faults: {3L: 0.10, 3R: 0.10}, description: "3L, 3R - 10% c_nom"}
WS4_75: {category: 0, faults: {4L: 0.75, 4R: 0.75}, description: "4L, 4R - 75% c_nom"}
WS4_50: {category: 1, faults: {4L: 0.50, 4R: 0.50}, description: "4L, 4R - 50% c_nom"}
WS4_10: {category: 3, faults: {4L: 0.10, 4R: 0.10}, description: "4L, 4R - 10% c_nom"}
# several wheelsets
M1: {category: 4, faults: {1L: 0.10, 3R: 0.10}, description: "1L, 3R - 10% c_nom"}
M2: {category: 1, faults: {2L: 0.50, 2R: 0.50, 3L: 0.50, 3R: 0.50}, description: "2L, 2R, 3L, 3R - 50% c_nom"}
M3: {category: 0, faults: {1L: 0.75, 1R: 0.75, 2L: 0.75, 2R: 0.75, 3L: 0.75, 3R: 0.75, 4L: 0.75, 4R: 0.75}, description: "all eight - 75% c_nom"}
M4: {category: 1, faults: {1L: 0.50, 1R: 0.50, 2L: 0.50, 2R: 0.50, 3L: 0.50, 3R: 0.50, 4L: 0.50, 4R: 0.50}, description: "all eight - 50% c_nom"}
M5: {category: 3, faults: {1L: 0.50, 4L: 0.10, 4R: 0.10}, description: "1L - 50%, 4L, 4R - 10% c_nom"}
M6: {category: 4, faults: {2R: 0.10, 4L: 0.10}, description: "2R, 4L - 10% c_nom"}
