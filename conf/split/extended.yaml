# Extended protocol: the study's sections, and irregularity seeds >= 100 (never trained on,
# see conf/simulate/extended.yaml) held out for test.
train: {sections: [1, 2, 3, 4], seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]}
val: {sections: [6], seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]}
test: {sections: [5], seeds: [100, 101]}
