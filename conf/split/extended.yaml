# Extended protocol: the study's sections, and irregularity seeds >= 100 (never trained on,
# see conf/simulate/extended.yaml) held out for test.
train: {sections: [1, 2, 3, 4], seeds: [0, 1, 2, 3, 4, 5]}
val: {sections: [6], seeds: [0, 1, 2, 3, 4, 5]}
test: {sections: [5], seeds: [100, 101]}
