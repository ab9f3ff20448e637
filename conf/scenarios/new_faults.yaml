# A user-defined scenario set for retraining (README "Retraining on new simulated
# data"): the study's Sc1-Sc8 (Tab. 5) plus fault cases Tab. 5 does not have, written as a new
# file of this group, no code. Categories follow the study's rule read off Tab. 6
# (damperml.scenarios.study_category: per wheelset, both <= 10 % c_nom -> 3, one <= 10 % -> 2,
# one <= 50 % -> 1; the worst wheelset; 4 when two wheelsets are at 2 or worse).
# Use: damperml-simulate scenarios=new_faults ... (experiment=retrain_new_faults sets it).
defaults:
  - study
  - _self_

Sc9: {category: 1, faults: {3R: 0.25}, description: "3R - 25% c_nom (a leak between Tab. 5's 50 and 10 %)"}
Sc10: {category: 2, faults: {2L: 0.10, 2R: 0.50}, description: "2L - 10%, 2R - 50% c_nom (wheelset 2, unequal)"}
